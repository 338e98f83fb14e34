"""
Small MCAP files over every combination of writer options, and hand-built ones, for tests.

`writer_variants()` names every combination of the `mcap` library's Writer options (chunked or
not; compression none, lz4, zstd; message indexes, chunk indexes, statistics, summary offsets,
repeated schemas, repeated channels each on or off; attachments and metadata records present
or not). Options that only matter for chunked files are fixed for unchunked ones, so every
file written is a distinct layout. `handmade_variants()` adds what no library writer makes but
the specification allows: private records (opcode 0x80 and up) in the data section and inside
chunks, and Chunk records with bytes after their records, with and without a summary.

Every file holds the same messages (`MESSAGES`), so a reader's output can be compared with
`expected()` and with the `mcap` library's own stream reader (`stream_reader_messages`).
"""
from dataclasses import dataclass
import io
import itertools
import struct
from typing import Dict, Iterator, List, Tuple
import zlib

from bag_pkg import mcap_io
from mcap.records import Channel, DataEnd, Header, MessageIndex, Schema, Statistics
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer
import yaml

POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
INFO_TYPE = 'sensor_msgs/msg/CameraInfo'
TOPICS = {'/PSM1/truth/marker_pose': POSE_TYPE, '/PSM1/tracker/marker_pose': POSE_TYPE,
          '/ECM/camera/camera_info': INFO_TYPE}
_NAMES = list(TOPICS)
# 24 messages, unique log times, not in log-time order across topics (a late estimate).
MESSAGES: List[Tuple[str, int, int, bytes]] = []   # topic, log_time_ns, publish_time_ns, data
for _i in range(24):
    _topic = _NAMES[_i % 3]
    _log = 1_000_000_000 + _i * 10_000 + (25_000 if _topic == _NAMES[1] else 0)
    MESSAGES.append((_topic, _log, _log - 500, bytes([_i]) * (40 + _i)))


@dataclass(frozen=True)
class WriterOptions:
    """One combination of the mcap library's Writer options and extra records."""

    chunked: bool
    compression: str           # 'none', 'lz4', 'zstd'
    message_index: bool
    chunk_index: bool
    statistics: bool
    summary_offsets: bool
    repeat_schemas: bool
    repeat_channels: bool
    attachments: bool
    metadata: bool

    @property
    def name(self) -> str:
        flags = [('chunked-' + self.compression) if self.chunked else 'unchunked']
        flags += [name for name in ('message_index', 'chunk_index', 'statistics',
                                    'summary_offsets', 'repeat_schemas', 'repeat_channels',
                                    'attachments', 'metadata') if getattr(self, name)]
        return '+'.join(flags)


def writer_variants() -> List[WriterOptions]:
    """Return every distinct combination of writer options."""
    variants = []
    on_off = (False, True)
    for chunked in on_off:
        compressions = ('none', 'lz4', 'zstd') if chunked else ('none',)
        indexes = on_off if chunked else (False,)
        for comp, msg_idx, chunk_idx in itertools.product(compressions, indexes, indexes):
            for rest in itertools.product(on_off, repeat=6):
                variants.append(WriterOptions(chunked, comp, msg_idx, chunk_idx, *rest))
    return variants


def rosbag2_metadata(message_count: int) -> str:
    """Return a serialized_metadata text like rosbag2's, with the given message count."""
    return yaml.safe_dump({'version': 9, 'storage_identifier': 'mcap',
                           'message_count': message_count,
                           'relative_file_paths': ['x_0.mcap']})


def write_with_library(options: WriterOptions) -> bytes:
    """Return the bytes of the file the mcap library writes with these options."""
    out = io.BytesIO()
    index = IndexType.NONE
    if options.message_index:
        index |= IndexType.MESSAGE
    if options.chunk_index:
        index |= IndexType.CHUNK
    if options.attachments:
        index |= IndexType.ATTACHMENT
    if options.metadata:
        index |= IndexType.METADATA
    writer = Writer(out, chunk_size=256,
                    compression={'none': CompressionType.NONE, 'lz4': CompressionType.LZ4,
                                 'zstd': CompressionType.ZSTD}[options.compression],
                    index_types=index, repeat_channels=options.repeat_channels,
                    repeat_schemas=options.repeat_schemas, use_chunking=options.chunked,
                    use_statistics=options.statistics,
                    use_summary_offsets=options.summary_offsets)
    writer.start(profile='ros2', library='bag_pkg conformance test')
    if options.metadata:
        # rosbag2 writes a placeholder at open and the real record at close.
        writer.add_metadata('rosbag2', {'serialized_metadata': rosbag2_metadata(0)})
    schema_ids = {msg_type: writer.register_schema(msg_type, 'ros2msg', b'# ' + msg_type.encode())
                  for msg_type in sorted(set(TOPICS.values()))}
    channel_ids = {topic: writer.register_channel(topic, 'cdr', schema_ids[msg_type])
                   for topic, msg_type in TOPICS.items()}
    for seq, (topic, log_time, publish_time, data) in enumerate(MESSAGES):
        writer.add_message(channel_ids[topic], log_time, data, publish_time, sequence=seq)
        if options.attachments and seq == 10:
            writer.add_attachment(log_time, log_time, 'calibration.yaml', 'text/yaml',
                                  b'k: [1, 2, 3]\n')
    if options.metadata:
        writer.add_metadata('rosbag2', {'serialized_metadata': rosbag2_metadata(len(MESSAGES))})
    writer.finish()
    return out.getvalue()


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack('<BQ', opcode, len(body)) + body


