"""
Calibration of the paper's chain by least squares on a recording.

- SP -> GP quadratics (eq. 7-8): per axis ``GP = c0 + c1 SP + c2 SP^2`` with SP the screen
  plane in cm (pixels times 0.0245, from the image's top-left corner) and GP the truth in cm
  (the marker's x or y in ECM_camera_optical, eq. 20-21).
- Rotation quadratic (eq. 24): the truth rotation read from the rotation matrix, mapped onto
  the screen-plane angle (the paper's angle, ``abs(angle_deg)`` in [0, 180]).
- Working depth of the pinhole projection: the median truth depth (z).

The file written is the tracker's calibration format (``tracker_pkg.core.projection``); the
rotation fit and the residuals are extra top-level keys the tracker ignores.

The fits here read no recording (`calibration.from_bag` does, through the scorer's matching
step), so the scorer uses them for its paper chain without an import cycle.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

from common_pkg.errors import YamlInputError
from common_pkg.yaml_io import load_yaml
import numpy as np
from numpy.typing import ArrayLike, NDArray
from tracker_pkg.core.image_geometry import CM_PER_M, CM_PER_PIXEL
from tracker_pkg.core.projection import Calibration, PaperCalibration, save_calibration
from tracker_pkg.errors import TrackerError
from validation_pkg.errors import CalibrationFitError

MIN_SAMPLES = 6
ROTATION_KEY = 'truth_rotation'
FIT_KEY = 'fit'


@dataclass(frozen=True)
class QuadraticFit:
    """A least-squares quadratic y = c0 + c1 x + c2 x^2 and its residuals."""

    coeffs: tuple[float, float, float]
    rmse: float
    max_abs: float
    samples: int

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """Evaluate the quadratic."""
        xa = np.asarray(x, dtype=np.float64)
        c0, c1, c2 = self.coeffs
        return c0 + c1 * xa + c2 * xa * xa


def fit_quadratic(x: ArrayLike, y: ArrayLike, what: str = 'quadratic') -> QuadraticFit:
    """
    Fit y = c0 + c1 x + c2 x^2 by least squares.

    :raises CalibrationFitError: fewer than MIN_SAMPLES finite pairs, or x spans fewer than 3
        distinct values (a quadratic is not determined).
    """
    xa = np.asarray(x, dtype=np.float64).ravel()
    ya = np.asarray(y, dtype=np.float64).ravel()
    if xa.shape != ya.shape:
        raise CalibrationFitError(f'{what}: {xa.size} x values but {ya.size} y values')
    keep = np.isfinite(xa) & np.isfinite(ya)
    xa, ya = xa[keep], ya[keep]
    if xa.size < MIN_SAMPLES:
        raise CalibrationFitError(f'{what}: {xa.size} samples, at least {MIN_SAMPLES} needed')
    if np.unique(np.round(xa, 9)).size < 3:
        raise CalibrationFitError(f'{what}: the samples do not vary enough to fit a quadratic')
    # Centre and scale x for conditioning, then convert back to plain coefficients.
    # numpy scalars, not floats: an absurd input (1e300) overflows to inf instead of raising
    # OverflowError, and is refused below.
    with np.errstate(all='ignore'):
        mu, sigma = xa.mean(), xa.std()
        sigma = sigma if sigma > 0.0 else np.float64(1.0)
        z = (xa - mu) / sigma
        finite = bool(np.isfinite(z).all() and np.isfinite(ya).all())
        if finite:
            d0, d1, d2 = np.linalg.lstsq(np.vander(z, 3, increasing=True), ya, rcond=None)[0]
            c2 = d2 / sigma ** 2
            c1 = d1 / sigma - 2.0 * d2 * mu / sigma ** 2
            c0 = d0 - d1 * mu / sigma + d2 * mu ** 2 / sigma ** 2
            fit = QuadraticFit((float(c0), float(c1), float(c2)), 0.0, 0.0, int(xa.size))
            r = fit(xa) - ya
            finite = bool(np.isfinite(fit.coeffs).all() and np.isfinite(r).all())
    if not finite:
        raise CalibrationFitError(
            f'{what}: the fit overflows (|x| up to {np.abs(xa).max():.3g}, |y| up to '
            f'{np.abs(ya).max():.3g}): the samples hold absurd values')
    return QuadraticFit(fit.coeffs, float(np.sqrt(np.mean(r * r))), float(np.abs(r).max()),
                        int(xa.size))


def paper_truth_rotation_deg(rotation: ArrayLike) -> NDArray[np.float64]:
    """
    Return the truth rotation read from rotation matrices, as eq. 22-23 do, in [0, 180].

    The paper takes atan2 of two rotation-matrix elements in its own frame convention; here
    the corresponding reading is the direction of the marker's x axis (the shaft) in the
    camera's x-y plane, ``atan2(-R00, R10)``, orthographic (no perspective), made unsigned
    as the paper's angle is. Eq. 24 then maps it onto the screen-plane angle.
    """
    r = np.asarray(rotation, dtype=np.float64).reshape(-1, 3, 3)
    return np.abs(np.degrees(np.arctan2(-r[:, 0, 0], r[:, 1, 0])))


@dataclass(frozen=True)
class CalibrationFit:
    """The fitted paper chain and the working depth."""

    x: QuadraticFit
    y: QuadraticFit
    rotation: QuadraticFit
    depth_m: float
    cm_per_px: float
    source: str
    samples: int
    warnings: tuple[str, ...] = ()

    def residuals(self) -> dict[str, Any]:
        """Return the fit residuals as plain numbers (for the file and the CLI)."""
        return {
            'samples': self.samples, 'pixel_source': self.source,
            'x_rmse_cm': self.x.rmse, 'x_max_cm': self.x.max_abs,
            'y_rmse_cm': self.y.rmse, 'y_max_cm': self.y.max_abs,
            'rotation_rmse_deg': self.rotation.rmse, 'rotation_max_deg': self.rotation.max_abs,
        }


def fit_paper_calibration(uv_px: ArrayLike, truth_xyz_m: ArrayLike, truth_rotation: ArrayLike,
                          image_angle_deg: ArrayLike, source: str = 'estimate',
                          cm_per_px: float = CM_PER_PIXEL) -> CalibrationFit:
    """
    Fit the SP -> GP quadratics, the rotation quadratic and the working depth.

    :param uv_px: image positions (N, 2) of the marker (the tracker's or the projected truth).
    :param truth_xyz_m: truth marker positions (N, 3) in the optical frame.
    :param truth_rotation: truth marker rotations (N, 3, 3) in the optical frame.
    :param image_angle_deg: the signed in-image angle (N,) whose paper form abs() is the SP
        angle the rotation quadratic maps onto.
    :raises CalibrationFitError: too few or degenerate samples.
    """
    uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    xyz = np.asarray(truth_xyz_m, dtype=np.float64).reshape(-1, 3)
    if uv.shape[0] != xyz.shape[0]:
        raise CalibrationFitError(f'{uv.shape[0]} image positions but {xyz.shape[0]} truth poses')
    sp = uv * cm_per_px
    gp = xyz[:, :2] * CM_PER_M
    fx = fit_quadratic(sp[:, 0], gp[:, 0], 'x (eq. 7)')
    fy = fit_quadratic(sp[:, 1], gp[:, 1], 'y (eq. 8)')
    raw = paper_truth_rotation_deg(truth_rotation)
    fr = fit_quadratic(raw, np.abs(np.asarray(image_angle_deg, dtype=np.float64)),
                       'rotation (eq. 24)')
    z = xyz[:, 2]
    z = z[np.isfinite(z) & (z > 0)]
    if z.size == 0:
        raise CalibrationFitError('no truth sample in front of the camera (z > 0)')
    return CalibrationFit(fx, fy, fr, float(np.median(z)), cm_per_px, source, int(uv.shape[0]))


def write_calibration_file(path: str | Path, fit: CalibrationFit, bag: str = '') -> None:
    """Write the tracker's calibration YAML with the rotation fit and residuals beside it."""
    calibration = Calibration(depth_m=fit.depth_m, paper=PaperCalibration(
        cm_per_px=fit.cm_per_px, x_coeffs=fit.x.coeffs, y_coeffs=fit.y.coeffs))
    extra = {
        ROTATION_KEY: {'coeffs': [float(c) for c in fit.rotation.coeffs],
                       'note': 'eq. 24: SP angle = c0 + c1 r + c2 r^2, r from the truth rotation'},
        FIT_KEY: {'bag': str(bag), **fit.residuals()},
    }
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        save_calibration(path, calibration, extra)
    except TrackerError as exc:
        raise CalibrationFitError(str(exc)) from None
    except OSError as exc:
        raise CalibrationFitError(f'{path}: cannot write calibration file: '
                                  f'{exc.strerror or exc} ({exc.filename})') from None


def read_rotation_coeffs(path: str | Path) -> tuple[float, float, float] | None:
    """Return the eq. 24 coefficients stored in a calibration file, or None when absent."""
    try:
        data = load_yaml(path)
    except YamlInputError as exc:
        raise CalibrationFitError(f'cannot read calibration file: {exc}') from None
    coeffs = (data or {}).get(ROTATION_KEY, {}) if isinstance(data, dict) else {}
    values = coeffs.get('coeffs') if isinstance(coeffs, dict) else None
    if values is None:
        return None
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        out = ()
    if len(out) != 3 or not all(math.isfinite(v) for v in out):
        raise CalibrationFitError(f'{path}: {ROTATION_KEY}.coeffs must be 3 finite numbers')
    return out  # type: ignore[return-value]


def format_residuals(fit: CalibrationFit) -> str:
    """Return the fit and its residuals as a few lines of text."""
    def c(q: QuadraticFit) -> str:
        return ', '.join(f'{v:.6g}' for v in q.coeffs)
    return '\n'.join([
        f'calibration from {fit.samples} samples (image positions: {fit.source})',
        f'  x  (eq. 7):  GP = [{c(fit.x)}]  residual RMSE {fit.x.rmse:.4f} cm, '
        f'max {fit.x.max_abs:.4f} cm',
        f'  y  (eq. 8):  GP = [{c(fit.y)}]  residual RMSE {fit.y.rmse:.4f} cm, '
        f'max {fit.y.max_abs:.4f} cm',
        f'  rotation (eq. 24): [{c(fit.rotation)}]  residual RMSE {fit.rotation.rmse:.3f} deg, '
        f'max {fit.rotation.max_abs:.3f} deg',
        f'  working depth (median truth z): {fit.depth_m:.4f} m'])
