"""
JPEG camera images as image_transport's `compressed` transport sends them; no rclpy here.

For constrained links (a 100 Mbit/s cable cannot carry 640x480 rgb8 at 30 Hz: 221 Mbit/s),
sim_node's `image_transport: compressed` publishes `sensor_msgs/CompressedImage` on the
image topic + `/compressed` with the `format` string image_transport's compressed plugin
writes for an rgb8 source (`rgb8; jpeg compressed bgr8`): JPEG data of the image in BGR
order, which `cv2.imdecode` returns as it is.
"""
from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

IMAGE_TRANSPORTS = ('raw', 'compressed')
JPEG_FORMAT = 'rgb8; jpeg compressed bgr8'
DEFAULT_JPEG_QUALITY = 90


def encode_jpeg(rgb: NDArray[np.uint8], quality: int = DEFAULT_JPEG_QUALITY) -> bytes:
    """
    Return the JPEG bytes of an rgb8 image (H x W x 3), as image_transport encodes them.

    :raises ValueError: not an H x W x 3 uint8 image, or the encoder refused it.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f'expected an H x W x 3 uint8 image, got {rgb.shape} {rgb.dtype}')
    ok, data = cv2.imencode('.jpg', cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                            [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError('the JPEG encoder refused the image')
    return data.tobytes()