def _message_record(channel_id: int, seq: int, log_time: int, publish_time: int,
                    data: bytes) -> bytes:
    return mcap_io.message_record_prefix(channel_id, seq, log_time, publish_time,
                                         len(data)) + data


@dataclass(frozen=True)
class HandmadeOptions:
    """A file no library writer makes: private records, padded chunks, summary or not."""

    private_in_data: bool
    private_in_chunk: bool
    chunk_padding: bool
    summary: bool

    @property
    def name(self) -> str:
        flags = [n for n in ('private_in_data', 'private_in_chunk', 'chunk_padding', 'summary')
                 if getattr(self, n)]
        return 'handmade+' + '+'.join(flags or ['plain'])


def handmade_variants() -> List[HandmadeOptions]:
    """Return every hand-built layout (at least one unusual feature, summary or not)."""
    return [HandmadeOptions(*flags) for flags in itertools.product((False, True), repeat=4)
            if any(flags[:3])]


def write_handmade(options: HandmadeOptions) -> bytes:
    """Return a file of 3 chunks (8 messages each) with the requested unusual records."""
    private = _record(0x81, b'private record a reader must skip')
    out = bytearray(mcap_io.MAGIC)
    out += mcap_io.record_bytes(Header(profile='ros2', library='handmade'))
    schemas = [Schema(id=1, name=POSE_TYPE, encoding='ros2msg', data=b'# pose'),
               Schema(id=2, name=INFO_TYPE, encoding='ros2msg', data=b'# info')]
    channels = [Channel(id=i + 1, topic=t, message_encoding='cdr',
                        schema_id=1 if TOPICS[t] == POSE_TYPE else 2, metadata={})
                for i, t in enumerate(_NAMES)]
    for record in schemas + channels:
        out += mcap_io.record_bytes(record)
    chunks: List[mcap_io.ChunkInfo] = []
    for number in range(3):
        part = list(enumerate(MESSAGES))[number * 8:(number + 1) * 8]
        records = bytearray()
        entries: Dict[int, list] = {}
        if options.private_in_chunk:
            records += private
        for seq, (topic, log_time, publish_time, data) in part:
            cid = _NAMES.index(topic) + 1
            entries.setdefault(cid, []).append((log_time, len(records)))
            records += _message_record(cid, seq, log_time, publish_time, data)
        padding = b'\0' * 13 if options.chunk_padding else b''
        start = min(m[1][1] for m in part)
        end = max(m[1][1] for m in part)
        prefix = mcap_io.chunk_record_prefix(start, end, len(records), zlib.crc32(records), '',
                                             len(records))
        body_len = struct.unpack_from('<Q', prefix, 1)[0] + len(padding)
        prefix = struct.pack('<BQ', mcap_io.OP_CHUNK, body_len) + prefix[9:]
        offset = len(out)
        out += prefix + records + padding
        chunk = mcap_io.ChunkInfo(offset, len(prefix) + len(records) + len(padding), start,
                                  end, '', len(records), len(records), zlib.crc32(records),
                                  offset + len(prefix))
        index_start = len(out)
        for cid, index in sorted(entries.items()):
            chunk.message_index_offsets[cid] = len(out)
            out += mcap_io.record_bytes(MessageIndex(channel_id=cid, records=index))
        chunk.message_index_length = len(out) - index_start
        chunks.append(chunk)
        if options.private_in_data:
            out += private
    out += mcap_io.record_bytes(DataEnd(data_section_crc=0))
    if options.summary:
        counts: Dict[int, int] = {}
        for topic, *_ in MESSAGES:
            counts[_NAMES.index(topic) + 1] = counts.get(_NAMES.index(topic) + 1, 0) + 1
        stats = Statistics(message_count=len(MESSAGES), schema_count=2, channel_count=3,
                           attachment_count=0, metadata_count=0, chunk_count=3,
                           message_start_time=min(m[1] for m in MESSAGES),
                           message_end_time=max(m[1] for m in MESSAGES),
                           channel_message_counts=counts)
        out += mcap_io.summary_section(len(out), schemas, channels, stats, chunks, [])
    else:
        out += struct.pack('<BQQQI', mcap_io.OP_FOOTER, 20, 0, 0, 0) + mcap_io.MAGIC
    return bytes(out)


def expected() -> List[Tuple[str, str, int, int, bytes]]:
    """Return (topic, type, log time, publish time, data) of every message, by log time."""
    return sorted(((t, TOPICS[t], log, pub, data) for t, log, pub, data in MESSAGES),
                  key=lambda m: m[2])


def stream_reader_messages(data: bytes) -> Iterator[Tuple[str, str, int, int, bytes]]:
    """Yield the messages the mcap library's stream reader finds, in file order."""
    schemas: Dict[int, str] = {}
    channels: Dict[int, Tuple[str, int]] = {}
    for record in StreamReader(io.BytesIO(data), validate_crcs=True).records:
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            channels[record.id] = (record.topic, record.schema_id)
        elif type(record).__name__ == 'Message':
            topic, schema_id = channels[record.channel_id]
            yield (topic, schemas.get(schema_id, ''), record.log_time, record.publish_time,
                   bytes(record.data))
