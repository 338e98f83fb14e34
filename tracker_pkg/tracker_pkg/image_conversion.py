"""
sensor_msgs/Image <-> numpy, and the checks of images and camera infos, without rclpy.

The functions take the messages' fields (or any object with them), so they serve the node,
the offline re-tracker (which parses the CDR itself) and the tests alike. Supported encodings:
rgb8, bgr8, rgba8 and bgra8, all turned into the same RGB array; every other encoding of
sensor_msgs/image_encodings is rejected by name, and so is a malformed image.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import cv2
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.errors import CameraInfoError, ImageFormatError

# Channels of the supported encodings and the OpenCV conversion to RGB (None: already RGB).
_SUPPORTED = {
    'rgb8': (3, None),
    'bgr8': (3, cv2.COLOR_BGR2RGB),
    'rgba8': (4, cv2.COLOR_RGBA2RGB),
    'bgra8': (4, cv2.COLOR_BGRA2RGB),
}
SUPPORTED_ENCODINGS = tuple(_SUPPORTED)

# Every encoding string of sensor_msgs/image_encodings.hpp (ROS 2 Jazzy).
_TYPED = tuple(f'{bits}{kind}C{n}' for bits, kind in (
    ('8', 'U'), ('8', 'S'), ('16', 'U'), ('16', 'S'), ('32', 'S'), ('32', 'F'), ('64', 'F'))
    for n in (1, 2, 3, 4))
ALL_ENCODINGS = (
    'rgb8', 'rgba8', 'rgb16', 'rgba16', 'bgr8', 'bgra8', 'bgr16', 'bgra16', 'mono8', 'mono16',
    *_TYPED,
    'bayer_rggb8', 'bayer_bggr8', 'bayer_gbrg8', 'bayer_grbg8',
    'bayer_rggb16', 'bayer_bggr16', 'bayer_gbrg16', 'bayer_grbg16',
    'yuv422', 'yuv422_yuy2', 'uyvy', 'yuyv', 'nv21', 'nv24',
)

# Largest accepted image side and size: far above any endoscope, small enough to never
# allocate gigabytes for a corrupted header.
MAX_SIDE_PX = 16384
MAX_BYTES = 256 * 1024 * 1024


def check_image_header(height: int, width: int, encoding: str, step: int,
                       data_len: int) -> int:
    """
    Check an image's header against its data size and return the bytes per pixel.

    :raises ImageFormatError: unsupported or unknown encoding, zero or huge size, a step
        shorter than a row, data of a length other than step * height.
    """
    if encoding not in _SUPPORTED:
        supported = ', '.join(SUPPORTED_ENCODINGS)
        if encoding in ALL_ENCODINGS:
            raise ImageFormatError(f'unsupported image encoding {encoding!r} '
                                   f'(supported: {supported})')
        raise ImageFormatError(f'unknown image encoding {encoding!r} (supported: {supported})')
    if height <= 0 or width <= 0:
        raise ImageFormatError(f'image of zero size: {width}x{height}')
    if height > MAX_SIDE_PX or width > MAX_SIDE_PX:
        raise ImageFormatError(f'image too large: {width}x{height} (at most {MAX_SIDE_PX} '
                               f'px a side)')
    channels = _SUPPORTED[encoding][0]
    row = width * channels
    if step < row:
        raise ImageFormatError(f'step {step} is shorter than a row of {width} {encoding} '
                               f'pixels ({row} bytes)')
    if step * height > MAX_BYTES:
        raise ImageFormatError(f'image too large: step {step} x height {height} bytes')
    if data_len != step * height:
        raise ImageFormatError(f'image data has {data_len} bytes, expected step * height = '
                               f'{step} * {height} = {step * height}')
    return channels


def image_to_rgb(height: int, width: int, encoding: str, step: int,
                 data: bytes | bytearray | memoryview | Any) -> NDArray[np.uint8]:
    """
    Return an image's pixels as an RGB array (height, width, 3), uint8.

    rgb8 data is returned as a (read-only) view of data without a copy; the other encodings
    are converted. Padding at the end of each row (step > row) is skipped.

    :raises ImageFormatError: see check_image_header.
    """
    try:
        buf = np.frombuffer(data, np.uint8)
    except (TypeError, ValueError):
        raise ImageFormatError(f'image data is not a byte buffer: {type(data).__name__}') from None
    channels = check_image_header(int(height), int(width), str(encoding), int(step), buf.size)
    rows = buf.reshape(height, step)
    pixels = rows[:, :width * channels].reshape(height, width, channels)
    code = _SUPPORTED[encoding][1]
    if code is None:
        return pixels
    return cv2.cvtColor(pixels, code)


def image_msg_to_rgb(msg: Any) -> NDArray[np.uint8]:
    """Return the RGB array of a sensor_msgs/Image (or any object with its fields)."""
    return image_to_rgb(msg.height, msg.width, msg.encoding, msg.step, msg.data)


def rgb_to_encoding(rgb: NDArray[np.uint8], encoding: str = 'rgb8') -> tuple[int, bytes]:
    """
    Encode an RGB array in one of the supported encodings.

    :returns: (step, data bytes), rows without padding.
    """
    if encoding not in _SUPPORTED:
        raise ImageFormatError(f'cannot encode {encoding!r} (supported: '
                               f'{", ".join(SUPPORTED_ENCODINGS)})')
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ImageFormatError(f'expected an RGB uint8 array (H, W, 3), got {rgb.dtype} '
                               f'{rgb.shape}')
    codes = {'rgb8': None, 'bgr8': cv2.COLOR_RGB2BGR, 'rgba8': cv2.COLOR_RGB2RGBA,
             'bgra8': cv2.COLOR_RGB2BGRA}
    code = codes[encoding]
    out = np.ascontiguousarray(rgb) if code is None else cv2.cvtColor(rgb, code)
    return out.shape[1] * out.shape[2], out.tobytes()


def fill_image_msg(msg: Any, rgb: NDArray[np.uint8], encoding: str = 'rgb8') -> Any:
    """Fill a sensor_msgs/Image's height, width, encoding, step and data from an RGB array."""
    step, data = rgb_to_encoding(rgb, encoding)
    msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = step
    msg.data = data
    return msg


