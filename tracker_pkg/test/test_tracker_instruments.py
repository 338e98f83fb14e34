"""Two instruments in one frame: identities under crossing and full occlusion, shared HSV."""
from __future__ import annotations

import math

from common_pkg.contract import DEFAULT_BAND_RGB, DEFAULT_BAND_RGB_PSM2, PSM, PSM2
import numpy as np
import pytest
from tracker_pkg.core.estimator import Estimator, LOST, PREDICTED, TRACKED
from tracker_pkg.core.instruments import (band_hsv_for_rgb, body_contains, check_distinct_colours,
                                          FrameHsv, hsv_ranges_overlap, InstrumentSet, merge_boxes)
from tracker_pkg.core.segmentation import HsvRange, rgb_to_hsv, threshold_hsv
from tracker_pkg.core.synthetic_scene import BAND_RGB, render_scenes, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig

K = np.array([[415.7, 0.0, 319.5], [0.0, 415.7, 239.5], [0.0, 0.0, 1.0]])
BLUE_RGB = (20, 70, 230)   # the second band, inside band_hsv_for_rgb(DEFAULT_BAND_RGB_PSM2)
DT_NS = 33_333_333
GREEN = TrackerConfig(centre_model='centroid')  # flat synthetic bands
BLUE = GREEN.with_changes(band_hsv=band_hsv_for_rgb(DEFAULT_BAND_RGB_PSM2))


def _pair() -> InstrumentSet:
    return InstrumentSet([(PSM, Estimator(Tracker(GREEN, K))),
                          (PSM2, Estimator(Tracker(BLUE, K)))])


def _run(frames: list[tuple[SyntheticScene, SyntheticScene]]):
    """Track (green behind, blue in front) scene pairs; return each frame's two estimates."""
    pair = _pair()
    return [pair.step(i * DT_NS, render_scenes([a, b])) for i, (a, b) in enumerate(frames)]


def _green_px(scene_a: SyntheticScene, scene_b: SyntheticScene) -> int:
    """Return how many pixels of the green band are visible in the composite frame."""
    mask = threshold_hsv(rgb_to_hsv(render_scenes([scene_a, scene_b])), GREEN.band_hsv)
    return int(np.count_nonzero(mask))


def _dist(e, scene: SyntheticScene) -> float:
    u, v, _ = e.estimate.pose_uv_angle
    return math.hypot(u - scene.center_px[0], v - scene.center_px[1])


def test_synthetic_colours_fall_in_their_own_window_only():
    green, blue = GREEN.band_hsv, BLUE.band_hsv
    for rgb, inside, outside in ((BAND_RGB, green, blue), (BLUE_RGB, blue, green)):
        hsv = rgb_to_hsv(np.array([[rgb]], np.uint8))
        assert threshold_hsv(hsv, inside)[0, 0] == 255
        assert threshold_hsv(hsv, outside)[0, 0] == 0


def test_crossing_keeps_each_identity():
    # Green moves right, blue (in front) moves left along the same row: the bands cross at
    # x = 320 (frames 14-16), blue's band and then its shaft passing over green's band.
    frames = [(SyntheticScene(center_px=(236.0 + 6 * i, 240.0), angle_deg=30.0),
               SyntheticScene(center_px=(404.0 - 6 * i, 244.0), angle_deg=-30.0,
                              band_rgb=BLUE_RGB)) for i in range(30)]
    answers = _run(frames)
    errors = {PSM: [], PSM2: []}
    for (a, b), (ea, eb) in zip(frames, answers):
        assert (ea.name, eb.name) == (PSM, PSM2)
        for e, own, other in ((ea, a, b), (eb, b, a)):
            if e.estimate.pose_uv_angle is None:
                continue
            errors[e.name].append(_dist(e, own))
            # A swap puts the estimate on the other band: never, wherever the two are apart.
            apart = math.dist(own.center_px, other.center_px)
            if apart > 12.0:
                assert _dist(e, own) < _dist(e, other), (e.name, e.estimate.status)
    # Both tracked all the way but for the crossing itself (measured: green lost on frames
    # 14-15 while blue's band covers it, 1.7 px off on its first frame back, 0.0 elsewhere;
    # blue on every frame, 0.1 px at most).
    assert len(errors[PSM]) >= 26 and len(errors[PSM2]) == 30
    assert max(errors[PSM]) < 3.5 and max(errors[PSM2]) < 1.0
    assert np.median(errors[PSM] + errors[PSM2]) < 0.2


def _occlusion_frames() -> list[tuple[SyntheticScene, SyntheticScene]]:
    # Green lies still, horizontal; blue's wider shaft (nearer the camera) sweeps down over it:
    # green's band is partly, then fully, then partly hidden, then whole again.
    green = SyntheticScene(center_px=(330.0, 240.0), angle_deg=90.0)
    return [(green, SyntheticScene(center_px=(250.0, 150.0 + 4 * i), angle_deg=90.0,
                                   shaft_width_px=30.0, band_rgb=BLUE_RGB))
            for i in range(46)]


