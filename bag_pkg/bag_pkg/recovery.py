"""
recover_bag: finish the bag of a writer that was killed, or repair a damaged one.

The file is walked record by record; at a damaged record the walk resynchronises at the next
valid one (two records in a row that parse) instead of stopping, so damage in the middle costs
the damaged bytes only. Every chunk is decompressed and its CRC checked; loose messages (an
unchunked file), attachments and records of unknown opcodes are kept as they are.

Two ways to write the result, both of which keep every message a spec-following reader could
read from the input:

- A file whose only damage is a cut last record (the common case: a killed recorder) is
  finished in place, without copying it: the cut record is dropped, the last chunk's message
  indexes are rebuilt, and the ``rosbag2`` metadata record, DataEnd, summary and footer are
  appended. If appending fails (disk still full) the file is put back as it was.
- Any other damage (a gap in the middle, a chunk whose CRC or compression is broken) is
  repaired into a new file beside the input, which is read back in full; only when it holds
  every message the walk found does it replace the input, and the damaged original is kept
  beside it as ``<file>.damaged``.

Damage at the end of the file that is not a cut record (bytes the walk does not understand) is
refused: the input is left untouched. A finished file is left alone (only a missing
metadata.yaml is written). The report counts messages kept and messages lost.
"""
from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from bag_pkg import mcap_io
from bag_pkg.errors import BagFormatError, BagNotFoundError, BagWriteError
from bag_pkg.metadata import (build_metadata, dump_metadata, METADATA_FILE, read_metadata_file,
                              storage_files, TopicRecord, write_metadata_file)
from bag_pkg.qos import load_profiles
from bag_pkg.reader import BagReader
from mcap.records import DataEnd, MessageIndex, Metadata, MetadataIndex, Statistics

DAMAGED_SUFFIX = '.damaged'
_TMP_SUFFIX = '.recovering'


@dataclass
class RecoveryReport:
    """What recover_bag did."""

    bag_dir: Path
    file_path: Path
    already_finished: bool = False
    chunks_kept: int = 0
    chunks_dropped: int = 0
    messages_kept: int = 0
    # Messages lost in dropped chunks, as their message indexes list them; a chunk cut before
    # its indexes were written holds an unknown number (`lost_unknown_chunks`).
    messages_lost: int = 0
    lost_unknown_chunks: int = 0
    bytes_lost: int = 0
    bytes_before: int = 0
    bytes_after: int = 0
    damage: Optional[str] = None
    gaps: List[Tuple[int, int, str]] = field(default_factory=list)
    rewritten: bool = False
    damaged_copy: Optional[Path] = None
    metadata_written: bool = False
    metadata_kept: bool = False     # one file of a split bag: its metadata.yaml left as it is
    topics: Dict[str, int] = field(default_factory=dict)

    def lines(self) -> List[str]:
        """Return a short human-readable account, one fact per line."""
        if self.already_finished:
            head = f'{self.file_path}: already finished, nothing to repair'
        else:
            lost = f'{self.messages_lost} messages lost'
            if self.lost_unknown_chunks:
                lost += (f' (plus those of {self.lost_unknown_chunks} chunk(s) cut before '
                         'their index, not countable)')
            head = (f'{self.file_path}: recovered {self.messages_kept} messages in '
                    f'{self.chunks_kept} chunks; dropped {self.chunks_dropped} damaged or '
                    f'incomplete chunk(s), {lost}; {self.bytes_before} -> {self.bytes_after} '
                    'bytes')
        out = [head]
        if self.damage:
            out.append(f'damage found: {self.damage}')
        for start, end, why in self.gaps:
            out.append(f'skipped bytes {start}..{end}: {why}')
        if self.damaged_copy is not None:
            out.append(f'the damaged original is kept as {self.damaged_copy}')
        out += [f'  {name}: {count}' for name, count in self.topics.items()]
        if self.metadata_written:
            out.append(f'wrote {self.bag_dir / METADATA_FILE}')
        if self.metadata_kept:
            out.append(f'{self.bag_dir / METADATA_FILE} lists several files: left as it is')
        return out


