"""Stereo pairing under reordered and missing images; triangulation on exact synthetic pairs."""
import math

import numpy as np
import pytest
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.core.estimator import Estimator
from tracker_pkg.core.stereo import (axis_to_quat_wxyz, BandView, silhouette_offset_px,
                                     StereoCameras, StereoConfig, StereoError, StereoPairer,
                                     triangulate_band)
from tracker_pkg.core.stereo_estimator import right_tracker, StereoEstimator
from tracker_pkg.core.tracker import Tracker, TrackerConfig

FX, FY, CX, CY = 520.0, 515.0, 320.0, 240.0
BASELINE_M = 0.0055
P_LEFT = np.array([[FX, 0.0, CX, 0.0], [0.0, FY, CY, 0.0], [0.0, 0.0, 1.0, 0.0]])
# A right principal point 2.5 px off the left's: the disparity offset must be handled.
P_RIGHT = np.array([[FX, 0.0, CX - 2.5, -FX * BASELINE_M], [0.0, FY, CY, 0.0],
                    [0.0, 0.0, 1.0, 0.0]])
BAND_LENGTH_M = 0.02


def _cams():
    return StereoCameras.from_projections(P_LEFT, P_RIGHT)


def _views(cams, centre, axis):
    """Return the two exact views of a band at centre with axis (toward the tip)."""
    centre = np.asarray(centre, dtype=float)
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    views = []
    for eye in ('left', 'right'):
        c = cams.project(eye, centre)
        tip = cams.project(eye, centre + 0.003 * axis)
        d = (tip - c) / np.linalg.norm(tip - c)
        caps = tuple(tuple(cams.project(eye, centre + s * 0.5 * BAND_LENGTH_M * axis))
                     for s in (-1.0, 1.0))
        views.append(BandView(tuple(c), tuple(d), caps))
    return views


@pytest.mark.parametrize('centre, axis', [
    ((0.004, -0.006, 0.09), (0.3, 0.8, 0.52)),      # steep in the image
    ((-0.02, 0.01, 0.12), (-0.7, 0.5, -0.5)),       # tip toward the camera
    ((0.0, 0.0, 0.07), (0.2, -0.95, 0.1)),          # almost vertical, pointing up
    ((0.015, 0.012, 0.10), (0.9, 0.35, 0.25)),      # 15-25 deg to the rows
])
def test_triangulation_is_exact_on_consistent_views(centre, axis):
    cams = _cams()
    left, right = _views(cams, centre, axis)
    band = triangulate_band(cams, left, right)
    unit = np.asarray(axis) / np.linalg.norm(axis)
    assert not band.axis_from_ends
    assert np.max(np.abs(np.subtract(band.xyz_m, centre))) < 1e-9
    assert np.max(np.abs(np.subtract(band.axis, unit))) < 1e-9
    assert band.disparity_px == pytest.approx(cams.disparity_px(centre[2]), abs=1e-9)


def test_line_along_the_epipolar_rows_falls_back_to_the_end_points_and_is_flagged():
    cams = _cams()
    centre = np.array([0.01, 0.02, 0.1])
    # y / z constant along the line: its image is a row in both eyes (both planes hold the
    # baseline: they are the same plane).
    axis = np.array([1.0, 0.2, 1.0])
    left, right = _views(cams, centre, axis)
    assert abs(left.direction[1]) < 1e-12 and abs(right.direction[1]) < 1e-12
    band = triangulate_band(cams, left, right)
    assert band.axis_from_ends
    assert band.epipolar_angle_deg < 1e-9
    assert np.max(np.abs(np.subtract(band.xyz_m, centre))) < 1e-9
    assert np.max(np.abs(np.subtract(band.axis, axis / np.linalg.norm(axis)))) < 1e-9


def test_near_epipolar_line_uses_the_end_points_below_the_threshold_only():
    cams = _cams()
    centre = np.array([0.0, 0.0, 0.1])
    axis = np.array([1.0, 0.1, 0.3])               # about 5.7 deg to the rows in the image
    left, right = _views(cams, centre, axis)
    strict = triangulate_band(cams, left, right, StereoConfig(min_epipolar_angle_deg=10.0))
    loose = triangulate_band(cams, left, right, StereoConfig(min_epipolar_angle_deg=2.0))
    assert strict.axis_from_ends and not loose.axis_from_ends
    unit = axis / np.linalg.norm(axis)
    for band in (strict, loose):
        assert np.max(np.abs(np.subtract(band.axis, unit))) < 1e-9
        assert np.max(np.abs(np.subtract(band.xyz_m, centre))) < 1e-9


