"""The tracker reads image_transport's compressed images (JPEG of an rgb8 source)."""
import cv2
import numpy as np
import pytest
from sim_pkg.compressed_image import encode_jpeg, JPEG_FORMAT
from tracker_pkg.compressed_image import decode_compressed
from tracker_pkg.core.synthetic_scene import render_scene, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig
from tracker_pkg.errors import ImageFormatError

FLAT = TrackerConfig(centre_model='centroid')


def test_jpeg_of_the_sim_tracks_where_the_raw_frame_does():
    rng = np.random.default_rng(3)
    tracker = Tracker(FLAT)
    for i in range(10):
        centre = (float(rng.uniform(150, 490)), float(rng.uniform(120, 360)))
        angle_deg = float(rng.uniform(-170, 170))
        rgb = render_scene(SyntheticScene(center_px=centre, angle_deg=angle_deg, noise_std=2.0,
                                          seed=i))
        raw = tracker.track(rgb)
        decoded = decode_compressed(JPEG_FORMAT, encode_jpeg(rgb, 90))
        assert decoded.shape == rgb.shape and decoded.dtype == np.uint8
        jpeg = tracker.track(decoded)
        assert raw.found and jpeg.found
        # JPEG at quality 90 (about 23 KB a frame instead of 900 KB) moves the band's
        # centroid by 0.22 px and its angle by 0.37 deg at most here (measured).
        assert np.hypot(*(np.array(jpeg.centroid_px) - raw.centroid_px)) < 0.3
        assert abs(jpeg.angle_deg - raw.angle_deg) < 0.5


def test_channel_order_is_kept():
    rgb = np.zeros((16, 16, 3), np.uint8)
    rgb[..., 0] = 200  # red
    decoded = decode_compressed(JPEG_FORMAT, encode_jpeg(rgb, 95))
    assert decoded[..., 0].mean() > 190 and decoded[..., 2].mean() < 10


def test_png_of_other_drivers_is_read():
    rgb = (np.arange(16 * 16 * 3) % 251).astype(np.uint8).reshape(16, 16, 3)
    ok, png = cv2.imencode('.png', cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    assert np.array_equal(decode_compressed('bgr8; png compressed bgr8', png.tobytes()), rgb)


@pytest.mark.parametrize('fmt, data, message', [
    ('rgb8; tiff compressed', b'x', 'only jpeg and png'),
    ('mono8; jpeg compressed mono8', b'x', 'mono image'),
    (JPEG_FORMAT, b'not a jpeg', 'does not decode'),
])
def test_unreadable_images_are_refused(fmt, data, message):
    with pytest.raises(ImageFormatError, match=message):
        decode_compressed(fmt, data)


def test_encoder_refuses_a_non_rgb_image():
    with pytest.raises(ValueError, match='H x W x 3 uint8'):
        encode_jpeg(np.zeros((4, 4), np.uint8))
