"""
The bimanual_suture preset: its trajectories, and its events counted on the rendered masks.

The events the two-arm tracker must survive, each counted in frames of the built-in scenario
(every frame of its 20 s at 30 Hz, the masks at half size): the instruments cross in the image
(the bands' left-right order swaps while both are in view), one band is partly and then fully
hidden behind the other instrument, and each band leaves the view and comes back.
"""
from dataclasses import replace

import numpy as np
import pytest
from sim_pkg import dh
from sim_pkg.bimanual import bimanual_suture_trajectories, BimanualSutureParams
from sim_pkg.marker_mask import HIDDEN, VISIBLE
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import Simulator

LIMITS_LO = np.r_[dh.PSM.lower, dh.PSM_JAW_LIMITS[0]]
LIMITS_HI = np.r_[dh.PSM.upper, dh.PSM_JAW_LIMITS[1]]
ARMS = ('PSM1', 'PSM2')


def _accel(traj, t, h=1e-5):
    return (traj(t + h) - 2.0 * traj(t) + traj(t - h)) / (h * h)


def test_both_arms_start_at_rest_stay_in_their_limits_and_are_c2():
    trajectories = bimanual_suture_trajectories(BimanualSutureParams(), 1)
    assert set(trajectories) == set(ARMS)
    for traj in trajectories.values():
        h = 1e-4
        assert np.abs((traj(h) - traj(0.0)) / h).max() < 1e-3
        q = traj(np.linspace(0.0, 40.0, 8001))
        assert np.all(q >= LIMITS_LO) and np.all(q <= LIMITS_HI)
        steps = []
        for dt in (1e-3, 1e-4):  # a jump in acceleration keeps its size at finer sampling
            t = np.arange(0.01, 40.0, dt)
            steps.append(np.abs(np.diff(_accel(traj, t), axis=0)).max())
        assert steps[1] < 0.3 * steps[0] + 1e-3, steps


def test_seeded_and_a_time_scale():
    a = bimanual_suture_trajectories(BimanualSutureParams(), 5)
    b = bimanual_suture_trajectories(BimanualSutureParams(), 5)
    c = bimanual_suture_trajectories(BimanualSutureParams(), 6)
    fast = bimanual_suture_trajectories(BimanualSutureParams(speed=2.0), 5)
    t = np.linspace(0.0, 20.0, 401)
    for arm in ARMS:
        assert np.array_equal(a[arm](t), b[arm](t))
        assert not np.array_equal(a[arm](t), c[arm](t))
        assert np.allclose(fast[arm](t / 2.0), a[arm](t), atol=1e-12)


@pytest.fixture(scope='module')
def series():
    """Render every frame's masks of bimanual_suture at 320x240; per arm the counts."""
    sc = load_scenario('bimanual_suture')
    sc = replace(sc, camera=replace(sc.camera, width=320, height=240))
    out = {arm: {'visible': [], 'footprint': [], 'u': [], 'tip_z': []} for arm in ARMS}
    with Simulator(sc, marker_mask=True) as sim:
        for k in range(sim.frames_for_duration(sc.duration_s)):
            # the camera image only now and then (the masks are what is counted)
            frame = sim.step(render=k % 100 == 0)
            masks = sim.render_arm_marker_masks()
            if frame.rgb is not None:
                assert np.array_equal(frame.marker_mask, masks['PSM1'])
                assert np.array_equal(frame.arm_marker_masks['PSM2'], masks['PSM2'])
            for arm in ARMS:
                mask = masks[arm]
                p = sim.site_in_camera(f'{arm}_marker')[:3, 3]
                s = out[arm]
                s['visible'].append(int((mask == VISIBLE).sum()))
                s['footprint'].append(int((mask == VISIBLE).sum() + (mask == HIDDEN).sum()))
                s['u'].append(sim.K[0, 0] * p[0] / p[2] + sim.K[0, 2])
                s['tip_z'].append(sim.site_pose(f'{arm}_tool_tip')[2, 3])
    return {arm: {k: np.array(v) for k, v in s.items()} for arm, s in out.items()}


@pytest.mark.slow
def test_the_instruments_cross_in_the_image(series):
    du = series['PSM1']['u'] - series['PSM2']['u']
    both = (series['PSM1']['footprint'] > 0) & (series['PSM2']['footprint'] > 0)
    # the left-right order where both are in view and at least 20 px apart (as they line up
    # the order flickers)
    order = np.sign(du)[both & (np.abs(du) > 20.0)]
    swaps = int((np.diff(order) != 0).sum())
    # measured: 2 (PSM2 passes PSM1 going left; at the end it passes PSM1 again going right)
    assert swaps >= 2, swaps


@pytest.mark.slow
def test_a_band_is_partly_then_fully_hidden_by_the_other_instrument(series):
    s = series['PSM1']
    in_view = s['footprint'] >= 200
    hidden = 1.0 - s['visible'] / np.maximum(s['footprint'], 1)
    partial = in_view & (hidden > 0.1) & (hidden < 0.9)
    full = in_view & (s['visible'] == 0)
    # measured (every frame, 320x240): 107 frames partly hidden, 28 fully hidden
    assert partial.sum() >= 90 and full.sum() >= 20, (partial.sum(), full.sum())
    # the full occlusion comes between partial ones: PSM2 slides over the band and off again
    first_full, last_full = np.flatnonzero(full)[[0, -1]]
    assert partial[:first_full].any() and partial[last_full:].any()
    # nothing but PSM2 can hide it there: PSM2's band is in view, right over PSM1's
    assert np.all(series['PSM2']['footprint'][full] > 0)
    assert np.abs(series['PSM2']['u'][full] - s['u'][full]).max() < 20.0


@pytest.mark.slow
def test_each_band_leaves_the_view_and_comes_back(series):
    for arm in ARMS:
        s = series[arm]
        out = s['footprint'] == 0
        # measured: PSM1 out for 52 frames, PSM2 for 56
        assert out.sum() >= 45, (arm, out.sum())
        first_out, last_out = np.flatnonzero(out)[[0, -1]]
        assert s['footprint'][:first_out].max() > 0 and s['footprint'][last_out:].max() > 0
        # out of view sideways: the marker projects beyond the image's edge
        assert np.all((s['u'][out] < 0.0) | (s['u'][out] > 320.0)), arm
        # the tool tip stays above the tissue (its top at z = -0.03 m) all the time
        assert s['tip_z'].min() > -0.03 + 0.005, arm
