"""Unit tests of the project's angle, projection and unit conventions."""
import math

import numpy as np
import pytest
from tracker_pkg.core import image_geometry as ig


@pytest.mark.parametrize('d, expected', [
    ((0.0, 1.0), 0.0), ((-1.0, 0.0), 90.0), ((1.0, 0.0), -90.0), ((0.0, -1.0), 180.0),
    ((-1.0, 1.0), 45.0), ((1.0, -1.0), -135.0),
])
def test_direction_to_angle(d, expected):
    assert ig.direction_to_angle_deg(*d) == pytest.approx(expected)


def test_angle_direction_round_trip():
    for a in np.linspace(-179.0, 180.0, 73):
        dx, dy = ig.angle_deg_to_direction(a)
        assert ig.direction_to_angle_deg(dx, dy) == pytest.approx(a)


def test_paper_angle_is_absolute_signed_angle():
    rng = np.random.default_rng(1)
    for dx, dy in rng.normal(size=(200, 2)):
        assert ig.paper_angle_deg(dx, dy) == pytest.approx(abs(ig.direction_to_angle_deg(dx, dy)))


def test_zero_direction_rejected():
    with pytest.raises(ValueError):
        ig.direction_to_angle_deg(0.0, 0.0)
    with pytest.raises(ValueError):
        ig.paper_angle_deg(0.0, 0.0)


def test_wrap_and_difference():
    assert ig.wrap_angle_deg(180.0) == 180.0
    assert ig.wrap_angle_deg(-180.0) == 180.0
    assert ig.wrap_angle_deg(540.0) == 180.0
    assert ig.wrap_angle_deg(-190.0) == pytest.approx(170.0)
    assert ig.angle_difference_deg(179.0, -179.0) == pytest.approx(-2.0)
    assert ig.angle_difference_deg(-179.0, 179.0) == pytest.approx(2.0)


def test_unwrap_makes_series_continuous():
    truth = np.linspace(0.0, 720.0, 200)
    wrapped = ig.wrap_angle_deg(truth)
    assert np.allclose(ig.unwrap_angle_deg(wrapped), truth)


def test_quaternion_of_angle_is_z_rotation():
    for a in (-170.0, -45.0, 0.0, 30.0, 135.0, 180.0):
        q = ig.angle_deg_to_quat_wxyz(a)
        r = ig.quat_wxyz_to_matrix(q)
        # The rotated +y axis, seen in the image, points along the angle's direction.
        assert np.allclose(r[:2, 1], ig.angle_deg_to_direction(a))
        assert ig.wrap_angle_deg(ig.quat_wxyz_to_angle_deg(q)) == pytest.approx(
            ig.wrap_angle_deg(a))


def test_matrix_quaternion_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(100):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        assert np.allclose(ig.matrix_to_quat_wxyz(ig.quat_wxyz_to_matrix(q)), q, atol=1e-12)


def test_projection_round_trip():
    k = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
    uv = ig.project_points(k, [0.01, -0.02, 0.2])
    assert uv == pytest.approx([319.5 + 25.0, 239.5 - 50.0])
    assert ig.back_project_pixel(k, *uv, 0.2) == pytest.approx([0.01, -0.02, 0.2])
    many = ig.project_points(k, [[0.0, 0.0, 1.0], [0.1, 0.1, 1.0]])
    assert many.shape == (2, 2)


def test_axis_image_angle():
    k = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
    assert ig.axis_image_angle_deg(k, [0, 0, 0.2], [0, 1, 0]) == pytest.approx(0.0)
    assert ig.axis_image_angle_deg(k, [0, 0, 0.2], [1, 0, 0]) == pytest.approx(-90.0)
    assert ig.axis_image_angle_deg(k, [0, 0, 0.2], [-1, 1, 0]) == pytest.approx(45.0)


def test_units():
    assert ig.pixels_to_cm(100) == pytest.approx(2.45)
    assert ig.m_to_cm(0.5) == pytest.approx(50.0)
    assert ig.m_to_mm(0.5) == pytest.approx(500.0)
    assert math.isclose(ig.CM_PER_PIXEL, 0.0245)
