"""tracker_node on a private rclpy context: poses, stamps, bad input, fuzz, sim time, start-up."""
import os
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.core.synthetic_scene import render_scene, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig
from tracker_pkg.frame_queue import FrameQueue
from tracker_pkg.image_conversion import fill_image_msg
from tracker_pkg.tracker_node import TrackerNode

pytestmark = pytest.mark.ros
K = [500.0, 0.0, 319.5, 0.0, 500.0, 239.5, 0.0, 0.0, 1.0]
# Share of the fuzz's bad frames that reach the node: the sensor-data subscription keeps the
# last 5 of a burst of 21 that the executor has not taken yet (5/21 = 0.24); measured 0.26-0.29
# (278-306 of 1050) over three runs.
MIN_FUZZ_RECEIVED = 0.2


class Graph:
    """A tracker node and a peer that feeds it and listens, spun in a background thread."""

    def __init__(self, overrides=()):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = TrackerNode(context=self.ctx, parameter_overrides=list(overrides))
        self.peer = rclpy.create_node('tracker_test_peer', context=self.ctx)
        self.poses, self.overlays, self.diags = [], [], []
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.peer.create_subscription(PoseStamped, '/PSM1/tracker/marker_pose',
                                      self.poses.append, reliable)
        self.peer.create_subscription(Image, '/PSM1/tracker/overlay', self.overlays.append,
                                      qos_profile_sensor_data)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 10)
        self.image_pub = self.peer.create_publisher(Image, '/ECM/camera/image_raw',
                                                    qos_profile_sensor_data)
        self.info_pub = self.peer.create_publisher(CameraInfo, '/ECM/camera/camera_info',
                                                   qos_profile_sensor_data)
        self.clock_pub = self.peer.create_publisher(Clock, '/clock', 10)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.wait(lambda: self.image_pub.get_subscription_count() > 0
                  and self.peer.count_publishers('/PSM1/tracker/marker_pose') > 0)

    def wait(self, condition, timeout_s=10.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if condition():
                return True
            time.sleep(0.005)
        return False

    def send(self, rgb, stamp_ns, encoding='rgb8', info=True):
        msg = Image()
        fill_image_msg(msg, rgb, encoding)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.header.frame_id = 'ECM_camera_optical'
        if info:
            ci = CameraInfo()
            ci.header = msg.header
            ci.height, ci.width = rgb.shape[:2]
            ci.k = K
            self.info_pub.publish(ci)
        self.image_pub.publish(msg)
        return msg

    def close(self):
        # Stop spinning before destroying anything the spin thread may still be using.
        self.executor.shutdown(timeout_sec=5.0)
        self.thread.join(timeout=5.0)
        self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def graph():
    g = Graph()
    yield g
    g.close()


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _frames(n):
    return [(SyntheticScene(center_px=(300.0 + 3 * i, 240.0 - 2 * i), angle_deg=20.0 + 2 * i),
             1_000_000_000 + i * 33_333_333) for i in range(n)]


def test_poses_carry_the_image_stamp_frame_and_angle(graph):
    reference = Tracker(TrackerConfig(), np.array(K).reshape(3, 3))
    expected = []
    for scene, stamp in _frames(8):
        rgb = render_scene(scene)
        expected.append((stamp, reference.track(rgb)))
        graph.send(rgb, stamp)
        assert graph.wait(lambda: len(graph.poses) == len(expected))
    for pose, (stamp, result) in zip(graph.poses, expected):
        assert _stamp_ns(pose) == stamp
        assert pose.header.frame_id == 'ECM_camera_optical'
        q = pose.pose.orientation
        assert ig.quat_wxyz_to_angle_deg((q.w, q.x, q.y, q.z)) == pytest.approx(
            result.angle_deg, abs=1e-6)
        p = pose.pose.position
        assert (p.x, p.y, p.z) == pytest.approx(result.xyz_m, abs=1e-9)
    assert graph.wait(lambda: len(graph.overlays) >= 1)
    overlay = graph.overlays[0]
    assert overlay.encoding == 'rgb8' and overlay.height == 480 and overlay.width == 640
    assert graph.wait(lambda: len(graph.diags) >= 1, timeout_s=3.0)
    keys = {kv.key for kv in graph.diags[-1].status[0].values}
    assert {'processed', 'dropped', 'lost', 'processing_ms_median', 'latency_ms_p95'} <= keys


def test_frame_without_target_publishes_nothing_and_counts_lost(graph):
    graph.send(render_scene(SyntheticScene(band_rgb=(150, 150, 155))), 5)
    assert graph.wait(lambda: graph.node.lost == 1)
    graph.send(render_scene(SyntheticScene()), 6)
    assert graph.wait(lambda: len(graph.poses) == 1)
    assert _stamp_ns(graph.poses[0]) == 6


def _malformed(rng):
    """Return a random malformed Image (small: the fuzz is about headers and sizes)."""
    msg = Image()
    kind = rng.integers(0, 6)
    h, w = int(rng.integers(0, 6)), int(rng.integers(0, 6))
    msg.height, msg.width = h, w
    msg.encoding = str(rng.choice(['rgb8', 'bgr8', 'rgba8', 'bgra8', 'mono8', '32FC1',
                                   'bayer_rggb8', 'yuv422', '', 'garbage']))
    row = w * 3
    if kind == 0:      # wrong encoding, sizes right for rgb8
        msg.encoding = str(rng.choice(['mono8', '16UC1', 'bgr16', 'nv21']))
        msg.height, msg.width, msg.step = max(h, 1), max(w, 1), max(w, 1) * 3
    elif kind == 1:    # step shorter than a row
        msg.step = max(row - 1, 0)
    elif kind == 2:    # huge header
        msg.height, msg.width, msg.step = 60000, 60000, 180000
    elif kind == 3:    # data shorter or longer than step * height
        msg.step = row
    else:              # zero size or random step
        msg.step = int(rng.integers(0, 40))
    n = max(msg.step * msg.height + int(rng.choice([-3, -1, 1, 7])), 0)
    if kind == 2:
        n = 64
    msg.data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    if kind == 0 and msg.encoding and rng.random() < 0.5:
        msg.data = bytes(msg.step * msg.height)
    return msg


def test_fuzz_malformed_images_between_good_ones(graph):
    rng = np.random.default_rng(1234)
    good = [render_scene(SyntheticScene(center_px=(300.0 + i, 240.0), angle_deg=float(i)))
            for i in range(20)]
    n = graph.node
    sent_bad = 0

    def drained() -> bool:
        # Every frame received so far was handled: refused, replaced in the queue, or tracked.
        return (len(n._queue) == 0 and n._queue.put_count
                == n.bad_images + n.dropped + n.processed + n.no_camera_info)

    for i in range(50):
        received = n._queue.put_count
        for _ in range(21):
            graph.image_pub.publish(_malformed(rng))
            sent_bad += 1
        # Let the burst drain before the good frame: some of it has arrived and all that
        # arrived was handled (best effort may lose the rest; it then never arrives).
        assert graph.wait(lambda: n._queue.put_count > received and drained()), (
            f'burst {i} not drained', n.diagnostics_values())
        graph.send(good[i % len(good)], 10_000 + i)
        assert graph.wait(lambda: len(graph.poses) == i + 1), f'good frame {i} not tracked'
    assert graph.wait(drained)
    assert sent_bad == 1050
    assert [_stamp_ns(p) for p in graph.poses] == [10_000 + i for i in range(50)]
    # Every good frame tracked; every other frame received was refused or replaced.
    assert n.processed == 50 and n.lost == 0 and n.no_camera_info == 0
    received_bad = n._queue.put_count - 50
    assert n.bad_images + n.dropped == received_bad
    assert received_bad >= MIN_FUZZ_RECEIVED * sent_bad, n.diagnostics_values()
    assert n._worker.is_alive()


def test_bad_images_then_good_one_is_tracked(graph):
    rgb = render_scene(SyntheticScene())
    bad = Image()
    fill_image_msg(bad, rgb)
    bad.encoding = 'mono8'
    graph.image_pub.publish(bad)
    assert graph.wait(lambda: graph.node.bad_images == 1)
    short = Image()
    fill_image_msg(short, rgb)
    short.data = bytes(short.data)[:-5]
    graph.image_pub.publish(short)
    assert graph.wait(lambda: graph.node.bad_images == 2)
    for encoding in ('bgr8', 'rgba8', 'bgra8'):
        graph.send(rgb, 100, encoding)
    assert graph.wait(lambda: len(graph.poses) >= 1)


def test_no_or_bad_camera_info_means_no_pose():
    g = Graph()
    try:
        rgb = render_scene(SyntheticScene())
        g.send(rgb, 1, info=False)
        assert g.wait(lambda: g.node.no_camera_info == 1)
        ci = CameraInfo()
        ci.k = [float('nan')] * 9
        g.info_pub.publish(ci)
        assert g.wait(lambda: g.node.bad_camera_info >= 1)
        g.send(rgb, 2, info=False)
        assert g.wait(lambda: g.node.no_camera_info == 2)
        assert g.poses == []
        g.send(rgb, 3)
        assert g.wait(lambda: len(g.poses) == 1)
    finally:
        g.close()


def test_burst_is_bounded_and_every_frame_accounted_for(graph):
    rgb = render_scene(SyntheticScene())
    for i in range(40):
        graph.send(rgb, 1000 + i)
    n = graph.node
    assert graph.wait(lambda: n._queue.put_count > 0 and
                      n.processed + n.dropped + n.no_camera_info == n._queue.put_count
                      and len(n._queue) == 0 and len(graph.poses) == n.processed - n.lost,
                      timeout_s=10.0)
    assert n.processed >= 1 and n.no_camera_info == 0
    queue = FrameQueue()
    assert queue.put(1) is False and queue.put(2) is True and queue.take(0.0) == 2
    assert queue.dropped == 1 and queue.take(0.0) is None


def test_frame_queue_keeps_order_and_drops_the_oldest_when_full():
    box = FrameQueue(capacity=3)
    assert [box.put(i) for i in range(3)] == [False, False, False]
    assert box.put(3) is True and box.dropped == 1 and len(box) == 3
    assert [box.take(0.0) for _ in range(3)] == [1, 2, 3]
    assert box.take(0.0) is None and box.put_count == 4
    with pytest.raises(ValueError):
        FrameQueue(capacity=0)


def test_sim_time_latency_uses_the_ros_clock():
    g = Graph([Parameter('use_sim_time', value=True)])
    try:
        clock = Clock()
        clock.clock.sec = 50
        for _ in range(5):
            g.clock_pub.publish(clock)
            time.sleep(0.02)
        g.send(render_scene(SyntheticScene()), 49_990_000_000)
        assert g.wait(lambda: len(g.poses) == 1)
        latency = g.node.diagnostics_values()['latency_ms_median']
        assert latency == pytest.approx(10.0, abs=0.5)
    finally:
        g.close()


@pytest.mark.parametrize('arg, name', [
    ('band_h_max:=200', 'band_h_max'), ('projection:=fisheye', 'projection'),
    ('min_area_px:=-3.0', 'min_area_px'),
])
def test_invalid_parameter_stops_the_node_at_start_up(arg, name):
    exe = os.path.join(os.path.dirname(sys.executable), 'tracker_node')
    proc = subprocess.run([exe, '--ros-args', '-p', arg], capture_output=True, text=True,
                          timeout=60, env=os.environ.copy())
    assert proc.returncode != 0
    assert name in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_overlay_can_be_turned_off():
    g = Graph([Parameter('publish_overlay', value=False)])
    try:
        g.send(render_scene(SyntheticScene()), 7)
        assert g.wait(lambda: len(g.poses) == 1)
        time.sleep(0.1)
        assert g.overlays == [] and g.peer.count_publishers('/PSM1/tracker/overlay') == 0
    finally:
        g.close()


def test_runtime_parameter_changes_are_refused(graph):
    result = graph.node.set_parameters([Parameter('method', value='paper')])[0]
    assert not result.successful and 'restart' in result.reason
    assert graph.node.get_parameter('method').value == 'fast'
    assert graph.node.set_parameters([Parameter('use_sim_time', value=False)])[0].successful


@pytest.mark.parametrize('sig', ['SIGINT', 'SIGTERM'])
def test_node_process_stops_cleanly_on_a_signal(sig):
    exe = os.path.join(os.path.dirname(sys.executable), 'tracker_node')
    proc = subprocess.Popen([exe], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=os.environ.copy())
    try:
        deadline = time.monotonic() + 30.0
        line = ''
        while time.monotonic() < deadline and 'tracking' not in line:
            line = proc.stderr.readline()
        assert 'tracking' in line
        proc.send_signal(getattr(signal, sig))
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # rclpy's handlers take SIGINT and SIGTERM alike: a clean shutdown, exit 0 (a node killed
    # by an unhandled signal would return -SIGTERM).
    assert proc.returncode == 0, (proc.returncode, err)
    assert 'Traceback' not in err


def test_a_misspelt_parameter_is_named_in_one_warning_and_the_node_runs():
    exe = os.path.join(os.path.dirname(sys.executable), 'tracker_node')
    proc = subprocess.Popen([exe, '--ros-args', '-p', 'methd:=paper'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        deadline = time.monotonic() + 30.0
        seen = []
        while time.monotonic() < deadline and not any('tracking' in s for s in seen):
            seen.append(proc.stderr.readline())
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = ''.join(seen) + err
    warnings = [line for line in text.splitlines() if 'unknown parameter' in line]
    assert len(warnings) == 1, text
    assert 'methd' in warnings[0] and 'method' in warnings[0], warnings[0]
    assert proc.returncode == 0 and 'Traceback' not in text, text


@pytest.mark.parametrize('arg, name', [('image_topic:=bad-topic', 'image_topic'),
                                       ('pose_topic:=', 'pose_topic')])
def test_bad_topic_or_unparsable_argument_is_one_line(arg, name):
    exe = os.path.join(os.path.dirname(sys.executable), 'tracker_node')
    proc = subprocess.run([exe, '--ros-args', '-p', arg], capture_output=True, text=True,
                          timeout=60, env=os.environ.copy())
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 1 and len(lines) == 1 and name in lines[0], proc.stderr
