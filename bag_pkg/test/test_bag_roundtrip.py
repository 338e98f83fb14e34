"""Write-then-read round trips of BagWriter and BagReader, checked by independent readers."""
from pathlib import Path

from bag_pkg import mcap_io
from bag_pkg.errors import BagExistsError, BagWriteError
from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from bag_test_data import (counts_by_topic, IMAGE, INFO, JOINTS, POSE, pose_bytes, SMALL, TYPES,
                           write_recording)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_typestore, Stores
import yaml


def _sorted_by_log_time(written):
    return sorted(written, key=lambda m: m[2])


def test_roundtrip_gives_back_every_message_in_log_time_order(tmp_path: Path):
    written = write_recording(tmp_path / 'bag', frames=40, image_size=(160, 120))
    with BagReader(tmp_path / 'bag') as reader:
        got = [(m.topic, m.data, m.log_time_ns, m.publish_time_ns) for m in reader.messages()]
        assert not reader.truncated and reader.warnings == []
        topics = reader.topics
    assert got == _sorted_by_log_time(written)
    assert {name: t.message_count for name, t in topics.items()} == counts_by_topic(written)
    assert {name: t.msg_type for name, t in topics.items()} == TYPES
    assert topics[IMAGE].offered_qos_profiles[0]['reliability'] == 'best_effort'
    assert topics[POSE].offered_qos_profiles[0]['reliability'] == 'reliable'
    assert topics[POSE].type_description_hash.startswith('RIHS01_')


