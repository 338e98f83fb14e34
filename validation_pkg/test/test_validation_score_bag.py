"""score_bag on synthetic recordings written with BagWriter: known answers and outputs."""
from __future__ import annotations

import json
from pathlib import Path

from bag_pkg.reader import BagReader
import numpy as np
import pytest
from tracker_pkg.core.image_geometry import unwrap_angle_deg
from validation_pkg.errors import ScoringError
from validation_pkg.scoring import format_table3, score_bag, ScoreOptions
from validation_pkg.scoring.bag_input import read_scoring_inputs
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

FAST = ScoreOptions(plots=False, show_progress=False)


def _expected_r2(truth: np.ndarray, est: np.ndarray) -> float:
    keep = np.isfinite(est)
    y, f = truth[keep], est[keep]
    return 100.0 * (1.0 - np.sum((f - y) ** 2) / np.sum((y - y.mean()) ** 2))


def test_write_then_read_returns_what_was_written(tmp_path: Path) -> None:
    spec = SyntheticSpec(frames=50, pixel_noise_px=1.0, lost_frames=[3, 4])
    truth = write_synthetic_bag(tmp_path / 'bag', spec)
    inputs = read_scoring_inputs(tmp_path / 'bag', show_progress=False)
    np.testing.assert_array_equal(inputs.truth.t_ns, truth.t_ns)
    np.testing.assert_allclose(inputs.truth.xyz_m, truth.truth_xyz_m)
    np.testing.assert_allclose(inputs.k_matrix, truth.k_matrix)
    assert inputs.image_size == (640, 480)
    assert inputs.image_count == 50 and len(inputs.estimate) == 48
    assert inputs.warnings == [] and not inputs.truncated


def test_bag_without_images_counts_frames_by_camera_info(tmp_path: Path) -> None:
    # What retrack_bag writes: the camera info of every frame, the images left out.
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=40, image_payload_size=None,
                                                        lost_frames=[5]))
    inputs = read_scoring_inputs(tmp_path / 'bag', show_progress=False)
    assert inputs.image_count == 40
    assert any('counts the /ECM/camera/camera_info messages' in w for w in inputs.warnings)


def test_perfect_estimate_scores_100(tmp_path: Path) -> None:
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=120))
    s = score_bag(tmp_path / 'bag', None, FAST).scores
    for key in ('x', 'y', 'angle', 'overall'):
        assert s['r2_percent'][key] == pytest.approx(100.0, abs=1e-8)
        assert s['r2_velocity_percent'][key] == pytest.approx(100.0, abs=1e-6)
        # The paper's chain maps pixels to cm by one quadratic per axis: with the depth
        # varying, perspective is not quite quadratic, so even a perfect tracker loses a little.
        assert 99.0 < s['paper_chain']['r2_percent'][key] <= 100.0
    assert s['rmse']['x_px'] < 1e-9 and s['rmse']['angle_deg'] < 1e-9
    assert s['rmse']['position_mm'] < 1e-9 and s['rmse']['position_3d_mm'] < 1e-9
    assert s['frames'] == {'images': 120, 'estimates': 120, 'truth': 120, 'matched': 120,
                           'truth_without_estimate': 0, 'estimates_without_truth': 0,
                           'lost_images': 0, 'gaps': 0}


def test_offset_and_noise_give_the_r2_of_the_formula(tmp_path: Path) -> None:
    spec = SyntheticSpec(frames=200, seed=5, pixel_offset_px=(3.0, -2.0), pixel_noise_px=1.5,
                         angle_offset_deg=2.0, angle_noise_deg=1.0, estimate_depth_m=0.12)
    truth = write_synthetic_bag(tmp_path / 'bag', spec)
    s = score_bag(tmp_path / 'bag', None, FAST).scores
    exp_x = _expected_r2(truth.truth_uv[:, 0], truth.est_uv[:, 0])
    exp_y = _expected_r2(truth.truth_uv[:, 1], truth.est_uv[:, 1])
    y = unwrap_angle_deg(truth.truth_angle_deg)
    exp_a = _expected_r2(y, y + (truth.est_angle_deg - truth.truth_angle_deg))
    assert s['r2_percent']['x'] == pytest.approx(exp_x, abs=1e-6)
    assert s['r2_percent']['y'] == pytest.approx(exp_y, abs=1e-6)
    assert s['r2_percent']['angle'] == pytest.approx(exp_a, abs=1e-6)
    assert s['r2_percent']['overall'] == pytest.approx((exp_x + exp_y + exp_a) / 3, abs=1e-6)
    assert exp_x < 99.99 and exp_a < 99.99          # the offsets matter: the test can fail
    dx = truth.est_uv[:, 0] - truth.truth_uv[:, 0]
    assert s['rmse']['x_px'] == pytest.approx(np.sqrt(np.mean(dx ** 2)), rel=1e-9)
    assert s['max_abs_error']['x_px'] == pytest.approx(np.abs(dx).max(), rel=1e-9)
    assert s['mean_abs_error']['angle_deg'] == pytest.approx(
        np.mean(np.abs(truth.est_angle_deg - truth.truth_angle_deg)), rel=1e-6)
    # 3D error includes the tracker's wrong depth; the lateral error at the truth's depth not.
    assert s['rmse']['position_3d_mm'] > s['rmse']['position_mm'] > 0.0


