"""
Faults: the kinematics_node executable fed bad joint states over DDS, as a subprocess.

Beyond validation_pkg/test/test_validation_kinematics_node.py (in-process): the real
executable, bad ECM states of every kind, effort arrays of the wrong length, -inf, empty and
very long name lists, reordered names on both arms, ECM stamps going backwards, and bytes that
are not CDR at all. Each bad message is followed by a good one; exactly the good ones must come
out, with their stamps and the truth of the ECM state in force, and SIGINT must end the process
with exit code 0 and no traceback.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Callable, Iterator

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from validation_pkg.truth.model import ECM_JOINTS, PSM_JOINTS, TruthModel

pytestmark = pytest.mark.ros

EXE = Path(sys.executable).parent / 'kinematics_node'
PSM = list(PSM_JOINTS)
ECM = list(ECM_JOINTS)
PSM_Q = [0.2, -0.1, 0.1, 0.5, 0.3, -0.2]
ECM_Q = [0.05, 0.1, 0.05, 0.0]
ECM_Q2 = [-0.1, 0.0, 0.06, 0.3]
INF, NAN = math.inf, math.nan


def js(names: list[str], positions: list[float], sec: int, **extra: list[float]) -> JointState:
    """Return a joint state stamped sec seconds."""
    msg = JointState(name=names, position=positions, **extra)
    msg.header.stamp.sec = sec
    return msg


class Peer:
    """Publishes joint states and collects the truth poses and the node's diagnostics."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('kinematics_faults_peer', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.psm = self.node.create_publisher(JointState, '/PSM1/measured_js', qos)
        self.ecm = self.node.create_publisher(JointState, '/ECM/measured_js', qos)
        self.markers: list[PoseStamped] = []
        self.tips: list[PoseStamped] = []
        self.counts: dict[str, int] = {}
        self.node.create_subscription(PoseStamped, '/PSM1/truth/marker_pose',
                                      self.markers.append, qos)
        self.node.create_subscription(PoseStamped, '/PSM1/truth/tool_tip_pose',
                                      self.tips.append, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == 'kinematics_node: ground truth':
                self.counts = {kv.key: int(kv.value) for kv in status.values
                               if kv.value.lstrip('-').isdigit()}

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return done()

    def ecm_state(self, msg: JointState | bytes) -> None:
        """Publish an ECM state and wait until the node has taken it (ecm_received)."""
        before = self.counts.get('ecm_received', 0)
        self.ecm.publish(msg)
        assert self.spin_until(lambda: self.counts.get('ecm_received', 0) > before, 10.0)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture(scope='module')
def kinematics(tmp_path_factory: pytest.TempPathFactory, module_ros_domain: int
               ) -> Iterator[tuple[subprocess.Popen, Peer, Path]]:
    log = tmp_path_factory.mktemp('kinematics_faults') / 'stderr.txt'
    proc = subprocess.Popen([str(EXE), '--ros-args', '-p', 'diagnostics_period_s:=0.1'],
                            env=os.environ.copy(), stdout=subprocess.DEVNULL,
                            stderr=log.open('w'))
    peer = Peer()
    try:
        assert peer.spin_until(lambda: peer.psm.get_subscription_count() > 0
                               and peer.ecm.get_subscription_count() > 0
                               and peer.node.count_publishers('/PSM1/truth/marker_pose') > 0
                               and bool(peer.counts), 30.0), 'kinematics_node not up'
        yield proc, peer, log
    finally:
        peer.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def _expected_marker(psm_q: list[float], ecm_q: list[float]) -> np.ndarray:
    return TruthModel().poses(psm_q, ecm_q).T_cam_marker[:3, 3]


def _position(msg: PoseStamped) -> np.ndarray:
    p = msg.pose.position
    return np.array([p.x, p.y, p.z])


BAD_ECM = [
    js([], [], 1), js(ECM[:3], ECM_Q[:3], 1), js(ECM + ['elbow'], ECM_Q + [0.0], 1),
    js(ECM[:3] + ['yaw'], ECM_Q, 1), js(ECM, ECM_Q[:3], 1), js(ECM, [NAN] + ECM_Q[1:], 1),
    js(ECM, ECM_Q[:3] + [-INF], 1), js(ECM, ECM_Q, 1, effort=[0.0] * 5),
    js(ECM, ECM_Q, 1, velocity=[0.0]), js([''] * 4, ECM_Q, 1),
]
BAD_PSM = [
    js([], [], 1), js(PSM, [], 1), js(PSM, PSM_Q, 1, effort=[1.0] * 7),
    js(PSM, PSM_Q[:5] + [-INF], 1), js(PSM[:5] + [''], PSM_Q, 1),
    js(PSM + ['jaw', 'jaw'], PSM_Q + [0.0, 0.0], 1),
    js([f'joint_{i}' for i in range(5000)], [0.0] * 5000, 1),
    js(PSM, PSM_Q + [0.0], 1), js(list(reversed(PSM)), PSM_Q[:5], 1),
]


def test_only_good_joint_states_give_poses(kinematics) -> None:
    proc, peer, _ = kinematics
    # Bad ECM states before any good one: nothing in force, PSM states wait.
    for msg in BAD_ECM:
        peer.ecm_state(msg)
    peer.ecm_state(js(list(reversed(ECM)), list(reversed(ECM_Q)), 10))   # reordered: fine
    good: list[int] = []
    for i, msg in enumerate(BAD_PSM):
        peer.psm.publish(msg)
        sec = 100 + i
        order = [3, 0, 5, 1, 4, 2]
        peer.psm.publish(js([PSM[j] for j in order], [PSM_Q[j] for j in order], sec))
        good.append(sec)
    assert peer.spin_until(lambda: len(peer.markers) >= len(good)
                           and peer.counts.get('rejected', 0) >= len(BAD_ECM) + len(BAD_PSM),
                           15.0), (len(peer.markers), peer.counts)
    peer.spin_until(lambda: False, 0.3)
    assert [m.header.stamp.sec for m in peer.markers] == good
    assert len(peer.tips) == len(good)
    assert peer.counts['rejected'] == len(BAD_ECM) + len(BAD_PSM)
    np.testing.assert_allclose(_position(peer.markers[-1]), _expected_marker(PSM_Q, ECM_Q),
                               atol=1e-9)
    assert proc.poll() is None


def test_backward_ecm_stamp_replaces_the_state_in_force(kinematics) -> None:
    proc, peer, _ = kinematics
    peer.ecm_state(js(ECM, ECM_Q, 50))
    peer.ecm_state(js(ECM, ECM_Q2, 20))     # older stamp, newer message: this one counts
    n = len(peer.markers)
    peer.psm.publish(js(PSM, PSM_Q, 300))
    assert peer.spin_until(lambda: len(peer.markers) == n + 1, 10.0)
    np.testing.assert_allclose(_position(peer.markers[-1]), _expected_marker(PSM_Q, ECM_Q2),
                               atol=1e-9)
    assert proc.poll() is None


def test_backward_and_repeated_psm_stamps_are_published_and_counted(kinematics) -> None:
    proc, peer, _ = kinematics
    before = peer.counts.get('stamps_backwards', 0)
    n = len(peer.markers)
    for sec in (400, 399, 399, 401):
        peer.psm.publish(js(PSM, PSM_Q, sec))
    assert peer.spin_until(lambda: len(peer.markers) == n + 4
                           and peer.counts.get('stamps_backwards', 0) == before + 2, 10.0)
    assert [m.header.stamp.sec for m in peer.markers[n:]] == [400, 399, 399, 401]


def test_bytes_that_are_not_cdr_are_dropped_and_the_node_goes_on(kinematics) -> None:
    proc, peer, _ = kinematics
    rng = np.random.default_rng(3)
    template = serialize_message(js(PSM, PSM_Q, 1))
    for i in range(100):
        cut = template[:int(rng.integers(0, len(template)))]
        noise = template[:4] + rng.integers(0, 256, int(rng.integers(0, 64)),
                                            dtype=np.uint8).tobytes()
        peer.psm.publish(cut if i % 2 else noise)
        peer.ecm.publish(noise if i % 2 else cut)
    n = len(peer.markers)
    peer.psm.publish(js(PSM, PSM_Q, 500))
    assert peer.spin_until(lambda: any(m.header.stamp.sec == 500 for m in peer.markers[n:]),
                           10.0)
    assert proc.poll() is None


def test_sigint_after_the_faults_exits_0_without_traceback(kinematics) -> None:
    proc, _, log = kinematics
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=20)
    err = log.read_text()
    assert proc.returncode == 0, err[-2000:]
    assert 'Traceback' not in err
    assert 'joint state ignored' in err      # the errors were reported, not swallowed


