"""
recover_bag: finish the bag of a writer that was killed (no summary, maybe a cut last chunk).

The file is repaired in place, without copying it: every complete chunk is decompressed and
checked, the file is cut after the last whole record (dropping a cut chunk), the message
indexes of the last chunk are rebuilt if they were cut, and then the ``rosbag2`` metadata
record, DataEnd, the summary (schemas, channels, statistics, chunk and metadata indexes) and
the footer are appended; finally ``metadata.yaml`` is written. A finished file is left alone
(only a missing metadata.yaml is written). If appending fails (disk still full), the file is cut
back to where it was, so recovery can be run again.
"""
from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Dict, List, Optional
import zlib

from bag_pkg import mcap_io
from bag_pkg.errors import BagFormatError, BagNotFoundError, BagWriteError
from bag_pkg.metadata import (build_metadata, dump_metadata, METADATA_FILE, read_metadata_file,
                              TopicRecord, write_metadata_file)
from bag_pkg.qos import load_profiles
from bag_pkg.reader import BagReader
from mcap.records import DataEnd, MessageIndex, Metadata, MetadataIndex, Statistics


@dataclass
class RecoveryReport:
    """What recover_bag did."""

    bag_dir: Path
    file_path: Path
    already_finished: bool = False
    chunks_kept: int = 0
    chunks_dropped: int = 0
    messages_kept: int = 0
    bytes_before: int = 0
    bytes_after: int = 0
    damage: Optional[str] = None
    metadata_written: bool = False
    topics: Dict[str, int] = field(default_factory=dict)

    def lines(self) -> List[str]:
        """Return a short human-readable account, one fact per line."""
        if self.already_finished:
            head = f'{self.file_path}: already finished, nothing to repair'
        else:
            head = (f'{self.file_path}: recovered {self.messages_kept} messages in '
                    f'{self.chunks_kept} chunks; dropped {self.chunks_dropped} incomplete '
                    f'chunk(s); {self.bytes_before} -> {self.bytes_after} bytes')
        out = [head]
        if self.damage:
            out.append(f'damage found: {self.damage}')
        out += [f'  {name}: {count}' for name, count in self.topics.items()]
        if self.metadata_written:
            out.append(f'wrote {self.bag_dir / METADATA_FILE}')
        return out


def _locate(path: Path) -> tuple:
    """Return (bag dir, .mcap file) for a bag directory or its .mcap file."""
    if not path.exists():
        raise BagNotFoundError(f'{path} does not exist')
    if path.is_file():
        return path.parent, path
    meta = path / METADATA_FILE
    if meta.is_file():
        try:
            files = read_metadata_file(meta)['relative_file_paths']
            candidate = path / str(files[0])
            if candidate.is_file():
                return path, candidate
        except BagFormatError:
            pass
    files = sorted(path.glob('*.mcap'))
    preferred = path / f'{path.name}_0.mcap'
    if preferred in files:
        return path, preferred
    if len(files) == 1:
        return path, files[0]
    if not files:
        raise BagFormatError(f'{path} holds no .mcap file to recover')
    raise BagFormatError(f'{path} holds {len(files)} .mcap files; pass the one to recover')


def _topic_records(channels, schemas, counts: Dict[int, int]) -> List[TopicRecord]:
    records = []
    for cid, channel in sorted(channels.items()):
        schema = schemas.get(channel.schema_id)
        records.append(TopicRecord(
            name=channel.topic, msg_type=schema.name if schema else '',
            message_count=counts.get(cid, 0),
            offered_qos_profiles=load_profiles(channel.metadata.get('offered_qos_profiles')),
            type_description_hash=channel.metadata.get('topic_type_hash', ''),
            serialization_format=channel.message_encoding))
    return records


def _finish_metadata_only(report: RecoveryReport) -> RecoveryReport:
    """Write metadata.yaml from the summary of a finished .mcap when it is missing."""
    report.already_finished = True
    with BagReader(report.file_path) as reader:
        report.topics = {name: t.message_count for name, t in reader.topics.items()}
        report.messages_kept = reader.message_count
        report.chunks_kept = len(reader._chunks)
        if not (report.bag_dir / METADATA_FILE).is_file():
            records = [TopicRecord(t.name, t.msg_type, t.message_count, t.offered_qos_profiles,
                                   t.type_description_hash, t.serialization_format)
                       for t in reader.topics.values()]
            starts = [c.message_start_time for c in reader._chunks]
            ends = [c.message_end_time for c in reader._chunks]
            info = build_metadata(report.file_path.name, records, min(starts, default=0),
                                  max(ends, default=0))
            write_metadata_file(report.bag_dir, info)
            report.metadata_written = True
    return report


