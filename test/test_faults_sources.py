"""
Faults: two sources on one scored topic, seen by who publishes it (the recorder's records).

The recorder writes the publishers of each topic (node name, endpoint GID) into the bag as
MCAP metadata records named ``publishers``; score_bag reads them. Over DDS, a second node that
publishes the estimate topic beside the tracker makes the score invalid even though every
stamp is in order (the stamp check alone sees nothing): a ``score_bag: warning:`` line naming
the topic and both publishers, ``valid: false`` with the reason in score.json, and report.md
says so first. A bag written by another tool (rosbags, no such record) and a recording with
one publisher per topic give no warning; a node replaced under the same name within the DDS
lease is not two sources. The rosbags library still reads a bag with the records.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import get_typestore, Stores
from validation_pkg.recording.publishers import (parse_publisher_records, Publisher,
                                                 publisher_record, PUBLISHERS_RECORD,
                                                 PublisherSample)
from validation_pkg.scoring.sources import two_publisher_problem
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

BIN = Path(sys.executable).parent
TRUTH = '/PSM1/truth/marker_pose'
ESTIMATE = '/PSM1/tracker/marker_pose'
INFO = '/ECM/camera/camera_info'
UNKNOWN = '_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_'   # rmw's name before discovery

# Republishes a synthetic recording's truth, camera info and estimates from nodes named as
# the pipeline's; with 'two', a second node (/other/tracker_node) also publishes the estimate
# topic: a second tracker in the same domain. It waits for the recorder, publishes every
# message reliably, waits for the acknowledgements, prints 'sent' and stays in the graph until
# its stdin closes (the recorder takes its last sample at its stop).
REPUBLISHER = """
import sys, time
import rclpy
from rclpy.qos import QoSProfile
from bag_pkg.reader import BagReader
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CameraInfo
bag, mode = sys.argv[1], sys.argv[2]
rclpy.init()
kin = rclpy.create_node('kinematics_node')
trk = rclpy.create_node('tracker_node')
qos = QoSProfile(depth=1000)
pubs = {'/PSM1/truth/marker_pose': kin.create_publisher(PoseStamped, '/PSM1/truth/marker_pose',
                                                        qos),
        '/ECM/camera/camera_info': kin.create_publisher(CameraInfo, '/ECM/camera/camera_info',
                                                        qos),
        '/PSM1/tracker/marker_pose': trk.create_publisher(PoseStamped,
                                                          '/PSM1/tracker/marker_pose', qos)}
nodes = [kin, trk]
if mode == 'two':
    other = rclpy.create_node('tracker_node', namespace='/other')
    other.create_publisher(PoseStamped, '/PSM1/tracker/marker_pose', qos)
    nodes.append(other)
end = time.monotonic() + 30.0
while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < end:
    time.sleep(0.02)
with BagReader(bag) as reader:
    for msg in reader.messages(list(pubs)):
        pubs[msg.topic].publish(msg.data)
        time.sleep(0.001)
ok = all(p.wait_for_all_acked(rclpy.duration.Duration(seconds=10.0)) for p in pubs.values())
print('sent' if ok else 'not acknowledged', flush=True)
sys.stdin.read()
for node in nodes:
    node.destroy_node()
