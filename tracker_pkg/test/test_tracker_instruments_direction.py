"""Two instruments: the other's shaft out of the shaft fit, and a band's direction on entry."""
from __future__ import annotations

import math

from common_pkg.contract import DEFAULT_BAND_RGB_PSM2, PSM, PSM2
import numpy as np
from tracker_pkg.core.estimator import Estimator
from tracker_pkg.core.image_geometry import angle_deg_to_direction
from tracker_pkg.core.instruments import (band_hsv_for_rgb, body_mask, InstrumentSet,
                                          lost_in_most_frames, shaft_side_cue)
from tracker_pkg.core.synthetic_scene import render_scenes, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig, TrackResult

K = np.array([[415.7, 0.0, 319.5], [0.0, 415.7, 239.5], [0.0, 0.0, 1.0]])
BLUE_RGB = (20, 70, 230)
DT_NS = 33_333_333
GREEN = TrackerConfig(centre_model='centroid')
BLUE = GREEN.with_changes(band_hsv=band_hsv_for_rgb(DEFAULT_BAND_RGB_PSM2))


def _pair() -> InstrumentSet:
    return InstrumentSet([(PSM, Estimator(Tracker(GREEN, K))),
                          (PSM2, Estimator(Tracker(BLUE, K)))])


def _angle_error_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def _beside_frames() -> list[tuple[SyntheticScene, SyntheticScene]]:
    # Green points down the image, still; blue's shaft runs past green's band at a slant,
    # its edge 4-10 px from green's band: inside the disc the shaft fit searches.
    return [(SyntheticScene(center_px=(300.0, 240.0), angle_deg=0.0),
             SyntheticScene(center_px=(352.0 + 0.2 * i, 150.0), angle_deg=-165.0,
                            band_rgb=BLUE_RGB)) for i in range(20)]


def test_the_other_shaft_is_kept_out_of_the_shaft_fit():
    frames = _beside_frames()
    pair = _pair()
    alone = Estimator(Tracker(GREEN, K))
    both_err, alone_err = [], []
    for i, (a, b) in enumerate(frames):
        rgb = render_scenes([a, b])
        green = pair.step(i * DT_NS, rgb)[0].estimate
        lone = alone.step(i * DT_NS, rgb)
        both_err.append(_angle_error_deg(green.raw.angle_deg, a.angle_deg))
        alone_err.append(_angle_error_deg(lone.raw.angle_deg, a.angle_deg))
    # Measured: with the other instrument's body masked 0.0 deg from the second frame (on the
    # first, before blue is found, 3.2 deg as alone); the green tracker alone fits both
    # shafts, 1.8 deg off in the median, 3.2 at most (the test's contrast).
    assert max(both_err[1:]) < 0.5
    assert np.median(alone_err) > 1.0


def _entering(angle_deg: float, centre_px: tuple[float, float]) -> list[np.ndarray]:
    # Blue's band enters at the image border with its tip outside the picture (no tip-side
    # cue), its shaft across the image; green elsewhere, still.
    green = SyntheticScene(center_px=(420.0, 360.0), angle_deg=10.0)
    return [render_scenes([green, SyntheticScene(center_px=(centre_px[0] + 2.0 * i,
                                                            centre_px[1]),
                                                 angle_deg=angle_deg, band_rgb=BLUE_RGB)])
            for i in range(10)]


