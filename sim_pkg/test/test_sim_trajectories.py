"""Trajectory presets: start at rest, stay in limits, continuous acceleration, seeded."""
import numpy as np
import pytest
from sim_pkg import dh
from sim_pkg.trajectories import (make_trajectory, min_jerk, min_jerk_integral, PRESET_PARAMS,
                                  SAFE_LOWER, SAFE_UPPER)

DURATION_S = 40.0
LIMITS_LO = np.r_[dh.PSM.lower, dh.PSM_JAW_LIMITS[0]]
LIMITS_HI = np.r_[dh.PSM.upper, dh.PSM_JAW_LIMITS[1]]


def _traj(preset, seed=3):
    return make_trajectory(preset, PRESET_PARAMS[preset](), seed)


def _accel(traj, t, h):
    return (traj(t + h) - 2.0 * traj(t) + traj(t - h)) / (h * h)


@pytest.mark.parametrize('preset', list(PRESET_PARAMS))
def test_starts_at_rest_and_stays_in_the_safe_box(preset):
    traj = _traj(preset)
    h = 1e-4
    v0 = (traj(h) - traj(0.0)) / h
    assert np.abs(v0).max() < 1e-3
    q = traj(np.linspace(0.0, DURATION_S, 8001))
    assert q.shape == (8001, 7)
    assert np.all(q >= LIMITS_LO) and np.all(q <= LIMITS_HI)
    assert np.all(q >= SAFE_LOWER - 0.05) and np.all(q <= SAFE_UPPER + 0.05)
    assert np.ptp(q[:, 0]) > 0.5 and np.ptp(q[:, 1]) > 0.3  # it does move


def _largest_accel_steps(traj):
    """Return the largest change of acceleration between neighbours at 1 ms and 0.1 ms."""
    # A jump in acceleration keeps its size however fine the sampling; a continuous
    # acceleration changes 10 times less between neighbours 10 times closer.
    h = 1e-5
    steps = []
    for dt in (1e-3, 1e-4):
        t = np.arange(0.01, DURATION_S, dt)
        steps.append(np.abs(np.diff(_accel(traj, t, h), axis=0)).max())
    return steps


@pytest.mark.parametrize('preset', list(PRESET_PARAMS))
def test_acceleration_is_continuous(preset):
    coarse, fine = _largest_accel_steps(_traj(preset))
    assert fine < 0.3 * coarse + 1e-3, (coarse, fine)


def test_negative_control_a_step_in_acceleration_is_detected():
    def jumpy(t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        q = np.where(t < 5.00005, 0.0, 0.5 * (t - 5.00005) ** 2)  # acceleration 0 -> 1
        return np.tile(q[:, None], (1, 7))
    coarse, fine = _largest_accel_steps(jumpy)
    assert not fine < 0.3 * coarse + 1e-3


def test_min_jerk_blend():
    s = np.linspace(0.0, 1.0, 101)
    assert min_jerk(np.array([0.0]))[0] == 0.0 and min_jerk(np.array([1.0]))[0] == 1.0
    assert np.all(np.diff(min_jerk(s)) >= 0.0)
    assert abs(min_jerk_integral(np.array([1.0]))[0] - 0.5) < 1e-12
    assert abs(min_jerk_integral(np.array([3.0]))[0] - 2.5) < 1e-12


@pytest.mark.parametrize('preset', ['random_smooth', 'suture'])
def test_seeded(preset):
    t = np.linspace(0.0, 20.0, 500)
    a, b, c = _traj(preset, 5)(t), _traj(preset, 5)(t), _traj(preset, 6)(t)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_scalar_and_vector_calls_agree():
    traj = _traj('suture')
    t = np.array([0.0, 1.3, 7.7, 19.9])
    assert np.allclose(np.stack([traj(x) for x in t]), traj(t))
