"""
Generate the MJCF scene model (models/dvrk_scene.xml) from the dVRK DH tables.

The committed XML is what everything loads; this generator documents how it was made and keeps
the DH-to-body mapping exact. Each DH joint i becomes a body whose fixed placement in its parent
is Rx(alpha) Tx(A) Rz(theta0) Tz(D0), with (theta0, D0) = (offset, D) for a revolute joint and
(theta, offset) for a prismatic one; the MuJoCo hinge or slide joint acts about or along the
body's z axis, so the MuJoCo joint value equals the dVRK joint value q.

Run: python -m sim_pkg.scene_generator [--out PATH]
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import sys

from common_pkg.contract import (DEFAULT_BAND_RGB, DEFAULT_BAND_RGB_PSM2,
                                 DEFAULT_STEREO_BASELINE_M, ECM, PSM, PSM2, stereo_camera_site,
                                 STEREO_EYES, stereo_optical_frame)
import numpy as np
from numpy.typing import NDArray
from sim_pkg import dh
from sim_pkg.stereo import eye_offset_m

# --- Scene layout (world frame: z up, tissue surface below the instruments) ----------------
# Working point the camera looks at, and its distance from the camera (m).
WORK_POINT_M = np.array([0.0, 0.0, 0.025])
CAMERA_DISTANCE_M = 0.12
# ECM joint values for which the camera is at the nominal pose (the scenarios' default).
ECM_NOMINAL_Q = (0.0, 0.0, 0.05, 0.0)
# PSM remote centre of motion and its aim point, in the nominal camera's optical frame (m).
PSM_RCM_IN_CAMERA_M = np.array([0.0, -0.025, 0.06])
PSM_AIM_IN_CAMERA_M = np.array([0.0, 0.02, 0.12])
# The second PSM works from the other side of the field. PSM1's RCM and aim point lie in the
# camera's vertical plane (optical x = 0), so their mirror about that plane is PSM1 itself;
# mirrored about the camera's horizontal plane (optical y = 0) instead, PSM2's port lies on
# the far side of the endoscope's port from PSM1's, as the two instrument ports of a bimanual
# set-up flank the camera port, and the shafts converge on the work area 74 deg apart
# (2 atan(0.045 / 0.06)), a triangulated port placement (docs/simulation.md).
MIRROR_HORIZONTAL_PLANE = np.array([1.0, -1.0, 1.0])
PSM2_RCM_IN_CAMERA_M = PSM_RCM_IN_CAMERA_M * MIRROR_HORIZONTAL_PLANE
PSM2_AIM_IN_CAMERA_M = PSM_AIM_IN_CAMERA_M * MIRROR_HORIZONTAL_PLANE
TISSUE_TOP_Z_M = -0.03
DEFAULT_FOVY_DEG = 60.0

# --- Instrument geometry (m) --------------------------------------------------------------
SHAFT_RADIUS_M = dh.PSM_SHAFT_DIAMETER_M / 2.0
SHAFT_LENGTH_M = 0.4162  # frame 3 to frame 4 (roll D)
BAND_CENTRE_FROM_WRIST_M = 0.025  # band centre, measured back along the shaft from frame 4
BAND_LENGTH_M = 0.02
BAND_RGBA = (*DEFAULT_BAND_RGB, 1.0)
BAND_RGBA_PSM2 = (*DEFAULT_BAND_RGB_PSM2, 1.0)
SHAFT_RGBA = (0.62, 0.63, 0.65, 1.0)
DARK_RGBA = (0.13, 0.13, 0.14, 1.0)
JAW_LENGTH_M = 0.012
# Geom groups: the band and its shaft alone in BAND_GROUP, so that a render with only that
# group enabled gives the band's full footprint (the visibility mask; the shaft is there
# because it hides the band's end caps, which lie inside it); the scene objects in HIDDEN_GROUP,
# which MuJoCo's default render options leave out, until a scenario shows them.
BAND_GROUP = 2
HIDDEN_GROUP = 4
# The second PSM's geoms are all in HIDDEN_GROUP in the file, so that a one-arm scenario
# renders exactly what it rendered without them; a scenario with PSM2 among its arms moves
# them into the shown groups at load (band and shaft into BAND_GROUP).

# --- Scene objects: mocap bodies a scenario may show and move (occluders, distractors) ----
# Slots per geom type; each is a mocap body with one geom, parked below the tissue and in
# HIDDEN_GROUP, so that a scenario without scene objects renders exactly as without them.
# They come after the robots' body: Pinocchio reads only the first body under worldbody.
SCENE_OBJECT_TYPES = ('box', 'ellipsoid', 'capsule', 'cylinder', 'sphere')
SCENE_OBJECT_SLOTS = 4
PARKED_POS_M = (0.0, 0.0, -1.0)
# The side light: off unless a scenario turns it on (a light placed to cast shadows).
SIDE_LIGHT = 'side_light'
# The tissue texture: its texels are written by the simulator (seeded) when a scenario asks.
TISSUE_TEXTURE = 'tissue_texture'
TISSUE_TEXTURE_SIZE_PX = 256

# --- Physics: per-joint reflected inertia and servo bandwidth -----------------------------
SERVO_OMEGA_RAD_S = 150.0
SERVO_DAMPING_RATIO = 0.7
TIMESTEP_S = 0.001


@dataclass(frozen=True)
class LinkSpec:
    """Mass properties and actuator inertia of one moving body."""

    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    com_m: tuple[float, float, float]
    armature: float  # kg m^2 (revolute) or kg (prismatic)
    damping: float


PSM_LINKS = (
    LinkSpec(0.8, (4e-3, 4e-3, 2e-3), (0.0, 0.0, 0.0), 0.05, 0.05),
    LinkSpec(0.6, (3e-3, 3e-3, 1e-3), (0.0, 0.0, 0.0), 0.05, 0.05),
    LinkSpec(0.3, (1e-3, 1e-3, 2e-4), (0.0, 0.0, 0.1), 0.5, 0.5),
    LinkSpec(0.05, (7e-4, 7e-4, 4e-7), (0.0, 0.0, -0.2), 1e-3, 1e-3),
    LinkSpec(0.004, (2e-8, 2e-8, 2e-8), (0.004, 0.0, 0.0), 2e-4, 1e-4),
    LinkSpec(0.003, (1e-8, 1e-8, 1e-8), (0.0, 0.0, 0.0), 2e-4, 1e-4),
)
PSM_JAW_LINK = LinkSpec(0.002, (5e-9, 5e-9, 5e-9), (0.0, 0.0, 0.006), 1e-4, 5e-5)
ECM_LINKS = (
    LinkSpec(1.0, (5e-3, 5e-3, 3e-3), (0.0, 0.0, 0.0), 0.1, 0.1),
    LinkSpec(0.8, (4e-3, 4e-3, 2e-3), (0.0, 0.0, 0.0), 0.1, 0.1),
    LinkSpec(0.4, (2e-3, 2e-3, 3e-4), (0.0, 0.0, 0.1), 0.5, 0.5),
    LinkSpec(0.2, (2e-3, 2e-3, 2e-5), (0.0, 0.0, -0.15), 5e-3, 5e-3),
)


def scene_object_name(geom_type: str, slot: int) -> str:
    """Return the name of a scene object's mocap body and geom (``object_box_0``)."""
    return f'object_{geom_type}_{slot}'


