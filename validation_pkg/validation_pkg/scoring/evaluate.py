"""
Everything the scorer computes from the inputs of a recording, as plain numbers and arrays.

Two evaluations of the same matched frames:

- metric/pixel (the project's): truth projected through K vs. the estimate projected through K,
  in pixels and degrees; errors also in mm (lateral at the truth's depth, and 3D).
- the paper's chain: truth in cm (eq. 20-21) vs. the estimate's screen plane (eq. 5-6)
  mapped to the global plane by the calibration quadratics (eq. 7-8); the truth rotation from
  the rotation matrix (eq. 22-23) mapped by eq. 24 vs. the paper's angle abs(angle_deg).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core.image_geometry import (angle_difference_deg, CM_PER_M, CM_PER_PIXEL,
                                             MM_PER_M, wrap_angle_deg)
from tracker_pkg.core.projection import load_calibration
from tracker_pkg.errors import TrackerError
from validation_pkg.calibration.fit import (CalibrationFit, fit_paper_calibration, fit_quadratic,
                                            paper_truth_rotation_deg, QuadraticFit,
                                            read_rotation_coeffs)
from validation_pkg.errors import CalibrationFitError, ScoringError
from validation_pkg.scoring.association import associate, last_per_stamp
from validation_pkg.scoring.bag_input import ScoringInputs
from validation_pkg.scoring.detection import (detection_scores, frame_detections, FrameDetections,
                                              SOURCE_MASK, SOURCE_PROJECTION,
                                              visibility_from_counts, visibility_from_projection)
from validation_pkg.scoring.matching import match_samples, MatchedSamples
from validation_pkg.scoring.metrics import (angle_series_for_r2, DerivativeOptions, derivatives,
                                            ErrorStats, r2_percent, segments)
from validation_pkg.scoring.metrics_3d import rmse_3d_keys, scores_3d, Series3D

# The paper's Table III (R^2 in percent).
PAPER_TABLE3 = {'x': 93.86, 'y': 80.92, 'angle': 99.32, 'overall': 91.36}


@dataclass(frozen=True)
class ScoreOptions:
    """How a recording is scored."""

    match_tolerance_ms: float = 0.0          # 0: exact stamps
    derivatives: DerivativeOptions = field(default_factory=DerivativeOptions)
    calibration_file: str | None = None      # paper chain; None: fitted on this recording
    plots: bool = True
    show_progress: bool = True


@dataclass
class MatchedSeries:
    """The matched frames, in stamp order, ready for metrics and plots."""

    t_ns: NDArray[np.int64]
    t_s: NDArray[np.float64]                 # from the first truth stamp
    truth_uv: NDArray[np.float64]
    est_uv: NDArray[np.float64]
    truth_angle: NDArray[np.float64]         # unwrapped (deg)
    est_angle: NDArray[np.float64]           # truth + circular difference (deg)
    truth_xyz: NDArray[np.float64]
    est_xyz: NDArray[np.float64]
    truth_rot: NDArray[np.float64]
    lateral_mm: NDArray[np.float64]          # (N, 2): estimate at the truth's depth - truth
    lost_t_s: NDArray[np.float64]            # truth stamps without an estimate
    truth_all_t_s: NDArray[np.float64]
    truth_all_uv: NDArray[np.float64]
    truth_all_angle: NDArray[np.float64]     # wrapped (deg), NaN where undefined
    matched_in_truth_all: NDArray[np.int64]  # index of each matched frame in truth_all_*
    # Per quantity ('x', 'y', 'angle'): (truth, estimate) derivatives at the matched frames,
    # the series the velocity and acceleration R^2 are computed from.
    velocity: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = field(
        default_factory=dict)
    acceleration: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = field(
        default_factory=dict)


@dataclass
class Evaluation:
    """Scores (JSON-ready) and the series they came from."""

    scores: dict[str, Any]
    series: MatchedSeries
    # Per truth frame: visibility, estimate, errors (the detection block's inputs).
    detections: FrameDetections | None = None
    # The 3D errors per matched frame (metrics_3d: the 3D plots).
    series_3d: Series3D | None = None


def _stats(errors: NDArray[np.float64]) -> ErrorStats:
    return ErrorStats.of(errors)


def _percentile(values: NDArray[np.float64], q: float) -> float:
    return float(np.percentile(values, q)) if values.size else math.nan


def _latency(ms: NDArray[np.float64]) -> dict[str, float]:
    return {'median': _percentile(ms, 50), 'p95': _percentile(ms, 95),
            'max': float(ms.max()) if ms.size else math.nan, 'samples': int(ms.size)}


def _gap_count(t_ns: NDArray[np.int64], matched: NDArray[np.bool_]) -> int:
    """Return the number of runs of truth frames without an estimate."""
    if matched.size == 0:
        return 0
    lost = ~matched
    return int(np.sum(lost[1:] & ~lost[:-1]) + (1 if lost[0] else 0))


def evaluate(inputs: ScoringInputs, options: ScoreOptions = ScoreOptions()) -> Evaluation:
    """
    Associate, project and score.

    :raises ScoringError: no estimate and truth stamps overlap, or too few valid pairs.
    """
    warnings = list(inputs.warnings)
    tol_ns = int(round(options.match_tolerance_ms * 1e6))
    m = match_samples(inputs, tol_ns)
    truth, estimate = m.truth, m.estimate
    if m.duplicate_truth or m.duplicate_estimate:
        warnings.append(f'repeated stamps: {m.duplicate_truth} truth and '
                        f'{m.duplicate_estimate} estimate samples replaced by a later one with '
                        'the same stamp')
    ei, ti = m.estimate_index, m.truth_index
    if ei.size == 0:
        how = 'exactly' if tol_ns == 0 else f'within {options.match_tolerance_ms} ms'
        raise ScoringError(
            f'no estimate stamp matches a truth stamp {how} ({len(estimate)} estimates in '
            f'[{_span(estimate.t_ns)}], {len(truth)} truth in [{_span(truth.t_ns)}]); '
            'try --match-tolerance-ms')
    k = inputs.k_matrix
    truth_uv_all, truth_angle_all, truth_rot_all = m.truth_uv, m.truth_angle, m.truth_rot
    est_uv_all, est_angle_all = m.est_uv, m.est_angle
    valid = m.valid_pairs()
    if not valid.all():
        warnings.append(f'{int((~valid).sum())} matched frames skipped: a pose behind the '
                        'camera or without an in-image angle')
    ei, ti = ei[valid], ti[valid]
    if ei.size < 3:
        raise ScoringError(f'only {ei.size} valid matched frames; at least 3 are needed')
    t0 = int(truth.t_ns.min())
    t_ns = truth.t_ns[ti]
    t_s = (t_ns - t0) * 1e-9
    truth_uv, est_uv = truth_uv_all[ti], est_uv_all[ei]
    truth_angle, est_angle = angle_series_for_r2(truth_angle_all[ti], est_angle_all[ei])
    truth_xyz, est_xyz = truth.xyz_m[ti], estimate.xyz_m[ei]
    # Lateral error: the estimate's pixel back-projected to the truth's depth.
    z = truth_xyz[:, 2]
    est_y = (est_uv[:, 1] - k[1, 2]) / k[1, 1] * z
    est_x = (est_uv[:, 0] - k[0, 2] - k[0, 1] * est_y / z) / k[0, 0] * z
    lateral_mm = np.stack([est_x - truth_xyz[:, 0], est_y - truth_xyz[:, 1]], axis=1) * MM_PER_M
    matched_mask = np.zeros(len(truth), dtype=bool)
    matched_mask[ti] = True
    truth_order = np.argsort(truth.t_ns)
    series = MatchedSeries(
        t_ns=t_ns, t_s=t_s, truth_uv=truth_uv, est_uv=est_uv, truth_angle=truth_angle,
        est_angle=est_angle, truth_xyz=truth_xyz, est_xyz=est_xyz, truth_rot=truth_rot_all[ti],
        lateral_mm=lateral_mm,
        lost_t_s=np.sort((truth.t_ns[~matched_mask] - t0) * 1e-9),
        truth_all_t_s=(truth.t_ns[truth_order] - t0) * 1e-9,
        truth_all_uv=truth_uv_all[truth_order], truth_all_angle=truth_angle_all[truth_order],
        matched_in_truth_all=np.argsort(truth_order)[ti])

    scores: dict[str, Any] = {}
    d_opts = options.derivatives
    r2 = {'x': r2_percent(truth_uv[:, 0], est_uv[:, 0]),
          'y': r2_percent(truth_uv[:, 1], est_uv[:, 1]),
          'angle': r2_percent(truth_angle, est_angle)}
    r2['overall'] = float(np.mean([r2['x'], r2['y'], r2['angle']]))
    scores['r2_percent'] = r2
    vel, acc = {}, {}
    for name, tr, es in (('x', truth_uv[:, 0], est_uv[:, 0]), ('y', truth_uv[:, 1], est_uv[:, 1]),
                         ('angle', truth_angle, est_angle)):
        vt, at = derivatives(t_s, tr, d_opts)
        ve, ae = derivatives(t_s, es, d_opts)
        series.velocity[name], series.acceleration[name] = (vt, ve), (at, ae)
        vel[name], acc[name] = r2_percent(vt, ve), r2_percent(at, ae)
    vel['overall'] = float(np.mean([vel['x'], vel['y'], vel['angle']]))
    acc['overall'] = float(np.mean([acc['x'], acc['y'], acc['angle']]))
    scores['r2_velocity_percent'] = vel
    scores['r2_acceleration_percent'] = acc
    scores['paper_table3_percent'] = dict(PAPER_TABLE3)

    err_px = est_uv - truth_uv
    err_ang = angle_difference_deg(est_angle, truth_angle)
    err_3d_mm = np.linalg.norm(est_xyz - truth_xyz, axis=1) * MM_PER_M
    quantities = {
        'x_px': _stats(err_px[:, 0]), 'y_px': _stats(err_px[:, 1]),
        'position_px': _stats(np.linalg.norm(err_px, axis=1)),
        'angle_deg': _stats(err_ang),
        'x_mm': _stats(lateral_mm[:, 0]), 'y_mm': _stats(lateral_mm[:, 1]),
        'position_mm': _stats(np.linalg.norm(lateral_mm, axis=1)),
        'position_3d_mm': _stats(err_3d_mm),
    }
    scores['rmse'] = {k_: v.rmse for k_, v in quantities.items()}
    scores['mean_abs_error'] = {k_: v.mean_abs for k_, v in quantities.items()}
    scores['max_abs_error'] = {k_: v.max_abs for k_, v in quantities.items()}
    # 3D: position, depth, and the axis when the estimate carries it (metrics_3d).
    scores['position_3d'], series_3d = scores_3d(
        t_s, truth_xyz, est_xyz, truth_rot_all[ti], estimate.quat_wxyz[ei],
        shaft_axis=inputs.estimate_orientation == 'shaft_axis')
    scores['rmse'].update(rmse_3d_keys(scores['position_3d']))

    runs = segments(t_s, d_opts.gap_factor)
    scores['frames'] = {
        'images': int(inputs.image_count), 'estimates': int(len(inputs.estimate)),
        'truth': int(len(inputs.truth)), 'matched': int(ei.size),
        'truth_without_estimate': int(len(truth) - matched_mask.sum()),
        'estimates_without_truth': int(len(estimate) - ei.size),
        'lost_images': int(max(0, inputs.image_count - len(estimate))),
        'gaps': _gap_count(truth.t_ns[truth_order], matched_mask[truth_order]),
    }
    if len(runs) > 1:
        warnings.append(f'{len(runs) - 1} gaps in the matched frames: derivatives are taken '
                        'within each run only')
    stamp_latency = (estimate.log_ns[ei] - estimate.t_ns[ei]) * 1e-6
    truth_latency = (estimate.log_ns[ei] - truth.log_ns[ti]) * 1e-6
    latency = {'stamp_to_estimate_log_ms': _latency(stamp_latency),
               'truth_log_to_estimate_log_ms': _latency(truth_latency)}
    # Recorded (receive) times and sim-time stamps may be on different clocks.
    latency['stamp_clock_comparable'] = bool(
        stamp_latency.size and abs(np.median(stamp_latency)) < 10_000.0)
    scores['latency'] = latency
    scores['paper_chain'] = _paper_chain(series, options, warnings)
    scores['paper_chain_before_calibration'] = _paper_chain_uncalibrated(series)
    scores['options'] = {
        'match_tolerance_ms': options.match_tolerance_ms,
        'derivatives': asdict(d_opts) | {
            'method': 'central differences on stamp times' if not d_opts.smooth_window
            else 'Savitzky-Golay'},
        'calibration_file': options.calibration_file,
    }
    scores['camera'] = {'k': [float(v) for v in k.ravel()],
                        'width': inputs.image_size[0], 'height': inputs.image_size[1]}
    detections = _frame_detections(inputs, m, tol_ns, warnings)
    period = np.diff(np.sort(truth.t_ns))
    scores['detection'] = detection_scores(
        detections, frame_period_s=float(np.median(period)) * 1e-9 if period.size else None)
    scores['truncated'] = bool(inputs.truncated)
    scores['warnings'] = warnings
    return Evaluation(scores=scores, series=series, detections=detections, series_3d=series_3d)


def _frame_detections(inputs: ScoringInputs, m: MatchedSamples, tol_ns: int,
                      warnings: list[str]) -> FrameDetections:
    """
    Return the per-frame detections over the truth frames that had an image, in stamp order.

    A frame the camera never published (no camera info with its stamp: a dropped frame) is
    left out: the tracker had nothing to see. Visibility from the mask where a frame has one
    (paired by stamp like the estimates), else from whether the truth centre projects inside
    the image.
    """
    n = len(m.truth)
    with_image = np.ones(n, dtype=bool)
    if inputs.camera_t_ns.size:
        with_image[:] = False
        cam = inputs.camera_t_ns[last_per_stamp(inputs.camera_t_ns)]
        with_image[associate(cam, m.truth.t_ns, tol_ns)[1]] = True
    est_uv = np.full((n, 2), np.nan)
    est_angle = np.full(n, np.nan)
    est_uv[m.truth_index] = m.est_uv[m.estimate_index]
    est_angle[m.truth_index] = m.est_angle[m.estimate_index]
    visibility = visibility_from_projection(m.truth_uv, inputs.image_size)
    fraction = np.full(n, np.nan)
    source = SOURCE_PROJECTION
    if inputs.mask is not None and len(inputs.mask):
        keep = last_per_stamp(inputs.mask.t_ns)
        mi, ti = associate(inputs.mask.t_ns[keep], m.truth.t_ns, tol_ns)
        classes, frac = visibility_from_counts(inputs.mask.visible_px[keep][mi],
                                               inputs.mask.occluded_px[keep][mi])
        visibility[ti], fraction[ti] = classes, frac
        source = SOURCE_MASK
        has_mask = np.zeros(n, dtype=bool)
        has_mask[ti] = True
        unmasked = int((with_image & ~has_mask).sum())
        if unmasked:
            warnings.append(f'{unmasked} camera frames without a visibility mask: their '
                            'visibility is from the projected truth centre')
    elif inputs.mask is not None:
        warnings.append('the visibility mask topic holds no readable message: visibility is '
                        'from the projected truth centre')
    status = None
    if inputs.status is not None:
        status = np.full(n, '', dtype=object)
        stamps, names = inputs.status
        keep = last_per_stamp(stamps)
        si, ti = associate(stamps[keep], m.truth.t_ns, tol_ns)
        status[ti] = names[keep][si]
        status = status.astype(np.str_)
    w = with_image
    d = frame_detections(m.truth.t_ns[w], visibility[w], m.truth_uv[w], est_uv[w],
                         m.truth_angle[w], est_angle[w], source, visible_fraction=fraction[w],
                         status=None if status is None else status[w])
    d.frames_without_image = int((~w).sum())
    return d


def _span(t_ns: NDArray[np.int64]) -> str:
    if t_ns.size == 0:
        return 'none'
    return f'{t_ns.min() * 1e-9:.3f} s .. {t_ns.max() * 1e-9:.3f} s'


def _paper_chain(series: MatchedSeries, options: ScoreOptions,
                 warnings: list[str]) -> dict[str, Any]:
    """R^2 in the paper's units: cm (eq. 20-21, 7-8) and the eq. 24 rotation."""
    sp_cm = series.est_uv * CM_PER_PIXEL
    truth_cm = series.truth_xyz[:, :2] * CM_PER_M
    est_paper_angle = np.abs(wrap_angle_deg(series.est_angle))
    raw_rot = paper_truth_rotation_deg(series.truth_rot)
    if options.calibration_file:
        try:
            cal = load_calibration(options.calibration_file)
            rot = read_rotation_coeffs(options.calibration_file)
        except (TrackerError, CalibrationFitError) as exc:
            raise ScoringError(str(exc)) from None
        sp_cm = series.est_uv * cal.paper.cm_per_px
        x_coeffs, y_coeffs = cal.paper.x_coeffs, cal.paper.y_coeffs
        if rot is None:
            warnings.append(f'{options.calibration_file} has no {"truth_rotation"}: eq. 24 '
                            'fitted on this recording')
            rot = _fit_or_none(raw_rot, est_paper_angle)
        source = f'file {options.calibration_file}'
    else:
        try:
            fit: CalibrationFit = fit_paper_calibration(
                series.est_uv, series.truth_xyz, series.truth_rot,
                wrap_angle_deg(series.est_angle))
        except CalibrationFitError as exc:
            warnings.append(f'paper chain not evaluated: {exc}')
            return {'evaluated': False, 'reason': str(exc)}
        x_coeffs, y_coeffs, rot = fit.x.coeffs, fit.y.coeffs, fit.rotation.coeffs
        source = 'fitted on this recording (in-sample, as calibrate_tracker would)'
    est_gp = np.stack([QuadraticFit(tuple(x_coeffs), 0, 0, 0)(sp_cm[:, 0]),
                       QuadraticFit(tuple(y_coeffs), 0, 0, 0)(sp_cm[:, 1])], axis=1)
    truth_rot_sp = QuadraticFit(tuple(rot), 0, 0, 0)(raw_rot) if rot is not None else raw_rot
    r2 = {'x': r2_percent(truth_cm[:, 0], est_gp[:, 0]),
          'y': r2_percent(truth_cm[:, 1], est_gp[:, 1]),
          'angle': r2_percent(truth_rot_sp, est_paper_angle)}
    r2['overall'] = float(np.mean([r2['x'], r2['y'], r2['angle']]))
    err = est_gp - truth_cm
    return {
        'evaluated': True, 'calibration': source,
        'x_coeffs': [float(c) for c in x_coeffs], 'y_coeffs': [float(c) for c in y_coeffs],
        'rotation_coeffs': None if rot is None else [float(c) for c in rot],
        'r2_percent': r2,
        'rmse': {'x_cm': ErrorStats.of(err[:, 0]).rmse, 'y_cm': ErrorStats.of(err[:, 1]).rmse,
                 'angle_deg': ErrorStats.of(est_paper_angle - truth_rot_sp).rmse},
    }


