"""The detection block of score.json and report.md from recordings with and without a mask."""
import json
import math
from pathlib import Path

import numpy as np
import pytest
from validation_pkg.scoring.evaluate import ScoreOptions
from validation_pkg.scoring.score import score_bag
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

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
