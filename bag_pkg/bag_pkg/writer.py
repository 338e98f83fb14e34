"""
BagWriter: write a rosbag2 bag directory (MCAP storage) without rosbag2.

Layout: ``NAME/NAME_0.mcap`` (profile ``ros2``, one ``ros2msg`` schema per type, ``cdr``
channels with ``offered_qos_profiles`` and ``topic_type_hash`` metadata, zstd chunks, the
``rosbag2`` metadata record, a full summary) and ``NAME/metadata.yaml`` (version 9).
`BagWriter.add_metadata` adds MCAP metadata records of other names (string pairs) to the data
section as they come: rosbag2 reads only its own ``rosbag2`` record, so other tools ignore
them, and a recovered bag keeps them.

Chunks come in two lanes: messages of bulky channels (images: types in `BULK_TYPES`, or any
channel once a message exceeds `large_message_bytes`) go to chunks of their own, so that a
reader of the small channels (poses, joint states, camera info) never decompresses an image.
A lane's chunk is closed when it exceeds `chunk_size_bytes` or is `chunk_interval_s` old, and
written straight to the file (unbuffered), so a killed writer loses at most the open chunks:
see `bag_pkg.recovery`. Not thread-safe beyond a lock around each call.
"""
from dataclasses import dataclass, field
import errno
import os
from pathlib import Path
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple
import zlib

from bag_pkg import mcap_io
from bag_pkg.errors import BagExistsError, BagWriteError, MessageDefinitionError
from bag_pkg.metadata import build_metadata, dump_metadata, TopicRecord, write_metadata_file
from bag_pkg.msg_definitions import message_definition
from bag_pkg.msg_definitions import type_hash as lookup_type_hash
from bag_pkg.qos import dump_profiles, normalize_profiles, QosDict
from mcap.records import (Channel, DataEnd, Header, MessageIndex, Metadata, MetadataIndex, Schema,
                          Statistics)
import zstandard

LIBRARY = 'bag_pkg 0.1.0 (rosbag2-compatible MCAP writer, python)'
BULK_TYPES = frozenset({'sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage',
                        'sensor_msgs/msg/PointCloud2'})
_COMPRESSIONS = {'zstd': 'zstd', 'none': '', '': ''}


def bag_file_name(bag_dir: Path) -> str:
    """Return the storage file name rosbag2 uses in a bag directory: NAME_0.mcap."""
    return f'{Path(bag_dir).name}_0.mcap'


def _first_non_directory(folder: Path) -> Optional[Path]:
    """
    Return the first existing path on the way to folder that is not a directory, or None.

    A bag below a regular file cannot be created; mkdir reports that as 'File exists', which
    reads as if the bag itself existed.
    """
    for part in reversed([folder, *folder.parents]):
        if os.path.lexists(part) and not part.is_dir():
            return part
    return None


@dataclass
class TopicStats:
    """What was written (committed to the file) for one topic."""

    messages: int = 0
    bytes: int = 0  # noqa: A003 - a field of a stats record, never used as the builtin


@dataclass
class _Topic:
    record: TopicRecord
    channel_id: int
    bulky: bool
    stats: TopicStats = field(default_factory=TopicStats)


@dataclass
class _Lane:
    """An open chunk: message records not yet written, and their per-channel index."""

    pieces: List[bytes] = field(default_factory=list)
    size: int = 0
    start_ns: int = 0
    end_ns: int = 0
    opened_at: float = 0.0
    index: Dict[int, List[Tuple[int, int]]] = field(default_factory=dict)
    sizes: Dict[int, int] = field(default_factory=dict)

    def empty(self) -> bool:
        return not self.index


