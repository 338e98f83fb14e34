"""The detection block of score.json and report.md from recordings with and without a mask."""
import json
import math
from pathlib import Path

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from common_pkg.contract import TRACKER_STATUS_TOPIC
import numpy as np
import pytest
from tracker_pkg.cdr_messages import diagnostic_status_cdr
from tracker_pkg.estimate_messages import LEVELS, STATUS_KEYS, STATUS_NAME
from validation_pkg.scoring.evaluate import ScoreOptions
from validation_pkg.scoring.score import score_bag
from validation_pkg.scoring.synthetic import make_series, SyntheticSpec, write_synthetic_bag

FRAMES = 60
OPTIONS = ScoreOptions(plots=False, show_progress=False)


def _fractions():
    # Frames 0-29 fully visible, 30-34 a quarter visible, 35-44 hidden behind something,
    # 45-49 out of view (empty footprint), 50-59 visible again.
    f = np.ones(FRAMES)
    f[30:35] = 0.25
    f[35:45] = 0.0
    f[45:50] = np.nan
    return f.tolist()


def test_mask_visibility_and_detection_counts(tmp_path: Path):
    # Lost while hidden (35-49) except 3 hallucinations (36, 40, 47); the band is found again
    # two frames after it returns at 50.
    lost = [i for i in range(35, 52) if i not in (36, 40, 47)]
    spec = SyntheticSpec(frames=FRAMES, lost_frames=lost, mask_visible_fraction=_fractions())
    write_synthetic_bag(tmp_path / 'bag', spec)
    result = score_bag(tmp_path / 'bag', tmp_path / 'out', OPTIONS)
    det = result.scores['detection']
    assert det['visibility_source'] == 'mask'
    assert det['frames'] == {'total': 60, 'visible': 40, 'partial': 5, 'hidden': 15,
                             'with_estimate': 46, 'correct': 43, 'without_image': 0}
    assert det['false_detections_hidden'] == 3
    assert det['missed_visible'] == 2
    assert det['recall_percent'] == pytest.approx(100.0 * 38 / 40)
    assert det['precision_percent'] == pytest.approx(100.0 * 43 / 46)
    assert det['longest_lost_run_frames'] == 2
    assert det['reacquisition']['frames'] == [2]
    assert det['flips'] == 0
    saved = json.loads((tmp_path / 'out' / 'score.json').read_text())
    assert saved['detection']['false_detections_hidden'] == 3
    report = (tmp_path / 'out' / 'report.md').read_text()
    assert '## Detection' in report and 'Visibility from the visibility mask' in report


def test_without_a_mask_visibility_comes_from_the_projection(tmp_path: Path):
    spec = SyntheticSpec(frames=FRAMES, pixel_offset_px=(12.0, 0.0))
    truth = write_synthetic_bag(tmp_path / 'bag', spec)
    det = score_bag(tmp_path / 'bag', None, OPTIONS).scores['detection']
    assert det['visibility_source'] == 'projection'
    inside = np.sum((truth.truth_uv[:, 0] >= -0.5) & (truth.truth_uv[:, 0] < 639.5)
                    & (truth.truth_uv[:, 1] >= -0.5) & (truth.truth_uv[:, 1] < 479.5))
    assert det['frames']['visible'] == inside and det['frames']['partial'] == 0
    # Every estimate is 12 px off: all wrong, none correct.
    assert det['wrong_detections_visible'] == inside
    assert det['precision_percent'] == 0.0 and det['recall_percent'] == 0.0
    assert math.isclose(det['accuracy_by_visibility']['visible']['rmse']['position_px'], 12.0,
                        rel_tol=1e-6)


def test_angle_offset_beyond_90_degrees_counts_every_frame_as_a_flip(tmp_path: Path):
    spec = SyntheticSpec(frames=FRAMES, angle_offset_deg=180.0,
                         mask_visible_fraction=[1.0] * FRAMES)
    write_synthetic_bag(tmp_path / 'bag', spec)
    det = score_bag(tmp_path / 'bag', None, OPTIONS).scores['detection']
    assert det['flips'] == FRAMES and det['recall_percent'] == 100.0


def test_frames_the_camera_dropped_are_not_scored_as_misses(tmp_path: Path):
    dropped = [5, 6, 20]
    spec = SyntheticSpec(frames=FRAMES, lost_frames=dropped, dropped_frames=dropped,
                         mask_visible_fraction=[1.0] * FRAMES)
    write_synthetic_bag(tmp_path / 'bag', spec)
    det = score_bag(tmp_path / 'bag', None, OPTIONS).scores['detection']
    assert det['frames']['total'] == FRAMES - 3 and det['frames']['without_image'] == 3
    assert det['recall_percent'] == 100.0 and det['missed_visible'] == 0


def _with_status(plain: Path, out: Path, spec: SyntheticSpec, unprocessed: set[int]) -> Path:
    """Copy a synthetic bag with a tracker status per frame but the unprocessed ones."""
    series = make_series(spec)
    with BagReader(plain) as reader, BagWriter(out) as writer:
        for name, info in reader.topics.items():
            writer.add_topic(name, info.msg_type, info.offered_qos_profiles or None)
        writer.add_topic(TRACKER_STATUS_TOPIC, 'diagnostic_msgs/msg/DiagnosticStatus')
        for msg in reader.messages():
            writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)
        for i, t in enumerate(series.t_ns.tolist()):
            if i in unprocessed:
                continue
            word = 'lost' if math.isnan(series.est_uv[i, 0]) else 'tracked'
            values = [str(t), word, '1.0000', '1', ''] + ['nan'] * 13 + ['1', '0']
            writer.write(TRACKER_STATUS_TOPIC,
                         diagnostic_status_cdr(LEVELS[word], STATUS_NAME, word, 'PSM1',
                                               list(zip(STATUS_KEYS, values))), t + 5_000_000,
                         t + 5_000_000)
    return out


def test_frames_without_a_tracker_status_are_not_processed_not_missed(tmp_path: Path):
    # No estimate at 10, 11, 30 (never processed: no status) and at 40 (processed, lost).
    spec = SyntheticSpec(frames=FRAMES, lost_frames=[10, 11, 30, 40],
                         mask_visible_fraction=[1.0] * FRAMES)
    write_synthetic_bag(tmp_path / 'plain', spec)
    bag = _with_status(tmp_path / 'plain', tmp_path / 'bag', spec, {10, 11, 30})
    det = score_bag(bag, tmp_path / 'out', OPTIONS).scores['detection']
    assert det['not_processed'] == 3
    assert det['recall_percent'] == pytest.approx(100.0 * 56 / 57)
    assert det['recall_end_to_end_percent'] == pytest.approx(100.0 * 56 / 60)
    assert det['missed_visible'] == 1 and det['longest_lost_run_frames'] == 1
    assert det['precision_percent'] == 100.0
    report = (tmp_path / 'out' / 'report.md').read_text()
    assert '3 camera frames were not processed by the tracker' in report
    assert 'end to end): 93.33 %' in report
    # The same recording without the status topic: scored as before, every frame counts.
    plain = score_bag(tmp_path / 'plain', None, OPTIONS).scores['detection']
    assert plain['not_processed'] is None and plain['missed_visible'] == 4
    assert plain['recall_percent'] == plain['recall_end_to_end_percent'] == pytest.approx(
        100.0 * 56 / 60)
