"""
Two-arm trajectory presets: PSM1 and PSM2 on one time base, pure numpy, seeded, C2.

`bimanual_suture` (a 20 s loop): PSM1 throws a stitch (reach high, arc down into the tissue)
while PSM2 holds the tissue on the right; PSM2 pulls back and sweeps to the left close to the
camera, passing in front of PSM1's band (the instruments cross in the image, PSM1's band
partly then fully hidden behind PSM2's shaft); PSM2 comes to PSM1's tip and closes its jaw
on the needle, PSM1 opens its own (the hand-off); PSM1 leaves the view to the right while
PSM2 pulls the thread, then PSM2 leaves it to the left while PSM1 comes back; PSM2 returns
to its hold. Both arms are `WaypointTrajectory` loops over the same segment durations, so
every waypoint is a pause of both (zero velocity and acceleration) and the loop is C2.

Each arm's commands are the 7 values of ``PSM_COMMAND_JOINTS``. The events (crossing,
occlusion, out of view) are counted from the rendered masks and projections by the tests.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from common_pkg.contract import PSM, PSM2
import numpy as np
from numpy.typing import NDArray
from sim_pkg.trajectories import (make_trajectory, N_JOINTS, PRESET_PARAMS, Segment, Trajectory,
                                  WaypointTrajectory)

# The arms a two-arm preset commands, in order.
BIMANUAL_ARMS = (PSM, PSM2)


@dataclass(frozen=True)
class BimanualSutureParams:
    """Parameters of the bimanual_suture preset."""

    speed: float = 1.0  # time scale: 2.0 runs the same motion twice as fast
    jitter_rad: float = 0.02  # seeded perturbation of the waypoints (rad, m scaled by 0.1)


BIMANUAL_PRESET_PARAMS: dict[str, type] = {'bimanual_suture': BimanualSutureParams}

# yaw, pitch, insertion (m), roll, wrist_pitch, wrist_yaw, jaw. With the nominal camera, a
# negative yaw moves either band to the right of the image; PSM1 enters from the top, PSM2
# (mirrored about the camera's horizontal plane) from the bottom.
PSM1_WAYPOINTS = {
    'start': np.array([0.35, -0.15, 0.095, 0.3, 0.2, 0.0, 0.0]),
    'high': np.array([0.55, 0.3, 0.085, 1.0, 0.4, -0.3, 0.0]),
    # the end of the throw: deep, low in the image, where PSM2's shaft passes in front
    'low': np.array([0.0, -0.15, 0.1, -0.5, -0.4, 0.4, 0.0]),
    'release': np.array([0.0, -0.15, 0.1, -0.5, -0.4, 0.4, 0.8]),
    'out': np.array([-1.5, -0.4, 0.1, 0.2, 0.0, 0.0, 0.3]),  # band beyond the right edge
}
PSM2_WAYPOINTS = {
    'hold': np.array([-0.55, 0.15, 0.095, -0.3, 0.2, 0.1, 0.0]),
    # pulled back: its shaft near the camera, in front of PSM1's band when they line up
    'back_right': np.array([-0.6, 0.0, 0.06, -0.2, 0.1, 0.0, 0.0]),
    # in line with PSM1's shaft in the image and nearer the camera: PSM1's band fully hidden
    'front': np.array([0.0, 0.0, 0.06, 0.0, 0.0, 0.0, 0.3]),
    'back_left': np.array([0.6, 0.0, 0.06, 0.2, -0.1, 0.0, 0.6]),
    'take_open': np.array([0.12, -0.15, 0.085, 0.4, -0.2, 0.0, 0.9]),
    'take': np.array([0.12, -0.15, 0.085, 0.4, -0.2, 0.0, 0.0]),
    'pull': np.array([0.45, 0.3, 0.09, 0.8, 0.3, -0.2, 0.0]),
    'out': np.array([1.5, 0.4, 0.1, 0.5, 0.0, 0.0, 0.3]),  # band beyond the left edge
}
# (duration s, PSM1 waypoint, PSM2 waypoint, PSM1 bulge (yaw, pitch, insertion)): 20 s
PLAN = (
    (1.0, 'start', 'hold', (0.0, 0.0, 0.0)),
    (2.2, 'high', 'hold', (0.0, 0.12, 0.0)),          # reach
    (0.5, 'high', 'hold', (0.0, 0.0, 0.0)),
    (2.0, 'low', 'hold', (-0.15, 0.0, 0.01)),         # the throw: an arc, deeper mid-way
    (0.4, 'low', 'hold', (0.0, 0.0, 0.0)),
    (1.0, 'low', 'back_right', (0.0, 0.0, 0.0)),      # PSM2 pulls back
    (1.3, 'low', 'front', (0.0, 0.0, 0.0)),           # ... and passes in front of PSM1
    (0.4, 'low', 'front', (0.0, 0.0, 0.0)),
    (1.3, 'low', 'back_left', (0.0, 0.0, 0.0)),
    (1.5, 'low', 'take_open', (0.0, 0.0, 0.0)),       # PSM2 comes to the needle
    (0.6, 'low', 'take', (0.0, 0.0, 0.0)),            # PSM2 closes on it
    (0.6, 'release', 'take', (0.0, 0.0, 0.0)),        # PSM1 lets go
    (2.0, 'out', 'pull', (0.0, 0.1, 0.0)),            # PSM1 leaves the view, PSM2 pulls
    (1.0, 'out', 'pull', (0.0, 0.0, 0.0)),
    (1.6, 'start', 'out', (0.0, 0.0, 0.0)),           # PSM2 leaves, PSM1 comes back
    (1.0, 'start', 'out', (0.0, 0.0, 0.0)),
    (2.6, 'start', 'hold', (0.0, 0.0, 0.0)),          # PSM2 back to its hold
)
# the waypoints that make the events keep their values (out of view, the pass in front)
UNJITTERED = {'out', 'back_right', 'front', 'back_left', 'low', 'release'}


def _jittered(waypoints: dict[str, NDArray[np.float64]], rng: np.random.Generator,
              jitter_rad: float) -> dict[str, NDArray[np.float64]]:
    scale = np.array([1.0, 1.0, 0.1, 1.0, 1.0, 1.0, 1.0])
    out = {}
    for name in sorted(waypoints):
        noise = rng.uniform(-1.0, 1.0, N_JOINTS) * jitter_rad * scale
        out[name] = waypoints[name] + (0.0 if name in UNJITTERED else noise)
    return out


def bimanual_suture_trajectories(params: BimanualSutureParams, seed: int
                                 ) -> dict[str, WaypointTrajectory]:
    """Return PSM1's and PSM2's loops of the bimanual suture (one time base)."""
    rng = np.random.default_rng(seed)
    way1 = _jittered(PSM1_WAYPOINTS, rng, params.jitter_rad)
    way2 = _jittered(PSM2_WAYPOINTS, rng, params.jitter_rad)
    segments1, segments2 = [], []
    for duration_s, name1, name2, (yaw, pitch, insertion) in PLAN:
        bulge = np.zeros(N_JOINTS)
        bulge[:3] = (yaw, pitch, insertion)
        segments1.append(Segment(duration_s / params.speed, way1[name1], bulge))
        segments2.append(Segment(duration_s / params.speed, way2[name2]))
    return {PSM: WaypointTrajectory(way1[PLAN[-1][1]], segments1),
            PSM2: WaypointTrajectory(way2[PLAN[-1][2]], segments2)}


def is_bimanual(preset: str) -> bool:
    """Return True for a preset that commands both PSMs."""
    return preset in BIMANUAL_PRESET_PARAMS


def all_preset_params() -> dict[str, type]:
    """Return every preset's parameter class: the one-arm presets, then the two-arm ones."""
    return {**PRESET_PARAMS, **BIMANUAL_PRESET_PARAMS}


def make_arm_trajectories(preset: str, params: Any, seed: int) -> dict[str, Trajectory]:
    """Return the trajectory of every arm a preset commands ({PSM1: ...} for one arm)."""
    if preset == 'bimanual_suture':
        return dict(bimanual_suture_trajectories(params, seed))
    return {PSM: make_trajectory(preset, params, seed)}