def _locate(path: Path) -> tuple:
    """Return (bag dir, .mcap file) for a bag directory or its .mcap file."""
    if not path.exists():
        raise BagNotFoundError(f'{path} does not exist')
    if path.is_file():
        return path.parent, path
    meta = path / METADATA_FILE
    if meta.is_file():
        info = read_metadata_file(meta)
        if info.get('storage_identifier') != 'mcap':
            raise BagFormatError(f'{path} is a {info.get("storage_identifier")} bag: '
                                 'recover_bag repairs MCAP files only')
        try:
            files = storage_files(path, info)
        except BagFormatError as err:
            if 'missing' not in str(err):
                raise   # a path outside the bag folder: never written to
        else:
            if len(files) > 1:
                raise BagFormatError(f'{path} is split into {len(files)} files; pass the one '
                                     'to recover')
            return path, files[0]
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


@dataclass
class _Plan:
    """What the walk found and what the repaired file keeps."""

    scan: mcap_io.ScanResult
    good_chunks: Dict[int, Dict[int, list]] = field(default_factory=dict)  # offset -> index
    bad_chunks: List[mcap_io.ChunkInfo] = field(default_factory=list)
    loose: Dict[int, Tuple[int, int]] = field(default_factory=dict)   # offset -> (cid, time)
    counts: Dict[int, int] = field(default_factory=dict)
    start_ns: Optional[int] = None
    end_ns: int = 0

    def add_time(self, t_ns: int) -> None:
        self.start_ns = t_ns if self.start_ns is None else min(self.start_ns, t_ns)
        self.end_ns = max(self.end_ns, t_ns)


def _plan(stream, scan: mcap_io.ScanResult, report: RecoveryReport) -> _Plan:
    """Decompress and check every chunk, read every loose message: what can be kept."""
    plan = _Plan(scan)
    for chunk in scan.chunks:
        try:
            records = mcap_io.read_chunk_records(stream, chunk)
            entries: Dict[int, list] = {}
            for cid, _, log_time, _, begin, _ in mcap_io.iter_chunk_messages(records):
                entries.setdefault(cid, []).append((log_time, begin - 31))
            schemas, channels = mcap_io.chunk_definitions(records)   # other writers' habit
        except BagFormatError as err:
            plan.bad_chunks.append(chunk)
            report.damage = report.damage or f'chunk at byte {chunk.offset}: {err}'
            continue
        for sid, schema in schemas.items():
            scan.schemas.setdefault(sid, schema)
        for cid, channel in channels.items():
            scan.channels.setdefault(cid, channel)
        plan.good_chunks[chunk.offset] = entries
        for cid, index in entries.items():
            plan.counts[cid] = plan.counts.get(cid, 0) + len(index)
            for t_ns, _ in index:
                plan.add_time(t_ns)
    for offset, length in scan.loose_messages:
        stream.seek(offset)
        raw = stream.read(length)
        for cid, _, log_time, _, _, _ in mcap_io.iter_chunk_messages(raw):
            plan.loose[offset] = (cid, log_time)
            plan.counts[cid] = plan.counts.get(cid, 0) + 1
            plan.add_time(log_time)
    return plan


def _lost(plan: _Plan, report: RecoveryReport, cut_tail: Optional[int], size: int) -> None:
    """Count what the repair cannot keep: dropped chunks, skipped gaps, a cut last record."""
    for chunk in plan.bad_chunks:
        if chunk.message_counts:
            report.messages_lost += sum(chunk.message_counts.values())
        else:
            report.lost_unknown_chunks += 1
        report.bytes_lost += chunk.length
    for start, end, _ in plan.scan.gaps:
        report.bytes_lost += end - start
        if start in plan.scan.gap_messages:   # a damaged chunk whose indexes survived
            report.messages_lost += plan.scan.gap_messages[start]
            report.chunks_dropped += 1
        else:
            report.lost_unknown_chunks += 1   # what the damaged bytes held cannot be told
    if cut_tail is not None:
        report.bytes_lost += size - cut_tail
        if plan.scan.damaged_opcode in (mcap_io.OP_CHUNK, mcap_io.OP_MESSAGE):
            report.lost_unknown_chunks += 1
    report.chunks_dropped += len(plan.bad_chunks) + int(
        cut_tail is not None and plan.scan.damaged_opcode == mcap_io.OP_CHUNK)


