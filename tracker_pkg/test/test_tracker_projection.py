"""Unit tests of the projections and the calibration file (write, read back, errors)."""
from ament_index_python.packages import get_package_share_directory
import numpy as np
import pytest
from tracker_pkg.core.projection import (Calibration, load_calibration, paper_position_m,
                                         PaperCalibration, pinhole_position_m, quadratic,
                                         save_calibration, screen_plane_cm)
from tracker_pkg.errors import CalibrationError

K = np.array([[415.7, 0.0, 319.5], [0.0, 415.7, 239.5], [0.0, 0.0, 1.0]])


def test_pinhole_back_projects_at_the_working_depth():
    x, y, z = pinhole_position_m(K, 319.5 + 41.57, 239.5 - 83.14, 0.1)
    assert (x, y, z) == pytest.approx((0.01, -0.02, 0.1), abs=1e-9)


def test_paper_chain_scale_then_quadratic():
    assert screen_plane_cm(100.0, 200.0) == pytest.approx((2.45, 4.9))
    identity = PaperCalibration()
    assert paper_position_m(100.0, 200.0, identity, 0.12) == pytest.approx((0.0245, 0.049, 0.12))
    cal = PaperCalibration(cm_per_px=0.01, x_coeffs=(1.0, 2.0, 0.5), y_coeffs=(0.0, -1.0, 0.0))
    x, y, z = paper_position_m(100.0, 300.0, cal, 0.1)
    assert x == pytest.approx((1.0 + 2.0 * 1.0 + 0.5 * 1.0) / 100.0)
    assert y == pytest.approx(-3.0 / 100.0)
    assert quadratic((1.0, 0.0, 1.0), [0.0, 2.0]).tolist() == [1.0, 5.0]


def test_calibration_round_trip(tmp_path):
    cal = Calibration(depth_m=0.123, paper=PaperCalibration(0.03, (0.1, 1.1, 0.01),
                                                            (-0.2, 0.9, -0.02)))
    path = tmp_path / 'cal.yaml'
    save_calibration(path, cal, extra={'fit': {'r2': 0.99}})
    assert load_calibration(path) == cal
    assert 'r2' in path.read_text()


def test_calibration_defaults_when_keys_are_missing(tmp_path):
    path = tmp_path / 'cal.yaml'
    path.write_text('format: tracker_calibration/1\n')
    assert load_calibration(path) == Calibration()


def test_shipped_calibration_file_loads():
    path = f'{get_package_share_directory("tracker_pkg")}/config/paper_calibration.yaml'
    cal = load_calibration(path)
    assert cal.paper.cm_per_px == pytest.approx(0.0245)


@pytest.mark.parametrize('text, words', [
    ('format: other/1\n', 'format'),
    ('[1, 2]\n', 'mapping'),
    ('format: tracker_calibration/1\ndepth_m: -1\n', 'depth_m'),
    ('format: tracker_calibration/1\ndepth_m: .nan\n', 'depth_m'),
    ('format: tracker_calibration/1\npaper: {x_coeffs: [1, 2]}\n', 'x_coeffs'),
    ('format: tracker_calibration/1\npaper: {y_coeffs: [1, a, 2]}\n', 'y_coeffs'),
    ('format: tracker_calibration/1\npaper: {bogus: 1}\n', 'bogus'),
    ('format: tracker_calibration/1\npaper: {cm_per_px: 0}\n', 'cm_per_px'),
    ('format: [unclosed\n', 'YAML'),
])
def test_bad_calibration_files_name_the_problem(tmp_path, text, words):
    path = tmp_path / 'cal.yaml'
    path.write_text(text)
    with pytest.raises(CalibrationError, match=words):
        load_calibration(path)


def test_missing_calibration_file(tmp_path):
    with pytest.raises(CalibrationError, match='not found'):
        load_calibration(tmp_path / 'nope.yaml')
