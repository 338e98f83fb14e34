"""
Conformance of whole bags: the rosbag2 layouts other tools write, and damage in the middle.

Split bags, metadata versions 4 to 9 with integer QoS, sqlite3 bags (written here with the
rosbags library, as Humble's rosbag2 writes them), file-compressed bags, metadata.yaml paths
that lead out of the bag folder, deeply nested YAML, chunks that are cut, empty, CRC-damaged
or of an unknown compression, a bad record length in the middle of a killed recording, and
an unchunked file: each is read, or refused with one line naming the cause, and recover_bag
keeps every message that can be read.
"""
from pathlib import Path
import shutil
import struct

from bag_pkg import mcap_io
from bag_pkg.errors import BagError, BagFormatError
from bag_pkg.metadata import build_metadata, read_metadata_file, TopicRecord
from bag_pkg.reader import BagReader
from bag_pkg.recovery import recover_bag
from bag_pkg.writer import BagWriter
from bag_test_data import pose_bytes
from mcap.writer import Writer
import pytest
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import get_typestore, Stores
import yaml
import zstandard

POSE = '/PSM1/truth/marker_pose'
EST = '/PSM1/tracker/marker_pose'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
HUMBLE_QOS = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n'
              '  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n'
              '  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n'
              '  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n'
              '  avoid_ros_namespace_conventions: false')


def _poses(count: int, start: int = 0):
    return [(POSE if i % 2 == 0 else EST, pose_bytes(i), 10**9 + i * 10**6)
            for i in range(start, start + count)]


def _write(path: Path, messages, chunk_size: int = 4 * 2**20) -> Path:
    with BagWriter(path, chunk_size_bytes=chunk_size) as writer:
        writer.add_topic(POSE, POSE_TYPE)
        writer.add_topic(EST, POSE_TYPE)
        for topic, data, t_ns in messages:
            writer.write(topic, data, t_ns, t_ns)
    return path


def _read_all(path) -> list:
    with BagReader(path) as reader:
        return [(m.topic, m.data, m.log_time_ns) for m in reader.messages()]


def test_split_bag_reads_as_one_recording_in_order(tmp_path: Path):
    whole = _poses(60)
    parts = [_write(tmp_path / f'part{i}', whole[i * 20:(i + 1) * 20]) for i in range(3)]
    bag = tmp_path / 'split'
    bag.mkdir()
    names = []
    for i, part in enumerate(parts):
        names.append(f'split_{i}.mcap')
        shutil.move(str(part / f'part{i}_0.mcap'), bag / names[-1])
    info = build_metadata(names[0], [TopicRecord(POSE, POSE_TYPE, 30),
                                     TopicRecord(EST, POSE_TYPE, 30)], whole[0][2], whole[-1][2])
    info['relative_file_paths'] = names
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))
    with BagReader(bag) as reader:
        assert {t: i.message_count for t, i in reader.topics.items()} == {POSE: 30, EST: 30}
        assert reader.message_count == 60 and reader.warnings == []
    assert _read_all(bag) == sorted(whole, key=lambda m: m[2])
    with pytest.raises(BagFormatError, match='split into 3 files'):
        recover_bag(bag)
    # One file of the split bag, unfinished: repaired, and metadata.yaml (all three) kept.
    meta = (bag / 'metadata.yaml').read_bytes()
    with open(bag / names[1], 'rb') as stream:
        footer = mcap_io.read_footer(stream)
    data = (bag / names[1]).read_bytes()
    (bag / names[1]).write_bytes(data[:footer.summary_start - 13])
    report = recover_bag(bag / names[1])
    assert report.messages_kept == 20 and report.metadata_kept and not report.metadata_written
    assert (bag / 'metadata.yaml').read_bytes() == meta
    assert _read_all(bag) == sorted(whole, key=lambda m: m[2])


def _humble_mcap(path: Path, messages) -> None:
    """Write an MCAP file as Humble's rosbag2 does: integer QoS, placeholder metadata first."""
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='rosbag2 humble')
        writer.add_metadata('rosbag2', {'serialized_metadata': 'message_count: 0\n'})
        schema = writer.register_schema(POSE_TYPE, 'ros2msg', b'std_msgs/Header header\n')
        ids = {t: writer.register_channel(t, 'cdr', schema, {'offered_qos_profiles': HUMBLE_QOS})
               for t in (POSE, EST)}
        for topic, data, t_ns in messages:
            writer.add_message(ids[topic], t_ns, data, t_ns)
        writer.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
            {'version': 8, 'message_count': len(messages)})})
        writer.finish()


