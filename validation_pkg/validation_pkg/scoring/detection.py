"""
Detection scores: was the band seen, did the tracker say so, and was it right.

Pure numpy, one row per camera frame that has a truth pose and an image (in stamp order; a
frame the camera dropped is only counted, `frames.without_image`). Each frame is

- visible, partial or hidden, from the visibility truth: with the mask topic, the visible
  fraction is (pixels 255) / (pixels 255 + pixels 128) of the band's footprint; visible when
  it is >= `DetectionThresholds.visible_fraction_min` (0.5), hidden when the footprint is
  empty (the band is out of view) or nothing of it is visible, partial in between. Without a
  mask (older recordings) a frame is visible when the truth centre projects inside the image
  and hidden otherwise (no partial frames): `visibility_source` says which was used;
- with or without an estimate; an estimate is correct when the frame is not hidden and the
  estimate lies within `correct_px` (10 px) of the truth centre projected through K, wrong
  otherwise (every estimate on a hidden frame is a false detection).

With the tracker's status topic, each estimate is also known as measured ('tracked') or
coasted by its filter ('predicted'): the false detections on hidden frames are split by it.
The status topic also says which frames the tracker processed (one status per processed frame,
lost ones too): a frame without one never reached the method (its image was lost in transport
or dropped from the tracker's frame queue under load) and is counted as `not_processed`, left
out of recall's and precision's denominators, of the misses and of the lost runs;
`recall_end_to_end_percent` keeps the recall over every frame. Without a status topic every
frame counts as processed (`not_processed` is None, both recalls are the same).
From these: precision (correct estimates / estimates), recall (correct estimates on visible
frames / visible frames), false detections on hidden frames, wrong detections and misses on
visible frames, the longest run of lost frames (consecutive visible frames without a correct
estimate; a frame not processed neither extends nor ends a run), the frames to re-acquire the
band after it returns (from the first visible frame after a hidden one to the first correct
estimate, in camera frames, processed or not), the accuracy (R^2, RMSE) of the estimates on
visible, partial and hidden frames apart, and 180-degree flips (circular angle error over
`flip_deg`, 90 degrees).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tracker_pkg.core.image_geometry import angle_difference_deg
from validation_pkg.scoring.metrics import angle_series_for_r2, ErrorStats, r2_percent

# Visibility classes, per frame.
HIDDEN, PARTIAL, VISIBLE = 0, 1, 2
VISIBILITY_NAMES = {HIDDEN: 'hidden', PARTIAL: 'partial', VISIBLE: 'visible'}
SOURCE_MASK = 'mask'
SOURCE_PROJECTION = 'projection'


@dataclass(frozen=True)
class DetectionThresholds:
    """The stated thresholds of the detection scores."""

    visible_fraction_min: float = 0.5     # visible fraction of the footprint for 'visible'
    correct_px: float = 10.0              # estimate within this of the truth centre: correct
    flip_deg: float = 90.0                # circular angle error above this: a flip


@dataclass
class FrameDetections:
    """Per frame (truth frames in stamp order): visibility, estimate, errors."""

    t_ns: NDArray[np.int64]
    visibility: NDArray[np.int8]          # HIDDEN, PARTIAL or VISIBLE
    visible_fraction: NDArray[np.float64]  # NaN without a mask
    present: NDArray[np.bool_]            # an estimate with this frame's stamp
    correct: NDArray[np.bool_]            # present, not hidden, within correct_px
    error_px: NDArray[np.float64]         # |estimate - truth| in pixels, NaN: no estimate
    angle_error_deg: NDArray[np.float64]  # circular, NaN: no estimate or no truth angle
    truth_uv: NDArray[np.float64]         # (N, 2)
    est_uv: NDArray[np.float64]           # (N, 2), NaN: no estimate
    truth_angle_deg: NDArray[np.float64]
    est_angle_deg: NDArray[np.float64]
    source: str                           # SOURCE_MASK or SOURCE_PROJECTION
    # The tracker's own word per frame ('tracked', 'predicted', 'lost'; '' no status at the
    # frame's stamp: not processed); None when the recording has no status topic.
    status: NDArray[np.str_] | None = None
    # Truth frames left out because the camera published no image for them (dropped).
    frames_without_image: int = 0

    @property
    def processed(self) -> NDArray[np.bool_]:
        """Return per frame whether the tracker processed it (all True without a status)."""
        if self.status is None:
            return np.ones(self.visibility.shape, dtype=bool)
        return self.status != ''


def visibility_from_counts(visible_px: ArrayLike, occluded_px: ArrayLike,
                           thresholds: DetectionThresholds = DetectionThresholds()
                           ) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
    """
    Return the visibility class and visible fraction of frames from their mask pixel counts.

    :param visible_px: pixels of value 255 (band visible) per frame.
    :param occluded_px: pixels of value 128 (band behind something) per frame.
    :returns: (classes, fractions); the fraction is NaN where the footprint is empty.
    """
    vis = np.asarray(visible_px, dtype=np.float64)
    occ = np.asarray(occluded_px, dtype=np.float64)
    footprint = vis + occ
    with np.errstate(invalid='ignore', divide='ignore'):
        fraction = np.where(footprint > 0, vis / np.where(footprint > 0, footprint, 1.0),
                            np.nan)
    classes = np.full(vis.shape, PARTIAL, dtype=np.int8)
    classes[~(footprint > 0) | (vis <= 0)] = HIDDEN
    classes[(footprint > 0) & (fraction >= thresholds.visible_fraction_min)] = VISIBLE
    return classes, fraction


def visibility_from_projection(truth_uv: ArrayLike, image_size: tuple[int, int]
                               ) -> NDArray[np.int8]:
    """
    Return VISIBLE where the truth centre projects inside the image, else HIDDEN.

    The fallback for recordings without a mask: occlusion is not known, so a frame is never
    partial. Pixel centres are at integer coordinates: inside is [-0.5, size - 0.5).
    """
    uv = np.asarray(truth_uv, dtype=np.float64).reshape(-1, 2)
    width, height = image_size
    with np.errstate(invalid='ignore'):
        inside = ((uv[:, 0] >= -0.5) & (uv[:, 0] < width - 0.5) & (uv[:, 1] >= -0.5)
                  & (uv[:, 1] < height - 0.5))
    return np.where(inside, VISIBLE, HIDDEN).astype(np.int8)


def frame_detections(t_ns: ArrayLike, visibility: ArrayLike, truth_uv: ArrayLike,
                     est_uv: ArrayLike, truth_angle_deg: ArrayLike, est_angle_deg: ArrayLike,
                     source: str, visible_fraction: ArrayLike | None = None,
                     thresholds: DetectionThresholds = DetectionThresholds(),
                     status: ArrayLike | None = None) -> FrameDetections:
    """
    Return the per-frame detections; a frame without an estimate has NaN in est_uv.

    All arrays are per truth frame, in stamp order; est_angle_deg is NaN without an estimate.
    """
    vis = np.asarray(visibility, dtype=np.int8)
    tuv = np.asarray(truth_uv, dtype=np.float64).reshape(-1, 2)
    euv = np.asarray(est_uv, dtype=np.float64).reshape(-1, 2)
    ta = np.asarray(truth_angle_deg, dtype=np.float64)
    ea = np.asarray(est_angle_deg, dtype=np.float64)
    present = np.all(np.isfinite(euv), axis=1)
    error_px = np.linalg.norm(euv - tuv, axis=1)
    angle_error = np.full(ta.shape, np.nan)
    both = np.isfinite(ta) & np.isfinite(ea)
    angle_error[both] = np.abs(angle_difference_deg(ea[both], ta[both]))
    with np.errstate(invalid='ignore'):
        correct = present & (vis != HIDDEN) & (error_px <= thresholds.correct_px)
    fraction = (np.full(vis.shape, np.nan) if visible_fraction is None
                else np.asarray(visible_fraction, dtype=np.float64))
    return FrameDetections(
        t_ns=np.asarray(t_ns, dtype=np.int64), visibility=vis, visible_fraction=fraction,
        present=present, correct=correct, error_px=np.where(present, error_px, np.nan),
        angle_error_deg=angle_error, truth_uv=tuv, est_uv=euv, truth_angle_deg=ta,
        est_angle_deg=ea, source=source,
        status=None if status is None else np.asarray(status, dtype=np.str_))


NOT_PROCESSED_NOTE = ('camera frames without a tracker status at their stamp: the tracker '
                      'never processed them (image lost in transport or dropped from its '
                      'frame queue under load); left out of recall, precision, misses and '
                      'lost runs, kept in recall_end_to_end_percent')


def longest_run(flags: ArrayLike) -> int:
    """Return the length of the longest run of True."""
    f = np.concatenate([[False], np.asarray(flags, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(f.astype(np.int8)))
    return int((edges[1::2] - edges[::2]).max()) if edges.size else 0


def reacquisitions(visibility: ArrayLike, correct: ArrayLike) -> list[int | None]:
    """
    Return, for each return of the band, the frames it took to find it again.

    A return is the first visible frame after a hidden one (partial frames in between
    allowed). The count is from that frame to the first correct estimate at or after it: 0
    when the tracker is right on the first frame back. None when no correct estimate comes
    before the band is hidden again or the recording ends.
    """
    vis = np.asarray(visibility, dtype=np.int8)
    ok = np.asarray(correct, dtype=bool)
    out: list[int | None] = []
    was_hidden = False
    i = 0
    while i < vis.size:
        if vis[i] == HIDDEN:
            was_hidden = True
        elif vis[i] == VISIBLE and was_hidden:
            was_hidden = False
            found = None
            for j in range(i, vis.size):
                if vis[j] == HIDDEN:
                    break
                if ok[j]:
                    found = j - i
                    break
            out.append(found)
        i += 1
    return out


def _accuracy(d: FrameDetections, select: NDArray[np.bool_]) -> dict[str, Any]:
    """R^2 and RMSE of the estimates on the selected frames (with an estimate and a truth)."""
    sel = select & d.present & np.all(np.isfinite(d.truth_uv), axis=1)
    angles = sel & np.isfinite(d.truth_angle_deg) & np.isfinite(d.est_angle_deg)
    out: dict[str, Any] = {'frames': int(sel.sum())}
    out['r2_percent'] = {'x': r2_percent(d.truth_uv[sel, 0], d.est_uv[sel, 0]),
                         'y': r2_percent(d.truth_uv[sel, 1], d.est_uv[sel, 1])}
    if angles.sum() >= 2:
        ta, ea = angle_series_for_r2(d.truth_angle_deg[angles], d.est_angle_deg[angles])
        out['r2_percent']['angle'] = r2_percent(ta, ea)
    else:
        out['r2_percent']['angle'] = math.nan
    err = d.est_uv[sel] - d.truth_uv[sel]
    out['rmse'] = {'position_px': ErrorStats.of(np.linalg.norm(err, axis=1)).rmse,
                   'angle_deg': ErrorStats.of(d.angle_error_deg[angles]).rmse}
    return out


def _ratio(num: int, den: int) -> float:
    return 100.0 * num / den if den else math.nan


def detection_scores(d: FrameDetections, frame_period_s: float | None = None,
                     thresholds: DetectionThresholds = DetectionThresholds()
                     ) -> dict[str, Any]:
    """
    Return the `detection` block of score.json.

    :param frame_period_s: the camera's frame period, to state re-acquisition in seconds too.
    """
    processed = d.processed
    # The method's scores are over the frames it processed; an estimate on a frame without a
    # status (none expected) still counts, so that no estimate is hidden from precision.
    present = d.present
    counted = processed | present
    visible_all = d.visibility == VISIBLE
    visible, partial, hidden = (visible_all & counted, (d.visibility == PARTIAL) & counted,
                                (d.visibility == HIDDEN) & counted)
    correct = d.correct
    wrong = present & ~correct
    lost = visible & ~correct
    flips = present & (d.angle_error_deg > thresholds.flip_deg)
    returns = reacquisitions(d.visibility, correct)
    found = [r for r in returns if r is not None]
    reacq: dict[str, Any] = {'returns': len(returns), 'never': len(returns) - len(found),
                             'frames_max': max(found) if found else None,
                             'frames_median': float(np.median(found)) if found else None,
                             'frames': returns}
    if frame_period_s:
        reacq['seconds_max'] = max(found) * frame_period_s if found else None
    if d.status is not None:
        predicted = present & (d.status == 'predicted')
        by_status: dict[str, Any] = {
            'estimates_predicted': int(predicted.sum()),
            'false_detections_hidden_predicted': int((predicted & hidden).sum()),
            'false_detections_hidden_tracked': int((present & hidden & ~predicted).sum())}
    else:
        by_status = {'estimates_predicted': None, 'false_detections_hidden_predicted': None,
                     'false_detections_hidden_tracked': None}
    return {
        'visibility_source': d.source,
        'thresholds': asdict(thresholds),
        'frames': {'total': int(d.visibility.size), 'visible': int(visible_all.sum()),
                   'partial': int((d.visibility == PARTIAL).sum()),
                   'hidden': int((d.visibility == HIDDEN).sum()),
                   'with_estimate': int(present.sum()), 'correct': int(correct.sum()),
                   'without_image': int(d.frames_without_image)},
        'not_processed': None if d.status is None else int((~counted).sum()),
        'not_processed_note': NOT_PROCESSED_NOTE,
        'precision_percent': _ratio(int(correct.sum()), int(present.sum())),
        'recall_percent': _ratio(int((correct & visible).sum()), int(visible.sum())),
        'recall_end_to_end_percent': _ratio(int((correct & visible_all).sum()),
                                            int(visible_all.sum())),
        'false_detections_hidden': int((present & hidden).sum()),
        **by_status,
        'wrong_detections_visible': int((wrong & visible).sum()),
        'wrong_detections_partial': int((wrong & partial).sum()),
        'missed_visible': int((visible & ~present).sum()),
        # Over the processed frames only: a frame not processed neither extends nor ends it.
        'longest_lost_run_frames': longest_run(lost[counted]),
        'reacquisition': reacq,
        'flips': int(flips.sum()),
        'flips_visible': int((flips & visible).sum()),
        'accuracy_by_visibility': {VISIBILITY_NAMES[c]: _accuracy(d, d.visibility == c)
                                   for c in (VISIBLE, PARTIAL, HIDDEN)},
    }


def worst_frames(d: FrameDetections, count: int = 6, min_spacing: int = 5,
                 thresholds: DetectionThresholds = DetectionThresholds()) -> list[int]:
    """
    Return the indices of the worst frames, worst first, at least min_spacing frames apart.

    Badness: a false detection on a hidden frame or a miss on a visible one ranks above any
    error; then the larger of position error / correct_px and angle error / flip_deg.
    """
    n = d.visibility.size
    with np.errstate(invalid='ignore'):
        bad = np.fmax(np.nan_to_num(d.error_px / thresholds.correct_px, nan=0.0),
                      np.nan_to_num(d.angle_error_deg / thresholds.flip_deg, nan=0.0))
    bad = np.where(d.visibility == HIDDEN, 0.0, bad)
    bad[d.present & (d.visibility == HIDDEN)] = 1000.0
    # A frame the tracker never processed is no miss of the method.
    bad[~d.present & (d.visibility == VISIBLE) & d.processed] = 1000.0
    picked: list[int] = []
    for i in np.argsort(-bad, kind='stable'):
        if bad[i] <= 0.0 or len(picked) >= count:
            break
        if all(abs(int(i) - j) >= min_spacing for j in picked):
            picked.append(int(i))
    return picked if n else []
