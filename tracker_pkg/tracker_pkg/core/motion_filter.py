"""
The image-plane motion filter: a constant-acceleration Kalman filter with gating and coasting.

State, per channel (u px, v px, angle deg): position, rate and acceleration; the channels are
independent (a white-jerk model each), so the filter runs as three 3x3 filters at once. The
angle channel works on the unwrapped angle: an innovation is the circular difference to the
prediction, so that a measurement across +-180 degrees is continuous.

Each frame is one of:

- `tracked`: a measurement passed the gate and was fused. The gate is geometric: the position
  innovation within max(`gate_px`, `gate_sigmas` x its standard deviation), the angle's within
  max(`gate_angle_deg`, `gate_sigmas` x its standard deviation). A jump to another blob or a
  180-degree flip is refused; a noisy but right measurement (the measurement noise model is
  Gaussian, the tracker's errors are not quite) is not. The gate opens once the track has
  `gate_after_frames` fused measurements (before, its rates rest on too few frames);
- `predicted`: no measurement, or one refused by the gate, within `max_coast_frames` frames
  of the last fused one: the prediction, with its covariance growing (its acceleration fades
  by `coast_acceleration_decay` a frame, toward constant velocity);
- `lost`: longer than that; the state is dropped and the next measurement starts it again.

`rts_smooth` runs the Rauch-Tung-Striebel smoother backward over a forward pass's history
(offline: the best estimate of every frame from all of them).

Pure numpy; no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray

STATUSES = ('tracked', 'predicted', 'lost')
TRACKED, PREDICTED, LOST = STATUSES
CHANNELS = ('u_px', 'v_px', 'angle_deg')


@dataclass(frozen=True)
class FilterConfig:
    """
    The filter's noise model and its rules.

    jerk_psd: spectral density of the white jerk per channel ((px or deg)^2 / s^5): how fast
    the acceleration may change. The defaults are tuned on the default scenario's motion
    (a smaller value smooths more and lags more). measurement_sigma: the measurement's standard
    deviation per channel (px, px, deg), about the fast tracker's error on the default run
    (RMSE 0.46 / 0.64 px, 0.14 deg), so that the normalised error squared averages about 3.
    """

    jerk_psd: tuple[float, float, float] = (3.0e6, 3.0e6, 1.0e6)
    measurement_sigma: tuple[float, float, float] = (0.6, 0.6, 0.2)
    initial_rate_sigma: tuple[float, float, float] = (300.0, 300.0, 300.0)
    initial_acceleration_sigma: tuple[float, float, float] = (500.0, 500.0, 500.0)
    gate_px: float = 15.0
    gate_angle_deg: float = 30.0
    gate_sigmas: float = 5.0
    gate_after_frames: int = 5
    gate_enabled: bool = True
    max_coast_frames: int = 5
    coast_acceleration_decay: float = 0.5
    default_dt_s: float = 1.0 / 30.0
    max_dt_s: float = 1.0

    def validate(self) -> 'FilterConfig':
        """Check every value and return self (ValueError naming the field)."""
        for name in ('jerk_psd', 'measurement_sigma', 'initial_rate_sigma',
                     'initial_acceleration_sigma'):
            values = getattr(self, name)
            if len(values) != 3 or not all(math.isfinite(v) and v > 0.0 for v in values):
                raise ValueError(f'{name} = {values!r}: 3 finite numbers > 0')
        for name in ('gate_px', 'gate_angle_deg', 'gate_sigmas', 'default_dt_s', 'max_dt_s'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f'{name} = {v!r}: a finite number > 0')
        if not (0.0 <= self.coast_acceleration_decay <= 1.0):
            raise ValueError(f'coast_acceleration_decay = {self.coast_acceleration_decay!r}: '
                             '0..1')
        if not (0 <= self.gate_after_frames <= 10000):
            raise ValueError(f'gate_after_frames = {self.gate_after_frames!r}: 0..10000')
        if not (0 <= self.max_coast_frames <= 10000):
            raise ValueError(f'max_coast_frames = {self.max_coast_frames!r}: 0..10000')
        return self


@dataclass(frozen=True)
class FilterEstimate:
    """
    The filter's answer for one frame.

    state: (3, 3), rows u, v, angle; columns value, rate (/s), acceleration (/s^2).
    covariance: (3, 3, 3), the 3x3 covariance of each row's state. nis: the normalised
    innovation squared of the frame's measurement (NaN without one). confidence in [0, 1]:
    measurement_sigma over the position's standard deviation, capped at 1 (1 while tracked
    with a full band, falling as the prediction's covariance grows, 0 when lost).
    """

    status: str
    t_ns: int
    state: NDArray[np.float64] | None = None
    covariance: NDArray[np.float64] | None = None
    nis: float = math.nan
    confidence: float = 0.0
    coast_frames: int = 0
    measured: bool = False

    @property
    def position_px(self) -> tuple[float, float] | None:
        """Return (u, v) in pixels, None when lost."""
        if self.state is None:
            return None
        return float(self.state[0, 0]), float(self.state[1, 0])

    @property
    def angle_deg(self) -> float | None:
        """Return the angle wrapped to (-180, 180], None when lost."""
        if self.state is None:
            return None
        return _wrap(float(self.state[2, 0]))

    def sigma(self) -> tuple[float, float, float]:
        """Return the standard deviations of u (px), v (px) and the angle (deg)."""
        if self.covariance is None:
            return (math.inf, math.inf, math.inf)
        return tuple(float(math.sqrt(max(self.covariance[i, 0, 0], 0.0)))
                     for i in range(3))  # type: ignore[return-value]


@dataclass(frozen=True)
class _Step:
    """One forward step, kept for the smoother."""

    t_ns: int
    dt_s: float
    x_pred: NDArray[np.float64]
    p_pred: NDArray[np.float64]
    x: NDArray[np.float64]
    p: NDArray[np.float64]
    estimate: FilterEstimate


def _wrap(angle_deg: float) -> float:
    a = math.fmod(angle_deg + 180.0, 360.0)
    if a <= 0.0:
        a += 360.0
    return a - 180.0


def transition(dt_s: float) -> NDArray[np.float64]:
    """Return the constant-acceleration transition over dt_s."""
    return np.array([[1.0, dt_s, 0.5 * dt_s * dt_s], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])


def process_noise(dt_s: float, jerk_psd: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the white-jerk process noise (3, 3, 3) over dt_s for each channel's psd."""
    d = dt_s
    base = np.array([[d ** 5 / 20.0, d ** 4 / 8.0, d ** 3 / 6.0],
                     [d ** 4 / 8.0, d ** 3 / 3.0, d ** 2 / 2.0],
                     [d ** 3 / 6.0, d ** 2 / 2.0, d]])
    return jerk_psd[:, None, None] * base[None, :, :]