def _fmt(values: NDArray[np.float64] | tuple[float, ...] | list[float]) -> str:
    return ' '.join(repr(float(v)) for v in values)


def mat_to_quat_wxyz(rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the unit quaternion (w, x, y, z), w >= 0, of a 3x3 rotation matrix."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = float(np.trace(m))
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    qa = np.asarray(q) / np.linalg.norm(q)
    return -qa if qa[0] < 0.0 else qa


def _pose_attrs(t: NDArray[np.float64]) -> str:
    return f'pos="{_fmt(t[:3, 3])}" quat="{_fmt(mat_to_quat_wxyz(t[:3, :3]))}"'


def dh_body_placement(joint: dh.DhJoint) -> NDArray[np.float64]:
    """Return the fixed placement of joint i's body in body i-1 (joint value zero)."""
    if joint.joint_type == 'R':
        theta0, d0 = joint.offset, joint.d
    else:
        theta0, d0 = joint.theta, joint.offset
    return dh.rot_x(joint.alpha) @ dh.trans(joint.a, 0.0, 0.0) @ dh.rot_z(theta0) \
        @ dh.trans(0.0, 0.0, d0)


def nominal_camera_optical_in_world() -> NDArray[np.float64]:
    """Return the optical frame (z forward, x right, y down) of the nominal camera in world."""
    z = np.array([0.0, -math.sqrt(0.5), -math.sqrt(0.5)])  # the mount pitch of -45 deg
    x = np.array([1.0, 0.0, 0.0])
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2] = x, np.cross(z, x), z
    t[:3, 3] = WORK_POINT_M - CAMERA_DISTANCE_M * z
    return t


