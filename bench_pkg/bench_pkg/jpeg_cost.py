"""
JPEG cost benchmark: the accuracy and the bag size of compressed images against raw ones.

Runs the pipeline (`run_pipeline`, fast method, one scenario, one seed, one duration) once
with raw images and once per JPEG quality with `--image-transport compressed`: the simulator
publishes only `sensor_msgs/CompressedImage` (image_transport's `rgb8; jpeg compressed bgr8`),
the live tracker decodes it, the recorder records it. Each bag is then re-tracked offline
(`retrack_bag`, which reads the compressed images when there are no raw ones) and scored
again. Per run: R^2 of x, y and the angle, RMSE in px and degrees, live and re-tracked; the
recorded bag's size on disk and the camera's bytes on the wire (the image messages). The
band's visibility mask is left out of every run (`--no-marker-mask`): a real camera has none,
and its raw mono8 images would be counted in the bag size.

Run: ``bench_jpeg --out DIR [--qualities 90 75 50] [--duration 20] [--scenario suture]
[--seed 1]``; DIR/jpeg_cost.json holds the figures, DIR/<run>/ each run's folder.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
from typing import Any, Sequence

from bag_pkg.reader import BagReader
from bench_pkg.report import bench_main, BenchError, require, text_table, write_json
from common_pkg.contract import DEFAULT_SCENARIO, IMAGE_COMPRESSED_TOPIC, IMAGE_TOPIC
from validation_pkg.matrix.runner import write_tracker_params

DEFAULT_QUALITIES = (90, 75, 50)
DEFAULT_DURATION_S = 20.0
DEFAULT_SEED = 1
METHOD = 'fast'
# The targets of JPEG at quality 75 against raw images.
TARGET_R2_PERCENT = 99.5
TARGET_SIZE_RATIO = 10.0
R2_KEYS = ('x', 'y', 'angle')
RMSE_KEYS = ('x_px', 'y_px', 'angle_deg')


def _say(text: str) -> None:
    print(f'bench_jpeg: {text}', file=sys.stderr, flush=True)


def _last_line(text: str) -> str:
    return (text.strip().splitlines() or ['no output'])[-1]


def _score_figures(score_file: Path) -> dict[str, float]:
    score = json.loads(score_file.read_text())
    fig = {f'r2_{k}': float(score['r2_percent'][k]) for k in R2_KEYS}
    fig.update({f'rmse_{k}': float(score['rmse'][k]) for k in RMSE_KEYS})
    fig['matched'] = int(score['frames']['matched'])
    fig['images'] = int(score['frames']['images'])
    return fig


def bag_bytes(bag: Path) -> int:
    """Return the size on disk of a bag folder (every file in it)."""
    return sum(p.stat().st_size for p in bag.rglob('*') if p.is_file())


def image_figures(bag: Path) -> dict[str, Any]:
    """Return the camera's topic, its message count and its bytes (CDR, as on the wire)."""
    with BagReader(bag) as reader:
        topic = next((t for t in (IMAGE_TOPIC, IMAGE_COMPRESSED_TOPIC) if t in reader.topics),
                     None)
        if topic is None:
            raise BenchError(f'{bag}: no camera images recorded')
        count = payload = 0
        for msg in reader.messages(topics=[topic]):
            count += 1
            payload += len(msg.data)
    return {'image_topic': topic, 'image_messages': count, 'image_bytes': payload}


def run_one(out_dir: Path, scenario: str, duration_s: float, seed: int,
            quality: int | None, timeout_s: float) -> dict[str, Any]:
    """
    Run the pipeline once (raw images when quality is None), re-track and score its bag.

    :raises BenchError: run_pipeline, retrack_bag or score_bag failed.
    """
    cmd = [sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli', '--scenario',
           scenario, '--duration', str(duration_s), '--seed', str(seed), '--method', METHOD,
           '--out', str(out_dir), '--quiet', '--no-marker-mask', '--timeout', str(timeout_s)]
    if quality is not None:
        cmd += ['--image-transport', 'compressed', '--jpeg-quality', str(quality)]
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)   # a free domain of run_pipeline's own range
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env,
                          timeout=timeout_s + 120)
    if proc.returncode != 0 or not (out_dir / 'score.json').is_file():
        raise BenchError(f'run_pipeline ({out_dir.name}) exit {proc.returncode}: '
                         f'{_last_line(proc.stderr)}')
    bag = out_dir / 'bag'
    result: dict[str, Any] = {'jpeg_quality': quality, 'live': _score_figures(
        out_dir / 'score.json'), 'bag_bytes': bag_bytes(bag), **image_figures(bag)}
    params = write_tracker_params(out_dir / 'retrack_params.yaml', scenario, METHOD)
    retracked = out_dir / 'retracked'
    for step in ([sys.executable, '-m', 'tracker_pkg.retrack_cli', str(bag), str(retracked),
                  '--params-file', str(params), '--no-progress'],
                 [sys.executable, '-m', 'validation_pkg.scoring.score_cli', str(retracked),
                  '--out', str(out_dir / 'score_retracked'), '--no-plots']):
        proc = subprocess.run(step, capture_output=True, text=True, env=env,
                              timeout=timeout_s)
        if proc.returncode != 0:
            raise BenchError(f'{Path(step[2]).name} ({out_dir.name}) exit {proc.returncode}: '
                             f'{_last_line(proc.stderr)}')
    result['retracked'] = _score_figures(out_dir / 'score_retracked' / 'score.json')
    return result


