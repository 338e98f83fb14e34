"""
Conformance: bag_pkg reads every valid MCAP layout as the mcap library does; damage is named.

Every combination of the mcap library's Writer options and the hand-built layouts of
`mcap_variants` must give the same messages (topic, type, log and publish time, data) and the
same counts as the library's stream reader, without a warning. Damaged copies of a small file
(a cut at every record boundary, a flipped byte in every record) go through BagReader and
recover_bag: only the project's errors, never a changed message returned as good, every loss
named in a warning, and recover_bag keeps exactly what could be read or leaves the file as it
was.
"""
from collections import Counter
import io
from pathlib import Path
import shutil
import struct
from typing import List, Tuple

from bag_pkg import mcap_io
from bag_pkg.errors import BagError
from bag_pkg.reader import BagReader
from bag_pkg.recovery import recover_bag
from mcap.data_stream import ReadDataStream
from mcap.records import Chunk
from mcap.stream_reader import breakup_chunk
import mcap_variants as mv
import pytest

EXPECTED = mv.expected()
WRITER_VARIANTS = mv.writer_variants()
HANDMADE_VARIANTS = mv.handmade_variants()


def _read(path: Path) -> Tuple[list, dict, BagReader]:
    with BagReader(path) as reader:
        got = [(m.topic, reader.topics[m.topic].msg_type, m.log_time_ns, m.publish_time_ns,
                m.data) for m in reader.messages()]
        counts = {t: i.message_count for t, i in reader.topics.items()}
    return got, counts, reader


def _check_conforms(path: Path, data: bytes) -> BagReader:
    library = sorted(mv.stream_reader_messages(data), key=lambda m: m[2])
    assert library == EXPECTED   # the generator wrote what it meant to
    got, counts, reader = _read(path)
    assert reader.warnings == []
    assert got == library
    assert counts == Counter(m[0] for m in library)
    assert sum(counts.values()) == reader.message_count == len(library)
    return reader


def test_every_writer_option_combination_reads_as_the_mcap_library_reads_it(tmp_path: Path):
    # 832 files of under 3 kB; all of them take about 1.5 s here.
    assert len(WRITER_VARIANTS) == 832
    for options in WRITER_VARIANTS:
        data = mv.write_with_library(options)
        path = tmp_path / f'{options.name}.mcap'
        path.write_bytes(data)
        reader = _check_conforms(path, data)
        if options.metadata:   # the last rosbag2 record is the real one, as in rosbag2
            assert reader.metadata['message_count'] == len(EXPECTED), options.name


@pytest.mark.parametrize('options', HANDMADE_VARIANTS, ids=lambda o: o.name)
def test_private_records_and_padded_chunks_are_skipped(tmp_path: Path, options):
    data = mv.write_handmade(options)
    path = tmp_path / 'handmade.mcap'
    path.write_bytes(data)
    _check_conforms(path, data)


@pytest.mark.parametrize('options', HANDMADE_VARIANTS[:4], ids=lambda o: o.name)
def test_recover_keeps_private_records_and_every_message(tmp_path: Path, options):
    # Without a summary the file looks unfinished: recovery must keep all of it.
    data = mv.write_handmade(options)
    cut = data.index(mcap_io.record_bytes(mv.DataEnd(data_section_crc=0)))
    path = tmp_path / 'bag' / 'bag_0.mcap'
    path.parent.mkdir()
    path.write_bytes(data[:cut])
    report = recover_bag(path.parent)
    assert report.messages_kept == len(EXPECTED) and report.messages_lost == 0
    _check_conforms(path, data)
    if options.private_in_data:
        assert data[cut - 42:cut] in path.read_bytes()   # the private record is still there


# -- damaged copies of a small file ----------------------------------------------------------

SMALL = mv.WriterOptions(chunked=True, compression='zstd', message_index=True,
                         chunk_index=True, statistics=True, summary_offsets=True,
                         repeat_schemas=True, repeat_channels=True, attachments=True,
                         metadata=True)
SMALL_DATA = mv.write_with_library(SMALL)


def _records(data: bytes) -> List[Tuple[int, int, int]]:
    """Return (offset, opcode, end) of every record of a whole file, summary included."""
    out, pos = [], len(mcap_io.MAGIC)
    while pos < len(data) - len(mcap_io.MAGIC):
        opcode, length = struct.unpack_from('<BQ', data, pos)
        out.append((pos, opcode, pos + 9 + length))
        pos += 9 + length
    return out


