"""
The 3D scores: position error in space, depth error, and the shaft axis's error.

- Position: the estimate's 3D position minus the truth's (the marker, PSM1_marker), both in
  the optical frame the tracker reports in (``ECM_left_optical`` in stereo): RMSE, p95 and max
  of the error's length, RMSE and bias per axis, in mm; every estimate carries a 3D position
  (mono: its depth from the band's image, core/mono_3d.py; stereo: triangulated).
- Depth: estimate z - truth z (mm), and against the truth's depth (plot).
- Axis: the angle between the estimate's x axis and the marker's x axis (the shaft toward the
  tip), directed (0..180 deg: a flipped axis is 180 deg off) and undirected (0..90: the line
  alone). Only when the estimate's orientation carries the 3D axis: the tracker says so on its
  status topic (key ``orientation``: ``shaft_axis`` in stereo; mono's ``image_angle`` is
  Rz(in-image angle), whose x axis is no shaft direction); a recording without a status topic
  is read as mono.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core.image_geometry import MM_PER_M, quat_wxyz_to_matrix


@dataclass
class Series3D:
    """The matched frames' 3D errors, for the plots."""

    t_s: NDArray[np.float64]
    error_mm: NDArray[np.float64]            # (N, 3) estimate - truth
    truth_depth_mm: NDArray[np.float64]      # (N,)
    axis_directed_deg: NDArray[np.float64] | None = None


def _p95(values: NDArray[np.float64]) -> float:
    return float(np.percentile(values, 95)) if values.size else math.nan