def run_name(quality: int | None) -> str:
    """Return the folder and key of a run: raw, or jpeg<quality>."""
    return 'raw' if quality is None else f'jpeg{quality}'


def measure_jpeg_cost(workdir: Path, qualities: Sequence[int] = DEFAULT_QUALITIES,
                      scenario: str = DEFAULT_SCENARIO,
                      duration_s: float = DEFAULT_DURATION_S, seed: int = DEFAULT_SEED,
                      timeout_s: float = 600.0) -> dict[str, Any]:
    """Return the figures of the raw run and of each JPEG quality (keys: `run_name`)."""
    out: dict[str, Any] = {'scenario': scenario, 'duration_s': duration_s, 'seed': seed,
                           'method': METHOD, 'runs': {}}
    for quality in (None, *qualities):
        name = run_name(quality)
        _say(f'{name}: {scenario}, {duration_s:g} s sim, seed {seed} ...')
        out['runs'][name] = run_one(workdir / name, scenario, duration_s, seed, quality,
                                    timeout_s)
    raw = out['runs']['raw']
    for run in out['runs'].values():
        run['bag_size_ratio'] = raw['bag_bytes'] / run['bag_bytes']
        run['image_bytes_ratio'] = raw['image_bytes'] / run['image_bytes']
    return out


def target_met(run: dict[str, Any]) -> bool:
    """Return whether a run meets the JPEG targets: R^2 on x, y, angle and the bag ratio."""
    return (all(run[s][f'r2_{k}'] >= TARGET_R2_PERCENT for s in ('live', 'retracked')
                for k in R2_KEYS) and run['bag_size_ratio'] >= TARGET_SIZE_RATIO)


def format_table(res: dict[str, Any]) -> str:
    """Return the figures as a text table, one line per run and source."""
    rows = []
    for name, run in res['runs'].items():
        for source in ('live', 'retracked'):
            f = run[source]
            rows.append([name, source, *(f'{f[f"r2_{k}"]:.4f}' for k in R2_KEYS),
                         *(f'{f[f"rmse_{k}"]:.3f}' for k in RMSE_KEYS), str(f['matched']),
                         f'{run["bag_bytes"] / 1e6:.1f}', f'{run["bag_size_ratio"]:.1f}',
                         f'{run["image_bytes"] / run["image_messages"] / 1e3:.1f}',
                         f'{run["image_bytes_ratio"]:.1f}'])
    header = ['run', 'tracker', 'R2 x %', 'R2 y %', 'R2 angle %', 'RMSE x px', 'RMSE y px',
              'RMSE deg', 'matched', 'bag MB', 'bag x', 'KB/frame', 'wire x']
    table = text_table(rows, header, rule=True, right=set(range(2, len(header))))
    q75 = res['runs'].get('jpeg75')
    if q75 is not None:
        met = 'met' if target_met(q75) else 'NOT met'
        table += (f'\ntarget (JPEG 75: R^2 x, y, angle >= {TARGET_R2_PERCENT} %, bag >= '
                  f'{TARGET_SIZE_RATIO:g}x smaller than raw): {met}')
    return table


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    parser = argparse.ArgumentParser(
        prog='bench_jpeg',
        description='Run the pipeline with raw images and with JPEG compressed images at '
                    'each quality (same scenario, seed and duration, fast method), re-track '
                    'each bag offline, and print R^2 and RMSE (live and re-tracked) and the '
                    'bag size beside raw.')
    parser.add_argument('--out', type=Path, required=True, metavar='DIR',
                        help='new folder for the runs and jpeg_cost.json')
    parser.add_argument('--qualities', type=int, nargs='+', default=list(DEFAULT_QUALITIES),
                        metavar='Q', help='JPEG qualities, 1..100 (default: '
                        f'{" ".join(str(q) for q in DEFAULT_QUALITIES)})')
    parser.add_argument('--duration', type=float, default=DEFAULT_DURATION_S, metavar='S',
                        help=f'sim time per run (default {DEFAULT_DURATION_S:g})')
    parser.add_argument('--scenario', default=DEFAULT_SCENARIO,
                        help=f'scenario (default {DEFAULT_SCENARIO})')
    parser.add_argument('--seed', type=int, default=DEFAULT_SEED,
                        help=f'simulator seed of every run (default {DEFAULT_SEED})')
    return parser


def _run(args: argparse.Namespace) -> int:
    for q in args.qualities:
        require(1 <= q <= 100, f'--qualities {q}: expected 1..100')
    require(args.duration > 0, f'--duration {args.duration:g}: expected above 0 s')
    require(not args.out.exists(), f'{args.out} exists: give a new folder')
    args.out.mkdir(parents=True)
    res = measure_jpeg_cost(args.out, args.qualities, args.scenario, args.duration, args.seed)
    write_json(args.out / 'jpeg_cost.json', res)
    print(format_table(res))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run bench_jpeg."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