def camera_matrix_from_k(k: Sequence[float] | None) -> NDArray[np.float64]:
    """
    Return the 3x3 camera matrix of a CameraInfo's k (9 numbers, row-major), checked.

    :raises CameraInfoError: missing, wrong length, NaN or infinite values, zero or negative
        focal lengths.
    """
    if k is None:
        raise CameraInfoError('camera info missing: no intrinsics')
    values = np.asarray(list(k), dtype=np.float64)
    if values.size != 9:
        raise CameraInfoError(f'camera info k has {values.size} values, expected 9')
    if not np.all(np.isfinite(values)):
        raise CameraInfoError(f'camera info k has NaN or infinite values: {values.tolist()}')
    km = values.reshape(3, 3)
    fx, fy = km[0, 0], km[1, 1]
    if fx <= 0.0 or fy <= 0.0:
        raise CameraInfoError(f'camera info focal lengths must be > 0, got fx={fx:g}, '
                              f'fy={fy:g}')
    if not math.isclose(km[2, 2], 1.0) or km[2, 0] != 0.0 or km[2, 1] != 0.0:
        raise CameraInfoError(f'camera info k last row must be [0, 0, 1], got '
                              f'{km[2].tolist()}')
    return km


def camera_info_matrix(msg: Any) -> NDArray[np.float64]:
    """Return the checked camera matrix of a sensor_msgs/CameraInfo (or None: missing)."""
    if msg is None:
        raise CameraInfoError('camera info missing: none received yet')
    return camera_matrix_from_k(msg.k)
