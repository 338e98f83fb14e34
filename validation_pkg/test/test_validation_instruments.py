"""Several instruments' scores: identity swaps, pooled R^2 and the block, on hand-made series."""
from __future__ import annotations

import numpy as np
from validation_pkg.scoring.evaluate import MatchedSeries
from validation_pkg.scoring.instruments import (count_swaps, instruments_block, report_section,
                                                truth_track, TruthTrack)
from validation_pkg.scoring.metrics import r2_percent

T0 = 5_000_000_000
DT = 33_333_333


def _track(uv) -> TruthTrack:
    uv = np.asarray(uv, dtype=np.float64)
    return TruthTrack(t_ns=T0 + DT * np.arange(len(uv)), uv=uv)


def test_an_estimate_on_the_others_truth_and_off_its_own_is_a_swap():
    own = _track([[100.0, 100.0]] * 6)
    other = _track([[200.0, 100.0]] * 5 + [[104.0, 100.0]])
    t = own.t_ns
    est = np.array([[101.0, 100.0],     # on its own truth
                    [199.0, 101.0],     # on the other's, 99 px off its own: a swap
                    [150.0, 100.0],     # on neither: wrong, not a swap
                    [209.0, 100.0],     # 9 px from the other's: a swap
                    [211.0, 100.0],     # 11 px: not on the other's
                    [104.0, 100.0]])    # on both (the centres are 4 px apart): not a swap
    assert list(count_swaps(t, est, own, other)) == [t[1], t[3]]
    # Radius: what lies on a truth is within radius_px of its centre.
    assert list(count_swaps(t, est, own, other, radius_px=12.0)) == [t[1], t[3], t[4]]


def test_no_truth_of_the_other_no_swap_no_own_truth_judged_on_the_other():
    own = _track([[100.0, 100.0]] * 2)
    other = TruthTrack(t_ns=np.array([T0 + DT], np.int64), uv=np.array([[300.0, 100.0]]))
    t = T0 + DT * np.arange(3)
    est = np.array([[300.0, 100.0], [300.0, 100.0], [300.0, 100.0]])
    # Frame 0: the other has no truth (no swap); frame 1: a swap; frame 2: neither truth.
    assert list(count_swaps(t, est, own, other)) == [t[1]]
    # A stamp 2 ms off finds no truth within the 1 ms tolerance.
    assert count_swaps(t + 2_000_000, est, own, other).size == 0


def _series(truth_uv, est_uv, truth_angle, est_angle, lost=()) -> MatchedSeries:
    """Return a scored series: every truth frame, the estimate on all but the lost ones."""
    truth_uv = np.asarray(truth_uv, dtype=np.float64)
    n = len(truth_uv)
    keep = np.array([i not in lost for i in range(n)])
    t_ns = T0 + DT * np.arange(n)
    t_s = (t_ns - T0) / 1e9
    zeros = np.zeros((n, 3))
    return MatchedSeries(
        t_ns=t_ns[keep], t_s=t_s[keep], truth_uv=truth_uv[keep],
        est_uv=np.asarray(est_uv, dtype=np.float64)[keep],
        truth_angle=np.asarray(truth_angle, dtype=np.float64)[keep],
        est_angle=np.asarray(est_angle, dtype=np.float64)[keep],
        truth_xyz=zeros[keep], est_xyz=zeros[keep], truth_rot=np.zeros((keep.sum(), 3, 3)),
        lateral_mm=np.zeros((keep.sum(), 2)), lost_t_s=t_s[~keep], truth_all_t_s=t_s,
        truth_all_uv=truth_uv, truth_all_angle=np.asarray(truth_angle, dtype=np.float64),
        matched_in_truth_all=np.nonzero(keep)[0])


def test_truth_track_recovers_the_stamps_when_the_first_frame_is_lost():
    s = _series([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]], np.zeros((3, 2)), [0, 1, 2], [0, 1, 2],
                lost=(0,))
    track = truth_track(s)
    assert list(track.t_ns) == [T0, T0 + DT, T0 + 2 * DT]
    assert np.array_equal(track.uv, s.truth_all_uv)


def test_block_counts_each_direction_and_pools_the_r2():
    n = 8
    a_truth = np.stack([100.0 + 10 * np.arange(n), np.full(n, 200.0)], axis=1)
    b_truth = np.stack([400.0 - 10 * np.arange(n), np.full(n, 260.0)], axis=1)
    a_est = a_truth + [0.5, -0.5]
    a_est[5] = b_truth[5]                       # PSM1's estimate on PSM2's band once
    b_est = b_truth - [0.5, 0.0]
    a_ang, b_ang = 10.0 + np.arange(n), -50.0 - 2 * np.arange(n)
    a = _series(a_truth, a_est, a_ang, a_ang + 0.2)
    b = _series(b_truth, b_est, b_ang, b_ang - 0.1, lost=(2, 3))
    det = {'false_detections_hidden': 1, 'missed_visible': 2, 'frames': {'visible': 6},
           'accuracy_by_visibility': {'visible': {'r2_percent': {'x': 99.0}}}}
    scores = [{'r2_percent': {'x': 1.0}, 'detection': det, 'rmse': {'position_px': 0.7}},
              {'r2_percent': {'x': 2.0}, 'detection': dict(det, missed_visible=0),
               'rmse': {}}]
    block = instruments_block(['PSM1', 'PSM2'], scores, [a, b], ['out', 'out/PSM2'])
    swaps = block['identity_swaps']
    assert swaps['PSM1_on_PSM2'] == 1 and swaps['PSM2_on_PSM1'] == 0 and swaps['total'] == 1
    assert swaps['PSM1_on_PSM2_first_stamps_ns'] == [T0 + 5 * DT]
    assert block['per_instrument']['PSM1']['r2_percent_visible'] == {'x': 99.0}
    assert block['false_detections_hidden_total'] == 2 and block['missed_visible_total'] == 2
    pooled = block['together']['r2_percent']
    expect_x = r2_percent(np.concatenate([a.truth_uv[:, 0], b.truth_uv[:, 0]]),
                          np.concatenate([a.est_uv[:, 0], b.est_uv[:, 0]]))
    assert pooled['x'] == expect_x and block['together']['frames_matched'] == n + n - 2
    text = '\n'.join(report_section(block))
    assert '| PSM2 |' in text and 'Identity swaps: 1 (PSM1 on PSM2: 1, PSM2 on PSM1: 0)' in text