def test_epipolar_line_without_end_points_keeps_the_depth_and_the_image_direction():
    cams = _cams()
    centre = np.array([0.01, 0.02, 0.1])
    axis = np.array([1.0, 0.2, 1.0])
    left, right = _views(cams, centre, axis)
    left = BandView(left.centre_px, left.direction)
    band = triangulate_band(cams, left, right)
    assert band.axis_from_ends
    assert np.max(np.abs(np.subtract(band.xyz_m, centre))) < 1e-9
    # In the plane of constant depth, along the left image's direction.
    assert abs(band.axis[2]) < 1e-12
    assert band.axis[0] > 0.99


def test_axis_sign_follows_the_left_direction():
    cams = _cams()
    centre, axis = np.array([0.0, 0.01, 0.09]), np.array([0.3, 0.8, 0.52])
    left, right = _views(cams, centre, -axis)
    band = triangulate_band(cams, left, right)
    assert np.dot(band.axis, axis) < -0.999999


def test_point_and_line_disparities_are_fused_by_their_variances():
    """A right centre slid along its line moves the point's disparity, not the line's."""
    cams = _cams()
    centre, axis = np.array([0.0, 0.0, 0.09]), np.array([0.5, 1.0, 0.3])
    left, right = _views(cams, centre, axis)
    d = np.asarray(right.direction)
    slid = BandView(tuple(np.asarray(right.centre_px) + 2.0 * d), right.direction,
                    right.caps_px)
    config = StereoConfig(point_sigma_px=0.3, line_sigma_px=0.1)
    band = triangulate_band(cams, left, slid, config)
    sin_t = abs(left.direction[1]) / math.hypot(*left.direction)
    w_point, w_line = 1.0 / 0.3 ** 2, (sin_t / 0.1) ** 2
    exact = cams.disparity_px(centre[2])
    expected = (w_point * (exact - 2.0 * d[0]) + w_line * exact) / (w_point + w_line)
    assert band.disparity_px == pytest.approx(expected, abs=1e-9)
    assert band.xyz_m[2] == pytest.approx(cams.depth_m(expected), abs=1e-12)
    # The line keeps the axis exact (the planes do not depend on where the point is).
    assert np.max(np.abs(np.subtract(band.axis, axis / np.linalg.norm(axis)))) < 1e-9


def test_camera_info_checks():
    with pytest.raises(StereoError, match='Tx'):
        StereoCameras.from_projections(P_LEFT, P_RIGHT * np.array([1, 1, 1, -1]))
    with pytest.raises(StereoError, match='rectified'):
        bad = P_RIGHT.copy()
        bad[1, 2] += 3.0
        StereoCameras.from_projections(P_LEFT, bad)
    with pytest.raises(StereoError, match='reference'):
        bad = P_LEFT.copy()
        bad[0, 3] = -3.0
        StereoCameras.from_projections(bad, P_RIGHT)
    with pytest.raises(StereoError, match='non-finite'):
        bad = P_RIGHT.copy()
        bad[0, 0] = math.nan
        StereoCameras.from_projections(P_LEFT, bad)
    with pytest.raises(StereoError, match='12 numbers'):
        StereoCameras.from_projections(P_LEFT, [1.0, 2.0])
    cams = _cams()
    assert cams.baseline_m == pytest.approx(BASELINE_M, abs=1e-15)
    assert cams.depth_m(cams.disparity_offset_px()) == math.inf


def test_orientation_x_axis_is_the_shaft():
    for axis in ((0.3, 0.8, 0.52), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0)):
        unit = np.asarray(axis) / np.linalg.norm(axis)
        r = ig.quat_wxyz_to_matrix(axis_to_quat_wxyz(axis))
        assert np.max(np.abs(r[:, 0] - unit)) < 1e-12
        assert np.max(np.abs(r.T @ r - np.eye(3))) < 1e-12
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)


# --- pairing ---------------------------------------------------------------------------------


def _accounted(p, sent):
    c = p.counts
    assert 2 * c.paired + c.unpaired_left + c.unpaired_right + c.dropped_old \
        + c.pending_left + c.pending_right == sent
    return c


