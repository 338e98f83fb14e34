"""The visibility mask on the wire: raw mono8 or lossless PNG, and the messages sim_node sends."""
from common_pkg.contract import TRUTH_MARKER_MASK_COMPRESSED_TOPIC, TRUTH_MARKER_MASK_TOPIC
import cv2
import numpy as np
import pytest
from sensor_msgs.msg import CompressedImage, Image
from sim_pkg.marker_mask import HIDDEN, VISIBLE
from sim_pkg.mask_transport import (decode_mask_png, encode_mask_png, mask_message,
                                    MASK_PNG_FORMAT, mask_topic_and_type)


def _band_mask() -> np.ndarray:
    """Return a 640x480 mask like a rendered one: a tilted band, partly hidden (~1 %)."""
    mask = np.zeros((480, 640), dtype=np.uint8)
    box = cv2.boxPoints(((300.0, 250.0), (120.0, 28.0), 35.0)).astype(np.int32)
    cv2.fillPoly(mask, [box], HIDDEN)
    visible = mask.copy()
    visible[:, 310:] = 0
    mask[visible == HIDDEN] = VISIBLE
    return mask


def test_png_is_lossless_and_a_single_datagram():
    mask = _band_mask()
    assert {0, HIDDEN, VISIBLE} == set(np.unique(mask).tolist())
    data = encode_mask_png(mask)
    # 300 KB raw; measured 2.36 KB here (a tilted box over 1.1 % of the image) and 1.76 KB
    # for a rendered suture mask: at most two 1400-byte datagrams, where the raw mask is 220
    assert len(data) < 2 * 1400
    assert np.array_equal(decode_mask_png(data), mask)


def test_png_refuses_what_is_not_a_mono8_mask():
    with pytest.raises(ValueError, match='H x W uint8'):
        encode_mask_png(np.zeros((4, 4, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match='does not decode'):
        decode_mask_png(b'not a png')
    ok, colour = cv2.imencode('.png', np.zeros((4, 4, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match='expected mono8'):
        decode_mask_png(colour.tobytes())


def test_messages_raw_and_png():
    mask = _band_mask()
    header = Image().header  # a std_msgs/Header
    header.frame_id = 'ECM_camera_optical'
    header.stamp.sec, header.stamp.nanosec = 3, 33
    assert mask_topic_and_type(False) == (Image, TRUTH_MARKER_MASK_TOPIC)
    assert mask_topic_and_type(True) == (CompressedImage, TRUTH_MARKER_MASK_COMPRESSED_TOPIC)
    assert TRUTH_MARKER_MASK_COMPRESSED_TOPIC == TRUTH_MARKER_MASK_TOPIC + '/compressed'
    raw = mask_message(mask, header, False)
    assert (raw.height, raw.width, raw.encoding, raw.step) == (480, 640, 'mono8', 640)
    assert bytes(raw.data) == mask.tobytes() and raw.header == header
    png = mask_message(mask, header, True)
    assert png.format == MASK_PNG_FORMAT == 'mono8; png compressed'
    assert png.header == header
    assert np.array_equal(decode_mask_png(bytes(png.data)), mask)
