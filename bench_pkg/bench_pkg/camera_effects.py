"""
Camera-effects benchmark: the cost of each camera effect per frame of the default scenario.

Steps the default suture scenario (physics, render, post-processing) with one camera effect
at a time, at the severity of its built-in robust_* scenario, and prints the wall time per
frame and what the effect adds to the plain frame. Performance is reported, never asserted.

Run: ``python -m bench_pkg.camera_effects [--frames N] [--width W --height H] [--json FILE]``.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import os
import statistics
import sys
import time
from typing import Any

from bench_pkg.report import add_json_option, bench_main, report, require, text_table
from sim_pkg.camera_effects import CameraEffects
from sim_pkg.scenario import load_scenario, Scenario
from sim_pkg.simulator import Simulator

# (row, the camera keys; the severities of the robust_* scenarios)
EFFECTS: list[tuple[str, dict[str, Any]]] = [
    ('none (plain render)', {}),
    # an exposure shorter than one sub-frame spacing: the pipeline runs, nothing changes
    ('linear light only (sRGB decode, encode)', {'exposure_time_s': 0.0005}),
    ('exposure, gain, gamma, white balance', {'exposure': 1.8, 'gain': 1.0, 'gamma': 2.2,
                                              'white_balance': (1.15, 1.0, 0.85)}),
    ('vignetting 0.7', {'vignetting': 0.7}),
    ('sensor noise (4000 e, 6 e read)', {'exposure': 0.125, 'gain': 8.0,
                                         'full_well_e': 4000.0, 'read_noise_e': 6.0}),
    ('lens distortion (robust_distortion)', {'distortion': (-0.35, 0.12, 0.001, -0.001, 0.0)}),
    ('defocus 2.5 px', {'defocus_radius_px': 2.5}),
    ('JPEG quality 40', {'jpeg_quality': 40}),
    ('motion blur 20 ms (10 sub-frames)', {'exposure_time_s': 0.02}),
    ('motion blur 33 ms (17 sub-frames)', {'exposure_time_s': 1.0 / 30.0}),
]


def scenario_with(effects: dict[str, Any], width: int, height: int) -> Scenario:
    """Return the default scenario at the size with these camera effects."""
    sc = load_scenario('suture')
    return sc.with_overrides(camera=replace(sc.camera, width=width, height=height,
                                            effects=replace(CameraEffects(), **effects)))


def bench_effect(scenario: Scenario, frames: int) -> dict[str, float]:
    """
    Return ms per frame of Simulator.step: wall (median, minimum) and CPU time (mean).

    On a shared machine the wall time grows with the other jobs; the process's CPU time per
    frame (every thread, llvmpipe's included) and the minimum wall time grow much less.
    """
    with Simulator(scenario) as sim:
        for _ in range(30):  # into the motion, past the first-render set-up
            sim.step()
        step_s = []
        cpu_start = time.process_time()
        for _ in range(frames):
            start = time.perf_counter()
            sim.step()
            step_s.append(time.perf_counter() - start)
        cpu_s = time.process_time() - cpu_start
    return {'step_ms_median': 1e3 * statistics.median(step_s),
            'step_ms_min': 1e3 * min(step_s), 'cpu_ms_mean': 1e3 * cpu_s / frames}


def build_parser() -> argparse.ArgumentParser:
    """Return the benchmark's argument parser."""
    p = argparse.ArgumentParser(prog='bench_camera_effects', description=__doc__.split('\n')[1])
    p.add_argument('--frames', type=int, default=60, help='timed frames per effect (60)')
    p.add_argument('--width', type=int, default=640)
    p.add_argument('--height', type=int, default=480)
    add_json_option(p)
    return p


def run(args: argparse.Namespace) -> int:
    """Time every effect and print the table."""
    require(args.frames >= 1, f'--frames must be >= 1, got {args.frames}')
    require(args.width >= 16 and args.height >= 16, 'the image must be at least 16x16')
    results: dict[str, dict[str, float]] = {}
    for name, keys in EFFECTS:
        print(f'timing {name} ...', file=sys.stderr, flush=True)
        results[name] = bench_effect(scenario_with(keys, args.width, args.height), args.frames)
    base = results[EFFECTS[0][0]]
    rows = [(name, f'{r["step_ms_median"]:.1f}', f'{r["step_ms_min"]:.1f}',
             f'{r["step_ms_min"] - base["step_ms_min"]:+.1f}', f'{r["cpu_ms_mean"]:.1f}',
             f'{r["cpu_ms_mean"] - base["cpu_ms_mean"]:+.1f}')
            for name, r in results.items()]
    table = text_table(rows, ('effect', 'wall median', 'wall min', 'added (min)', 'CPU',
                              'added (CPU)'), rule=True, right=(1, 2, 3, 4, 5))
    load = os.getloadavg()[0]
    return report(f'camera effects, {args.width}x{args.height}, {args.frames} frames each, '
                  f'ms per frame (Simulator.step), load average {load:.1f}\n' + table,
                  results, args.json)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark's command line."""
    return bench_main(build_parser(), run, argv)


if __name__ == '__main__':
    sys.exit(main())