def test_angle_crossing_180_scores_as_if_it_did_not(tmp_path: Path) -> None:
    spec = SyntheticSpec(frames=150, angle_turns=2.0, angle_offset_deg=1.0)
    truth = write_synthetic_bag(tmp_path / 'bag', spec)
    assert np.abs(np.diff(truth.truth_angle_deg)).max() > 300.0   # it does wrap
    s = score_bag(tmp_path / 'bag', None, FAST).scores
    y = unwrap_angle_deg(truth.truth_angle_deg)
    expected = 100.0 * (1.0 - y.size * 1.0 / np.sum((y - y.mean()) ** 2))
    assert s['r2_percent']['angle'] == pytest.approx(expected, abs=1e-6)
    assert s['rmse']['angle_deg'] == pytest.approx(1.0, abs=1e-9)
    assert s['max_abs_error']['angle_deg'] == pytest.approx(1.0, abs=1e-9)


def test_lost_frames_are_counted_not_fatal(tmp_path: Path) -> None:
    lost = list(range(40, 55)) + [90]
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=150, lost_frames=lost))
    result = score_bag(tmp_path / 'bag', tmp_path / 'out', ScoreOptions(show_progress=False))
    f = result.scores['frames']
    assert f['images'] == 150 and f['estimates'] == 150 - len(lost)
    assert f['matched'] == 150 - len(lost) and f['truth_without_estimate'] == len(lost)
    assert f['gaps'] == 2 and f['lost_images'] == len(lost)
    assert result.scores['r2_percent']['overall'] == pytest.approx(100.0, abs=1e-8)
    assert result.scores['r2_acceleration_percent']['x'] == pytest.approx(100.0, abs=1e-4)
    assert (tmp_path / 'out' / 'plot_x.png').stat().st_size > 10_000


def test_tolerance_matching_for_offset_stamps(tmp_path: Path) -> None:
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=60,
                                                        estimate_stamp_offset_ns=2_000_000))
    with pytest.raises(ScoringError, match='no estimate stamp matches a truth stamp exactly'):
        score_bag(tmp_path / 'bag', None, FAST)
    opts = ScoreOptions(match_tolerance_ms=5.0, plots=False, show_progress=False)
    s = score_bag(tmp_path / 'bag', None, opts).scores
    assert s['frames']['matched'] == 60


def test_latency_from_recorded_times(tmp_path: Path) -> None:
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=40, latency_ms=7.0))
    lat = score_bag(tmp_path / 'bag', None, FAST).scores['latency']
    assert lat['stamp_to_estimate_log_ms']['median'] == pytest.approx(7.0)
    # The synthetic truth is logged 2 ms after its stamp.
    assert lat['truth_log_to_estimate_log_ms']['p95'] == pytest.approx(5.0)


def test_outputs_score_json_report_and_table(tmp_path: Path) -> None:
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=90, pixel_noise_px=1.0,
                                                        lost_frames=[10, 11]))
    result = score_bag(tmp_path / 'bag', tmp_path / 'out', ScoreOptions(show_progress=False))
    data = json.loads((tmp_path / 'out' / 'score.json').read_text())
    for group, keys in (('r2_percent', ('x', 'y', 'angle', 'overall')),
                        ('r2_velocity_percent', ('x', 'y')),
                        ('r2_acceleration_percent', ('x', 'y')),
                        ('rmse', ('x_px', 'y_px', 'angle_deg', 'position_mm')),
                        ('frames', ('images', 'estimates', 'truth', 'matched'))):
        for key in keys:
            assert isinstance(data[group][key], (int, float)), (group, key)
    assert data['r2_percent']['x'] == pytest.approx(result.scores['r2_percent']['x'])
    report = (tmp_path / 'out' / 'report.md').read_text()
    assert '93.86' in report and '![plot_angle](plot_angle.png)' in report
    for name in ('plot_x.png', 'plot_y.png', 'plot_angle.png', 'plot_image_plane.png'):
        assert (tmp_path / 'out' / name).read_bytes()[:4] == b'\x89PNG'
    table = format_table3(result.scores)
    assert 'X position' in table and '91.36' in table
    assert f'{result.scores["r2_percent"]["overall"]:.2f}' in table


def test_scoring_reads_only_the_needed_chunks(tmp_path: Path) -> None:
    spec = SyntheticSpec(frames=120, image_payload_size=(320, 240))
    write_synthetic_bag(tmp_path / 'bag', spec)
    needed = ['/ECM/camera/camera_info', '/PSM1/truth/marker_pose', '/PSM1/tracker/marker_pose']
    with BagReader(tmp_path / 'bag') as reader:
        assert reader.chunk_count(needed) < reader.chunk_count(None)