def test_pairs_in_order_and_interleaved():
    p = StereoPairer(max_pending=4, max_age_ns=10**9)
    out = []
    for t in range(1, 6):
        out += p.add('left', t, f'L{t}')
        out += p.add('right', t, f'R{t}')
    assert out == [(t, f'L{t}', f'R{t}') for t in range(1, 6)]
    c = _accounted(p, 10)
    assert (c.paired, c.unpaired_left, c.unpaired_right, c.dropped_old) == (5, 0, 0, 0)


def test_one_eye_ahead_within_the_bound_pairs_everything():
    p = StereoPairer(max_pending=4)
    out = []
    for t in range(1, 5):
        out += p.add('left', t, t)
    for t in range(1, 5):
        out += p.add('right', t, -t)
    assert [o[0] for o in out] == [1, 2, 3, 4]
    assert _accounted(p, 8).paired == 4


def test_reordered_within_one_eye_still_pairs():
    p = StereoPairer(max_pending=4)
    out = []
    for eye, t in (('left', 2), ('left', 1), ('right', 1), ('right', 2), ('right', 3),
                   ('left', 3)):
        out += p.add(eye, t, (eye, t))
    assert [o[0] for o in out] == [1, 2, 3]
    assert out[0] == (1, ('left', 1), ('right', 1))
    assert _accounted(p, 6).paired == 3


def test_reordered_across_pairs_drops_the_late_one_counted():
    p = StereoPairer(max_pending=4)
    out = []
    # Pair 2 completes before pair 1's right image arrives: 1 can no longer go out in order.
    for eye, t in (('left', 1), ('left', 2), ('right', 2), ('right', 1), ('left', 3),
                   ('right', 3)):
        out += p.add(eye, t, t)
    assert [o[0] for o in out] == [2, 3]
    c = _accounted(p, 6)
    assert (c.paired, c.unpaired_left, c.unpaired_right, c.dropped_old) == (2, 1, 0, 1)


def test_missing_images_are_counted_and_never_queued_forever():
    p = StereoPairer(max_pending=3, max_age_ns=10**12)
    out = []
    sent = 0
    for t in range(1, 101):
        out += p.add('left', t, t)
        sent += 1
        if t % 10 != 0:                      # every tenth right image is missing
            out += p.add('right', t, t)
            sent += 1
    assert len(out) == 90
    c = _accounted(p, sent)
    # Each lone left image is evicted by the next pair; the last one still waits.
    assert (c.unpaired_left, c.unpaired_right, c.dropped_old) == (9, 0, 0)
    assert (c.pending_left, c.pending_right) == (1, 0)
    p.flush()
    assert _accounted(p, sent).unpaired_left == 10


def test_one_eye_silent_is_bounded_by_the_count():
    p = StereoPairer(max_pending=3, max_age_ns=10**12)
    for t in range(1, 51):
        assert p.add('left', t, t) == []
    c = _accounted(p, 50)
    assert c.pending_left == 3 and c.unpaired_left == 47
    # The right eye comes back: the newest waiting left images pair, none older.
    out = p.add('right', 49, 'r49') + p.add('right', 50, 'r50')
    assert [o[0] for o in out] == [49, 50]
    c = _accounted(p, 52)
    assert c.unpaired_left == 48 and c.pending_left == 0


def test_one_eye_silent_is_bounded_by_the_age():
    p = StereoPairer(max_pending=100, max_age_ns=100)
    for t in range(0, 1000, 10):
        p.add('right', t, t)
    c = _accounted(p, 100)
    # Stamps within 100 ns of the newest (990) wait: 890 .. 990.
    assert c.pending_right == 11 and c.unpaired_right == 89


def test_duplicate_stamp_of_one_eye_replaces_and_counts():
    p = StereoPairer()
    p.add('left', 5, 'first')
    p.add('left', 5, 'second')
    out = p.add('right', 5, 'r')
    assert out == [(5, 'second', 'r')]
    c = _accounted(p, 3)
    assert c.unpaired_left == 1


def test_flush_counts_what_waits():
    p = StereoPairer()
    p.add('left', 1, 1)
    p.add('right', 2, 2)
    assert p.flush() == 2
    c = _accounted(p, 2)
    assert (c.unpaired_left, c.unpaired_right) == (1, 1)


def test_bad_arguments():
    with pytest.raises(ValueError):
        StereoPairer(max_pending=0)
    with pytest.raises(ValueError):
        StereoPairer().add('middle', 1, 1)


