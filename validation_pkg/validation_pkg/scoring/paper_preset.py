"""
The paper's published calibration, as printed, scored on a recording (the preset row).

`tracker_pkg/config/paper_published_calibration.yaml` holds eq. 5-8 (0.0245 cm per pixel and
the two SP -> GP quadratics), eq. 20-21 (the truth's offsets 0.099 and 0.043 m and the
printed division by 100) and eq. 22-24 (R_GP = atan2(R32, R33) in degrees, mapped by
0.0812 R^2 + 2.8828 R + 20.89). Here the estimate's pixels go through eq. 5-8, the truth
position through eq. 20-21 and the truth rotation through eq. 22-24, exactly as printed, and
R^2 (eq. 33) compares them.

Why the numbers do not transfer: they were fitted on the paper's Gazebo camera, image size
and robot-base truth frame; here the truth is in the camera's optical frame at another
distance and resolution, so the offsets, scales and quadratic terms describe a different
mapping (the R^2 can be far below 0, eq. 33 penalises any scale or offset error).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from common_pkg.errors import YamlInputError
from common_pkg.yaml_io import load_yaml
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core.image_geometry import wrap_angle_deg
from tracker_pkg.core.projection import load_calibration
from tracker_pkg.errors import TrackerError
from validation_pkg.calibration.fit import QuadraticFit, read_rotation_coeffs
from validation_pkg.errors import CalibrationFitError
from validation_pkg.scoring.evaluate import MatchedSeries
from validation_pkg.scoring.metrics import r2_percent

PRESET_FILE = 'paper_published_calibration.yaml'


def preset_path() -> Path | None:
    """Return the installed preset file (None when tracker_pkg's share is not found)."""
    try:
        path = Path(get_package_share_directory('tracker_pkg')) / 'config' / PRESET_FILE
    except PackageNotFoundError:
        return None
    return path if path.is_file() else None


def _truth_block(path: Path) -> tuple[tuple[float, float], float, tuple[tuple[int, int], ...]]:
    data = load_yaml(path)
    block = data.get('paper_truth') if isinstance(data, dict) else None
    if not isinstance(block, dict):
        raise CalibrationFitError(f'{path}: no paper_truth block (eq. 20-23)')
    try:
        offsets = tuple(float(v) for v in block['offsets_m'])
        scale = float(block['scale'])
        elements = tuple((int(r), int(c)) for r, c in block['rotation_elements'])
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationFitError(f'{path}: paper_truth: {exc}') from None
    if len(offsets) != 2 or len(elements) != 2 or not all(
            1 <= i <= 3 for e in elements for i in e) or not math.isfinite(scale):
        raise CalibrationFitError(f'{path}: paper_truth: 2 offsets, a scale and 2 elements '
                                  '(1-based row, column)')
    return offsets, scale, elements  # type: ignore[return-value]


def truth_rotation_deg(rotation: NDArray[np.float64],
                       elements: tuple[tuple[int, int], ...]) -> NDArray[np.float64]:
    """Return eq. 22-23: atan2 of the two rotation-matrix elements (1-based), in degrees."""
    r = np.asarray(rotation, dtype=np.float64).reshape(-1, 3, 3)
    (a_r, a_c), (b_r, b_c) = elements
    return np.degrees(np.arctan2(r[:, a_r - 1, a_c - 1], r[:, b_r - 1, b_c - 1]))


def score_paper_preset(series: MatchedSeries, path: Path | None = None) -> dict[str, Any]:
    """Return the preset's R^2 (JSON-ready); evaluated False when the file is unusable."""
    path = path or preset_path()
    if path is None:
        return {'evaluated': False, 'reason': f'{PRESET_FILE} not found in tracker_pkg'}
    if len(series.t_ns) < 3:
        return {'evaluated': False, 'reason': 'fewer than 3 matched frames'}
    try:
        cal = load_calibration(str(path))
        rot = read_rotation_coeffs(path)
        offsets, scale, elements = _truth_block(path)
    except (TrackerError, CalibrationFitError, YamlInputError) as exc:
        return {'evaluated': False, 'reason': str(exc)}
    if rot is None:
        return {'evaluated': False, 'reason': f'{path}: no truth_rotation (eq. 24)'}
    sp_cm = series.est_uv * cal.paper.cm_per_px
    est = np.stack([QuadraticFit(cal.paper.x_coeffs, 0, 0, 0)(sp_cm[:, 0]),
                    QuadraticFit(cal.paper.y_coeffs, 0, 0, 0)(sp_cm[:, 1])], axis=1)
    truth = np.stack([(offsets[0] - series.truth_xyz[:, 0]) * scale,
                      (offsets[1] - series.truth_xyz[:, 1]) * scale], axis=1)
    truth_rot = QuadraticFit(rot, 0, 0, 0)(truth_rotation_deg(series.truth_rot, elements))
    est_angle = np.abs(wrap_angle_deg(series.est_angle))
    r2 = {'x': r2_percent(truth[:, 0], est[:, 0]), 'y': r2_percent(truth[:, 1], est[:, 1]),
          'angle': r2_percent(truth_rot, est_angle)}
    r2['overall'] = float(np.mean([r2['x'], r2['y'], r2['angle']]))
    return {'evaluated': True, 'calibration': str(path),
            'x_coeffs': list(cal.paper.x_coeffs), 'y_coeffs': list(cal.paper.y_coeffs),
            'rotation_coeffs': list(rot), 'truth_offsets_m': list(offsets),
            'truth_scale': scale, 'r2_percent': r2,
            'why_not_transferable': (
                "fitted on the paper's Gazebo camera, image size and robot-base truth frame; "
                "here the truth is in the camera's optical frame at another distance and "
                'resolution, so its offsets, scales and quadratic terms describe another '
                'mapping')}


def paper_preset_section(scores: dict[str, Any]) -> list[str]:
    """Return the report's rows comparing identity default, fitted chain and preset."""
    preset = scores.get('paper_preset') or {}
    if not preset.get('evaluated'):
        return ['', f"Paper's published preset not scored: {preset.get('reason', 'n/a')}."]
    before = scores.get('paper_chain_before_calibration', {})
    chain = scores.get('paper_chain', {})

    def cell(block: dict[str, Any], key: str) -> str:
        value = block.get('r2_percent', {}).get(key) if block.get('evaluated') else None
        return f'{value:.2f}' if isinstance(value, float) else 'n/a'

    lines = ['', "## The paper's chain: identity default, fitted, and the paper's published "
             'preset', '', '| R^2 (%) | identity (shipped default) | fitted on this recording | '
             "paper's published numbers |", '|---|---|---|---|']
    for key, label in (('x', 'X'), ('y', 'Y'), ('angle', 'rotation'), ('overall', 'overall')):
        lines.append(f'| {label} | {cell(before, key)} | {cell(chain, key)} | '
                     f'{cell(preset, key)} |')
    lines += ['', "The paper's numbers (eq. 5-8, 20-24, `tracker_pkg/config/"
              f"{PRESET_FILE}`) do not transfer: {preset['why_not_transferable']}."]
    return lines
