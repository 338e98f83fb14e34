"""The plain-float triangulation against a numpy reference of the same geometry, on noisy pairs."""
import math

import numpy as np
import pytest
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.core.stereo import (axis_to_quat_wxyz, BandView, image_line, line_plane,
                                     silhouette_offset_px, StereoCameras, StereoConfig,
                                     triangulate_band)

FX, FY, CX, CY = 520.0, 515.0, 320.0, 240.0
BASELINE_M = 0.0055
P_LEFT = np.array([[FX, 0.0, CX, 0.0], [0.0, FY, CY, 0.0], [0.0, 0.0, 1.0, 0.0]])
# A skewed K and a right principal point off the left's: every term of P is exercised.
P_SKEWED = np.array([[FX, 0.7, CX, 0.0], [0.0, FY, CY, 0.0], [0.0, 0.0, 1.0, 0.0]])
BAND_RADIUS_M = 0.0042
# The largest difference seen against the reference over these pairs: 2.6e-13 (px, m).
EXACT = 1e-9


def _right(p_left):
    p = p_left.copy()
    p[0, 2] -= 2.5
    p[0, 3] = -FX * BASELINE_M
    return p


def _reference_axis_images(cams, left, right, config):
    """Triangulate as stereo._triangulate_axis_images, with numpy's vectors and matrices."""
    theta = math.degrees(math.atan2(abs(left.direction[1]), abs(left.direction[0])))
    sin_t = math.sin(math.radians(theta))
    u_l, v_l = left.centre_px
    weights = np.array([1.0 / config.point_sigma_px ** 2, 0.0])
    values = np.array([u_l - right.centre_px[0], 0.0])
    if abs(right.direction[1]) >= 1e-12 and sin_t > 0.0:
        t = (v_l - right.centre_px[1]) / right.direction[1]
        weights[1] = (sin_t / config.line_sigma_px) ** 2
        values[1] = u_l - (right.centre_px[0] + t * right.direction[0])
    disparity = float(weights @ values / weights.sum())
    d = disparity - (cams.p_left[0, 2] - cams.p_right[0, 2])
    assert d > 0.0
    depth = -cams.p_right[0, 3] / d
    k_inv = np.linalg.inv(cams.p_left[:, :3])

    def ray(uv, z):
        return z * (k_inv @ np.array([uv[0], uv[1], 1.0]))

    centre = ray(left.centre_px, depth)
    from_ends = theta < config.min_epipolar_angle_deg
    axis = None
    if not from_ends:
        axis = np.cross(line_plane(cams.p_left, image_line(left.centre_px, left.direction))[:3],
                        line_plane(cams.p_right, image_line(right.centre_px,
                                                            right.direction))[:3])
        axis = axis / np.linalg.norm(axis)
    if axis is None and left.caps_px is not None:
        ends = [ray(cl, -cams.p_right[0, 3] / (cl[0] - cr[0] - cams.p_left[0, 2]
                                               + cams.p_right[0, 2]))
                for cl, cr in zip(left.caps_px, right.caps_px)]
        axis = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    if axis is None:
        step = ray(np.add(left.centre_px, left.direction), depth)
        axis = (step - centre) / np.linalg.norm(step - centre)
    if (cams.project('left', centre + 1e-3 * depth * axis) - (u_l, v_l)) @ left.direction < 0:
        axis = -axis
    return centre, axis, disparity, theta, from_ends


def _reference(cams, left, right, config):
    """Return the reference's (xyz, axis, disparity, theta, from_ends), silhouettes corrected."""
    out = _reference_axis_images(cams, left, right, config)
    for _ in range(config.silhouette_passes if config.band_radius_m else 0):
        views = []
        for p, view in ((cams.p_left, left), (cams.p_right, right)):
            off = silhouette_offset_px(p, out[0], out[1], config.band_radius_m)
            views.append(BandView(tuple(np.subtract(view.centre_px, off)), view.direction,
                                  view.caps_px))
        out = _reference_axis_images(cams, *views, config)
    return out


