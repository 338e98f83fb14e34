"""
BagReader: read a rosbag2 bag directory with MCAP storage (or one .mcap file) without rosbag2.

A finished file is read through its summary: `messages(topics=...)` decompresses only the
chunks whose chunk index lists a wanted channel (`chunks_read` counts them), so reading the
small channels of a recording does not touch its image chunks. A file without a summary (a
killed writer) or cut in the middle is walked record by record up to the damage, with a
warning in `warnings`; `truncated` is then True.
"""
from dataclasses import dataclass, field
import heapq
from pathlib import Path
import struct
from typing import Any, BinaryIO, Dict, Iterable, Iterator, List, NamedTuple, Optional, Set

from bag_pkg import mcap_io
from bag_pkg.errors import BagFormatError, BagNotFoundError
from bag_pkg.metadata import METADATA_FILE, read_metadata_file
from bag_pkg.qos import load_profiles, QosDict
from common_pkg.errors import YamlInputError
from common_pkg.yaml_io import loads_yaml


class BagMessage(NamedTuple):
    """One serialized message: CDR bytes and its two times."""

    topic: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    msg_type: str
    message_count: int
    offered_qos_profiles: List[QosDict] = field(default_factory=list)
    type_description_hash: str = ''
    serialization_format: str = 'cdr'


def _find_storage_file(path: Path) -> tuple:
    """Return (mcap file, metadata mapping or None) for a bag directory or a file."""
    if not path.exists():
        raise BagNotFoundError(f'{path} does not exist')
    if path.is_file():
        return path, None
    if not path.is_dir():
        raise BagFormatError(f'{path} is neither a bag directory nor an .mcap file')
    meta_path = path / METADATA_FILE
    if not meta_path.is_file():
        if any(path.glob('*.mcap')):
            raise BagFormatError(
                f'{path} has an .mcap file but no {METADATA_FILE} (recording not finished?'
                f' run: recover_bag {path})')
        raise BagFormatError(f'{path} is not a rosbag2 bag: no {METADATA_FILE} and no .mcap')
    info = read_metadata_file(meta_path)
    files = info['relative_file_paths']
    if len(files) != 1:
        raise BagFormatError(
            f'{path} is split into {len(files)} files; only single-file bags are supported')
    storage = path / str(files[0])
    if not storage.is_file():
        raise BagFormatError(f'{path}: {METADATA_FILE} names {files[0]}, which is missing')
    return storage, info


