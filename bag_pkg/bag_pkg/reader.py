"""
BagReader: read a rosbag2 bag directory (MCAP or sqlite3 storage) or one .mcap file.

A finished MCAP file is read through its summary: `messages(topics=...)` decompresses only
the chunks whose chunk index lists a wanted channel (`chunks_read` counts them), so reading
the small channels of a recording does not touch its image chunks. What a summary may leave
out, the data section holds, and the reader takes it from there, as the MCAP specification
asks: channels and schemas written only before or inside chunks, counts from the Statistics
record or, without it and without message indexes, from a walk over the chunks. Records with
an opcode the reader does not know and bytes after the known fields of a record are skipped.
Every chunk's CRC is checked: a mismatch is a warning that names the chunk, and its messages
are not returned (`strict=True` makes it an error). A message whose channel the file never
defines is counted and named in a warning, never dropped in silence.

A file without a summary (a killed writer) or cut in the middle is walked record by record up
to the damage, with a warning in `warnings`; `truncated` is then True. A bag split into
several files is read as one recording in log-time order. A sqlite3 (`.db3`) bag, the rosbag2
default before Iron, is read with the `rosbags` library.
"""
from dataclasses import dataclass, field
import heapq
from pathlib import Path
import struct
from typing import Any, BinaryIO, Dict, Iterable, Iterator, List, NamedTuple, Optional, Set

from bag_pkg import mcap_io
from bag_pkg.errors import BagFormatError, BagNotFoundError
from bag_pkg.metadata import METADATA_FILE, read_metadata_file, storage_files, topic_records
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


def _find_storage(path: Path) -> tuple:
    """Return (storage files, metadata mapping or None, storage id) for a bag or a file."""
    if not path.exists():
        raise BagNotFoundError(f'{path} does not exist')
    if path.is_file():
        if path.suffix == '.db3':
            raise BagFormatError(f'{path} is a sqlite3 bag file: pass its bag directory (the '
                                 f'folder with {METADATA_FILE})')
        return [path], None, 'mcap'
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
    files = storage_files(path, info)
    mode = str(info.get('compression_mode') or '').lower()
    if mode in ('file', 'message'):
        # Never read as if plain: 'message' would hand out compressed bytes as CDR.
        raise BagFormatError(
            f'{path}: its {"files" if mode == "file" else "messages"} are compressed '
            f'({info.get("compression_format")!r}, compression_mode {mode}); decompress it '
            'first (ros2 bag decompress)')
    return files, info, info['storage_identifier']


