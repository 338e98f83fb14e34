"""
Low-level MCAP record I/O shared by the writer, the reader and the recovery.

Small records (schemas, channels, indexes, statistics, footer) are encoded and decoded with the
`mcap` library's record classes; the two bulky ones (Message inside a chunk, Chunk) are packed
and walked here with `struct` on memoryviews, to avoid copying image payloads more than once.
`scan_file` walks a file record by record without decompressing anything; it is how files
without a summary (a killed writer) are read and recovered.
"""
from dataclasses import dataclass, field
from io import BytesIO
import mmap
import os
import struct
from typing import BinaryIO, Dict, Iterator, List, Optional, Set, Tuple
import zlib

from bag_pkg.errors import BagFormatError, ChunkCrcError
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, McapRecord, MessageIndex,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)
import zstandard

MAGIC = b'\x89MCAP0\r\n'
# Largest uncompressed chunk a reader accepts (a damaged index can claim any size).
MAX_UNCOMPRESSED_CHUNK = 2**34

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

_RECORD_PREFIX = struct.Struct('<BQ')
_MESSAGE_FIXED = struct.Struct('<BQHIQQ')          # opcode, length, channel, seq, log, publish
_CHUNK_FIXED = struct.Struct('<QQQI')              # start, end, uncompressed size, crc
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4
_PARSERS = {OP_HEADER: Header, OP_FOOTER: Footer, OP_SCHEMA: Schema, OP_CHANNEL: Channel,
            OP_MESSAGE_INDEX: MessageIndex, OP_CHUNK_INDEX: ChunkIndex,
            OP_STATISTICS: Statistics, OP_METADATA: Metadata, OP_METADATA_INDEX: MetadataIndex,
            OP_SUMMARY_OFFSET: SummaryOffset, OP_DATA_END: DataEnd}
# A record longer than this is damage, not data (the mcap library's own default limit).
MAX_RECORD_BYTES = 4 * 2**30


