"""
Decode camera images, raw or image_transport's `compressed`, for the whole project; no rclpy.

The tracker's `image_transport: compressed` subscribes to the image topic + `/compressed`.
A JPEG or PNG of a colour source (image_transport's format `rgb8; jpeg compressed bgr8` or
`bgr8; png compressed bgr8`, or a bare `jpeg` / `png` from other drivers) is decoded with
`cv2.imdecode` to BGR and returned as rgb8, what the tracker's core takes.

`frame_from_cdr` is the one reader of a recorded camera frame (a serialized sensor_msgs/Image
or CompressedImage): retrack_bag, the scorer's worst-frame strips, the benchmarks use it.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.cdr_messages import parse_compressed_image_cdr, parse_image_cdr
from tracker_pkg.errors import ImageFormatError
from tracker_pkg.image_conversion import image_to_rgb

IMAGE_TRANSPORTS = ('raw', 'compressed')
IMAGE_TYPE = 'sensor_msgs/msg/Image'
COMPRESSED_IMAGE_TYPE = 'sensor_msgs/msg/CompressedImage'
IMAGE_TYPES = (IMAGE_TYPE, COMPRESSED_IMAGE_TYPE)
_CODECS = ('jpeg', 'jpg', 'png')


def check_format(fmt: str) -> None:
    """
    Refuse a CompressedImage format the tracker cannot read.

    :raises ImageFormatError: neither JPEG nor PNG, or a mono source.
    """
    words = fmt.replace(';', ' ').lower().split()
    if not any(codec in words for codec in _CODECS):
        raise ImageFormatError(f'compressed format {fmt!r}: only jpeg and png are decoded')
    if words and words[0] in ('mono8', 'mono16', '8uc1', '16uc1'):
        raise ImageFormatError(f'compressed format {fmt!r}: a mono image has no band colour')


def decode_compressed(fmt: str, data: bytes) -> NDArray[np.uint8]:
    """
    Return the rgb8 image (H x W x 3) of CompressedImage format and data.

    :raises ImageFormatError: an unreadable format or data that does not decode to colour.
    """
    check_format(fmt)
    bgr = cv2.imdecode(np.frombuffer(bytes(data), dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ImageFormatError(f'compressed image ({fmt}) of {len(data)} bytes does not decode')
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


@dataclass(frozen=True)
class Frame:
    """One decoded camera frame: its header and its pixels (rgb8, H x W x 3)."""

    stamp_ns: int
    frame_id: str
    rgb: NDArray[np.uint8]


def compressed_format_of(data: bytes | memoryview) -> str:
    """
    Return the format string of a serialized CompressedImage.

    :raises ImageFormatError: truncated or not CDR.
    """
    return parse_compressed_image_cdr(data).format


def frame_from_cdr(msg_type: str, data: bytes | memoryview) -> Frame:
    """
    Return the frame of a serialized sensor_msgs/Image or sensor_msgs/CompressedImage.

    A raw rgb8 image's pixels are a read-only view of data (no copy); copy them to keep them.

    :raises ImageFormatError: another type, bytes that do not parse, an unsupported encoding
        or compressed format (named), data that does not decode.
    """
    if msg_type == COMPRESSED_IMAGE_TYPE:
        msg = parse_compressed_image_cdr(data)
        return Frame(msg.stamp_ns, msg.frame_id, decode_compressed(msg.format, msg.data))
    if msg_type == IMAGE_TYPE:
        img = parse_image_cdr(data)
        return Frame(img.stamp_ns, img.frame_id,
                     image_to_rgb(img.height, img.width, img.encoding, img.step, img.data))
    raise ImageFormatError(f'{msg_type or "a message of unknown type"} is not a camera image '
                           f'(expected {" or ".join(IMAGE_TYPES)})')