@pytest.mark.parametrize('limit, dropped, published', [(0, 3, 0), (2, 1, 2)])
def test_states_before_the_first_ecm_state_beyond_the_limit_are_counted(
        tmp_path: Path, limit: int, dropped: int, published: int) -> None:
    proc = subprocess.Popen([str(EXE), '--ros-args', '-p', 'diagnostics_period_s:=0.1',
                             '-p', f'pending_limit:={limit}'],
                            env=os.environ.copy(), stdout=subprocess.DEVNULL,
                            stderr=(tmp_path / 'stderr.txt').open('w'))
    peer = Peer()
    try:
        assert peer.spin_until(lambda: peer.psm.get_subscription_count() > 0
                               and peer.ecm.get_subscription_count() > 0
                               and peer.node.count_publishers('/PSM1/truth/marker_pose') > 0
                               and bool(peer.counts), 30.0), 'kinematics_node not up'
        for sec in (1, 2, 3):
            peer.psm.publish(js(PSM, PSM_Q, sec))
        assert peer.spin_until(lambda: peer.counts.get('psm_received', 0) == 3, 10.0)
        peer.ecm_state(js(ECM, ECM_Q, 1))
        assert peer.spin_until(lambda: peer.counts.get('pending_dropped', -1) == dropped
                               and len(peer.markers) == published, 10.0), peer.counts
        assert [m.header.stamp.sec for m in peer.markers] == [1, 2, 3][3 - published:]
    finally:
        peer.close()
        proc.kill()
        proc.wait(timeout=10)
