"""Detection scores on hand-made series with known answers."""
import math

import numpy as np
import pytest
from validation_pkg.scoring.detection import (detection_scores, DetectionThresholds,
                                              frame_detections, HIDDEN, longest_run, PARTIAL,
                                              reacquisitions, SOURCE_MASK, SOURCE_PROJECTION,
                                              visibility_from_counts, visibility_from_projection,
                                              VISIBLE, worst_frames)

V, P, H = VISIBLE, PARTIAL, HIDDEN


def test_visibility_from_mask_counts_follows_the_stated_thresholds():
    classes, fraction = visibility_from_counts(
        [100, 50, 49, 1, 0, 0, 0], [0, 50, 51, 99, 100, 0, 0])
    assert classes.tolist() == [V, V, P, P, H, H, H]
    assert fraction[:5] == pytest.approx([1.0, 0.5, 0.49, 0.01, 0.0])
    assert math.isnan(fraction[5])  # empty footprint: the band is out of view


def test_visibility_threshold_is_a_parameter():
    classes, _ = visibility_from_counts([70, 80], [30, 20], DetectionThresholds(
        visible_fraction_min=0.8))
    assert classes.tolist() == [P, V]


def test_visibility_from_projection_is_inside_the_image():
    uv = [[0.0, 0.0], [639.4, 479.4], [639.6, 10.0], [-0.6, 10.0], [10.0, 480.0],
          [np.nan, np.nan]]
    assert visibility_from_projection(uv, (640, 480)).tolist() == [V, V, H, H, H, H]


def _series(visibility, errors_px, angle_errors_deg=None):
    """Frames on a line; an estimate off by errors_px in x (None: no estimate)."""
    n = len(visibility)
    truth_uv = np.stack([np.arange(n) * 3.0 + 100.0, np.arange(n) * 2.0 + 50.0], axis=1)
    truth_angle = np.linspace(-30.0, 60.0, n)
    est_uv = np.full((n, 2), np.nan)
    est_angle = np.full(n, np.nan)
    angle_errors_deg = angle_errors_deg or [0.0] * n
    for i, (err, aerr) in enumerate(zip(errors_px, angle_errors_deg)):
        if err is not None:
            est_uv[i] = truth_uv[i] + [err, 0.0]
            est_angle[i] = truth_angle[i] + aerr
    return frame_detections(np.arange(n) * 33_000_000, visibility, truth_uv, est_uv,
                            truth_angle, est_angle, SOURCE_MASK)


def test_counts_precision_recall_false_and_wrong_detections():
    vis = [V, V, V, V, H, H, H, P, V, V]
    err = [0.0, 5.0, 12.0, None, None, 0.0, 3.0, 20.0, 1.0, 10.0]
    d = _series(vis, err)
    assert d.correct.tolist() == [True, True, False, False, False, False, False, False, True,
                                  True]
    s = detection_scores(d, frame_period_s=1 / 30)
    assert s['frames'] == {'total': 10, 'visible': 6, 'partial': 1, 'hidden': 3,
                           'with_estimate': 8, 'correct': 4, 'without_image': 0}
    # 4 correct of 8 estimates; 4 correct of 6 visible frames.
    assert s['precision_percent'] == pytest.approx(50.0)
    assert s['recall_percent'] == pytest.approx(100.0 * 4 / 6)
    assert s['false_detections_hidden'] == 2      # estimates on hidden frames, however close
    assert s['wrong_detections_visible'] == 1     # 12 px off
    assert s['wrong_detections_partial'] == 1     # 20 px off
    assert s['missed_visible'] == 1
    assert s['longest_lost_run_frames'] == 2      # frames 2 and 3
    assert s['reacquisition']['returns'] == 1
    assert s['reacquisition']['frames'] == [0]    # frame 8, the first visible one, is correct
    assert s['visibility_source'] == SOURCE_MASK
    assert s['thresholds']['correct_px'] == 10.0


def test_longest_run():
    assert longest_run([]) == 0
    assert longest_run([False, False]) == 0
    assert longest_run([True, False, True, True, True, False, True, True]) == 3
    assert longest_run([True] * 5) == 5


