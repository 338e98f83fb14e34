"""
Faults, issue 7: the tracker_node executable fed bad input over real DDS, as a subprocess.

What tracker_pkg/test/test_tracker_node_graph.py does not: the node runs as its own process
(its real main, executor and QoS), gets every encoding string of sensor_msgs/image_encodings,
camera infos with zero, negative, NaN or infinite focal lengths, bytes that are not valid CDR
at all, and 1000 random malformed images (full-size headers too), each batch between good
frames. Every good frame must be tracked with its stamp, the process must stay up, and SIGINT
must end it with exit code 0 and no traceback.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Callable, Iterator

from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, Image
from tracker_pkg.core.synthetic_scene import render_scene, SyntheticScene
from tracker_pkg.image_conversion import ALL_ENCODINGS, fill_image_msg, SUPPORTED_ENCODINGS

pytestmark = pytest.mark.ros

EXE = Path(sys.executable).parent / 'tracker_node'
W, H = 320, 240          # small enough for Fast DDS's default shared-memory segment
K = [400.0, 0.0, 159.5, 0.0, 400.0, 119.5, 0.0, 0.0, 1.0]


def _stamp(msg, t_ns: int):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.header.frame_id = 'ECM_camera_optical'
    return msg


class Peer:
    """A private rclpy context that feeds tracker_node and listens to its output."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('tracker_faults_peer', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.poses: list[int] = []
        self.diag: dict[str, float] = {}
        self.node.create_subscription(
            PoseStamped, '/PSM1/tracker/marker_pose',
            lambda m: self.poses.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.images = self.node.create_publisher(Image, '/ECM/camera/image_raw',
                                                 qos_profile_sensor_data)
        self.infos = self.node.create_publisher(CameraInfo, '/ECM/camera/camera_info',
                                                qos_profile_sensor_data)
        self._good = [render_scene(SyntheticScene(center_px=(150.0 + 2 * i, 120.0),
                                                  angle_deg=15.0 + i, width=W, height=H))
                      for i in range(8)]
        self._sent_good = 0

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(': tracking'):
                self.diag = {kv.key: float(kv.value) for kv in status.values}

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return done()

    def pause(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def info(self, k: list[float] = K) -> None:
        msg = _stamp(CameraInfo(), 0)
        msg.width, msg.height, msg.k = W, H, k
        self.infos.publish(msg)

    def good_frame(self, timeout_s: float = 10.0) -> None:
        """
        Send camera info and two good frames; assert the second's pose comes back.

        Faults that reach the estimator (decodable junk frames) may lose the track; the first
        good frame after a loss is then only a tentative re-acquisition (no pose,
        docs/tracker.md) and the next one, 2 px on, confirms it.
        """
        for rgb in self._good[:2]:
            t_ns = 5 * 10**9 + self._sent_good * 33_333_333
            self._sent_good += 1
            self.info()
            self.images.publish(_stamp(fill_image_msg(Image(), rgb), t_ns))
            self.pause(0.005)
        assert self.spin_until(lambda: t_ns in self.poses, timeout_s), (
            f'good frame {self._sent_good} not tracked')

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture(scope='module')
def tracker(tmp_path_factory: pytest.TempPathFactory, module_ros_domain: int
            ) -> Iterator[tuple[subprocess.Popen, Peer, Path]]:
    log = tmp_path_factory.mktemp('tracker_faults') / 'stderr.txt'
    env = os.environ.copy()
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = os.path.join(
        get_package_share_directory('validation_pkg'), 'config', 'fastdds_profile.xml')
    proc = subprocess.Popen([str(EXE), '--ros-args', '-p', 'publish_overlay:=false',
                             '-p', 'diagnostics_period_s:=0.2'],
                            env=env, stdout=subprocess.DEVNULL, stderr=log.open('w'),
                            text=True)
    peer = Peer()
    try:
        assert peer.spin_until(lambda: peer.images.get_subscription_count() > 0
                               and peer.infos.get_subscription_count() > 0, 30.0), \
            'tracker_node never subscribed'
        # Discovery is not symmetric: send good frames until one pose comes back.
        deadline = time.monotonic() + 30.0
        while not peer.poses and time.monotonic() < deadline:
            try:
                peer.good_frame(timeout_s=0.5)
            except AssertionError:
                assert proc.poll() is None, log.read_text()[-2000:]
        assert peer.poses, 'tracker_node never tracked a good frame'
        yield proc, peer, log
    finally:
        peer.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def _encoding_frame(encoding: str, t_ns: int) -> Image:
    """Return a frame whose size and data are right for 3 bytes per pixel, in any encoding."""
    return _stamp(Image(height=H, width=W, encoding=encoding, step=W * 3,
                        data=bytes(W * 3 * H)), t_ns)


def test_every_encoding_string_then_a_good_frame(tracker) -> None:
    proc, peer, _ = tracker
    before = peer.diag.get('bad_images', 0)
    unsupported = [e for e in ALL_ENCODINGS if e not in SUPPORTED_ENCODINGS]
    for i, encoding in enumerate(unsupported + ['', 'jpeg', 'RGB8', 'rgb8 ', '\u00e9\u00e8']):
        peer.images.publish(_encoding_frame(encoding, i + 1))
        peer.pause(0.004)
        if i % 10 == 9:
            peer.good_frame()
    peer.good_frame()
    assert proc.poll() is None
    # Sent 4 ms apart, every one arrives (measured 53 of 53): at most 3 may be lost.
    sent = len(unsupported) + 5
    assert peer.spin_until(lambda: peer.diag.get('bad_images', 0) >= before + sent - 3, 5.0), \
        (sent, peer.diag)
    assert peer.diag['bad_images'] <= before + sent


@pytest.mark.parametrize('k', [
    [0.0] * 9, [0.0] + K[1:], K[:4] + [-400.0] + K[5:], [float('nan')] + K[1:],
    K[:4] + [float('inf')] + K[5:], K[:8] + [0.0],
], ids=['all-zero', 'fx-zero', 'fy-negative', 'fx-nan', 'fy-inf', 'bad-last-row'])
def test_bad_camera_info_is_ignored_and_the_last_good_k_stays(tracker, k: list[float]) -> None:
    proc, peer, _ = tracker
    before = peer.diag.get('bad_camera_info', 0)
    peer.info(k)
    assert peer.spin_until(lambda: peer.diag.get('bad_camera_info', 0) > before, 5.0)
    t_ns = 7 * 10**9 + len(peer.poses)
    peer.images.publish(_stamp(fill_image_msg(Image(), peer._good[0]), t_ns))
    assert peer.spin_until(lambda: t_ns in peer.poses, 10.0), 'the last good K was dropped'
    assert proc.poll() is None


def _not_cdr(rng: np.random.Generator, template: bytes) -> bytes:
    kind = int(rng.integers(0, 4))
    if kind == 0:      # cut anywhere
        return template[:int(rng.integers(0, len(template)))]
    if kind == 1:      # random bytes after a valid encapsulation header
        return template[:4] + rng.integers(0, 256, int(rng.integers(0, 80)),
                                           dtype=np.uint8).tobytes()
    if kind == 2:      # a string length far beyond the buffer
        return template[:12] + b'\xff\xff\xff\x7f' + template[16:]
    out = bytearray(template)  # bytes flipped in the header
    for i in rng.integers(4, min(len(out), 48), 6):
        out[int(i)] ^= 0xFF
    return bytes(out)


def test_bytes_that_are_not_cdr_between_good_frames(tracker) -> None:
    proc, peer, _ = tracker
    rng = np.random.default_rng(77)
    image = serialize_message(_stamp(Image(height=2, width=2, encoding='rgb8', step=6,
                                           data=bytes(12)), 1))
    info = serialize_message(_stamp(CameraInfo(), 1))
    for batch in range(5):
        for _ in range(40):
            peer.images.publish(_not_cdr(rng, image))
            peer.infos.publish(_not_cdr(rng, info))
        peer.pause(0.05)
        peer.good_frame()
    assert proc.poll() is None


def _malformed(rng: np.random.Generator) -> Image:
    msg = Image(encoding=str(rng.choice([*ALL_ENCODINGS, '', 'garbage'])))
    kind = int(rng.integers(0, 5))
    if kind == 0:      # full-size header, data one row short or one byte long
        msg.height, msg.width, msg.step = H, W, W * 3
        n = W * 3 * H + int(rng.choice([-W * 3, -1, 1]))
        msg.encoding = str(rng.choice(SUPPORTED_ENCODINGS[:2]))
    elif kind == 1:    # step shorter than a row of a supported encoding
        msg.height, msg.width = H, W
        msg.step = W * 3 - int(rng.integers(1, 4))
        msg.encoding = 'rgb8'
        n = msg.step * H
    elif kind == 2:    # huge declared sizes, small data
        msg.height, msg.width = int(rng.integers(2**16, 2**32)), int(rng.integers(1, 2**32))
        msg.step = int(rng.integers(0, 2**32))
        n = 64
    elif kind == 3:    # zero width or height
        msg.height, msg.width = int(rng.integers(0, 2)) * H, 0
        msg.step = int(rng.integers(0, 10))
        n = int(rng.integers(0, 30))
    else:              # random small headers and data
        msg.height, msg.width = int(rng.integers(0, 9)), int(rng.integers(0, 9))
        msg.step = int(rng.integers(0, 40))
        n = int(rng.integers(0, 200))
    msg.data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    return _stamp(msg, int(rng.integers(0, 10**9)))


def _accounted(diag: dict[str, float]) -> bool:
    """Return whether every image the node received was refused, replaced or processed."""
    return diag.get('received', -1) == sum(diag.get(k, 0) for k in (
        'bad_images', 'dropped', 'processed', 'no_camera_info'))


def test_fuzz_1000_malformed_images_between_good_frames(tracker) -> None:
    proc, peer, _ = tracker
    assert peer.spin_until(lambda: _accounted(peer.diag), 5.0), peer.diag
    before = dict(peer.diag)
    rng = np.random.default_rng(2024)
    sent = 0
    for batch in range(40):
        for _ in range(25):
            peer.images.publish(_malformed(rng))
            sent += 1
        peer.pause(0.02)
        peer.good_frame()
    assert sent == 1000 and proc.poll() is None
    assert peer.spin_until(lambda: _accounted(peer.diag), 5.0), peer.diag
    got = {k: peer.diag[k] - before.get(k, 0) for k in ('received', 'bad_images', 'dropped')}
    # Measured over six runs, of the 1000 bad and 80 good frames sent in bursts of 25: 598-866
    # received (0.55-0.80; the rest lost by best effort, more on a loaded machine), 344-550
    # refused as bad, 179-240 replaced in the node's queue before being looked at. Thresholds
    # about 0.7x the lowest; by construction at least the 5 last of each burst (the reader's
    # sensor-data depth) arrive, 0.26 of what is sent.
    assert 0.4 * (sent + 80) <= got['received'] <= sent + 80, got
    assert 0.25 * sent <= got['bad_images'] <= sent, got


def test_sigint_after_the_faults_exits_0_without_traceback(tracker) -> None:
    proc, peer, log = tracker
    peer.good_frame()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=20)
    err = log.read_text()
    assert proc.returncode == 0, err[-2000:]
    assert 'Traceback' not in err and 'Segmentation' not in err
