"""The scorer's filtered block (status topic) and the paper's published preset, on a bag."""
from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from common_pkg.contract import TRACKER_STATUS_TOPIC
import numpy as np
import pytest
from tracker_pkg.cdr_messages import diagnostic_status_cdr
from tracker_pkg.core.estimator import Estimate
from tracker_pkg.core.motion_filter import FilterConfig, MotionFilter
from tracker_pkg.core.tracker import TrackResult
from tracker_pkg.estimate_messages import LEVELS, STATUS_NAME, status_values
from validation_pkg.scoring.paper_preset import preset_path
from validation_pkg.scoring.score import score_bag
from validation_pkg.scoring.synthetic import make_series, SyntheticSpec, write_synthetic_bag

SPEC = SyntheticSpec(frames=300, pixel_noise_px=0.6, angle_noise_deg=0.2, seed=3,
                     lost_frames=range(150, 160))


def _bag_with_status(tmp_path, with_status=True):
    plain = tmp_path / 'plain'
    write_synthetic_bag(plain, SPEC)
    out = tmp_path / 'with_status'
    series = make_series(SPEC)
    f = MotionFilter(FilterConfig(max_coast_frames=5))
    status = {}
    for t, uv, a in zip(series.t_ns, series.est_uv, series.est_angle_deg):
        z = None if np.isnan(uv[0]) else (float(uv[0]), float(uv[1]), float(a))
        est = f.step(int(t), z)
        e = Estimate(t_ns=int(t), raw=TrackResult(found=z is not None), filtered=est,
                     status=est.status, confidence=est.confidence, accepted=est.measured)
        status[int(t)] = diagnostic_status_cdr(LEVELS[e.status], STATUS_NAME, e.status, 'PSM1',
                                               status_values(e))
    with BagReader(plain) as reader, BagWriter(out) as writer:
        for name, info in reader.topics.items():
            writer.add_topic(name, info.msg_type, info.offered_qos_profiles or None)
        if with_status:
            writer.add_topic(TRACKER_STATUS_TOPIC, 'diagnostic_msgs/msg/DiagnosticStatus')
        for msg in reader.messages():
            writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)
        if with_status:
            for t, data in status.items():
                writer.write(TRACKER_STATUS_TOPIC, data, t, t)
    return out


def test_filtered_output_is_scored_beside_the_raw_one(tmp_path):
    result = score_bag(_bag_with_status(tmp_path), tmp_path / 'score')
    f = result.scores['filtered']
    assert f['evaluated']
    # 10 frames without a measurement: 5 coasted, then lost until the next measurement.
    assert f['status_counts'] == {'tracked': 290, 'predicted': 5, 'lost': 5}
    assert f['frames'] == 290
    # The filter smooths white noise: its position error is below the raw one's.
    assert f['rmse']['position_px'] < result.scores['rmse']['position_px']
    assert f['r2_percent']['x'] > 99.9 and f['r2_velocity_percent']['x'] > 90.0
    # Noise as the filter assumes it: a calibrated covariance (measured mean NEES 2.83).
    assert 2.0 < f['nees']['mean'] < 4.0
    assert f['nees']['within_chi2_95_percent'] > 85.0
    report = (tmp_path / 'score' / 'report.md').read_text()
    assert '## Raw and filtered output' in report and 'mean NEES' in report


def test_without_a_status_topic_the_block_says_why(tmp_path):
    result = score_bag(_bag_with_status(tmp_path, with_status=False))
    f = result.scores['filtered']
    assert not f['evaluated'] and TRACKER_STATUS_TOPIC in f['reason']


def test_the_paper_preset_is_scored_with_its_published_numbers(tmp_path):
    assert preset_path() is not None and preset_path().name == 'paper_published_calibration.yaml'
    result = score_bag(_bag_with_status(tmp_path), tmp_path / 'score')
    p = result.scores['paper_preset']
    assert p['evaluated']
    assert p['x_coeffs'] == [-0.0403, 0.7938, -0.0036]
    assert p['y_coeffs'] == [-0.4439, 0.0395, -0.0068]
    assert p['rotation_coeffs'] == [20.89, 2.8828, 0.0812]
    assert p['truth_offsets_m'] == [0.099, 0.043] and p['truth_scale'] == pytest.approx(0.01)
    # They describe another camera and frame: far from this recording's truth.
    assert p['r2_percent']['x'] < 0.0 and p['r2_percent']['y'] < 0.0
    report = (tmp_path / 'score' / 'report.md').read_text()
    assert "paper's published numbers" in report and 'do not transfer' in report