def test_metadata_yaml_has_rosbag2_version_9_layout(tmp_path: Path):
    written = write_recording(tmp_path / 'rec', frames=5)
    info = yaml.safe_load((tmp_path / 'rec' / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    times = [m[2] for m in written]
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['rec_0.mcap']
    assert info['message_count'] == len(written)
    assert info['starting_time']['nanoseconds_since_epoch'] == min(times)
    assert info['duration']['nanoseconds'] == max(times) - min(times)
    assert info['files'][0]['path'] == 'rec_0.mcap'
    assert info['files'][0]['message_count'] == len(written)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts == counts_by_topic(written)
    meta = info['topics_with_message_count'][0]['topic_metadata']
    assert set(meta) == {'name', 'type', 'serialization_format', 'offered_qos_profiles',
                         'type_description_hash'}
    assert isinstance(meta['offered_qos_profiles'], list)


def test_mcap_library_sees_ros2_profile_schemas_channels_and_rosbag2_record(tmp_path: Path):
    written = write_recording(tmp_path / 'bag', frames=6)
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert {s.name for s in summary.schemas.values()} == set(TYPES.values())
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['depth'] == 10
        assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
        records = list(reader.iter_metadata())
        assert [r.name for r in records] == ['rosbag2']
        embedded = yaml.safe_load(records[0].metadata['serialized_metadata'])
        assert embedded['message_count'] == len(written)
        got = [(c.topic, m.data, m.log_time, m.publish_time)
               for _, c, m in reader.iter_messages(log_time_order=True)]
    assert got == _sorted_by_log_time(written)


def test_rosbags_opens_and_deserializes_every_message(tmp_path: Path):
    write_recording(tmp_path / 'bag', frames=12, image_size=(320, 240))
    store = get_typestore(Stores.ROS2_JAZZY)
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    expected = {t['topic_metadata']['name']: t['message_count']
                for t in info['rosbag2_bagfile_information']['topics_with_message_count']}
    seen = {}
    with RosbagsReader(tmp_path / 'bag') as reader:
        for connection, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)
            seen[connection.topic] = seen.get(connection.topic, 0) + 1
            if connection.topic == IMAGE:
                assert len(msg.data) == msg.step * msg.height == 320 * 240 * 3
        assert {c.topic: c.msgcount for c in reader.connections} == expected
        assert reader.connections[0].ext.offered_qos_profiles[0].reliability.name in (
            'BEST_EFFORT', 'RELIABLE')
    assert seen == expected


def test_reading_small_channels_never_decompresses_image_chunks(tmp_path: Path, monkeypatch):
    write_recording(tmp_path / 'bag', frames=60, image_size=(640, 480),
                    chunk_size_bytes=2 * 2**20)
    decompressed = []
    original = mcap_io.read_chunk_records

    def spy(stream, chunk):
        decompressed.append(chunk)
        return original(stream, chunk)

    monkeypatch.setattr(mcap_io, 'read_chunk_records', spy)
    with BagReader(tmp_path / 'bag') as reader:
        image_id = next(cid for cid, ch in reader._channels.items() if ch.topic == IMAGE)
        image_chunks = [c for c in reader._chunks if image_id in c.message_index_offsets]
        assert len(image_chunks) >= 10   # 60 images of 900 KiB in 2 MiB chunks
        small = list(reader.messages(SMALL))
        assert len(small) == 3 * 60
        assert not any(image_id in c.message_index_offsets for c in decompressed)
        assert reader.chunks_read == len(decompressed) == reader.chunk_count(SMALL)
        # Lanes: no chunk mixes images with small channels.
        assert reader.chunk_count(SMALL) == len(reader._chunks) - len(image_chunks)
        decompressed.clear()
        assert len(list(reader.messages([IMAGE]))) == 60
        assert len(decompressed) == len(image_chunks)


def test_time_range_and_topic_filter(tmp_path: Path):
    written = write_recording(tmp_path / 'bag', frames=30)
    start, end = written[20][2], written[80][2]
    with BagReader(tmp_path / 'bag') as reader:
        got = [(m.topic, m.log_time_ns) for m in reader.messages([POSE, JOINTS], start, end)]
    want = [(t, log) for t, _, log, _ in _sorted_by_log_time(written)
            if t in (POSE, JOINTS) and start <= log < end]
    assert got == want and got


def test_overlapping_chunks_merge_in_log_time_order(tmp_path: Path):
    # Images arrive with log times behind the poses (a slow camera): lanes overlap in time.
    with BagWriter(tmp_path / 'bag', chunk_size_bytes=200_000) as writer:
        writer.add_topic(IMAGE, TYPES[IMAGE])
        writer.add_topic(POSE, TYPES[POSE])
        for i in range(50):
            writer.write(POSE, pose_bytes(i), 10_000 + 10 * i)
            writer.write(IMAGE, bytes(100_000), 10_000 + 10 * i - 95)
    with BagReader(tmp_path / 'bag') as reader:
        times = [m.log_time_ns for m in reader.messages()]
    assert times == sorted(times) and len(times) == 100


def test_chunks_are_closed_by_age_and_on_disk_before_close(tmp_path: Path):
    now = [0.0]
    writer = BagWriter(tmp_path / 'bag', chunk_interval_s=0.5, clock=lambda: now[0])
    writer.add_topic(POSE, TYPES[POSE])
    for i in range(10):
        now[0] = 0.1 * i
        writer.write(POSE, pose_bytes(i), 1000 + i)
    # The first chunk closed when a message came 0.5 s after the chunk opened.
    assert writer.chunks_written == 1
    with BagReader(writer.file_path) as partial:
        assert partial.truncated
        assert [m.log_time_ns for m in partial.messages()] == [1000 + i for i in range(6)]
    now[0] = 5.0
    writer.flush_due()
    assert writer.chunks_written == 2
    writer.close()
    with BagReader(tmp_path / 'bag') as reader:
        assert reader.message_count == 10 and not reader.truncated


def test_writer_refuses_existing_bag_unknown_topic_and_bad_input(tmp_path: Path):
    (tmp_path / 'old').mkdir()
    with pytest.raises(BagExistsError, match='exists'):
        BagWriter(tmp_path / 'old')
    writer = BagWriter(tmp_path / 'new')
    writer.add_topic(POSE, TYPES[POSE])
    writer.add_topic(POSE, TYPES[POSE])   # repeating is fine
    with pytest.raises(BagWriteError, match='was added as'):
        writer.add_topic(POSE, TYPES[INFO])
    with pytest.raises(BagWriteError, match='not added'):
        writer.write('/nope', b'x', 1)
    with pytest.raises(BagWriteError, match='bytes'):
        writer.write(POSE, [1, 2], 1)
    with pytest.raises(BagWriteError, match='not installed|no .msg'):
        writer.add_topic('/x', 'no_such_pkg/msg/Thing')
    writer.close()
    with pytest.raises(BagWriteError, match='closed'):
        writer.write(POSE, b'x', 1)
    with pytest.raises(BagExistsError):
        BagWriter(tmp_path / 'new')


def test_uncompressed_bag_is_read_the_same(tmp_path: Path):
    written = write_recording(tmp_path / 'raw', frames=8, compression='none')
    with BagReader(tmp_path / 'raw') as reader:
        assert {c.compression for c in reader._chunks} == {''}
        got = [(m.topic, m.data, m.log_time_ns, m.publish_time_ns) for m in reader.messages()]
    assert got == _sorted_by_log_time(written)


def test_foxglove_ros2msg_decoder_reads_every_message(tmp_path: Path):
    # mcap_ros2 parses the ros2msg schema text the way Foxglove does and decodes the CDR.
    write_recording(tmp_path / 'bag', frames=5, image_size=(32, 24))
    decoded = {}
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(msg)
    assert {t: len(m) for t, m in decoded.items()} == dict.fromkeys(TYPES, 5)
    assert [m.pose.position.x for m in decoded[POSE]] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert decoded[IMAGE][0].width == 32 and len(decoded[IMAGE][0].data) == 32 * 24 * 3
    assert list(decoded[JOINTS][2].name) == ['yaw', 'pitch']