def _summary_parts(plan: _Plan, file_name: str, chunks: List[mcap_io.ChunkInfo],
                   meta_indexes: List[MetadataIndex], meta_offset: int,
                   attachments: int) -> tuple:
    """Return (metadata mapping, rosbag2 record bytes, DataEnd bytes, Statistics)."""
    scan = plan.scan
    topics = _topic_records(scan.channels, scan.schemas, plan.counts)
    info = build_metadata(file_name, topics, plan.start_ns or 0, plan.end_ns,
                          {'bag_pkg.recovered': 'true'})
    meta_bytes = mcap_io.record_bytes(
        Metadata(name='rosbag2', metadata={'serialized_metadata': dump_metadata(info)}))
    meta_indexes.append(MetadataIndex(offset=meta_offset, length=len(meta_bytes),
                                      name='rosbag2'))
    stats = Statistics(
        message_count=sum(plan.counts.values()), schema_count=len(scan.schemas),
        channel_count=len(scan.channels), attachment_count=attachments,
        metadata_count=len(meta_indexes), chunk_count=len(chunks),
        message_start_time=plan.start_ns or 0, message_end_time=plan.end_ns,
        channel_message_counts={cid: n for cid, n in plan.counts.items() if n})
    return info, meta_bytes, mcap_io.record_bytes(DataEnd(data_section_crc=0)), stats


def _index_bytes(chunk: mcap_io.ChunkInfo, entries: Dict[int, list], position: int) -> bytes:
    """Return fresh MessageIndex records for a chunk written at `position` onwards."""
    out = b''
    chunk.message_index_offsets = {}
    for cid, index in sorted(entries.items()):
        record = mcap_io.record_bytes(MessageIndex(channel_id=cid, records=index))
        chunk.message_index_offsets[cid] = position + len(out)
        out += record
    chunk.message_index_length = len(out)
    return out


def recover_bag(path) -> RecoveryReport:
    """
    Finish an unfinished or damaged bag and write its metadata.yaml.

    :param path: the bag directory (or its .mcap file)
    :raises BagNotFoundError: the path does not exist
    :raises BagFormatError: not an MCAP file, cut before its header ends, or damage the
        repair does not understand (the input is then left untouched)
    :raises BagWriteError: the repaired file or metadata.yaml cannot be written
    """
    bag_dir, file_path = _locate(Path(path))
    report = RecoveryReport(bag_dir=bag_dir, file_path=file_path)
    try:
        stream = open(file_path, 'r+b', buffering=0)   # unbuffered: no flush at close
    except OSError as err:
        raise BagWriteError(f'cannot open {file_path} for repair: {err.strerror}') from None
    with stream:
        size = report.bytes_before = report.bytes_after = os.fstat(stream.fileno()).st_size
        mcap_io.check_magic(stream, str(file_path))
        footer = mcap_io.read_footer(stream)
        if footer is not None and footer.summary_start:
            try:
                summary = mcap_io.read_summary(stream, footer)
            except BagFormatError:
                summary = None   # a damaged summary: rebuild it below
            if summary is not None and _chunks_intact(stream, summary):
                stream.close()
                return _finish_metadata_only(report)
        scan = mcap_io.scan_file(stream, str(file_path), resync=True)
        if scan.header is None:
            raise BagFormatError(f'{file_path} is cut before its MCAP header ends: '
                                 'nothing to recover')
        report.gaps = list(scan.gaps)
        cut_tail = None
        if scan.damage is not None and not scan.data_end_found and not scan.footer_found:
            last_gap_end = scan.gaps[-1][1] if scan.gaps else 0
            if scan.valid_end >= last_gap_end and scan.valid_end < size:
                stream.seek(scan.valid_end)
                zero_tail = not stream.read(size - scan.valid_end).strip(b'\0')
                if zero_tail:   # space the file system had allocated but nothing wrote
                    scan.damage = f'zero bytes from byte {scan.valid_end} to the end'
                elif 'cut' not in scan.damage and 'malformed chunk' not in scan.damage:
                    raise BagFormatError(
                        f'{file_path}: {scan.damage}, and nothing valid follows it: not '
                        'repaired, the file is left as it was')
                cut_tail = scan.valid_end
        report.damage = scan.damage if (cut_tail is not None or scan.gaps) else None
        plan = _plan(stream, scan, report)
        _lost(plan, report, cut_tail, size)
        report.messages_kept = sum(plan.counts.values())
        report.chunks_kept = len(plan.good_chunks)
        topics = _topic_records(scan.channels, scan.schemas, plan.counts)
        report.topics = {t.name: t.message_count for t in topics}
        if not scan.gaps and not plan.bad_chunks:
            info = _finish_in_place(stream, plan, report, file_path, size)
        else:
            info = _rewrite(stream, plan, report, file_path)
    if _part_of_split_bag(bag_dir, file_path):
        # metadata.yaml describes every file of the bag: one file's mapping must not replace it.
        report.metadata_kept = True
        return report
    write_metadata_file(bag_dir, info)
    report.metadata_written = True
    return report