def _noisy_pairs(cams, n, seed):
    """Return n pairs of noisy views (centre, direction, caps) of random bands."""
    rng = np.random.default_rng(seed)
    pairs = []
    for i in range(n):
        centre = np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.015, 0.015),
                           rng.uniform(0.06, 0.14)])
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        views = []
        for eye in ('left', 'right'):
            c = cams.project(eye, centre) + rng.normal(scale=0.3, size=2)
            d = cams.project(eye, centre + 0.003 * axis) - cams.project(eye, centre)
            d = d / np.linalg.norm(d) + rng.normal(scale=0.02, size=2)
            d /= np.linalg.norm(d)
            caps = None if i % 3 == 0 else tuple(
                tuple(float(x) for x in cams.project(eye, centre + s * 0.01 * axis)
                      + rng.normal(scale=0.3, size=2)) for s in (-1.0, 1.0))
            views.append(BandView((float(c[0]), float(c[1])), (float(d[0]), float(d[1])),
                                  caps))
        pairs.append(views)
    return pairs


@pytest.mark.parametrize('p_left', [P_LEFT, P_SKEWED], ids=['rectified', 'skewed'])
@pytest.mark.parametrize('config', [
    StereoConfig(),
    StereoConfig(band_radius_m=BAND_RADIUS_M),
    StereoConfig(band_radius_m=BAND_RADIUS_M, silhouette_passes=4),
    StereoConfig(band_radius_m=BAND_RADIUS_M, min_epipolar_angle_deg=40.0),
], ids=['no_radius', 'one_pass', 'four_passes', 'ends_fallback'])
def test_plain_float_triangulation_matches_the_numpy_reference(p_left, config):
    cams = StereoCameras.from_projections(p_left, _right(p_left))
    from_ends = 0
    for left, right in _noisy_pairs(cams, 60, seed=7):
        band = triangulate_band(cams, left, right, config)
        xyz, axis, disparity, theta, ends = _reference(cams, left, right, config)
        assert np.max(np.abs(np.subtract(band.xyz_m, xyz))) < EXACT
        assert np.max(np.abs(np.subtract(band.axis, axis))) < EXACT
        assert band.disparity_px == pytest.approx(disparity, abs=EXACT)
        assert band.epipolar_angle_deg == pytest.approx(theta, abs=EXACT)
        assert band.axis_from_ends == ends
        assert all(type(c) is float for c in (*band.xyz_m, *band.axis, band.disparity_px))
        from_ends += ends
    if config.min_epipolar_angle_deg > 30.0:
        # Both paths are taken: the planes' and the fallback's (with caps and without).
        assert 0 < from_ends < 60


def test_plain_float_quaternion_matches_image_geometry():
    rng = np.random.default_rng(3)
    axes = [rng.normal(size=3) for _ in range(200)] + [
        (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0),
        (1e-12, 0.0, -1.0)]
    for axis in axes:
        x = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        q = axis_to_quat_wxyz(axis)
        rot = ig.quat_wxyz_to_matrix(q)
        assert np.max(np.abs(rot[:, 0] - x)) < EXACT
        assert abs(rot[2, 1]) < EXACT                     # y is perpendicular to optical z
        assert q[0] >= 0.0
        assert np.max(np.abs(np.subtract(q, ig.matrix_to_quat_wxyz(rot)))) < EXACT


def test_camera_constants_are_the_projections():
    cams = StereoCameras.from_projections(P_SKEWED, _right(P_SKEWED))
    assert cams.rows_left == tuple(tuple(r) for r in P_SKEWED.tolist())
    assert cams.rows_right == tuple(tuple(r) for r in _right(P_SKEWED).tolist())
    xyz = cams.left_ray_xyz(400.25, 100.5, 0.08)
    assert np.max(np.abs(cams.project('left', xyz) - (400.25, 100.5))) < 1e-9
    assert xyz[2] == 0.08
    assert cams.disparity_px(cams.depth_m(31.5)) == pytest.approx(31.5, abs=1e-12)