def test_reacquisition_counts_frames_from_the_return_to_the_first_correct_estimate():
    vis = [V, H, H, P, V, V, V, V, H, V, V, H, H]
    ok = [1, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0]
    # Return at 4 (after the partial frame 3), correct at 6: 2 frames. Return at 9: never
    # right before the band is hidden again. A recording that starts visible is no return.
    assert reacquisitions(vis, np.asarray(ok, bool)) == [2, None]
    vis2 = [H, H, V, V, V]
    assert reacquisitions(vis2, np.asarray([0, 0, 0, 0, 1], bool)) == [2]
    assert reacquisitions([V, V], np.asarray([0, 0], bool)) == []


def test_reacquisition_block_in_the_scores():
    vis = [V, H, H, V, V, V, H, V]
    err = [0.0, None, None, None, 30.0, 0.0, None, None]
    s = detection_scores(_series(vis, err), frame_period_s=0.04)
    r = s['reacquisition']
    assert r['frames'] == [2, None]
    assert (r['returns'], r['never'], r['frames_max']) == (2, 1, 2)
    assert r['seconds_max'] == pytest.approx(0.08)


def test_flips_are_angle_errors_over_90_degrees_circular():
    vis = [V] * 6
    d = _series(vis, [0.0] * 6, [0.0, 89.0, 91.0, 180.0, -170.0, 270.0])
    # 270 is -90 circular: not a flip; -170 is a flip.
    assert d.angle_error_deg == pytest.approx([0.0, 89.0, 91.0, 180.0, 170.0, 90.0])
    s = detection_scores(d)
    assert s['flips'] == 3 and s['flips_visible'] == 3


def test_accuracy_is_split_by_visibility():
    vis = [V, V, V, V, P, P, P, H, H, H]
    err = [0.0, 0.0, 0.0, 0.0, 3.0, -3.0, 3.0, None, None, None]
    s = detection_scores(_series(vis, err))
    acc = s['accuracy_by_visibility']
    assert acc['visible']['frames'] == 4
    assert acc['visible']['r2_percent']['x'] == pytest.approx(100.0)
    assert acc['visible']['rmse']['position_px'] == pytest.approx(0.0)
    assert acc['partial']['frames'] == 3
    assert acc['partial']['rmse']['position_px'] == pytest.approx(3.0)
    # x truth 112, 115, 118: variance sum 18; squared errors 27: R^2 = 100 (1 - 27 / 18).
    assert acc['partial']['r2_percent']['x'] == pytest.approx(-50.0)
    assert acc['hidden']['frames'] == 0
    assert math.isnan(acc['hidden']['rmse']['position_px'])


def test_no_estimates_at_all():
    s = detection_scores(_series([V, V, H], [None, None, None]))
    assert math.isnan(s['precision_percent'])
    assert s['recall_percent'] == 0.0
    assert s['longest_lost_run_frames'] == 2 and s['missed_visible'] == 2


def test_worst_frames_rank_false_detections_and_misses_first_and_are_spread():
    vis = [V] * 20 + [H] * 5
    err = [0.5] * 20 + [None] * 5
    err[3], err[4], err[12] = 40.0, 35.0, None
    err[22] = 0.0  # a false detection on a hidden frame
    d = _series(vis, err)
    picked = worst_frames(d, count=3, min_spacing=5)
    assert set(picked[:2]) == {12, 22}
    assert picked[2] == 3   # 4 is too close to 3
    assert worst_frames(d, count=10, min_spacing=1)[:5] == sorted(
        worst_frames(d, count=10, min_spacing=1)[:5], key=lambda i: -(
            1000 if i in (12, 22) else d.error_px[i]))


def test_projection_source_is_flagged():
    d = frame_detections([0, 1], [V, V], [[1.0, 1.0], [2.0, 2.0]], [[1.0, 1.0], [np.nan] * 2],
                         [0.0, 0.0], [0.0, np.nan], SOURCE_PROJECTION)
    assert detection_scores(d)['visibility_source'] == SOURCE_PROJECTION