BAND_RADIUS_M = 0.0042


def _outline_midpoint_px(p, centre, axis, radius):
    """
    Return the middle of a cylinder's outlines across its axis's image, by ray casting.

    Independent of stereo.silhouette_offset_px: along the normal to the axis's image through
    the centre's image, bisect where the pixel's ray passes the axis at exactly the radius.
    """
    m_inv = np.linalg.inv(p[:, :3])
    cam = -m_inv @ p[:, 3]
    h = p @ np.append(centre, 1.0)
    m = h[:2] / h[2]
    h2 = p @ np.append(centre + 1e-3 * axis, 1.0)
    d = h2[:2] / h2[2] - m
    n = np.array([-d[1], d[0]]) / np.linalg.norm(d)

    def gap(t):
        ray = m_inv @ np.append(m + t * n, 1.0)
        cr = np.cross(ray, axis)
        return abs(float((cam - centre) @ cr)) / np.linalg.norm(cr) - radius

    ends = []
    for sign in (1.0, -1.0):
        lo, hi = 0.0, sign * 200.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if gap(mid) < 0.0 else (lo, mid)
        ends.append(0.5 * (lo + hi))
    return m + 0.5 * (ends[0] + ends[1]) * n


@pytest.mark.parametrize('centre, axis', [
    ((0.004, -0.006, 0.09), (0.3, 0.8, 0.52)),
    ((-0.02, 0.01, 0.12), (-0.7, 0.5, -0.5)),
    ((0.025, 0.015, 0.085), (0.9, 0.35, 0.25)),
])
def test_silhouette_middles_triangulate_exactly_with_the_band_radius(centre, axis):
    """The band's pixels' middle in each eye is off the axis's image: corrected, exact."""
    cams = _cams()
    centre = np.asarray(centre)
    unit = np.asarray(axis) / np.linalg.norm(axis)
    left, right = _views(cams, centre, unit)
    measured = []
    for p, view in ((cams.p_left, left), (cams.p_right, right)):
        mid = _outline_midpoint_px(p, centre, unit, BAND_RADIUS_M)
        measured.append(BandView(tuple(mid), view.direction, view.caps_px))
    naive = triangulate_band(cams, *measured)
    # Uncorrected, the middles give the depth short (0.180, 0.080, 0.093 mm here; about
    # r^2 / z for a shaft across the view): the bias the radius removes.
    assert naive.xyz_m[2] - centre[2] < -5e-5
    band = triangulate_band(cams, *measured,
                            StereoConfig(band_radius_m=BAND_RADIUS_M, silhouette_passes=6))
    assert np.max(np.abs(np.subtract(band.xyz_m, centre))) < 1e-9
    assert np.max(np.abs(np.subtract(band.axis, unit))) < 1e-9
    # The default single pass: within a few micrometres (1.1 um measured on the first case).
    one = triangulate_band(cams, *measured, StereoConfig(band_radius_m=BAND_RADIUS_M))
    assert np.max(np.abs(np.subtract(one.xyz_m, centre))) < 5e-6


def test_silhouette_offset_is_zero_for_a_line_and_inside_the_cylinder():
    cams = _cams()
    axis = np.array([0.3, 0.8, 0.52]) / np.linalg.norm([0.3, 0.8, 0.52])
    centre = np.array([0.004, -0.006, 0.09])
    assert np.max(np.abs(silhouette_offset_px(cams.p_left, centre, axis, 0.0))) < 1e-12
    assert silhouette_offset_px(cams.p_left, centre, axis, 0.2) == (0.0, 0.0)
    # Exact views with no radius stay exact (the default: no correction).
    left, right = _views(cams, centre, axis)
    band = triangulate_band(cams, left, right, StereoConfig(band_radius_m=0.0))
    assert np.max(np.abs(np.subtract(band.xyz_m, centre))) < 1e-9


def test_stereo_estimator_takes_the_band_radius_from_the_tracker():
    cfg = TrackerConfig(band_radius_m=0.005, shaft_radius_m=0.004)
    est = StereoEstimator(Estimator(Tracker(cfg)), right_tracker(cfg), _cams())
    assert est.config.band_radius_m == 0.005
    own = StereoEstimator(Estimator(Tracker(cfg)), right_tracker(cfg), _cams(),
                          StereoConfig(band_radius_m=0.0))
    assert own.config.band_radius_m == 0.0
