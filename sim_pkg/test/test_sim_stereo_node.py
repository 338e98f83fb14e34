"""sim_node in stereo over DDS: both eyes every frame with one stamp, and no mono camera."""
import os
import subprocess
import sys
import time

from common_pkg.contract import (CAMERA_INFO_TOPIC, ECM_JS_TOPIC, IMAGE_TOPIC,
                                 LEFT_CAMERA_INFO_TOPIC, LEFT_IMAGE_TOPIC, LEFT_OPTICAL_FRAME,
                                 PSM_JS_TOPIC, RIGHT_CAMERA_INFO_TOPIC, RIGHT_IMAGE_TOPIC,
                                 RIGHT_OPTICAL_FRAME, TRUTH_MARKER_MASK_TOPIC)
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, JointState

pytestmark = pytest.mark.ros

RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
FRAMES = 15


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.mark.slow  # a sim_node process over DDS: 4.5-7.5 s measured
def test_a_stereo_run_publishes_both_eyes_with_one_stamp_and_no_mono_camera():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('stereo_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    topics = {'left_info': (CameraInfo, LEFT_CAMERA_INFO_TOPIC, RELIABLE),
              'right_info': (CameraInfo, RIGHT_CAMERA_INFO_TOPIC, RELIABLE),
              'left': (Image, LEFT_IMAGE_TOPIC, qos_profile_sensor_data),
              'right': (Image, RIGHT_IMAGE_TOPIC, qos_profile_sensor_data),
              'mask': (Image, TRUTH_MARKER_MASK_TOPIC, RELIABLE),
              'psm': (JointState, PSM_JS_TOPIC, RELIABLE),
              'ecm': (JointState, ECM_JS_TOPIC, RELIABLE),
              'mono': (Image, IMAGE_TOPIC, qos_profile_sensor_data),
              'mono_info': (CameraInfo, CAMERA_INFO_TOPIC, RELIABLE)}
    got: dict[str, list] = {key: [] for key in topics}
    for key, (msg_type, topic, qos) in topics.items():
        node.create_subscription(msg_type, topic, lambda m, k=key: got[k].append(m), qos)
    cmd = [sys.executable, '-c', 'import sys; from sim_pkg.sim_node import main; '
           'sys.exit(main())', '--ros-args']
    for p in ('scenario:=suture_stereo', f'duration_s:={FRAMES / 30.0}', 'width:=320',
              'height:=240', 'start_delay_s:=0.3', 'min_stream_readers:=1',
              'reader_timeout_s:=30.0', 'linger_s:=0.3'):
        cmd += ['-p', p]
    proc = subprocess.Popen(cmd, env=os.environ.copy(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    mono_publishers = []
    try:
        deadline = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if got['psm']:
                mono_publishers.append(node.count_publishers(IMAGE_TOPIC)
                                       + node.count_publishers(CAMERA_INFO_TOPIC))
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, err.decode()
    expected = [round(k * 1e9 / 30.0) for k in range(1, FRAMES + 1)]
    for key in ('left_info', 'right_info', 'mask', 'psm'):  # reliable: every frame
        assert [_ns(m.header.stamp) for m in got[key]] == expected, key
    # the images are best effort; the pairs that arrived carry their frame's one stamp
    left = {_ns(m.header.stamp): m for m in got['left']}
    right = {_ns(m.header.stamp): m for m in got['right']}
    assert len(set(left) & set(right)) >= 0.8 * FRAMES
    assert set(left) | set(right) <= set(expected)
    for stamp in set(left) & set(right):
        assert left[stamp].header.frame_id == LEFT_OPTICAL_FRAME
        assert right[stamp].header.frame_id == RIGHT_OPTICAL_FRAME
        assert (left[stamp].width, left[stamp].height, left[stamp].encoding) == (320, 240,
                                                                                 'rgb8')
        assert bytes(left[stamp].data) != bytes(right[stamp].data)
    left_info, right_info = got['left_info'][-1], got['right_info'][-1]
    assert (left_info.header.frame_id, right_info.header.frame_id) == (LEFT_OPTICAL_FRAME,
                                                                       RIGHT_OPTICAL_FRAME)
    assert list(left_info.k) == list(right_info.k) and left_info.p[3] == 0.0
    assert right_info.p[3] == pytest.approx(-left_info.k[0] * 0.0055, rel=1e-12)
    assert all(m.header.frame_id == LEFT_OPTICAL_FRAME for m in got['mask'])
    # no mono camera in stereo: nothing published on it, and no publisher of it
    assert got['mono'] == [] and got['mono_info'] == []
    assert mono_publishers and max(mono_publishers) == 0
