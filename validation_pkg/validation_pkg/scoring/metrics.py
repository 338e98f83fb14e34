"""
Scores of an estimate series against a truth series: R^2 (eq. 33), derivatives, errors.

Pure numpy. Angles are handled by the project's convention (tracker_pkg.core.image_geometry):
the truth is unwrapped and the estimate is the truth plus the circular difference, so a series
crossing +-180 degrees scores as if it did not.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tracker_pkg.core.image_geometry import angle_difference_deg, unwrap_angle_deg

# Two samples further apart than this many times the median spacing are on either side of a
# gap: derivatives are never taken across it. 2.5 bridges one lost frame (a step of 2 periods,
# which central differences on unequal spacing handle) but not two.
DEFAULT_GAP_FACTOR = 2.5


def r2_percent(truth: ArrayLike, estimate: ArrayLike) -> float:
    """
    Return the coefficient of determination in percent, as the paper's eq. 33.

    ``100 * (1 - sum((f_i - y_i)^2) / sum((y_i - mean(y))^2))`` with y the truth and f the
    estimate. NaN when fewer than 2 samples or the truth is constant.
    """
    y = np.asarray(truth, dtype=np.float64)
    f = np.asarray(estimate, dtype=np.float64)
    keep = np.isfinite(y) & np.isfinite(f)
    y, f = y[keep], f[keep]
    if y.size < 2:
        return math.nan
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    if ss_tot == 0.0:
        return math.nan
    return 100.0 * (1.0 - float(np.sum((f - y) ** 2)) / ss_tot)


def angle_series_for_r2(truth_deg: ArrayLike, estimate_deg: ArrayLike
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return (unwrapped truth, truth + circular difference of the estimate) in degrees."""
    y = unwrap_angle_deg(truth_deg)
    return y, y + angle_difference_deg(estimate_deg, truth_deg)


def segments(t_s: ArrayLike, gap_factor: float = DEFAULT_GAP_FACTOR,
             nominal_dt_s: float | None = None) -> list[slice]:
    """
    Split sample times into runs without gaps.

    :param t_s: increasing times (s).
    :param gap_factor: a step over gap_factor * nominal spacing starts a new run.
    :param nominal_dt_s: the nominal spacing; default the median step.
    """
    t = np.asarray(t_s, dtype=np.float64)
    if t.size == 0:
        return []
    if t.size == 1:
        return [slice(0, 1)]
    dt = np.diff(t)
    nominal = float(np.median(dt)) if nominal_dt_s is None else nominal_dt_s
    breaks = np.flatnonzero(dt > gap_factor * nominal) + 1
    edges = [0, *breaks.tolist(), t.size]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


def savgol_coefficients(window: int, polyorder: int, deriv: int, dt_s: float
                        ) -> NDArray[np.float64]:
    """Return Savitzky-Golay weights for the deriv-th derivative at a window's centre."""
    if window % 2 == 0 or window < 3:
        raise ValueError(f'window must be odd and >= 3, got {window}')
    if not 0 <= deriv <= polyorder < window:
        raise ValueError(f'need 0 <= deriv <= polyorder < window, got {deriv}, {polyorder}')
    half = window // 2
    x = np.arange(-half, half + 1, dtype=np.float64)
    vander = np.vander(x, polyorder + 1, increasing=True)
    # Row deriv of the pseudo-inverse gives the polynomial coefficient of x^deriv.
    coeffs = np.linalg.pinv(vander)[deriv]
    return coeffs * math.factorial(deriv) / dt_s ** deriv


@dataclass(frozen=True)
class DerivativeOptions:
    """How derivatives are taken: central differences, or Savitzky-Golay when smoothing."""

    smooth_window: int = 0          # 0: no smoothing (central differences); else odd >= 3
    smooth_polyorder: int = 2
    gap_factor: float = DEFAULT_GAP_FACTOR


def derivatives(t_s: ArrayLike, values: ArrayLike, options: DerivativeOptions = DerivativeOptions()
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    Return the first and second time derivatives of a series, NaN where not defined.

    Without smoothing: ``np.gradient`` on the stamp times within each gap-free run (central
    differences, second order, unequal spacing allowed; one-sided at a run's ends); the second
    derivative is the gradient of the first. A run needs 3 samples for a velocity and 5 for
    an acceleration, else its samples are NaN. With ``smooth_window`` = w: Savitzky-Golay
    derivative filters of order ``smooth_polyorder`` on the run's mean spacing, defined where a
    whole window fits inside the run (NaN elsewhere).
    """
    t = np.asarray(t_s, dtype=np.float64)
    y = np.asarray(values, dtype=np.float64)
    vel = np.full(y.shape, np.nan)
    acc = np.full(y.shape, np.nan)
    w = options.smooth_window
    for run in segments(t, options.gap_factor):
        tr, yr = t[run], y[run]
        n = tr.size
        if w:
            if n < w:
                continue
            dt = float((tr[-1] - tr[0]) / (n - 1))
            half = w // 2
            for deriv, out in ((1, vel), (2, acc)):
                if deriv > options.smooth_polyorder:
                    continue
                c = savgol_coefficients(w, options.smooth_polyorder, deriv, dt)
                # correlate: out[i] = sum_k c[k] * y[i - half + k]
                out[run][half:n - half] = np.correlate(yr, c, mode='valid')
        else:
            if n >= 3:
                v = np.gradient(yr, tr)
                vel[run] = v
                if n >= 5:
                    acc[run] = np.gradient(v, tr)
    return vel, acc


@dataclass(frozen=True)
class ErrorStats:
    """RMSE, mean absolute and maximum absolute error of one quantity."""

    rmse: float
    mean_abs: float
    max_abs: float

    @staticmethod
    def of(errors: ArrayLike) -> 'ErrorStats':
        """Return the statistics of an error series (NaN ignored; NaN if empty)."""
        e = np.asarray(errors, dtype=np.float64)
        e = e[np.isfinite(e)]
        if e.size == 0:
            return ErrorStats(math.nan, math.nan, math.nan)
        a = np.abs(e)
        return ErrorStats(float(np.sqrt(np.mean(e * e))), float(a.mean()), float(a.max()))
