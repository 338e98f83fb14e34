"""
Two instruments against one: the tracker's time per frame (core/instruments.py).

The same frames (two bands: rendered by the simulator's bimanual_suture scenario when it can
render here, synthetic otherwise) are tracked with the instruments [PSM1] and [PSM1, PSM2]:
each frame's `InstrumentSet.step` timed in the thread's CPU time (on the shared 2-core
machine the wall clock also counts the other processes' turns: at a load average of 10 its
ratio varied from 2.4 to 7.5 between runs, the CPU time's by a few per cent), single thread,
one and two instrument passes interleaved and the best median of each kept. Target: two at
most 1.6 times one.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any

from common_pkg.contract import DEFAULT_BAND_RGB_PSM2, PSM, PSM2
import cv2
import numpy as np
from numpy.typing import NDArray
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import Simulator
from tracker_pkg.core.estimator import Estimator
from tracker_pkg.core.instruments import band_hsv_for_rgb, InstrumentSet
from tracker_pkg.core.synthetic_scene import render_scenes, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig

BIMANUAL_SCENARIO = 'bimanual_suture'
RATIO_TARGET = 1.6
_SYNTHETIC_BLUE = (20, 70, 230)


def two_band_frames(n: int) -> tuple[list[NDArray[np.uint8]], NDArray[np.float64], str,
                                     tuple[float, float, float]]:
    """Return n frames with two bands, K, where they come from and the second band's RGB."""
    try:
        scenario = load_scenario(BIMANUAL_SCENARIO)
        with Simulator(scenario) as sim:
            frames = [sim.step().rgb for _ in range(n)]
            band = getattr(scenario, 'band_rgb_by_arm', {}).get(PSM2, DEFAULT_BAND_RGB_PSM2)
            return frames, sim.K.copy(), f'sim_pkg {BIMANUAL_SCENARIO} scenario', tuple(band)
    except Exception as exc:  # noqa: BLE001 - no such scenario or no GL here: say so
        print(f'bench_instruments: simulator frames unavailable ({exc}); synthetic frames',
              file=sys.stderr)
    k = np.array([[415.7, 0.0, 319.5], [0.0, 415.7, 239.5], [0.0, 0.0, 1.0]])
    frames = [render_scenes([
        SyntheticScene(center_px=(320 + 150 * math.cos(i / 40), 240 + 100 * math.sin(i / 30)),
                       angle_deg=30 + 0.5 * i),
        SyntheticScene(center_px=(320 - 150 * math.cos(i / 35), 240 + 80 * math.sin(i / 25)),
                       angle_deg=-40 - 0.3 * i, band_rgb=_SYNTHETIC_BLUE),
    ]) for i in range(n)]
    return frames, k, 'synthetic (render_scenes)', DEFAULT_BAND_RGB_PSM2


def bench_instruments(n_frames: int = 300, repeats: int = 3) -> dict[str, Any]:
    """Time one and two instruments per frame on the same two-band frames."""
    cv2.setNumThreads(1)
    frames, k, source, band_rgb = two_band_frames(n_frames)
    first = TrackerConfig()
    second = first.with_changes(band_hsv=band_hsv_for_rgb(band_rgb))

    def one_pass(configs: list[tuple[str, TrackerConfig]]) -> tuple[float, float, int]:
        tracked = InstrumentSet([(name, Estimator(Tracker(c, k))) for name, c in configs])
        ms, poses = [], 0
        for i, f in enumerate(frames):
            t0 = time.thread_time_ns()
            answers = tracked.step(i * 33_333_333, f)
            ms.append((time.thread_time_ns() - t0) / 1e6)
            poses += sum(a.estimate.pose_uv_angle is not None for a in answers)
        return float(np.median(ms)), float(np.percentile(ms, 95)), poses

    best: dict[str, tuple[float, float, int]] = {}
    for _ in range(repeats):
        for label, configs in (('one', [(PSM, first)]), ('two', [(PSM, first), (PSM2, second)])):
            run = one_pass(configs)
            if label not in best or run[0] < best[label][0]:
                best[label] = run
    one, two = best['one'], best['two']
    return {'frames': len(frames), 'source': source,
            'one_median_ms': one[0], 'one_p95_ms': one[1], 'one_poses': one[2],
            'two_median_ms': two[0], 'two_p95_ms': two[1], 'two_poses': two[2],
            'ratio_two_to_one': two[0] / one[0] if one[0] > 0 else math.nan,
            'ratio_target': RATIO_TARGET}


def format_instruments(res: dict[str, Any]) -> str:
    """Return the one-line summary of bench_instruments."""
    return (f'instruments ({res["frames"]} frames, {res["source"]}): one '
            f'{res["one_median_ms"]:.3f} ms, two {res["two_median_ms"]:.3f} ms median CPU; '
            f'ratio {res["ratio_two_to_one"]:.2f} (target <= {res["ratio_target"]:g})')
