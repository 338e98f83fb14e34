"""
Ground truth of the instrument's pose in the camera frame, by Pinocchio, from the MJCF model.

The model file is the one MuJoCo simulates (the single source of truth). Joints are mapped by
name: the dVRK joint names of a joint state (``yaw``, ``pitch``, ...) become the MJCF names
``<arm>_<name>`` (``PSM1_yaw``, ``ECM_yaw``, ...). Pinocchio's MJCF parser loads the
project's scene directly (its sites are frames). A file that parser cannot read in full
(several trees under ``worldbody``, which Pinocchio 4.1 cuts to the first) is compiled by MuJoCo
first, and Pinocchio is built from a plain kinematic skeleton of the compiled placements.

No rclpy here: the kinematics node converts messages and calls this module.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
import math
from pathlib import Path
import tempfile
from typing import Mapping, Sequence

from common_pkg import contract
import numpy as np
from numpy.typing import ArrayLike, NDArray
import pinocchio as pin
from sim_pkg.errors import SimError
from sim_pkg.model_files import scene_model_path
from sim_pkg.stereo import eye_offset_m
from tracker_pkg.core.image_geometry import matrix_to_quat_wxyz
from validation_pkg.errors import JointStateError, KinematicsError

PSM_JOINTS: tuple[str, ...] = ('yaw', 'pitch', 'insertion', 'roll', 'wrist_pitch', 'wrist_yaw')
ECM_JOINTS: tuple[str, ...] = ('yaw', 'pitch', 'insertion', 'roll')
# Names a PSM joint state may carry that do not move the marker or the tool tip (older dVRK
# releases put the jaw in measured_js); they are accepted and ignored.
PSM_IGNORED_JOINTS: tuple[str, ...] = ('jaw',)

CAMERA_FRAME = contract.OPTICAL_FRAME
MARKER_FRAME = contract.MARKER_SITE
TOOLTIP_FRAME = contract.TOOL_TIP_SITE
RCM_FRAME = contract.RCM_SITE


@dataclass(frozen=True)
class TruthPoses:
    """Poses of the marker and the tool tip in the camera's optical frame (4x4, metres)."""

    T_cam_marker: NDArray[np.float64]
    T_cam_tooltip: NDArray[np.float64]


@dataclass(frozen=True)
class RcmPoses:
    """Poses of the marker and the tool tip in the PSM's remote-centre frame (4x4, metres)."""

    T_rcm_marker: NDArray[np.float64]
    T_rcm_tooltip: NDArray[np.float64]


def joint_positions_by_name(names: Sequence[str], positions: Sequence[float],
                            expected: Sequence[str], arm: str = 'arm',
                            velocities: Sequence[float] = (), efforts: Sequence[float] = (),
                            ignored: Sequence[str] = ()) -> NDArray[np.float64]:
    """
    Validate a JointState-like input and return its positions in the order of ``expected``.

    Names may come in any order. Velocities and efforts are not used; their lengths must be 0
    or the number of names.

    :param names: joint names of the message.
    :param positions: joint positions, one per name.
    :param expected: the names required, in the order wanted.
    :param arm: arm name used in error messages.
    :param ignored: names accepted but not used (e.g. the PSM's jaw).
    :raises JointStateError: naming the problem (empty, lengths, duplicated, unknown, missing,
        non-finite value).
    """
    names = list(names)
    n = len(names)
    if n == 0 and len(positions) == 0:
        raise JointStateError(f'{arm} joint state is empty (no names, no positions)')
    if len(positions) != n:
        raise JointStateError(
            f'{arm} joint state has {n} names but {len(positions)} positions')
    for field, values in (('velocities', velocities), ('efforts', efforts)):
        if len(values) not in (0, n):
            raise JointStateError(
                f'{arm} joint state has {n} names but {len(values)} {field}')
    seen = set(names)
    duplicated = sorted(name for name, count in Counter(names).items() if count > 1)
    if duplicated:
        raise JointStateError(f'{arm} joint state has duplicated names: {", ".join(duplicated)}')
    unknown = [name for name in names if name not in expected and name not in ignored]
    if unknown:
        raise JointStateError(
            f'{arm} joint state has unknown names: {", ".join(unknown)} '
            f'(expected {", ".join(expected)})')
    missing = [name for name in expected if name not in seen]
    if missing:
        raise JointStateError(f'{arm} joint state is missing names: {", ".join(missing)}')
    index = {name: i for i, name in enumerate(names)}
    q = np.array([float(positions[index[name]]) for name in expected], dtype=np.float64)
    bad = [f'{name}={q[i]}' for i, name in enumerate(expected) if not math.isfinite(q[i])]
    if bad:
        raise JointStateError(f'{arm} joint state has non-finite positions: {", ".join(bad)}')
    return q