def recover_bag(path) -> RecoveryReport:
    """
    Finish an unfinished bag in place and write its metadata.yaml.

    :param path: the bag directory (or its .mcap file)
    :raises BagNotFoundError: the path does not exist
    :raises BagFormatError: not an MCAP file, or cut before its header ends
    :raises BagWriteError: the repaired file or metadata.yaml cannot be written
    """
    bag_dir, file_path = _locate(Path(path))
    report = RecoveryReport(bag_dir=bag_dir, file_path=file_path)
    try:
        stream = open(file_path, 'r+b', buffering=0)   # unbuffered: no flush at close
    except OSError as err:
        raise BagWriteError(f'cannot open {file_path} for repair: {err.strerror}') from None
    with stream:
        report.bytes_before = report.bytes_after = os.fstat(stream.fileno()).st_size
        mcap_io.check_magic(stream, str(file_path))
        footer = mcap_io.read_footer(stream)
        if footer is not None and footer.summary_start:
            try:
                if mcap_io.read_summary(stream, footer) is not None:
                    stream.close()
                    return _finish_metadata_only(report)
            except BagFormatError:
                pass   # a damaged summary: rebuild it below
        scan = mcap_io.scan_file(stream, str(file_path))
        if scan.header is None:
            raise BagFormatError(f'{file_path} is cut before its MCAP header ends: '
                                 'nothing to recover')
        report.damage = scan.damage
        keep_end = scan.valid_end
        if scan.data_end_found:
            # A file finished up to DataEnd but missing its summary: rebuild from DataEnd on.
            keep_end -= 9 + 4
        kept, counts, start_ns, end_ns, rebuilt = _check_chunks(stream, scan, report)
        if rebuilt is not None:
            keep_end = rebuilt[0].offset + rebuilt[0].length
        tail = b''
        if rebuilt is not None:
            chunk, entries = rebuilt
            chunk.message_index_offsets = {}
            position = keep_end
            for cid, index in entries.items():
                record = mcap_io.record_bytes(MessageIndex(channel_id=cid, records=index))
                chunk.message_index_offsets[cid] = position
                position += len(record)
                tail += record
            chunk.message_index_length = len(tail)
        topics = _topic_records(scan.channels, scan.schemas, counts)
        report.topics = {t.name: t.message_count for t in topics}
        report.messages_kept = sum(counts.values())
        info = build_metadata(file_path.name, topics, start_ns, end_ns,
                              {'bag_pkg.recovered': 'true'})
        meta_offset = keep_end + len(tail)
        meta_bytes = mcap_io.record_bytes(
            Metadata(name='rosbag2', metadata={'serialized_metadata': dump_metadata(info)}))
        data_end = mcap_io.record_bytes(DataEnd(data_section_crc=0))
        summary_start = meta_offset + len(meta_bytes) + len(data_end)
        stats = Statistics(
            message_count=report.messages_kept, schema_count=len(scan.schemas),
            channel_count=len(scan.channels), attachment_count=0, metadata_count=1,
            chunk_count=len(kept), message_start_time=start_ns, message_end_time=end_ns,
            channel_message_counts={cid: n for cid, n in counts.items() if n})
        summary = mcap_io.summary_section(
            summary_start, list(scan.schemas.values()), list(scan.channels.values()), stats,
            kept, [MetadataIndex(offset=meta_offset, length=len(meta_bytes), name='rosbag2')])
        try:
            stream.truncate(keep_end)
            stream.seek(keep_end)
            view = memoryview(tail + meta_bytes + data_end + summary)
            while view:
                view = view[stream.write(view):]
            os.fsync(stream.fileno())
        except OSError as err:
            try:
                stream.truncate(keep_end)
            except OSError:
                pass
            raise BagWriteError(f'cannot write the repaired {file_path}: '
                                f'{err.strerror or err}') from None
        report.bytes_after = summary_start + len(summary)
    write_metadata_file(bag_dir, info)
    report.metadata_written = True
    return report


def _check_chunks(stream, scan: mcap_io.ScanResult, report: RecoveryReport):
    """
    Decompress and check every chunk; return what to keep.

    Returns (kept chunks, counts per channel, start, end, rebuilt) where rebuilt is
    (last chunk, its fresh message index entries) when the last chunk's indexes were cut.
    """
    kept: List[mcap_io.ChunkInfo] = []
    counts: Dict[int, int] = {}
    start_ns: Optional[int] = None
    end_ns = 0
    rebuilt = None
    for number, chunk in enumerate(scan.chunks):
        try:
            records = mcap_io.read_chunk_records(stream, chunk)
            if chunk.uncompressed_crc and zlib.crc32(records) != chunk.uncompressed_crc:
                raise BagFormatError('chunk CRC mismatch')
            entries: Dict[int, list] = {}
            for cid, _, log_time, _, begin, _ in mcap_io.iter_chunk_messages(records):
                entries.setdefault(cid, []).append((log_time, begin - 31))
            schemas, channels = mcap_io.chunk_definitions(records)   # other writers' habit
            for sid, schema in schemas.items():
                scan.schemas.setdefault(sid, schema)
            for cid, channel in channels.items():
                scan.channels.setdefault(cid, channel)
        except BagFormatError as err:
            report.chunks_dropped += 1
            report.damage = report.damage or f'chunk at byte {chunk.offset}: {err}'
            continue
        complete = ({cid: len(e) for cid, e in entries.items()} == chunk.message_counts)
        if not complete:
            if number == len(scan.chunks) - 1:
                rebuilt = (chunk, entries)
            else:
                chunk.message_index_offsets = {}   # readers will scan this chunk
                chunk.message_index_length = 0
        for cid, index in entries.items():
            counts[cid] = counts.get(cid, 0) + len(index)
            times = [t for t, _ in index]
            start_ns = min(times) if start_ns is None else min(start_ns, min(times))
            end_ns = max(end_ns, max(times))
        kept.append(chunk)
    if scan.damage is not None:
        report.chunks_dropped += int(scan.damaged_opcode == mcap_io.OP_CHUNK)
    report.chunks_kept = len(kept)
    return kept, counts, start_ns or 0, end_ns, rebuilt
