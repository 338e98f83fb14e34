"""Lens distortion: D read from the camera info's CDR, positions mapped to the ideal image."""
import cv2
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo
from tracker_pkg.cdr_messages import camera_info_d_from_cdr, camera_info_k_from_cdr
from tracker_pkg.core.projection import pinhole_position_m
from tracker_pkg.core.tracker import Tracker, TrackerConfig

K = np.array([[415.7, 0.0, 319.5], [0.0, 415.7, 239.5], [0.0, 0.0, 1.0]])
D = (-0.35, 0.12, 0.001, -0.001, 0.0)


def test_distortion_is_read_from_the_cdr():
    info = CameraInfo()
    info.header.frame_id = 'ECM_camera_optical'
    info.distortion_model = 'plumb_bob'
    info.d = list(D)
    info.k = [float(v) for v in K.ravel()]
    data = serialize_message(info)
    model, d = camera_info_d_from_cdr(data)
    assert model == 'plumb_bob' and d == pytest.approx(D)
    assert camera_info_k_from_cdr(data) == pytest.approx(tuple(K.ravel()))
    info.d = []
    assert camera_info_d_from_cdr(serialize_message(info)) == ('plumb_bob', ())


def test_positions_are_taken_in_the_ideal_image():
    tracker = Tracker(TrackerConfig(), K)
    tracker.set_distortion('plumb_bob', D)
    assert tracker.distorted
    ideal = np.array([[520.0, 400.0]])
    ray = np.linalg.inv(K) @ np.array([ideal[0, 0], ideal[0, 1], 1.0])
    seen, _ = cv2.projectPoints(ray.reshape(1, 1, 3), np.zeros(3), np.zeros(3), K,
                                np.array(D))
    seen = seen.reshape(2)
    assert np.hypot(*(seen - ideal[0])) > 20.0  # a strong barrel near the corner
    xyz = tracker.position_m(float(seen[0]), float(seen[1]), 0.1)
    # OpenCV's iterative undistortion: measured 3e-6 m off at 0.1 m (0.012 px).
    assert xyz == pytest.approx(pinhole_position_m(K, 520.0, 400.0, 0.1), abs=1e-5)
    # Already ideal: taken as is.
    assert tracker.position_m(520.0, 400.0, 0.1, ideal=True) == pytest.approx(
        pinhole_position_m(K, 520.0, 400.0, 0.1))
    # Zeros or an unknown model: no distortion.
    tracker.set_distortion('plumb_bob', (0.0,) * 5)
    assert not tracker.distorted
    tracker.set_distortion('equidistant', D[:4])
    assert not tracker.distorted
