"""tracker_node with two instruments over DDS: per-arm topics, identities, overlay, start-up."""
import math
import subprocess
import sys
import threading
import time

from common_pkg.contract import (CAMERA_INFO_TOPIC, IMAGE_TOPIC, PSM, PSM2, tracker_overlay_topic,
                                 tracker_pose_topic, tracker_status_topic)
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from tracker_pkg.core.synthetic_scene import render_scenes, SyntheticScene
from tracker_pkg.image_conversion import fill_image_msg, image_msg_to_rgb
from tracker_pkg.tracker_node import TrackerNode

pytestmark = pytest.mark.ros
K = [415.7, 0.0, 319.5, 0.0, 415.7, 239.5, 0.0, 0.0, 1.0]
BLUE_RGB = (20, 70, 230)


def _frames(n: int) -> list[tuple[SyntheticScene, SyntheticScene]]:
    # Green moves right, blue (in front) left: they cross half-way.
    return [(SyntheticScene(center_px=(236.0 + 6 * i, 240.0), angle_deg=30.0),
             SyntheticScene(center_px=(404.0 - 6 * i, 244.0), angle_deg=-30.0,
                            band_rgb=BLUE_RGB)) for i in range(n)]


def _uv(pose: PoseStamped) -> tuple[float, float]:
    p = pose.pose.position
    return (K[0] * p.x / p.z + K[2], K[4] * p.y / p.z + K[5])


def test_two_instruments_publish_each_on_its_own_topics():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = TrackerNode(context=ctx, parameter_overrides=[
        Parameter('instruments', value=[PSM, PSM2]),
        Parameter('centre_model', value='centroid'),      # flat synthetic bands
        Parameter('overlay_max_rate_hz', value=0.0)])
    peer = rclpy.create_node('instruments_test_peer', context=ctx)
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    poses = {PSM: [], PSM2: []}
    statuses = {PSM: [], PSM2: []}
    overlays = []
    for arm in (PSM, PSM2):
        peer.create_subscription(PoseStamped, tracker_pose_topic(arm), poses[arm].append,
                                 reliable)
        peer.create_subscription(DiagnosticStatus, tracker_status_topic(arm),
                                 statuses[arm].append, reliable)
    peer.create_subscription(Image, tracker_overlay_topic(PSM), overlays.append,
                             qos_profile_sensor_data)
    image_pub = peer.create_publisher(Image, IMAGE_TOPIC, reliable)
    info_pub = peer.create_publisher(CameraInfo, CAMERA_INFO_TOPIC, qos_profile_sensor_data)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(peer)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()

    def wait(condition, timeout_s=10.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not condition():
            time.sleep(0.005)
        return condition()

    try:
        assert wait(lambda: image_pub.get_subscription_count() > 0
                    and peer.count_publishers(tracker_pose_topic(PSM2)) > 0)
        frames = _frames(20)
        truth = {}
        for i, (a, b) in enumerate(frames):
            t_ns = 1_000_000_000 + i * 33_333_333
            msg = Image()
            fill_image_msg(msg, render_scenes([a, b]), 'rgb8')
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
            msg.header.frame_id = 'ECM_camera_optical'
            info = CameraInfo()
            info.header = msg.header
            info.height, info.width = 480, 640
            info.k = K
            info_pub.publish(info)
            image_pub.publish(msg)
            truth[t_ns] = {PSM: a.center_px, PSM2: b.center_px}
            # One frame at a time: the node's queue never drops (each arm's every frame seen).
            assert wait(lambda: len(statuses[PSM2]) == i + 1), i
        assert wait(lambda: len(overlays) >= 1)
        for arm, other in ((PSM, PSM2), (PSM2, PSM)):
            assert all(s.hardware_id == arm for s in statuses[arm])
            assert len(poses[arm]) >= 16
            for p in poses[arm]:
                t_ns = p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec
                u, v = _uv(p)
                own = math.dist((u, v), truth[t_ns][arm])
                # On its own band (measured: 0.0-1.7 px), never on the other's.
                assert own < 3.5, (arm, t_ns, own)
                assert own < math.dist((u, v), truth[t_ns][other])
        # The overlay names both instruments: their label colours are drawn.
        drawn = image_msg_to_rgb(overlays[-1])
        for colour in ((80, 255, 80), (80, 200, 255)):
            assert np.any(np.all(drawn == colour, axis=2)), colour
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
        rclpy.shutdown(context=ctx)
        thread.join(timeout=2.0)


@pytest.mark.parametrize('args, needle', [
    (['-p', 'instruments:=[PSM1, PSM3]'], 'parameter instruments'),
    (['-p', 'instruments:=[PSM1, PSM2]', '-p', 'PSM2.band_h_min:=50'],
     'PSM2.band_*'),
    (['-p', 'PSM2.band_v_min:=300'], 'parameter PSM2.band_v_min'),
])
def test_bad_instrument_parameters_are_one_line(args, needle):
    proc = subprocess.run([sys.executable, '-m', 'tracker_pkg.tracker_node', '--ros-args',
                           *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], proc.stderr