class BagWriter:
    """
    Write one rosbag2 bag directory with MCAP storage.

    :param path: the bag directory to create; it must not exist
    :param compression: 'zstd' or 'none'
    :param compression_level: zstd level (1 is fast and still shrinks rendered images well)
    :param chunk_size_bytes: close a chunk when its uncompressed records exceed this
    :param chunk_interval_s: close a chunk when it is this old (bounds the loss on a kill)
    :param large_message_bytes: a channel with a message bigger than this becomes bulky
    :param custom_data: string pairs for metadata.yaml's custom_data
    :param enable_crcs: write chunk CRCs
    :param fsync: fsync after each chunk (survives power loss; slower)
    :param clock: monotonic clock for chunk ages (tests pass a fake)
    """

    def __init__(self, path, compression: str = 'zstd', compression_level: int = 1,
                 chunk_size_bytes: int = 4 * 2**20, chunk_interval_s: float = 0.5,
                 large_message_bytes: int = 64 * 2**10,
                 custom_data: Optional[Dict[str, str]] = None, enable_crcs: bool = True,
                 fsync: bool = False, clock: Callable[[], float] = time.monotonic):
        if compression not in _COMPRESSIONS:
            raise BagWriteError(f'compression {compression!r} is not one of zstd, none')
        if chunk_size_bytes < 1 or chunk_interval_s <= 0 or large_message_bytes < 1:
            raise BagWriteError('chunk_size_bytes, chunk_interval_s and large_message_bytes '
                                'must be positive')
        self.path = Path(path)
        self.file_name = bag_file_name(self.path)
        self.file_path = self.path / self.file_name
        self._compression = _COMPRESSIONS[compression]
        self._compressor = (zstandard.ZstdCompressor(level=compression_level)
                            if self._compression == 'zstd' else None)
        self._chunk_size = int(chunk_size_bytes)
        self._chunk_interval_s = float(chunk_interval_s)
        self._large_bytes = int(large_message_bytes)
        self._custom_data = dict(custom_data or {})
        self._crcs = enable_crcs
        self._fsync = fsync
        self._clock = clock
        self._lock = threading.Lock()
        self._topics: Dict[str, _Topic] = {}
        self._schemas: Dict[str, Schema] = {}
        self._channels: List[Channel] = []
        self._chunks: List[mcap_io.ChunkInfo] = []
        self._metadata_indexes: List[MetadataIndex] = []   # add_metadata's records
        self._lanes = {'small': _Lane(), 'bulk': _Lane()}
        self._start_ns: Optional[int] = None
        self._end_ns = 0
        self._error: Optional[BagWriteError] = None      # stops further writes
        self._failure: Optional[BagWriteError] = None    # the first failure, kept for callers
        self._closed = False
        self.chunks_written = 0

        if os.path.lexists(self.path):
            raise BagExistsError(f'bag {self.path} exists already (bags are never overwritten)')
        blocker = _first_non_directory(self.path.parent)
        if blocker is not None:
            raise BagWriteError(f'cannot create bag {self.path}: {blocker} is not a directory')
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.mkdir()
            self._fd = os.open(self.file_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            raise BagExistsError(f'bag {self.path} exists already') from None
        except OSError as err:
            raise BagWriteError(f'cannot create bag {self.path}: {err.strerror or err}') from None
        self._offset = 0        # bytes written so far; also the end of the last whole record
        self._write(mcap_io.MAGIC + mcap_io.record_bytes(Header(profile='ros2', library=LIBRARY)))

    # -- public API --------------------------------------------------------------------------

    def add_topic(self, topic: str, msg_type: str,
                  offered_qos_profiles: Optional[Sequence[QosDict]] = None,
                  type_hash: Optional[str] = None, serialization_format: str = 'cdr') -> None:
        """
        Declare a topic (an MCAP channel) before writing to it; repeating it is a no-op.

        :param msg_type: e.g. 'sensor_msgs/msg/Image'; its .msg files must be installed
        :param offered_qos_profiles: the publishers' QoS as `bag_pkg.qos` dicts
        :param type_hash: RIHS01 hash; looked up from the installed type description if None
        """
        with self._lock:
            self._check_open()
            known = self._topics.get(topic)
            if known is not None:
                if known.record.msg_type != msg_type:
                    raise BagWriteError(f'topic {topic} was added as {known.record.msg_type}, '
                                        f'not {msg_type}')
                return
            profiles = normalize_profiles(offered_qos_profiles)
            if type_hash is None:
                try:
                    type_hash = lookup_type_hash(msg_type)
                except MessageDefinitionError:
                    type_hash = ''
            schema = self._schemas.get(msg_type)
            out = b''
            if schema is None:
                try:
                    text = message_definition(msg_type)
                except MessageDefinitionError as err:
                    raise BagWriteError(f'cannot add topic {topic}: {err}') from None
                schema = Schema(id=len(self._schemas) + 1, name=msg_type, encoding='ros2msg',
                                data=text.encode())
                out += mcap_io.record_bytes(schema)
            channel = Channel(id=len(self._channels) + 1, schema_id=schema.id, topic=topic,
                              message_encoding=serialization_format,
                              metadata={'offered_qos_profiles': dump_profiles(profiles),
                                        'topic_type_hash': type_hash})
            out += mcap_io.record_bytes(channel)
            self._write(out)
            self._schemas[msg_type] = schema
            self._channels.append(channel)
            record = TopicRecord(topic, msg_type, 0, profiles, type_hash, serialization_format)
            self._topics[topic] = _Topic(record, channel.id, msg_type in BULK_TYPES)

    def add_metadata(self, name: str, values: Dict[str, str]) -> None:
        """
        Write an MCAP metadata record now (between chunks), indexed in the summary.

        :param name: the record's name; 'rosbag2' is the writer's own and refused
        :raises BagWriteError: a closed or failed writer, a bad name or value, or the disk
        """
        if name == 'rosbag2' or not name:
            raise BagWriteError(f'metadata record name {name!r} is reserved or empty')
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in values.items()):
            raise BagWriteError(f'metadata record {name}: keys and values must be strings')
        with self._lock:
            self._check_open()
            offset = self._offset
            data = mcap_io.record_bytes(Metadata(name=name, metadata=dict(values)))
            self._write(data)
            self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(data),
                                                        name=name))

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None, sequence: int = 0) -> None:
        """
        Append one serialized (CDR) message.

        :param log_time_ns: receive time (MCAP log time; rosbag2's recv_timestamp)
        :param publish_time_ns: source time (MCAP publish time; rosbag2's send_timestamp);
            the log time when None
        :raises BagWriteError: unknown topic, closed writer, or the disk failed
        """
        with self._lock:
            self._check_open()
            entry = self._topics.get(topic)
            if entry is None:
                raise BagWriteError(f'topic {topic} was not added to the bag')
            if not isinstance(data, (bytes, bytearray, memoryview)):
                raise BagWriteError(f'message data must be bytes, got {type(data).__name__}')
            if log_time_ns < 0 or (publish_time_ns is not None and publish_time_ns < 0):
                raise BagWriteError(f'negative timestamp on {topic}')
            data = bytes(data) if not isinstance(data, bytes) else data
            if len(data) > self._large_bytes:
                entry.bulky = True
            key = 'bulk' if entry.bulky else 'small'
            lane = self._lanes[key]
            if lane.empty():
                lane.opened_at = self._clock()
                lane.start_ns = lane.end_ns = log_time_ns
            lane.start_ns = min(lane.start_ns, log_time_ns)
            lane.end_ns = max(lane.end_ns, log_time_ns)
            cid = entry.channel_id
            lane.index.setdefault(cid, []).append((log_time_ns, lane.size))
            lane.sizes[cid] = lane.sizes.get(cid, 0) + len(data)
            prefix = mcap_io.message_record_prefix(
                cid, sequence, log_time_ns,
                log_time_ns if publish_time_ns is None else publish_time_ns, len(data))
            lane.pieces.append(prefix)
            lane.pieces.append(data)
            lane.size += len(prefix) + len(data)
            if lane.size >= self._chunk_size:
                self._close_chunk(key)
            self._close_due_chunks()

    def flush_due(self) -> None:
        """Close the chunks that are older than chunk_interval_s (call it from a timer)."""
        with self._lock:
            if not self._closed and self._error is None:
                self._close_due_chunks()

    def flush(self) -> None:
        """Close every open chunk now and write it to the file."""
        with self._lock:
            self._check_open()
            for key in self._lanes:
                self._close_chunk(key)

    def close(self) -> None:
        """
        Finish the bag: open chunks, rosbag2 metadata record, summary, metadata.yaml.

        After a write failure it still tries to finish with what was written before it (the
        file is cut back to the last whole record); when even that fails, the file is left for
        `bag_pkg.recovery.recover_bag` and BagWriteError says so.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                if self._error is None:
                    for key in self._lanes:
                        self._close_chunk(key)
                self._finish()
            except BagWriteError as err:
                raise BagWriteError(
                    f'{err}; the bag is unfinished, run recover_bag {self.path} when the '
                    'problem is fixed') from None
            finally:
                try:
                    os.close(self._fd)
                except OSError:
                    pass

    @property
    def topic_stats(self) -> Dict[str, TopicStats]:
        """Messages and bytes committed to the file, per topic."""
        # No lock: a snapshot of ints must not wait for a chunk being compressed and written.
        return {name: TopicStats(t.stats.messages, t.stats.bytes)
                for name, t in list(self._topics.items())}

    @property
    def error(self) -> Optional[BagWriteError]:
        """Return the write failure that stopped this writer, if any."""
        return self._failure

    @property
    def bytes_written(self) -> int:
        """Size of the .mcap file so far."""
        return self._offset

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            try:
                self.close()
            except BagWriteError:
                pass   # the original exception is the one to report

    # -- internals ---------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._error is not None:
            raise BagWriteError(f'{self._error} (writer stopped)')
        if self._closed:
            raise BagWriteError(f'bag {self.path} is closed')

    def _write(self, *parts: bytes) -> None:
        """Write whole records; on failure cut the file back and stop the writer."""
        start = self._offset
        try:
            for part in parts:
                view = memoryview(part)
                while view:
                    written = os.write(self._fd, view)
                    view = view[written:]
                    self._offset += written
        except OSError as err:
            reason = ('disk full (no space left on device)' if err.errno == errno.ENOSPC
                      else err.strerror or str(err))
            self._error = BagWriteError(f'writing {self.file_path} failed: {reason}')
            self._failure = self._failure or self._error
            try:
                os.ftruncate(self._fd, start)   # drop the partial record; needs no space
                os.lseek(self._fd, start, os.SEEK_SET)
                self._offset = start
            except OSError:
                pass
            raise self._error from None
        if self._fsync:
            try:
                os.fsync(self._fd)
            except OSError:
                pass

    def _close_due_chunks(self) -> None:
        now = self._clock()
        for key, lane in self._lanes.items():
            if not lane.empty() and now - lane.opened_at >= self._chunk_interval_s:
                self._close_chunk(key)

    def _close_chunk(self, key: str) -> None:
        lane = self._lanes[key]
        if lane.empty():
            return
        raw = b''.join(lane.pieces)
        crc = zlib.crc32(raw) if self._crcs else 0
        payload = self._compressor.compress(raw) if self._compressor else raw
        chunk_offset = self._offset
        prefix = mcap_io.chunk_record_prefix(lane.start_ns, lane.end_ns, len(raw), crc,
                                             self._compression, len(payload))
        chunk_length = len(prefix) + len(payload)
        index_bytes = []
        offsets = {}
        position = chunk_offset + chunk_length
        for cid, entries in lane.index.items():
            record = mcap_io.record_bytes(MessageIndex(channel_id=cid, records=entries))
            offsets[cid] = position
            position += len(record)
            index_bytes.append(record)
        indexes = b''.join(index_bytes)
        counts = {cid: len(entries) for cid, entries in lane.index.items()}
        sizes = dict(lane.sizes)
        start_ns, end_ns = lane.start_ns, lane.end_ns
        self._lanes[key] = _Lane()   # emptied even when the write fails: those are lost
        self._write(prefix, payload, indexes)
        self._chunks.append(mcap_io.ChunkInfo(
            chunk_offset, chunk_length, start_ns, end_ns, self._compression, len(payload),
            len(raw), crc, chunk_offset + len(prefix), offsets, len(indexes)))
        self.chunks_written += 1
        by_channel = {t.channel_id: t for t in self._topics.values()}
        for cid, count in counts.items():
            by_channel[cid].stats.messages += count
            by_channel[cid].stats.bytes += sizes[cid]
        self._start_ns = start_ns if self._start_ns is None else min(self._start_ns, start_ns)
        self._end_ns = max(self._end_ns, end_ns)

    def _topic_records(self) -> List[TopicRecord]:
        records = []
        for entry in self._topics.values():
            entry.record.message_count = entry.stats.messages
            records.append(entry.record)
        return records

    def _finish(self) -> None:
        topics = self._topic_records()
        start_ns = self._start_ns or 0
        info = build_metadata(self.file_name, topics, start_ns, self._end_ns, self._custom_data)
        meta = Metadata(name='rosbag2', metadata={'serialized_metadata': dump_metadata(info)})
        meta_offset = self._offset
        meta_bytes = mcap_io.record_bytes(meta)
        data_end = mcap_io.record_bytes(DataEnd(data_section_crc=0))
        summary_start = meta_offset + len(meta_bytes) + len(data_end)
        counts = {t.channel_id: t.stats.messages for t in self._topics.values()}
        stats = Statistics(
            message_count=sum(counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=1 + len(self._metadata_indexes),
            chunk_count=len(self._chunks), message_start_time=start_ns,
            message_end_time=self._end_ns,
            channel_message_counts={cid: n for cid, n in counts.items() if n})
        summary = mcap_io.summary_section(
            summary_start, list(self._schemas.values()), self._channels, stats, self._chunks,
            self._metadata_indexes
            + [MetadataIndex(offset=meta_offset, length=len(meta_bytes), name='rosbag2')])
        self._error = None   # finishing may still work after a failed chunk was cut off
        try:
            self._write(meta_bytes, data_end, summary)
        finally:
            if self._error is not None:
                try:   # leave the file as a clean unfinished one for recover_bag
                    os.ftruncate(self._fd, meta_offset)
                except OSError:
                    pass
        if self._fsync:
            os.fsync(self._fd)
        write_metadata_file(self.path, info)
