"""
The MuJoCo simulator of the scene: physics in lockstep with the camera, off-screen rendering.

No ROS here. Each call of step() advances sim time by exactly one frame period (the physics
timestep is the frame period divided by a whole number of substeps, about 1 ms), with the
position servos following the commanded trajectory, then renders the ECM camera.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
import time

from common_pkg.contract import CAMERA_SITE, ECM, OPTICAL_FRAME, PSM
import mujoco
import numpy as np
from numpy.typing import NDArray
from sim_pkg import dh
from sim_pkg.errors import ModelError, ParameterError, RenderError
from sim_pkg.model_files import scene_model_path
from sim_pkg.scenario import Scenario
from sim_pkg.trajectories import make_trajectory, PSM_COMMAND_JOINTS

PSM_PREFIX = f'{PSM}_'
ECM_PREFIX = f'{ECM}_'
CAMERA_NAME = CAMERA_SITE
BAND_GEOM = f'{PSM}_band'
MAX_PHYSICS_TIMESTEP_S = 0.001
PSM_JOINT_NAMES = tuple(f'{PSM_PREFIX}{n}' for n in PSM_COMMAND_JOINTS)  # incl. PSM1_jaw
ECM_JOINT_NAMES = tuple(f'{ECM_PREFIX}{j.name}' for j in dh.ECM_JOINTS)


@dataclass(frozen=True)
class SimFrame:
    """One camera frame and the measured joint states at its instant."""

    index: int  # 1 for the first frame
    t_ns: int  # sim time of the frame
    rgb: NDArray[np.uint8] | None  # H x W x 3, top row first; None when rendering is off
    joint_positions: dict[str, float]  # by MJCF joint name
    joint_velocities: dict[str, float]
    joint_commands: dict[str, float]  # PSM commands at t_ns
    render_s: float  # wall time spent rendering this frame


def camera_matrix(width: int, height: int, fovy_deg: float) -> NDArray[np.float64]:
    """
    Return K of MuJoCo's pinhole camera, pixel centres at integer coordinates.

    MuJoCo's fovy is the full vertical field of view with square pixels; its image spans
    [0, width] x [0, height] in pixel-edge coordinates, so the centre is at (w-1)/2, (h-1)/2.
    """
    f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0],
                     [0.0, 0.0, 1.0]])


def substeps_per_frame(rate_hz: float) -> int:
    """Return the number of physics steps per frame (timestep <= 1 ms)."""
    return max(1, math.ceil(1.0 / (rate_hz * MAX_PHYSICS_TIMESTEP_S) - 1e-9))


class Simulator:
    """MuJoCo scene driven by a scenario; step() returns one SimFrame."""

    def __init__(self, scenario: Scenario, model_path: Path | None = None,
                 render: bool = True) -> None:
        """
        Load the model, apply the scenario, set the arm on its trajectory at t = 0.

        :param render: create the off-screen renderer (False: physics only, rgb is None).
        """
        self.scenario = scenario
        cam = scenario.camera
        if cam.width < 1 or cam.height < 1:
            raise ParameterError(f'image size must be positive, got {cam.width}x{cam.height}')
        if not cam.rate_hz > 0.0:
            raise ParameterError(f'rate_hz must be > 0, got {cam.rate_hz}')
        path = model_path or scene_model_path()
        try:
            self.model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as exc:
            raise ModelError(f'cannot load model {path}: {exc}') from exc
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.rate_hz = float(cam.rate_hz)
        self.n_substeps = substeps_per_frame(self.rate_hz)
        m.opt.timestep = 1.0 / (self.rate_hz * self.n_substeps)
        self.width, self.height = cam.width, cam.height
        self.K = camera_matrix(cam.width, cam.height, cam.fovy_deg)
        try:
            self._cam_id = m.camera(CAMERA_NAME).id
            band_id = m.geom(BAND_GEOM).id
            self._psm_qadr = [m.joint(n).qposadr[0] for n in PSM_JOINT_NAMES]
            self._psm_dadr = [m.joint(n).dofadr[0] for n in PSM_JOINT_NAMES]
            self._psm_act = [m.actuator(f'{n}_servo').id for n in PSM_JOINT_NAMES]
            self._ecm_qadr = [m.joint(n).qposadr[0] for n in ECM_JOINT_NAMES]
            self._ecm_act = [m.actuator(f'{n}_servo').id for n in ECM_JOINT_NAMES]
        except KeyError as exc:
            raise ModelError(f'model {path} lacks a named element: {exc}') from exc
        self.joint_names = [m.joint(i).name for i in range(m.njnt)]
        self._qadr = np.array([m.jnt_qposadr[i] for i in range(m.njnt)])
        self._dadr = np.array([m.jnt_dofadr[i] for i in range(m.njnt)])
        m.cam_fovy[self._cam_id] = cam.fovy_deg
        m.geom_rgba[band_id, :3] = scenario.band_rgb
        self._apply_lighting()
        self.trajectory = make_trajectory(scenario.trajectory.preset,
                                          scenario.trajectory.params, scenario.seed)
        self._ecm_q = np.array([scenario.ecm.as_dict()[j.name] for j in dh.ECM_JOINTS])
        self.frame_index = 0
        self._reset_state()
        self._renderer: mujoco.Renderer | None = None
        self._rgb_buffer: NDArray[np.uint8] | None = None
        if render:
            self._make_renderer()

    # --- set-up ------------------------------------------------------------------------
    def _apply_lighting(self) -> None:
        m, light = self.model, self.scenario.lighting
        m.vis.headlight.ambient[:] = light.headlight_ambient
        m.vis.headlight.diffuse[:] = light.headlight_diffuse
        overhead = m.light('overhead').id
        m.light_diffuse[overhead] = light.overhead_diffuse
        m.light_castshadow[overhead] = light.shadows
        m.light_diffuse[m.light('ECM_scope_light').id] = light.scope_light_diffuse

    def _make_renderer(self) -> None:
        m = self.model
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, self.width)
        m.vis.global_.offheight = max(m.vis.global_.offheight, self.height)
        try:
            self._renderer = mujoco.Renderer(m, height=self.height, width=self.width)
        except Exception as exc:  # mujoco raises several types for GL set-up failures
            raise RenderError(f'cannot create the off-screen renderer (MUJOCO_GL='
                              f'{os.environ.get("MUJOCO_GL")}): {exc}') from exc
        self._rgb_buffer = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def _reset_state(self) -> None:
        d = self.data
        mujoco.mj_resetData(self.model, d)
        q0 = self.trajectory(0.0)
        d.qpos[self._psm_qadr] = q0
        d.qpos[self._ecm_qadr] = self._ecm_q
        d.ctrl[self._psm_act] = q0
        d.ctrl[self._ecm_act] = self._ecm_q
        mujoco.mj_forward(self.model, d)

    # --- running -----------------------------------------------------------------------
    @property
    def frame_period_ns(self) -> int:
        """Return the nominal frame period in ns (stamps use exact k / rate)."""
        return round(1e9 / self.rate_hz)

    def time_ns(self, index: int) -> int:
        """Return the sim time of frame index (frame k at k / rate, exactly rounded)."""
        return round(index * 1e9 / self.rate_hz)

    def advance(self) -> None:
        """Advance physics by one frame period, following the trajectory."""
        m, d = self.model, self.data
        t0 = self.frame_index / self.rate_hz
        dt = m.opt.timestep
        # commands at the end of each substep: the servo aims at where the arm must be next
        t_sub = t0 + dt * np.arange(1, self.n_substeps + 1)
        commands = self.trajectory(t_sub)
        for k in range(self.n_substeps):
            d.ctrl[self._psm_act] = commands[k]
            mujoco.mj_step(m, d)
        self.frame_index += 1
        d.time = self.frame_index / self.rate_hz  # no float drift over long runs
        # mj_step leaves poses of the state before its last integration: recompute them so
        # the rendered image, the site poses and the reported joint state are one instant
        mujoco.mj_forward(m, d)
        self._last_command = commands[-1]

    def render(self) -> tuple[NDArray[np.uint8], float]:
        """Render the ECM camera now; return (rgb H x W x 3 top row first, seconds)."""
        if self._renderer is None:
            raise RenderError('the simulator was created with render=False')
        start = time.perf_counter()
        self._renderer.update_scene(self.data, camera=self._cam_id)
        rgb = self._renderer.render(out=self._rgb_buffer).copy()
        return rgb, time.perf_counter() - start

    def joint_state(self) -> tuple[dict[str, float], dict[str, float]]:
        """Return measured (positions, velocities) by MJCF joint name."""
        q = self.data.qpos[self._qadr]
        v = self.data.qvel[self._dadr]
        return (dict(zip(self.joint_names, q.tolist())),
                dict(zip(self.joint_names, v.tolist())))

    def step(self, render: bool = True) -> SimFrame:
        """Advance one frame period, then render (unless render is False) and return it."""
        self.advance()
        positions, velocities = self.joint_state()
        rgb, render_s = (None, 0.0)
        if render and self._renderer is not None:
            rgb, render_s = self.render()
        return SimFrame(index=self.frame_index, t_ns=self.time_ns(self.frame_index), rgb=rgb,
                        joint_positions=positions, joint_velocities=velocities,
                        joint_commands=dict(zip(PSM_JOINT_NAMES, self._last_command.tolist())),
                        render_s=render_s)

    def frames_for_duration(self, duration_s: float) -> int:
        """Return how many frames fit in duration_s of sim time."""
        return int(math.floor(duration_s * self.rate_hz + 1e-9))

    # --- geometry helpers (for tests and tools) ----------------------------------------
    def site_pose(self, name: str) -> NDArray[np.float64]:
        """Return the 4x4 world pose of a site at the current state."""
        s = self.data.site(name)
        t = np.eye(4)
        t[:3, :3] = s.xmat.reshape(3, 3)
        t[:3, 3] = s.xpos
        return t

    def site_in_camera(self, name: str) -> NDArray[np.float64]:
        """Return the 4x4 pose of a site in ECM_camera_optical."""
        return np.linalg.inv(self.site_pose(OPTICAL_FRAME)) @ self.site_pose(name)

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> 'Simulator':
        """Return self."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the renderer."""
        self.close()