def ecm_base_in_world() -> NDArray[np.float64]:
    """Return the ECM frame 0 (its RCM) in world: mount pitch -45 deg, nominal camera pose."""
    rotation = dh.rot_x(dh.ECM_MOUNT_PITCH_RAD)
    tip_in_base = dh.forward_kinematics(dh.ECM, ECM_NOMINAL_Q)
    cam = nominal_camera_optical_in_world()
    t = rotation.copy()
    t[:3, 3] = cam[:3, 3] - (rotation @ tip_in_base)[:3, 3]
    return t


def psm_base_in_world(arm: str = PSM) -> NDArray[np.float64]:
    """Return a PSM's frame 0 (its RCM) in world, shaft aimed at the work area at q = 0."""
    cam = nominal_camera_optical_in_world()
    rcm_in_camera, aim_in_camera = ((PSM2_RCM_IN_CAMERA_M, PSM2_AIM_IN_CAMERA_M) if arm == PSM2
                                    else (PSM_RCM_IN_CAMERA_M, PSM_AIM_IN_CAMERA_M))
    rcm = (cam @ np.r_[rcm_in_camera, 1.0])[:3]
    aim = (cam @ np.r_[aim_in_camera, 1.0])[:3]
    z = -(aim - rcm) / np.linalg.norm(aim - rcm)  # at q = 0 the shaft points along -z0
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, np.cross(z, x), z, rcm
    return t


def _servo(name: str, joint: str, armature: float, lo: float, hi: float) -> str:
    kp = armature * SERVO_OMEGA_RAD_S ** 2
    kv = 2.0 * SERVO_DAMPING_RATIO * armature * SERVO_OMEGA_RAD_S
    return (f'    <position name="{name}" joint="{joint}" kp="{kp!r}" kv="{kv!r}" '
            f'ctrlrange="{lo!r} {hi!r}"/>')


def _inertial(link: LinkSpec) -> str:
    return (f'<inertial pos="{_fmt(link.com_m)}" mass="{link.mass_kg!r}" '
            f'diaginertia="{_fmt(link.inertia_kg_m2)}"/>')


def _joint(name: str, link: LinkSpec, lo: float, hi: float, kind: str) -> str:
    return (f'<joint name="{name}" type="{kind}" axis="0 0 1" range="{lo!r} {hi!r}" '
            f'armature="{link.armature!r}" damping="{link.damping!r}"/>')