class MotionFilter:
    """
    Filter measurements of (u, v, angle) frame after frame.

    step(t_ns, measurement) predicts to t_ns, gates and fuses the measurement (or coasts),
    and returns a FilterEstimate. With keep_history, every step is kept for rts_smooth.
    """

    def __init__(self, config: FilterConfig | None = None, keep_history: bool = False) -> None:
        """Set the noise model; start without a state (lost)."""
        self.config = (config or FilterConfig()).validate()
        c = self.config
        self._q_psd = np.asarray(c.jerk_psd, np.float64)
        self._r0 = np.asarray(c.measurement_sigma, np.float64) ** 2
        self._p0_diag = np.stack([self._r0, np.asarray(c.initial_rate_sigma) ** 2,
                                  np.asarray(c.initial_acceleration_sigma) ** 2], axis=1)
        self._x: NDArray[np.float64] | None = None
        self._p: NDArray[np.float64] | None = None
        self._t_ns: int | None = None
        self._coast = 0
        self._age = 0
        self.keep_history = keep_history
        self.history: list[_Step] = []

    @property
    def active(self) -> bool:
        """Return whether the filter holds a state (tracked or predicted)."""
        return self._x is not None

    @property
    def gating(self) -> bool:
        """Return whether the gate is open (the track has enough fused measurements)."""
        return (self.config.gate_enabled and self._x is not None
                and self._age >= self.config.gate_after_frames)

    def reset(self) -> None:
        """Drop the state (the next measurement starts it again)."""
        self._x = self._p = None
        self._t_ns = None
        self._coast = 0
        self._age = 0

    def _dt(self, t_ns: int) -> float:
        if self._t_ns is None:
            return self.config.default_dt_s
        dt = (t_ns - self._t_ns) * 1e-9
        if not (dt > 0.0):
            # Repeated or backward stamps: one nominal frame period keeps the model sane.
            dt = self.config.default_dt_s
        return min(dt, self.config.max_dt_s)

    def predict(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """Return the predicted state and covariance at t_ns (None without a state)."""
        if self._x is None or self._p is None:
            return None
        dt = self._dt(t_ns)
        f = transition(dt)
        x = self._x @ f.T
        p = f[None] @ self._p @ f.T[None] + process_noise(dt, self._q_psd)
        return x, p

    def gate(self, t_ns: int, z: tuple[float, float, float], sigma_scale: float = 1.0
             ) -> tuple[bool, float]:
        """Return whether z passes the gate at t_ns and its normalised innovation squared."""
        pred = self.predict(t_ns)
        if pred is None:
            return True, 0.0
        x, p = pred
        nu = self._innovation(x, z)
        s = p[:, 0, 0] + self._r0 * sigma_scale ** 2
        return self._passes(nu, s), float(np.sum(nu * nu / s))

    def _passes(self, nu: NDArray[np.float64], s: NDArray[np.float64]) -> bool:
        c = self.config
        if not c.gate_enabled or self._age < c.gate_after_frames:
            return True
        radius = max(c.gate_px, c.gate_sigmas * math.sqrt(max(s[0], s[1])))
        angle = max(c.gate_angle_deg, c.gate_sigmas * math.sqrt(s[2]))
        return bool(math.hypot(nu[0], nu[1]) <= radius and abs(nu[2]) <= angle)

    @staticmethod
    def _innovation(x: NDArray[np.float64], z: tuple[float, float, float]
                    ) -> NDArray[np.float64]:
        nu = np.array([z[0] - x[0, 0], z[1] - x[1, 0], _wrap(z[2] - x[2, 0])])
        return nu

    def step(self, t_ns: int, z: tuple[float, float, float] | None,
             sigma_scale: float = 1.0) -> FilterEstimate:
        """
        Advance to t_ns with measurement z (u px, v px, angle deg) or None.

        :param sigma_scale: the measurement's standard deviation over measurement_sigma
            (larger for a band seen only in part).
        """
        c = self.config
        dt = self._dt(t_ns)
        pred = self.predict(t_ns)
        nis = math.nan
        measured = False
        if pred is None:
            if z is None:
                return self._record(FilterEstimate(status=LOST, t_ns=t_ns), t_ns, dt, None)
            x0 = np.zeros((3, 3))
            x0[:, 0] = z
            x0[2, 0] = _wrap(z[2])
            p0 = np.zeros((3, 3, 3))
            for i in range(3):
                p0[i] = np.diag(self._p0_diag[i])
                p0[i, 0, 0] *= sigma_scale ** 2
            self._x, self._p, self._t_ns, self._coast, self._age = x0, p0, t_ns, 0, 1
            est = self._estimate(TRACKED, t_ns, 0.0, True)
            return self._record(est, t_ns, dt, (x0.copy(), p0.copy()))
        x, p = pred
        if z is not None:
            nu = self._innovation(x, z)
            r = self._r0 * sigma_scale ** 2
            s = p[:, 0, 0] + r
            nis = float(np.sum(nu * nu / s))
            if self._passes(nu, s):
                gain = p[:, :, 0] / s[:, None]                      # (3 channels, 3)
                x = x + gain * nu[:, None]
                p = p - gain[:, :, None] * p[:, 0, None, :]
                p = 0.5 * (p + np.transpose(p, (0, 2, 1)))
                measured = True
        self._x, self._p, self._t_ns = x, p, t_ns
        if measured:
            self._coast = 0
            self._age += 1
            est = self._estimate(TRACKED, t_ns, nis, True)
        else:
            self._coast += 1
            # Coasting on an acceleration estimated from the last frames extrapolates its error
            # with the square of time: let it fade toward constant velocity.
            self._x = self._x.copy()
            self._x[:, 2] *= c.coast_acceleration_decay
            if self._coast > c.max_coast_frames:
                self.reset()
                est = FilterEstimate(status=LOST, t_ns=t_ns, nis=nis)
                return self._record(est, t_ns, dt, None)
            est = self._estimate(PREDICTED, t_ns, nis, False)
        return self._record(est, t_ns, dt, pred)

    def _estimate(self, status: str, t_ns: int, nis: float, measured: bool) -> FilterEstimate:
        assert self._x is not None and self._p is not None
        sigma_pos = math.sqrt(max(0.5 * (self._p[0, 0, 0] + self._p[1, 0, 0]), 1e-12))
        confidence = min(1.0, float(self.config.measurement_sigma[0]) / sigma_pos)
        return FilterEstimate(status=status, t_ns=t_ns, state=self._x.copy(),
                              covariance=self._p.copy(), nis=nis, confidence=confidence,
                              coast_frames=self._coast, measured=measured)

    def _record(self, est: FilterEstimate, t_ns: int, dt: float,
                pred: tuple[NDArray[np.float64], NDArray[np.float64]] | None
                ) -> FilterEstimate:
        if self.keep_history:
            if pred is None or est.state is None or est.covariance is None:
                self.history.append(_Step(t_ns, dt, np.empty(0), np.empty(0), np.empty(0),
                                          np.empty(0), est))
            else:
                self.history.append(_Step(t_ns, dt, pred[0].copy(), pred[1].copy(),
                                          est.state, est.covariance, est))
        return est


def rts_smooth(history: list[_Step], measurement_sigma_px: float) -> list[FilterEstimate]:
    """
    Return the Rauch-Tung-Striebel smoothed estimates of a forward pass's history.

    Each run of frames with a state (between losses) is smoothed on its own; lost frames stay
    lost; statuses, NIS and coast counts are the forward pass's. Confidence follows the
    smoothed covariance (measurement_sigma_px over the position's standard deviation).
    """
    out: list[FilterEstimate] = [s.estimate for s in history]
    n = len(history)
    i = 0
    while i < n:
        if history[i].x.size == 0:
            i += 1
            continue
        j = i
        while j + 1 < n and history[j + 1].x.size != 0 and history[j + 1].x_pred.size != 0:
            j += 1
        # The run is i..j; frame i started (or continued) the state.
        xs = history[j].x.copy()
        ps = history[j].p.copy()
        for k in range(j, i - 1, -1):
            if k < j:
                f = transition(history[k + 1].dt_s)
                p_pred = history[k + 1].p_pred
                x_pred = history[k + 1].x_pred
                pk, xk = history[k].p, history[k].x
                gain = pk @ f.T[None] @ np.linalg.inv(p_pred)          # (3, 3, 3)
                dx = xs - x_pred
                dx[2, 0] = _wrap(dx[2, 0])
                xs = xk + np.einsum('cij,cj->ci', gain, dx)
                ps = pk + gain @ (ps - p_pred) @ np.transpose(gain, (0, 2, 1))
            e = history[k].estimate
            sigma_pos = math.sqrt(max(0.5 * (ps[0, 0, 0] + ps[1, 0, 0]), 1e-12))
            confidence = min(1.0, measurement_sigma_px / sigma_pos)
            out[k] = FilterEstimate(status=e.status, t_ns=e.t_ns, state=xs.copy(),
                                    covariance=ps.copy(), nis=e.nis, confidence=confidence,
                                    coast_frames=e.coast_frames, measured=e.measured)
        i = j + 1
    return out
