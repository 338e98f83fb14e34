"""
Commanded PSM trajectories: pure numpy, seeded, C2-continuous (continuous acceleration).

Every preset maps time (s) to the 7 commanded PSM joint values in PSM_COMMAND_JOINTS order
(dVRK yaw, pitch, insertion, roll, wrist_pitch, wrist_yaw, then jaw). Each starts at rest
(zero velocity and acceleration at t = 0), so the simulator can start the arm exactly on it.

- suture: needle-throw arcs across the field, wrist and roll motion, pauses and reversals
  (piecewise minimum-jerk segments along arcs, looping).
- circle, figure8: closed curves of yaw and pitch with a smooth ramp-up of the phase rate.
- random_smooth: seeded sums of slow sinusoids on every joint, faded in smoothly.

Every preset takes ``speed``, a time scale (2.0 runs the same path twice as fast: the
trajectory at t is the speed-1 one at speed * t). EcmTrajectory moves the endoscope.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
import math
from typing import Any, Callable, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sim_pkg.errors import TrajectoryError

PSM_COMMAND_JOINTS = ('yaw', 'pitch', 'insertion', 'roll', 'wrist_pitch', 'wrist_yaw', 'jaw')
N_JOINTS = len(PSM_COMMAND_JOINTS)
# Joint-space box that keeps the band in view of the nominal camera and the tip above the
# tissue (checked by the tests on the default scenario).
SAFE_LOWER = np.array([-0.9, -0.5, 0.075, -3.0, -1.2, -1.2, -0.3])
SAFE_UPPER = np.array([0.9, 0.5, 0.125, 3.0, 1.2, 1.2, 1.2])
CENTRE = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.2])


class Trajectory(Protocol):
    """A commanded joint trajectory."""

    def __call__(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Return joint commands, shape (7,) for a scalar time or (N, 7) for N times."""
        ...


