"""The recorder's pure logic: QoS adaptation, the writer queue, drops, failures; params files."""
from pathlib import Path
import threading
import time

from bag_pkg.errors import BagWriteError
from bag_pkg.qos import INFINITE_TIME, qos_profile
from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from common_pkg import contract
from common_pkg.params import check_values
from common_pkg.yaml_io import load_yaml
import pytest
from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from validation_pkg.errors import RecorderError
from validation_pkg.recording import recorder_node
from validation_pkg.recording.recorder import (adapt_qos_to_offers, DEFAULT_TOPICS,
                                               qos_dict_from_profile, Recording)
from validation_pkg.truth import kinematics_node

CONFIG_DIR = Path(__file__).resolve().parents[1] / 'config'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
# A PoseStamped in CDR (header stamp 0, frame '', pose zero, w=0): 4 + 60 bytes.
POSE_CDR = bytes([0, 1, 0, 0]) + bytes(8) + (1).to_bytes(4, 'little') + bytes(4) + bytes(56)


def test_qos_adapts_to_offers_as_rosbag2():
    reliable = qos_profile(reliability='reliable')
    best = qos_profile(reliability='best_effort')
    latched = qos_profile(durability='transient_local')
    assert adapt_qos_to_offers([]) == ('reliable', 'volatile')
    assert adapt_qos_to_offers([reliable, reliable]) == ('reliable', 'volatile')
    assert adapt_qos_to_offers([reliable, best]) == ('best_effort', 'volatile')
    assert adapt_qos_to_offers([latched]) == ('reliable', 'transient_local')
    assert adapt_qos_to_offers([latched, reliable]) == ('reliable', 'volatile')


def test_rclpy_profiles_convert_to_rosbag2_dicts():
    profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=7,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         liveliness=LivelinessPolicy.AUTOMATIC,
                         deadline=Duration(seconds=2, nanoseconds=5))
    d = qos_dict_from_profile(profile)
    assert d['history'] == 'keep_last' and d['depth'] == 7
    assert d['reliability'] == 'best_effort' and d['durability'] == 'transient_local'
    assert d['deadline'] == {'sec': 2, 'nsec': 5}
    infinite = QoSProfile(depth=1, lifespan=Duration(nanoseconds=2**63 - 1))
    assert qos_dict_from_profile(infinite)['lifespan'] == INFINITE_TIME


def test_default_topics_are_the_contract_set():
    assert '/PSM1/tracker/overlay' not in DEFAULT_TOPICS
    assert len(DEFAULT_TOPICS) == len(set(DEFAULT_TOPICS))
    # What the scorer and retrack_bag need is all there, the tracker's status included.
    assert {contract.IMAGE_TOPIC, contract.CAMERA_INFO_TOPIC, contract.TRUTH_MARKER_POSE_TOPIC,
            contract.TRACKER_POSE_TOPIC, contract.TRACKER_POSE_COV_TOPIC,
            contract.TRACKER_STATUS_TOPIC} <= set(DEFAULT_TOPICS)
    assert DEFAULT_TOPICS == tuple(contract.RECORDED_TOPICS)


@pytest.mark.parametrize('module', [recorder_node, kinematics_node],
                         ids=['recorder_node', 'kinematics_node'])
def test_the_shipped_params_files_are_the_spec_defaults(module):
    path = CONFIG_DIR / f'{module.NODE_NAME}.yaml'
    values = load_yaml(path)['/**']['ros__parameters']
    checked, unknown = check_values(module.PARAMETERS, values)
    assert not unknown
    assert checked == {s.name: list(s.default) if s.is_list else s.default
                       for s in module.PARAMETERS}


def test_everything_submitted_is_written(tmp_path: Path):
    recording = Recording(str(tmp_path / 'bag'))
    recording.add_topic('/pose', POSE_TYPE, [qos_profile()])
    results = [recording.submit('/pose', POSE_CDR, 1000 + i, 900 + i) for i in range(500)]
    summary = recording.stop()
    assert all(results) and summary.finished and summary.error is None
    assert summary.written == {'/pose': 500} and summary.dropped == {'/pose': 0}
    with BagReader(tmp_path / 'bag') as reader:
        times = [(m.log_time_ns, m.publish_time_ns) for m in reader.messages()]
    assert times == [(1000 + i, 900 + i) for i in range(500)]
    assert recording.stop() is summary   # idempotent
    assert not recording.submit('/pose', POSE_CDR, 5000, 5000)


def _stuck_disk(monkeypatch) -> tuple:
    """Make BagWriter.write block until the returned gate opens; `entered` is set on a call."""
    gate, entered = threading.Event(), threading.Event()
    original = BagWriter.write

    def slow_write(self, *args, **kwargs):
        entered.set()
        gate.wait(5.0)   # the disk is stuck until the test opens the gate
        return original(self, *args, **kwargs)

    monkeypatch.setattr(BagWriter, 'write', slow_write)
    return gate, entered