@pytest.mark.parametrize('version', [4, 5, 6, 7, 8, 9])
def test_metadata_versions_and_integer_qos(tmp_path: Path, version: int):
    messages = _poses(10)
    bag = tmp_path / 'old'
    bag.mkdir()
    _humble_mcap(bag / 'old_0.mcap', messages)
    topics = [{'topic_metadata': {'name': t, 'type': POSE_TYPE, 'serialization_format': 'cdr',
                                  'offered_qos_profiles': HUMBLE_QOS}, 'message_count': 5}
              for t in (POSE, EST)]
    info = {'version': version, 'storage_identifier': 'mcap', 'relative_file_paths':
            ['old_0.mcap'], 'duration': {'nanoseconds': 9 * 10**6},
            'starting_time': {'nanoseconds_since_epoch': 10**9}, 'message_count': 10,
            'topics_with_message_count': topics, 'compression_format': '',
            'compression_mode': ''}
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))
    with BagReader(bag) as reader:
        qos = reader.topics[POSE].offered_qos_profiles
        assert qos[0]['history'] == 'unknown' and qos[0]['reliability'] == 'reliable'
        assert qos[0]['durability'] == 'volatile' and qos[0]['liveliness'] == 'automatic'
        assert reader.message_count == 10 and reader.warnings == []
    with BagReader(bag / 'old_0.mcap') as reader:   # the last rosbag2 record, as rosbag2
        assert reader.metadata == {'version': 8, 'message_count': 10}
    with BagWriter(tmp_path / 'copy') as writer:    # what retrack_bag does with the QoS
        writer.add_topic(POSE, POSE_TYPE, qos)


def write_db3_bag(path: Path, messages) -> None:
    """Write a sqlite3 bag with rosbags, in the version 8 layout of Humble."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    with RosbagsWriter(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {t: writer.add_connection(t, POSE_TYPE, typestore=store) for t in (POSE, EST)}
        for topic, data, t_ns in messages:
            writer.write(conns[topic], t_ns, data)


def test_sqlite3_bag_reads_through_rosbags(tmp_path: Path):
    messages = _poses(20)
    write_db3_bag(tmp_path / 'db3', messages)
    assert any((tmp_path / 'db3').glob('*.db3'))
    with BagReader(tmp_path / 'db3') as reader:
        assert {t: i.message_count for t, i in reader.topics.items()} == {POSE: 10, EST: 10}
        assert reader.topics[POSE].msg_type == POSE_TYPE
        assert len(list(reader.messages(topics=[EST]))) == 10
    assert _read_all(tmp_path / 'db3') == messages
    with pytest.raises(BagFormatError, match='MCAP files only'):
        recover_bag(tmp_path / 'db3')


def test_compressed_files_are_named(tmp_path: Path):
    bag = _write(tmp_path / 'c', _poses(4))
    raw = (bag / 'c_0.mcap').read_bytes()
    (bag / 'c_0.mcap.zstd').write_bytes(zstandard.ZstdCompressor().compress(raw))
    with pytest.raises(BagFormatError, match='zstd-compressed file'):
        BagReader(bag / 'c_0.mcap.zstd')
    info = read_metadata_file(bag / 'metadata.yaml')
    info.update(compression_mode='FILE'.lower(), compression_format='zstd',
                relative_file_paths=['c_0.mcap.zstd'])
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))
    with pytest.raises(BagFormatError, match='compression_mode file'):
        BagReader(bag)
    info.update(compression_mode='MESSAGE', relative_file_paths=['c_0.mcap'])
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))
    with pytest.raises(BagFormatError, match='messages are compressed'):
        BagReader(bag)


@pytest.mark.parametrize('name', ['/etc/passwd', '../other/other_0.mcap', 'sub/../../x.mcap'])
def test_metadata_paths_stay_inside_the_bag_folder(tmp_path: Path, name: str):
    other = _write(tmp_path / 'other', _poses(4))
    before = (other / 'other_0.mcap').read_bytes()
    bag = _write(tmp_path / 'bag', _poses(4))
    info = read_metadata_file(bag / 'metadata.yaml')
    info['relative_file_paths'] = [name]
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))
    with pytest.raises(BagFormatError, match='not a file of the bag folder'):
        BagReader(bag)
    with pytest.raises(BagFormatError, match='not a file of the bag folder'):
        recover_bag(bag)
    assert (other / 'other_0.mcap').read_bytes() == before


def test_deeply_nested_metadata_is_one_line(tmp_path: Path):
    bag = _write(tmp_path / 'deep', _poses(4))
    (bag / 'metadata.yaml').write_text('a: ' + '[' * 500 + ']' * 500 + '\n')
    for call in (BagReader, recover_bag):
        with pytest.raises(BagFormatError, match='nested too deeply') as err:
            call(bag)
        assert '\n' not in str(err.value)


def _unfinished(bag: Path) -> bytes:
    """Return the bag's file cut before DataEnd (a killed writer)."""
    data = (bag / f'{bag.name}_0.mcap').read_bytes()
    with open(bag / f'{bag.name}_0.mcap', 'rb') as stream:
        footer = mcap_io.read_footer(stream)
    return data[:footer.summary_start - 13]


