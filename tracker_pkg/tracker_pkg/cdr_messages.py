"""
Fast CDR reading and writing of the few messages re-tracking needs, without rclpy.

rclpy's deserialize_message copies an image's pixels into a Python array, and importing rclpy
and the message packages costs a good part of a second per process; re-tracking a recording
only needs an Image's header fields and a view of its pixels, a CameraInfo's K, and to write
PoseStamped messages. The layout (XCDR1, little or big endian by the encapsulation header):
4 bytes of encapsulation, then the fields in order, each aligned to its size (up to 8) from the
end of the encapsulation header; a string is a uint32 length (with the terminating NUL) then
the bytes; a sequence a uint32 count then the elements.

- Image: Header (stamp sec int32, nanosec uint32, frame_id string), height, width (uint32),
  encoding (string), is_bigendian (uint8), step (uint32), data (uint8 sequence).
- CameraInfo: Header, height, width, distortion_model (string), d (float64 sequence),
  k (9 float64), ...
- CompressedImage: Header, format (string), data (uint8 sequence).
- PoseStamped: Header, position (3 float64), orientation (x, y, z, w float64).
"""
from __future__ import annotations

from dataclasses import dataclass
import struct

from tracker_pkg.errors import ImageFormatError

_U32_LE = struct.Struct('<I')
_U32_BE = struct.Struct('>I')
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')
_F64x9_LE = struct.Struct('<9d')
_F64x9_BE = struct.Struct('>9d')
_POSE_LE = struct.Struct('<7d')


@dataclass(frozen=True)
class ImageCdr:
    """The fields of one serialized Image; data is a view into the message bytes."""

    stamp_ns: int
    frame_id: str
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: memoryview


def parse_image_cdr(buf: bytes | bytearray | memoryview) -> ImageCdr:
    """
    Parse a CDR-serialized sensor_msgs/Image.

    :raises ImageFormatError: truncated or inconsistent bytes, unknown encapsulation.
    """
    mv = memoryview(buf)
    n = len(mv)
    if n < 4:
        raise ImageFormatError(f'serialized image of {n} bytes is too short')
    kind = mv[1]
    if mv[0] != 0 or kind not in (0, 1):
        raise ImageFormatError(f'unknown CDR encapsulation {bytes(mv[:2]).hex()}')
    u32, stamp = (_U32_LE, _STAMP_LE) if kind == 1 else (_U32_BE, _STAMP_BE)
    pos = 4

    def need(size: int) -> None:
        if pos + size > n:
            raise ImageFormatError(f'serialized image truncated at byte {pos} of {n}')

    def align4() -> None:
        nonlocal pos
        pos += (-(pos - 4)) % 4

    def read_u32() -> int:
        nonlocal pos
        align4()
        need(4)
        value = u32.unpack_from(mv, pos)[0]
        pos += 4
        return value

    def read_string() -> str:
        nonlocal pos
        length = read_u32()
        need(length)
        raw = bytes(mv[pos:pos + length])
        pos += length
        return raw.rstrip(b'\x00').decode('utf-8', errors='replace')

    need(8)
    sec, nanosec = stamp.unpack_from(mv, pos)
    pos += 8
    frame_id = read_string()
    height = read_u32()
    width = read_u32()
    encoding = read_string()
    need(1)
    is_bigendian = mv[pos]
    pos += 1
    step = read_u32()
    size = read_u32()
    need(size)
    return ImageCdr(stamp_ns=sec * 1_000_000_000 + nanosec, frame_id=frame_id, height=height,
                    width=width, encoding=encoding, is_bigendian=is_bigendian, step=step,
                    data=mv[pos:pos + size])


class _Cursor:
    """Read CDR fields from a buffer, with alignment relative to the encapsulation end."""

    def __init__(self, buf: bytes | bytearray | memoryview, what: str) -> None:
        self.mv = memoryview(buf)
        self.n = len(self.mv)
        self.what = what
        if self.n < 4 or self.mv[0] != 0 or self.mv[1] not in (0, 1):
            raise ImageFormatError(f'serialized {what}: not CDR (encapsulation '
                                   f'{bytes(self.mv[:2]).hex()})')
        self.little = self.mv[1] == 1
        self.pos = 4

    def align(self, size: int) -> None:
        self.pos += (-(self.pos - 4)) % size

    def need(self, size: int) -> None:
        if self.pos + size > self.n:
            raise ImageFormatError(f'serialized {self.what} truncated at byte {self.pos} of '
                                   f'{self.n}')

    def u32(self) -> int:
        self.align(4)
        self.need(4)
        value = (_U32_LE if self.little else _U32_BE).unpack_from(self.mv, self.pos)[0]
        self.pos += 4
        return value

    def skip_string(self) -> None:
        length = self.u32()
        self.need(length)
        self.pos += length

    def string(self) -> str:
        length = self.u32()
        self.need(length)
        raw = bytes(self.mv[self.pos:self.pos + length])
        self.pos += length
        return raw.rstrip(b'\x00').decode('utf-8', errors='replace')


@dataclass(frozen=True)
class CompressedImageCdr:
    """The fields of one serialized CompressedImage; data is a view into the message bytes."""

    stamp_ns: int
    frame_id: str
    format: str  # noqa: A003 - the message field's own name
    data: memoryview


