"""Pure-logic tests of the scorer: R^2, angles across +-180, derivatives, association."""
from __future__ import annotations

import math

import numpy as np
import pytest
from tracker_pkg.core.image_geometry import wrap_angle_deg
from validation_pkg.scoring.association import associate, last_per_stamp
from validation_pkg.scoring.metrics import (angle_series_for_r2, DerivativeOptions, derivatives,
                                            ErrorStats, r2_percent, savgol_coefficients, segments)


def test_r2_is_eq33() -> None:
    rng = np.random.default_rng(1)
    y = rng.normal(0.0, 3.0, 200)
    f = y + rng.normal(0.0, 1.0, 200)
    expected = 100.0 * (1.0 - np.sum((f - y) ** 2) / np.sum((y - y.mean()) ** 2))
    assert r2_percent(y, f) == pytest.approx(expected, rel=1e-12)
    assert r2_percent(y, y) == 100.0
    # A constant offset c lowers R^2 by N c^2 / SS_tot.
    c = 0.5
    assert r2_percent(y, y + c) == pytest.approx(
        100.0 * (1.0 - y.size * c * c / np.sum((y - y.mean()) ** 2)))


def test_r2_undefined_cases_are_nan() -> None:
    assert math.isnan(r2_percent([1.0], [1.0]))
    assert math.isnan(r2_percent([2.0, 2.0, 2.0], [2.0, 2.1, 1.9]))
    # NaN pairs are left out, not propagated.
    assert r2_percent([0.0, 1.0, 2.0, np.nan], [0.0, 1.0, 2.0, 5.0]) == 100.0


def test_angles_crossing_180_score_as_if_they_did_not() -> None:
    t = np.linspace(0.0, 1.0, 300)
    continuous = 120.0 + 150.0 * t                 # 120 .. 270 degrees
    noise = np.random.default_rng(2).normal(0.0, 2.0, t.size)
    truth_wrapped = wrap_angle_deg(continuous)      # jumps from 180 to -180
    est_wrapped = wrap_angle_deg(continuous + noise)
    y, f = angle_series_for_r2(truth_wrapped, est_wrapped)
    np.testing.assert_allclose(np.diff(y).max(), np.diff(continuous).max(), rtol=1e-9)
    assert r2_percent(y, f) == pytest.approx(r2_percent(continuous, continuous + noise),
                                             rel=1e-12)
    # The naive computation on wrapped values is wrecked by the jump: the test can fail.
    assert r2_percent(truth_wrapped, est_wrapped) < r2_percent(y, f) - 1.0


def test_segments_split_at_gaps() -> None:
    t = np.concatenate([np.arange(10), np.arange(13, 20)]) / 30.0
    runs = segments(t)
    assert [(r.start, r.stop) for r in runs] == [(0, 10), (10, 17)]


def test_central_differences_on_stamps_are_exact_for_a_quadratic() -> None:
    t = np.cumsum(np.r_[0.0, np.full(40, 1 / 30.0)])
    y = 3.0 * t * t - 2.0 * t + 1.0
    vel, acc = derivatives(t, y)
    np.testing.assert_allclose(vel[1:-1], 6.0 * t[1:-1] - 2.0, atol=1e-9)
    np.testing.assert_allclose(acc[2:-2], 6.0, atol=1e-6)


def test_derivatives_never_cross_a_gap_and_short_runs_are_nan() -> None:
    t = np.r_[np.arange(20), np.arange(30, 32), np.arange(40, 60)] / 30.0
    y = np.sin(t)
    vel, acc = derivatives(t, y)
    assert np.all(np.isnan(vel[20:22])) and np.all(np.isnan(acc[20:22]))
    # Within each run the gradient equals np.gradient on that run alone.
    np.testing.assert_allclose(vel[22:], np.gradient(y[22:], t[22:]))


def test_savitzky_golay_derivatives_of_a_cubic() -> None:
    dt = 0.02
    t = np.arange(60) * dt
    y = 0.5 * t ** 3 - t
    vel, acc = derivatives(t, y, DerivativeOptions(smooth_window=7, smooth_polyorder=3))
    np.testing.assert_allclose(vel[3:-3], 1.5 * t[3:-3] ** 2 - 1.0, atol=1e-9)
    np.testing.assert_allclose(acc[3:-3], 3.0 * t[3:-3], atol=1e-7)
    assert np.all(np.isnan(vel[:3])) and np.all(np.isnan(vel[-3:]))
    with pytest.raises(ValueError):
        savgol_coefficients(6, 2, 1, dt)


def test_smoothing_raises_velocity_r2_on_noisy_data() -> None:
    t = np.arange(300) / 30.0
    truth = 100.0 * np.sin(0.8 * t)
    est = truth + np.random.default_rng(4).normal(0.0, 1.0, t.size)
    raw = r2_percent(derivatives(t, truth)[0], derivatives(t, est)[0])
    opts = DerivativeOptions(smooth_window=11, smooth_polyorder=2)
    smooth = r2_percent(derivatives(t, truth, opts)[0], derivatives(t, est, opts)[0])
    assert smooth > raw


def test_error_stats() -> None:
    stats = ErrorStats.of([3.0, -4.0, np.nan])
    assert stats.rmse == pytest.approx(math.sqrt(12.5))
    assert stats.mean_abs == 3.5 and stats.max_abs == 4.0
    assert math.isnan(ErrorStats.of([]).rmse)


def test_exact_association_pairs_equal_stamps_only() -> None:
    est = np.array([30, 10, 20, 45])
    truth = np.array([10, 20, 30, 40])
    ei, ti = associate(est, truth)
    assert sorted(zip(est[ei].tolist(), truth[ti].tolist())) == [(10, 10), (20, 20), (30, 30)]


def test_nearest_association_within_tolerance_is_one_to_one() -> None:
    truth = np.array([0, 100, 200, 300])
    est = np.array([3, 96, 104, 260])
    ei, ti = associate(est, truth, tolerance_ns=5)
    pairs = sorted(zip(est[ei].tolist(), truth[ti].tolist()))
    # 96 and 104 both want 100: one wins (the first closest); 260 is out of tolerance.
    assert pairs[0] == (3, 0) and len(pairs) == 2 and pairs[1][1] == 100
    assert associate(est, truth, tolerance_ns=50)[0].size == 4 - 1


def test_last_per_stamp_keeps_the_last_received() -> None:
    t = np.array([5, 3, 5, 4, 3])
    keep = last_per_stamp(t)
    assert t[keep].tolist() == [3, 4, 5]
    assert keep.tolist() == [4, 3, 2]
