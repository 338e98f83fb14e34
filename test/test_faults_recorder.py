"""
Faults: recorder_node with restarting publishing processes, and publishers of two types.

Publishers of one topic that disagree on its type are the second case.

validation_pkg/test/test_validation_recorder_node.py restarts a publisher inside one process;
here the publisher is a process that exits and is started again (a new DDS participant whose
sequence numbers start again at 1), as when the simulator or tracker is restarted. Every
message of the three runs must be in the bag, none counted as lost in transport. A topic with
publishers of two types must be recorded with the type of the publisher the recorder saw
first, whichever it is (one test each, the order of the publishers forced), with an error
naming both, and the recorder must finish the bag normally.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Callable, Iterator

from bag_pkg.reader import BagReader
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from std_msgs.msg import Int32, String

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
TOPIC = '/faults/pose'
# A publishing process: waits for the recorder, sends poses x = first..first+count-1 reliably,
# waits until they are acknowledged, exits.
PUBLISHER = """
import sys, time
import rclpy
from rclpy.qos import QoSProfile
from geometry_msgs.msg import PoseStamped
first, count = int(sys.argv[1]), int(sys.argv[2])
rclpy.init()
node = rclpy.create_node('faults_publisher')
pub = node.create_publisher(PoseStamped, sys.argv[3], QoSProfile(depth=1000))
end = time.monotonic() + 20.0
while pub.get_subscription_count() == 0 and time.monotonic() < end:
    time.sleep(0.02)
for i in range(first, first + count):
    msg = PoseStamped()
    msg.header.stamp.sec = i
    msg.pose.position.x = float(i)
    pub.publish(msg)
    time.sleep(0.005)
ok = pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10.0))
node.destroy_node()
rclpy.shutdown()
sys.exit(0 if ok else 3)
"""

# A publisher of another type on the same topic, until killed.
TEXT_PUBLISHER = """
import time
import rclpy
from rclpy.qos import QoSProfile
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('faults_text_publisher')
pub = node.create_publisher(String, '/faults/mixed', QoSProfile(depth=100))
while True:
    pub.publish(String(data='text'))
    time.sleep(0.05)
"""


class Watcher:
    """Reads the recorder's /diagnostics from a private context."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('recorder_faults_watcher', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.values: dict[str, str] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == 'recorder_node: recording':
                self.values = {kv.key: kv.value for kv in status.values}

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return done()

    def received(self, topic: str) -> int:
        return int(self.values.get(f'{topic} received', -1))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def watcher() -> Iterator[Watcher]:
    w = Watcher()
    yield w
    w.close()


def start_recorder(bag: Path, topics: str, log: Path) -> subprocess.Popen:
    """Start recorder_node on the given topics with short periods; stderr into log."""
    return subprocess.Popen(
        [str(BIN / 'recorder_node'), '--ros-args', '-p', f'output:={bag}',
         '-p', f'topics:={topics}', '-p', 'discovery_period_s:=0.1',
         '-p', 'diagnostics_period_s:=0.2'],
        env=os.environ.copy(), stdout=subprocess.PIPE, stderr=log.open('w'), text=True)


def stop(recorder: subprocess.Popen) -> tuple[int, str]:
    """SIGINT the recorder; return its exit code and stdout."""
    recorder.send_signal(signal.SIGINT)
    out, _ = recorder.communicate(timeout=30)
    return recorder.returncode, out


def rosbags_counts(bag: Path) -> dict[str, int]:
    """Return the message count per topic as the rosbags library reads the bag."""
    with RosbagsReader(bag) as reader:
        counts: dict[str, int] = {}
        for connection, _, _ in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    return counts


def test_a_publishing_process_that_restarts_is_recorded_without_loss(
        tmp_path: Path, watcher: Watcher) -> None:
    bag, log = tmp_path / 'bag', tmp_path / 'recorder.txt'
    recorder = start_recorder(bag, f'[{TOPIC}]', log)
    try:
        for first in (0, 30, 60):       # three runs of the "same node"
            run = subprocess.run([sys.executable, '-c', PUBLISHER, str(first), '30', TOPIC],
                                 env=os.environ.copy(), capture_output=True, text=True,
                                 timeout=60)
            assert run.returncode == 0, run.stderr
            assert watcher.spin_until(lambda: watcher.received(TOPIC) == first + 30, 20.0), \
                watcher.values
        lost = int(watcher.values[f'{TOPIC} lost_in_transport'])
        code, out = stop(recorder)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait(timeout=10)
    assert code == 0, log.read_text()
    assert lost == 0
    assert 'Traceback' not in log.read_text()
    with BagReader(bag) as reader:
        xs = [deserialize_message(m.data, PoseStamped).pose.position.x
              for m in reader.messages([TOPIC])]
    assert xs == [float(i) for i in range(90)]
    assert rosbags_counts(bag) == {TOPIC: 90}