def _psm_xml(prefix: str, hidden: bool = False) -> tuple[list[str], list[str]]:
    """
    Return (body lines, actuator lines) of a PSM chain.

    :param hidden: every geom in HIDDEN_GROUP (the second PSM, shown by the scenarios that
        have it), its band in PSM2's default colour.
    """
    base = psm_base_in_world(prefix)
    band_group = HIDDEN_GROUP if hidden else BAND_GROUP
    band_rgba = BAND_RGBA_PSM2 if hidden else BAND_RGBA
    # the other geoms: group 0 (no attribute) for PSM1, as it always was
    g = f' group="{HIDDEN_GROUP}"' if hidden else ''
    lines = [f'    <body name="{prefix}_base" {_pose_attrs(base)}>',
             f'      <site name="{prefix}_rcm" size="0.002" rgba="1 1 0 0" group="3"/>']
    actuators = []
    indent = '      '
    geoms = {
        # roll body (frame 4): the shaft, the coloured band and the wrist clevis
        3: [f'<geom name="{prefix}_shaft" type="cylinder" size="{SHAFT_RADIUS_M!r}" '
            f'fromto="0 0 {-SHAFT_LENGTH_M!r} 0 0 -0.004" rgba="{_fmt(SHAFT_RGBA)}" '
            f'material="metal" group="{band_group}"/>',
            f'<geom name="{prefix}_band" type="cylinder" size="{SHAFT_RADIUS_M + 0.0002!r} '
            f'{BAND_LENGTH_M / 2.0!r}" pos="0 0 {-BAND_CENTRE_FROM_WRIST_M!r}" '
            f'rgba="{_fmt(band_rgba)}" group="{band_group}"/>',
            f'<geom name="{prefix}_clevis" type="cylinder" size="{SHAFT_RADIUS_M * 0.95!r}" '
            f'fromto="0 0 -0.004 0 0 0.0015" rgba="{_fmt(DARK_RGBA)}"{g}/>',
            # x axis along the shaft toward the tip: Ry(-90 deg) maps x to z4
            f'<site name="{prefix}_marker" pos="0 0 {-BAND_CENTRE_FROM_WRIST_M!r}" '
            f'quat="{_fmt(mat_to_quat_wxyz(dh.rot_y(-math.pi / 2.0)[:3, :3]))}" '
            f'size="0.002" rgba="1 0 1 0" group="3"/>'],
        4: [f'<geom name="{prefix}_wrist" type="capsule" size="0.0028" '
            f'fromto="0 0 0 {dh.PSM_JOINTS[5].a!r} 0 0" rgba="{_fmt(DARK_RGBA)}"{g}/>'],
    }
    for i, (joint, link) in enumerate(zip(dh.PSM_JOINTS, PSM_LINKS)):
        name = f'{prefix}_{joint.name}'
        kind = 'hinge' if joint.joint_type == 'R' else 'slide'
        lines.append(f'{indent}<body name="{prefix}_link{i + 1}" '
                     f'{_pose_attrs(dh_body_placement(joint))} gravcomp="1">')
        indent += '  '
        lines.append(indent + _inertial(link))
        lines.append(indent + _joint(name, link, joint.q_min, joint.q_max, kind))
        lines += [indent + g for g in geoms.get(i, [])]
        actuators.append(_servo(f'{name}_servo', name, link.armature, joint.q_min, joint.q_max))
    # Tool tip frame and the jaws (the jaw opens about the tool tip x axis).
    tip = dh.PSM_TOOLTIP_OFFSET
    jaw_lo, jaw_hi = dh.PSM_JAW_LIMITS
    lines += [
        f'{indent}<site name="{prefix}_tool_tip" {_pose_attrs(tip)} size="0.002" '
        f'rgba="0 1 1 0" group="3"/>',
        f'{indent}<body name="{prefix}_jaw_fixed" {_pose_attrs(tip)}>',
        f'{indent}  <geom name="{prefix}_jaw_fixed" type="box" '
        f'size="0.0012 0.0008 {JAW_LENGTH_M / 2.0!r}" '
        f'pos="0 -0.0009 {JAW_LENGTH_M / 2.0!r}" rgba="{_fmt(DARK_RGBA)}"{g}/>',
        f'{indent}</body>',
        f'{indent}<body name="{prefix}_jaw_link" {_pose_attrs(tip)} gravcomp="1">',
        f'{indent}  {_inertial(PSM_JAW_LINK)}',
        f'{indent}  <joint name="{prefix}_jaw" type="hinge" axis="1 0 0" '
        f'range="{jaw_lo!r} {jaw_hi!r}" armature="{PSM_JAW_LINK.armature!r}" '
        f'damping="{PSM_JAW_LINK.damping!r}"/>',
        f'{indent}  <geom name="{prefix}_jaw_moving" type="box" '
        f'size="0.0012 0.0008 {JAW_LENGTH_M / 2.0!r}" '
        f'pos="0 0.0009 {JAW_LENGTH_M / 2.0!r}" rgba="{_fmt(DARK_RGBA)}"{g}/>',
        f'{indent}</body>',
    ]
    actuators.append(_servo(f'{prefix}_jaw_servo', f'{prefix}_jaw', PSM_JAW_LINK.armature,
                            jaw_lo, jaw_hi))
    for _ in range(len(dh.PSM_JOINTS) + 1):
        indent = indent[:-2]
        lines.append(f'{indent}</body>')
    return lines, actuators


