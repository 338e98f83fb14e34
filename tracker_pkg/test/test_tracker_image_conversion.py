"""Image and camera-info conversion: supported encodings, every other one, malformed data."""
import math

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, Image
from tracker_pkg.errors import CameraInfoError, ImageFormatError
from tracker_pkg.image_conversion import (ALL_ENCODINGS, camera_info_matrix, camera_matrix_from_k,
                                          fill_image_msg, image_msg_to_rgb, image_to_rgb,
                                          rgb_to_encoding, SUPPORTED_ENCODINGS)


def _rgb(h=6, w=5, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize('encoding', SUPPORTED_ENCODINGS)
def test_supported_encodings_round_trip_to_the_same_rgb(encoding):
    rgb = _rgb()
    msg = fill_image_msg(Image(), rgb, encoding)
    assert msg.encoding == encoding and msg.step * msg.height == len(msg.data)
    assert np.array_equal(image_msg_to_rgb(msg), rgb)


def test_padded_rows_are_skipped():
    rgb = _rgb(4, 3)
    step = 3 * 3 + 7
    rows = np.zeros((4, step), np.uint8)
    rows[:, :9] = rgb.reshape(4, 9)
    assert np.array_equal(image_to_rgb(4, 3, 'rgb8', step, rows.tobytes()), rgb)


@pytest.mark.parametrize('encoding', sorted(set(ALL_ENCODINGS) - set(SUPPORTED_ENCODINGS)))
def test_every_other_encoding_is_rejected_by_name(encoding):
    with pytest.raises(ImageFormatError, match=f"unsupported image encoding '{encoding}'"):
        image_to_rgb(2, 2, encoding, 12, bytes(24))


def test_all_encodings_list_is_complete():
    assert len(ALL_ENCODINGS) == len(set(ALL_ENCODINGS)) == 10 + 7 * 4 + 8 + 6
    assert {'mono8', 'bayer_rggb8', '32FC1', 'nv21', 'yuv422_yuy2'} <= set(ALL_ENCODINGS)


@pytest.mark.parametrize('args, words', [
    ((2, 2, 'jpeg', 6, bytes(12)), "unknown image encoding 'jpeg'"),
    ((2, 2, '', 6, bytes(12)), "unknown image encoding ''"),
    ((0, 2, 'rgb8', 6, b''), 'zero size'),
    ((2, 0, 'rgb8', 0, b''), 'zero size'),
    ((2, 2, 'rgb8', 5, bytes(10)), 'step 5 is shorter'),
    ((2, 2, 'rgb8', 6, bytes(11)), 'has 11 bytes, expected'),
    ((2, 2, 'rgb8', 6, bytes(13)), 'has 13 bytes, expected'),
    ((2, 2, 'rgba8', 6, bytes(12)), 'step 6 is shorter'),
    ((100000, 2, 'rgb8', 6, bytes(12)), 'too large'),
    ((10000, 10000, 'rgb8', 30000, bytes(12)), 'too large'),
    ((2, 2, 'rgb8', 6, [0] * 12), 'not a byte buffer'),
])
def test_malformed_images_give_clear_errors(args, words):
    with pytest.raises(ImageFormatError, match=words):
        image_to_rgb(*args)


def test_encoding_rejects_bad_arrays():
    with pytest.raises(ImageFormatError):
        rgb_to_encoding(np.zeros((2, 2), np.uint8))
    with pytest.raises(ImageFormatError):
        rgb_to_encoding(_rgb(), 'mono8')


def _info(k):
    msg = CameraInfo()
    msg.k = k
    return msg


def test_camera_matrix_checks():
    good = [415.7, 0.0, 319.5, 0.0, 415.7, 239.5, 0.0, 0.0, 1.0]
    assert camera_info_matrix(_info(good))[0, 0] == pytest.approx(415.7)
    with pytest.raises(CameraInfoError, match='missing'):
        camera_info_matrix(None)
    with pytest.raises(CameraInfoError, match='NaN'):
        camera_info_matrix(_info([math.nan] + good[1:]))
    with pytest.raises(CameraInfoError, match='NaN'):
        camera_matrix_from_k(good[:4] + [math.inf] + good[5:])
    with pytest.raises(CameraInfoError, match='focal'):
        camera_info_matrix(_info([0.0] + good[1:]))       # an all-zero K (uncalibrated)
    with pytest.raises(CameraInfoError, match='focal'):
        camera_matrix_from_k(good[:4] + [-1.0] + good[5:])
    with pytest.raises(CameraInfoError, match='9'):
        camera_matrix_from_k(good[:8])
    with pytest.raises(CameraInfoError, match='last row'):
        camera_matrix_from_k(good[:8] + [0.0])