rclpy.shutdown()
"""


def record_republished(tmp_path: Path, mode: str) -> Path:
    """Record a synthetic recording republished over DDS (mode 'one' or 'two'); return the bag."""
    source = tmp_path / 'source'
    write_synthetic_bag(source, SyntheticSpec(frames=60, image_payload_size=None))
    bag, log = tmp_path / 'bag', tmp_path / 'recorder.txt'
    recorder = subprocess.Popen(
        [str(BIN / 'recorder_node'), '--ros-args', '-p', f'output:={bag}',
         '-p', f'topics:=[{TRUTH}, {ESTIMATE}, {INFO}]', '-p', 'discovery_period_s:=0.1'],
        env=os.environ.copy(), stdout=subprocess.DEVNULL, stderr=log.open('w'))
    publisher = subprocess.Popen([sys.executable, '-c', REPUBLISHER, str(source), mode],
                                 env=os.environ.copy(), stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert publisher.stdout.readline().strip() == 'sent', publisher.stderr.read()
        time.sleep(0.3)   # a few discovery polls with every publisher in the graph
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=30) == 0, log.read_text()
    finally:
        if recorder.poll() is None:
            recorder.kill()
        recorder.wait(timeout=10)
        publisher.stdin.close()   # the republisher leaves the graph after the recorder
        publisher.wait(timeout=30)
    return bag


def score(bag: Path, out: Path) -> tuple[subprocess.CompletedProcess, dict]:
    """Score a bag into out; return the process and score.json."""
    proc = subprocess.run([str(BIN / 'score_bag'), str(bag), '--out', str(out), '--no-plots'],
                          env=os.environ.copy(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc, json.loads((out / 'score.json').read_text())


@pytest.mark.ros
@pytest.mark.slow
def test_a_second_publisher_of_the_estimates_over_dds_makes_the_score_invalid(
        tmp_path: Path) -> None:
    bag = record_republished(tmp_path, 'two')
    with BagReader(bag) as reader:
        samples = parse_publisher_records(reader.metadata_records(PUBLISHERS_RECORD))
        assert reader.topics[ESTIMATE].message_count == 60   # all from /tracker_node
    # (an endpoint found before its node is rmw's placeholder name for a sample or two)
    assert {p.node for s in samples[ESTIMATE] for p in s.publishers} - {UNKNOWN} == {
        '/tracker_node', '/other/tracker_node'}
    proc, scores = score(bag, tmp_path / 'scores')
    warnings = [line for line in proc.stderr.splitlines() if 'SCORE INVALID' in line]
    assert len(warnings) == 1, proc.stderr   # the estimates only; their stamps are in order
    assert warnings[0].startswith(f'score_bag: warning: SCORE INVALID: {ESTIMATE} has 2 '
                                  'publishers: '), warnings[0]
    assert '/other/tracker_node (gid ' in warnings[0] and ', /tracker_node (gid ' in warnings[0]
    assert scores['valid'] is False
    assert scores['invalid_reasons'] == [warnings[0][len('score_bag: warning: '):]]
    report = (tmp_path / 'scores' / 'report.md').read_text().splitlines()
    assert report[2] == '**This score is invalid**: the recording mixes more than one source.'
    assert report[4] == f'- {scores["invalid_reasons"][0]}'
    # Other tools ignore the records: rosbags reads the bag as any other.
    with RosbagsReader(bag) as reader:
        assert sum(1 for c, _, _ in reader.messages() if c.topic == ESTIMATE) == 60


@pytest.mark.ros
@pytest.mark.slow
def test_one_publisher_per_topic_over_dds_is_a_valid_score(tmp_path: Path) -> None:
    bag = record_republished(tmp_path, 'one')
    with BagReader(bag) as reader:
        samples = parse_publisher_records(reader.metadata_records(PUBLISHERS_RECORD))
    # One publisher in every sample (the republisher leaves only after the recorder's stop);
    # its name is /tracker_node once discovered (rmw's placeholder name before, in some runs).
    assert all(len(s.publishers) == 1 for s in samples[ESTIMATE])
    assert [s.publishers[0].node for s in samples[ESTIMATE]
            if s.publishers[0].node != UNKNOWN] == ['/tracker_node']
    proc, scores = score(bag, tmp_path / 'scores')
    assert 'SCORE INVALID' not in proc.stderr, proc.stderr
    assert scores['valid'] is True and scores['invalid_reasons'] == []


def test_a_bag_of_another_tool_has_no_records_and_no_warning(tmp_path: Path) -> None:
    source = tmp_path / 'source'
    write_synthetic_bag(source, SyntheticSpec(frames=60, image_payload_size=None))
    other = tmp_path / 'other'
    store = get_typestore(Stores.ROS2_JAZZY)
    writer = RosbagsWriter(other, version=9, storage_plugin=StoragePlugin.MCAP)
    with BagReader(source) as reader, writer:
        conns = {name: writer.add_connection(name, info.msg_type, typestore=store)
                 for name, info in reader.topics.items()}
        for msg in reader.messages():
            writer.write(conns[msg.topic], msg.log_time_ns, msg.data)
    with BagReader(other) as reader:
        assert reader.metadata_records(PUBLISHERS_RECORD) == []
    proc, scores = score(other, tmp_path / 'scores')
    assert 'SCORE INVALID' not in proc.stderr, proc.stderr
    assert scores['valid'] is True


def test_the_writer_keeps_publisher_records_through_the_summary_and_recovery(
        tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    pubs = [Publisher('/tracker_node', 'aa' * 16), Publisher('/other/tracker_node', 'bb' * 16)]
    with BagWriter(bag, chunk_interval_s=1e-9) as writer:
        writer.add_topic(ESTIMATE, 'geometry_msgs/msg/PoseStamped')
        writer.add_metadata(PUBLISHERS_RECORD, publisher_record(ESTIMATE, 5, pubs[:1]))
        writer.add_metadata(PUBLISHERS_RECORD, publisher_record(ESTIMATE, 9, pubs))
    with BagReader(bag) as reader:
        samples = parse_publisher_records(reader.metadata_records(PUBLISHERS_RECORD))
    assert samples == {ESTIMATE: [(5, tuple(sorted(pubs[:1]))), (9, tuple(sorted(pubs)))]}
    # A recording cut before its summary is read linearly: the records are still there.
    mcap = bag / 'bag_0.mcap'
    data = mcap.read_bytes()
    cut = data.rfind(b'rosbag2')   # inside the rosbag2 record, after ours
    mcap.write_bytes(data[:cut - 20])
    with BagReader(bag) as reader:
        assert len(reader.metadata_records(PUBLISHERS_RECORD)) == 2


def _sample(t_s: float, *publishers: str) -> tuple:
    """Return (t_ns, publishers) from 'node@gid' strings (the GID: a short tag)."""
    pubs = tuple(Publisher(text.split('@')[0], text.split('@')[1] * 16) for text in publishers)
    return (int(t_s * 1e9), pubs)


T1, T2, OTHER = '/tracker_node@a1', '/tracker_node@b2', '/other/tracker_node@c3'


@pytest.mark.parametrize('samples, end_s, invalid', [
    # two node names at once: two sources, however short
    ([_sample(0, T1), _sample(1, OTHER, T1), _sample(1.1, T1)], 9, True),
    # one node name, two GIDs for 18 s, then one: a killed node replaced (its lease ran out)
    ([_sample(0, T1), _sample(4, T1, T2), _sample(22, T2)], 30, False),
    # the same pair still there at the end, 6 s after it appeared: a replacement
    ([_sample(0, T1), _sample(4, T1, T2)], 10, False),
    # the same name twice for longer than any lease: two pipelines of the same nodes
    ([_sample(0, T1), _sample(4, T1, T2)], 60, True),
    ([_sample(0, T1), _sample(5, T2)], 60, False),
    # a new endpoint whose node is not discovered yet, named by a later sample: a replacement
    # if short; another node if its later name differs; two sources if it lasts
    ([_sample(0, T1), _sample(4, T1, f'{UNKNOWN}@b2'), _sample(4.2, T1, T2), _sample(21, T2)],
     30, False),
    ([_sample(0, T1), _sample(4, T1, f'{UNKNOWN}@c3'), _sample(4.2, T1, OTHER),
      _sample(5, T1)], 30, True),
    ([_sample(0, T1), _sample(4, T1, f'{UNKNOWN}@b2')], 60, True),
])
def test_two_publisher_rule(samples: list, end_s: float, invalid: bool) -> None:
    series = [PublisherSample(t, pubs) for t, pubs in samples]
    problem = two_publisher_problem(ESTIMATE, series, int(end_s * 1e9))
    assert (problem is not None) == invalid, problem
