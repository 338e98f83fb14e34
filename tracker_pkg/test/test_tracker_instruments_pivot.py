"""Two instruments: a shaft fit pulled by the other's shaft takes the line to the pivot."""
from __future__ import annotations

import math

from common_pkg.contract import DEFAULT_BAND_RGB_PSM2, PSM, PSM2
import numpy as np
from tracker_pkg.core.estimator import Estimator
from tracker_pkg.core.image_geometry import angle_deg_to_direction
from tracker_pkg.core.instruments import band_hsv_for_rgb, InstrumentSet, OcclusionConfig
from tracker_pkg.core.synthetic_scene import render_scenes, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig

K = np.array([[415.7, 0.0, 319.5], [0.0, 415.7, 239.5], [0.0, 0.0, 1.0]])
BLUE_RGB = (20, 70, 230)
DT_NS = 33_333_333
GREEN = TrackerConfig(centre_model='centroid')
BLUE = GREEN.with_changes(band_hsv=band_hsv_for_rgb(DEFAULT_BAND_RGB_PSM2))
# Blue's remote centre as the image sees it (below the picture): every blue axis meets it.
PIVOT_PX = np.array([330.0, 760.0])
LEARN_FRAMES = 40
CROSS_FRAMES = 20


def _toward_pivot_deg(centre_px: tuple[float, float]) -> float:
    # The tip points away from the remote centre; angle_deg_to_direction(a) = (-sin a, cos a).
    d = np.asarray(centre_px) - PIVOT_PX
    return math.degrees(math.atan2(-d[0], d[1]))


def _frames() -> list[tuple[SyntheticScene, list[SyntheticScene]]]:
    # Blue pivots about its remote centre for LEARN_FRAMES frames (green still, far away),
    # then stays while green's shaft (its band beyond the border, never found, so no mask)
    # crosses blue's shaft-fit disc behind it at 60 deg, 25 px down blue's shaft.
    out = []
    for i in range(LEARN_FRAMES + CROSS_FRAMES):
        s = min(i, LEARN_FRAMES) / LEARN_FRAMES
        centre = (260.0 + 80.0 * s, 250.0 - 20.0 * math.sin(math.pi * s))
        blue = SyntheticScene(center_px=centre, angle_deg=_toward_pivot_deg(centre),
                              band_rgb=BLUE_RGB)
        if i < LEARN_FRAMES:
            out.append((blue, [blue, SyntheticScene(center_px=(560.0, 420.0), angle_deg=20.0)]))
            continue
        tip = np.asarray(angle_deg_to_direction(-120.0))
        band = np.array([centre[0], centre[1] + 25.0]) + 400.0 * tip
        green = SyntheticScene(center_px=(float(band[0]), float(band[1])), angle_deg=-120.0)
        out.append((blue, [green, blue]))
    return out


def _blue_errors_deg(occlusion: OcclusionConfig) -> tuple[list[float], InstrumentSet]:
    pair = InstrumentSet([(PSM, Estimator(Tracker(GREEN, K))),
                          (PSM2, Estimator(Tracker(BLUE, K)))], occlusion)
    errors = []
    for i, (blue, scenes) in enumerate(_frames()):
        raw = pair.step(i * DT_NS, render_scenes(scenes))[1].estimate.raw
        assert raw.angle_deg is not None
        errors.append(abs((raw.angle_deg - blue.angle_deg + 180.0) % 360.0 - 180.0))
    return errors, pair


def test_a_shaft_fit_off_the_pivot_takes_the_line_to_it():
    errors, pair = _blue_errors_deg(OcclusionConfig())
    without, _ = _blue_errors_deg(OcclusionConfig(pivot_min_frames=10 ** 9))
    # The pivot learnt from the pivoting frames: measured (330, 780), 20 px from the true one
    # 500 px away (the fits' own 0-1.3 deg spread).
    pivot = pair.pivot_px(1)
    assert pivot is not None and abs(pivot[2]) > 0.0
    assert np.hypot(*(pivot[:2] / pivot[2] - PIVOT_PX)) < 40.0
    assert pair.pivot_px(0) is None  # green never moved: its axes meet nowhere
    # Measured: with the pivot 0.0 deg over the crossing; without, green's shaft pulls blue's
    # fit 8.9 deg off in every crossing frame.
    assert max(errors[LEARN_FRAMES:]) < 0.5
    assert min(without[LEARN_FRAMES:]) > 5.0
    # Before the crossing the pivot only replaces fits more than 5 deg off it: none here.
    assert max(errors[:LEARN_FRAMES]) < 1.5
