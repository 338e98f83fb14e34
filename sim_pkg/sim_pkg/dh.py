"""
Modified-DH (Craig) forward kinematics of the dVRK PSM and ECM, numpy only.

The tables are the dVRK's own (sawIntuitiveResearchKit's kinematic files): for each joint
T(i-1, i) = Rx(alpha) Tx(A) Rz(theta) Tz(D), with theta = q + offset for a revolute joint and
D = q + offset for a prismatic one. This module is the independent reference the MJCF model is
tested against; it never reads the model.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

HALF_PI = math.pi / 2.0


@dataclass(frozen=True)
class DhJoint:
    """One row of a modified-DH table (metres, radians)."""

    name: str
    alpha: float
    a: float
    theta: float
    d: float
    joint_type: str  # 'R' revolute or 'P' prismatic
    offset: float
    q_min: float
    q_max: float


@dataclass(frozen=True)
class DhChain:
    """A serial chain: DH rows plus the fixed tool transform after the last joint."""

    name: str
    joints: tuple[DhJoint, ...]
    tool_offset: NDArray[np.float64]  # 4x4, applied after the last joint

    @property
    def joint_names(self) -> list[str]:
        """Return the dVRK joint names in chain order."""
        return [j.name for j in self.joints]

    @property
    def lower(self) -> NDArray[np.float64]:
        """Return the lower joint limits."""
        return np.array([j.q_min for j in self.joints])

    @property
    def upper(self) -> NDArray[np.float64]:
        """Return the upper joint limits."""
        return np.array([j.q_max for j in self.joints])


PSM_JOINTS = (
    DhJoint('yaw', HALF_PI, 0.0, 0.0, 0.0, 'R', HALF_PI, -1.588, 1.588),
    DhJoint('pitch', -HALF_PI, 0.0, 0.0, 0.0, 'R', -HALF_PI, -0.925025, 0.925025),
    DhJoint('insertion', HALF_PI, 0.0, 0.0, 0.0, 'P', -0.4318, 0.0, 0.24),
    DhJoint('roll', 0.0, 0.0, 0.0, 0.4162, 'R', 0.0, -4.53786, 4.53786),
    DhJoint('wrist_pitch', -HALF_PI, 0.0, 0.0, 0.0, 'R', -HALF_PI, -1.39626, 1.39626),
    DhJoint('wrist_yaw', -HALF_PI, 0.0091, 0.0, 0.0, 'R', -HALF_PI, -1.39626, 1.39626),
)
PSM_TOOLTIP_OFFSET = np.array([
    [0.0, -1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [-1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
])
PSM_JAW_LIMITS = (-0.698132, 1.39626)
# Large Needle Driver: shaft diameter (m).
PSM_SHAFT_DIAMETER_M = 0.008

ECM_JOINTS = (
    DhJoint('yaw', HALF_PI, 0.0, 0.0, 0.0, 'R', HALF_PI, -HALF_PI, HALF_PI),
    DhJoint('pitch', -HALF_PI, 0.0, 0.0, 0.0, 'R', -HALF_PI, -0.76794, 1.1344),
    DhJoint('insertion', HALF_PI, 0.0, 0.0, 0.0, 'P', -0.3822, 0.0, 0.255),
    DhJoint('roll', 0.0, 0.0, 0.0, 0.3829, 'R', 0.0, -1.552, 1.552),
)
ECM_TOOL_OFFSET = np.array([
    [0.0, 1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
])
# The simulated dVRK ECM is mounted pitched by -45 deg about its base x axis.
ECM_MOUNT_PITCH_RAD = -0.785398

PSM = DhChain('PSM', PSM_JOINTS, PSM_TOOLTIP_OFFSET)
ECM = DhChain('ECM', ECM_JOINTS, ECM_TOOL_OFFSET)


def rot_x(angle_rad: float) -> NDArray[np.float64]:
    """Return the 4x4 homogeneous rotation about x."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], dtype=float)


def rot_y(angle_rad: float) -> NDArray[np.float64]:
    """Return the 4x4 homogeneous rotation about y."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]], dtype=float)


def rot_z(angle_rad: float) -> NDArray[np.float64]:
    """Return the 4x4 homogeneous rotation about z."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)


def trans(x_m: float, y_m: float, z_m: float) -> NDArray[np.float64]:
    """Return the 4x4 homogeneous translation."""
    t = np.eye(4)
    t[:3, 3] = (x_m, y_m, z_m)
    return t


def dh_link_transform(joint: DhJoint, q: float) -> NDArray[np.float64]:
    """Return T(i-1, i) = Rx(alpha) Tx(A) Rz(theta) Tz(D) of one joint at value q."""
    if joint.joint_type == 'R':
        theta, d = q + joint.offset, joint.d
    elif joint.joint_type == 'P':
        theta, d = joint.theta, q + joint.offset
    else:
        raise ValueError(f'unknown joint type {joint.joint_type!r} of joint {joint.name}')
    return rot_x(joint.alpha) @ trans(joint.a, 0.0, 0.0) @ rot_z(theta) @ trans(0.0, 0.0, d)


def forward_kinematics(chain: DhChain, q: ArrayLike,
                       with_tool: bool = True) -> NDArray[np.float64]:
    """
    Return the 4x4 pose of the chain's last frame in its frame 0.

    :param chain: PSM or ECM.
    :param q: joint values in chain order (len(chain.joints)).
    :param with_tool: apply the tool offset (tool tip frame) after the last joint.
    """
    qa = np.asarray(q, dtype=np.float64).reshape(-1)
    if qa.shape[0] != len(chain.joints):
        raise ValueError(f'{chain.name} needs {len(chain.joints)} joint values, got {qa.shape[0]}')
    t = np.eye(4)
    for joint, qi in zip(chain.joints, qa):
        t = t @ dh_link_transform(joint, float(qi))
    return t @ chain.tool_offset if with_tool else t


def frame_transforms(chain: DhChain, q: Sequence[float]) -> list[NDArray[np.float64]]:
    """Return the poses of frames 1..n in frame 0 (no tool offset)."""
    t = np.eye(4)
    out = []
    for joint, qi in zip(chain.joints, q):
        t = t @ dh_link_transform(joint, float(qi))
        out.append(t.copy())
    return out
