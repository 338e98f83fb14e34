"""
What the tracker publishes for one Estimate, as plain data (no ROS import).

- The PoseStamped (marker_pose): the raw measurement when tracked, the prediction when
  predicted, nothing when lost (`pose_fields`).
- The PoseWithCovarianceStamped (marker_pose_cov): the filtered pose and its 6x6 covariance
  (x y z in m, then rotations about x y z in rad; the in-image angle is the rotation about the
  optical z axis; rotations about x and y are not measured: a large variance).
- The DiagnosticStatus (status): level OK / WARN / ERROR for tracked / predicted / lost, the
  message the status word, and the key-values of STATUS_KEYS (`status_values`), read back by
  `parse_status_values` (the scorer).

The 3D keys: `image_angle_deg` (the in-image angle of the published pose, in the left image in
stereo), `orientation` (what the PoseStamped's orientation means: `image_angle`, Rz of the
in-image angle, mono; `shaft_axis`, its x axis is the 3D shaft direction toward the tip,
stereo), `axis_x`, `axis_y`, `axis_z` (the measured 3D shaft direction toward the tip, optical
frame; mono: the cylinder model's, which the pose does not carry), `tilt_deg` (its
out-of-plane angle, asin(axis_z)), `axis_3d_source` (`cylinder`, `stereo`, `stereo_ends`: the
stereo fallback for a shaft along the epipolar rows; empty: none) and `disparity_px`.
"""
from __future__ import annotations

import math
from typing import Mapping

from tracker_pkg.core.estimator import Estimate
from tracker_pkg.core.motion_filter import LOST, PREDICTED, STATUSES, TRACKED
from tracker_pkg.core.stereo import StereoBand

LEVELS = {TRACKED: 0, PREDICTED: 1, LOST: 2}   # DiagnosticStatus OK, WARN, ERROR
STATUS_NAME = 'tracker: marker'
# The key-values of the status message, in order.
STATUS_KEYS = ('stamp_ns', 'status', 'confidence', 'accepted', 'reason', 'u_px', 'v_px',
               'angle_deg', 'u_rate_px_s', 'v_rate_px_s', 'angle_rate_deg_s',
               'u_acc_px_s2', 'v_acc_px_s2', 'angle_acc_deg_s2', 'var_u_px2', 'var_v_px2',
               'var_angle_deg2', 'nis', 'raw_found', 'raw_partial', 'image_angle_deg',
               'orientation', 'axis_x', 'axis_y', 'axis_z', 'tilt_deg', 'axis_3d_source',
               'disparity_px')
# What the PoseStamped's orientation carries (the status's `orientation`).
ORIENTATION_IMAGE_ANGLE = 'image_angle'
ORIENTATION_SHAFT_AXIS = 'shaft_axis'
ORIENTATIONS = (ORIENTATION_IMAGE_ANGLE, ORIENTATION_SHAFT_AXIS)
_TEXT_KEYS = ('status', 'reason', 'orientation', 'axis_3d_source')


def status_values(e: Estimate, stereo: StereoBand | None = None,
                  orientation: str = ORIENTATION_IMAGE_ANGLE) -> list[tuple[str, str]]:
    """
    Return the status message's key-values of an Estimate (STATUS_KEYS order).

    :param stereo: the pair's triangulation (stereo mode), which gives the 3D axis.
    :param orientation: what the published orientation carries (ORIENTATIONS).
    """
    x = e.filtered.state
    p = e.filtered.covariance
    if x is None or p is None:
        state = ['nan'] * 12
    else:
        state = [f'{x[i, j]:.9g}' for j in range(3) for i in range(3)]
        state += [f'{p[i, 0, 0]:.9g}' for i in range(3)]
    image_angle = e.pose_uv_angle[2] if e.pose_uv_angle is not None else math.nan
    axis, tilt, source, disparity = None, math.nan, '', math.nan
    if stereo is not None:
        axis, disparity = stereo.axis, stereo.disparity_px
        source = 'stereo_ends' if stereo.axis_from_ends else 'stereo'
    elif e.raw.found and e.raw.axis_xyz is not None:
        axis, source = e.raw.axis_xyz, 'cylinder'
    if axis is not None:
        tilt = math.degrees(math.asin(max(-1.0, min(1.0, axis[2]))))
    axis_text = [f'{a:.9g}' for a in axis] if axis is not None else ['nan'] * 3
    return list(zip(STATUS_KEYS, [
        str(int(e.t_ns)), e.status, f'{e.confidence:.4f}', str(int(e.accepted)),
        e.refused_reason, *state, f'{e.filtered.nis:.6g}', str(int(e.raw.found)),
        str(int(e.raw.partial)), f'{image_angle:.9g}', orientation, *axis_text,
        f'{tilt:.9g}', source, f'{disparity:.9g}']))


def parse_status_values(values: Mapping[str, str]) -> dict[str, object]:
    """
    Return the typed fields of a status message's key-values (missing numbers are NaN).

    :raises ValueError: no stamp_ns, or a status outside tracked / predicted / lost.
    """
    if 'stamp_ns' not in values:
        raise ValueError('status without stamp_ns')
    status = values.get('status', '')
    if status not in STATUSES:
        raise ValueError(f'status {status!r} is not one of {STATUSES}')
    out: dict[str, object] = {'stamp_ns': int(values['stamp_ns']), 'status': status}
    for key in _TEXT_KEYS[1:]:
        out[key] = values.get(key, '')
    if not out['orientation']:
        out['orientation'] = ORIENTATION_IMAGE_ANGLE
    for key in STATUS_KEYS:
        if key in out:
            continue
        try:
            out[key] = float(values.get(key, 'nan'))
        except ValueError:
            out[key] = math.nan
    return out