def _chunks_intact(stream, summary: mcap_io.SummaryData) -> bool:
    """Return True when every chunk the summary lists decompresses and matches its CRC."""
    for chunk in summary.chunks:
        try:
            mcap_io.read_chunk_records(stream, chunk)
        except BagFormatError:
            return False   # a finished file with a damaged chunk: repaired like any other
    return True


def _part_of_split_bag(bag_dir: Path, file_path: Path) -> bool:
    """Return True when bag_dir's metadata.yaml lists several files, file_path among them."""
    meta = bag_dir / METADATA_FILE
    if not meta.is_file():
        return False
    try:
        names = [str(n) for n in read_metadata_file(meta)['relative_file_paths']]
    except BagFormatError:
        return False
    return len(names) > 1 and file_path.name in names


def _finish_in_place(stream, plan: _Plan, report: RecoveryReport, file_path: Path,
                     size: int) -> dict:
    """Append index, summary and footer after the last whole record; undo on failure."""
    scan = plan.scan
    keep_end = scan.valid_end
    if scan.data_end_found:
        keep_end -= 9 + 4   # finished up to DataEnd but missing its summary: rebuild after it
    chunks = [c for c in scan.chunks if c.offset in plan.good_chunks]
    tail = b''
    last = max(chunks, key=lambda c: c.offset) if chunks else None
    for chunk in chunks:
        entries = plan.good_chunks[chunk.offset]
        if {cid: len(e) for cid, e in entries.items()} == chunk.message_counts:
            continue
        after = [r for r in scan.records
                 if r[0] > chunk.offset and r[1] != mcap_io.OP_MESSAGE_INDEX]
        if chunk is last and not after:
            # The writer was killed while writing the last chunk's message indexes.
            keep_end = chunk.offset + chunk.length
            tail = _index_bytes(chunk, entries, keep_end)
        else:
            chunk.message_index_offsets = {}   # readers will walk this chunk
            chunk.message_index_length = 0
    meta_indexes = [MetadataIndex(offset=o, length=n, name=r.name)
                    for o, n, r in scan.metadata if o + n <= keep_end]
    meta_offset = keep_end + len(tail)
    attachments = sum(1 for o, op, _ in scan.records
                      if op == mcap_io.OP_ATTACHMENT and o < keep_end)
    info, meta_bytes, data_end, stats = _summary_parts(
        plan, file_path.name, chunks, meta_indexes, meta_offset, attachments)
    summary_start = meta_offset + len(meta_bytes) + len(data_end)
    summary = mcap_io.summary_section(summary_start, list(scan.schemas.values()),
                                      list(scan.channels.values()), stats, chunks,
                                      meta_indexes)
    stream.seek(keep_end)
    dropped = stream.read(size - keep_end)   # kept in memory to put back on failure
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
            stream.seek(keep_end)
            stream.write(dropped)
        except OSError:
            pass
        raise BagWriteError(f'cannot write the repaired {file_path}: '
                            f'{err.strerror or err}') from None
    report.bytes_after = summary_start + len(summary)
    return info


