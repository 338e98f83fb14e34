"""The image-plane motion filter: tracking, gating, coasting, loss, the smoother, calibration."""
import math

import numpy as np
import pytest
from tracker_pkg.core.motion_filter import (FilterConfig, LOST, MotionFilter, PREDICTED,
                                            rts_smooth, TRACKED)

DT_NS = 33_333_333


def _truth(n: int) -> np.ndarray:
    """Return (n, 3) smooth motion: u, v (px) and an angle (deg) that crosses +-180."""
    t = np.arange(n) * DT_NS * 1e-9
    return np.stack([320 + 80 * np.sin(1.3 * t), 240 + 60 * np.cos(0.9 * t),
                     170 + 40 * np.sin(1.1 * t)], axis=1)


def _wrap(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def _run(f: MotionFilter, truth: np.ndarray, rng, sigma=(0.6, 0.6, 0.2), skip=()):
    out = []
    for i, z in enumerate(truth):
        meas = None if i in skip else (z[0] + rng.normal(0, sigma[0]),
                                       z[1] + rng.normal(0, sigma[1]),
                                       float(_wrap(z[2] + rng.normal(0, sigma[2]))))
        out.append(f.step(i * DT_NS, meas))
    return out


def test_tracks_smooth_motion_with_a_calibrated_covariance():
    rng = np.random.default_rng(3)
    truth = _truth(400)
    ests = _run(MotionFilter(), truth, rng)
    assert all(e.status == TRACKED for e in ests)
    err = np.array([[e.state[0, 0] - z[0], e.state[1, 0] - z[1], _wrap(e.state[2, 0] - z[2])]
                    for e, z in zip(ests, truth)])[20:]
    var = np.array([[e.covariance[i, 0, 0] for i in range(3)] for e in ests])[20:]
    nees = np.mean(np.sum(err ** 2 / var, axis=1))
    # Measured 2.4 on this seed: about its 3 degrees of freedom.
    assert 1.5 < nees < 4.5
    # The angle is continuous across +-180 (no jump in the unwrapped state).
    angles = np.array([e.state[2, 0] for e in ests])
    assert np.max(np.abs(np.diff(angles))) < 5.0
    assert all(-180.0 < e.angle_deg <= 180.0 for e in ests)
    # Rates follow the truth's (px/s): the sine's derivative.
    t = np.arange(400) * DT_NS * 1e-9
    du = 80 * 1.3 * np.cos(1.3 * t)
    rate = np.array([e.state[0, 1] for e in ests])
    # Measured 14.0 px/s RMSE (white 0.6 px noise at 30 Hz) against an amplitude of 104 px/s.
    assert np.sqrt(np.mean((rate - du)[20:] ** 2)) < 20.0


def test_gate_refuses_a_jump_and_coasts_with_growing_covariance():
    rng = np.random.default_rng(4)
    truth = _truth(60)
    f = MotionFilter()
    _run(f, truth[:30], rng)
    before = f.predict(30 * DT_NS)[1][0, 0, 0]
    e = f.step(30 * DT_NS, (truth[30, 0] + 60.0, truth[30, 1], truth[30, 2]))
    assert e.status == PREDICTED and not e.measured and e.nis > 100.0
    sigmas = [e.sigma()[0]]
    for i in range(31, 34):
        e = f.step(i * DT_NS, None)
        assert e.status == PREDICTED
        sigmas.append(e.sigma()[0])
    assert np.all(np.diff(sigmas) > 0) and sigmas[0] ** 2 >= 0.99 * before
    assert e.confidence < 1.0
    # The prediction stays near the truth through a short gap, inside its covariance
    # (measured: 3.3 px off with sigma 6.9 px after 4 frames).
    off = np.array(e.position_px) - truth[33, :2]
    assert np.hypot(*off) < 6.0 and np.all(np.abs(off) < 3.0 * np.array(e.sigma()[:2]))
    # A right measurement is taken again.
    assert f.step(34 * DT_NS, tuple(truth[34])).status == TRACKED


def test_lost_after_max_coast_frames_then_restarts():
    f = MotionFilter(FilterConfig(max_coast_frames=2))
    assert f.step(0, None).status == LOST
    f.step(DT_NS, (100.0, 100.0, 0.0))
    statuses = [f.step(i * DT_NS, None).status for i in range(2, 6)]
    assert statuses == [PREDICTED, PREDICTED, LOST, LOST]
    assert not f.active
    e = f.step(6 * DT_NS, (300.0, 50.0, 90.0))
    assert e.status == TRACKED and e.position_px == (300.0, 50.0)


def test_flip_is_refused():
    f = MotionFilter()
    for i in range(20):
        f.step(i * DT_NS, (200.0, 200.0, 10.0))
    assert f.step(20 * DT_NS, (200.0, 200.0, -170.0)).status == PREDICTED


def test_smoother_beats_the_forward_pass_and_keeps_statuses():
    rng = np.random.default_rng(5)
    truth = _truth(300)
    f = MotionFilter(keep_history=True)
    fwd = _run(f, truth, rng, skip=set(range(100, 104)))
    smooth = rts_smooth(f.history, f.config.measurement_sigma[0])
    assert [e.status for e in smooth] == [e.status for e in fwd]
    assert [e.status for e in fwd[100:104]] == [PREDICTED] * 4

    def rmse(ests):
        return math.sqrt(np.mean([(e.state[0, 0] - z[0]) ** 2 for e, z in
                                  zip(ests[10:], truth[10:])]))
    # Measured: forward 0.42 px, smoothed 0.24 px.
    assert rmse(smooth) < 0.8 * rmse(fwd)
    assert all(s.covariance[0, 0, 0] <= e.covariance[0, 0, 0] + 1e-12
               for s, e in zip(smooth, fwd))


def test_config_is_checked():
    with pytest.raises(ValueError, match='jerk_psd'):
        FilterConfig(jerk_psd=(1.0, -1.0, 1.0)).validate()
    with pytest.raises(ValueError, match='gate_px'):
        FilterConfig(gate_px=math.nan).validate()