def test_report_shows_the_paper_chain_before_and_after_calibration(tmp_path: Path) -> None:
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=120, pixel_noise_px=0.3))
    result = score_bag(tmp_path / 'bag', tmp_path / 'out', FAST)
    before = result.scores['paper_chain_before_calibration']['r2_percent']
    after = result.scores['paper_chain']['r2_percent']
    # Without the fit, the screen plane's corner origin and scale do not match the camera frame.
    assert after['x'] > 99.0 and before['x'] < after['x'] - 10.0
    assert after['overall'] > before['overall']
    report = (tmp_path / 'out' / 'report.md').read_text()
    assert 'before calibration' in report and 'after calibration' in report


def _r2_by_hand(y: np.ndarray, f: np.ndarray) -> float:
    # Eq. 33 written out: 100 (1 - sum (f - y)^2 / sum (y - mean y)^2).
    mean_y = sum(y) / len(y)
    return 100.0 * (1.0 - sum((f - y) ** 2) / sum((y - mean_y) ** 2))


def _central_differences(t_s: np.ndarray, y: np.ndarray) -> np.ndarray:
    # Uniform spacing: (y[i+1] - y[i-1]) / 2 dt inside, one-sided first differences at the ends.
    dt = t_s[1] - t_s[0]
    assert np.allclose(np.diff(t_s), dt)
    d = np.empty_like(y)
    d[1:-1] = (y[2:] - y[:-2]) / (2.0 * dt)
    d[0], d[-1] = (y[1] - y[0]) / dt, (y[-1] - y[-2]) / dt
    return d


def test_score_json_numbers_equal_a_hand_computation(tmp_path: Path) -> None:
    # Every number below is computed here from the written series (truth positions, the
    # camera matrix, the estimate's pixels), without the scorer's projection, matching,
    # derivative or metric code; score.json is read back from disk.
    spec = SyntheticSpec(frames=150, seed=11, pixel_offset_px=(1.5, -0.5), pixel_noise_px=0.8,
                         angle_offset_deg=0.5, angle_noise_deg=0.4, angle_turns=0.4)
    written = write_synthetic_bag(tmp_path / 'bag', spec)
    score_bag(tmp_path / 'bag', tmp_path / 'out', FAST)
    data = json.loads((tmp_path / 'out' / 'score.json').read_text())
    (fx, _, cx), (_, fy, cy), _ = spec.k_matrix
    x_m, y_m, z_m = written.truth_xyz_m.T
    truth_u, truth_v = fx * x_m / z_m + cx, fy * y_m / z_m + cy
    est_u, est_v = written.est_uv.T
    t_s = (written.t_ns - written.t_ns[0]) * 1e-9
    assert data['r2_percent']['x'] == pytest.approx(_r2_by_hand(truth_u, est_u), abs=1e-6)
    assert data['r2_percent']['y'] == pytest.approx(_r2_by_hand(truth_v, est_v), abs=1e-6)
    for axis, truth_px, est_px in (('x', truth_u, est_u), ('y', truth_v, est_v)):
        v_truth, v_est = _central_differences(t_s, truth_px), _central_differences(t_s, est_px)
        a_truth = _central_differences(t_s, v_truth)
        a_est = _central_differences(t_s, v_est)
        assert data['r2_velocity_percent'][axis] == pytest.approx(
            _r2_by_hand(v_truth, v_est), abs=1e-6)
        assert data['r2_acceleration_percent'][axis] == pytest.approx(
            _r2_by_hand(a_truth, a_est), abs=1e-6)
    # Noise of 0.8 px per frame at 30 Hz: the velocity R^2 is well below the position's and
    # the acceleration's far below (the test can tell the three apart).
    assert data['r2_velocity_percent']['x'] < data['r2_percent']['x'] - 1.0
    assert data['r2_acceleration_percent']['x'] < data['r2_velocity_percent']['x'] - 1.0
    # RMSE in pixels and of the lateral error in mm (the estimate's pixel at the truth's depth).
    du, dv = est_u - truth_u, est_v - truth_v
    assert data['rmse']['x_px'] == pytest.approx(np.sqrt(np.mean(du ** 2)), rel=1e-9)
    assert data['rmse']['y_px'] == pytest.approx(np.sqrt(np.mean(dv ** 2)), rel=1e-9)
    assert data['rmse']['position_px'] == pytest.approx(np.sqrt(np.mean(du ** 2 + dv ** 2)),
                                                        rel=1e-9)
    lateral_mm = np.hypot(du / fx * z_m, dv / fy * z_m) * 1000.0
    assert data['rmse']['position_mm'] == pytest.approx(np.sqrt(np.mean(lateral_mm ** 2)),
                                                        rel=1e-9)
    # The angle error is the written offset plus noise, never near the wrap here.
    d_angle = written.est_angle_deg - written.truth_angle_deg
    assert np.abs(d_angle).max() < 10.0
    assert data['rmse']['angle_deg'] == pytest.approx(np.sqrt(np.mean(d_angle ** 2)), rel=1e-9)
    assert data['frames']['matched'] == 150