def _se3_to_matrix(placement: 'object') -> NDArray[np.float64]:
    return np.asarray(placement.homogeneous, dtype=np.float64).copy()


def _fmt(values: ArrayLike) -> str:
    return ' '.join(repr(float(v)) for v in np.asarray(values, dtype=np.float64).ravel())


def kinematic_skeleton_mjcf(mj: 'object') -> tuple[str, dict[str, float]]:
    """
    Return a plain MJCF of a compiled MuJoCo model's kinematic tree, and its joints' qpos0.

    Pinocchio's MJCF parser reads only the first body under ``worldbody`` and ignores the pose
    of a fixed first body; includes, defaults and meshes are further sources of disagreement.
    MuJoCo's compiler resolves all of those, so the skeleton is written from its compiled
    placements: one root body at the world origin holding every tree, one hinge or slide
    joint per body (several joints of one body become nested bodies), every site, quaternions
    only. Subtrees under ball or free joints are left out (nothing of the truth moves there).

    :param mj: a ``mujoco.MjModel``.
    :returns: (MJCF text, {joint name: qpos0}).
    """
    # MuJoCo only for this fallback: importing it costs 0.3 s of the node's start-up, and
    # the project's scene is read by Pinocchio's own parser.
    import mujoco

    hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    children: dict[int, list[int]] = {}
    for body in range(1, mj.nbody):
        children.setdefault(int(mj.body_parentid[body]), []).append(body)
    sites: dict[int, list[int]] = {}
    for site in range(mj.nsite):
        sites.setdefault(int(mj.site_bodyid[site]), []).append(site)
    qpos0: dict[str, float] = {}
    lines: list[str] = []

    def name_of(kind: 'object', index: int, fallback: str) -> str:
        return mujoco.mj_id2name(mj, kind, index) or fallback

    def emit_sites(body: int, indent: str) -> None:
        for site in sites.get(body, []):
            name = name_of(mujoco.mjtObj.mjOBJ_SITE, site, f'_site{site}')
            lines.append(f'{indent}<site name="{name}" pos="{_fmt(mj.site_pos[site])}" '
                         f'quat="{_fmt(mj.site_quat[site])}"/>')

    def emit_body(body: int, indent: str) -> None:
        joints = list(range(int(mj.body_jntadr[body]),
                            int(mj.body_jntadr[body]) + int(mj.body_jntnum[body])))
        if any(int(mj.jnt_type[j]) not in (hinge, slide) for j in joints):
            return
        name = name_of(mujoco.mjtObj.mjOBJ_BODY, body, f'_body{body}')
        lines.append(f'{indent}<body name="{name}" pos="{_fmt(mj.body_pos[body])}" '
                     f'quat="{_fmt(mj.body_quat[body])}">')
        depth = 0
        for k, j in enumerate(joints):
            if k > 0:
                depth += 1
                lines.append(f'{indent}  <body name="{name}__joint{k}">')
            jname = name_of(mujoco.mjtObj.mjOBJ_JOINT, j, f'_joint{j}')
            qpos0[jname] = float(mj.qpos0[mj.jnt_qposadr[j]])
            kind = 'hinge' if int(mj.jnt_type[j]) == hinge else 'slide'
            lines.append(f'{indent}  <joint name="{jname}" type="{kind}" '
                         f'pos="{_fmt(mj.jnt_pos[j])}" axis="{_fmt(mj.jnt_axis[j])}"/>')
            lines.append(f'{indent}  <inertial pos="0 0 0" mass="0.001" '
                         f'diaginertia="1e-6 1e-6 1e-6"/>')
        inner = indent + '  '
        if not joints:
            lines.append(f'{inner}<inertial pos="0 0 0" mass="0.001" '
                         f'diaginertia="1e-6 1e-6 1e-6"/>')
        emit_sites(body, inner)
        for child in children.get(body, []):
            emit_body(child, inner)
        for _ in range(depth):
            lines.append(f'{indent}  </body>')
        lines.append(f'{indent}</body>')

    lines.append('<mujoco model="kinematic_skeleton">')
    lines.append('  <compiler angle="radian" autolimits="true"/>')
    lines.append('  <worldbody>')
    lines.append('    <body name="__world_root__">')
    lines.append('      <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>')
    emit_sites(0, '      ')
    for child in children.get(0, []):
        emit_body(child, '      ')
    lines.append('    </body>')
    lines.append('  </worldbody>')
    lines.append('</mujoco>')
    return '\n'.join(lines) + '\n', qpos0


