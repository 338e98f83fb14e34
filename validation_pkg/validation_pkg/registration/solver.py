"""
The camera registration's solver: the rigid transform T_cam_rcm from 3D-2D correspondences.

Input: the marker's position in the PSM's remote-centre frame (``PSM1_rcm``, by the kinematics
from the joint states) and its pixel position in the image (by the tracker), one pair per
frame, plus the camera matrix K. Output: T_cam_rcm, which maps a point of ``PSM1_rcm`` into
``ECM_camera_optical``.

Steps:

1. The geometry of the 3D path is checked first (principal axes of the points): too little
   spread, a collinear path (a rotation about the line is free) or a planar one (planar PnP
   has the two-fold flip ambiguity, and a nearly planar cloud leaves depth and tilt traded
   against each other) is refused with the measured extents.
2. Frames are selected for conditioning: farthest-point sampling in 3D, so that a path that
   lingers in one place does not outweigh the rest, up to ``max_frames``.
3. A robust PnP (OpenCV's RANSAC over EPnP minimal sets) rejects outliers, which are left out,
   not averaged in.
4. Levenberg-Marquardt on the reprojection error of the inliers refines the transform; the
   inliers are then taken again at a threshold from the residuals' own spread (median absolute
   deviation), and the refinement repeated.
5. The condition number of the reprojection Jacobian (rotation scaled by the cloud's radius,
   so that both blocks are in metres) is reported; above ``max_condition`` it is refused.

`kabsch_umeyama` fits 3D-3D correspondences (stereo estimates give the marker in 3D).
No rclpy here.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from validation_pkg.errors import RegistrationError


@dataclass(frozen=True)
class SolverOptions:
    """Thresholds of the solver (defaults measured on the simulated recordings)."""

    ransac_threshold_px: float = 4.0
    ransac_iterations: int = 500
    ransac_confidence: float = 0.999
    max_frames: int = 400
    min_frames: int = 12
    min_spread_m: float = 0.01
    min_axis_ratio: float = 0.05
    max_condition: float = 1.0e4
    mad_factor: float = 4.0
    seed: int = 0


@dataclass(frozen=True)
class Geometry:
    """Extents of a 3D path: standard deviations along its principal axes (m, descending)."""

    sigma_m: tuple[float, float, float]

    @property
    def ratios(self) -> tuple[float, float]:
        """Return the second and third extents over the first."""
        s0 = max(self.sigma_m[0], 1e-15)
        return (self.sigma_m[1] / s0, self.sigma_m[2] / s0)


@dataclass(frozen=True)
class Solution:
    """A registration: the transform, how well it fits, and which frames made it."""

    T_cam_rcm: NDArray[np.float64]
    residual_px: NDArray[np.float64]
    selected: NDArray[np.int64]
    inliers: NDArray[np.int64]
    condition_number: float
    geometry: Geometry
    ransac_inliers: int

    @property
    def reprojection_rmse_px(self) -> float:
        """Return the RMS reprojection error over the inliers (px)."""
        r = self.residual_px[self.inliers]
        return float(np.sqrt(np.mean(r * r))) if r.size else math.nan


def path_geometry(xyz_m: ArrayLike) -> Geometry:
    """Return the principal extents (standard deviations, m) of a set of 3D points."""
    p = np.asarray(xyz_m, dtype=np.float64).reshape(-1, 3)
    if len(p) < 2:
        return Geometry((0.0, 0.0, 0.0))
    centred = p - p.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False) / math.sqrt(len(p))
    s = np.concatenate([s, np.zeros(3 - s.size)])
    return Geometry((float(s[0]), float(s[1]), float(s[2])))


def check_geometry(geometry: Geometry, options: SolverOptions = SolverOptions()) -> None:
    """
    Refuse a path that cannot determine the transform.

    :raises RegistrationError: too little spread, a collinear or a planar path (with the
        extents measured and the threshold).
    """
    s0, s1, s2 = geometry.sigma_m
    r1, r2 = geometry.ratios
    extents = f'extents {s0 * 1e3:.2f}, {s1 * 1e3:.2f}, {s2 * 1e3:.2f} mm'
    if s0 < options.min_spread_m:
        raise RegistrationError(
            f'too little motion: the marker path spreads {s0 * 1e3:.2f} mm along its main '
            f'axis, at least {options.min_spread_m * 1e3:.1f} mm needed ({extents})')
    if r1 < options.min_axis_ratio:
        raise RegistrationError(
            f'the marker path is collinear ({extents}; second over first {r1:.3f} < '
            f'{options.min_axis_ratio}): a rotation about the line is not determined')
    if r2 < options.min_axis_ratio:
        raise RegistrationError(
            f'the marker path is planar ({extents}; third over first {r2:.3f} < '
            f'{options.min_axis_ratio}): the transform is ambiguous; move the instrument in '
            'depth (insertion) as well')


def farthest_point_selection(xyz_m: ArrayLike, count: int) -> NDArray[np.int64]:
    """
    Return the sorted indices of up to ``count`` points spread over the cloud.

    Farthest-point sampling, started at the point farthest from the centroid (deterministic).
    """
    p = np.asarray(xyz_m, dtype=np.float64).reshape(-1, 3)
    n = len(p)
    if count >= n:
        return np.arange(n, dtype=np.int64)
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = int(np.argmax(np.linalg.norm(p - p.mean(axis=0), axis=1)))
    dist = np.linalg.norm(p - p[chosen[0]], axis=1)
    for i in range(1, count):
        chosen[i] = int(np.argmax(dist))
        dist = np.minimum(dist, np.linalg.norm(p - p[chosen[i]], axis=1))
    return np.sort(chosen)


def transform_from_rt(rvec: ArrayLike, tvec: ArrayLike) -> NDArray[np.float64]:
    """Return the 4x4 transform of an OpenCV rotation vector and translation."""
    t = np.eye(4)
    t[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))[0]
    t[:3, 3] = np.asarray(tvec, dtype=np.float64).ravel()
    return t


def _dist(dist_coeffs: ArrayLike | None) -> NDArray[np.float64] | None:
    """Return OpenCV's distortion vector, or None for an ideal (or all-zero) lens."""
    if dist_coeffs is None:
        return None
    d = np.asarray(dist_coeffs, dtype=np.float64).ravel()
    return d if d.size and np.any(d != 0.0) else None


