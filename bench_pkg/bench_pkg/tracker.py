"""
Tracker benchmark: time per frame of each method, and retrack_bag frames per second.

Figures, each with its floor measured in the same run (the machine is shared: compare ratios):

- per-frame time (median, p95) of `fast` (the default, with its temporal state on a smooth
  sequence), `fast_estimator` (the same with every check, the gate and the motion filter: what
  tracker_node and retrack_bag run), `fast_cold` (no state: full-frame search every frame)
  and `paper`, single thread
  (cv2.setNumThreads(1)), against the floor RGB->HSV + threshold of the same frames;
- retrack_bag frames per second for the whole process (a subprocess, start-up included),
  against reading and parsing the same images from the bag without tracking.

Frames: rendered by the simulator (circle scenario, 640x480, consecutive frames) when it can
render here (GL), otherwise synthetic frames.

Run: ``bench_tracker [--frames N] [--quick] [--json FILE]``.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Any

from bag_pkg.writer import BagWriter
from bench_pkg.instruments import bench_instruments, format_instruments
from bench_pkg.report import add_json_option, bench_main, BenchError, report, require, text_table
from bench_pkg.stereo_tracker import bench_stereo, format_stereo
from common_pkg.contract import (CAMERA_INFO_TOPIC, IMAGE_TOPIC, OPTICAL_FRAME,
                                 TRUTH_MARKER_POSE_TOPIC)
import cv2
from geometry_msgs.msg import PoseStamped
import numpy as np
from numpy.typing import NDArray
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, Image
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import Simulator
from tracker_pkg.core.estimator import Estimator
from tracker_pkg.core.segmentation import rgb_to_hsv, threshold_hsv
from tracker_pkg.core.synthetic_scene import render_scene, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig
from tracker_pkg.image_conversion import fill_image_msg


def sim_frames(n: int, width: int = 640, height: int = 480
               ) -> tuple[list[NDArray[np.uint8]], NDArray[np.float64], str]:
    """Return n consecutive frames, K and where they come from (sim, else synthetic)."""
    try:
        scenario = load_scenario('circle')
        cam = type(scenario.camera)(**{**vars(scenario.camera), 'width': width,
                                       'height': height})
        with Simulator(scenario.with_overrides(camera=cam)) as sim:
            frames = [sim.step().rgb for _ in range(n)]
            return frames, sim.K.copy(), 'sim_pkg circle scenario'
    except Exception as exc:  # noqa: BLE001 - no GL here: fall back, say so
        print(f'bench_tracker: simulator frames unavailable ({exc}); synthetic frames',
              file=sys.stderr)
    k = np.array([[415.7, 0.0, (width - 1) / 2], [0.0, 415.7, (height - 1) / 2], [0, 0, 1.0]])
    frames = [render_scene(SyntheticScene(
        center_px=(width / 2 + 80 * np.cos(i / 20), height / 2 + 60 * np.sin(i / 15)),
        angle_deg=30 + i, width=width, height=height)) for i in range(n)]
    return frames, k, 'synthetic'


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {'median_ms': float(np.median(a)), 'p95_ms': float(np.percentile(a, 95)),
            'mean_ms': float(a.mean())}


def bench_per_frame(frames: list[NDArray[np.uint8]], k: NDArray[np.float64],
                    repeats: int = 2) -> dict[str, Any]:
    """Time each method per frame (best of `repeats` passes, by median) and the floor."""
    cv2.setNumThreads(1)
    cfg = TrackerConfig()
    out: dict[str, Any] = {}

    def floor_pass() -> list[float]:
        ms = []
        for f in frames:
            t0 = time.perf_counter()
            threshold_hsv(rgb_to_hsv(f), cfg.band_hsv)
            ms.append((time.perf_counter() - t0) * 1e3)
        return ms

    def method_pass(config: TrackerConfig, cold: bool) -> list[float]:
        tracker = Tracker(config, k)
        ms = []
        for f in frames:
            if cold:
                tracker.reset()
            t0 = time.perf_counter()
            tracker.track(f)
            ms.append((time.perf_counter() - t0) * 1e3)
        return ms

    def estimator_pass() -> list[float]:
        estimator = Estimator(Tracker(cfg, k))
        ms = []
        for i, f in enumerate(frames):
            t0 = time.perf_counter()
            estimator.step(i * 33_333_333, f)
            ms.append((time.perf_counter() - t0) * 1e3)
        return ms

    runs = {'floor_hsv_threshold': floor_pass,
            'fast': lambda: method_pass(cfg, False),
            'fast_estimator': estimator_pass,
            'fast_cold': lambda: method_pass(cfg, True),
            'paper': lambda: method_pass(cfg.with_changes(method='paper'), False)}
    for name, fn in runs.items():
        best = min((_stats(fn()) for _ in range(repeats)), key=lambda s: s['median_ms'])
        out[name] = best
    floor = out['floor_hsv_threshold']['median_ms']
    for name in ('fast', 'fast_estimator', 'fast_cold', 'paper'):
        out[name]['ratio_to_floor'] = out[name]['median_ms'] / floor
    return out


def _write_bag(path: Path, frames: list[NDArray[np.uint8]], k: NDArray[np.float64]) -> None:
    with BagWriter(path) as writer:
        writer.add_topic(IMAGE_TOPIC, 'sensor_msgs/msg/Image')
        writer.add_topic(CAMERA_INFO_TOPIC, 'sensor_msgs/msg/CameraInfo')
        writer.add_topic(TRUTH_MARKER_POSE_TOPIC, 'geometry_msgs/msg/PoseStamped')
        for i, f in enumerate(frames):
            t_ns = 1_000_000_000 + i * 33_333_333
            img = Image()
            fill_image_msg(img, f)
            img.header.stamp.sec, img.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
            img.header.frame_id = OPTICAL_FRAME
            info = CameraInfo()
            info.header = img.header
            info.height, info.width = f.shape[:2]
            info.k = [float(v) for v in k.ravel()]
            truth = PoseStamped()
            truth.header = img.header
            writer.write(CAMERA_INFO_TOPIC, serialize_message(info), t_ns)
            writer.write(IMAGE_TOPIC, serialize_message(img), t_ns)
            writer.write(TRUTH_MARKER_POSE_TOPIC, serialize_message(truth), t_ns)


def bench_retrack(frames: list[NDArray[np.uint8]], k: NDArray[np.float64],
                  copies: int = 1) -> dict[str, Any]:
    """Time retrack_bag as a whole process, and reading the same images without tracking."""
    with tempfile.TemporaryDirectory(prefix='bench_tracker_') as tmp:
        bag = Path(tmp) / 'in'
        _write_bag(bag, frames * copies, k)
        n = len(frames) * copies
        exe = Path(sys.executable).parent / 'retrack_bag'
        cmd = ([str(exe)] if exe.exists() else [sys.executable, '-m', 'tracker_pkg.retrack_cli'])
        env = {**os.environ, 'OMP_NUM_THREADS': '1'}
        t0 = time.perf_counter()
        proc = subprocess.run(cmd + [str(bag), str(Path(tmp) / 'out'), '--no-progress'],
                              capture_output=True, text=True, env=env)
        whole_s = time.perf_counter() - t0
        if proc.returncode != 0:
            raise BenchError(f'retrack_bag failed: {proc.stderr.strip()}')
        t0 = time.perf_counter()
        base = subprocess.run([sys.executable, '-m', 'bench_pkg.retrack_floor', str(bag)],
                              capture_output=True, text=True, env=env, check=True)
        base_whole_s = time.perf_counter() - t0
        read_n, read_s = base.stdout.split()
        return {'frames': n, 'retrack_whole_process_s': whole_s,
                'retrack_fps_whole_process': n / whole_s,
                'read_only_whole_process_s': base_whole_s,
                'read_only_fps_whole_process': n / base_whole_s,
                'read_only_fps_in_process': int(read_n) / float(read_s),
                'retrack_summary': proc.stdout.strip()}


def run_benchmark(n_frames: int = 300, retrack_copies: int = 2) -> dict[str, Any]:
    """Run every figure and return them as a dict (what --json writes)."""
    frames, k, source = sim_frames(n_frames)
    out: dict[str, Any] = {'frames': len(frames), 'source': source,
                           'size': f'{frames[0].shape[1]}x{frames[0].shape[0]}'}
    print('  timing the tracker per frame ...', file=sys.stderr, flush=True)
    out['per_frame'] = bench_per_frame(frames, k)
    print('  timing retrack_bag ...', file=sys.stderr, flush=True)
    out['retrack'] = bench_retrack(frames, k, retrack_copies)
    print('  timing two instruments against one ...', file=sys.stderr, flush=True)
    out['instruments'] = bench_instruments(n_frames)
    print('  timing the stereo tracker against the mono one ...', file=sys.stderr, flush=True)
    out['stereo'] = bench_stereo(n_frames)
    return out


def format_table(res: dict[str, Any]) -> str:
    """Return the per-frame times beside their floor and retrack_bag's frames per second."""
    pf = res['per_frame']
    rows = []
    for name in ('floor_hsv_threshold', 'fast', 'fast_estimator', 'fast_cold', 'paper'):
        s = pf[name]
        rows.append((name, f'{s["median_ms"]:.3f}', f'{s["p95_ms"]:.3f}',
                     f'{s.get("ratio_to_floor", 1.0):.2f}',
                     '<= 1.5 ms median (default)' if name == 'fast' else ''))
    r = res['retrack']
    return '\n'.join([
        f'tracker benchmark: {res["frames"]} frames {res["size"]} ({res["source"]}), one thread',
        text_table(rows, ('figure', 'median ms', 'p95 ms', 'x floor', 'target'),
                   right={1, 2, 3}),
        f'retrack_bag whole process: {r["retrack_fps_whole_process"]:.0f} frames/s '
        f'({r["frames"]} frames; target >= 300)',
        f'read images only (floor): {r["read_only_fps_whole_process"]:.0f} frames/s '
        f'(in process {r["read_only_fps_in_process"]:.0f} frames/s)']
        + ([format_instruments(res['instruments'])] if 'instruments' in res else [])
        + ([format_stereo(res['stereo'])] if 'stereo' in res else []))


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of bench_tracker."""
    parser = argparse.ArgumentParser(
        prog='bench_tracker',
        description='Benchmark the tracker (per-frame time per method, retrack_bag fps).')
    parser.add_argument('--frames', type=int, default=300, help='frames rendered (default 300)')
    parser.add_argument('--quick', action='store_true', help='40 frames (a smoke test)')
    add_json_option(parser)
    return parser


def _run(args: argparse.Namespace) -> int:
    require(args.frames >= 2, '--frames must be >= 2')
    n = 40 if args.quick else args.frames
    res = run_benchmark(n, retrack_copies=1 if args.quick else 2)
    return report(format_table(res), res, args.json)


def main(argv: list[str] | None = None) -> int:
    """Print the tracker's per-frame times and retrack_bag's frames per second."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