def _stereo_eye_xml(tip: NDArray[np.float64], indent: str) -> list[str]:
    """
    Return the stereo eyes' optical sites and cameras, parallel to the mono camera.

    Each eye is the mono optical frame moved along its x axis (left -b/2, right +b/2, at the
    default baseline; a scenario's baseline moves them at load). Sites in group 3 and
    transparent, so that a mono render draws exactly what it drew without them.
    """
    lines = []
    for eye in STEREO_EYES:
        optical = tip @ dh.trans(*eye_offset_m(eye, DEFAULT_STEREO_BASELINE_M))
        lines += [
            f'{indent}<site name="{stereo_optical_frame(eye)}" {_pose_attrs(optical)} '
            'size="0.002" rgba="0 1 1 0" group="3"/>',
            f'{indent}<camera name="{stereo_camera_site(eye)}" '
            f'{_pose_attrs(optical @ dh.rot_x(math.pi))} fovy="{DEFAULT_FOVY_DEG!r}"/>']
    return lines


def _ecm_xml(prefix: str, stereo_eyes: bool = True) -> tuple[list[str], list[str]]:
    """Return (body lines, actuator lines) of the ECM chain with the camera at its tip."""
    base = ecm_base_in_world()
    lines = [f'    <body name="{prefix}_base" {_pose_attrs(base)}>',
             f'      <site name="{prefix}_rcm" size="0.002" rgba="1 1 0 0" group="3"/>']
    actuators = []
    indent = '      '
    for i, (joint, link) in enumerate(zip(dh.ECM_JOINTS, ECM_LINKS)):
        name = f'{prefix}_{joint.name}'
        kind = 'hinge' if joint.joint_type == 'R' else 'slide'
        lines.append(f'{indent}<body name="{prefix}_link{i + 1}" '
                     f'{_pose_attrs(dh_body_placement(joint))} gravcomp="1">')
        indent += '  '
        lines.append(indent + _inertial(link))
        lines.append(indent + _joint(name, link, joint.q_min, joint.q_max, kind))
        actuators.append(_servo(f'{name}_servo', name, link.armature, joint.q_min, joint.q_max))
    tip = dh.ECM_TOOL_OFFSET
    # MuJoCo cameras look along their -z with y up: the optical frame turned by pi about x.
    cam = tip @ dh.rot_x(math.pi)
    lines += [
        f'{indent}<geom name="{prefix}_scope" type="cylinder" size="0.005" '
        f'fromto="0 0 -0.3 0 0 -0.002" rgba="{_fmt(DARK_RGBA)}"/>',
        f'{indent}<site name="{prefix}_tool_tip" {_pose_attrs(tip)} size="0.002" '
        f'rgba="0 1 1 0" group="3"/>',
        f'{indent}<site name="{prefix}_camera_optical" {_pose_attrs(tip)} size="0.002" '
        f'rgba="0 1 1 0" group="3"/>',
        f'{indent}<camera name="{prefix}_camera" {_pose_attrs(cam)} fovy="{DEFAULT_FOVY_DEG!r}"/>',
        f'{indent}<light name="{prefix}_scope_light" pos="0 0 0" dir="{_fmt(tip[:3, 2])}" '
        'mode="fixed" '
        f'directional="false" castshadow="false" diffuse="0.55 0.55 0.55" '
        f'specular="0.15 0.15 0.15" attenuation="1 0 0" cutoff="70" exponent="2"/>',
    ]
    if stereo_eyes:
        lines += _stereo_eye_xml(tip, indent)
    for _ in range(len(dh.ECM_JOINTS) + 1):
        indent = indent[:-2]
        lines.append(f'{indent}</body>')
    return lines, actuators