def test_full_occlusion_reports_the_hidden_instrument_lost():
    frames = _occlusion_frames()
    answers = _run(frames)
    visible = [_green_px(a, b) for a, b in frames]
    hidden = [i for i, n in enumerate(visible) if n == 0]
    assert len(hidden) == 4          # the scene does hide the band (frames 21-24)
    for i in hidden:
        green = answers[i][0].estimate
        # No pose, status lost: never a prediction of a band that is behind the other.
        assert green.pose_uv_angle is None and green.status == LOST, i
    # The track ends (measured: on frame 20, 82 px of the band left) because the other is in
    # front, not after the filter's coasting frames.
    first_lost = next(i for i, (ea, _) in enumerate(answers) if ea.estimate.status == LOST)
    assert first_lost <= hidden[0]
    assert 'hidden: PSM2 in front' in answers[first_lost][0].estimate.refused_reason
    for (a, b), (ea, eb) in zip(frames, answers):
        # The front instrument is tracked throughout, on its own band.
        assert eb.estimate.status == TRACKED and _dist(eb, b) < 2.0
        if ea.estimate.pose_uv_angle is not None:
            assert _dist(ea, a) < _dist(ea, b)
    # Green is back: tracked within 3 frames of its band being whole again, on its truth.
    whole = visible[0]
    back = next(i for i in range(hidden[-1], len(frames)) if visible[i] >= 0.98 * whole)
    again = [i for i in range(back, len(frames)) if answers[i][0].estimate.status == TRACKED]
    assert again and again[0] - back <= 3
    assert all(_dist(answers[i][0], frames[i][0]) < 2.0 for i in again)


def test_without_the_other_instrument_a_hidden_band_coasts():
    # The rule above is the instrument set's: the green estimator alone predicts through the
    # first hidden frames (what the set turns into lost).
    frames = _occlusion_frames()
    alone = Estimator(Tracker(GREEN, K))
    statuses = [alone.step(i * DT_NS, render_scenes([a, b])).status
                for i, (a, b) in enumerate(frames)]
    hidden = [i for i, (a, b) in enumerate(frames) if _green_px(a, b) == 0]
    assert statuses[hidden[0]] == PREDICTED


def test_one_instrument_is_exactly_the_estimator():
    frames = [render_scenes([SyntheticScene(center_px=(200.0 + 5 * i, 200.0 + 2 * i),
                                            angle_deg=20.0 + i)]) for i in range(20)]
    single = InstrumentSet([(PSM, Estimator(Tracker(GREEN, K)))])
    alone = Estimator(Tracker(GREEN, K))
    for i, f in enumerate(frames):
        [got] = single.step(i * DT_NS, f)
        want = alone.step(i * DT_NS, f)
        assert got.estimate.pose_uv_angle == want.pose_uv_angle
        assert got.estimate.status == want.status
        assert got.estimate.covariance_6x6 == want.covariance_6x6


def test_shared_hsv_regions_equal_their_own_conversion_and_convert_once():
    rgb = render_scenes([SyntheticScene(center_px=(300.0, 200.0)),
                         SyntheticScene(center_px=(330.0, 230.0), band_rgb=BLUE_RGB)])
    hsv = FrameHsv(rgb)
    hsv.prepare([(250, 150, 350, 250), (280, 180, 400, 300)])   # overlapping: one union
    assert hsv.conversions == 1
    for box in ((250, 150, 350, 250), (280, 180, 400, 300), (260, 160, 270, 170)):
        x0, y0, x1, y1 = box
        assert np.array_equal(hsv.region(*box), rgb_to_hsv(rgb[y0:y1, x0:x1]))
    assert hsv.conversions == 1
    hsv.region(0, 0, 640, 480)
    assert hsv.conversions == 2 and np.array_equal(hsv.region(10, 10, 20, 20),
                                                   rgb_to_hsv(rgb[10:20, 10:20]))
    assert merge_boxes([(0, 0, 10, 10), (20, 20, 30, 30), (5, 5, 25, 25)]) == [(0, 0, 30, 30)]


def test_two_instruments_convert_each_frame_once_when_near():
    pair = _pair()
    for i in range(10):
        pair.step(i * DT_NS, render_scenes([
            SyntheticScene(center_px=(300.0 + i, 240.0)),
            SyntheticScene(center_px=(340.0 + i, 250.0), angle_deg=-40.0, band_rgb=BLUE_RGB)]))
        if i == 0:
            assert pair.last_hsv_conversions == 1     # both search the full frame: once
    assert pair.last_hsv_conversions == 1             # overlapping regions: one union


def test_colour_windows_must_not_overlap():
    green = GREEN.band_hsv
    blue = band_hsv_for_rgb(DEFAULT_BAND_RGB_PSM2)
    assert not hsv_ranges_overlap(green, blue)
    assert check_distinct_colours([(PSM, green), (PSM2, blue)]) is None
    teal = HsvRange(80, 105, 90, 255, 40, 255)
    assert check_distinct_colours([(PSM, green), (PSM2, teal)]) == (PSM, PSM2)
    red = HsvRange(170, 10, 90, 255, 40, 255)                   # wraps through 0
    assert hsv_ranges_overlap(red, HsvRange(5, 20))
    assert not hsv_ranges_overlap(red, HsvRange(11, 169))
    # Same hues, disjoint saturations: distinct.
    assert not hsv_ranges_overlap(HsvRange(40, 85, 0, 80), HsvRange(40, 85, 90, 255))
    with pytest.raises(ValueError, match='too grey'):
        band_hsv_for_rgb((0.5, 0.5, 0.55))
    assert band_hsv_for_rgb(DEFAULT_BAND_RGB).contains_hue(64)


def test_body_region_covers_shaft_and_wrist_not_beside():
    pair = _pair()
    [_, blue] = pair.step(0, render_scenes([
        SyntheticScene(center_px=(100.0, 100.0)),
        SyntheticScene(center_px=(320.0, 240.0), angle_deg=90.0, band_rgb=BLUE_RGB)]))
    raw = blue.estimate.raw
    assert raw.found
    assert body_contains(raw, (500.0, 242.0))       # on the shaft, far behind the band
    assert body_contains(raw, (280.0, 240.0))       # the wrist, ahead of the band
    assert not body_contains(raw, (320.0, 300.0))   # beside it
    assert not body_contains(raw, (150.0, 240.0))   # far beyond the tip