def test_a_band_entering_tip_first_takes_the_shaft_side():
    # Tip up-left and tip up-right (the old default, pointing down the image, is 180 deg off
    # for the first and about 150 deg for the second).
    for angle_deg, centre in ((120.0, (8.0, 200.0)), (-120.0, (632.0, 200.0))):
        if centre[0] > 320.0:
            frames = [render_scenes([
                SyntheticScene(center_px=(200.0, 360.0), angle_deg=10.0),
                SyntheticScene(center_px=(centre[0] - 2.0 * i, centre[1]),
                               angle_deg=angle_deg, band_rgb=BLUE_RGB)]) for i in range(10)]
        else:
            frames = _entering(angle_deg, centre)
        pair = _pair()
        raw_errors, pose_errors = [], []
        for i, rgb in enumerate(frames):
            blue = pair.step(i * DT_NS, rgb)[1].estimate
            if blue.raw.found:
                raw_errors.append(_angle_error_deg(blue.raw.angle_deg, angle_deg))
            if blue.pose_uv_angle is not None:
                pose_errors.append(_angle_error_deg(blue.pose_uv_angle[2], angle_deg))
        # Measured: the band found on every frame, 5.0 deg off at most while the border cuts
        # it (the estimator gives no pose then) and 0.1 deg once whole (a pose on the last 3).
        assert len(raw_errors) == len(frames) and max(raw_errors) < 8.0, (angle_deg, raw_errors)
        assert len(pose_errors) >= 2 and max(pose_errors) < 1.0, (angle_deg, pose_errors)


def test_the_shaft_side_cue_decides_only_on_clear_evidence():
    scene = SyntheticScene(center_px=(320.0, 240.0), angle_deg=30.0)
    rgb = render_scenes([scene])
    axis = angle_deg_to_direction(30.0)
    extent = (-20.0, 20.0)
    # The shaft lies on the -axis side: +axis is the tip.
    assert shaft_side_cue(rgb, scene.center_px, axis, extent, 14.0) > 0.0
    assert shaft_side_cue(rgb, scene.center_px, (-axis[0], -axis[1]), extent, 14.0) < 0.0
    # Grey on both sides (a shaft-coloured background): undecided.
    grey = render_scenes([SyntheticScene(center_px=(320.0, 240.0), angle_deg=30.0,
                                         background_rgb=(150, 150, 155))])
    assert math.isnan(shaft_side_cue(grey, scene.center_px, axis, extent, 14.0))
    # Another instrument's body near the probes: its shaft may be what they see.
    other = TrackResult(found=True, band_centroid_px=(320.0, 300.0), direction=(1.0, 0.0),
                        band_corners_px=np.array([[300.0, 293.0], [340.0, 293.0],
                                                  [340.0, 307.0], [300.0, 307.0]]))
    assert math.isnan(shaft_side_cue(rgb, scene.center_px, axis, extent, 14.0, [other]))


def test_an_undecided_direction_gives_no_pose():
    # A band cut by the border (no tip cue) on a shaft-grey background (no shaft side): the
    # tracker refuses the frame rather than guess a sign.
    rgb = render_scenes([SyntheticScene(center_px=(8.0, 200.0), angle_deg=120.0,
                                        background_rgb=(150, 150, 155))])
    tracker = Tracker(GREEN, K)
    assert tracker.track(rgb).found  # one instrument: the default sign, as always
    tracker = Tracker(GREEN, K)
    tracker.direction_fallback = lambda *_: math.nan
    raw = tracker.track(rgb)
    assert not raw.found and raw.reason.startswith('direction undecided')


def test_body_mask_covers_the_shaft_behind_the_band():
    raw = TrackResult(found=True, band_centroid_px=(100.0, 100.0), direction=(0.0, 1.0),
                      band_corners_px=np.array([[93.0, 80.0], [107.0, 80.0], [107.0, 120.0],
                                                [93.0, 120.0]]))
    mask = body_mask([raw], (0, 0, 200, 260), 1.0, 3.0)
    assert mask is not None
    # The shaft behind, the wrist ahead (2.5 band lengths); not beside it, not beyond the jaws.
    assert mask[10, 100] == 255 and mask[150, 100] == 255
    assert mask[100, 130] == 0 and mask[240, 100] == 0
    assert body_mask([TrackResult(found=False)], (0, 0, 200, 200), 1.0, 3.0) is None


def test_lost_in_most_frames_is_judged_per_instrument():
    assert lost_in_most_frames({PSM: 10, PSM2: 60}, 100) == [PSM2]
    assert lost_in_most_frames({PSM: 50, PSM2: 50}, 100) == []
    assert lost_in_most_frames({PSM: 0}, 0) == []