class _McapFile:
    """One MCAP file of a bag: its index, counts and messages."""

    def __init__(self, file_path: Path, strict: bool) -> None:
        self.file_path = file_path
        self.strict = strict
        self.warnings: List[str] = []
        self.truncated = False
        self.chunks_read = 0
        self.bytes_decompressed = 0
        self._unresolved: Dict[int, int] = {}
        self._topics: Optional[Dict[str, TopicInfo]] = None
        try:
            self._stream: BinaryIO = open(file_path, 'rb')
        except OSError as err:
            raise BagFormatError(f'cannot open {file_path}: {err.strerror}') from None
        try:
            self._load_index()
        except BaseException:
            self._stream.close()
            raise

    # -- index -------------------------------------------------------------------------------

    def _load_index(self) -> None:
        what = str(self.file_path)
        mcap_io.check_magic(self._stream, what)
        self._loose: List[tuple] = []
        self._counts: Optional[Dict[int, int]] = None
        footer = mcap_io.read_footer(self._stream)
        summary = None
        if footer is not None:
            try:
                summary = mcap_io.read_summary(self._stream, footer)
            except BagFormatError as err:
                self.warnings.append(f'{what}: {err}; reading linearly instead')
        stats = summary.statistics if summary is not None else None
        if summary is not None and (summary.chunks or (
                stats is not None and stats.message_count == 0)):
            self._schemas = summary.schemas
            self._channels = summary.channels
            self._chunks = summary.chunks
            self._metadata_offsets = [(m.offset, m.length) for m in summary.metadata_indexes
                                      if m.name == 'rosbag2']
            self._other_metadata = [(m.offset, m.length, m.name)
                                    for m in summary.metadata_indexes if m.name != 'rosbag2']
            if stats is not None and (stats.channel_message_counts or not stats.message_count):
                self._counts = dict(stats.channel_message_counts)
            elif all(c.message_index_offsets for c in self._chunks):
                self._counts = self._index_counts()
            if self._definitions_missing():
                # Channels or schemas left out of the summary (rosbag2's noRepeatedChannels,
                # noRepeatedSchemas): the data section and the chunks hold them.
                scan = mcap_io.scan_file(self._stream, what)
                for sid, schema in scan.schemas.items():
                    self._schemas.setdefault(sid, schema)
                for cid, channel in scan.channels.items():
                    self._channels.setdefault(cid, channel)
                self._find_definitions_in_chunks()
            self._check_definitions()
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
        if all(c.message_index_offsets for c in scan.chunks):
            self._counts = {}
            for chunk in scan.chunks:
                for cid, count in chunk.message_counts.items():
                    self._counts[cid] = self._counts.get(cid, 0) + count
            if self._loose:
                self._count_loose()
        self._metadata_offsets = [(offset, length) for offset, length, rec in scan.metadata
                                  if rec.name == 'rosbag2']
        self._other_metadata = [(offset, length, rec.name) for offset, length, rec in scan.metadata
                                if rec.name != 'rosbag2']
        if self._definitions_missing():
            self._find_definitions_in_chunks()
        self._check_definitions()

    def _channel_ids_used(self) -> Set[int]:
        used: Set[int] = set(self._counts or ())
        for chunk in self._chunks:
            used |= chunk.message_index_offsets.keys()
        return used

    def _definitions_missing(self) -> bool:
        if self._channel_ids_used() - self._channels.keys():
            return True
        if any(not c.message_index_offsets for c in self._chunks) and (
                self._counts is None or set(self._counts) - self._channels.keys()):
            return True   # chunks of unknown content: their channels may be anywhere
        return any(ch.schema_id and ch.schema_id not in self._schemas
                   for ch in self._channels.values())

    def _check_definitions(self) -> None:
        what = str(self.file_path)
        for cid in sorted(self._channel_ids_used() - self._channels.keys()):
            count = (self._counts or {}).get(cid)
            self.warnings.append(
                f'{what}: channel {cid} has no Channel record in the file; its '
                f'{count if count is not None else "unknown number of"} messages cannot be '
                'read')
        for cid, channel in sorted(self._channels.items()):
            if channel.schema_id and channel.schema_id not in self._schemas:
                self.warnings.append(f'{what}: {channel.topic} names schema '
                                     f'{channel.schema_id}, which the file does not hold: its '
                                     'type is unknown')

    def _index_counts(self) -> Dict[int, int]:
        """Count messages from the MessageIndex records (each entry is 16 bytes)."""
        counts: Dict[int, int] = {}
        for chunk in self._chunks:
            for cid, offset in chunk.message_index_offsets.items():
                self._stream.seek(offset)
                raw = self._stream.read(15)
                if len(raw) != 15 or raw[0] != mcap_io.OP_MESSAGE_INDEX:
                    self.warnings.append(f'{self.file_path}: message index at byte {offset} '
                                         'is damaged')
                    continue
                counts[cid] = counts.get(cid, 0) + struct.unpack_from('<I', raw, 11)[0] // 16
        return counts

    def _chunk_message_count(self, chunk: mcap_io.ChunkInfo) -> Optional[int]:
        """Return how many messages a chunk holds by its message indexes (None: unknown)."""
        if chunk.message_counts:
            return sum(chunk.message_counts.values())
        if not chunk.message_index_offsets:
            return None
        total = 0
        for offset in chunk.message_index_offsets.values():
            self._stream.seek(offset)
            raw = self._stream.read(15)
            if len(raw) != 15 or raw[0] != mcap_io.OP_MESSAGE_INDEX:
                return None
            total += struct.unpack_from('<I', raw, 11)[0] // 16
        return total

    def _find_definitions_in_chunks(self) -> None:
        """Find schemas and channels that other writers put inside chunks."""
        for chunk in self._chunks:
            if not self._definitions_missing():
                return
            try:
                records = mcap_io.read_chunk_records(self._stream, chunk)
                schemas, channels = mcap_io.chunk_definitions(records)
            except BagFormatError:
                continue   # named when its messages are read
            for sid, schema in schemas.items():
                self._schemas.setdefault(sid, schema)
            for cid, channel in channels.items():
                self._channels.setdefault(cid, channel)

    def _count_loose(self) -> None:
        for offset, _ in self._loose:
            self._stream.seek(offset + 9)
            (cid,) = struct.unpack('<H', self._stream.read(2))
            self._counts[cid] = self._counts.get(cid, 0) + 1

    def _walk_counts(self) -> Dict[int, int]:
        """Count the messages of every chunk by reading it (no Statistics, no indexes)."""
        counts: Dict[int, int] = {}
        for chunk in self._chunks:
            try:
                records = mcap_io.read_chunk_records(self._stream, chunk)
            except BagFormatError:
                continue   # named when its messages are read
            try:
                for cid, *_ in mcap_io.iter_chunk_messages(records):
                    counts[cid] = counts.get(cid, 0) + 1
            except BagFormatError:
                pass
        self._counts = counts
        if self._loose:
            self._count_loose()
        return self._counts

    def counts(self) -> Dict[int, int]:
        """Return messages per channel id."""
        return self._counts if self._counts is not None else self._walk_counts()

    def metadata_records(self, name: str) -> List[Dict[str, str]]:
        """Return the string pairs of every MCAP metadata record of a name, in file order."""
        found = []
        for offset, length, record_name in sorted(self._other_metadata):
            if record_name != name:
                continue
            try:
                found.append(dict(mcap_io.read_metadata_record(self._stream, offset,
                                                               length).metadata))
            except BagFormatError as err:
                self.warnings.append(f'{self.file_path}: metadata record {name}: {err}')
        return found

    def embedded_metadata(self) -> Optional[Dict[str, Any]]:
        """Return the mapping of the last 'rosbag2' MCAP metadata record, if there is one."""
        # rosbag2 writes a placeholder at open and the real record at close: the last counts.
        for offset, length in reversed(self._metadata_offsets):
            try:
                record = mcap_io.read_metadata_record(self._stream, offset, length)
                info = loads_yaml(record.metadata.get('serialized_metadata', ''),
                                  'the rosbag2 metadata record')
            except (BagFormatError, YamlInputError):
                continue
            if isinstance(info, dict):
                return info
        return None

    def topics(self) -> Dict[str, TopicInfo]:
        """Topic name -> TopicInfo, in channel order."""
        if self._topics is None:
            counts = self.counts()
            result: Dict[str, TopicInfo] = {}
            for cid, channel in sorted(self._channels.items()):
                schema = self._schemas.get(channel.schema_id)
                known = result.get(channel.topic)
                result[channel.topic] = TopicInfo(
                    name=channel.topic, msg_type=schema.name if schema else '',
                    message_count=counts.get(cid, 0) + (known.message_count if known else 0),
                    offered_qos_profiles=load_profiles(
                        channel.metadata.get('offered_qos_profiles', '')),
                    type_description_hash=channel.metadata.get('topic_type_hash', ''),
                    serialization_format=channel.message_encoding)
            self._topics = result
        return self._topics

    def wanted(self, topics: Optional[Set[str]]) -> Optional[Set[int]]:
        if topics is None:
            return None
        return {cid for cid, ch in self._channels.items() if ch.topic in topics}

    def select_chunks(self, wanted: Optional[Set[int]], start_ns: Optional[int],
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

    def messages(self, topics: Optional[Set[str]], start_ns: Optional[int],
                 end_ns: Optional[int]) -> Iterator[BagMessage]:
        wanted = self.wanted(topics)
        if wanted is not None and not wanted:
            return
        chunks = sorted(self.select_chunks(wanted, start_ns, end_ns),
                        key=lambda c: (c.message_start_time, c.offset))
        lo = start_ns if start_ns is not None else 0
        hi = end_ns if end_ns is not None else 2**64
        topic_of = {cid: ch.topic for cid, ch in self._channels.items()}
        self._unresolved = {}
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
                yield heapq.heappop(heap)[3]
        for cid, count in sorted(self._unresolved.items()):
            self.warnings.append(f'{self.file_path}: {count} messages on channel {cid}, which '
                                 'has no Channel record, skipped')

    def _chunk_messages(self, chunk: mcap_io.ChunkInfo, wanted: Optional[Set[int]], lo: int,
                        hi: int, topic_of: Dict[int, str]) -> List[tuple]:
        try:
            records = mcap_io.read_chunk_records(self._stream, chunk)
        except BagFormatError as err:
            count = self._chunk_message_count(chunk)
            lost = f'{count} messages' if count is not None else 'its messages'
            message = f'{self.file_path}: chunk at byte {chunk.offset} skipped ({lost}): {err}'
            if self.strict:
                raise BagFormatError(message) from None
            self.truncated = True
            self.warnings.append(message)
            return []
        self.chunks_read += 1
        self.bytes_decompressed += len(records)
        view = memoryview(records)
        items = []
        try:
            for cid, _, log_time, publish_time, begin, end in mcap_io.iter_chunk_messages(
                    records, wanted):
                if not lo <= log_time < hi:
                    continue
                if cid not in topic_of:
                    self._unresolved[cid] = self._unresolved.get(cid, 0) + 1
                    continue
                items.append((log_time, chunk.offset, begin, BagMessage(
                    topic_of[cid], bytes(view[begin:end]), log_time, publish_time)))
        except BagFormatError as err:
            if self.strict:
                raise BagFormatError(f'{self.file_path}: chunk at byte {chunk.offset}: '
                                     f'{err}') from None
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
                if not lo <= log_time < hi:
                    continue
                if cid not in topic_of:
                    self._unresolved[cid] = self._unresolved.get(cid, 0) + 1
                    continue
                items.append((log_time, offset, begin, BagMessage(
                    topic_of[cid], raw[begin:end], log_time, publish_time)))
        return items

    def close(self) -> None:
        self._stream.close()


class _Db3Bag:
    """A sqlite3 bag directory, read with the rosbags library's rosbag2 reader."""

    def __init__(self, bag_dir: Path, info: Dict[str, Any]) -> None:
        self.file_path = bag_dir
        self.warnings: List[str] = []
        self.truncated = False
        self.chunks_read = 0
        self.bytes_decompressed = 0
        self._chunks: List[mcap_io.ChunkInfo] = []
        # Imported here: rosbags.rosbag2 takes 55 ms to import (bag_pkg.reader 55 -> 103 ms,
        # measured with python -X importtime) and only sqlite3 bags need it.
        from rosbags.rosbag2 import Reader as Rosbag2Reader
        from rosbags.rosbag2 import ReaderError as Rosbag2ReaderError
        try:
            self._reader = Rosbag2Reader(bag_dir)
            self._reader.open()
        except (Rosbag2ReaderError, OSError) as err:
            raise BagFormatError(f'{bag_dir}: cannot read the sqlite3 bag: {err}') from None
        listed = {t.name: t for t in topic_records(info)}
        self._topics: Dict[str, TopicInfo] = {}
        for conn in self._reader.connections:
            record = listed.get(conn.topic)
            known = self._topics.get(conn.topic)
            self._topics[conn.topic] = TopicInfo(
                name=conn.topic, msg_type=conn.msgtype,
                message_count=conn.msgcount + (known.message_count if known else 0),
                offered_qos_profiles=record.offered_qos_profiles if record else [],
                type_description_hash=record.type_description_hash if record else '',
                serialization_format=getattr(conn.ext, 'serialization_format', 'cdr'))
        self._definitions = {conn.msgtype: conn.msgdef for conn in self._reader.connections
                             if getattr(conn, 'msgdef', '')}

    def topics(self) -> Dict[str, TopicInfo]:
        return self._topics

    def counts(self) -> Dict[int, int]:
        return {i: t.message_count for i, t in enumerate(self._topics.values())}

    def embedded_metadata(self) -> Optional[Dict[str, Any]]:
        return None

    def metadata_records(self, _name: str) -> List[Dict[str, str]]:
        return []   # SQLite bags have no metadata records

    def message_definition(self, msg_type: str) -> str:
        return self._definitions.get(msg_type, '')

    def select_chunks(self, *_args) -> list:
        return []

    def messages(self, topics: Optional[Set[str]], start_ns: Optional[int],
                 end_ns: Optional[int]) -> Iterator[BagMessage]:
        conns = [c for c in self._reader.connections if topics is None or c.topic in topics]
        if not conns:
            return
        try:
            for conn, t_ns, data in self._reader.messages(connections=conns, start=start_ns,
                                                          stop=end_ns):
                # sqlite3 storage keeps the receive time only: it stands for both times.
                yield BagMessage(conn.topic, bytes(data), t_ns, t_ns)
        except Exception as err:   # rosbags raises sqlite3 and its own errors: name them
            raise BagFormatError(f'{self.file_path}: the sqlite3 bag is damaged: {err}'
                                 ) from None

    def close(self) -> None:
        self._reader.close()


class BagReader:
    """
    Read one bag.

    :param path: the bag directory (with metadata.yaml) or an .mcap file
    :param strict: raise BagFormatError on a damaged chunk (CRC mismatch, undecodable)
        instead of warning and skipping it
    :raises BagNotFoundError: the path does not exist
    :raises BagFormatError: not a bag, not MCAP, empty file, unreadable summary
    """

    def __init__(self, path, strict: bool = False):
        self.path = Path(path)
        files, info, storage = _find_storage(self.path)
        self._files: List[Any] = []
        try:
            if storage == 'sqlite3':
                self._files.append(_Db3Bag(self.path, info))
            else:
                for file_path in files:
                    self._files.append(_McapFile(file_path, strict))
            first = self._files[0]
            self.metadata: Dict[str, Any] = info or first.embedded_metadata() or {}
        except BaseException:
            self.close()
            raise
        self.file_path = files[0]
        self.file_paths = files
        self._own_warnings: List[str] = []
        self._topics: Optional[Dict[str, TopicInfo]] = None

    # -- what single-file callers and tests look at ------------------------------------------

    @property
    def _stream(self) -> BinaryIO:
        return self._files[0]._stream

    @property
    def _channels(self) -> dict:
        return self._files[0]._channels

    @property
    def _chunks(self) -> List[mcap_io.ChunkInfo]:
        return [c for f in self._files for c in f._chunks]

    @property
    def warnings(self) -> List[str]:
        """Return every warning so far (damage found at open and while reading)."""
        return [w for f in self._files for w in f.warnings] + self._own_warnings

    @property
    def truncated(self) -> bool:
        """Return True when some of the bag could not be read (damage, cut file)."""
        return any(f.truncated for f in self._files)

    @property
    def chunks_read(self) -> int:
        """Return the number of chunks decompressed so far."""
        return sum(f.chunks_read for f in self._files)

    @property
    def bytes_decompressed(self) -> int:
        """Return the bytes of chunk records decompressed so far."""
        return sum(f.bytes_decompressed for f in self._files)

    # -- public API --------------------------------------------------------------------------

    @property
    def topics(self) -> Dict[str, TopicInfo]:
        """Topic name -> TopicInfo, in channel order (a split bag: summed over its files)."""
        if self._topics is None:
            merged: Dict[str, TopicInfo] = {}
            for source in self._files:
                for name, info in source.topics().items():
                    known = merged.get(name)
                    if known is None:
                        merged[name] = info
                    else:
                        merged[name] = TopicInfo(
                            name, known.msg_type or info.msg_type,
                            known.message_count + info.message_count,
                            known.offered_qos_profiles or info.offered_qos_profiles,
                            known.type_description_hash or info.type_description_hash,
                            known.serialization_format)
            self._topics = merged
        return self._topics

    def metadata_records(self, name: str) -> List[Dict[str, str]]:
        """
        Return the string pairs of every MCAP metadata record named `name`, file by file.

        Records of other tools than this project's writer (and bags written without any)
        give an empty list; a damaged record is left out with a warning.
        """
        return [record for source in self._files for record in source.metadata_records(name)]

    @property
    def message_count(self) -> int:
        """Return the number of messages in the bag (as indexed or counted)."""
        return sum(sum(f.counts().values()) for f in self._files)

    def message_definition(self, msg_type: str) -> str:
        """Return the ros2msg schema text stored for a type ('' when absent)."""
        for source in self._files:
            if isinstance(source, _Db3Bag):
                text = source.message_definition(msg_type)
                if text:
                    return text
                continue
            for schema in source._schemas.values():
                if schema.name == msg_type:
                    return schema.data.decode(errors='replace')
        return ''

    def chunk_count(self, topics: Optional[Iterable[str]] = None) -> int:
        """Return the number of chunks that `messages(topics)` would decompress."""
        names = self._names(topics)
        return sum(len(f.select_chunks(f.wanted(names), None, None)) for f in self._files
                   if isinstance(f, _McapFile))

    def messages(self, topics: Optional[Iterable[str]] = None, start_ns: Optional[int] = None,
                 end_ns: Optional[int] = None) -> Iterator[BagMessage]:
        """
        Yield messages in log-time order (file order among equal times).

        :param topics: topic names to read; None reads all; unknown names match nothing
        :param start_ns: first log time to include
        :param end_ns: log time to stop before (exclusive)
        """
        names = self._names(topics)
        streams = [f.messages(names, start_ns, end_ns) for f in self._files]
        if len(streams) == 1:
            yield from streams[0]
            return
        # heapq.merge is stable: among equal times, the earlier file's message comes first.
        yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)

    def close(self) -> None:
        """Close the files."""
        for source in getattr(self, '_files', ()):
            source.close()

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @staticmethod
    def _names(topics: Optional[Iterable[str]]) -> Optional[Set[str]]:
        if topics is None:
            return None
        if isinstance(topics, str):
            return {topics}
        return set(topics)