def _scene_object_xml() -> list[str]:
    """Return the mocap bodies of the scene-object slots (hidden, parked, no contacts)."""
    lines = []
    for geom_type in SCENE_OBJECT_TYPES:
        for slot in range(SCENE_OBJECT_SLOTS):
            name = scene_object_name(geom_type, slot)
            size = '0.005' if geom_type == 'sphere' else \
                '0.005 0.005' if geom_type in ('capsule', 'cylinder') else '0.005 0.005 0.005'
            lines += [f'    <body name="{name}" mocap="true" pos="{_fmt(PARKED_POS_M)}">',
                      f'      <geom name="{name}" type="{geom_type}" size="{size}" '
                      f'group="{HIDDEN_GROUP}" contype="0" conaffinity="0" '
                      f'material="{name}"/>',
                      '    </body>']
    return lines


def _scene_object_materials() -> list[str]:
    """Return one material per scene-object slot (its colour and shine set per scenario)."""
    return [f'    <material name="{scene_object_name(t, k)}" rgba="0.5 0.5 0.5 1"/>'
            for t in SCENE_OBJECT_TYPES for k in range(SCENE_OBJECT_SLOTS)]


def generate_mjcf(scene_objects: bool = True, stereo_eyes: bool = True,
                  second_psm: bool = True) -> str:
    """
    Return the scene model as MJCF text.

    :param scene_objects: include the scene-object slots, the side light, the tissue texture
        and the jaw material (all unused unless a scenario turns them on; False gives the
        model without them, which renders the same images).
    :param stereo_eyes: include the stereo eyes' cameras and optical sites (unused by a mono
        scenario; False gives the model without them, which renders the same images).
    :param second_psm: include PSM2 (hidden unless a scenario has it among its arms; False
        gives the model without it, which renders the same one-arm images). It comes after
        the ECM, so that PSM1's and the ECM's joints, coordinates and actuators keep their
        indices.
    """
    psm_lines, psm_act = _psm_xml(PSM)
    ecm_lines, ecm_act = _ecm_xml(ECM, stereo_eyes)
    psm2_lines, psm2_act = _psm_xml(PSM2, hidden=True) if second_psm else ([], [])
    tissue_half = 0.5
    extra_assets, extra_lights, objects = '', '', []
    if scene_objects:
        n = TISSUE_TEXTURE_SIZE_PX
        extra_assets = '\n'.join([
            f'    <texture name="{TISSUE_TEXTURE}" type="2d" builtin="flat" width="{n}" '
            f'height="{n}" rgb1="1 1 1"/>',
            f'    <material name="tissue_textured" texture="{TISSUE_TEXTURE}" '
            'texuniform="true" texrepeat="12 12" rgba="1 1 1 1" specular="0.35" '
            'shininess="0.4"/>',
            # the jaws and clevis as metal when a scenario asks (geom colour, default shine)
            f'    <material name="jaw_metal" rgba="{_fmt(DARK_RGBA)}" specular="0.5" '
            'shininess="0.5"/>',
        ] + _scene_object_materials()) + '\n'
        extra_lights = (f'    <light name="{SIDE_LIGHT}" active="false" pos="0.1 -0.1 0.1" '
                        'dir="-1 1 -1" directional="false" castshadow="false" '
                        'diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1" cutoff="45"/>\n'
                        # under the tissue, so that a turned or tilted camera whose view
                        # reaches past the tissue's far edge still sees tissue, not the void
                        f'    <geom name="tissue_backdrop" type="box" size="3.0 3.0 0.01" '
                        f'pos="0 0 {TISSUE_TOP_Z_M - 0.04!r}" material="tissue"/>\n')
        objects = _scene_object_xml()
    head = f"""<?xml version="1.0"?>
<!-- GENERATED by sim_pkg/sim_pkg/scene_generator.py from the dVRK DH tables; do not edit by
     hand (re-run: .venv/bin/python -m sim_pkg.scene_generator). -->
<mujoco model="dvrk_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP_S!r}" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <statistic extent="0.3" center="{_fmt(WORK_POINT_M)}"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="1024" offsamples="0"/>
    <headlight ambient="0.25 0.22 0.22" diffuse="0.25 0.25 0.25" specular="0.05 0.05 0.05"/>
    <map znear="0.01" zfar="10"/>
  </visual>
  <asset>
    <material name="tissue" rgba="0.86 0.52 0.52 1" specular="0.35" shininess="0.4"/>
    <material name="tissue_fold" rgba="0.78 0.42 0.45 1" specular="0.3" shininess="0.3"/>
    <material name="metal" rgba="{_fmt(SHAFT_RGBA)}" specular="0.6" shininess="0.7"/>
{extra_assets}  </asset>
  <worldbody>
    <light name="overhead" pos="0.05 0.05 0.45" dir="-0.1 -0.1 -1" directional="false"
           castshadow="true" diffuse="0.45 0.43 0.42" specular="0.1 0.1 0.1" cutoff="60"/>
    <geom name="tissue" type="box" size="{tissue_half!r} {tissue_half!r} 0.01"
          pos="0 0 {TISSUE_TOP_Z_M - 0.01!r}" material="tissue"/>
    <geom name="tissue_fold_1" type="ellipsoid" size="0.04 0.015 0.006"
          pos="-0.03 -0.02 {TISSUE_TOP_Z_M!r}" euler="0 0 0.5" material="tissue_fold"/>
    <geom name="tissue_fold_2" type="ellipsoid" size="0.05 0.012 0.005"
          pos="0.04 0.01 {TISSUE_TOP_Z_M!r}" euler="0 0 -0.8" material="tissue_fold"/>
    <geom name="tissue_fold_3" type="ellipsoid" size="0.03 0.02 0.004"
          pos="0.0 -0.06 {TISSUE_TOP_Z_M!r}" euler="0 0 1.2" material="tissue_fold"/>
{extra_lights}"""
    tail = """  </worldbody>
  <actuator>
""" + '\n'.join(psm_act + ecm_act + psm2_act) + """
  </actuator>
</mujoco>
"""
    # One static root body holds both arms: Pinocchio's MJCF parser takes a single tree from
    # the worldbody, and this keeps every site of both arms as a Pinocchio frame.
    root = ['    <body name="robots">'] \
        + ['  ' + line for line in psm_lines + ecm_lines + psm2_lines] \
        + ['    </body>']
    return head + '\n'.join(root + objects) + '\n' + tail


def main(argv: list[str] | None = None) -> int:
    """Write the generated model to models/dvrk_scene.xml (or --out)."""
    parser = argparse.ArgumentParser(description='Generate the MJCF scene from the DH tables.')
    default_out = Path(__file__).resolve().parent.parent / 'models' / 'dvrk_scene.xml'
    parser.add_argument('--out', type=Path, default=default_out, help='output file')
    args = parser.parse_args(argv)
    args.out.write_text(generate_mjcf())
    print(f'wrote {args.out}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