class TruthModel:
    """
    Forward kinematics of the scene's PSM and ECM by Pinocchio, joints mapped by name.

    :param model_path: MJCF file (default: ``sim_pkg.model_files.scene_model_path()``).
    :param psm_prefix: MJCF prefix of the PSM's joints (``PSM1`` -> ``PSM1_yaw``).
    :param ecm_prefix: MJCF prefix of the ECM's joints.
    :param marker_frame: the marker's site (default: the PSM's, ``<psm_prefix>_marker``);
        ``tooltip_frame`` and ``rcm_frame`` likewise (``<psm_prefix>_tool_tip``, ``_rcm``).
    :param camera_frame: the optical frame the poses are expressed in: any optical site of
        the model (``ECM_camera_optical``, the stereo eyes' ``ECM_left_optical``, ...).
    :param stereo_baseline_m: > 0: place the stereo eyes' optical frames at -b/2 and +b/2
        along the mono optical frame's x axis, as the simulator does for a scenario's
        ``camera.stereo.baseline_m``; 0: as the model file places them.
    :raises KinematicsError: the file is missing or unreadable, a joint or a frame is missing.
    """

    def __init__(self, model_path: str | Path | None = None, psm_prefix: str = contract.PSM,
                 ecm_prefix: str = contract.ECM, camera_frame: str = CAMERA_FRAME,
                 marker_frame: str | None = None, tooltip_frame: str | None = None,
                 rcm_frame: str | None = None, stereo_baseline_m: float = 0.0) -> None:
        # the PSM's own sites by default (PSM2_marker for psm_prefix PSM2, ...)
        marker_frame = marker_frame or contract.site_name(psm_prefix, 'marker')
        tooltip_frame = tooltip_frame or contract.site_name(psm_prefix, 'tool_tip')
        rcm_frame = rcm_frame or contract.site_name(psm_prefix, 'rcm')
        if model_path is None or str(model_path) == '':
            try:
                model_path = scene_model_path()
            except SimError as exc:  # sim_pkg's ModelError: no installed scene
                raise KinematicsError(f'no model path given and the scene of sim_pkg is '
                                      f'unavailable: {exc}') from exc
        path = Path(model_path)
        if not path.is_file():
            raise KinematicsError(f'model file not found: {path}')
        self.model_path = path
        self._model, self._qpos0, self.loaded_by = self._load(path)
        self._pin = pin
        self.psm_prefix = psm_prefix
        self.ecm_prefix = ecm_prefix
        self.mjcf_psm_joints = tuple(f'{psm_prefix}_{n}' for n in PSM_JOINTS)
        self.mjcf_ecm_joints = tuple(f'{ecm_prefix}_{n}' for n in ECM_JOINTS)
        self._psm_idx_q = self._q_indices(self.mjcf_psm_joints)
        self._ecm_idx_q = self._q_indices(self.mjcf_ecm_joints)
        for name in (camera_frame, marker_frame, tooltip_frame, rcm_frame):
            if not self._model.existFrame(name):
                raise KinematicsError(f'site {name} not in model {path}')
        if stereo_baseline_m > 0.0:
            self._place_stereo_eyes(stereo_baseline_m)
        self._cam_id = self._model.getFrameId(camera_frame)
        self._rcm_id = self._model.getFrameId(rcm_frame)
        self._marker_id = self._model.getFrameId(marker_frame)
        self._tooltip_id = self._model.getFrameId(tooltip_frame)
        self._data = self._model.createData()

    def _place_stereo_eyes(self, baseline_m: float) -> None:
        """Move the stereo eyes' frames to a baseline (the simulator's `eye_offset_m` rule)."""
        model = self._model
        if not model.existFrame(CAMERA_FRAME):
            raise KinematicsError(f'site {CAMERA_FRAME} not in model {self.model_path}')
        mono = model.frames[model.getFrameId(CAMERA_FRAME)]
        for eye in contract.STEREO_EYES:
            name = contract.stereo_optical_frame(eye)
            if not model.existFrame(name):
                raise KinematicsError(f'site {name} not in model {self.model_path} (a stereo '
                                      'baseline needs both eyes)')
            frame_id = model.getFrameId(name)
            frame = model.frames[frame_id]
            if frame.parentJoint != mono.parentJoint:
                raise KinematicsError(f'site {name} does not move with {CAMERA_FRAME} in '
                                      f'model {self.model_path}')
            frame.placement = mono.placement * pin.SE3(np.eye(3), eye_offset_m(eye, baseline_m))
            model.frames[frame_id] = frame

    @property
    def nq(self) -> int:
        """Return the size of Pinocchio's configuration vector."""
        return int(self._model.nq)

    def _q_indices(self, mjcf_names: Sequence[str]) -> list[int]:
        indices = []
        for name in mjcf_names:
            if not self._model.existJointName(name):
                raise KinematicsError(f'joint {name} not in model {self.model_path}')
            joint = self._model.joints[self._model.getJointId(name)]
            if joint.nq != 1:
                raise KinematicsError(f'joint {name} has {joint.nq} coordinates, expected 1')
            indices.append(int(joint.idx_q))
        return indices

    @staticmethod
    def _load(path: Path) -> tuple['object', NDArray[np.float64], str]:
        """
        Build Pinocchio's model of the file: directly, or from its MuJoCo-compiled skeleton.

        :returns: the model, its reference configuration, and 'mjcf' or 'skeleton'.

        Pinocchio's own MJCF parser reads the project's scene as it is (one tree under the
        worldbody, sites as frames). A file it cannot read in full (several trees, a posed
        joint-less first body: Pinocchio 4.1 keeps only the first tree) is compiled by MuJoCo
        first and Pinocchio builds the plain skeleton of the compiled placements.
        """
        required = (CAMERA_FRAME, MARKER_FRAME, TOOLTIP_FRAME)
        try:
            model = pin.buildModelFromMJCF(str(path))
            if all(model.existFrame(name) for name in required):
                return model, np.zeros(model.nq), 'mjcf'
        except Exception:  # noqa: BLE001 - Pinocchio's parser errors: try the skeleton
            pass
        return (*TruthModel._load_skeleton(path), 'skeleton')

    @staticmethod
    def _load_skeleton(path: Path) -> tuple['object', NDArray[np.float64]]:
        """Compile the file with MuJoCo, then build Pinocchio's model from its skeleton."""
        import mujoco  # only for this fallback (see kinematic_skeleton_mjcf)
        try:
            mj = mujoco.MjModel.from_xml_path(str(path))
        except Exception as exc:  # MuJoCo raises ValueError with the parser's message
            raise KinematicsError(f'MuJoCo cannot load {path}: {exc}') from exc
        text, qpos0_by_name = kinematic_skeleton_mjcf(mj)
        with tempfile.TemporaryDirectory(prefix='truth_model_') as tmp:
            skeleton = Path(tmp) / 'skeleton.xml'
            skeleton.write_text(text)
            try:
                model = pin.buildModelFromMJCF(str(skeleton))
            except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
                raise KinematicsError(f'Pinocchio cannot load the skeleton of {path}: {exc}') \
                    from exc
        qpos0 = np.zeros(model.nq)
        for name, value in qpos0_by_name.items():
            if model.existJointName(name):
                qpos0[model.joints[model.getJointId(name)].idx_q] = value
        return model, qpos0

    def configuration(self, psm_q: ArrayLike, ecm_q: ArrayLike) -> NDArray[np.float64]:
        """
        Return Pinocchio's q with the PSM and ECM joints set (others at MuJoCo's qpos0).

        Joint values are MuJoCo qpos values; the skeleton's bodies are placed at qpos0, so
        Pinocchio's coordinate is the value minus qpos0 (the MJCF joint's ``ref``).
        """
        q = np.zeros(self._model.nq)
        q[self._psm_idx_q] = np.asarray(psm_q, dtype=np.float64)
        q[self._ecm_idx_q] = np.asarray(ecm_q, dtype=np.float64)
        mask = np.zeros(self._model.nq, dtype=bool)
        mask[self._psm_idx_q + self._ecm_idx_q] = True
        return np.where(mask, q - self._qpos0, 0.0)

    def frame_poses_world(self, psm_q: ArrayLike, ecm_q: ArrayLike,
                          names: Sequence[str]) -> list[NDArray[np.float64]]:
        """Return the world poses (4x4) of named frames (sites, bodies) for the joints given."""
        pin = self._pin
        pin.framesForwardKinematics(self._model, self._data, self.configuration(psm_q, ecm_q))
        out = []
        for name in names:
            if not self._model.existFrame(name):
                raise KinematicsError(f'frame {name} not in model {self.model_path}')
            out.append(_se3_to_matrix(self._data.oMf[self._model.getFrameId(name)]))
        return out

    def poses(self, psm_q: ArrayLike, ecm_q: ArrayLike) -> TruthPoses:
        """
        Return the marker and tool-tip poses in the camera's optical frame.

        :param psm_q: PSM joint positions in the order of ``PSM_JOINTS``.
        :param ecm_q: ECM joint positions in the order of ``ECM_JOINTS``.
        """
        pin = self._pin
        pin.framesForwardKinematics(self._model, self._data, self.configuration(psm_q, ecm_q))
        cam_inv = self._data.oMf[self._cam_id].inverse()
        return TruthPoses(
            T_cam_marker=_se3_to_matrix(cam_inv * self._data.oMf[self._marker_id]),
            T_cam_tooltip=_se3_to_matrix(cam_inv * self._data.oMf[self._tooltip_id]))

    def rcm_poses(self, psm_q: ArrayLike) -> RcmPoses:
        """
        Return the marker and tool-tip poses in the PSM's remote-centre frame (``PSM1_rcm``).

        Only the PSM's joints move these (the ECM's are left at their reference).
        """
        pin = self._pin
        ecm_q = self._qpos0[self._ecm_idx_q]
        pin.framesForwardKinematics(self._model, self._data, self.configuration(psm_q, ecm_q))
        rcm_inv = self._data.oMf[self._rcm_id].inverse()
        return RcmPoses(
            T_rcm_marker=_se3_to_matrix(rcm_inv * self._data.oMf[self._marker_id]),
            T_rcm_tooltip=_se3_to_matrix(rcm_inv * self._data.oMf[self._tooltip_id]))

    def camera_rcm_transform(self, psm_q: ArrayLike, ecm_q: ArrayLike) -> NDArray[np.float64]:
        """Return T_cam_rcm (4x4): a point of the RCM frame in the camera's optical frame."""
        pin = self._pin
        pin.framesForwardKinematics(self._model, self._data, self.configuration(psm_q, ecm_q))
        return _se3_to_matrix(self._data.oMf[self._cam_id].inverse()
                              * self._data.oMf[self._rcm_id])

    def poses_registered(self, psm_q: ArrayLike, T_cam_rcm: ArrayLike) -> TruthPoses:
        """
        Return the camera-frame poses from the PSM joints and a registration (no ECM joints).

        :param T_cam_rcm: the camera registration: a point of the RCM frame in the camera's.
        """
        t = np.asarray(T_cam_rcm, dtype=np.float64)
        local = self.rcm_poses(psm_q)
        return TruthPoses(T_cam_marker=t @ local.T_rcm_marker,
                          T_cam_tooltip=t @ local.T_rcm_tooltip)

    def psm_positions(self, names: Sequence[str], positions: Sequence[float],
                      velocities: Sequence[float] = (),
                      efforts: Sequence[float] = ()) -> NDArray[np.float64]:
        """Validate a PSM joint state and return its positions in ``PSM_JOINTS`` order."""
        return joint_positions_by_name(names, positions, PSM_JOINTS, self.psm_prefix,
                                       velocities, efforts, PSM_IGNORED_JOINTS)

    def ecm_positions(self, names: Sequence[str], positions: Sequence[float],
                      velocities: Sequence[float] = (),
                      efforts: Sequence[float] = ()) -> NDArray[np.float64]:
        """Validate an ECM joint state and return its positions in ``ECM_JOINTS`` order."""
        return joint_positions_by_name(names, positions, ECM_JOINTS, self.ecm_prefix,
                                       velocities, efforts)

    def poses_from_names(self, psm: Mapping[str, float], ecm: Mapping[str, float]) -> TruthPoses:
        """Return the poses for joint positions given as {dVRK name: value} mappings."""
        return self.poses(self.psm_positions(list(psm), list(psm.values())),
                          self.ecm_positions(list(ecm), list(ecm.values())))


def matrix_to_position_quat(t: ArrayLike) -> tuple[NDArray[np.float64],
                                                   tuple[float, float, float, float]]:
    """Split a 4x4 pose into its position (m) and unit quaternion (w, x, y, z)."""
    m = np.asarray(t, dtype=np.float64)
    return m[:3, 3].copy(), matrix_to_quat_wxyz(m[:3, :3])