def test_false_detections_on_hidden_frames_are_split_by_the_trackers_status():
    vis = [V, H, H, H, V]
    d = _series(vis, [0.0, 0.0, 0.0, None, 0.0])
    d.status = np.asarray(['tracked', 'predicted', 'tracked', 'lost', 'tracked'])
    s = detection_scores(d)
    assert s['false_detections_hidden'] == 2
    assert s['false_detections_hidden_predicted'] == 1
    assert s['false_detections_hidden_tracked'] == 1
    assert s['estimates_predicted'] == 1
    # Without a status topic the split is unknown, not zero.
    assert detection_scores(_series(vis, [0.0] * 5))['false_detections_hidden_predicted'] is None


# Frames 1, 3 and 7 have no status: the tracker never processed them.
PROCESSED_VIS = [V, V, V, V, V, V, H, V, V, V]
PROCESSED_ERR = [0.0, None, 0.0, None, None, 12.0, None, None, None, 0.0]
PROCESSED_STATUS = ['tracked', '', 'tracked', '', 'lost', 'tracked', 'lost', '', 'lost',
                    'tracked']


def test_frames_without_a_status_are_not_processed_and_left_out_of_the_method_scores():
    d = _series(PROCESSED_VIS, PROCESSED_ERR)
    d.status = np.asarray(PROCESSED_STATUS)
    assert d.processed.tolist() == [s != '' for s in PROCESSED_STATUS]
    s = detection_scores(d)
    assert s['not_processed'] == 3 and 'never processed' in s['not_processed_note']
    # Processed visible frames 0, 2, 4, 5, 8, 9: correct 0, 2, 9.
    assert s['recall_percent'] == pytest.approx(50.0)
    # Over every visible frame (0-5, 7-9): 3 correct of 9.
    assert s['recall_end_to_end_percent'] == pytest.approx(100.0 * 3 / 9)
    # 4 estimates (0, 2, 5, 9), 3 correct.
    assert s['precision_percent'] == pytest.approx(75.0)
    assert s['missed_visible'] == 2                # 4 and 8; not 1, 3, 7
    assert s['wrong_detections_visible'] == 1      # 5, 12 px off
    # Processed lost frames 4, 5 (then 6 hidden, 8): a run of 2; over every frame 3-5 is 3.
    assert s['longest_lost_run_frames'] == 2
    # The frame counts stay over every frame.
    assert s['frames']['total'] == 10 and s['frames']['visible'] == 9
    # Misses of the method only: 4 and 8 first, then the 12 px error at 5.
    assert worst_frames(d, count=10, min_spacing=1) == [4, 8, 5]


def test_without_a_status_topic_every_frame_counts_as_processed():
    s = detection_scores(_series(PROCESSED_VIS, PROCESSED_ERR))
    assert s['not_processed'] is None
    assert s['recall_percent'] == pytest.approx(100.0 * 3 / 9)
    assert s['recall_end_to_end_percent'] == s['recall_percent']
    assert s['missed_visible'] == 5                # 1, 3, 4, 7, 8
    assert s['longest_lost_run_frames'] == 3       # 3, 4, 5
    assert worst_frames(_series(PROCESSED_VIS, PROCESSED_ERR), count=10,
                        min_spacing=1) == [1, 3, 4, 7, 8, 5]


def test_a_frame_not_processed_neither_extends_nor_ends_a_lost_run():
    d = _series([V] * 5, [None, None, None, None, 0.0])
    d.status = np.asarray(['lost', '', 'lost', 'lost', 'tracked'])
    s = detection_scores(d)
    assert s['longest_lost_run_frames'] == 3 and s['missed_visible'] == 3
    assert s['not_processed'] == 1 and s['recall_percent'] == pytest.approx(25.0)
    assert s['recall_end_to_end_percent'] == pytest.approx(20.0)
    # Every frame processed: the two recalls agree and nothing is left out.
    d.status = np.asarray(['lost'] * 4 + ['tracked'])
    s = detection_scores(d)
    assert s['not_processed'] == 0 and s['longest_lost_run_frames'] == 4
    assert s['recall_percent'] == s['recall_end_to_end_percent'] == pytest.approx(20.0)