def _paper_chain_uncalibrated(series: MatchedSeries) -> dict[str, Any]:
    """
    R^2 of the paper's chain before any calibration: 0.0245 cm/px and identity SP -> GP.

    What the tracker's shipped calibration file gives, beside the calibrated chain: the screen
    plane's origin is the image corner and its scale the paper's, so without a fit the cm
    figures do not describe the camera frame; the report shows the difference.
    """
    if len(series.t_ns) < 3:
        return {'evaluated': False, 'reason': 'fewer than 3 matched frames'}
    sp_cm = series.est_uv * CM_PER_PIXEL
    truth_cm = series.truth_xyz[:, :2] * CM_PER_M
    est_paper_angle = np.abs(wrap_angle_deg(series.est_angle))
    raw_rot = paper_truth_rotation_deg(series.truth_rot)
    r2 = {'x': r2_percent(truth_cm[:, 0], sp_cm[:, 0]),
          'y': r2_percent(truth_cm[:, 1], sp_cm[:, 1]),
          'angle': r2_percent(raw_rot, est_paper_angle)}
    r2['overall'] = float(np.mean([r2['x'], r2['y'], r2['angle']]))
    return {'evaluated': True, 'r2_percent': r2}


def _fit_or_none(x: NDArray[np.float64], y: NDArray[np.float64]
                 ) -> tuple[float, float, float] | None:
    try:
        return fit_quadratic(x, y, 'rotation (eq. 24)').coeffs
    except CalibrationFitError:
        return None