def _rmse(values: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else math.nan


def axis_errors_deg(truth_rot: NDArray[np.float64], est_quat_wxyz: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the directed and undirected angles (deg) between the two x axes per frame."""
    est_x = np.stack([quat_wxyz_to_matrix(q)[:, 0] for q in est_quat_wxyz]) \
        if len(est_quat_wxyz) else np.zeros((0, 3))
    truth_x = truth_rot[:, :, 0] if len(truth_rot) else np.zeros((0, 3))
    cos = np.clip(np.einsum('ij,ij->i', est_x, truth_x), -1.0, 1.0)
    directed = np.degrees(np.arccos(cos))
    return directed, np.minimum(directed, 180.0 - directed)


def scores_3d(t_s: NDArray[np.float64], truth_xyz_m: NDArray[np.float64],
              est_xyz_m: NDArray[np.float64], truth_rot: NDArray[np.float64],
              est_quat_wxyz: NDArray[np.float64], shaft_axis: bool
              ) -> tuple[dict[str, Any], Series3D]:
    """
    Return the 3D block of score.json and the series for the plots.

    :param shaft_axis: the estimate's orientation carries the 3D shaft axis (its x axis).
    """
    err = (np.asarray(est_xyz_m) - np.asarray(truth_xyz_m)) * MM_PER_M
    norm = np.linalg.norm(err, axis=1)
    depth = np.asarray(truth_xyz_m)[:, 2] * MM_PER_M
    block: dict[str, Any] = {
        'frames': int(norm.size),
        'orientation': 'shaft_axis' if shaft_axis else 'image_angle',
        'rmse_mm': _rmse(norm), 'p95_mm': _p95(norm),
        'max_mm': float(norm.max()) if norm.size else math.nan,
        'per_axis_rmse_mm': {a: _rmse(err[:, i]) for i, a in enumerate('xyz')},
        'per_axis_bias_mm': {a: float(err[:, i].mean()) if norm.size else math.nan
                             for i, a in enumerate('xyz')},
        'depth_rmse_mm': _rmse(err[:, 2]), 'depth_p95_abs_mm': _p95(np.abs(err[:, 2])),
        'depth_max_abs_mm': float(np.abs(err[:, 2]).max()) if norm.size else math.nan,
        'truth_depth_mm': {'min': float(depth.min()) if depth.size else math.nan,
                           'max': float(depth.max()) if depth.size else math.nan},
        'axis': None,
    }
    series = Series3D(t_s=np.asarray(t_s, dtype=np.float64), error_mm=err, truth_depth_mm=depth)
    if shaft_axis:
        directed, undirected = axis_errors_deg(np.asarray(truth_rot), np.asarray(est_quat_wxyz))
        block['axis'] = {
            'directed_rmse_deg': _rmse(directed), 'directed_p95_deg': _p95(directed),
            'directed_max_deg': float(directed.max()) if directed.size else math.nan,
            'undirected_rmse_deg': _rmse(undirected), 'undirected_p95_deg': _p95(undirected),
            'undirected_max_deg': float(undirected.max()) if undirected.size else math.nan,
            'flipped_frames': int(np.sum(directed > 90.0)),
        }
        series.axis_directed_deg = directed
    return block, series


def rmse_3d_keys(block: dict[str, Any]) -> dict[str, float]:
    """Return the score.json rmse keys of the 3D block (axis_deg only with a 3D axis)."""
    out = {'xyz_mm': block['rmse_mm'], 'depth_mm': block['depth_rmse_mm']}
    if block.get('axis') is not None:
        out['axis_deg'] = block['axis']['undirected_rmse_deg']
    return out


def _num(value: Any, fmt: str = '.3f') -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return format(value, fmt)


def section_3d(scores: dict[str, Any]) -> list[str]:
    """Return report.md's 3D lines (under Table III)."""
    b = scores.get('position_3d')
    if not b:
        return []
    how = ('triangulated from the stereo pair' if b['orientation'] == 'shaft_axis' else
           "from one image (the band's apparent size under the cylinder model)")
    lines = [f'3D position of the marker, in the optical frame the tracker reports in ({how}; '
             f'{b["frames"]} matched frames, truth depth {_num(b["truth_depth_mm"]["min"], ".1f")}'
             f' - {_num(b["truth_depth_mm"]["max"], ".1f")} mm):', '']
    pa, bias = b['per_axis_rmse_mm'], b['per_axis_bias_mm']
    lines += ['| 3D error | RMSE | p95 | max |', '|---|---|---|---|',
              f'| position (mm) | {_num(b["rmse_mm"])} | {_num(b["p95_mm"])} | '
              f'{_num(b["max_mm"])} |',
              f'| depth z (mm) | {_num(b["depth_rmse_mm"])} | {_num(b["depth_p95_abs_mm"])} | '
              f'{_num(b["depth_max_abs_mm"])} |']
    a = b.get('axis')
    if a is not None:
        lines += [f'| axis, undirected (deg) | {_num(a["undirected_rmse_deg"])} | '
                  f'{_num(a["undirected_p95_deg"])} | {_num(a["undirected_max_deg"])} |',
                  f'| axis, directed (deg) | {_num(a["directed_rmse_deg"])} | '
                  f'{_num(a["directed_p95_deg"])} | {_num(a["directed_max_deg"])} |']
    lines += ['', f'Per axis RMSE x / y / z: {_num(pa["x"])} / {_num(pa["y"])} / '
              f'{_num(pa["z"])} mm (bias {_num(bias["x"])} / {_num(bias["y"])} / '
              f'{_num(bias["z"])} mm).']
    if a is None:
        lines += ["The estimate's orientation is Rz(in-image angle) (its status says "
                  '`orientation: image_angle`, or the recording has no status): no 3D axis '
                  'to score.']
    else:
        lines += [f"Axis: the estimate's x axis against the marker's (the shaft toward the "
                  f'tip); {a["flipped_frames"]} frames point the wrong way (directed > 90 deg).']
    return lines + ['']


def write_plots_3d(series: Series3D | None, out_dir: Path) -> list[Path]:
    """Write the 3D error over time and the error against depth; return the files."""
    if series is None or series.t_s.size == 0:
        return []
    # matplotlib only when plotting (as scoring.plots): it costs ~1 s to import.
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    files = []
    fig, ax = plt.subplots(2 if series.axis_directed_deg is not None else 1, 1,
                           figsize=(9, 6 if series.axis_directed_deg is not None else 3.5),
                           squeeze=False, sharex=True)
    e = series.error_mm
    for i, name in enumerate('xyz'):
        ax[0, 0].plot(series.t_s, e[:, i], lw=0.8, label=f'{name}')
    ax[0, 0].plot(series.t_s, np.linalg.norm(e, axis=1), 'k', lw=1.0, label='|3D|')
    ax[0, 0].set_ylabel('estimate - truth (mm)')
    ax[0, 0].legend(loc='upper right', ncol=4, fontsize=8)
    ax[0, 0].grid(alpha=0.3)
    if series.axis_directed_deg is not None:
        ax[1, 0].plot(series.t_s, series.axis_directed_deg, 'C3', lw=0.8)
        ax[1, 0].set_ylabel('axis error (deg)')
        ax[1, 0].grid(alpha=0.3)
    ax[-1, 0].set_xlabel('time (s)')
    fig.suptitle('3D error over time')
    fig.tight_layout()
    path = out_dir / 'error_3d_time.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    fig, ax = plt.subplots(1, 1, figsize=(6, 4))
    ax.scatter(series.truth_depth_mm, e[:, 2], s=4, label='depth z')
    ax.scatter(series.truth_depth_mm, np.linalg.norm(e, axis=1), s=4, label='|3D|')
    ax.set_xlabel('truth depth (mm)')
    ax.set_ylabel('error (mm)')
    ax.axhline(0.0, color='k', lw=0.5)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title('3D error against depth')
    fig.tight_layout()
    path = out_dir / 'error_3d_depth.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    return files
