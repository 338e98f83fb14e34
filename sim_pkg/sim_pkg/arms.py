"""
The scene's PSMs on the MuJoCo model: which are loaded, shown, coloured and driven.

No ROS here. The model file holds PSM1 and PSM2 (PSM2's geoms hidden, `scene_generator`).
A one-arm scenario gets the model compiled without PSM2 (`load_scene_model`): the same
bodies, joints, actuators and geoms in the same order as a model that never had it, so its
physics and images are bit for bit those of the one-arm scene (extra joints would change
the rounding of MuJoCo's unrolled sums over all degrees of freedom by about 1e-17 rad). A
scenario with PSM2 shows its geoms (`show_arm`) and drives it like PSM1 (`ArmDrive`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray
from sim_pkg.errors import ModelError
from sim_pkg.scene_conditions import SHOWN_GROUP
from sim_pkg.scene_generator import BAND_GROUP
from sim_pkg.trajectories import PSM_COMMAND_JOINTS, Trajectory

# The geoms of an arm that make the band's footprint in the visibility mask (its band, and
# the shaft that hides the band's end caps), by suffix of the arm's prefix.
FOOTPRINT_GEOMS = ('band', 'shaft')


def arm_joint_names(arm: str) -> tuple[str, ...]:
    """Return an arm's commanded MJCF joints in ``PSM_COMMAND_JOINTS`` order (with its jaw)."""
    return tuple(f'{arm}_{n}' for n in PSM_COMMAND_JOINTS)


def load_scene_model(path: Path, arms: Sequence[str], all_arms: Sequence[str]
                     ) -> mujoco.MjModel:
    """
    Compile the scene with the arms given, leaving out the other PSMs of the file.

    :param arms: the scenario's arms; every arm of ``all_arms`` not among them is removed
        (its base body with everything under it, and its actuators).
    :raises ModelError: the file cannot be read or compiled.
    """
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        absent = [a for a in all_arms if a not in arms and spec.body(f'{a}_base') is not None]
        if not absent:
            return spec.compile()
        for actuator in list(spec.actuators):
            if any(actuator.name.startswith(f'{a}_') for a in absent):
                spec.delete(actuator)
        for arm in absent:
            spec.delete(spec.body(f'{arm}_base'))
        return spec.compile()
    except ValueError as exc:
        raise ModelError(f'cannot load model {path}: {exc}') from exc


def arm_geom_ids(model: mujoco.MjModel, arm: str) -> list[int]:
    """Return the ids of an arm's geoms (their names start with ``<arm>_``)."""
    prefix = f'{arm}_'
    return [g for g in range(model.ngeom) if (model.geom(g).name or '').startswith(prefix)]


def footprint_geom_ids(model: mujoco.MjModel, arm: str) -> list[int]:
    """Return the ids of an arm's band and shaft (the band's footprint in the mask)."""
    return [model.geom(f'{arm}_{n}').id for n in FOOTPRINT_GEOMS]


def show_arm(model: mujoco.MjModel, arm: str, band_rgb: Sequence[float]) -> int:
    """
    Show a hidden arm as PSM1 is shown and colour its band; return the band's geom id.

    Band and shaft go into BAND_GROUP (the mask's footprint render), the rest into the
    group of the opaque scene geoms.
    """
    footprint = set(footprint_geom_ids(model, arm))
    for g in arm_geom_ids(model, arm):
        model.geom_group[g] = BAND_GROUP if g in footprint else SHOWN_GROUP
    band = model.geom(f'{arm}_band').id
    model.geom_rgba[band, :3] = band_rgb
    return band


class ArmDrive:
    """A PSM's joints and position servos on the model, following its trajectory."""

    def __init__(self, model: mujoco.MjModel, arm: str, trajectory: Trajectory) -> None:
        """
        Look up the arm's joints and servos.

        :raises ModelError: the model lacks one of them.
        """
        self.arm = arm
        self.joint_names = arm_joint_names(arm)
        self.trajectory = trajectory
        try:
            self.qadr = [model.joint(n).qposadr[0] for n in self.joint_names]
            self.act = [model.actuator(f'{n}_servo').id for n in self.joint_names]
        except KeyError as exc:
            raise ModelError(f'the model lacks a joint or servo of {arm}: {exc}') from exc
        self.commands: NDArray[np.float64] = np.zeros((1, len(self.joint_names)))

    def reset(self, data: mujoco.MjData) -> None:
        """Put the arm at rest on its trajectory's start (positions and servo targets)."""
        q0 = self.trajectory(0.0)
        data.qpos[self.qadr] = q0
        data.ctrl[self.act] = q0
        self.commands = np.asarray(q0)[None, :]

    def plan(self, t_s: NDArray[np.float64]) -> None:
        """Compute the commands at the substep end times of a frame."""
        self.commands = self.trajectory(t_s)

    def command(self, data: mujoco.MjData, k: int) -> None:
        """Set the servo targets of substep k."""
        data.ctrl[self.act] = self.commands[k]

    def last_commands(self) -> dict[str, float]:
        """Return the commands of the frame's last substep by MJCF joint name."""
        return dict(zip(self.joint_names, self.commands[-1].tolist()))
