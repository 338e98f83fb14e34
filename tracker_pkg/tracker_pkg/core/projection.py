"""
Pixels to a position in ECM_camera_optical: the pinhole projection and the paper's chain.

- `pinhole` (default): back-project the centroid through the camera matrix K (from the camera
  info) at a working depth (a parameter, or `depth_m` of the calibration file).
- `paper`: the paper's screen plane (SP, eq. 5-6: 0.0245 cm per pixel from the image's top-left
  corner) then the global plane (GP) by one quadratic per axis (eq. 7-8),
  `X_gp_cm = a0 + a1 * x_sp_cm + a2 * x_sp_cm^2` and `Y_gp_cm = b0 + b1 * y_sp_cm + b2 *
  y_sp_cm^2`, with the coefficients from a calibration file. The result is taken as x and y of
  the optical frame (cm -> m) at the working depth.

Calibration file (YAML, written by validation_pkg's calibrate_tracker)::

    format: tracker_calibration/1
    depth_m: 0.15                 # optional: working depth of both projections
    paper:                        # optional: defaults below
      cm_per_px: 0.0245
      x_coeffs: [a0, a1, a2]      # eq. 7, cm
      y_coeffs: [b0, b1, b2]      # eq. 8, cm

Other top-level keys (e.g. fit residuals) are allowed and ignored. The paper's own GP
coefficients are not given in a usable form in the materials of this project, so the default
is the identity (GP = SP: a = b = [0, 1, 0]), documented in docs/tracker.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any, Sequence

from common_pkg.errors import YamlInputError
from common_pkg.yaml_io import load_yaml
import numpy as np
from numpy.typing import ArrayLike, NDArray
from tracker_pkg.core.image_geometry import back_project_pixel, CM_PER_M, CM_PER_PIXEL
from tracker_pkg.errors import CalibrationError
import yaml

PROJECTIONS = ('pinhole', 'paper')
CALIBRATION_FORMAT = 'tracker_calibration/1'
IDENTITY_QUADRATIC = (0.0, 1.0, 0.0)


@dataclass(frozen=True)
class PaperCalibration:
    """The paper's SP -> GP chain: pixel scale and one quadratic per axis (cm)."""

    cm_per_px: float = CM_PER_PIXEL
    x_coeffs: tuple[float, float, float] = IDENTITY_QUADRATIC
    y_coeffs: tuple[float, float, float] = IDENTITY_QUADRATIC


@dataclass(frozen=True)
class Calibration:
    """What a calibration file holds: an optional working depth and the paper's chain."""

    depth_m: float | None = None
    paper: PaperCalibration = field(default_factory=PaperCalibration)


def quadratic(coeffs: Sequence[float], x: ArrayLike) -> NDArray[np.float64]:
    """Evaluate c0 + c1 x + c2 x^2."""
    xa = np.asarray(x, dtype=np.float64)
    return coeffs[0] + coeffs[1] * xa + coeffs[2] * xa * xa


def screen_plane_cm(u_px: float, v_px: float, cm_per_px: float = CM_PER_PIXEL
                    ) -> tuple[float, float]:
    """Return the paper's screen-plane coordinates (eq. 5-6) of a pixel, in cm."""
    return (u_px * cm_per_px, v_px * cm_per_px)


def paper_position_m(u_px: float, v_px: float, calibration: PaperCalibration,
                     depth_m: float) -> tuple[float, float, float]:
    """Return the position by the paper's chain: SP (eq. 5-6), GP (eq. 7-8), cm -> m."""
    x_sp, y_sp = screen_plane_cm(u_px, v_px, calibration.cm_per_px)
    x_gp = float(quadratic(calibration.x_coeffs, x_sp))
    y_gp = float(quadratic(calibration.y_coeffs, y_sp))
    return (x_gp / CM_PER_M, y_gp / CM_PER_M, depth_m)