def _rewrite(stream, plan: _Plan, report: RecoveryReport, file_path: Path) -> dict:
    """Write the repaired file beside the input; replace the input once it reads back whole."""
    scan = plan.scan
    tmp = file_path.with_name(file_path.name + _TMP_SUFFIX)
    chunks: List[mcap_io.ChunkInfo] = []
    meta_indexes: List[MetadataIndex] = []
    attachments = 0
    try:
        with open(tmp, 'wb') as out:
            out.write(mcap_io.MAGIC)
            for offset, opcode, end in scan.records:
                if opcode == mcap_io.OP_MESSAGE_INDEX:
                    continue   # rebuilt after each kept chunk
                if opcode == mcap_io.OP_CHUNK and offset not in plan.good_chunks:
                    continue
                if opcode == mcap_io.OP_MESSAGE and offset not in plan.loose:
                    continue
                position = out.tell()
                stream.seek(offset)
                out.write(stream.read(end - offset))
                if opcode == mcap_io.OP_CHUNK:
                    old = next(c for c in scan.chunks if c.offset == offset)
                    chunk = mcap_io.ChunkInfo(
                        position, old.length, old.message_start_time, old.message_end_time,
                        old.compression, old.compressed_size, old.uncompressed_size,
                        old.uncompressed_crc, position + (old.data_offset - old.offset))
                    out.write(_index_bytes(chunk, plan.good_chunks[offset], out.tell()))
                    chunks.append(chunk)
                elif opcode == mcap_io.OP_METADATA:
                    record = next(r for o, _, r in scan.metadata if o == offset)
                    meta_indexes.append(MetadataIndex(offset=position, length=end - offset,
                                                      name=record.name))
                elif opcode == mcap_io.OP_ATTACHMENT:
                    attachments += 1
            # Channels and schemas found only inside chunks stay there; the summary repeats
            # every one, so that a reader finds them without walking.
            meta_offset = out.tell()
            info, meta_bytes, data_end, stats = _summary_parts(
                plan, file_path.name, chunks, meta_indexes, meta_offset, attachments)
            out.write(meta_bytes + data_end)
            summary_start = out.tell()
            out.write(mcap_io.summary_section(
                summary_start, list(scan.schemas.values()), list(scan.channels.values()),
                stats, chunks, meta_indexes))
            out.flush()
            os.fsync(out.fileno())
            report.bytes_after = out.tell()
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise BagWriteError(f'cannot write the repaired copy {tmp}: '
                            f'{err.strerror or err}') from None
    try:
        with BagReader(tmp, strict=True) as check:
            read_back = sum(1 for _ in check.messages())
            problems = check.warnings
    except BagFormatError as err:
        read_back, problems = -1, [str(err)]
    if read_back != report.messages_kept or problems:
        tmp.unlink(missing_ok=True)
        raise BagFormatError(f'{file_path}: the repaired copy read back {read_back} of '
                             f'{report.messages_kept} messages ({"; ".join(problems)}): not '
                             'repaired, the file is left as it was')
    damaged = file_path.with_name(file_path.name + DAMAGED_SUFFIX)
    try:
        if not damaged.exists():
            os.link(file_path, damaged)
        os.replace(tmp, file_path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise BagWriteError(f'cannot replace {file_path} with its repaired copy: '
                            f'{err.strerror or err}') from None
    report.rewritten = True
    report.damaged_copy = damaged
    return info
