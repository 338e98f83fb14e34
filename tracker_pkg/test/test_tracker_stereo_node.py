"""tracker_node in stereo mode on a private rclpy context: pairs, 3D poses, counters."""
import threading
import time

from common_pkg.contract import (LEFT_CAMERA_INFO_TOPIC, LEFT_IMAGE_TOPIC, LEFT_OPTICAL_FRAME,
                                 RIGHT_CAMERA_INFO_TOPIC, RIGHT_IMAGE_TOPIC, TRACKER_POSE_TOPIC,
                                 TRACKER_STATUS_TOPIC)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.core.synthetic_scene import render_scene, SyntheticScene
from tracker_pkg.image_conversion import fill_image_msg
from tracker_pkg.tracker_node import TrackerNode

pytestmark = pytest.mark.ros
F, CX, CY, BASELINE_M = 500.0, 319.5, 239.5, 0.0055
K = [F, 0.0, CX, 0.0, F, CY, 0.0, 0.0, 1.0]
P = {'left': [F, 0.0, CX, 0.0, 0.0, F, CY, 0.0, 0.0, 0.0, 1.0, 0.0],
     'right': [F, 0.0, CX, -F * BASELINE_M, 0.0, F, CY, 0.0, 0.0, 0.0, 1.0, 0.0]}
DISPARITY_PX = 25.0           # a band at F * BASELINE_M / 25 = 0.11 m


class StereoGraph:
    """A stereo tracker node and a peer that feeds it pairs and listens."""

    def __init__(self):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = TrackerNode(context=self.ctx, parameter_overrides=[
            Parameter('camera_mode', value='stereo'),
            Parameter('publish_overlay', value=False),
            Parameter('diagnostics_period_s', value=0.1)])
        self.peer = rclpy.create_node('stereo_test_peer', context=self.ctx)
        self.poses, self.statuses, self.diags = [], [], []
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.peer.create_subscription(PoseStamped, TRACKER_POSE_TOPIC, self.poses.append,
                                      reliable)
        self.peer.create_subscription(DiagnosticStatus, TRACKER_STATUS_TOPIC,
                                      self.statuses.append, reliable)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 10)
        self.image_pub = {e: self.peer.create_publisher(Image, t, qos_profile_sensor_data)
                          for e, t in (('left', LEFT_IMAGE_TOPIC), ('right', RIGHT_IMAGE_TOPIC))}
        self.info_pub = {e: self.peer.create_publisher(CameraInfo, t, qos_profile_sensor_data)
                         for e, t in (('left', LEFT_CAMERA_INFO_TOPIC),
                                      ('right', RIGHT_CAMERA_INFO_TOPIC))}
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        assert self.wait(lambda: all(p.get_subscription_count() > 0
                                     for p in self.image_pub.values()))

    def wait(self, condition, timeout_s=10.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if condition():
                return True
            time.sleep(0.005)
        return False

    def send(self, eye, rgb, stamp_ns):
        msg = Image()
        fill_image_msg(msg, rgb, 'rgb8')
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.header.frame_id = f'ECM_{eye}_optical'
        info = CameraInfo()
        info.header = msg.header
        info.height, info.width = rgb.shape[:2]
        info.k, info.p = K, P[eye]
        self.info_pub[eye].publish(info)
        self.image_pub[eye].publish(msg)

    def diagnostics(self):
        return {kv.key: float(kv.value) for kv in self.diags[-1].status[0].values}

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def graph():
    g = StereoGraph()
    yield g
    g.close()


def _pair(i):
    centre = (300.0 + 2.0 * i, 240.0)
    scene = SyntheticScene(center_px=centre, angle_deg=30.0)
    left = render_scene(scene)
    right = render_scene(SyntheticScene(center_px=(centre[0] - DISPARITY_PX, centre[1]),
                                        angle_deg=30.0))
    return left, right


def test_pairs_are_triangulated_in_the_left_frame_with_the_shaft_as_x(graph):
    t0 = 1_000_000_000
    n = 12
    for i in range(n):
        left, right = _pair(i)
        # Right first for every other pair: the order within a pair does not matter.
        for eye, rgb in ((('right', right), ('left', left)) if i % 2 else
                         (('left', left), ('right', right))):
            graph.send(eye, rgb, t0 + i * 33_000_000)
        graph.wait(lambda: len(graph.statuses) > i, 2.0)
    assert graph.wait(lambda: len(graph.poses) >= n - 1)
    pose = graph.poses[-1]
    assert pose.header.frame_id == LEFT_OPTICAL_FRAME
    p = pose.pose.position
    # The synthetic band is drawn 25 px apart: depth f B / d (the line's and the point's
    # disparities agree on a drawn pair; measured 0.1100 m).
    assert p.z == pytest.approx(F * BASELINE_M / DISPARITY_PX, rel=0.01)
    o = pose.pose.orientation
    x_axis = ig.quat_wxyz_to_matrix((o.w, o.x, o.y, o.z))[:, 0]
    # Drawn at 30 deg in both images: the shaft is parallel to the image plane, toward the
    # direction of the in-image angle.
    dx, dy = ig.angle_deg_to_direction(30.0)
    assert abs(x_axis[2]) < 0.05
    assert np.dot(x_axis[:2], (dx, dy)) > 0.99
    values = {kv.key: kv.value for kv in graph.statuses[-1].values}
    assert values['orientation'] == 'shaft_axis'
    assert values['axis_3d_source'] == 'stereo'
    assert float(values['image_angle_deg']) == pytest.approx(30.0, abs=1.0)
    assert graph.wait(lambda: graph.diags and graph.diagnostics()['pairs'] == n)
    d = graph.diagnostics()
    assert d['unpaired_left'] == 0 and d['unpaired_right'] == 0 and d['dropped_old'] == 0
    assert d['triangulated'] >= n - 1


def test_missing_right_images_are_counted_unpaired(graph):
    t0 = 2_000_000_000
    for i in range(10):
        left, right = _pair(i)
        graph.send('left', left, t0 + i * 33_000_000)
        if i % 3 != 1:
            graph.send('right', right, t0 + i * 33_000_000)
        time.sleep(0.02)
    # Pairs 0, 2, 3, 5, 6, 8, 9; left images 1, 4, 7 are evicted unpaired by the next pair.
    assert graph.wait(lambda: graph.diags and graph.diagnostics()['pairs'] == 7
                      and graph.diagnostics()['unpaired_left'] == 3)
    d = graph.diagnostics()
    assert d['unpaired_right'] == 0 and d['pending_left'] == 0
