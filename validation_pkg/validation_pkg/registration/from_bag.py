"""
Camera registration from a recording: the tracker's estimates against the PSM's joint states.

Each estimate (``/PSM1/tracker/marker_pose``, pinhole back-projection of the band's centroid,
so its pixel is K times its direction) is paired with the PSM joint state nearest in stamp
(within a tolerance); the kinematics gives the marker's position in ``PSM1_rcm`` for that
joint state; the solver (`solver.solve_pnp`) gives T_cam_rcm. When the bag also holds the
ECM's joint states, the ECM chain's own T_cam_rcm is computed beside it for comparison.
No rclpy node here (messages are decoded with rclpy.serialization, which needs no context).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from bag_pkg.errors import BagError
from bag_pkg.reader import BagReader
from common_pkg import contract
from common_pkg.stamps import header_ns
from geometry_msgs.msg import PoseStamped
import numpy as np
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, JointState
from validation_pkg.errors import JointStateError, KinematicsError, RegistrationError
from validation_pkg.registration.solver import (kabsch_umeyama, Solution, solve_pnp, SolverOptions,
                                                transform_error)
from validation_pkg.truth.model import TruthModel

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
CAMERA_INFO_TYPE = 'sensor_msgs/msg/CameraInfo'
DISTORTION_MODELS = ('plumb_bob', 'rational_polynomial')


@dataclass(frozen=True)
class RegistrationTopics:
    """Topics a registration reads (defaults: the system contract)."""

    camera_info: str = contract.CAMERA_INFO_TOPIC
    estimate: str = contract.TRACKER_POSE_TOPIC
    psm_js: str = contract.PSM_JS_TOPIC
    ecm_js: str = contract.ECM_JS_TOPIC


@dataclass
class Correspondences:
    """Matched frames: stamps, marker in the RCM frame, its pixel, the estimate's 3D point."""

    t_ns: NDArray[np.int64]
    xyz_rcm_m: NDArray[np.float64]
    uv_px: NDArray[np.float64]
    xyz_cam_est_m: NDArray[np.float64]
    k_matrix: NDArray[np.float64]
    image_size: tuple[int, int]
    estimates: int
    joint_states: int
    unmatched: int
    ecm_T_cam_rcm: NDArray[np.float64] | None = None
    dist_coeffs: NDArray[np.float64] | None = None
    warnings: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class BagRegistration:
    """A solution with the correspondences it came from and its comparisons."""

    solution: Solution
    data: Correspondences
    fit_3d_T_cam_rcm: NDArray[np.float64] | None = None

    def ecm_difference(self) -> tuple[float, float] | None:
        """Return (translation m, rotation deg) from the ECM chain's transform, if recorded."""
        if self.data.ecm_T_cam_rcm is None:
            return None
        return transform_error(self.solution.T_cam_rcm, self.data.ecm_T_cam_rcm)


def _distortion(info: CameraInfo, path: Path) -> NDArray[np.float64] | None:
    """
    Return the camera info's distortion in OpenCV's order, None for an ideal lens.

    The tracker measures pixels in the image as it is, so a distorted image's pixels are
    projected through the same distortion. ``plumb_bob`` and ``rational_polynomial`` are
    OpenCV's own vectors; another model is refused (track the rectified image instead).
    """
    d = np.asarray(info.d, dtype=np.float64)
    if d.size == 0 or not np.any(d != 0.0):
        return None
    if info.distortion_model not in DISTORTION_MODELS:
        raise RegistrationError(
            f'{path}: camera info distortion model {info.distortion_model!r} is not supported '
            f'({", ".join(DISTORTION_MODELS)}); register on the rectified image')
    if not np.all(np.isfinite(d)):
        raise RegistrationError(f'{path}: camera info distortion has non-finite values')
    return d


def _nearest(sorted_t: NDArray[np.int64], t: NDArray[np.int64]) -> NDArray[np.int64]:
    i = np.clip(np.searchsorted(sorted_t, t), 1, max(1, len(sorted_t) - 1))
    if len(sorted_t) == 1:
        return np.zeros(len(t), dtype=np.int64)
    left = sorted_t[i - 1]
    right = sorted_t[np.minimum(i, len(sorted_t) - 1)]
    return np.where(np.abs(t - left) <= np.abs(right - t), i - 1, i).astype(np.int64)


