"""
The visibility mask on the wire: raw mono8, or PNG as image_transport's `compressed` sends it.

A raw 640x480 mono8 mask is 300 KB a frame, 74 Mbit/s at 30 Hz, reliable: more than a JPEG
camera stream needs, and more than a 100 Mbit/s link carries beside it. The mask is almost
all zeros (the band covers about 1 % of the image), so PNG makes it 1.5-2 KB (one datagram),
lossless: the scorer decodes exactly the pixels the simulator rendered. With
`image_transport: compressed` sim_node publishes the mask this way, `sensor_msgs/
CompressedImage` on the mask topic + `/compressed` with image_transport's format for a mono
source (`mono8; png compressed`: no compressed pixel format is appended for grey images).
Raw, it stays a `sensor_msgs/Image` on the mask topic. No rclpy here.
"""
from __future__ import annotations

from typing import Any

from common_pkg.contract import TRUTH_MARKER_MASK_COMPRESSED_TOPIC, TRUTH_MARKER_MASK_TOPIC
import cv2
import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import CompressedImage, Image

MASK_PNG_FORMAT = 'mono8; png compressed'
# zlib level 1: 1.76 KB a suture mask in 1.8 ms; level 9 0.54 KB in 2.6 ms (measured on
# 30 rendered masks): both one datagram, so the faster one.
PNG_COMPRESSION_LEVEL = 1


def encode_mask_png(mask: NDArray[np.uint8]) -> bytes:
    """
    Return the PNG bytes of a mono8 mask (H x W, uint8).

    :raises ValueError: not an H x W uint8 image, or the encoder refused it.
    """
    if mask.ndim != 2 or mask.dtype != np.uint8:
        raise ValueError(f'expected an H x W uint8 mask, got {mask.shape} {mask.dtype}')
    ok, data = cv2.imencode('.png', mask, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION_LEVEL])
    if not ok:
        raise ValueError('the PNG encoder refused the mask')
    return data.tobytes()


def decode_mask_png(data: bytes | memoryview) -> NDArray[np.uint8]:
    """
    Return the mono8 mask (H x W, uint8) of PNG bytes.

    :raises ValueError: the bytes are no PNG, or not of a single-channel 8-bit image.
    """
    mask = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if mask is None:
        raise ValueError(f'mask PNG of {len(data)} bytes does not decode')
    if mask.ndim != 2 or mask.dtype != np.uint8:
        raise ValueError(f'mask PNG decodes to {mask.shape} {mask.dtype}, expected mono8')
    return mask


def mask_topic_and_type(png: bool) -> tuple[Any, str]:
    """Return the message class and topic of the mask: PNG CompressedImage or raw Image."""
    return (CompressedImage, TRUTH_MARKER_MASK_COMPRESSED_TOPIC) if png \
        else (Image, TRUTH_MARKER_MASK_TOPIC)


def mask_message(mask: NDArray[np.uint8], header: Any, png: bool
                 ) -> Image | CompressedImage:
    """Return the mask as the message to publish, with a std_msgs/Header (the image's)."""
    if png:
        return CompressedImage(header=header, format=MASK_PNG_FORMAT,
                               data=encode_mask_png(mask))
    msg = Image(header=header, height=mask.shape[0], width=mask.shape[1], encoding='mono8',
                is_bigendian=0, step=mask.shape[1])
    msg.data = mask.tobytes()
    return msg
