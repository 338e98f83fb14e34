"""
Decode image_transport's `compressed` images (sensor_msgs/CompressedImage); no rclpy here.

The tracker's `image_transport: compressed` subscribes to the image topic + `/compressed`.
A JPEG or PNG of a colour source (image_transport's format `rgb8; jpeg compressed bgr8`, or
a bare `jpeg` / `png` from other drivers) is decoded with `cv2.imdecode` to BGR and returned
as rgb8, what the tracker's core takes.
"""
from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.errors import ImageFormatError

IMAGE_TRANSPORTS = ('raw', 'compressed')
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
