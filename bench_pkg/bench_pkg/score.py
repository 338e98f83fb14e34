"""
Scorer benchmark, score_bag: time per GB of bag and per 10,000 frames, beside its floor.

Writes a synthetic recording with full-size images (random bytes, so zstd cannot shrink them
and the bag's size on disk is the images' size), then times, in the same run:

- reading the needed channels alone (BagReader.messages over camera info, truth and estimate,
  no deserialization): the floor;
- read_scoring_inputs (the same plus deserialization);
- score_bag without plots, and with plots;
- reading every message, images included (what an index-less scorer would pay).

Run: ``bench_score [--quick] [--frames N] [--json FILE]``.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import shutil
import sys
import tempfile
import time
from typing import Any, Callable

from bag_pkg.reader import BagReader
from bench_pkg.report import add_json_option, bench_main, report, require, text_table
from common_pkg.contract import CAMERA_INFO_TOPIC, TRACKER_POSE_TOPIC, TRUTH_MARKER_POSE_TOPIC
from validation_pkg.scoring import score_bag, ScoreOptions
from validation_pkg.scoring.bag_input import read_scoring_inputs
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

NEEDED = [CAMERA_INFO_TOPIC, TRUTH_MARKER_POSE_TOPIC, TRACKER_POSE_TOPIC]


def _best_of(fn: Callable[[], Any], repeats: int) -> float:
    best = float('inf')
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def run_benchmark(frames: int, width: int, height: int, repeats: int = 3,
                  workdir: Path | None = None) -> dict[str, Any]:
    """Return the timings (seconds) and the derived rates of one benchmark run."""
    tmp = Path(tempfile.mkdtemp(prefix='bench_score_', dir=workdir))
    try:
        bag = tmp / 'bag'
        start = time.perf_counter()
        write_synthetic_bag(bag, SyntheticSpec(frames=frames, pixel_noise_px=1.0,
                                               image_payload_size=(width, height)))
        write_s = time.perf_counter() - start
        size = sum(f.stat().st_size for f in bag.iterdir())

        def read_needed() -> None:
            with BagReader(bag) as reader:
                for _ in reader.messages(topics=NEEDED):
                    pass

        def read_all() -> None:
            with BagReader(bag) as reader:
                for _ in reader.messages():
                    pass

        quiet = ScoreOptions(plots=False, show_progress=False)
        timings = {
            'read_needed_channels_s': _best_of(read_needed, repeats),
            'read_scoring_inputs_s': _best_of(
                lambda: read_scoring_inputs(bag, show_progress=False), repeats),
            'score_bag_no_plots_s': _best_of(lambda: score_bag(bag, None, quiet), repeats),
            'score_bag_with_plots_s': _best_of(
                lambda: score_bag(bag, tmp / 'out', ScoreOptions(show_progress=False)), 1),
            'read_all_messages_s': _best_of(read_all, 1),
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    gb = size / 1e9
    rates = {}
    for key, seconds in timings.items():
        name = key[:-2]
        rates[f'{name}_gb_per_s'] = gb / seconds if seconds > 0 else float('inf')
        rates[f'{name}_s_per_10k_frames'] = seconds * 10_000 / frames
    return {'frames': frames, 'image_size': [width, height], 'bag_bytes': size,
            'write_s': write_s, **timings, **rates,
            'ratio_score_no_plots_to_floor':
                timings['score_bag_no_plots_s'] / timings['read_needed_channels_s']}


def format_result(r: dict[str, Any]) -> str:
    """Return the benchmark's table as text."""
    rows = []
    for key, label in (('read_needed_channels', 'read needed channels'),
                       ('read_scoring_inputs', '+ deserialize'),
                       ('score_bag_no_plots', 'score_bag, no plots'),
                       ('score_bag_with_plots', 'score_bag, with plots'),
                       ('read_all_messages', 'read every message')):
        rows.append((label, f'{r[key + "_s"]:.3f}', f'{r[key + "_gb_per_s"]:.2f}',
                     f'{r[key + "_s_per_10k_frames"]:.2f}'))
    return '\n'.join([
        f'score_bag benchmark: {r["frames"]} frames, images {r["image_size"][0]}x'
        f'{r["image_size"][1]}, bag {r["bag_bytes"] / 1e9:.3f} GB on disk '
        f'(written in {r["write_s"]:.1f} s)',
        text_table(rows, ('step', 'time (s)', 'GB of bag/s', 's per 10k frames'),
                   right={1, 2, 3}),
        f'score_bag (no plots) / floor: {r["ratio_score_no_plots_to_floor"]:.1f}x; '
        'target: at least 1 GB/s of bag'])


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of bench_score."""
    p = argparse.ArgumentParser(prog='bench_score', description=__doc__.split('\n\n')[0])
    p.add_argument('--quick', action='store_true', help='small bag, one repeat (CI smoke test)')
    p.add_argument('--frames', type=int, default=None, help='frames (default 1500; quick 200)')
    p.add_argument('--width', type=int, default=640)
    p.add_argument('--height', type=int, default=480)
    add_json_option(p)
    p.add_argument('--workdir', type=Path, default=None, metavar='DIR',
                   help='where the temporary bag goes')
    return p


def _run(args: argparse.Namespace) -> int:
    frames = args.frames or (200 if args.quick else 1500)
    require(frames >= 10 and args.width >= 1 and args.height >= 1,
            '--frames must be >= 10 and the image size positive')
    result = run_benchmark(frames, args.width, args.height, repeats=1 if args.quick else 3,
                           workdir=args.workdir)
    return report(format_result(result), result, args.json)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, optionally write JSON; return the exit code."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
