"""
Apply a scenario's scene conditions to the MuJoCo model, and move its scene objects per frame.

No ROS here. Lights, materials, the tissue texture and fog change the model once, before
the renderer is made (textures are uploaded then); scene objects are mocap bodies of the
model's slots, posed at every frame. With none of these keys the model is left untouched.
"""
from __future__ import annotations

import math

from common_pkg.contract import MARKER_SITE, OPTICAL_FRAME, PSM
import mujoco
import numpy as np
from numpy.typing import NDArray
from sim_pkg import dh
from sim_pkg.scenario import Scenario
from sim_pkg.scene_config import LightSpec, MaterialSpec, SceneObject
from sim_pkg.scene_generator import (HIDDEN_GROUP, nominal_camera_optical_in_world, PARKED_POS_M,
                                     scene_object_name, SIDE_LIGHT, TISSUE_TEXTURE)
from sim_pkg.trajectories import min_jerk

SCOPE_LIGHT = 'ECM_scope_light'
OVERHEAD_LIGHT = 'overhead'
SHOWN_GROUP = 0  # opaque objects: drawn, and hide the band in the visibility mask
TRANSLUCENT_GROUP = 1  # drawn, but not counted as hiding the band
JAW_GEOMS = tuple(f'{PSM}_{n}' for n in ('jaw_fixed', 'jaw_moving', 'clevis', 'wrist'))


def euler_deg_to_matrix(euler_deg: tuple[float, float, float]) -> NDArray[np.float64]:
    """Return Rx(a) Ry(b) Rz(c) (3x3) of intrinsic x-y-z angles in degrees."""
    a, b, c = (math.radians(v) for v in euler_deg)
    return (dh.rot_x(a) @ dh.rot_y(b) @ dh.rot_z(c))[:3, :3]


def object_position_at(obj: SceneObject, t_s: float) -> NDArray[np.float64]:
    """Return the object's position in its frame at t_s (min-jerk between keyframes)."""
    if obj.loop_s > 0.0:
        t_s = math.fmod(t_s, obj.loop_s)
    keys = obj.path
    if t_s <= keys[0].t_s or len(keys) == 1:
        return np.array(keys[0].xyz_m)
    for a, b in zip(keys[:-1], keys[1:]):
        if t_s < b.t_s:
            s = float(min_jerk(np.array((t_s - a.t_s) / (b.t_s - a.t_s))))
            return np.array(a.xyz_m) + s * (np.array(b.xyz_m) - np.array(a.xyz_m))
    return np.array(keys[-1].xyz_m)


def object_shown_at(obj: SceneObject, t_s: float) -> bool:
    """Return True when the object is shown at t_s (its visible intervals, [on, off))."""
    if not obj.visible:
        return True
    if obj.loop_s > 0.0:
        t_s = math.fmod(t_s, obj.loop_s)
    return any(on <= t_s < off for on, off in obj.visible)