def parse_compressed_image_cdr(buf: bytes | bytearray | memoryview) -> CompressedImageCdr:
    """
    Parse a CDR-serialized sensor_msgs/CompressedImage (Header, format string, uint8 data).

    :raises ImageFormatError: truncated or not CDR.
    """
    c = _Cursor(buf, 'compressed image')
    c.need(8)
    sec, nanosec = (_STAMP_LE if c.little else _STAMP_BE).unpack_from(c.mv, c.pos)
    c.pos += 8
    frame_id = c.string()
    fmt = c.string()
    size = c.u32()
    c.need(size)
    return CompressedImageCdr(stamp_ns=sec * 1_000_000_000 + nanosec, frame_id=frame_id,
                              format=fmt, data=c.mv[c.pos:c.pos + size])


def header_stamp_ns_from_cdr(buf: bytes | bytearray | memoryview) -> int:
    """
    Return the header stamp of a CDR-serialized message that starts with a std_msgs/Header.

    :raises ImageFormatError: truncated or not CDR.
    """
    c = _Cursor(buf, 'message')
    c.need(8)
    sec, nanosec = (_STAMP_LE if c.little else _STAMP_BE).unpack_from(c.mv, c.pos)
    return sec * 1_000_000_000 + nanosec


def camera_info_k_from_cdr(buf: bytes | bytearray | memoryview) -> tuple[float, ...]:
    """
    Return the 9 values of K (row-major) of a CDR-serialized sensor_msgs/CameraInfo.

    :raises ImageFormatError: truncated or not CDR.
    """
    c = _Cursor(buf, 'camera info')
    c.need(8)
    c.pos += 8          # stamp
    c.skip_string()     # frame_id
    c.u32()             # height
    c.u32()             # width
    c.skip_string()     # distortion_model
    n_d = c.u32()
    c.align(8)
    c.need(8 * n_d)
    c.pos += 8 * n_d    # d
    c.align(8)
    c.need(72)
    return (_F64x9_LE if c.little else _F64x9_BE).unpack_from(c.mv, c.pos)


def camera_info_d_from_cdr(buf: bytes | bytearray | memoryview) -> tuple[str, tuple[float, ...]]:
    """
    Return the distortion model and D of a CDR-serialized sensor_msgs/CameraInfo.

    :raises ImageFormatError: truncated or not CDR.
    """
    c = _Cursor(buf, 'camera info')
    c.need(8)
    c.pos += 8          # stamp
    c.skip_string()     # frame_id
    c.u32()             # height
    c.u32()             # width
    c.need(4)
    start = c.pos
    n_model = c.u32()
    c.need(n_model)
    model = bytes(c.mv[c.pos:c.pos + n_model]).rstrip(b'\x00').decode('utf-8', 'replace')
    c.pos = start + 4 + n_model
    n_d = c.u32()
    c.align(8)
    c.need(8 * n_d)
    fmt = ('<' if c.little else '>') + f'{n_d}d'
    return model, struct.unpack_from(fmt, c.mv, c.pos)


def pose_stamped_cdr(stamp_ns: int, frame_id: str, xyz_m: tuple[float, float, float],
                     quat_wxyz: tuple[float, float, float, float]) -> bytes:
    """Return a little-endian CDR-serialized geometry_msgs/PoseStamped."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    name = frame_id.encode('utf-8') + b'\x00'
    out = bytearray(b'\x00\x01\x00\x00')
    out += _STAMP_LE.pack(sec, nanosec)
    out += _U32_LE.pack(len(name)) + name
    out += b'\x00' * ((-(len(out) - 4)) % 8)
    w, x, y, z = quat_wxyz
    out += _POSE_LE.pack(float(xyz_m[0]), float(xyz_m[1]), float(xyz_m[2]), x, y, z, w)
    return bytes(out)


_F64x36_LE = struct.Struct('<36d')


def pose_with_covariance_stamped_cdr(stamp_ns: int, frame_id: str,
                                     xyz_m: tuple[float, float, float],
                                     quat_wxyz: tuple[float, float, float, float],
                                     covariance: tuple[float, ...]) -> bytes:
    """Return a little-endian CDR-serialized geometry_msgs/PoseWithCovarianceStamped."""
    head = pose_stamped_cdr(stamp_ns, frame_id, xyz_m, quat_wxyz)
    return head + _F64x36_LE.pack(*(float(c) for c in covariance))


def _cdr_string(out: bytearray, text: str) -> None:
    out += b'\x00' * ((-(len(out) - 4)) % 4)
    data = text.encode('utf-8') + b'\x00'
    out += _U32_LE.pack(len(data)) + data


def diagnostic_status_cdr(level: int, name: str, message: str, hardware_id: str,
                          values: list[tuple[str, str]]) -> bytes:
    """Return a little-endian CDR-serialized diagnostic_msgs/DiagnosticStatus."""
    out = bytearray(b'\x00\x01\x00\x00')
    out += bytes([level & 0xFF])
    _cdr_string(out, name)
    _cdr_string(out, message)
    _cdr_string(out, hardware_id)
    out += b'\x00' * ((-(len(out) - 4)) % 4)
    out += _U32_LE.pack(len(values))
    for key, value in values:
        _cdr_string(out, key)
        _cdr_string(out, value)
    return bytes(out)