def read_correspondences(bag: str | Path, model: TruthModel,
                         topics: RegistrationTopics = RegistrationTopics(),
                         match_tolerance_ms: float = 5.0) -> Correspondences:
    """
    Read camera info, estimates and PSM (and ECM) joint states and pair them by stamp.

    :raises RegistrationError: unreadable bag, a missing topic, no valid camera info, no pair.
    """
    path = Path(bag)
    try:
        reader = BagReader(path)
    except BagError as exc:
        raise RegistrationError(str(exc)) from None
    with reader:
        available = reader.topics
        for name, msg_type, role in ((topics.camera_info, CAMERA_INFO_TYPE, 'camera info'),
                                     (topics.estimate, POSE_TYPE, 'tracker estimate'),
                                     (topics.psm_js, JOINT_STATE_TYPE, 'PSM joint state')):
            info = available.get(name)
            if info is None:
                hint = ' (run retrack_bag first)' if role == 'tracker estimate' else ''
                raise RegistrationError(f'{path}: no {role} topic {name} in the bag{hint}')
            if info.msg_type != msg_type:
                raise RegistrationError(f'{path}: topic {name} is {info.msg_type}, expected '
                                        f'{msg_type}')
        wanted = [topics.camera_info, topics.estimate, topics.psm_js]
        if topics.ecm_js in available:
            wanted.append(topics.ecm_js)
        k = None
        dist = None
        size = (0, 0)
        est: list[tuple[int, float, float, float]] = []
        psm_t: list[int] = []
        psm_q: list[NDArray[np.float64]] = []
        ecm_q = None
        warnings = list(reader.warnings)
        bad_js = 0
        try:
            for msg in reader.messages(topics=wanted):
                if msg.topic == topics.camera_info:
                    if k is None:
                        info = deserialize_message(msg.data, CameraInfo)
                        cand = np.asarray(info.k, dtype=np.float64).reshape(3, 3)
                        if np.all(np.isfinite(cand)) and cand[0, 0] > 0 and cand[1, 1] > 0:
                            k, size = cand, (int(info.width), int(info.height))
                            dist = _distortion(info, path)
                elif msg.topic == topics.estimate:
                    pose = deserialize_message(msg.data, PoseStamped)
                    p = pose.pose.position
                    est.append((header_ns(pose), p.x, p.y, p.z))
                else:
                    js = deserialize_message(msg.data, JointState)
                    try:
                        if msg.topic == topics.psm_js:
                            psm_q.append(model.psm_positions(js.name, js.position))
                            psm_t.append(header_ns(js))
                        elif ecm_q is None:
                            ecm_q = model.ecm_positions(js.name, js.position)
                    except JointStateError:
                        bad_js += 1
        except BagError as exc:
            warnings.append(f'reading stopped early: {exc}')
    if bad_js:
        warnings.append(f'{bad_js} malformed joint states skipped')
    if k is None:
        raise RegistrationError(f'{path}: no valid camera info on {topics.camera_info}')
    if not est or not psm_t:
        raise RegistrationError(f'{path}: {len(est)} estimates and {len(psm_t)} PSM joint '
                                'states: nothing to register')
    e = np.asarray(est, dtype=np.float64)
    e_t = np.asarray([r[0] for r in est], dtype=np.int64)
    order = np.argsort(np.asarray(psm_t, dtype=np.int64), kind='stable')
    js_t = np.asarray(psm_t, dtype=np.int64)[order]
    js_q = np.asarray(psm_q)[order]
    idx = _nearest(js_t, e_t)
    ok = np.abs(js_t[idx] - e_t) <= int(match_tolerance_ms * 1e6)
    ok &= e[:, 3] > 0
    xyz_cam = e[ok, 1:4]
    uv = (xyz_cam / xyz_cam[:, 2:3]) @ k.T
    xyz_rcm = np.array([model.rcm_poses(q).T_rcm_marker[:3, 3] for q in js_q[idx[ok]]])
    ecm_t = None
    if ecm_q is not None:
        ecm_t = model.camera_rcm_transform(js_q[0], ecm_q)
    return Correspondences(t_ns=e_t[ok], xyz_rcm_m=xyz_rcm.reshape(-1, 3), uv_px=uv[:, :2],
                           xyz_cam_est_m=xyz_cam, k_matrix=k, image_size=size,
                           estimates=len(est), joint_states=len(psm_t),
                           unmatched=int((~ok).sum()), ecm_T_cam_rcm=ecm_t, dist_coeffs=dist,
                           warnings=warnings)


def register_bag(bag: str | Path, model_path: str | Path | None = None,
                 topics: RegistrationTopics = RegistrationTopics(),
                 options: SolverOptions = SolverOptions(), match_tolerance_ms: float = 5.0,
                 fit_3d: bool = False) -> BagRegistration:
    """
    Register the camera from a recording.

    :param fit_3d: also fit the estimates' 3D positions to the RCM points (Kabsch-Umeyama over
        the PnP inliers): meaningful when the estimates carry a measured depth (stereo).
    :raises RegistrationError: see `read_correspondences` and `solve_pnp`.
    """
    try:
        model = TruthModel(model_path, psm_prefix=arm_of_topic(topics.psm_js),
                           ecm_prefix=arm_of_topic(topics.ecm_js))
    except KinematicsError as exc:
        # the joints' prefix is the arm of the PSM topic: name where it came from
        raise RegistrationError(f'{exc} (arm {arm_of_topic(topics.psm_js)!r} of the PSM '
                                f'topic {topics.psm_js})') from None
    data = read_correspondences(bag, model, topics, match_tolerance_ms)
    solution = solve_pnp(data.xyz_rcm_m, data.uv_px, data.k_matrix, options, data.dist_coeffs)
    fit = None
    if fit_3d:
        fit, _ = kabsch_umeyama(data.xyz_rcm_m[solution.inliers],
                                data.xyz_cam_est_m[solution.inliers])
    return BagRegistration(solution=solution, data=data, fit_3d_T_cam_rcm=fit)


def arm_of_topic(topic: str) -> str:
    """Return the arm of a ``/<arm>/...`` topic (the MJCF prefix of its joints)."""
    parts = [p for p in topic.split('/') if p]
    return parts[0] if parts else topic
