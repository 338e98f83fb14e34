"""
The MuJoCo simulator of the scene: physics in lockstep with the camera, off-screen rendering.

No ROS here. Each call of step() advances sim time by exactly one frame period (the physics
timestep is the frame period divided by a whole number of substeps, about 1 ms), with the
position servos following the commanded trajectory, then renders the ECM camera.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import time

from common_pkg.contract import (CAMERA_SITE, ECM, OPTICAL_FRAME, PSM, stereo_camera_site,
                                 STEREO_EYES, stereo_optical_frame)
import mujoco
import numpy as np
from numpy.typing import NDArray
from sim_pkg import dh
from sim_pkg.arms import ArmDrive, footprint_geom_ids, load_scene_model, show_arm
from sim_pkg.arms_config import KNOWN_ARMS
from sim_pkg.bimanual import make_arm_trajectories
from sim_pkg.camera_effects import (CameraPipeline, decode_rgb8, distortion_source_map,
                                    frame_dropped, RIGHT_NOISE_STREAM, subframe_steps)
from sim_pkg.errors import ModelError, ParameterError, RenderError
from sim_pkg.marker_mask import MarkerMaskRenderer
from sim_pkg.model_files import scene_model_path
from sim_pkg.scenario import Scenario
from sim_pkg.scene_conditions import SceneConditions
from sim_pkg.stereo import eye_offset_m
from sim_pkg.trajectories import EcmTrajectory, PSM_COMMAND_JOINTS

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
    dropped: bool = False  # the camera dropped this frame: no image (rgb None)
    # the band's visibility truth (H x W mono8: 255 visible, 128 hidden, 0 elsewhere), when
    # the simulator was made with marker_mask=True and the frame was rendered; else None
    marker_mask: NDArray[np.uint8] | None = None
    # stereo (camera.stereo): rgb is the left eye's image and this the right eye's, rendered
    # at the same instant (the mask is the left eye's); None in mono
    rgb_right: NDArray[np.uint8] | None = None
    # with more than one arm (scenario arms): every arm's mask by arm name (marker_mask is
    # PSM1's); empty for one arm
    arm_marker_masks: dict[str, NDArray[np.uint8]] = field(default_factory=dict)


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
                 render: bool = True, camera_effects: bool = True,
                 marker_mask: bool = False) -> None:
        """
        Load the model, apply the scenario, set the arm on its trajectory at t = 0.

        :param render: create the off-screen renderer (False: physics only, rgb is None).
        :param camera_effects: apply the scenario's camera effects (False: the plain render).
        :param marker_mask: also render the band's visibility mask of every rendered frame.
        """
        self.scenario = scenario
        cam = scenario.camera
        if cam.width < 1 or cam.height < 1:
            raise ParameterError(f'image size must be positive, got {cam.width}x{cam.height}')
        if not cam.rate_hz > 0.0:
            raise ParameterError(f'rate_hz must be > 0, got {cam.rate_hz}')
        path = model_path or scene_model_path()
        # a one-arm scenario: the model without PSM2 (`sim_pkg.arms`), bit for bit one arm's
        self.model = load_scene_model(path, scenario.arms, KNOWN_ARMS)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.rate_hz = float(cam.rate_hz)
        self.n_substeps = substeps_per_frame(self.rate_hz)
        m.opt.timestep = 1.0 / (self.rate_hz * self.n_substeps)
        self.width, self.height = cam.width, cam.height
        self.K = camera_matrix(cam.width, cam.height, cam.fovy_deg)
        try:
            self._cam_id = m.camera(CAMERA_NAME).id
            # the cameras rendered each frame: the mono camera, or the left and right eyes;
            # the first is the reference (the mask's, and SimFrame.rgb's)
            self._eye_cam_ids = ([m.camera(stereo_camera_site(e)).id for e in STEREO_EYES]
                                 if cam.stereo is not None else [self._cam_id])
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
        for cam_id in {self._cam_id, *self._eye_cam_ids}:
            m.cam_fovy[cam_id] = cam.fovy_deg
        self.stereo = cam.stereo
        if cam.stereo is not None:
            self._place_eyes(cam.stereo.baseline_m)
        m.geom_rgba[band_id, :3] = scenario.band_rgb
        self._band_id = band_id
        self._apply_lighting()
        # lights, materials, texture, fog, scene objects: before the renderer uploads textures
        self.conditions = SceneConditions(m, scenario)
        trajectories = make_arm_trajectories(scenario.trajectory.preset,
                                             scenario.trajectory.params, scenario.seed)
        self.trajectory = trajectories[PSM]
        # the other arms (PSM2): shown, coloured and driven on their own trajectories
        self.arms = scenario.arms
        self._other_arms = [ArmDrive(m, arm, trajectories[arm]) for arm in scenario.arms
                            if arm != PSM]
        self._arm_bands = {PSM: (band_id, footprint_geom_ids(m, PSM))}
        for drive in self._other_arms:
            band = show_arm(m, drive.arm, scenario.band_rgb_of(drive.arm))
            self._arm_bands[drive.arm] = (band, footprint_geom_ids(m, drive.arm))
        self._ecm_q = np.array([scenario.ecm.as_dict()[j.name] for j in dh.ECM_JOINTS])
        motion = scenario.ecm.motion
        self.ecm_trajectory = EcmTrajectory(self._ecm_q, motion.amplitude, motion.period_s,
                                            motion.phase_deg, motion.ramp_s, motion.speed) \
            if motion.moving else None
        self.frame_index = 0
        self._reset_state()
        self._setup_camera_effects(camera_effects)
        self._renderer: mujoco.Renderer | None = None
        self._rgb_buffer: NDArray[np.uint8] | None = None
        self._mask: MarkerMaskRenderer | None = None
        if render:
            self._make_renderer()
            self._make_mask_renderer(marker_mask)

    # --- set-up ------------------------------------------------------------------------
    def _place_eyes(self, baseline_m: float) -> None:
        """
        Move the stereo eyes' cameras and optical sites to the scenario's baseline.

        Each eye is the mono optical frame moved by `eye_offset_m` along its own x axis (the
        truth model places its frames by the same function); the orientation stays the mono
        camera's, so the pair stays parallel and rectified.
        """
        m = self.model
        mono = m.site(OPTICAL_FRAME).id
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, m.site_quat[mono])
        for eye, cam_id in zip(STEREO_EYES, self._eye_cam_ids):
            xyz_m = m.site_pos[mono] + rotation.reshape(3, 3) @ eye_offset_m(eye, baseline_m)
            m.site_pos[m.site(stereo_optical_frame(eye)).id] = xyz_m
            m.cam_pos[cam_id] = xyz_m

    def _apply_lighting(self) -> None:
        m, light = self.model, self.scenario.lighting
        m.vis.headlight.ambient[:] = light.headlight_ambient
        m.vis.headlight.diffuse[:] = light.headlight_diffuse
        overhead = m.light('overhead').id
        m.light_diffuse[overhead] = light.overhead_diffuse
        m.light_castshadow[overhead] = light.shadows
        m.light_diffuse[m.light('ECM_scope_light').id] = light.scope_light_diffuse

    def _make_mask_renderer(self, enabled: bool) -> None:
        """Set up the visibility mask: at the image's size, through the same lens."""
        for renderer in (self._renderer, self._ideal_renderer):
            if renderer is not None:
                self.conditions.configure_scene(renderer.scene)
        if not enabled:
            return
        source_map = None
        effects = self.scenario.camera.effects
        if self._camera is not None and effects.distortion_on:
            # the published image is distorted: the mask goes through the same map (nearest)
            source_map = distortion_source_map(self.K, effects.distortion, self.width,
                                               self.height)
            source_map = source_map + np.array(self._camera.margin_px, dtype=np.float64)
        ideal = self._ideal_renderer is not None
        self._mask = MarkerMaskRenderer(
            self._ideal_renderer if ideal else self._renderer, self._eye_cam_ids[0],
            self._band_id,
            model=self.model, fovy_deg=self._ideal_fovy_deg if ideal else None,
            source_map=source_map, arms=self._arm_bands if self._other_arms else None)

    def render_marker_mask(self) -> NDArray[np.uint8]:
        """Return the band's visibility mask of the current state (H x W mono8)."""
        if self._mask is None:
            raise RenderError('the simulator was created without marker_mask (or rendering)')
        return self._mask.render(self.data)

    def render_arm_marker_masks(self) -> dict[str, NDArray[np.uint8]]:
        """Return every arm's visibility mask of the current state, by arm name."""
        if self._mask is None:
            raise RenderError('the simulator was created without marker_mask (or rendering)')
        if not self._other_arms:
            return {PSM: self._mask.render(self.data)}
        return self._mask.render_arms(self.data)

    def _make_renderer(self) -> None:
        m = self.model
        width, height = self.width, self.height
        if self._camera is not None:
            width, height = self._camera.render_size  # larger when distortion needs a margin
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
        m.vis.global_.offheight = max(m.vis.global_.offheight, height)
        try:
            self._renderer = mujoco.Renderer(m, height=self.height, width=self.width)
            if (width, height) != (self.width, self.height):
                self._ideal_renderer = mujoco.Renderer(m, height=height, width=width)
        except Exception as exc:  # mujoco raises several types for GL set-up failures
            raise RenderError(f'cannot create the off-screen renderer (MUJOCO_GL='
                              f'{os.environ.get("MUJOCO_GL")}): {exc}') from exc
        self._rgb_buffer = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._ideal_buffer = np.empty((height, width, 3), dtype=np.uint8)
        # the same focal length over the larger render: its field of view is wider
        self._ideal_fovy_deg = math.degrees(2.0 * math.atan(0.5 * height / self.K[1, 1]))

    # --- camera effects (sim_pkg.camera_effects): the render becomes the published image --
    def _setup_camera_effects(self, enabled: bool) -> None:
        """Build the camera pipeline when the scenario asks for any camera effect."""
        sc = self.scenario
        effects = sc.camera.effects
        self._camera: CameraPipeline | None = None
        self._cameras: list[CameraPipeline] = []  # one per eye (the mono camera: one)
        self._ideal_renderer: mujoco.Renderer | None = None
        self._blur_steps: frozenset[int] = frozenset()
        self._capture_steps: frozenset[int] = frozenset()
        self._blur_sums: list[NDArray[np.float32] | None] = [None] * len(self._eye_cam_ids)
        self._subframe_s = 0.0
        self.frames_dropped = 0
        if not (enabled and effects.image_effects_on):
            return
        try:
            self._camera = CameraPipeline(effects, self.K, self.width, self.height, sc.seed)
        except ValueError as exc:  # only the distortion can be refused here
            raise ParameterError(f'{sc.source}: camera.distortion {list(effects.distortion)}: '
                                 f'{exc}') from None
        # the right eye: the same lens and sensor, its own seeded noise
        self._cameras = [self._camera] + [self._camera.with_noise_stream(RIGHT_NOISE_STREAM)
                                          for _ in self._eye_cam_ids[1:]]
        # the last step of the window is the frame instant, rendered by step() itself
        steps = subframe_steps(effects.exposure_time_s, self.model.opt.timestep,
                               self.n_substeps)
        self._blur_steps = frozenset(steps[:-1])
        if self._blur_steps:
            self._blur_data = mujoco.MjData(self.model)
            self._state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
            self._state = np.empty(mujoco.mj_stateSize(self.model, self._state_spec))

    def _render_ideal(self, data: mujoco.MjData, eye: int = 0) -> NDArray[np.uint8]:
        """
        Render an eye's ideal pinhole image of data (with the distortion margin, if any).

        The result is the renderer's buffer, shared by the eyes: decode it before the next.
        """
        cam_id = self._eye_cam_ids[eye]
        if self._ideal_renderer is None:
            self._renderer.update_scene(data, camera=cam_id)
            return self._renderer.render(out=self._rgb_buffer)
        m = self.model
        fovy_deg = float(m.cam_fovy[cam_id])
        m.cam_fovy[cam_id] = self._ideal_fovy_deg
        try:
            self._ideal_renderer.update_scene(data, camera=cam_id)
        finally:
            m.cam_fovy[cam_id] = fovy_deg
        return self._ideal_renderer.render(out=self._ideal_buffer)

    def _add_subframe(self) -> None:
        """
        Add the state just stepped to the exposure's sum in linear light.

        The render uses a copy of the state, so the physics goes on exactly as without blur.
        """
        start = time.perf_counter()
        m, scratch = self.model, self._blur_data
        mujoco.mj_getState(m, self.data, self._state, self._state_spec)
        mujoco.mj_setState(m, scratch, self._state, self._state_spec)
        mujoco.mj_forward(m, scratch)
        for eye, total in enumerate(self._blur_sums):
            linear = decode_rgb8(self._render_ideal(scratch, eye))
            self._blur_sums[eye] = linear if total is None else total + linear
        self._subframe_s += time.perf_counter() - start

    def _render_published(self) -> tuple[list[NDArray[np.uint8]], float]:
        """Render each eye at the frame instant, average its sub-frames, post-process."""
        start = time.perf_counter()
        images = []
        for eye, blur_sum in enumerate(self._blur_sums):
            linear = decode_rgb8(self._render_ideal(self.data, eye))
            if blur_sum is not None:
                linear = (blur_sum + linear) * np.float32(1.0 / (len(self._blur_steps) + 1))
            images.append(self._cameras[eye].process(linear, self.frame_index))
        return images, time.perf_counter() - start + self._subframe_s

    def _reset_state(self) -> None:
        d = self.data
        mujoco.mj_resetData(self.model, d)
        q0 = self.trajectory(0.0)
        d.qpos[self._psm_qadr] = q0
        d.qpos[self._ecm_qadr] = self._ecm_q
        d.ctrl[self._psm_act] = q0
        d.ctrl[self._ecm_act] = self._ecm_q
        for drive in self._other_arms:
            drive.reset(d)
        mujoco.mj_forward(self.model, d)
        self.conditions.update(d, 0.0)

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
        ecm_commands = None if self.ecm_trajectory is None else self.ecm_trajectory(t_sub)
        for drive in self._other_arms:
            drive.plan(t_sub)
        for k in range(self.n_substeps):
            d.ctrl[self._psm_act] = commands[k]
            for drive in self._other_arms:
                drive.command(d, k)
            if ecm_commands is not None:
                d.ctrl[self._ecm_act] = ecm_commands[k]
            mujoco.mj_step(m, d)
            if k in self._capture_steps:  # motion blur: a sub-frame of the exposure
                self.conditions.update(d, float(t_sub[k]))  # the objects move within it too
                self._add_subframe()
        self.frame_index += 1
        d.time = self.frame_index / self.rate_hz  # no float drift over long runs
        # mj_step leaves poses of the state before its last integration: recompute them so
        # the rendered image, the site poses and the reported joint state are one instant
        mujoco.mj_forward(m, d)
        self.conditions.update(d, self.frame_index / self.rate_hz)
        self._last_command = commands[-1]

    def render(self) -> tuple[NDArray[np.uint8], float]:
        """
        Render the ECM camera now; return (rgb H x W x 3 top row first, seconds).

        The reference camera: the mono camera, or in stereo the left eye (`render_eyes`).
        """
        images, render_s = self.render_eyes(self._eye_cam_ids[:1])
        return images[0], render_s

    def render_eyes(self, camera_ids: list[int] | None = None
                    ) -> tuple[list[NDArray[np.uint8]], float]:
        """
        Render every camera of a frame now, one context for all: mono one, stereo left, right.

        :returns: (the rgb images, H x W x 3 top row first, in `STEREO_EYES` order; seconds).
        """
        if self._renderer is None:
            raise RenderError('the simulator was created with render=False')
        start = time.perf_counter()
        images = []
        for cam_id in self._eye_cam_ids if camera_ids is None else camera_ids:
            self._renderer.update_scene(self.data, camera=cam_id)
            images.append(self._renderer.render(out=self._rgb_buffer).copy())
        return images, time.perf_counter() - start

    def joint_state(self) -> tuple[dict[str, float], dict[str, float]]:
        """Return measured (positions, velocities) by MJCF joint name."""
        q = self.data.qpos[self._qadr]
        v = self.data.qvel[self._dadr]
        return (dict(zip(self.joint_names, q.tolist())),
                dict(zip(self.joint_names, v.tolist())))

    def step(self, render: bool = True) -> SimFrame:
        """Advance one frame period, then render (unless render is False) and return it."""
        sc = self.scenario
        dropped = frame_dropped(sc.seed, self.frame_index + 1,
                                sc.camera.effects.drop_probability)
        rendering = render and not dropped and self._renderer is not None
        self._capture_steps = self._blur_steps if rendering else frozenset()
        self._blur_sums = [None] * len(self._eye_cam_ids)
        self._subframe_s = 0.0
        self.advance()
        positions, velocities = self.joint_state()
        rgb, rgb_right, render_s, mask = (None, None, 0.0, None)
        arm_masks: dict[str, NDArray[np.uint8]] = {}
        if dropped:  # both images of a stereo pair
            self.frames_dropped += 1
        elif rendering:
            images, render_s = (self.render_eyes() if self._camera is None
                                else self._render_published())
            rgb = images[0]
            rgb_right = images[1] if len(images) > 1 else None
            if self._mask is not None and self._other_arms:
                arm_masks = self._mask.render_arms(self.data)
                mask = arm_masks[PSM]
            elif self._mask is not None:
                # the mask at the frame instant (the end of a motion-blurred exposure)
                mask = self._mask.render(self.data)
        commands = dict(zip(PSM_JOINT_NAMES, self._last_command.tolist()))
        for drive in self._other_arms:
            commands.update(drive.last_commands())
        return SimFrame(index=self.frame_index, t_ns=self.time_ns(self.frame_index), rgb=rgb,
                        joint_positions=positions, joint_velocities=velocities,
                        joint_commands=commands,
                        render_s=render_s, dropped=dropped, marker_mask=mask,
                        rgb_right=rgb_right, arm_marker_masks=arm_masks)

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

    def site_in_camera(self, name: str, frame: str = OPTICAL_FRAME) -> NDArray[np.float64]:
        """Return the 4x4 pose of a site in an optical frame (ECM_camera_optical, ...)."""
        return np.linalg.inv(self.site_pose(frame)) @ self.site_pose(name)

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._ideal_renderer is not None:
            self._ideal_renderer.close()
            self._ideal_renderer = None

    def __enter__(self) -> 'Simulator':
        """Return self."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the renderer."""
        self.close()
