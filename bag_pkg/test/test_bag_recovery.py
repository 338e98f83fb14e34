"""recover_bag on files cut where a killed writer leaves them."""
from pathlib import Path
import shutil

from bag_pkg import mcap_io
from bag_pkg.errors import BagFormatError, BagNotFoundError
from bag_pkg.msg_definitions import message_definition
from bag_pkg.reader import BagReader
from bag_pkg.recovery import recover_bag
from bag_test_data import pose_bytes, write_recording
from mcap.writer import Writer
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_typestore, Stores


def _chunks_and_messages(path: Path):
    with BagReader(path) as reader:
        topic_of = {cid: ch.topic for cid, ch in reader._channels.items()}
        out = []
        for chunk in sorted(reader._chunks, key=lambda c: c.offset):
            records = mcap_io.read_chunk_records(reader._stream, chunk)
            out.append((chunk, [(topic_of[m[0]], m[2])
                                for m in mcap_io.iter_chunk_messages(records)]))
    return out


def _unfinished_copy(source: Path, dest: Path, cut_at: int) -> None:
    """Make `dest` a bag directory holding the first `cut_at` bytes and no metadata.yaml."""
    dest.mkdir()
    with open(source / f'{source.name}_0.mcap', 'rb') as stream:
        data = stream.read(cut_at)
    (dest / f'{dest.name}_0.mcap').write_bytes(data)


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp('rec') / 'full'
    write_recording(path, frames=60, image_size=(320, 240), chunk_size_bytes=400_000)
    return path, _chunks_and_messages(path / 'full_0.mcap')


def _check_restored(bag: Path, expected) -> None:
    with BagReader(bag) as reader:
        assert not reader.truncated and reader.warnings == []
        got = sorted((m.topic, m.log_time_ns) for m in reader.messages())
    assert got == sorted(expected)
    store = get_typestore(Stores.ROS2_JAZZY)
    with RosbagsReader(bag) as reader:
        count = 0
        for connection, _, raw in reader.messages():
            store.deserialize_cdr(raw, connection.msgtype)
            count += 1
        assert count == reader.message_count == len(expected)


@pytest.mark.parametrize('where', ['mid_chunk', 'after_chunk_in_index', 'between_chunks',
                                   'no_summary'])
def test_recover_keeps_every_complete_chunk(tmp_path: Path, recording, where: str):
    source, contents = recording
    middle = contents[len(contents) // 2][0]
    last = contents[-1][0]
    cut_at = {
        'mid_chunk': middle.offset + middle.length // 3,
        'after_chunk_in_index': middle.offset + middle.length + middle.message_index_length // 2,
        'between_chunks': middle.offset,
        'no_summary': last.offset + last.length + last.message_index_length,
    }[where]
    bag = tmp_path / 'cut'
    _unfinished_copy(source, bag, cut_at)
    report = recover_bag(bag)
    expected = [m for chunk, msgs in contents if chunk.offset + chunk.length <= cut_at
                for m in msgs]
    assert report.messages_kept == len(expected) > 0
    assert report.chunks_kept == sum(1 for c, _ in contents if c.offset + c.length <= cut_at)
    assert report.chunks_dropped == (1 if where == 'mid_chunk' else 0)
    assert report.metadata_written and (bag / 'metadata.yaml').is_file()
    _check_restored(bag, expected)
    again = recover_bag(bag)
    assert again.already_finished and again.messages_kept == len(expected)


def test_recover_writes_only_metadata_for_a_finished_file(tmp_path: Path, recording):
    source, contents = recording
    bag = tmp_path / 'full'
    shutil.copytree(source, bag)
    (bag / 'metadata.yaml').unlink()
    before = (bag / 'full_0.mcap').read_bytes()
    report = recover_bag(bag)
    assert report.already_finished and report.metadata_written
    assert (bag / 'full_0.mcap').read_bytes() == before
    _check_restored(bag, [m for _, msgs in contents for m in msgs])


def test_recover_of_file_with_only_a_header(tmp_path: Path, recording):
    source, contents = recording
    bag = tmp_path / 'early'
    _unfinished_copy(source, bag, contents[0][0].offset)
    report = recover_bag(bag)
    assert report.messages_kept == 0
    with BagReader(bag) as reader:
        assert reader.message_count == 0 and len(reader.topics) == 4


def test_recover_errors(tmp_path: Path):
    with pytest.raises(BagNotFoundError):
        recover_bag(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagFormatError, match='no .mcap'):
        recover_bag(tmp_path / 'empty')
    (tmp_path / 'text').mkdir()
    (tmp_path / 'text' / 'text_0.mcap').write_text('not mcap at all')
    with pytest.raises(BagFormatError, match='not an MCAP'):
        recover_bag(tmp_path / 'text')
    (tmp_path / 'short').mkdir()
    (tmp_path / 'short' / 'short_0.mcap').write_bytes(mcap_io.MAGIC + b'\x01\x10')
    with pytest.raises(BagFormatError, match='header'):
        recover_bag(tmp_path / 'short')


def test_file_of_another_writer_with_channels_inside_chunks(tmp_path: Path):
    # The mcap library (like rosbag2's C++ writer) puts schemas and channels inside chunks:
    # without a summary they are only found by looking into the chunks.
    bag = tmp_path / 'other'
    bag.mkdir()
    path = bag / 'other_0.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=2000)
        writer.start(profile='ros2', library='another writer')
        schema = writer.register_schema('geometry_msgs/msg/PoseStamped', 'ros2msg',
                                        message_definition('geometry_msgs/msg/PoseStamped')
                                        .encode())
        channel = writer.register_channel('/pose', 'cdr', schema)
        for i in range(100):
            writer.add_message(channel, 1000 + i, pose_bytes(i), 1000 + i)
        writer.finish()
    with BagReader(path) as whole:
        expected = [m.log_time_ns for m in whole.messages()]
        complete = sorted(whole._chunks, key=lambda c: c.offset)[:-1]
    cut_at = complete[-1].offset + complete[-1].length + complete[-1].message_index_length
    with open(path, 'r+b') as stream:
        stream.truncate(cut_at + 10)
    with BagReader(path) as reader:
        assert reader.truncated and list(reader.topics) == ['/pose']
        got = [m.log_time_ns for m in reader.messages()]
    assert got == expected[:len(got)] and 0 < len(got) < 100
    report = recover_bag(bag)
    assert report.messages_kept == len(got)
    with RosbagsReader(bag) as reader:
        assert reader.message_count == len(got)
        assert [c.topic for c in reader.connections] == ['/pose']