def min_jerk(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the minimum-jerk blend 10s^3 - 15s^4 + 6s^5 of s in [0, 1] (clipped)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def min_jerk_integral(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the integral of min_jerk from 0 to s (s >= 0; linear beyond 1)."""
    sc = np.clip(s, 0.0, 1.0)
    inside = sc ** 4 * (2.5 + sc * (-3.0 + sc))
    return inside + np.maximum(s - 1.0, 0.0)


def _as_times(t_s: ArrayLike) -> tuple[NDArray[np.float64], bool]:
    t = np.asarray(t_s, dtype=np.float64)
    return np.atleast_1d(t), t.ndim == 0


def _ramped_phase(t: NDArray[np.float64], period_s: float, ramp_s: float) -> NDArray[np.float64]:
    """Return a phase whose rate rises smoothly from 0 to 2 pi / period over ramp_s."""
    omega = 2.0 * math.pi / period_s
    if ramp_s <= 0.0:
        return omega * t
    return omega * ramp_s * min_jerk_integral(t / ramp_s)


def _ramp(t: NDArray[np.float64], ramp_s: float) -> NDArray[np.float64]:
    return np.ones_like(t) if ramp_s <= 0.0 else min_jerk(t / ramp_s)


# --- Parameters of each preset ------------------------------------------------------------

@dataclass(frozen=True)
class SutureParams:
    """Parameters of the suture preset."""

    speed: float = 1.0  # time scale: 2.0 runs the same path twice as fast
    jitter_rad: float = 0.02  # seeded perturbation of the waypoints (rad, m scaled by 0.1)


@dataclass(frozen=True)
class CircleParams:
    """Parameters of the circle preset (yaw/pitch circle about the centre)."""

    period_s: float = 8.0
    yaw_amplitude_rad: float = 0.7
    pitch_amplitude_rad: float = 0.4
    insertion_m: float = 0.1
    roll_amplitude_rad: float = 1.0
    ramp_s: float = 2.0
    speed: float = 1.0  # time scale, as for every preset
    yaw_centre_rad: float = 0.0  # the curve's centre (e.g. to point the shaft at the camera)
    pitch_centre_rad: float = 0.0


@dataclass(frozen=True)
class Figure8Params:
    """Parameters of the figure8 preset (yaw at the base rate, pitch at twice it)."""

    period_s: float = 10.0
    yaw_amplitude_rad: float = 0.75
    pitch_amplitude_rad: float = 0.4
    insertion_m: float = 0.1
    roll_amplitude_rad: float = 1.0
    ramp_s: float = 2.0
    speed: float = 1.0  # time scale, as for every preset
    yaw_centre_rad: float = 0.0  # the curve's centre (e.g. to point the shaft at the camera)
    pitch_centre_rad: float = 0.0


@dataclass(frozen=True)
class RandomSmoothParams:
    """Parameters of the random_smooth preset (seeded sums of sinusoids)."""

    n_components: int = 3
    min_frequency_hz: float = 0.04
    max_frequency_hz: float = 0.2
    amplitude_fraction: float = 0.9  # of the half-width of the safe box
    ramp_s: float = 2.0
    speed: float = 1.0  # time scale, as for every preset


PRESET_PARAMS: dict[str, type] = {
    'suture': SutureParams,
    'circle': CircleParams,
    'figure8': Figure8Params,
    'random_smooth': RandomSmoothParams,
}


def params_from_dict(preset: str, values: dict[str, Any], where: str = '',
                     presets: dict[str, type] | None = None) -> Any:
    """
    Return the typed parameters of a preset from a mapping; unknown keys or types raise.

    :param where: text naming the source (file) for error messages.
    :param presets: the parameter classes by preset name (default: ``PRESET_PARAMS``, the
        one-arm presets; the scenario loader adds the two-arm ones of ``sim_pkg.bimanual``).
    """
    presets = PRESET_PARAMS if presets is None else presets
    if preset not in presets:
        raise TrajectoryError(f'{where}unknown trajectory preset {preset!r} (known: '
                              f'{", ".join(presets)})')
    cls = presets[preset]
    known = {f.name: f for f in fields(cls)}
    out = {}
    for key, value in values.items():
        if key not in known:
            raise TrajectoryError(f'{where}unknown key trajectory.params.{key} for preset '
                                  f'{preset!r} (known: {", ".join(known)})')
        want = type(getattr(cls(), key))
        ok = isinstance(value, want) and not isinstance(value, bool) or \
            (want is float and isinstance(value, int) and not isinstance(value, bool))
        if not ok:
            raise TrajectoryError(f'{where}trajectory.params.{key} must be {want.__name__}, '
                                  f'got {value!r}')
        if isinstance(value, (int, float)) and key != 'jitter_rad' and \
                not key.endswith('_centre_rad') and value < 0:
            raise TrajectoryError(f'{where}trajectory.params.{key} must be >= 0, got {value!r}')
        out[key] = float(value) if want is float else value
    params = cls(**out)
    _check_params(params, where)
    return params


def _check_params(params: Any, where: str) -> None:
    for name in ('period_s', 'speed'):
        if hasattr(params, name) and getattr(params, name) <= 0.0:
            raise TrajectoryError(f'{where}trajectory.params.{name} must be > 0, '
                                  f'got {getattr(params, name)!r}')
    if isinstance(params, RandomSmoothParams):
        if params.n_components < 1:
            raise TrajectoryError(f'{where}trajectory.params.n_components must be >= 1')
        if not 0.0 < params.min_frequency_hz <= params.max_frequency_hz:
            raise TrajectoryError(f'{where}trajectory frequencies need 0 < min_frequency_hz '
                                  '<= max_frequency_hz')
        if params.amplitude_fraction > 1.0:
            raise TrajectoryError(f'{where}trajectory.params.amplitude_fraction must be <= 1')


# --- Presets ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Segment:
    """One minimum-jerk segment from the previous waypoint to target, bowed by bulge."""

    duration_s: float
    target: NDArray[np.float64]
    bulge: NDArray[np.float64] = field(default_factory=lambda: np.zeros(N_JOINTS))


class WaypointTrajectory:
    """
    Loop of minimum-jerk segments between waypoints, each bowed into an arc.

    Within a segment q = a + (b - a) s + bulge sin(pi s), s = min_jerk(tau / T): velocity and
    acceleration are zero at every waypoint, so the loop is C2 (pauses are segments with
    target equal to the previous waypoint).
    """

    def __init__(self, start: NDArray[np.float64], segments: list[Segment]) -> None:
        """Build the loop; the last segment should end at start for a seamless loop."""
        self.start = np.asarray(start, dtype=np.float64)
        self.segments = segments
        self.starts = [self.start]
        for seg in segments[:-1]:
            self.starts.append(np.asarray(seg.target, dtype=np.float64))
        self.t_begin = np.concatenate([[0.0], np.cumsum([s.duration_s for s in segments])])
        self.cycle_s = float(self.t_begin[-1])

    def __call__(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Return joint commands at t_s."""
        t, scalar = _as_times(t_s)
        tc = np.mod(t, self.cycle_s)
        idx = np.clip(np.searchsorted(self.t_begin, tc, side='right') - 1, 0,
                      len(self.segments) - 1)
        out = np.empty((t.shape[0], N_JOINTS))
        for i in np.unique(idx):
            mask = idx == i
            seg = self.segments[i]
            s = min_jerk((tc[mask] - self.t_begin[i]) / seg.duration_s)[:, None]
            a = self.starts[i]
            out[mask] = a + (seg.target - a) * s + seg.bulge * np.sin(math.pi * s)
        return out[0] if scalar else out


def suture_trajectory(params: SutureParams, seed: int) -> WaypointTrajectory:
    """Return the suture loop: throws on the right, then the left, with pauses."""
    rng = np.random.default_rng(seed)
    # yaw, pitch, insertion, roll, wrist_pitch, wrist_yaw, jaw
    c = CENTRE
    way = {
        'centre': c,
        'right_high': np.array([-0.86, 0.44, 0.085, 1.2, 0.5, -0.4, 0.9]),
        'right_low': np.array([-0.45, -0.42, 0.1, -0.6, -0.5, 0.6, 0.1]),
        'right_back': np.array([-0.6, -0.05, 0.095, 0.3, 0.2, 0.0, 0.4]),
        'left_high': np.array([0.86, 0.44, 0.085, -1.4, 0.5, 0.5, 0.9]),
        'left_low': np.array([0.45, -0.42, 0.1, 0.8, -0.6, -0.5, 0.1]),
        'left_back': np.array([0.6, -0.05, 0.095, -0.2, -0.2, 0.2, 0.4]),
    }
    scale = np.array([1.0, 1.0, 0.1, 1.0, 1.0, 1.0, 1.0])
    for key in way:
        if key != 'centre':
            way[key] = way[key] + rng.uniform(-1.0, 1.0, N_JOINTS) * params.jitter_rad * scale
    # bulge: arc sideways in yaw/pitch and deeper insertion mid-throw, like a curved needle
    z = np.zeros(N_JOINTS)

    def bulge(yaw: float, pitch: float, ins: float = 0.0) -> NDArray[np.float64]:
        b = z.copy()
        b[0], b[1], b[2] = yaw, pitch, ins
        return b

    plan = [
        (1.0, 'centre', z),
        (2.2, 'right_high', bulge(0.0, 0.12)),
        (0.6, 'right_high', z),
        (1.8, 'right_low', bulge(-0.2, 0.0, 0.01)),   # the throw
        (0.5, 'right_low', z),
        (1.0, 'right_back', bulge(0.08, 0.0)),        # reversal: pull back
        (0.9, 'right_low', bulge(-0.05, 0.0)),
        (2.6, 'left_high', bulge(0.0, 0.2)),
        (0.6, 'left_high', z),
        (1.8, 'left_low', bulge(0.2, 0.0, 0.01)),
        (0.5, 'left_low', z),
        (1.0, 'left_back', bulge(-0.08, 0.0)),
        (0.9, 'left_low', bulge(0.05, 0.0)),
        (1.6, 'centre', bulge(0.0, 0.08)),
    ]
    segments = [Segment(d / params.speed, way[name], b) for d, name, b in plan]
    return WaypointTrajectory(c, segments)


class PeriodicTrajectory:
    """Closed yaw/pitch curve with roll and wrist motion and a smooth start."""

    def __init__(self, params: CircleParams | Figure8Params, pitch_harmonic: int) -> None:
        """Build a circle (pitch_harmonic 1, cosine) or figure8 (2, sine) trajectory."""
        self.p = params
        self.harmonic = pitch_harmonic

    def __call__(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Return joint commands at t_s."""
        t, scalar = _as_times(t_s)
        p = self.p
        t = t * p.speed
        phi = _ramped_phase(t, p.period_s, p.ramp_s)
        env = _ramp(t, p.ramp_s)
        out = np.tile(CENTRE, (t.shape[0], 1))
        out[:, 0] = p.yaw_centre_rad + p.yaw_amplitude_rad * np.sin(phi)
        if self.harmonic == 1:
            # the pitch radius fades in, so the circle starts at rest at the centre
            out[:, 1] = p.pitch_centre_rad + p.pitch_amplitude_rad * env * np.cos(phi)
        else:
            out[:, 1] = p.pitch_centre_rad + p.pitch_amplitude_rad * np.sin(2.0 * phi)
        out[:, 2] = p.insertion_m
        out[:, 3] = p.roll_amplitude_rad * np.sin(0.5 * phi)
        out[:, 4] = 0.4 * np.sin(phi + 0.5)
        out[:, 5] = 0.4 * np.sin(1.5 * phi)
        out[:, 6] = 0.5 + 0.4 * np.sin(phi)
        return out[0] if scalar else out


class RandomSmoothTrajectory:
    """Seeded sums of slow sinusoids about the centre of the safe box, faded in."""

    def __init__(self, params: RandomSmoothParams, seed: int) -> None:
        """Draw the frequencies, phases and amplitudes from the seed."""
        rng = np.random.default_rng(seed)
        n = params.n_components
        self.p = params
        self.freq_hz = rng.uniform(params.min_frequency_hz, params.max_frequency_hz, (N_JOINTS, n))
        self.phase = rng.uniform(0.0, 2.0 * math.pi, (N_JOINTS, n))
        weights = rng.uniform(0.3, 1.0, (N_JOINTS, n))
        weights /= weights.sum(axis=1, keepdims=True)  # sum of |amplitudes| = fraction
        self.centre = 0.5 * (SAFE_LOWER + SAFE_UPPER)
        half = 0.5 * (SAFE_UPPER - SAFE_LOWER)
        self.amp = weights * (params.amplitude_fraction * half)[:, None]

    def __call__(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Return joint commands at t_s."""
        t, scalar = _as_times(t_s)
        t = t * self.p.speed
        env = _ramp(t, self.p.ramp_s)[:, None]
        arg = 2.0 * math.pi * self.freq_hz[None] * t[:, None, None] + self.phase[None]
        # |wave| <= amplitude_fraction * half-width by construction: no clipping (keeps C2)
        wave = (self.amp[None] * np.sin(arg)).sum(axis=2)
        out = self.centre[None] + env * wave
        return out[0] if scalar else out


class EcmTrajectory:
    """
    The ECM's joints (yaw, pitch, insertion, roll) about q0, one ramped sinusoid each.

    q_j(t) = q0_j + A_j (sin(phi_j(t) + p_j) - sin(p_j)): at t = 0 the ECM is at rest on q0
    (the phase rate rises from 0 by the min-jerk ramp, so velocity and acceleration start at 0).
    """

    def __init__(self, q0: ArrayLike, amplitude: ArrayLike, period_s: ArrayLike,
                 phase_deg: ArrayLike, ramp_s: float, speed: float = 1.0) -> None:
        """Store the motion (4 values per array, dVRK ECM joint order)."""
        self.q0 = np.asarray(q0, dtype=np.float64)
        self.amplitude = np.asarray(amplitude, dtype=np.float64)
        self.period_s = np.asarray(period_s, dtype=np.float64)
        self.phase_rad = np.radians(np.asarray(phase_deg, dtype=np.float64))
        if np.any(self.period_s <= 0.0) or speed <= 0.0:
            raise TrajectoryError('ECM motion periods and speed must be > 0')
        self.ramp_s = float(ramp_s)
        self.speed = float(speed)

    def __call__(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Return ECM joint commands, shape (4,) for a scalar time or (N, 4)."""
        t, scalar = _as_times(t_s)
        t = t * self.speed
        out = np.tile(self.q0, (t.shape[0], 1))
        for j in range(4):
            if self.amplitude[j] == 0.0:
                continue
            phi = _ramped_phase(t, float(self.period_s[j]), self.ramp_s)
            out[:, j] += self.amplitude[j] * (np.sin(phi + self.phase_rad[j])
                                              - math.sin(self.phase_rad[j]))
        return out[0] if scalar else out


def make_trajectory(preset: str, params: Any, seed: int) -> Trajectory:
    """Return the trajectory of a preset with typed params (see params_from_dict)."""
    builders: dict[str, Callable[[], Trajectory]] = {
        'suture': lambda: suture_trajectory(params, seed),
        'circle': lambda: PeriodicTrajectory(params, 1),
        'figure8': lambda: PeriodicTrajectory(params, 2),
        'random_smooth': lambda: RandomSmoothTrajectory(params, seed),
    }
    if preset not in builders:
        raise TrajectoryError(f'unknown trajectory preset {preset!r} (known: '
                              f'{", ".join(builders)})')
    return builders[preset]()