@pytest.mark.parametrize('tail', [b'', bytes(30)], ids=['zero-length', '30-byte'])
def test_an_empty_or_short_chunk_at_the_end(tmp_path: Path, tail: bytes):
    bag = _write(tmp_path / 'b', _poses(40), chunk_size=2000)
    (bag / 'metadata.yaml').unlink()
    data = _unfinished(bag) + struct.pack('<BQ', mcap_io.OP_CHUNK, len(tail)) + tail
    (bag / 'b_0.mcap').write_bytes(data)
    with BagReader(bag / 'b_0.mcap') as reader:
        assert len(list(reader.messages())) == 40 and reader.truncated
        assert any('malformed chunk' in w for w in reader.warnings)
    report = recover_bag(bag)
    assert report.messages_kept == 40 and report.messages_lost == 0
    assert _read_all(bag) == sorted(_poses(40), key=lambda m: m[2])


def test_a_bad_record_length_in_the_middle_loses_only_that_chunk(tmp_path: Path):
    messages = _poses(300)
    bag = _write(tmp_path / 'k', messages, chunk_size=1500)
    (bag / 'metadata.yaml').unlink()
    data = bytearray(_unfinished(bag))
    with open(bag / 'k_0.mcap', 'rb') as stream:
        scan = mcap_io.scan_file(stream, 'k')
    victim = scan.chunks[len(scan.chunks) // 3]
    lost = sum(victim.message_counts.values())
    struct.pack_into('<Q', data, victim.offset + 1, 2**40)   # a bad record length
    (bag / 'k_0.mcap').write_bytes(bytes(data))
    original = bytes(data)
    report = recover_bag(bag)
    assert len(scan.chunks) >= 20 and lost > 0
    assert report.messages_kept == 300 - lost and report.messages_lost == lost
    assert report.chunks_dropped == 1 and report.lost_unknown_chunks == 0
    assert report.gaps and report.gaps[0][0] == victim.offset
    assert report.damaged_copy.read_bytes() == original   # nothing destroyed
    got = _read_all(bag)
    assert len(got) == 300 - lost and set(got) <= set(messages)
    assert 'skipped bytes' in '\n'.join(report.lines())


def test_chunk_crc_mismatch_is_named_and_strict_refuses(tmp_path: Path):
    messages = _poses(40)
    with BagWriter(tmp_path / 'crc', compression='none', chunk_size_bytes=800) as writer:
        writer.add_topic(POSE, POSE_TYPE)
        writer.add_topic(EST, POSE_TYPE)
        for topic, data, t_ns in messages:
            writer.write(topic, data, t_ns, t_ns)
    bag = tmp_path / 'crc'
    with BagReader(bag) as reader:
        chunk = sorted(reader._chunks, key=lambda c: c.offset)[1]
    data = bytearray((bag / 'crc_0.mcap').read_bytes())
    data[chunk.data_offset + chunk.compressed_size - 1] ^= 0xFF   # a payload byte
    (bag / 'crc_0.mcap').write_bytes(bytes(data))
    with BagReader(bag) as reader:
        got = list(reader.messages())
        lost = 40 - len(got)
        assert 0 < lost < 40
        assert any(f'chunk at byte {chunk.offset} skipped ({lost} messages)' in w
                   and 'CRC mismatch' in w for w in reader.warnings)
        assert reader.truncated
    assert {(m.topic, m.data, m.log_time_ns) for m in got} <= set(messages)
    with BagReader(bag, strict=True) as reader, pytest.raises(BagFormatError,
                                                              match='CRC mismatch'):
        list(reader.messages())


def test_unknown_compression_is_named_first(tmp_path: Path):
    bag = _write(tmp_path / 'u', _poses(10))
    path = bag / 'u_0.mcap'
    data = path.read_bytes()
    path.write_bytes(data.replace(b'\x04\x00\x00\x00zstd', b'\x04\x00\x00\x00brot'))
    with BagReader(bag) as reader:
        assert list(reader.messages()) == []
        assert any("unsupported chunk compression 'brot'" in w for w in reader.warnings)


def test_recover_an_unchunked_file_counts_its_messages(tmp_path: Path):
    bag = tmp_path / 'flat'
    bag.mkdir()
    with open(bag / 'flat_0.mcap', 'wb') as stream:
        writer = Writer(stream, use_chunking=False)
        writer.start(profile='ros2')
        schema = writer.register_schema(POSE_TYPE, 'ros2msg', b'')
        cid = writer.register_channel(POSE, 'cdr', schema)
        for i in range(12):
            writer.add_message(cid, 10**9 + i, pose_bytes(i), 10**9 + i)
        writer.finish()
    data = (bag / 'flat_0.mcap').read_bytes()
    (bag / 'flat_0.mcap').write_bytes(data[:data.rindex(b'\x0f\x04\x00\x00\x00')])
    report = recover_bag(bag)
    assert report.messages_kept == 12
    with BagReader(bag) as reader:
        assert reader.message_count == 12 and len(list(reader.messages())) == 12


def test_a_channel_never_defined_is_named(tmp_path: Path):
    bag = _write(tmp_path / 'n', _poses(10))
    path = bag / 'n_0.mcap'
    with BagReader(bag) as reader:
        est = next(cid for cid, ch in reader._channels.items() if ch.topic == EST)
    data = _unfinished(bag)
    # Drop the Channel record of EST from the data section: its messages have no channel.
    with open(path, 'rb') as stream:
        scan = mcap_io.scan_file(stream, 'n')
    start = next(o for o, op, end in scan.records if op == mcap_io.OP_CHANNEL
                 and scan.channels[est] is not None
                 and mcap_io.parse_record(op, data[o + 9:end]).id == est)
    end = next(e for o, _, e in scan.records if o == start)
    path.write_bytes(data[:start] + data[end:])
    with BagReader(path) as reader:
        assert len(list(reader.messages())) == 5
        assert any(f'channel {est}' in w for w in reader.warnings)


def test_errors_are_project_errors(tmp_path: Path):
    with pytest.raises(BagError):
        BagReader(tmp_path / 'missing')


@pytest.mark.parametrize('tail, refused', [(bytes(40), False), (b'\x00\x42' * 20, True)],
                         ids=['zeros', 'garbage'])
def test_recover_drops_a_zero_tail_and_refuses_one_it_does_not_understand(
        tmp_path: Path, tail: bytes, refused: bool):
    bag = _write(tmp_path / 'z', _poses(20))
    (bag / 'metadata.yaml').unlink()
    data = _unfinished(bag) + tail
    (bag / 'z_0.mcap').write_bytes(data)
    if refused:
        with pytest.raises(BagFormatError, match='the file is left as it was'):
            recover_bag(bag)
        assert (bag / 'z_0.mcap').read_bytes() == data
        assert not (bag / 'metadata.yaml').exists()
    else:
        report = recover_bag(bag)
        assert report.messages_kept == 20 and 'zero bytes' in report.damage
        assert len(_read_all(bag)) == 20