def test_full_queue_drops_and_counts_without_blocking(tmp_path: Path, monkeypatch):
    gate, entered = _stuck_disk(monkeypatch)
    recording = Recording(str(tmp_path / 'bag'), max_queue_messages=3)
    recording.add_topic('/pose', POSE_TYPE, [])
    start = time.monotonic()
    assert recording.submit('/pose', POSE_CDR, 1000, 1000)
    # The writer takes the first message and is stuck writing it: from then on the queue
    # holds exactly 3 more, and every further one is dropped.
    assert entered.wait(5.0)
    accepted = [recording.submit('/pose', POSE_CDR, 1001 + i, 1001 + i) for i in range(19)]
    assert time.monotonic() - start < 1.0   # submit never waits for the writer
    assert accepted == [True] * 3 + [False] * 16
    stats = recording.stats()
    assert stats.topics['/pose'].received == 20
    assert stats.dropped == 16 and stats.queued_messages == 3
    gate.set()
    summary = recording.stop()
    assert summary.written['/pose'] == 4
    assert summary.dropped['/pose'] == 16
    with BagReader(tmp_path / 'bag') as reader:
        assert [m.log_time_ns for m in reader.messages()] == [1000, 1001, 1002, 1003]


def test_byte_bound_of_the_queue(tmp_path: Path, monkeypatch):
    # The documented bound: the bytes waiting in the queue never exceed max_queue_bytes; the
    # writer holds one more message besides (the one it is writing).
    gate, entered = _stuck_disk(monkeypatch)
    recording = Recording(str(tmp_path / 'bag'), max_queue_bytes=1000)
    recording.add_topic('/img', 'sensor_msgs/msg/Image', [])
    assert recording.submit('/img', bytes(300), 1, 1)
    assert entered.wait(5.0)
    accepted = [recording.submit('/img', bytes(300), i + 2, i + 2) for i in range(5)]
    assert accepted == [True, True, True, False, False]   # 900 bytes fit, 1200 would not
    stats = recording.stats()
    assert stats.queued_bytes == 900 <= 1000
    gate.set()
    summary = recording.stop()
    assert summary.written['/img'] == 4 and summary.dropped['/img'] == 2


def test_a_message_larger_than_the_byte_bound_is_queued_alone(tmp_path: Path, monkeypatch):
    # A single message above the bound still goes through an empty queue (else a large image
    # could never be recorded), and nothing else is queued behind it.
    gate, entered = _stuck_disk(monkeypatch)
    recording = Recording(str(tmp_path / 'bag'), max_queue_bytes=1000)
    recording.add_topic('/img', 'sensor_msgs/msg/Image', [])
    assert recording.submit('/img', bytes(10), 1, 1)
    assert entered.wait(5.0)
    accepted = [recording.submit('/img', bytes(n), i + 2, i + 2)
                for i, n in enumerate((1500, 10, 1500))]
    assert accepted == [True, False, False]
    assert recording.stats().queued_bytes == 1500
    gate.set()
    summary = recording.stop()
    assert summary.written['/img'] == 2 and summary.dropped['/img'] == 2


def test_write_failure_stops_writing_and_is_reported(tmp_path: Path, monkeypatch):
    original = BagWriter.write
    calls = {'n': 0}

    def failing_write(self, *args, **kwargs):
        calls['n'] += 1
        if calls['n'] > 10:
            raise BagWriteError('writing x failed: disk full (no space left on device)')
        return original(self, *args, **kwargs)

    monkeypatch.setattr(BagWriter, 'write', failing_write)
    recording = Recording(str(tmp_path / 'bag'))
    recording.add_topic('/pose', POSE_TYPE, [])
    for i in range(30):
        recording.submit('/pose', POSE_CDR, 1000 + i, 1000 + i)
    summary = recording.stop()
    assert 'disk full' in summary.error
    assert summary.written['/pose'] == 10 and summary.dropped['/pose'] == 20
    assert summary.finished   # what was written before the failure is a finished bag
    with BagReader(tmp_path / 'bag') as reader:
        assert reader.message_count == 10


def test_existing_bag_and_unknown_type_raise_recorder_error(tmp_path: Path):
    (tmp_path / 'old').mkdir()
    with pytest.raises(RecorderError, match='exists'):
        Recording(str(tmp_path / 'old'))
    recording = Recording(str(tmp_path / 'new'))
    with pytest.raises(RecorderError, match='/x'):
        recording.add_topic('/x', 'no_pkg/msg/Nothing', [])
    recording.stop()


def test_sequence_gaps_of_a_single_publisher_count_as_lost_in_transport(tmp_path: Path):
    recording = Recording(str(tmp_path / 'bag'))
    recording.add_topic('/pose', POSE_TYPE, [])
    recording.add_topic('/shared', POSE_TYPE, [])
    recording.note_publishers('/pose', 1)
    recording.note_publishers('/shared', 2)
    for seq in (1, 2, 3, 6, 7, 10):          # 4, 5, 8, 9 never arrived
        recording.submit('/pose', POSE_CDR, 1000 + seq, 1000 + seq, seq)
    for seq in (1, 2, 3):                     # a restarted publisher starts again at 1
        recording.submit('/pose', POSE_CDR, 2000 + seq, 2000 + seq, seq)
    for seq in (1, 5, 2, 9):                  # two publishers interleave: gaps mean nothing
        recording.submit('/shared', POSE_CDR, 3000 + seq, 3000 + seq, seq)
    stats = recording.stats()
    assert stats.topics['/pose'].lost_in_transport == 4
    assert stats.topics['/shared'].lost_in_transport == 0
    summary = recording.stop()
    assert summary.lost_in_transport == {'/pose': 4, '/shared': 0}
    assert summary.written == {'/pose': 9, '/shared': 4}
    assert any('lost in transport before the recorder 4' in line for line in summary.lines())
