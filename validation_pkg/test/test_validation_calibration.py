"""Calibration: least squares recovers known coefficients; the file round-trips to the tracker."""
from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from tracker_pkg.core.image_geometry import CM_PER_PIXEL
from tracker_pkg.core.projection import load_calibration
from validation_pkg.calibration.fit import (fit_paper_calibration, fit_quadratic,
                                            paper_truth_rotation_deg, read_rotation_coeffs,
                                            write_calibration_file)
from validation_pkg.calibration.from_bag import calibrate_from_bag
from validation_pkg.errors import CalibrationFitError
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag


def test_fit_quadratic_recovers_known_coefficients() -> None:
    rng = np.random.default_rng(11)
    x = rng.uniform(0.0, 15.0, 80)
    coeffs = (-3.2, 1.7, 0.045)
    fit = fit_quadratic(x, coeffs[0] + coeffs[1] * x + coeffs[2] * x * x)
    np.testing.assert_allclose(fit.coeffs, coeffs, rtol=1e-9, atol=1e-9)
    assert fit.rmse < 1e-9 and fit.samples == 80
    noisy = fit_quadratic(x, coeffs[0] + coeffs[1] * x + coeffs[2] * x * x
                          + rng.normal(0.0, 0.1, x.size))
    assert noisy.rmse == pytest.approx(0.1, rel=0.3)


def test_fit_quadratic_refuses_too_few_or_degenerate_samples() -> None:
    with pytest.raises(CalibrationFitError, match='at least'):
        fit_quadratic([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    with pytest.raises(CalibrationFitError, match='do not vary'):
        fit_quadratic([1.0] * 10, np.arange(10.0))


def test_paper_fit_recovers_the_chain_of_synthetic_samples() -> None:
    rng = np.random.default_rng(3)
    n = 60
    uv = rng.uniform([50, 40], [600, 440], (n, 2))
    sp = uv * CM_PER_PIXEL
    a, b, c = (1.0, 0.3, 0.01), (-2.0, 0.8, -0.02), (4.0, 0.9, 0.0005)
    gp = np.stack([a[0] + a[1] * sp[:, 0] + a[2] * sp[:, 0] ** 2,
                   b[0] + b[1] * sp[:, 1] + b[2] * sp[:, 1] ** 2], axis=1)
    xyz = np.column_stack([gp / 100.0, rng.uniform(0.1, 0.2, n)])
    # Rotations about z: the raw truth rotation is the angle of the x axis.
    theta = rng.uniform(0.2, 2.9, n)
    rot = np.stack([[[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]]
                    for t in theta])
    raw = paper_truth_rotation_deg(rot)
    image_angle = -(c[0] + c[1] * raw + c[2] * raw ** 2)     # sign is dropped (paper angle)
    fit = fit_paper_calibration(uv, xyz, rot, image_angle)
    np.testing.assert_allclose(fit.x.coeffs, a, atol=1e-9)
    np.testing.assert_allclose(fit.y.coeffs, b, atol=1e-9)
    np.testing.assert_allclose(fit.rotation.coeffs, c, atol=1e-7)
    assert fit.depth_m == pytest.approx(np.median(xyz[:, 2]))


def test_calibrate_from_bag_at_constant_depth_recovers_the_pinhole(tmp_path: Path) -> None:
    spec = SyntheticSpec(frames=80, depth_m=0.14, depth_amplitude_m=0.0)
    truth = write_synthetic_bag(tmp_path / 'bag', spec)
    fit = calibrate_from_bag(tmp_path / 'bag', 'truth', show_progress=False)
    k, z = truth.k_matrix, 0.14
    # x_cm = (u - cx) / fx * z * 100 with u = SP / 0.0245: a line in SP.
    expected_x = (-k[0, 2] * z * 100 / k[0, 0], z * 100 / (k[0, 0] * CM_PER_PIXEL), 0.0)
    np.testing.assert_allclose(fit.x.coeffs, expected_x, atol=1e-9)
    assert fit.depth_m == pytest.approx(z) and fit.source == 'truth'
    auto = calibrate_from_bag(tmp_path / 'bag', 'auto', show_progress=False)
    assert auto.source == 'estimate'
    np.testing.assert_allclose(auto.x.coeffs, expected_x, atol=1e-9)


def test_written_file_is_read_by_the_tracker(tmp_path: Path) -> None:
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=60, pixel_noise_px=0.5))
    fit = calibrate_from_bag(tmp_path / 'bag', show_progress=False)
    out = tmp_path / 'cfg' / 'paper_calibration.yaml'
    write_calibration_file(out, fit, str(tmp_path / 'bag'))
    cal = load_calibration(out)
    assert cal.depth_m == pytest.approx(fit.depth_m)
    np.testing.assert_allclose(cal.paper.x_coeffs, fit.x.coeffs)
    np.testing.assert_allclose(cal.paper.y_coeffs, fit.y.coeffs)
    np.testing.assert_allclose(read_rotation_coeffs(out), fit.rotation.coeffs)


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'validation_pkg.calibration.calibrate_cli', *args],
        env=os.environ.copy(), capture_output=True, text=True, timeout=120)


def test_cli_writes_file_and_prints_residuals(tmp_path: Path) -> None:
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=60, pixel_noise_px=0.5))
    proc = _run(str(tmp_path / 'bag'), '--out', str(tmp_path / 'cal.yaml'))
    assert proc.returncode == 0, proc.stderr
    assert 'residual RMSE' in proc.stdout and (tmp_path / 'cal.yaml').is_file()


@pytest.mark.parametrize('make, fragment', [
    ('missing', 'does not exist'),
    ('no_truth', 'no truth pose topic'),
    ('not_a_bag', 'not a rosbag2 bag'),
])
def test_cli_errors_are_one_line(tmp_path: Path, make: str, fragment: str) -> None:
    bag = tmp_path / 'bag'
    if make == 'no_truth':
        write_synthetic_bag(bag, SyntheticSpec(frames=20, write_truth=False))
    elif make == 'not_a_bag':
        bag.mkdir()
    proc = _run(str(bag), '--out', str(tmp_path / 'cal.yaml'))
    assert proc.returncode == 1 and 'Traceback' not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0]
    assert not (tmp_path / 'cal.yaml').exists()