def project(k_matrix: ArrayLike, T_cam_rcm: ArrayLike, xyz_rcm_m: ArrayLike,
            dist_coeffs: ArrayLike | None = None) -> NDArray[np.float64]:
    """Return the pixels (N x 2) of points of the RCM frame under a transform, K and D."""
    k = np.asarray(k_matrix, dtype=np.float64)
    t = np.asarray(T_cam_rcm, dtype=np.float64)
    xyz = np.asarray(xyz_rcm_m, dtype=np.float64).reshape(-1, 3)
    d = _dist(dist_coeffs)
    if d is not None:
        uv, _ = cv2.projectPoints(xyz, cv2.Rodrigues(t[:3, :3])[0], t[:3, 3].reshape(3, 1), k,
                                  d)
        return uv.reshape(-1, 2)
    uvw = (xyz @ t[:3, :3].T + t[:3, 3]) @ k.T
    return uvw[:, :2] / uvw[:, 2:3]


def reprojection_residual_px(k_matrix: ArrayLike, T_cam_rcm: ArrayLike, xyz_rcm_m: ArrayLike,
                             uv_px: ArrayLike, dist_coeffs: ArrayLike | None = None
                             ) -> NDArray[np.float64]:
    """Return the reprojection error of each correspondence (px)."""
    uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    return np.linalg.norm(project(k_matrix, T_cam_rcm, xyz_rcm_m, dist_coeffs) - uv, axis=1)


