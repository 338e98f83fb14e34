"""
Test recorder_node over real DDS, as a subprocess.

Signals, kill and recovery, late topics, restarting publishers, start-up errors, a full disk.

The test publishes from a private rclpy context and watches the recorder's /diagnostics to know
when everything sent has been received, instead of sleeping for a guessed time.
"""
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from bag_pkg.reader import BagReader
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import Image
from std_msgs.msg import String
from validation_pkg.pipeline.graph import DDS_PROFILE_ENV, DDS_PROFILE_FILE
from validation_pkg.pipeline.supervisor import resolve_share_file
import yaml

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'recorder_node.yaml'
IMAGE = '/ECM/camera/image_raw'
POSE = '/PSM1/truth/marker_pose'
# Fast DDS sends a 640x480 image (900 KiB) over UDP fragments unless its shared-memory segments
# are big enough; over UDP, best-effort images are lost on a busy machine. The recorder is
# tested here, not the transport: give the processes the pipeline's profile.


@pytest.fixture
def dds_env(monkeypatch):
    monkeypatch.setenv(DDS_PROFILE_ENV, str(resolve_share_file(DDS_PROFILE_FILE)))
    return dict(os.environ)


class Graph:
    """A private rclpy context with a node for publishing and watching /diagnostics."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('recorder_test_graph', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.diagnostics = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_diag(self, msg) -> None:
        for status in msg.status:
            if status.name == 'recorder_node: recording':
                self.diagnostics = {kv.key: kv.value for kv in status.values}
                self.diagnostics['_level'] = int.from_bytes(status.level, 'little') if isinstance(
                    status.level, bytes) else int(status.level)

    def spin_until(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def received(self, topic: str) -> int:
        return int(self.diagnostics.get(f'{topic} received', -1))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def graph(dds_env):
    g = Graph()
    yield g
    g.close()


def start_recorder(bag: Path, env: dict, *params: str) -> subprocess.Popen:
    args = [str(BIN / 'recorder_node'), '--ros-args', '--params-file', str(CONFIG),
            '-p', f'output:={bag}', '-p', 'diagnostics_period_s:=0.2',
            '-p', 'discovery_period_s:=0.1']
    for param in params:
        args += ['-p', param]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def stop(process: subprocess.Popen, sig: int) -> tuple:
    process.send_signal(sig)
    out, err = process.communicate(timeout=30)
    return process.returncode, out, err


def image_msg(i: int, width: int = 640, height: int = 480):
    msg = Image(height=height, width=width, encoding='rgb8', step=width * 3)
    msg.header.stamp.sec = i
    msg.data = np.full((height, width, 3), i % 256, np.uint8).tobytes()
    return msg


def pose_msg(i: int):
    msg = PoseStamped()
    msg.header.stamp.sec = i
    msg.header.frame_id = 'ECM_camera_optical'
    msg.pose.position.x = float(i)
    return msg


def check_with_rosbags(bag: Path) -> dict:
    """Open with rosbags, deserialize every message, compare counts with metadata.yaml."""
    store = get_typestore(Stores.ROS2_JAZZY)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    expected = {t['topic_metadata']['name']: t['message_count']
                for t in info['topics_with_message_count']}
    seen = dict.fromkeys(expected, 0)
    with RosbagsReader(bag) as reader:
        for connection, _, raw in reader.messages():
            store.deserialize_cdr(raw, connection.msgtype)
            seen[connection.topic] += 1
    assert seen == expected
    # And the Foxglove-style reader: the ros2msg schemas parse and every message decodes.
    with open(bag / f'{bag.name}_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert sum(1 for _ in reader.iter_decoded_messages()) == sum(expected.values())
    return seen


def wait_subscribed(graph: Graph, *publishers) -> None:
    assert graph.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers),
                            20.0), 'the recorder never subscribed'


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_finishes_the_bag_and_prints_counts(tmp_path: Path, dds_env, graph, sig):
    bag = tmp_path / 'bag'
    recorder = start_recorder(bag, dds_env)
    try:
        images = graph.node.create_publisher(type(image_msg(0)), IMAGE, qos_profile_sensor_data)
        poses = graph.node.create_publisher(type(pose_msg(0)), POSE, QoSProfile(depth=100))
        wait_subscribed(graph, images, poses)
        frames = 30
        for i in range(frames):
            images.publish(image_msg(i))
            poses.publish(pose_msg(i))
            graph.spin_until(lambda: False, 1 / 60)
        assert graph.spin_until(lambda: graph.received(POSE) == frames, 20.0)
        graph.spin_until(lambda: False, 0.5)   # one more diagnostics period
        image_count = graph.received(IMAGE)
        image_gaps = int(graph.diagnostics[f'{IMAGE} lost_in_transport'])
        pose_gaps = int(graph.diagnostics[f'{POSE} lost_in_transport'])
        code, out, err = stop(recorder, sig)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert code == 0, err
    assert 'recorded' in out and POSE in out and 'Traceback' not in err
    assert 'lost in transport before the recorder' in out
    # Sequence gaps never exceed what was really lost; reliable poses have none.
    assert 0 <= image_gaps <= frames - image_count and pose_gaps == 0
    counts = check_with_rosbags(bag)
    assert counts[POSE] == frames
    assert counts[IMAGE] == image_count > 0
    with BagReader(bag) as reader:
        topics = reader.topics
        assert topics[IMAGE].offered_qos_profiles[0]['reliability'] == 'best_effort'
        assert topics[POSE].offered_qos_profiles[0]['reliability'] == 'reliable'
        poses_back = list(reader.messages([POSE]))
    # Log time = receive time, publish time = DDS source time: both after the first stamps.
    assert all(m.publish_time_ns <= m.log_time_ns + 10**9 for m in poses_back)
    assert [m.log_time_ns for m in poses_back] == sorted(m.log_time_ns for m in poses_back)


def test_sigkill_loses_at_most_the_open_chunk_and_recover_bag_restores(
        tmp_path: Path, dds_env, graph):
    bag = tmp_path / 'bag'
    recorder = start_recorder(bag, dds_env, 'chunk_interval_s:=0.2')
    try:
        poses = graph.node.create_publisher(type(pose_msg(0)), POSE, QoSProfile(depth=100))
        wait_subscribed(graph, poses)
        for i in range(40):
            poses.publish(pose_msg(i))
            graph.spin_until(lambda: False, 0.01)
        assert graph.spin_until(lambda: graph.received(POSE) == 40, 20.0)
        graph.spin_until(lambda: False, 0.8)   # > chunk interval: the poses are on disk
        recorder.kill()
        recorder.communicate(timeout=30)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert not (bag / 'metadata.yaml').exists()
    result = subprocess.run([str(BIN / 'recover_bag'), str(bag)], env=dds_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    counts = check_with_rosbags(bag)
    assert counts[POSE] == 40
    with BagReader(bag) as reader:
        xs = [m.data for m in reader.messages([POSE])]
    assert [deserialize_message(d, PoseStamped).pose.position.x for d in xs] == list(
        map(float, range(40)))


def test_sigkill_while_publishing_loses_only_the_last_chunk_interval(
        tmp_path: Path, dds_env, graph):
    bag = tmp_path / 'bag'
    interval_s = 0.2
    recorder = start_recorder(bag, dds_env, f'chunk_interval_s:={interval_s}')
    sent_ns = []
    try:
        poses = graph.node.create_publisher(type(pose_msg(0)), POSE, QoSProfile(depth=100))
        wait_subscribed(graph, poses)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:   # ~100 Hz, right up to the kill
            poses.publish(pose_msg(len(sent_ns)))
            sent_ns.append(time.time_ns())
            graph.spin_until(lambda: False, 0.01)
        recorder.kill()
        kill_ns = time.time_ns()
        recorder.communicate(timeout=30)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    result = subprocess.run([str(BIN / 'recover_bag'), str(bag)], env=dds_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    with BagReader(bag) as reader:
        got = {int(deserialize_message(m.data, PoseStamped).pose.position.x)
               for m in reader.messages([POSE])}
    # Everything sent more than one chunk interval (plus delivery and scheduling slack)
    # before the kill is in the recovered bag.
    safe = [i for i, t in enumerate(sent_ns) if t < kill_ns - int((interval_s + 0.3) * 1e9)]
    assert len(safe) >= 10
    assert set(safe) <= got
    check_with_rosbags(bag)


def test_late_topic_and_restarting_publisher_are_recorded(tmp_path: Path, dds_env, graph):
    bag = tmp_path / 'bag'
    recorder = start_recorder(bag, dds_env, 'topics:=[/late,/restart]')
    try:
        graph.spin_until(lambda: bool(graph.diagnostics), 20.0)
        assert graph.diagnostics.get('not_yet_published') == '/late /restart'
        late = graph.node.create_publisher(String, '/late', QoSProfile(depth=100))
        first = graph.node.create_publisher(String, '/restart', QoSProfile(depth=100))
        wait_subscribed(graph, late, first)
        for i in range(10):
            late.publish(String(data=f'late {i}'))
        for i in range(5):
            first.publish(String(data=f'first {i}'))
        assert graph.spin_until(lambda: graph.received('/restart') == 5, 20.0)
        graph.node.destroy_publisher(first)
        # The restarted publisher offers best effort: the recorder must re-subscribe to match.
        second = graph.node.create_publisher(
            String, '/restart', QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        sent = 0
        deadline = time.monotonic() + 20.0
        while graph.received('/restart') < 10 and time.monotonic() < deadline:
            second.publish(String(data=f'second {sent}'))
            sent += 1
            graph.spin_until(lambda: False, 0.05)
        assert graph.received('/late') == 10
        received = graph.received('/restart')
        code, out, err = stop(recorder, signal.SIGINT)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert code == 0, err
    assert received >= 10
    counts = check_with_rosbags(bag)
    assert counts == {'/late': 10, '/restart': received}
    with BagReader(bag) as reader:
        texts = [m.data for m in reader.messages(['/restart'])]
    assert sum(b'second' in t for t in texts) == received - 5


def test_existing_output_and_bad_parameters_are_refused(tmp_path: Path, dds_env):
    (tmp_path / 'old').mkdir()
    cases = [([f'output:={tmp_path / "old"}'], 'exists'),
             ([f'output:={tmp_path / "new"}', 'qos_depth:=0'], 'qos_depth'),
             ([f'output:={tmp_path / "new"}', 'compression:=lz4'], 'compression'),
             ([f'output:={tmp_path / "new"}', 'topics:=[relative]'], 'topics'),
             (['output:=""'], 'output')]
    for params, word in cases:
        args = [str(BIN / 'recorder_node'), '--ros-args']
        for param in params:
            args += ['-p', param]
        result = subprocess.run(args, env=dds_env, capture_output=True, text=True, timeout=60)
        assert result.returncode == 1, (params, result.stderr)
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and word in lines[0] and 'Traceback' not in result.stderr
    assert not (tmp_path / 'new').exists()


@pytest.fixture
def small_disk(tmp_path: Path):
    mount_point = tmp_path / 'small_disk'
    mount_point.mkdir()
    subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mount_point)],
                   check=True, capture_output=True)
    try:
        yield mount_point
    finally:
        subprocess.run(['umount', '-l', str(mount_point)], check=False, capture_output=True)


def test_full_disk_gives_clear_error_and_keeps_what_was_written(small_disk, dds_env, graph):
    bag = small_disk / 'bag'
    recorder = start_recorder(bag, dds_env, 'chunk_size_mb:=0.3')
    rng = np.random.default_rng(7)
    try:
        images = graph.node.create_publisher(type(image_msg(0)), IMAGE, QoSProfile(depth=100))
        wait_subscribed(graph, images)
        for i in range(12):   # 12 incompressible 460 KiB images > 2 MiB
            msg = image_msg(i, 320, 480)
            msg.data = rng.integers(0, 256, 320 * 480 * 3, dtype=np.uint8).tobytes()
            images.publish(msg)
            graph.spin_until(lambda: False, 0.05)
        assert graph.spin_until(lambda: graph.diagnostics.get('_level') == 2, 20.0)
        code, out, err = stop(recorder, signal.SIGINT)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert code == 1
    assert 'disk full' in err and 'Traceback' not in err
    with BagReader(bag) as reader:   # finished with what fitted (the failed chunk cut off)
        kept = reader.topics[IMAGE].message_count
        assert 0 < kept < 12
        assert len(list(reader.messages([IMAGE]))) == kept
    check_with_rosbags(bag)
