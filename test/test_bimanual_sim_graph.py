"""Two arms over DDS: sim_node and a PSM2 kinematics node on bimanual_suture, one stamp a frame."""
import os
import subprocess
import sys
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState

pytestmark = [pytest.mark.ros, pytest.mark.slow]

RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
N_FRAMES = 30  # 1 s at 30 Hz


def _node_cmd(module: str, *params: str) -> list[str]:
    args = [sys.executable, '-c', f'import sys; from {module} import main; sys.exit(main())',
            '--ros-args']
    for p in params:
        args += ['-p', p]
    return args


def _ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_both_arms_joint_states_masks_and_truths_with_the_frame_stamps():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bimanual_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    topics = {
        'psm1_js': (JointState, '/PSM1/measured_js', RELIABLE),
        'psm2_js': (JointState, '/PSM2/measured_js', RELIABLE),
        'psm2_jaw': (JointState, '/PSM2/jaw/measured_js', RELIABLE),
        'psm1_mask': (Image, '/PSM1/truth/marker_mask', RELIABLE),
        'psm2_mask': (Image, '/PSM2/truth/marker_mask', RELIABLE),
        'image': (Image, '/ECM/camera/image_raw', qos_profile_sensor_data),
        'psm2_marker': (PoseStamped, '/PSM2/truth/marker_pose', RELIABLE),
        'psm2_tip': (PoseStamped, '/PSM2/truth/tool_tip_pose', RELIABLE),
        # read so that every reliable topic has its reader before the first frame
        'clock': (Clock, '/clock', RELIABLE),
        'psm1_jaw': (JointState, '/PSM1/jaw/measured_js', RELIABLE),
        'ecm_js': (JointState, '/ECM/measured_js', RELIABLE),
        'info': (CameraInfo, '/ECM/camera/camera_info', RELIABLE),
    }
    got: dict[str, list] = {key: [] for key in topics}
    for key, (typ, topic, qos) in topics.items():
        node.create_subscription(typ, topic, lambda m, k=key: got[k].append(m), qos)
    # a second reader of the streams the kinematics node does not read, so that sim_node's
    # min_stream_readers 2 waits for the kinematics node on the joint states
    for key in ('image', 'info', 'psm1_js'):
        typ, topic, qos = topics[key]
        node.create_subscription(typ, topic, lambda m: None, qos)
    kinematics = subprocess.Popen(
        _node_cmd('validation_pkg.truth.kinematics_node', 'psm_prefix:=PSM2') +
        ['-r', '__node:=kinematics_node_psm2'], env=os.environ.copy(),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    # the kinematics node's subscriptions and publishers matched before the first frame (the
    # probe is the other reader of the joint states)

    def ready() -> bool:
        return (node.count_subscribers('/PSM2/measured_js') == 2
                and node.count_subscribers('/ECM/measured_js') == 2
                and node.count_publishers('/PSM2/truth/marker_pose') == 1
                and node.count_publishers('/PSM2/truth/tool_tip_pose') == 1)
    deadline = time.monotonic() + 30.0
    while not ready() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert ready(), kinematics.poll()
    for _ in range(10):  # the match on the publishers' side, too
        executor.spin_once(timeout_sec=0.05)
    # min_readers 1: the first frame waits until the probe reads every reliable topic;
    # min_stream_readers 2: and until the kinematics node reads the ECM's and PSM2's states
    sim = subprocess.Popen(
        _node_cmd('sim_pkg.sim_node', 'scenario:=bimanual_suture', 'duration_s:=1.0',
                  'width:=320', 'height:=240', 'min_readers:=1', 'min_stream_readers:=2',
                  'reader_timeout_s:=30.0',
                  'real_time_factor:=0.0'),
        env=os.environ.copy(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and (
                sim.poll() is None or len(got['psm2_marker']) < N_FRAMES):
            executor.spin_once(timeout_sec=0.05)
        _, sim_err = sim.communicate(timeout=30)
        assert sim.returncode == 0, sim_err.decode()
    finally:
        for proc in (sim, kinematics):
            if proc.poll() is None:
                proc.send_signal(2)
                proc.wait(timeout=20)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    expected = [round(k * 1e9 / 30.0) for k in range(1, N_FRAMES + 1)]
    for key in ('psm1_js', 'psm2_js', 'psm2_jaw', 'psm2_marker', 'psm2_tip'):
        assert [_ns(m) for m in got[key]] == expected, key
    assert list(got['psm2_js'][-1].name) == ['yaw', 'pitch', 'insertion', 'roll',
                                             'wrist_pitch', 'wrist_yaw']
    assert list(got['psm2_jaw'][-1].name) == ['jaw']
    # PSM2 moves on its own trajectory, not PSM1's
    assert not np.allclose(got['psm2_js'][-1].position, got['psm1_js'][-1].position)
    # every image has both masks with its stamp, size and frame; the two bands are both seen
    images = {_ns(m): m for m in got['image']}
    assert len(images) >= 0.8 * N_FRAMES
    for key in ('psm1_mask', 'psm2_mask'):
        masks = {_ns(m): m for m in got[key]}
        assert set(masks) == set(expected), key
        for stamp, image in images.items():
            mask = masks[stamp]
            assert (mask.width, mask.height, mask.encoding) == (320, 240, 'mono8')
            assert mask.header.frame_id == image.header.frame_id
        pixels = np.frombuffer(bytes(masks[expected[-1]].data), dtype=np.uint8)
        assert (pixels == 255).sum() > 50, key
    assert got['psm2_marker'][-1].header.frame_id == 'ECM_camera_optical'