def record_bytes(record: McapRecord) -> bytes:
    """Encode one small record with the mcap library."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def parse_record(opcode: int, body: bytes) -> McapRecord:
    """Decode the body of one small record (everything after opcode and length)."""
    parser = _PARSERS.get(opcode)
    if parser is None:
        raise BagFormatError(f'unexpected MCAP record opcode 0x{opcode:02x}')
    try:
        return parser.read(ReadDataStream(BytesIO(body)))
    except Exception as err:   # the mcap parsers raise struct.error, EndOfFile, ...
        raise BagFormatError(f'corrupt MCAP record 0x{opcode:02x}: {err}') from None


def message_record_prefix(channel_id: int, sequence: int, log_time_ns: int,
                          publish_time_ns: int, data_size: int) -> bytes:
    """Return a Message record up to (not including) its data."""
    return _MESSAGE_FIXED.pack(OP_MESSAGE, 22 + data_size, channel_id, sequence & 0xFFFFFFFF,
                               log_time_ns, publish_time_ns)


def chunk_record_prefix(start_ns: int, end_ns: int, uncompressed_size: int,
                        uncompressed_crc: int, compression: str, compressed_size: int) -> bytes:
    """Return a Chunk record up to (not including) its compressed records."""
    comp = compression.encode()
    body_size = _CHUNK_FIXED.size + 4 + len(comp) + 8 + compressed_size
    return b''.join((
        _RECORD_PREFIX.pack(OP_CHUNK, body_size),
        _CHUNK_FIXED.pack(start_ns, end_ns, uncompressed_size, uncompressed_crc),
        struct.pack('<I', len(comp)), comp, struct.pack('<Q', compressed_size)))


def decompress(compression: str, data: bytes, uncompressed_size: int) -> bytes:
    """Decompress chunk records; BagFormatError on damage or an unknown compression."""
    try:
        if compression == '':
            raw = bytes(data)
        elif compression == 'zstd':
            raw = zstandard.ZstdDecompressor().decompress(
                data, max_output_size=uncompressed_size)
        elif compression == 'lz4':
            try:
                import lz4.frame  # optional; rosbag2 may write lz4 chunks
            except ImportError:
                raise BagFormatError('chunk is lz4-compressed but lz4 is not installed') from None
            try:
                raw = lz4.frame.decompress(data)
            except RuntimeError as err:
                raise BagFormatError(f'corrupt lz4 chunk: {err}') from None
        else:
            raise BagFormatError(f'unsupported chunk compression {compression!r}')
    except zstandard.ZstdError as err:
        raise BagFormatError(f'corrupt zstd chunk: {err}') from None
    except MemoryError:
        raise BagFormatError(
            f'chunk of {uncompressed_size} bytes does not fit in memory') from None
    if len(raw) != uncompressed_size:
        raise BagFormatError(
            f'chunk decompressed to {len(raw)} bytes, expected {uncompressed_size}')
    return raw


def iter_chunk_messages(records: bytes, channel_ids: Optional[Set[int]] = None
                        ) -> Iterator[Tuple[int, int, int, int, int, int]]:
    """
    Yield (channel_id, sequence, log_time, publish_time, data_start, data_end) per message.

    Only messages of `channel_ids` (all when None); other records (schemas, channels inside
    the chunk) are skipped.
    """
    view = memoryview(records)
    size = len(view)
    pos = 0
    unpack_prefix = _RECORD_PREFIX.unpack_from
    unpack_message = _MESSAGE_FIXED.unpack_from
    while pos + 9 <= size:
        opcode, length = unpack_prefix(view, pos)
        end = pos + 9 + length
        if end > size:
            raise BagFormatError('record runs past the end of its chunk')
        if opcode == OP_MESSAGE and length >= 22:
            _, _, channel_id, sequence, log_time, publish_time = unpack_message(view, pos)
            if channel_ids is None or channel_id in channel_ids:
                yield channel_id, sequence, log_time, publish_time, pos + 31, end
        pos = end


def chunk_definitions(records: bytes) -> Tuple[Dict[int, Schema], Dict[int, Channel]]:
    """Return the Schema and Channel records inside a chunk (where other writers put them)."""
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    view = memoryview(records)
    pos = 0
    while pos + 9 <= len(view):
        opcode, length = _RECORD_PREFIX.unpack_from(view, pos)
        end = pos + 9 + length
        if end > len(view):
            break
        if opcode == OP_SCHEMA:
            record = parse_record(opcode, bytes(view[pos + 9:end]))
            schemas[record.id] = record
        elif opcode == OP_CHANNEL:
            record = parse_record(opcode, bytes(view[pos + 9:end]))
            channels[record.id] = record
        pos = end
    return schemas, channels


@dataclass
class ChunkInfo:
    """Where a chunk is and what is in it: a ChunkIndex plus the fields a reader needs."""

    offset: int
    length: int
    message_start_time: int
    message_end_time: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    uncompressed_crc: int = 0
    data_offset: int = 0
    message_index_offsets: Dict[int, int] = field(default_factory=dict)
    message_index_length: int = 0
    message_counts: Dict[int, int] = field(default_factory=dict)   # from the message indexes

    @classmethod
    def from_index(cls, index: ChunkIndex) -> 'ChunkInfo':
        """Build from a summary ChunkIndex record."""
        data_offset = (index.chunk_start_offset + 9 + _CHUNK_FIXED.size + 4
                       + len(index.compression.encode()) + 8)
        return cls(index.chunk_start_offset, index.chunk_length, index.message_start_time,
                   index.message_end_time, index.compression, index.compressed_size,
                   index.uncompressed_size, 0, data_offset,
                   dict(index.message_index_offsets), index.message_index_length)

    def to_index(self) -> ChunkIndex:
        """Return the summary ChunkIndex record of this chunk."""
        return ChunkIndex(
            message_start_time=self.message_start_time, message_end_time=self.message_end_time,
            chunk_start_offset=self.offset, chunk_length=self.length,
            message_index_offsets=dict(self.message_index_offsets),
            message_index_length=self.message_index_length, compression=self.compression,
            compressed_size=self.compressed_size, uncompressed_size=self.uncompressed_size)


def read_chunk_records(stream: BinaryIO, chunk: ChunkInfo) -> bytes:
    """
    Read, decompress and CRC-check the records of one chunk.

    The CRC comes from the Chunk record itself (a ChunkIndex does not hold it); 0 means the
    writer did not compute one.

    :raises ChunkCrcError: the records decompress but their CRC does not match
    :raises BagFormatError: the chunk is cut, undecodable or its index is damaged
    """
    # A damaged chunk index can hold any offset or size: check them against the file before
    # seeking or allocating (a size of 2^63 would not fit a seek or a read).
    file_size = stream.seek(0, os.SEEK_END)
    if not 0 <= chunk.offset < chunk.data_offset <= file_size:
        raise BagFormatError(f'chunk data offset {chunk.data_offset} is outside the file '
                             f'({file_size} bytes): damaged index')
    if not 0 <= chunk.compressed_size <= file_size - chunk.data_offset:
        raise BagFormatError('chunk is cut short (file truncated)')
    if chunk.uncompressed_size < 0 or chunk.uncompressed_size > MAX_UNCOMPRESSED_CHUNK:
        raise BagFormatError(f'chunk uncompressed size {chunk.uncompressed_size} is not '
                             'plausible: damaged index')
    stream.seek(chunk.offset)
    head_size = chunk.data_offset - chunk.offset
    raw = stream.read(head_size + chunk.compressed_size)
    if len(raw) != head_size + chunk.compressed_size:
        raise BagFormatError('chunk is cut short (file truncated)')
    if raw[0] != OP_CHUNK or head_size < 9 + _CHUNK_FIXED.size + 12:
        raise BagFormatError(f'no chunk record at byte {chunk.offset}: damaged index')
    _, _, usize, crc = _CHUNK_FIXED.unpack_from(raw, 9)
    (csize,) = struct.unpack_from('<Q', raw, head_size - 8)
    if usize != chunk.uncompressed_size or csize != chunk.compressed_size:
        raise BagFormatError(f'chunk at byte {chunk.offset} does not match its index')
    chunk.uncompressed_crc = crc
    records = decompress(chunk.compression, memoryview(raw)[head_size:],
                         chunk.uncompressed_size)
    if crc and zlib.crc32(records) != crc:
        raise ChunkCrcError(f'chunk at byte {chunk.offset}: CRC mismatch (the chunk is '
                            'damaged)')
    return records


@dataclass
class ScanResult:
    """What a record-by-record walk over an MCAP file found."""

    header: Optional[Header] = None
    schemas: Dict[int, Schema] = field(default_factory=dict)
    channels: Dict[int, Channel] = field(default_factory=dict)
    chunks: List[ChunkInfo] = field(default_factory=list)
    metadata: List[Tuple[int, int, Metadata]] = field(default_factory=list)  # offset, len, rec
    loose_messages: List[Tuple[int, int]] = field(default_factory=list)  # offset, length
    # Records kept as they are by a repair: attachments and unknown (private) opcodes.
    other_records: List[Tuple[int, int]] = field(default_factory=list)  # offset, length
    unknown_opcodes: Set[int] = field(default_factory=set)
    # Every whole data-section record in file order: (offset, opcode, end).
    records: List[Tuple[int, int, int]] = field(default_factory=list)
    # Damaged byte ranges skipped by a resynchronising walk: (start, end, why).
    gaps: List[Tuple[int, int, str]] = field(default_factory=list)
    # Gap start -> messages of the damaged chunk there, from the message indexes after the gap.
    gap_messages: Dict[int, int] = field(default_factory=dict)
    valid_end: int = 0            # end of the last complete data-section record
    data_end_found: bool = False
    footer_found: bool = False
    damage: Optional[str] = None  # why the walk stopped early, None when the file is whole
    damaged_opcode: Optional[int] = None   # the opcode of the cut record, when it was readable


def _read_exact(stream: BinaryIO, size: int) -> Optional[bytes]:
    data = stream.read(size)
    return data if len(data) == size else None


def check_magic(stream: BinaryIO, what: str) -> None:
    """Check the leading magic, else BagFormatError naming `what` (and a compressed file)."""
    stream.seek(0)
    magic = stream.read(len(MAGIC))
    if not magic:
        raise BagFormatError(f'{what} is empty (0 bytes)')
    if magic[:4] == ZSTD_MAGIC:
        raise BagFormatError(f'{what} is a zstd-compressed file (rosbag2 compression_mode '
                             'file), not an MCAP file: decompress it first (zstd -d)')
    if magic[:4] == LZ4_MAGIC:
        raise BagFormatError(f'{what} is an lz4-compressed file (rosbag2 compression_mode '
                             'file), not an MCAP file: decompress it first (lz4 -d)')
    if magic != MAGIC:
        raise BagFormatError(f'{what} is not an MCAP file (bad magic)')


ZSTD_MAGIC = b'\x28\xb5\x2f\xfd'
LZ4_MAGIC = b'\x04\x22\x4d\x18'
# Opcodes a resynchronising walk may restart at (the records a writer puts in a data section).
_RESYNC_OPCODES = (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX,
                   OP_ATTACHMENT, OP_METADATA, OP_DATA_END)


def _record_at(data, pos: int, size: int) -> Optional[Tuple[int, int]]:
    """Return (opcode, end) when a structurally valid data-section record starts at pos."""
    if pos + 9 > size:
        return None
    opcode, length = _RECORD_PREFIX.unpack_from(data, pos)
    end = pos + 9 + length
    if opcode == 0 or length > MAX_RECORD_BYTES or end > size:
        return None
    if opcode == OP_CHUNK:
        if length < _CHUNK_FIXED.size + 12:
            return None
        comp_len = struct.unpack_from('<I', data, pos + 9 + _CHUNK_FIXED.size)[0]
        if comp_len > 16 or pos + 9 + _CHUNK_FIXED.size + 4 + comp_len + 8 > end:
            return None
        (csize,) = struct.unpack_from('<Q', data, pos + 9 + _CHUNK_FIXED.size + 4 + comp_len)
        if pos + 9 + _CHUNK_FIXED.size + 12 + comp_len + csize > end:
            return None
    elif opcode == OP_MESSAGE:
        if length < 22:
            return None
    elif opcode in _PARSERS:
        try:
            parse_record(opcode, bytes(data[pos + 9:end]))
        except BagFormatError:
            return None
    return opcode, end


def _resync(data, start: int, size: int) -> Optional[int]:
    """
    Return the first offset after `start` where two valid records follow each other.

    Two in a row (or one that ends the file) make a false start inside compressed data
    unlikely: a random 8-byte length is almost never small enough to fit the file.
    """
    pos = start
    while pos < size:
        candidates = [i for i in (data.find(bytes((op,)), pos, size) for op in _RESYNC_OPCODES)
                      if i >= 0]
        if not candidates:
            return None
        pos = min(candidates)
        first = _record_at(data, pos, size)
        if first is not None and first[0] in _RESYNC_OPCODES:
            after = first[1]
            if after == size or (_record_at(data, after, size) is not None):
                return pos
        pos += 1
    return None


def scan_file(stream: BinaryIO, what: str, resync: bool = False) -> ScanResult:
    """
    Walk a file's data section record by record, without decompressing chunks.

    Unknown opcodes (private records, later versions of the format) are skipped, and so are
    bytes a record holds after the fields this reader knows (the spec allows both). Stops at
    DataEnd or the footer. At a record that is cut or malformed, stops (`damage` says why and
    `valid_end` is where the good data ends) or, with `resync`, looks for the next valid record
    and goes on from there (`gaps` lists what was skipped).
    """
    check_magic(stream, what)
    try:
        # A view of the file, not a copy: recordings are larger than the memory one may use.
        data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
    except (AttributeError, OSError, ValueError):   # not a real file (BytesIO)
        stream.seek(0)
        data = stream.read()
    try:
        return _scan(data, what, resync)
    finally:
        if isinstance(data, mmap.mmap):
            data.close()


def _scan(data, what: str, resync: bool) -> ScanResult:
    size = len(data)
    result = ScanResult()
    pos = len(MAGIC)
    result.valid_end = pos
    last_chunk: Optional[ChunkInfo] = None
    after_chunk_gap: Optional[int] = None
    while True:
        if pos == size:
            result.damage = result.damage or 'file ends without a summary (writer did not finish)'
            break
        if pos + 9 > size:
            why = f'record cut at byte {pos}'
        else:
            opcode, length = _RECORD_PREFIX.unpack_from(data, pos)
            end = pos + 9 + length
            result.damaged_opcode = opcode
            why = None
            if length > MAX_RECORD_BYTES or end > size or opcode == 0:
                # Opcode 0 is never written and a length over the limit is no record: bytes
                # that are not MCAP; a record of a real opcode running past the end is cut.
                why = (f'record cut at byte {pos} (file truncated)'
                       if end > size and opcode and length <= MAX_RECORD_BYTES
                       else f'invalid record at byte {pos}')
            elif result.header is None and opcode != OP_HEADER:
                raise BagFormatError(f'{what} does not start with an MCAP header')
            elif opcode == OP_CHUNK:
                if _record_at(data, pos, size) is None:
                    why = f'malformed chunk at byte {pos}'
                else:
                    start, stop, usize, crc = _CHUNK_FIXED.unpack_from(data, pos + 9)
                    comp_len = struct.unpack_from('<I', data, pos + 9 + _CHUNK_FIXED.size)[0]
                    comp_at = pos + 9 + _CHUNK_FIXED.size + 4
                    comp = bytes(data[comp_at:comp_at + comp_len]).decode(errors='replace')
                    (csize,) = struct.unpack_from('<Q', data, comp_at + comp_len)
                    last_chunk = ChunkInfo(pos, 9 + length, start, stop, comp, csize, usize,
                                           crc, comp_at + comp_len + 8)
                    result.chunks.append(last_chunk)
            elif opcode == OP_MESSAGE and length < 22:
                why = f'malformed message at byte {pos}'
            elif opcode == OP_MESSAGE:
                result.loose_messages.append((pos, 9 + length))
                last_chunk = None
            elif opcode not in _PARSERS:
                # Attachments are kept by a repair as they are; opcodes this reader does not
                # know (0x80 and up are private) are skipped, as the spec asks of readers.
                result.other_records.append((pos, 9 + length))
                if opcode != OP_ATTACHMENT:
                    result.unknown_opcodes.add(opcode)
                last_chunk = None
            else:
                try:
                    record = parse_record(opcode, bytes(data[pos + 9:end]))
                except BagFormatError as err:
                    why = f'{err} at byte {pos}'
                else:
                    if opcode == OP_HEADER:
                        result.header = record
                    elif opcode == OP_SCHEMA:
                        result.schemas.setdefault(record.id, record)
                    elif opcode == OP_CHANNEL:
                        result.channels.setdefault(record.id, record)
                    elif opcode == OP_MESSAGE_INDEX and after_chunk_gap is not None:
                        # The indexes of the damaged chunk the gap began with: its count.
                        result.gap_messages[after_chunk_gap] = (
                            result.gap_messages.get(after_chunk_gap, 0) + len(record.records))
                    elif opcode == OP_MESSAGE_INDEX and last_chunk is not None:
                        last_chunk.message_index_offsets[record.channel_id] = pos
                        last_chunk.message_counts[record.channel_id] = len(record.records)
                        last_chunk.message_index_length = end - (last_chunk.offset
                                                                 + last_chunk.length)
                    elif opcode == OP_METADATA:
                        result.metadata.append((pos, 9 + length, record))
                    elif opcode == OP_DATA_END:
                        result.data_end_found = True
                        result.valid_end = end
                        result.damaged_opcode = None
                        break
                    elif opcode == OP_FOOTER:
                        result.footer_found = True
                        result.damaged_opcode = None
                        break
                    if opcode != OP_MESSAGE_INDEX:
                        last_chunk = None
        if why is not None:
            restart = _resync(data, pos + 1, size) if resync else None
            if restart is None:
                result.damage = why
                break
            why = why.replace('(file truncated)', '(a bad record length: valid records follow)')
            result.gaps.append((pos, restart, why))
            result.damage = result.damage or why
            last_chunk = None
            after_chunk_gap = pos if result.damaged_opcode == OP_CHUNK else None
            result.damaged_opcode = None
            pos = restart
            continue
        if opcode != OP_MESSAGE_INDEX:
            after_chunk_gap = None
        result.records.append((pos, opcode, end))
        result.valid_end = end
        result.damaged_opcode = None
        pos = end
    return result


@dataclass
class SummaryData:
    """The summary section of a finished file."""

    schemas: Dict[int, Schema] = field(default_factory=dict)
    channels: Dict[int, Channel] = field(default_factory=dict)
    statistics: Optional[Statistics] = None
    chunks: List[ChunkInfo] = field(default_factory=list)
    metadata_indexes: List[MetadataIndex] = field(default_factory=list)


_INDEX_HEAD = struct.Struct('<QQQQI')      # start, end, chunk offset, chunk length, map bytes
_INDEX_ENTRY = struct.Struct('<HQ')        # channel id, message index offset


def _chunk_info_from_index_body(body: bytes) -> ChunkInfo:
    """
    Decode a ChunkIndex record body straight into a ChunkInfo.

    The summary of a long recording holds one per chunk; struct is several times faster here
    than the mcap library's field-by-field reader, and opening a bag is mostly this.
    """
    try:
        start, end, offset, length, map_len = _INDEX_HEAD.unpack_from(body, 0)
        pos = _INDEX_HEAD.size
        if map_len % _INDEX_ENTRY.size or pos + map_len > len(body):
            raise struct.error('message index offsets overrun the record')
        offsets = dict(_INDEX_ENTRY.iter_unpack(body[pos:pos + map_len]))
        pos += map_len
        index_len, comp_len = struct.unpack_from('<QI', body, pos)
        pos += 12
        compression = body[pos:pos + comp_len].decode()
        compressed, uncompressed = struct.unpack_from('<QQ', body, pos + comp_len)
    except (struct.error, UnicodeDecodeError) as err:
        raise BagFormatError(f'corrupt MCAP record 0x{OP_CHUNK_INDEX:02x}: {err}') from None
    data_offset = offset + 9 + _CHUNK_FIXED.size + 4 + comp_len + 8
    return ChunkInfo(offset, length, start, end, compression, compressed, uncompressed, 0,
                     data_offset, offsets, index_len)


def read_footer(stream: BinaryIO) -> Optional[Footer]:
    """Return the footer of a finished file, or None when the file does not end in one."""
    stream.seek(0, os.SEEK_END)
    size = stream.tell()
    if size < len(MAGIC) * 2 + _FOOTER_SIZE:
        return None
    stream.seek(size - len(MAGIC) - _FOOTER_SIZE)
    tail = stream.read(_FOOTER_SIZE + len(MAGIC))
    if tail[-len(MAGIC):] != MAGIC or tail[0] != OP_FOOTER:
        return None
    (length,) = struct.unpack_from('<Q', tail, 1)
    if length != 20:
        return None
    footer = parse_record(OP_FOOTER, tail[9:9 + 20])
    if footer.summary_start and not len(MAGIC) <= footer.summary_start <= size:
        return None
    return footer


def read_summary(stream: BinaryIO, footer: Footer) -> Optional[SummaryData]:
    """Parse the summary section the footer points to; None when there is none."""
    if not footer.summary_start:
        return None
    stream.seek(0, os.SEEK_END)
    end = stream.tell() - len(MAGIC) - _FOOTER_SIZE
    stream.seek(footer.summary_start)
    raw = stream.read(end - footer.summary_start)
    if footer.summary_crc:
        # The CRC covers the summary and the footer up to (not including) the CRC itself.
        fields = struct.pack('<BQQQ', OP_FOOTER, 20, footer.summary_start,
                             footer.summary_offset_start)
        if zlib.crc32(fields, zlib.crc32(raw)) != footer.summary_crc:
            raise BagFormatError('summary CRC mismatch (the summary is damaged)')
    summary = SummaryData()
    pos = 0
    while pos + 9 <= len(raw):
        opcode, length = _RECORD_PREFIX.unpack_from(raw, pos)
        if pos + 9 + length > len(raw):
            raise BagFormatError('summary section is corrupt (record runs past the footer)')
        body = raw[pos + 9:pos + 9 + length]
        if opcode == OP_SCHEMA:
            record = parse_record(opcode, body)
            summary.schemas[record.id] = record
        elif opcode == OP_CHANNEL:
            record = parse_record(opcode, body)
            summary.channels[record.id] = record
        elif opcode == OP_STATISTICS:
            summary.statistics = parse_record(opcode, body)
        elif opcode == OP_CHUNK_INDEX:
            summary.chunks.append(_chunk_info_from_index_body(body))
        elif opcode == OP_METADATA_INDEX:
            summary.metadata_indexes.append(parse_record(opcode, body))
        pos += 9 + length
    return summary


def read_metadata_record(stream: BinaryIO, offset: int, length: int) -> Metadata:
    """Read one Metadata record at a file offset (from a MetadataIndex)."""
    file_size = stream.seek(0, os.SEEK_END)
    if not (0 <= offset <= file_size and 0 <= length <= file_size - offset):
        raise BagFormatError(f'metadata index points outside the file (byte {offset}, '
                             f'{length} bytes): damaged index')
    stream.seek(offset)
    raw = stream.read(length)
    if len(raw) < 9 or raw[0] != OP_METADATA:
        raise BagFormatError(f'no metadata record at byte {offset}')
    return parse_record(OP_METADATA, raw[9:])


def summary_section(summary_start: int, schemas: List[Schema], channels: List[Channel],
                    statistics: Statistics, chunks: List[ChunkInfo],
                    metadata_indexes: List[MetadataIndex]) -> bytes:
    """
    Return the summary section, footer and closing magic for a file.

    :param summary_start: file offset where the returned bytes will be written
    """
    builder = RecordBuilder()
    offsets = []
    groups = ((OP_SCHEMA, schemas), (OP_CHANNEL, channels), (OP_STATISTICS, [statistics]),
              (OP_CHUNK_INDEX, [c.to_index() for c in chunks]),
              (OP_METADATA_INDEX, metadata_indexes))
    for opcode, records in groups:
        if not records:
            continue
        group_start = builder.count
        for record in records:
            record.write(builder)
        offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + group_start,
                                     group_length=builder.count - group_start))
    summary_offset_start = summary_start + builder.count
    for offset in offsets:
        offset.write(builder)
    data = builder.end()
    footer_fields = struct.pack('<BQQQ', OP_FOOTER, 20, summary_start, summary_offset_start)
    crc = zlib.crc32(footer_fields, zlib.crc32(data))
    return data + footer_fields + struct.pack('<I', crc) + MAGIC
