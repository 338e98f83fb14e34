"""The mono 3D estimate: depth and tilt under the cylinder model, exact and on rendered frames."""
import math

import numpy as np
import pytest
from tracker_pkg.core.mono_3d import cylinder_depth_m, mono_3d, silhouette_scale
from tracker_pkg.core.tracker import Tracker, TrackerConfig

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
R_M = 0.0042


def _project(p):
    h = K @ p
    return h[:2] / h[2]


def _silhouette_half_width_px(centre, axis):
    """Return the apparent half-width of a cylinder at centre, across its image line."""
    axis = axis / np.linalg.norm(axis)
    # The silhouette generators through the points at R from the axis, perpendicular to the
    # axis and to the line of sight (first order: the tangent planes' points).
    n = np.cross(axis, centre)
    n /= np.linalg.norm(n)
    c = _project(centre)
    d = _project(centre + 1e-4 * axis) - c
    normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    half = [(_project(centre + s * R_M * n) - c) @ normal for s in (1.0, -1.0)]
    return 0.5 * (abs(half[0]) + abs(half[1])), c, d


def test_at_the_image_centre_the_depth_is_f_r_over_r():
    k_inv = np.linalg.inv(K)
    assert silhouette_scale(k_inv, (320.0, 240.0), (1.0, 0.0)) == pytest.approx(1 / 500, 1e-15)
    assert cylinder_depth_m(k_inv, (320.0, 240.0), (0.0, 1.0), 21.0, R_M) == pytest.approx(
        500.0 * R_M / 21.0, rel=1e-14)


@pytest.mark.parametrize('centre, axis', [
    ((0.03, 0.025, 0.09), (0.0, 0.3, 1.0)),     # off the centre, width measured radially
    ((-0.035, 0.02, 0.1), (0.6, 0.6, 0.5)),
    ((0.0, -0.03, 0.08), (1.0, 0.0, -0.4)),
])
def test_off_centre_depth_follows_the_silhouette(centre, axis):
    """The perspective depth recovers z where f R / r is off by up to 1 - cos(alpha)."""
    centre = np.asarray(centre)
    r_px, c, d = _silhouette_half_width_px(centre, np.asarray(axis, dtype=float))
    z = cylinder_depth_m(np.linalg.inv(K), c, d, r_px, R_M)
    plain = K[0, 0] * R_M / r_px
    # First order in R / z (0.05): measured 0.018 % .. 0.033 % short; f R / r 4.2 % .. 6.3 %.
    assert z == pytest.approx(centre[2], rel=1e-3)
    assert abs(plain - centre[2]) > 5 * abs(z - centre[2])


def test_caps_give_the_axis_and_its_tilt():
    centre = np.array([0.01, -0.005, 0.09])
    axis = np.array([0.4, 0.7, 0.45])
    axis /= np.linalg.norm(axis)
    caps, radii = [], []
    for s in (-1.0, 1.0):
        p = centre + s * 0.01 * axis
        r_px, c, _ = _silhouette_half_width_px(p, axis)
        caps.append(tuple(c))
        radii.append(r_px)
    d = _project(centre + 1e-3 * axis) - _project(centre)
    est = mono_3d(K, _project(centre), d, 1.0, R_M, caps, radii)
    # The caps' depths to first order in R / z: measured 0.0016 deg and 0.003 mm off.
    assert math.degrees(math.acos(np.dot(est.axis, axis))) < 0.01
    assert est.tilt_deg == pytest.approx(math.degrees(math.asin(axis[2])), abs=0.01)
    assert np.linalg.norm(np.subtract(est.xyz_m, centre)) < 0.01e-3
    flipped = mono_3d(K, _project(centre), -d, 1.0, R_M, caps, radii)
    assert np.dot(flipped.axis, axis) < -0.99


def test_cylinder_depth_beats_the_width_alone_on_rendered_frames(sim_sweep):
    errors = {}
    for source in ('band_width', 'cylinder'):
        tracker = Tracker(TrackerConfig(depth_source=source))
        e, tilt = [], []
        for f in sim_sweep:
            tracker.reset()
            tracker.set_camera_matrix(f.k)
            r = tracker.track(f.rgb)
            e.append(np.linalg.norm(np.subtract(r.xyz_m, f.xyz_m)) * 1e3)
            if r.axis_xyz is not None:
                tilt.append(math.degrees(math.acos(min(1.0, np.dot(r.axis_xyz, f.axis)))))
        errors[source] = (float(np.sqrt(np.mean(np.square(e)))), tilt)
    rmse_width, _ = errors['band_width']
    rmse_cyl, axis_err = errors['cylinder']
    print(f'3D RMSE: band_width {rmse_width:.2f} mm, cylinder {rmse_cyl:.2f} mm; axis error '
          f'RMSE {np.sqrt(np.mean(np.square(axis_err))):.2f} deg, max {max(axis_err):.2f}')
    # Measured on these 48 frames: band_width 3.22 mm, cylinder 1.35 mm; axis RMSE 1.77 deg,
    # max 4.6 deg. Thresholds: the 2 mm target, the ratio (0.42) at 0.6, axis 2x.
    assert len(axis_err) == len(sim_sweep)
    assert rmse_cyl < 0.6 * rmse_width
    assert rmse_cyl < 2.0
    assert np.sqrt(np.mean(np.square(axis_err))) < 3.5