def texture_pattern(kind: str, size_px: int, tile_m: float, scale_m: float,
                    seed: int) -> NDArray[np.float64]:
    """
    Return a seamless (periodic) pattern in [-1, 1] of size_px x size_px texels.

    One texture tile spans tile_m on the tissue; scale_m is the feature size: a checker
    square, half the period of the gradient's ripples, the noise's correlation length.
    """
    u = np.arange(size_px) / size_px
    x, y = np.meshgrid(u, u)
    periods = max(1, round(tile_m / (2.0 * scale_m)))
    if kind == 'checker':
        return np.where((np.floor(x * periods) + np.floor(y * periods)) % 2 == 0, 1.0, -1.0)
    if kind == 'gradient':
        return np.cos(2.0 * math.pi * periods * x) * np.cos(2.0 * math.pi * max(1, periods // 2)
                                                            * y)
    if kind == 'noise':
        rng = np.random.default_rng(seed)
        white = rng.standard_normal((size_px, size_px))
        f = np.fft.fftfreq(size_px) * size_px / tile_m  # cycles per metre
        fx, fy = np.meshgrid(f, f)
        sigma_m = scale_m / 2.0
        gain = np.exp(-2.0 * (math.pi * sigma_m) ** 2 * (fx ** 2 + fy ** 2))
        smooth = np.real(np.fft.ifft2(np.fft.fft2(white) * gain))
        return np.clip(smooth / (3.0 * smooth.std() + 1e-12), -1.0, 1.0)
    raise ValueError(f'unknown texture {kind!r}')


class SceneConditions:
    """A scenario's lights, materials, fog and scene objects on one MuJoCo model."""

    def __init__(self, model: mujoco.MjModel, scenario: Scenario) -> None:
        """Apply the one-off changes to the model (call before making the renderer)."""
        self.model = model
        self.scenario = scenario
        self.scene_in_world = nominal_camera_optical_in_world()
        self._apply_lights()
        self._apply_materials()
        self.fog = scenario.scene.fog
        if self.fog is not None:
            extent = float(model.stat.extent)
            model.vis.map.fogstart = self.fog.start_m / extent
            model.vis.map.fogend = self.fog.end_m / extent
            model.vis.rgba.fog[:] = (*self.fog.rgb, 1.0)
        self.objects = scenario.scene.objects
        self._slots: list[tuple[int, int]] = []  # (geom id, mocap id) per object
        used: dict[str, int] = {}
        for obj in self.objects:
            k = used.get(obj.shape, 0)
            used[obj.shape] = k + 1
            name = scene_object_name(obj.shape, k)
            gid = model.geom(name).id
            mat = model.mat(name).id
            size = np.zeros(3)
            size[:len(obj.size_m)] = obj.size_m
            model.geom_size[gid] = size
            model.geom_rbound[gid] = float(np.linalg.norm(size))
            model.mat_rgba[mat] = (*obj.rgb, obj.alpha)
            model.geom_rgba[gid] = (*obj.rgb, obj.alpha)
            model.mat_specular[mat] = obj.specular
            model.mat_shininess[mat] = obj.shininess
            self._slots.append((gid, int(model.body_mocapid[model.body(name).id])))

    @property
    def active(self) -> bool:
        """Return True when there are scene objects to move each frame."""
        return bool(self.objects)

    # --- one-off changes ---------------------------------------------------------------
    def _light(self, name: str, spec: LightSpec,
               frame_in_world: NDArray[np.float64] | None) -> None:
        if spec.is_default():
            return
        m = self.model
        i = m.light(name).id
        base_grey = float(m.light_diffuse[i][0])  # rgb alone keeps the light's grey level
        if spec.enabled is not None:
            m.light_active[i] = spec.enabled
        if spec.rgb is not None or spec.intensity is not None:
            rgb = np.array(spec.rgb if spec.rgb is not None else (1.0, 1.0, 1.0))
            grey = base_grey if spec.intensity is None else spec.intensity
            m.light_diffuse[i] = grey * rgb
        if spec.specular is not None:
            m.light_specular[i] = spec.specular
        if spec.attenuation is not None:
            m.light_attenuation[i] = spec.attenuation
        if spec.cutoff_deg is not None:
            m.light_cutoff[i] = spec.cutoff_deg
        if spec.exponent is not None:
            m.light_exponent[i] = spec.exponent
        if spec.castshadow is not None:
            m.light_castshadow[i] = spec.castshadow
        if frame_in_world is not None and (spec.pos_m is not None or spec.aim_m is not None):
            pos = m.light_pos[i].copy() if spec.pos_m is None else \
                (frame_in_world @ np.r_[spec.pos_m, 1.0])[:3]
            if spec.aim_m is not None:
                aim = (frame_in_world @ np.r_[spec.aim_m, 1.0])[:3]
                direction = (aim - pos) / np.linalg.norm(aim - pos)
                m.light_dir[i] = direction
            m.light_pos[i] = pos

    def _apply_lights(self) -> None:
        light = self.scenario.lighting
        self._light(SCOPE_LIGHT, light.scope_light, None)
        self._light(OVERHEAD_LIGHT, light.overhead_light, self.scene_in_world)
        self._light(SIDE_LIGHT, light.side_light, self.scene_in_world)

    def _material(self, mat: int, spec: MaterialSpec, geoms: tuple[int, ...]) -> None:
        m = self.model
        if spec.rgb is not None:
            m.mat_rgba[mat, :3] = spec.rgb
            for g in geoms:
                m.geom_rgba[g, :3] = spec.rgb
        if spec.specular is not None:
            m.mat_specular[mat] = spec.specular
        if spec.shininess is not None:
            m.mat_shininess[mat] = spec.shininess
        if spec.reflectance is not None:
            m.mat_reflectance[mat] = spec.reflectance

    def _apply_materials(self) -> None:
        m, mats = self.model, self.scenario.materials
        self._material(m.mat('metal').id, mats.shaft, (m.geom(f'{PSM}_shaft').id,))
        if mats.jaws is not None:
            jaw = m.mat('jaw_metal').id
            geoms = tuple(m.geom(n).id for n in JAW_GEOMS)
            for g in geoms:
                m.geom_matid[g] = jaw
            self._material(jaw, mats.jaws, geoms)
        tissue = mats.tissue
        tissue_mat, fold_mat = m.mat('tissue').id, m.mat('tissue_fold').id
        base_rgb = m.mat_rgba[tissue_mat, :3].copy()
        fold_ratio = m.mat_rgba[fold_mat, :3] / base_rgb
        self._material(tissue_mat, tissue, ())
        # the folds keep their shade relative to the tissue, and its shine
        self._material(fold_mat, MaterialSpec(
            rgb=None if tissue.rgb is None else tuple(np.clip(np.array(tissue.rgb) * fold_ratio,
                                                              0.0, 1.0)),
            specular=tissue.specular, shininess=tissue.shininess,
            reflectance=tissue.reflectance), ())
        if tissue.texture != 'none':
            self._apply_texture(tissue_mat)

    def _apply_texture(self, tissue_mat: int) -> None:
        m, tissue = self.model, self.scenario.materials.tissue
        tex = m.texture(TISSUE_TEXTURE).id
        textured = m.mat('tissue_textured').id
        n = int(m.tex_width[tex])
        tile_m = 1.0 / float(m.mat_texrepeat[textured][0])  # texuniform: repeats per metre
        pattern = texture_pattern(tissue.texture, n, tile_m, tissue.texture_scale_m,
                                  self.scenario.seed)
        rgb = m.mat_rgba[tissue_mat, :3]
        texels = np.clip(rgb[None, None, :] * (1.0 + tissue.texture_contrast
                                               * pattern[:, :, None]), 0.0, 1.0)
        nch = int(m.tex_nchannel[tex])
        adr = int(m.tex_adr[tex])
        block = np.ones((n, n, nch))
        block[:, :, :3] = texels
        m.tex_data[adr:adr + n * n * nch] = np.round(block * 255.0).astype(np.uint8).ravel()
        m.mat_specular[textured] = m.mat_specular[tissue_mat]
        m.mat_shininess[textured] = m.mat_shininess[tissue_mat]
        m.mat_reflectance[textured] = m.mat_reflectance[tissue_mat]
        m.geom_matid[m.geom('tissue').id] = textured

    def configure_scene(self, scene: mujoco.MjvScene) -> None:
        """Set the render flags the conditions need (fog) on a renderer's scene."""
        if self.fog is not None:
            scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = 1

    # --- per frame ---------------------------------------------------------------------
    def update(self, data: mujoco.MjData, t_s: float) -> None:
        """Pose and show or hide every scene object at t_s (then recompute kinematics)."""
        if not self.objects:
            return
        m = self.model
        camera = np.eye(4)
        camera[:3, :3] = data.site(OPTICAL_FRAME).xmat.reshape(3, 3)
        camera[:3, 3] = data.site(OPTICAL_FRAME).xpos
        for obj, (gid, mocap) in zip(self.objects, self._slots):
            if not object_shown_at(obj, t_s):
                m.geom_group[gid] = HIDDEN_GROUP
                data.mocap_pos[mocap] = PARKED_POS_M
                continue
            m.geom_group[gid] = SHOWN_GROUP if obj.hides_band else TRANSLUCENT_GROUP
            frame = camera if obj.frame == 'camera' else self.scene_in_world
            p = object_position_at(obj, t_s)
            rotation = frame[:3, :3] @ euler_deg_to_matrix(obj.euler_deg)
            if obj.frame == 'marker':
                origin = data.site(MARKER_SITE).xpos
                data.mocap_pos[mocap] = origin + frame[:3, :3] @ p
            else:
                data.mocap_pos[mocap] = (frame @ np.r_[p, 1.0])[:3]
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, rotation.ravel())
            data.mocap_quat[mocap] = quat
        mujoco.mj_kinematics(m, data)