RECORDS = _records(SMALL_DATA)


def _messages_before(cut: int) -> list:
    """Return the messages of the chunks that end before `cut`, by the mcap library."""
    found = []
    for offset, opcode, end in RECORDS:
        if opcode == mcap_io.OP_CHUNK and end <= cut:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(SMALL_DATA[offset + 9:end])))
            found += [r for r in breakup_chunk(chunk) if type(r).__name__ == 'Message']
    return sorted(((m.log_time, m.data) for m in found))


def _bag_with(tmp_path: Path, data: bytes) -> Path:
    bag = tmp_path / 'bag'
    if bag.exists():
        shutil.rmtree(bag)
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(data)
    return bag


def test_a_cut_at_every_record_boundary(tmp_path: Path):
    assert len(RECORDS) > 20 and sum(op == mcap_io.OP_CHUNK for _, op, _ in RECORDS) >= 4
    every = sorted({(m[2], m[4]) for m in EXPECTED})
    for offset, _, _ in RECORDS[1:]:
        data = SMALL_DATA[:offset]
        bag = _bag_with(tmp_path, data)
        before = _messages_before(offset)
        got, _, reader = _read(bag / 'bag_0.mcap')
        assert sorted((m[2], m[4]) for m in got) == before, offset
        assert reader.warnings and reader.truncated, offset   # the cut is named
        report = recover_bag(bag)
        assert report.messages_kept == len(before) and report.messages_lost == 0, offset
        assert report.lost_unknown_chunks == 0, offset
        got, counts, reader = _read(bag)
        assert reader.warnings == [] and not reader.truncated, offset
        assert sorted((m[2], m[4]) for m in got) == before, offset
        assert sum(counts.values()) == len(before), offset
    assert _messages_before(len(SMALL_DATA)) == every


def test_a_flipped_byte_in_every_record(tmp_path: Path):
    every = {(m[0], m[2], m[3], m[4]) for m in EXPECTED}
    outcomes = Counter()
    for offset, opcode, end in RECORDS:
        for where in (offset + 1, (offset + end) // 2, end - 1):
            data = bytearray(SMALL_DATA)
            data[where] ^= 0x5A
            bag = _bag_with(tmp_path, bytes(data))
            try:
                got, counts, reader = _read(bag / 'bag_0.mcap')
            except BagError:
                outcomes['refused'] += 1
                continue
            assert {(m[0], m[2], m[3], m[4]) for m in got} <= every, where   # nothing changed
            if len(got) < len(EXPECTED):
                assert reader.warnings, where   # never a silent loss
                outcomes['partial, named'] += 1
            else:
                outcomes['whole'] += 1
            mcap_before = (bag / 'bag_0.mcap').read_bytes()
            try:
                report = recover_bag(bag)
            except BagError:
                assert (bag / 'bag_0.mcap').read_bytes() == mcap_before   # left untouched
                outcomes['recover refused'] += 1
                continue
            if report.already_finished:   # only when every chunk checked out
                assert len(got) == len(EXPECTED), where
                assert (bag / 'bag_0.mcap').read_bytes() == mcap_before
                continue
            got_after, _, reader = _read(bag)
            assert reader.warnings == [], where
            assert len(got_after) == report.messages_kept >= len(got), where
            assert {(m[0], m[2], m[3], m[4]) for m in got_after} <= every, where
            if report.lost_unknown_chunks == 0:
                assert report.messages_kept + report.messages_lost == len(EXPECTED), where
            outcomes['recovered'] += 1
    print(dict(outcomes))
    assert outcomes['whole'] and outcomes['partial, named'] and outcomes['recovered']


def test_chunk_index_decoding_matches_the_mcap_library():
    # The summary's chunk indexes are decoded with struct (opening a bag is mostly this).
    checked = 0
    for options in WRITER_VARIANTS[::37]:
        data = mv.write_with_library(options)
        for offset, opcode, end in _records(data):
            if opcode == mcap_io.OP_CHUNK_INDEX:
                body = data[offset + 9:end]
                library = mcap_io.ChunkInfo.from_index(mcap_io.parse_record(opcode, body))
                assert mcap_io._chunk_info_from_index_body(body) == library
                checked += 1
    assert checked > 20
    with pytest.raises(BagError, match='corrupt MCAP record 0x08'):
        mcap_io._chunk_info_from_index_body(body[:-3])