class BagReader:
    """
    Read one bag.

    :param path: the bag directory (with metadata.yaml) or an .mcap file
    :raises BagNotFoundError: the path does not exist
    :raises BagFormatError: not a bag, not MCAP, empty file, unreadable summary
    """

    def __init__(self, path):
        self.path = Path(path)
        self.file_path, info = _find_storage_file(self.path)
        self.warnings: List[str] = []
        self.truncated = False
        self.chunks_read = 0
        self.bytes_decompressed = 0
        try:
            self._stream: BinaryIO = open(self.file_path, 'rb')
        except OSError as err:
            raise BagFormatError(f'cannot open {self.file_path}: {err.strerror}') from None
        try:
            self._load_index()
            self.metadata: Dict[str, Any] = info or self._embedded_metadata() or {}
        except BaseException:
            self._stream.close()
            raise

    # -- index -------------------------------------------------------------------------------

    def _load_index(self) -> None:
        what = str(self.file_path)
        mcap_io.check_magic(self._stream, what)
        self._loose: List[tuple] = []
        footer = mcap_io.read_footer(self._stream)
        summary = None
        if footer is not None:
            try:
                summary = mcap_io.read_summary(self._stream, footer)
            except BagFormatError as err:
                self.warnings.append(f'{what}: {err}; reading linearly instead')
        if summary is not None and summary.statistics is not None and (
                summary.chunks or summary.statistics.message_count == 0):
            self._schemas = summary.schemas
            self._channels = summary.channels
            self._chunks = summary.chunks
            self._counts = dict(summary.statistics.channel_message_counts)
            self._metadata_offsets = [(m.offset, m.length) for m in summary.metadata_indexes
                                      if m.name == 'rosbag2']
            return
        scan = mcap_io.scan_file(self._stream, what)
        if scan.header is None:
            raise BagFormatError(f'{what} is cut before its MCAP header ends')
        if scan.header.profile != 'ros2':
            self.warnings.append(f'{what}: MCAP profile is {scan.header.profile!r}, not ros2')
        if scan.damage is not None:
            self.truncated = True
            self.warnings.append(
                f'{what}: {scan.damage}; read linearly, up to byte {scan.valid_end}')
        elif not scan.footer_found and not footer:
            self.truncated = True
            self.warnings.append(f'{what}: no footer; read linearly')
        self._schemas = scan.schemas
        self._channels = scan.channels
        self._chunks = scan.chunks
        self._loose = scan.loose_messages
        self._counts = {}
        for chunk in scan.chunks:
            for cid, count in chunk.message_counts.items():
                self._counts[cid] = self._counts.get(cid, 0) + count
        self._metadata_offsets = [(offset, length) for offset, length, rec in scan.metadata
                                  if rec.name == 'rosbag2']
        self._find_definitions_in_chunks()
        if self._loose:
            self._count_loose()

    def _find_definitions_in_chunks(self) -> None:
        """Without a summary, find schemas and channels that other writers put in chunks."""
        needed = set()
        for chunk in self._chunks:
            needed |= chunk.message_index_offsets.keys()
        unindexed = any(not c.message_index_offsets for c in self._chunks)
        for chunk in self._chunks:
            if not unindexed and needed <= self._channels.keys():
                return
            try:
                records = mcap_io.read_chunk_records(self._stream, chunk)
                schemas, channels = mcap_io.chunk_definitions(records)
            except BagFormatError:
                continue
            for sid, schema in schemas.items():
                self._schemas.setdefault(sid, schema)
            for cid, channel in channels.items():
                self._channels.setdefault(cid, channel)

    def _count_loose(self) -> None:
        for offset, _ in self._loose:
            self._stream.seek(offset + 9)
            (cid,) = struct.unpack('<H', self._stream.read(2))
            self._counts[cid] = self._counts.get(cid, 0) + 1

    def _embedded_metadata(self) -> Optional[Dict[str, Any]]:
        """Return the mapping of the 'rosbag2' MCAP metadata record, if there is one."""
        for offset, length in self._metadata_offsets:
            try:
                record = mcap_io.read_metadata_record(self._stream, offset, length)
                info = loads_yaml(record.metadata.get('serialized_metadata', ''),
                                  'the rosbag2 metadata record')
            except (BagFormatError, YamlInputError):
                continue
            if isinstance(info, dict):
                return info
        return None

    # -- public API --------------------------------------------------------------------------

    @property
    def topics(self) -> Dict[str, TopicInfo]:
        """Topic name -> TopicInfo, in channel order."""
        result = {}
        for cid, channel in sorted(self._channels.items()):
            schema = self._schemas.get(channel.schema_id)
            result[channel.topic] = TopicInfo(
                name=channel.topic, msg_type=schema.name if schema else '',
                message_count=self._counts.get(cid, 0),
                offered_qos_profiles=load_profiles(
                    channel.metadata.get('offered_qos_profiles', '')),
                type_description_hash=channel.metadata.get('topic_type_hash', ''),
                serialization_format=channel.message_encoding)
        return result

    @property
    def message_count(self) -> int:
        """Return the number of messages in the bag (as indexed)."""
        return sum(self._counts.values())

    def message_definition(self, msg_type: str) -> str:
        """Return the ros2msg schema text stored for a type ('' when absent)."""
        for schema in self._schemas.values():
            if schema.name == msg_type:
                return schema.data.decode(errors='replace')
        return ''

    def chunk_count(self, topics: Optional[Iterable[str]] = None) -> int:
        """Return the number of chunks that `messages(topics)` would decompress."""
        return len(self._select_chunks(self._wanted(topics), None, None))

    def messages(self, topics: Optional[Iterable[str]] = None, start_ns: Optional[int] = None,
                 end_ns: Optional[int] = None) -> Iterator[BagMessage]:
        """
        Yield messages in log-time order (file order among equal times).

        :param topics: topic names to read; None reads all; unknown names match nothing
        :param start_ns: first log time to include
        :param end_ns: log time to stop before (exclusive)
        """
        wanted = self._wanted(topics)
        if wanted is not None and not wanted:
            return
        chunks = sorted(self._select_chunks(wanted, start_ns, end_ns),
                        key=lambda c: (c.message_start_time, c.offset))
        lo = start_ns if start_ns is not None else 0
        hi = end_ns if end_ns is not None else 2**64
        topic_of = {cid: ch.topic for cid, ch in self._channels.items()}
        heap: List[tuple] = []
        if self._loose:
            for item in self._loose_messages(wanted, lo, hi, topic_of):
                heapq.heappush(heap, item)
        next_chunk = 0
        while heap or next_chunk < len(chunks):
            # Load every chunk that may hold a message earlier than the heap's smallest.
            while next_chunk < len(chunks) and (
                    not heap or chunks[next_chunk].message_start_time <= heap[0][0]):
                for item in self._chunk_messages(chunks[next_chunk], wanted, lo, hi, topic_of):
                    heapq.heappush(heap, item)
                next_chunk += 1
            if heap:
                log_time, _, _, message = heapq.heappop(heap)
                yield message

    def close(self) -> None:
        """Close the file."""
        self._stream.close()

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- internals ---------------------------------------------------------------------------

    def _wanted(self, topics: Optional[Iterable[str]]) -> Optional[Set[int]]:
        if topics is None:
            return None
        if isinstance(topics, str):
            topics = [topics]
        names = set(topics)
        return {cid for cid, ch in self._channels.items() if ch.topic in names}

    def _select_chunks(self, wanted: Optional[Set[int]], start_ns: Optional[int],
                       end_ns: Optional[int]) -> List[mcap_io.ChunkInfo]:
        selected = []
        for chunk in self._chunks:
            if start_ns is not None and chunk.message_end_time < start_ns:
                continue
            if end_ns is not None and chunk.message_start_time >= end_ns:
                continue
            # Without message indexes, the chunk's channels are unknown: it has to be read.
            if wanted is not None and chunk.message_index_offsets and not (
                    wanted & chunk.message_index_offsets.keys()):
                continue
            selected.append(chunk)
        return selected

    def _chunk_messages(self, chunk: mcap_io.ChunkInfo, wanted: Optional[Set[int]], lo: int,
                        hi: int, topic_of: Dict[int, str]) -> List[tuple]:
        try:
            records = mcap_io.read_chunk_records(self._stream, chunk)
        except BagFormatError as err:
            self.truncated = True
            self.warnings.append(f'{self.file_path}: chunk at byte {chunk.offset} skipped: {err}')
            return []
        self.chunks_read += 1
        self.bytes_decompressed += len(records)
        view = memoryview(records)
        items = []
        try:
            for cid, _, log_time, publish_time, begin, end in mcap_io.iter_chunk_messages(
                    records, wanted):
                if lo <= log_time < hi and cid in topic_of:
                    items.append((log_time, chunk.offset, begin, BagMessage(
                        topic_of[cid], bytes(view[begin:end]), log_time, publish_time)))
        except BagFormatError as err:
            self.truncated = True
            self.warnings.append(f'{self.file_path}: chunk at byte {chunk.offset}: {err}')
        return items

    def _loose_messages(self, wanted: Optional[Set[int]], lo: int, hi: int,
                        topic_of: Dict[int, str]) -> List[tuple]:
        items = []
        for offset, length in self._loose:
            self._stream.seek(offset)
            raw = self._stream.read(length)
            for cid, _, log_time, publish_time, begin, end in mcap_io.iter_chunk_messages(
                    raw, wanted):
                if lo <= log_time < hi and cid in topic_of:
                    items.append((log_time, offset, begin, BagMessage(
                        topic_of[cid], raw[begin:end], log_time, publish_time)))
        return items
