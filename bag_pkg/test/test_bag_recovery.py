"""recover_bag on files cut where a killed writer leaves them."""
from pathlib import Path
import shutil
from typing import Dict, List, NamedTuple, Tuple

from bag_pkg import mcap_io
from bag_pkg.errors import BagFormatError, BagNotFoundError
from bag_pkg.msg_definitions import message_definition
from bag_pkg.reader import BagReader
from bag_pkg.recovery import recover_bag
from bag_test_data import pose_bytes, write_recording
from mcap.reader import make_reader
from mcap.records import ChunkIndex
from mcap.writer import Writer
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_typestore, Stores

# The expected contents come from what the test wrote (the known payloads) and the chunk
# layout from the mcap library's own reader of the finished file: never from BagReader.
Written = List[Tuple[str, bytes, int]]


class Layout(NamedTuple):
    """The chunk indexes of a finished file, in file order, and its topic per channel id."""

    chunks: List[ChunkIndex]
    topic_of: Dict[int, str]


def _chunk_layout(path: Path) -> Layout:
    """Return the chunk layout of a finished file, by the mcap library."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return Layout(sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset),
                  {cid: ch.topic for cid, ch in summary.channels.items()})


def _chunk_end(chunk: ChunkIndex) -> int:
    return chunk.chunk_start_offset + chunk.chunk_length


def _unfinished_copy(source: Path, dest: Path, cut_at: int) -> None:
    """Make `dest` a bag directory holding the first `cut_at` bytes and no metadata.yaml."""
    dest.mkdir()
    with open(source / f'{source.name}_0.mcap', 'rb') as stream:
        data = stream.read(cut_at)
    (dest / f'{dest.name}_0.mcap').write_bytes(data)


def _kept(written: Written, layout: Layout, cut_at: int) -> Written:
    """Return the written messages that lie in chunks complete before `cut_at`."""
    # A chunk holds, per channel it indexes, the messages of that topic between its start
    # and end times (the writer keeps one open chunk per group of topics, in log-time order).
    spans = [(layout.topic_of[cid], c.message_start_time, c.message_end_time)
             for c in layout.chunks if _chunk_end(c) <= cut_at
             for cid in c.message_index_offsets]
    return [m for m in written
            if any(topic == m[0] and start <= m[2] <= end for topic, start, end in spans)]


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp('rec') / 'full'
    written = write_recording(path, frames=60, image_size=(320, 240),
                              chunk_size_bytes=400_000)
    layout = _chunk_layout(path / 'full_0.mcap')
    assert len(layout.chunks) >= 4
    return path, [(topic, data, log_ns) for topic, data, log_ns, _ in written], layout


def _check_restored(bag: Path, expected: Written) -> None:
    with BagReader(bag) as reader:
        assert not reader.truncated and reader.warnings == []
        got = sorted((m.topic, m.log_time_ns, bytes(m.data)) for m in reader.messages())
    assert got == sorted((topic, log_ns, data) for topic, data, log_ns in expected)
    store = get_typestore(Stores.ROS2_JAZZY)
    with RosbagsReader(bag) as reader:
        by_rosbags = []
        for connection, log_ns, raw in reader.messages():
            store.deserialize_cdr(raw, connection.msgtype)
            by_rosbags.append((connection.topic, log_ns, bytes(raw)))
        assert reader.message_count == len(expected)
    assert sorted(by_rosbags) == got


@pytest.mark.parametrize('where', ['mid_chunk', 'after_chunk_in_index', 'between_chunks',
                                   'no_summary'])
def test_recover_keeps_every_complete_chunk(tmp_path: Path, recording, where: str):
    source, written, layout = recording
    chunks = layout.chunks
    middle = chunks[len(chunks) // 2]
    last = chunks[-1]
    cut_at = {
        'mid_chunk': middle.chunk_start_offset + middle.chunk_length // 3,
        'after_chunk_in_index': _chunk_end(middle) + middle.message_index_length // 2,
        'between_chunks': middle.chunk_start_offset,
        'no_summary': _chunk_end(last) + last.message_index_length,
    }[where]
    bag = tmp_path / 'cut'
    _unfinished_copy(source, bag, cut_at)
    report = recover_bag(bag)
    expected = _kept(written, layout, cut_at)
    complete = sum(1 for c in chunks if _chunk_end(c) <= cut_at)
    # The chunks before the middle one are whole; the middle one too once its index starts.
    assert complete == {'after_chunk_in_index': len(chunks) // 2 + 1,
                        'no_summary': len(chunks)}.get(where, len(chunks) // 2)
    assert report.messages_kept == len(expected) > 0
    if where == 'no_summary':
        assert len(expected) == len(written)
    assert report.chunks_kept == complete
    assert report.chunks_dropped == (1 if where == 'mid_chunk' else 0)
    assert report.metadata_written and (bag / 'metadata.yaml').is_file()
    _check_restored(bag, expected)
    again = recover_bag(bag)
    assert again.already_finished and again.messages_kept == len(expected)


def test_recover_writes_only_metadata_for_a_finished_file(tmp_path: Path, recording):
    source, written, _ = recording
    bag = tmp_path / 'full'
    shutil.copytree(source, bag)
    (bag / 'metadata.yaml').unlink()
    before = (bag / 'full_0.mcap').read_bytes()
    report = recover_bag(bag)
    assert report.already_finished and report.metadata_written
    assert report.messages_kept == len(written) == 60 * 4
    assert (bag / 'full_0.mcap').read_bytes() == before
    _check_restored(bag, written)


def test_recover_of_file_with_only_a_header(tmp_path: Path, recording):
    source, _, layout = recording
    bag = tmp_path / 'early'
    _unfinished_copy(source, bag, layout.chunks[0].chunk_start_offset)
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
    payloads = [pose_bytes(i) for i in range(100)]
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=2000)
        writer.start(profile='ros2', library='another writer')
        schema = writer.register_schema('geometry_msgs/msg/PoseStamped', 'ros2msg',
                                        message_definition('geometry_msgs/msg/PoseStamped')
                                        .encode())
        channel = writer.register_channel('/pose', 'cdr', schema)
        for i, data in enumerate(payloads):
            writer.add_message(channel, 1000 + i, data, 1000 + i)
        writer.finish()
    chunks = _chunk_layout(path).chunks
    cut_at = _chunk_end(chunks[-2]) + chunks[-2].message_index_length
    kept = [(1000 + i, data) for i, data in enumerate(payloads)
            if 1000 + i <= chunks[-2].message_end_time]
    assert 0 < len(kept) < 100
    with open(path, 'r+b') as stream:
        stream.truncate(cut_at + 10)
    with BagReader(path) as reader:
        assert reader.truncated and list(reader.topics) == ['/pose']
        got = [(m.log_time_ns, bytes(m.data)) for m in reader.messages()]
    assert got == kept
    report = recover_bag(bag)
    assert report.messages_kept == len(kept)
    with RosbagsReader(bag) as reader:
        assert reader.message_count == len(kept)
        assert [c.topic for c in reader.connections] == ['/pose']
        assert [(t, bytes(raw)) for _, t, raw in reader.messages()] == kept
