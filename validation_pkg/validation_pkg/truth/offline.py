"""
The truth from joint states and a camera registration, offline: a recording gets its truth.

A real robot's recording has the PSM's joint states but no truth topic and no trustworthy
ECM-to-PSM chain. With a registration (T_cam_rcm, `validation_pkg.registration`), the truth
of each PSM joint state is ``T_cam_rcm @ T_rcm_marker(q)``: `truth_poses` is the one place
that chooses between a registration and the ECM chain (the kinematics node calls it too), and
`write_truth_bag` copies a bag and adds the truth topics, stamped with the joint states'
stamps, for `score_bag`. No rclpy node here (rclpy.serialization needs no context).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from bag_pkg.errors import BagError
from bag_pkg.qos import qos_profile
from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from common_pkg import contract
from common_pkg.stamps import header_ns, ns_to_stamp
from geometry_msgs.msg import PoseStamped
import numpy as np
from numpy.typing import ArrayLike, NDArray
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from validation_pkg.errors import JointStateError, KinematicsError
from validation_pkg.truth.model import matrix_to_position_quat, TruthModel, TruthPoses

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'


def truth_poses(model: TruthModel, psm_q: ArrayLike, *, T_cam_rcm: ArrayLike | None = None,
                ecm_q: ArrayLike | None = None) -> TruthPoses:
    """
    Return the camera-frame truth of a PSM configuration: by a registration, or the ECM chain.

    :raises KinematicsError: neither a registration nor ECM joints given.
    """
    if T_cam_rcm is not None:
        return model.poses_registered(psm_q, T_cam_rcm)
    if ecm_q is None:
        raise KinematicsError('the truth needs a camera registration or the ECM joint state')
    return model.poses(psm_q, ecm_q)


def pose_stamped(t_ns: int, frame_id: str, t: NDArray[np.float64]) -> PoseStamped:
    """Return a PoseStamped of a 4x4 pose."""
    xyz_m, (w, x, y, z) = matrix_to_position_quat(t)
    msg = PoseStamped()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz_m)
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = float(w), float(x), float(y), float(z)
    return msg


@dataclass(frozen=True)
class TruthBagStats:
    """What `write_truth_bag` did."""

    joint_states: int
    truths: int
    rejected: int
    copied: int


def write_truth_bag(in_bag: str | Path, out_bag: str | Path, T_cam_rcm: ArrayLike,
                    model: TruthModel | None = None, psm_topic: str = contract.PSM_JS_TOPIC,
                    frame_id: str = contract.OPTICAL_FRAME,
                    progress: Callable[[int, int], None] | None = None) -> TruthBagStats:
    """
    Copy in_bag to out_bag with the truth marker and tool-tip poses from the registration.

    Every topic is copied except the truth topics of the arm, which are written fresh, one
    pair per valid PSM joint state, logged at the joint state's log time.

    :raises KinematicsError: unreadable input, no PSM joint states, output not writable.
    """
    model = model or TruthModel()
    arm = model.psm_prefix
    marker_topic = contract.truth_marker_pose_topic(arm)
    tip_topic = contract.truth_tool_tip_pose_topic(arm)
    t = np.asarray(T_cam_rcm, dtype=np.float64)
    try:
        reader = BagReader(in_bag)
    except BagError as exc:
        raise KinematicsError(str(exc)) from None
    with reader:
        topics = reader.topics
        info = topics.get(psm_topic)
        if info is None or info.msg_type != JOINT_STATE_TYPE or info.message_count == 0:
            raise KinematicsError(f'{in_bag}: no PSM joint states on {psm_topic}')
        copied_topics = [n for n in topics if n not in (marker_topic, tip_topic)]
        try:
            writer = BagWriter(out_bag)
        except BagError as exc:
            raise KinematicsError(f'cannot create {out_bag}: {exc}') from None
        count = truths = rejected = copied = 0
        try:
            for name in copied_topics:
                writer.add_topic(name, topics[name].msg_type,
                                 topics[name].offered_qos_profiles or None)
            for name in (marker_topic, tip_topic):
                writer.add_topic(name, POSE_TYPE, [qos_profile(reliability='reliable',
                                                               depth=100)])
            for msg in reader.messages(topics=copied_topics):
                writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)
                copied += 1
                if msg.topic != psm_topic:
                    continue
                count += 1
                if progress is not None and count % 200 == 0:
                    progress(count, info.message_count)
                js = deserialize_message(msg.data, JointState)
                try:
                    q = model.psm_positions(js.name, js.position)
                except JointStateError:
                    rejected += 1
                    continue
                poses = truth_poses(model, q, T_cam_rcm=t)
                stamp_ns = header_ns(js)
                for topic, pose in ((marker_topic, poses.T_cam_marker),
                                    (tip_topic, poses.T_cam_tooltip)):
                    writer.write(topic, serialize_message(pose_stamped(stamp_ns, frame_id, pose)),
                                 msg.log_time_ns, msg.log_time_ns)
                truths += 1
            writer.close()
        except BagError as exc:
            try:
                writer.close()
            except BagError:
                pass
            raise KinematicsError(str(exc)) from None
    return TruthBagStats(joint_states=count, truths=truths, rejected=rejected, copied=copied)