def pinhole_position_m(k_matrix: ArrayLike, u_px: float, v_px: float,
                       depth_m: float) -> tuple[float, float, float]:
    """Return the point at depth_m in the optical frame seen at pixel (u, v)."""
    p = back_project_pixel(k_matrix, u_px, v_px, depth_m)
    return (float(p[0]), float(p[1]), float(p[2]))


def _coeffs(value: Any, key: str, path: Path) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise CalibrationError(f'{path}: paper.{key} must be a list of 3 numbers, got {value!r}')
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise CalibrationError(
            f'{path}: paper.{key} must be a list of 3 numbers, got {value!r}') from None
    if not all(math.isfinite(v) for v in out):
        raise CalibrationError(f'{path}: paper.{key} must be finite, got {value!r}')
    return out  # type: ignore[return-value]


def _positive(value: Any, key: str, path: Path) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise CalibrationError(f'{path}: {key} must be a number, got {value!r}') from None
    if not math.isfinite(out) or out <= 0.0:
        raise CalibrationError(f'{path}: {key} must be a finite number > 0, got {value!r}')
    return out


def load_calibration(path: str | Path) -> Calibration:
    """
    Read a calibration file (format in this module's docstring).

    :raises CalibrationError: missing or unreadable file, wrong format, invalid values.
    """
    p = Path(path)
    if not p.exists():
        raise CalibrationError(f'{p}: calibration file not found')
    try:
        data = load_yaml(p)
    except YamlInputError as exc:
        # One line that names the file (nesting bounded).
        raise CalibrationError(f'cannot read calibration file: {exc}') from None
    if not isinstance(data, dict):
        raise CalibrationError(f'{p}: expected a mapping with format: {CALIBRATION_FORMAT}')
    if data.get('format') != CALIBRATION_FORMAT:
        raise CalibrationError(
            f'{p}: format must be {CALIBRATION_FORMAT!r}, got {data.get("format")!r}')
    depth = data.get('depth_m')
    depth_m = None if depth is None else _positive(depth, 'depth_m', p)
    paper_data = data.get('paper') or {}
    if not isinstance(paper_data, dict):
        raise CalibrationError(f'{p}: paper must be a mapping, got {paper_data!r}')
    unknown = set(paper_data) - {'cm_per_px', 'x_coeffs', 'y_coeffs'}
    if unknown:
        raise CalibrationError(f'{p}: unknown key(s) in paper: {", ".join(sorted(unknown))}')
    default = PaperCalibration()
    paper = PaperCalibration(
        cm_per_px=_positive(paper_data.get('cm_per_px', default.cm_per_px),
                            'paper.cm_per_px', p),
        x_coeffs=_coeffs(paper_data.get('x_coeffs', list(default.x_coeffs)), 'x_coeffs', p),
        y_coeffs=_coeffs(paper_data.get('y_coeffs', list(default.y_coeffs)), 'y_coeffs', p))
    return Calibration(depth_m=depth_m, paper=paper)


def save_calibration(path: str | Path, calibration: Calibration,
                     extra: dict[str, Any] | None = None) -> None:
    """
    Write a calibration file that load_calibration reads back.

    :param extra: more top-level keys to store (e.g. fit residuals); ignored by the tracker.
    """
    data: dict[str, Any] = {'format': CALIBRATION_FORMAT}
    if calibration.depth_m is not None:
        data['depth_m'] = float(calibration.depth_m)
    data['paper'] = {
        'cm_per_px': float(calibration.paper.cm_per_px),
        'x_coeffs': [float(c) for c in calibration.paper.x_coeffs],
        'y_coeffs': [float(c) for c in calibration.paper.y_coeffs],
    }
    for key, value in (extra or {}).items():
        if key in data:
            raise CalibrationError(f'extra key {key!r} would overwrite a calibration key')
        data[key] = value
    try:
        Path(path).write_text(yaml.safe_dump(data, sort_keys=False))
    except OSError as exc:
        raise CalibrationError(f'{path}: cannot write calibration file: {exc}') from None