def _recorder_subscribed_as(watcher: Watcher, msg_type: str) -> bool:
    return any(info.topic_type == msg_type and info.node_name == 'recorder_node'
               for info in watcher.node.get_subscriptions_info_by_topic('/faults/mixed'))


def _mixed_topic_outcome(bag: Path, err: str) -> tuple[str, list[bytes]]:
    """Check the log and the bag of a two-type run; return the recorded type and messages."""
    assert 'Traceback' not in err
    assert [line for line in err.splitlines() if 'several types' in line][0].count(
        'std_msgs/msg/') == 3      # both types named, and the one recorded
    with BagReader(bag) as reader:
        recorded = reader.topics['/faults/mixed'].msg_type
        raw = [m.data for m in reader.messages(['/faults/mixed'])]
    assert rosbags_counts(bag) == {'/faults/mixed': len(raw)}
    return recorded, raw


# The recorder keeps the type of the first publisher it sees and names both once it sees the
# second. Which one it sees first is a race of discovery when both exist at its start, so
# each test starts the publishers in its order and waits for the recorder's subscription.

def test_publishers_of_two_types_the_first_one_seen_is_recorded(
        tmp_path: Path, watcher: Watcher) -> None:
    bag, log = tmp_path / 'bag', tmp_path / 'recorder.txt'
    recorder = start_recorder(bag, '[/faults/mixed]', log)
    # Fast DDS refuses two types on one topic within one participant: a second process.
    texts = subprocess.Popen([sys.executable, '-c', TEXT_PUBLISHER], env=os.environ.copy(),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert watcher.spin_until(
            lambda: _recorder_subscribed_as(watcher, 'std_msgs/msg/String'), 20.0)
        assert watcher.spin_until(lambda: watcher.received('/faults/mixed') >= 5, 20.0), \
            watcher.values
        ints = watcher.node.create_publisher(Int32, '/faults/mixed', QoSProfile(depth=100))
        assert watcher.spin_until(lambda: 'several types' in log.read_text(), 20.0), \
            log.read_text()
        for i in range(20):       # no String subscription matches these
            ints.publish(Int32(data=i))
            watcher.spin_until(lambda: False, 0.01)
        assert ints.get_subscription_count() == 0
        code, _ = stop(recorder)
    finally:
        texts.kill()
        texts.wait(timeout=10)
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait(timeout=10)
    err = log.read_text()
    assert code == 0, err
    recorded, raw = _mixed_topic_outcome(bag, err)
    assert recorded == 'std_msgs/msg/String' and len(raw) >= 5
    assert {deserialize_message(d, String).data for d in raw} == {'text'}


def test_publishers_of_two_types_a_later_one_does_not_displace_the_first(
        tmp_path: Path, watcher: Watcher) -> None:
    bag, log = tmp_path / 'bag', tmp_path / 'recorder.txt'
    ints = watcher.node.create_publisher(Int32, '/faults/mixed', QoSProfile(depth=100))
    recorder = start_recorder(bag, '[/faults/mixed]', log)
    texts = None
    try:
        assert watcher.spin_until(lambda: ints.get_subscription_count() > 0, 20.0)
        texts = subprocess.Popen([sys.executable, '-c', TEXT_PUBLISHER], env=os.environ.copy(),
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        assert watcher.spin_until(lambda: 'several types' in log.read_text(), 20.0), \
            log.read_text()
        for i in range(20):
            ints.publish(Int32(data=i))
            watcher.spin_until(lambda: False, 0.01)
        assert watcher.spin_until(lambda: watcher.received('/faults/mixed') == 20, 20.0), \
            watcher.values
        code, _ = stop(recorder)
    finally:
        if texts is not None:
            texts.kill()
            texts.wait(timeout=10)
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait(timeout=10)
    err = log.read_text()
    assert code == 0, err
    recorded, raw = _mixed_topic_outcome(bag, err)
    assert recorded == 'std_msgs/msg/Int32'
    assert [deserialize_message(d, Int32).data for d in raw] == list(range(20))