def condition_number(k_matrix: ArrayLike, T_cam_rcm: ArrayLike, xyz_rcm_m: ArrayLike,
                     dist_coeffs: ArrayLike | None = None) -> float:
    """
    Return the condition number of the reprojection Jacobian with respect to the transform.

    The rotation columns are scaled by the RMS radius of the cloud about its centroid, so that
    a unit of each parameter moves a point about as far (m); the translation is the camera's.
    """
    p = np.asarray(xyz_rcm_m, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(T_cam_rcm, dtype=np.float64)
    rvec = cv2.Rodrigues(t[:3, :3])[0]
    _, jac = cv2.projectPoints(p, rvec, t[:3, 3].reshape(3, 1),
                               np.asarray(k_matrix, dtype=np.float64), _dist(dist_coeffs))
    j = np.asarray(jac[:, :6], dtype=np.float64)
    radius_m = float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1))))
    j = j.copy()
    j[:, :3] /= max(radius_m, 1e-9)
    s = np.linalg.svd(j, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def _refine(points: NDArray[np.float64], pixels: NDArray[np.float64], k: NDArray[np.float64],
            d: NDArray[np.float64] | None, rvec: NDArray[np.float64], tvec: NDArray[np.float64]
            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-12)
    rvec, tvec = cv2.solvePnPRefineLM(points, pixels, k, d, rvec.copy(), tvec.copy(),
                                      criteria)
    return rvec, tvec


def solve_pnp(xyz_rcm_m: ArrayLike, uv_px: ArrayLike, k_matrix: ArrayLike,
              options: SolverOptions = SolverOptions(),
              dist_coeffs: ArrayLike | None = None) -> Solution:
    """
    Estimate T_cam_rcm from marker positions in the RCM frame and their pixels.

    :param dist_coeffs: the camera's distortion (OpenCV order: k1 k2 p1 p2 [k3 ...], as
        ``plumb_bob`` and ``rational_polynomial`` camera infos give it) when the pixels are
        those of the distorted image; None or zeros: an ideal pinhole.

    :raises RegistrationError: too few frames, a path that cannot determine the transform,
        RANSAC finding no consensus, or an ill-conditioned solution.
    """
    points = np.ascontiguousarray(np.asarray(xyz_rcm_m, dtype=np.float64).reshape(-1, 3))
    pixels = np.ascontiguousarray(np.asarray(uv_px, dtype=np.float64).reshape(-1, 2))
    k = np.asarray(k_matrix, dtype=np.float64).reshape(3, 3)
    d = _dist(dist_coeffs)
    if len(points) != len(pixels):
        raise RegistrationError(f'{len(points)} 3D points but {len(pixels)} pixels')
    finite = np.all(np.isfinite(points), axis=1) & np.all(np.isfinite(pixels), axis=1)
    if int(finite.sum()) < options.min_frames:
        raise RegistrationError(f'{int(finite.sum())} usable frames, at least '
                                f'{options.min_frames} needed')
    geometry = path_geometry(points[finite])
    check_geometry(geometry, options)
    usable = np.flatnonzero(finite)
    selected = usable[farthest_point_selection(points[usable], options.max_frames)]
    sp, su = points[selected], pixels[selected]
    cv2.setRNGSeed(options.seed)
    ok, rvec, tvec, ransac = cv2.solvePnPRansac(
        sp, su, k, d, iterationsCount=options.ransac_iterations,
        reprojectionError=options.ransac_threshold_px, confidence=options.ransac_confidence,
        flags=cv2.SOLVEPNP_EPNP)
    if not ok or ransac is None or len(ransac) < options.min_frames:
        found = 0 if ransac is None else len(ransac)
        raise RegistrationError(
            f'no consistent transform: RANSAC kept {found} of {len(selected)} frames within '
            f'{options.ransac_threshold_px} px (at least {options.min_frames} needed); are the '
            'estimates and joint states of the same run, and K right?')
    inl = np.asarray(ransac, dtype=np.int64).ravel()
    rvec, tvec = _refine(sp[inl], su[inl], k, d, rvec, tvec)
    for _ in range(3):
        t = transform_from_rt(rvec, tvec)
        res = reprojection_residual_px(k, t, sp, su, d)
        med = float(np.median(res[inl]))
        mad = float(np.median(np.abs(res[inl] - med)))
        limit = min(options.ransac_threshold_px, med + options.mad_factor * 1.4826 * mad)
        new = np.flatnonzero(res <= max(limit, 1e-6)).astype(np.int64)
        if len(new) < options.min_frames:
            break
        same = np.array_equal(new, inl)
        inl = new
        rvec, tvec = _refine(sp[inl], su[inl], k, d, rvec, tvec)
        if same:
            break
    t = transform_from_rt(rvec, tvec)
    depth = (sp[inl] @ t[:3, :3].T + t[:3, 3])[:, 2]
    if np.any(depth <= 0):
        raise RegistrationError('the solution puts the marker behind the camera; the '
                                'correspondences do not fit a camera looking at the PSM')
    cond = condition_number(k, t, sp[inl], d)
    if not math.isfinite(cond) or cond > options.max_condition:
        raise RegistrationError(f'the transform is ill-conditioned (condition number '
                                f'{cond:.3g} > {options.max_condition:.3g}): move the '
                                'instrument over more of the image and in depth')
    residual = reprojection_residual_px(k, t, points, pixels, d)
    residual[~finite] = math.nan
    return Solution(T_cam_rcm=t, residual_px=residual, selected=selected,
                    inliers=selected[inl], condition_number=cond, geometry=geometry,
                    ransac_inliers=int(len(ransac)))


def kabsch_umeyama(src_m: ArrayLike, dst_m: ArrayLike, with_scale: bool = False
                   ) -> tuple[NDArray[np.float64], float]:
    """
    Return the rigid (or similarity) transform T with dst = s R src + t, least squares.

    Umeyama's closed form (1991): the SVD of the cross-covariance, with the reflection
    corrected. :returns: (T 4x4 with R and t, scale s; s = 1 unless with_scale).
    :raises RegistrationError: fewer than 3 pairs, or all source points collinear.
    """
    src = np.asarray(src_m, dtype=np.float64).reshape(-1, 3)
    dst = np.asarray(dst_m, dtype=np.float64).reshape(-1, 3)
    if len(src) != len(dst) or len(src) < 3:
        raise RegistrationError(f'a 3D-3D fit needs at least 3 pairs (got {len(src)} and '
                                f'{len(dst)})')
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    cov = b.T @ a / len(src)
    u, d, vt = np.linalg.svd(cov)
    if d[1] <= 1e-12 * max(d[0], 1e-300):
        raise RegistrationError('a 3D-3D fit needs points that are not collinear')
    s_fix = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s_fix[2, 2] = -1.0
    r = u @ s_fix @ vt
    scale = 1.0
    if with_scale:
        var_s = float(np.mean(np.sum(a * a, axis=1)))
        scale = float(np.trace(np.diag(d) @ s_fix) / var_s)
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = mu_d - scale * r @ mu_s
    return t, scale


def transform_error(T_est: ArrayLike, T_ref: ArrayLike) -> tuple[float, float]:
    """Return (translation error m, rotation error deg) between two 4x4 transforms."""
    a, b = np.asarray(T_est, dtype=np.float64), np.asarray(T_ref, dtype=np.float64)
    dr = a[:3, :3] @ b[:3, :3].T
    cos = max(-1.0, min(1.0, (float(np.trace(dr)) - 1.0) / 2.0))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), math.degrees(math.acos(cos))
