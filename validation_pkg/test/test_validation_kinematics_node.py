"""The kinematics node in a private rclpy context: good, bad and out-of-order joint states."""
from __future__ import annotations

import math
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from tracker_pkg.core.image_geometry import quat_wxyz_to_matrix
from validation_pkg.truth.kinematics_node import KinematicsNode
from validation_pkg.truth.model import ECM_JOINTS, PSM_JOINTS, TruthModel

MODEL = Path(__file__).parent / 'data' / 'kinematics_test_scene.xml'
PSM_Q = [0.3, -0.2, 0.12, 0.8, 0.4, -0.3]
ECM_Q = [0.1, 0.2, 0.05, -0.2]

pytestmark = pytest.mark.ros


def _js(names: list[str], positions: list[float], stamp_s: int,
        **extra: list[float]) -> JointState:
    msg = JointState(name=names, position=positions, **extra)
    msg.header.stamp.sec = stamp_s
    msg.header.stamp.nanosec = 500
    return msg


class Graph:
    """A kinematics node and a helper node sharing one private context and executor."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = KinematicsNode(context=self.ctx, parameter_overrides=[
            Parameter('model_path', value=str(MODEL)),
            Parameter('diagnostics_period_s', value=0.2)])
        self.helper = rclpy.create_node('kinematics_test_helper', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.helper)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.psm = self.helper.create_publisher(JointState, '/PSM1/measured_js', qos)
        self.ecm = self.helper.create_publisher(JointState, '/ECM/measured_js', qos)
        self.markers: list[PoseStamped] = []
        self.tips: list[PoseStamped] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.helper.create_subscription(PoseStamped, '/PSM1/truth/marker_pose',
                                        self.markers.append, qos)
        self.helper.create_subscription(PoseStamped, '/PSM1/truth/tool_tip_pose',
                                        self.tips.append, qos)
        self.helper.create_subscription(DiagnosticArray, '/diagnostics',
                                        self.diagnostics.append, 10)
        self.spin_until(lambda: self.psm.get_subscription_count() > 0
                        and self.ecm.get_subscription_count() > 0
                        and self.node._marker_pub.get_subscription_count() > 0)

    def spin_until(self, done: Callable[[], bool], timeout_s: float = 10.0) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return done()

    def spin_for(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.helper.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def graph() -> Graph:
    g = Graph()
    yield g
    g.close()


def _stamps_s(msgs: list[PoseStamped]) -> list[int]:
    return [m.header.stamp.sec for m in msgs]


def test_poses_carry_psm_stamp_and_the_truth(graph: Graph) -> None:
    # A PSM state before any ECM state is kept and published once the ECM state arrives.
    graph.psm.publish(_js(list(PSM_JOINTS), PSM_Q, 1))
    graph.spin_for(0.2)
    assert graph.markers == []
    graph.ecm.publish(_js(list(reversed(ECM_JOINTS)), list(reversed(ECM_Q)), 1))
    reordered = [5, 3, 1, 0, 2, 4]
    graph.psm.publish(_js([PSM_JOINTS[i] for i in reordered], [PSM_Q[i] for i in reordered], 2))
    assert graph.spin_until(lambda: len(graph.markers) == 2 and len(graph.tips) == 2)
    assert _stamps_s(graph.markers) == [1, 2]
    assert all(m.header.stamp.nanosec == 500 for m in graph.markers)
    assert all(m.header.frame_id == 'ECM_camera_optical' for m in graph.markers + graph.tips)
    expected = TruthModel(MODEL).poses(PSM_Q, ECM_Q)
    for msg, t in ((graph.markers[1], expected.T_cam_marker),
                   (graph.tips[1], expected.T_cam_tooltip)):
        p, o = msg.pose.position, msg.pose.orientation
        np.testing.assert_allclose([p.x, p.y, p.z], t[:3, 3], atol=1e-12)
        np.testing.assert_allclose(quat_wxyz_to_matrix([o.w, o.x, o.y, o.z]), t[:3, :3],
                                   atol=1e-12)


def test_bad_messages_give_no_output_and_the_node_keeps_going(graph: Graph) -> None:
    names = list(PSM_JOINTS)
    graph.ecm.publish(_js(list(ECM_JOINTS), ECM_Q, 1))
    bad_psm = [
        _js([], [], 10),
        _js(names[:5], PSM_Q[:5], 11),
        _js(names + ['elbow'], PSM_Q + [0.0], 12),
        _js(names[:5] + ['yaw'], PSM_Q, 13),
        _js(names, PSM_Q[:5], 14),
        _js(names, [math.nan] + PSM_Q[1:], 15),
        _js(names, PSM_Q[:5] + [math.inf], 16),
        _js(names, PSM_Q, 17, velocity=[0.0, 0.0]),
    ]
    # Each bad message is followed by a good one: no output for the bad, the good handled.
    for i, msg in enumerate(bad_psm):
        graph.psm.publish(msg)
        graph.psm.publish(_js(names, PSM_Q, 100 + i))
    # A bad ECM state changes nothing: the previous one stays in force.
    graph.ecm.publish(_js(list(ECM_JOINTS), [math.nan] * 4, 2))
    graph.psm.publish(_js(names, PSM_Q, 200))
    good = [100 + i for i in range(len(bad_psm))] + [200]
    assert graph.spin_until(lambda: len(graph.markers) >= len(good))
    graph.spin_for(0.3)
    assert _stamps_s(graph.markers) == good
    assert graph.node.counts['rejected'] == len(bad_psm) + 1
    expected = TruthModel(MODEL).poses(PSM_Q, ECM_Q).T_cam_marker[:3, 3]
    p = graph.markers[-1].pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], expected, atol=1e-12)


def test_backward_stamps_are_published_and_counted(graph: Graph) -> None:
    graph.ecm.publish(_js(list(ECM_JOINTS), ECM_Q, 1))
    for stamp in (5, 6, 4, 4):
        graph.psm.publish(_js(list(PSM_JOINTS), PSM_Q, stamp))
    assert graph.spin_until(lambda: len(graph.markers) == 4)
    assert _stamps_s(graph.markers) == [5, 6, 4, 4]
    assert graph.node.counts['stamps_backwards'] == 2
    assert graph.spin_until(lambda: any(
        kv.key == 'stamps_backwards' and kv.value == '2'
        for d in graph.diagnostics for s in d.status for kv in s.values))


def test_out_of_range_parameter_stops_start_up_with_one_message() -> None:
    proc = subprocess.run(
        [sys.executable, '-m', 'validation_pkg.truth.kinematics_node', '--ros-args',
         '-p', f'model_path:={MODEL}', '-p', 'qos_depth:=0'],
        env=os.environ.copy(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert 'qos_depth' in proc.stderr and 'Traceback' not in proc.stderr
    proc = subprocess.run(
        [sys.executable, '-m', 'validation_pkg.truth.kinematics_node', '--ros-args',
         '-p', 'model_path:=/nonexistent/scene.xml'],
        env=os.environ.copy(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert 'model file not found: /nonexistent/scene.xml' in proc.stderr
    assert 'Traceback' not in proc.stderr
