"""Helpers the bag_pkg tests share: typed test messages and a small synthetic recording."""
from pathlib import Path
from typing import Dict, List, Tuple

from bag_pkg.qos import qos_profile
from bag_pkg.writer import BagWriter
import numpy as np
from rosbags.typesys import get_typestore, Stores

IMAGE = '/ECM/camera/image_raw'
INFO = '/ECM/camera/camera_info'
POSE = '/PSM1/truth/marker_pose'
JOINTS = '/PSM1/measured_js'
SMALL = [INFO, POSE, JOINTS]
TYPES = {IMAGE: 'sensor_msgs/msg/Image', INFO: 'sensor_msgs/msg/CameraInfo',
         POSE: 'geometry_msgs/msg/PoseStamped', JOINTS: 'sensor_msgs/msg/JointState'}


_STORE = get_typestore(Stores.ROS2_JAZZY)
_T = _STORE.types


def _header(seed: int):
    return _T['std_msgs/msg/Header'](
        stamp=_T['builtin_interfaces/msg/Time'](sec=seed, nanosec=0),
        frame_id='ECM_camera_optical')


def _cdr(msg, msg_type: str) -> bytes:
    # rosbags' serializer writes exact CDR; rclpy's serialize_message may append padding
    # (rmw_fastrtps uses its size estimate), which rosbags then refuses for some types.
    return bytes(_STORE.serialize_cdr(msg, msg_type))


def image_bytes(seed: int, width: int = 640, height: int = 480) -> bytes:
    """Return a serialized rgb8 Image with pseudo-random pixels."""
    rng = np.random.default_rng(seed)
    pixels = rng.integers(0, 256, height * width * 3, dtype=np.uint8)
    msg = _T['sensor_msgs/msg/Image'](header=_header(seed), height=height, width=width,
                                      encoding='rgb8', is_bigendian=0, step=width * 3,
                                      data=pixels)
    return _cdr(msg, 'sensor_msgs/msg/Image')


def pose_bytes(seed: int) -> bytes:
    """Return a serialized PoseStamped whose x is the seed."""
    pose = _T['geometry_msgs/msg/Pose'](
        position=_T['geometry_msgs/msg/Point'](x=float(seed), y=0.0, z=0.1),
        orientation=_T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    msg = _T['geometry_msgs/msg/PoseStamped'](header=_header(seed), pose=pose)
    return _cdr(msg, 'geometry_msgs/msg/PoseStamped')


def info_bytes(seed: int) -> bytes:
    """Return a serialized CameraInfo."""
    roi = _T['sensor_msgs/msg/RegionOfInterest'](x_offset=0, y_offset=0, height=0, width=0,
                                                 do_rectify=False)
    k = np.zeros(9)
    k[0] = 500.0 + seed
    msg = _T['sensor_msgs/msg/CameraInfo'](
        header=_header(seed), height=480, width=640, distortion_model='plumb_bob',
        d=np.zeros(5), k=k, r=np.eye(3).ravel(), p=np.zeros(12), binning_x=0, binning_y=0,
        roi=roi)
    return _cdr(msg, 'sensor_msgs/msg/CameraInfo')


def joints_bytes(seed: int) -> bytes:
    """Return a serialized JointState."""
    msg = _T['sensor_msgs/msg/JointState'](
        header=_header(seed), name=['yaw', 'pitch'],
        position=np.array([0.1 * seed, -0.1 * seed]), velocity=np.zeros(0),
        effort=np.zeros(0))
    return _cdr(msg, 'sensor_msgs/msg/JointState')


def write_recording(path: Path, frames: int, period_ns: int = 33_333_333,
                    image_size: Tuple[int, int] = (64, 48), **writer_args
                    ) -> List[Tuple[str, bytes, int, int]]:
    """
    Write a recording of `frames` camera frames; return what was written, in call order.

    Each frame has an image, a camera info, a pose and a joint state with distinct log times;
    publish times are log time minus 1 ms.
    """
    written = []
    makers = {IMAGE: lambda i: image_bytes(i, *image_size), INFO: info_bytes, POSE: pose_bytes,
              JOINTS: joints_bytes}
    with BagWriter(path, **writer_args) as writer:
        for topic, msg_type in TYPES.items():
            reliability = 'best_effort' if topic == IMAGE else 'reliable'
            writer.add_topic(topic, msg_type, [qos_profile(reliability=reliability)])
        for i in range(frames):
            for k, topic in enumerate(TYPES):
                log_ns = 1_000_000_000 + i * period_ns + k * 1000
                data = makers[topic](i)
                writer.write(topic, data, log_ns, log_ns - 1_000_000)
                written.append((topic, data, log_ns, log_ns - 1_000_000))
    return written


def counts_by_topic(written) -> Dict[str, int]:
    """Return the number of messages per topic."""
    counts: Dict[str, int] = {}
    for topic, *_ in written:
        counts[topic] = counts.get(topic, 0) + 1
    return counts
