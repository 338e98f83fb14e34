"""The default scenario exercises the tracker: wide sweep, wide angle range, band in view."""
import math

import numpy as np
import pytest
from sim_pkg.scenario import load_scenario
from sim_pkg.scene_generator import BAND_LENGTH_M, SHAFT_RADIUS_M, TISSUE_TOP_Z_M
from sim_pkg.simulator import Simulator


def _image_angle_deg(dx, dy):
    # convention of tracker_pkg/core/image_geometry.py: from image +y, positive toward -x
    return math.degrees(math.atan2(-dx, dy))


@pytest.mark.parametrize('seed', [None, 7])
def test_default_scenario_sweeps_the_image_with_the_band_in_view(seed):
    sc = load_scenario()
    if seed is not None:
        sc = sc.with_overrides(seed=seed)
    sim = Simulator(sc, render=False)
    w, h = sc.camera.width, sc.camera.height
    ring = [np.array([0.0, math.cos(a), math.sin(a)]) * SHAFT_RADIUS_M
            for a in np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)]
    band_points = [np.array([s * BAND_LENGTH_M / 2.0, 0.0, 0.0]) + r
                   for s in (-1.0, 1.0) for r in ring]  # in the marker frame (x = shaft)
    uv, angles = [], []
    n = sim.frames_for_duration(sc.duration_s)
    assert n == round(sc.duration_s * sc.camera.rate_hz)
    for _ in range(n):
        sim.step()
        t = sim.site_in_camera('PSM1_marker')
        p = sim.K @ t[:3, 3]
        centre = p[:2] / p[2]
        q = sim.K @ (t[:3, 3] + 0.005 * t[:3, 0])
        d = q[:2] / q[2] - centre
        uv.append(centre)
        angles.append(_image_angle_deg(d[0], d[1]))
        for bp in band_points:
            c = t[:3, :3] @ bp + t[:3, 3]
            assert c[2] > 0.02
            pu, pv = (sim.K @ c)[:2] / c[2]
            inside = 0.0 <= pu <= w - 1 and 0.0 <= pv <= h - 1
            assert inside, f'band leaves the view at frame {sim.frame_index}'
        assert sim.site_pose('PSM1_tool_tip')[2, 3] > TISSUE_TOP_Z_M
    uv = np.array(uv)
    unwrapped = np.degrees(np.unwrap(np.radians(angles)))
    assert np.ptp(uv[:, 0]) >= 0.5 * w
    assert np.ptp(uv[:, 1]) >= 0.4 * h
    assert np.ptp(unwrapped) >= 120.0
    # measured motion has no acceleration jumps either: second differences of the image
    # position change smoothly (largest step far below the largest acceleration)
    acc = np.diff(uv, n=2, axis=0)
    assert np.abs(np.diff(acc, axis=0)).max() < 0.5 * np.abs(acc).max()
