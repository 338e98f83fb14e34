"""
The stereo endoscope: pairing the two eyes' images by stamp, and triangulating the band.

Pairing (`StereoPairer`): both images of a pair carry the same stamp. Each eye's images wait
in a bounded table (at most `max_pending` per eye, none older than `max_age_ns` behind the
newest stamp seen) until the other eye's image with the same stamp arrives; the pair then goes
out, in stamp order. Nothing waits forever, and every image is counted exactly once: paired,
unpaired (its partner never came: evicted by the bound or the age, or left at the end) or
dropped as old (it came after a newer pair had gone out: tracking it would run the tracker
backwards in time).

Triangulation (`StereoCameras`, `triangulate_band`), for a rectified pair as ROS's stereo
convention has it: the left projection P_l = K [I | 0] is the reference (the results are in
the left optical frame), the right one P_r = K' [I | t] with P_r[0, 3] = Tx = -fx * baseline,
the same rows 2 and 3 (same fy, cy: rectified, epipolar lines are image rows).

- The band's centre: its depth from the disparity. Two disparities are measured at the left
  centre's row: the points' (the two images of the band's centre) and the lines' (the
  horizontal offset of the right image line from the left centre); the lines' is exact along
  the line's normal but grows as 1 / sin(theta) with theta the line's angle to the epipolar
  rows, so the two are weighted by their variances (`point_sigma_px`, `line_sigma_px` /
  sin(theta)). The centre is on the left centre's ray at that depth: it projects exactly onto
  the left image's measurement.
- The silhouettes (`StereoConfig.band_radius_m`, set by the StereoEstimator from the tracker's
  band radius): a measured centre is the middle of the band's pixels, and under perspective
  the middle of a cylinder's outlines is off the image of its axis, outward from the principal
  point and differently in each eye (`silhouette_offset_px`): uncorrected, the depth comes out
  about r^2 / z short (0.2 - 0.25 mm on suture_stereo). With the radius, each eye's centre is
  corrected by the offset that the triangulated cylinder gives, and the pair triangulated
  again (`silhouette_passes`, 1: within ~1 um of the fixed point); the centre then projects
  onto the corrected left measurement.
- The shaft's axis: each image line and its camera's centre span a plane (pi = P^T l); the
  axis is the planes' intersection. A line along the epipolar rows puts both planes through
  the baseline (the same plane): when theta is under `min_epipolar_angle_deg` the axis comes
  instead from the band's two end points (the cylinder model's caps, each triangulated by its
  disparity) and is flagged (`axis_from_ends`); without them, the left line's direction in the
  plane of constant depth (flagged too). The axis's sign: toward the tip, as the left image's
  direction says.

Pure numpy; no ROS.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
import math
from typing import Callable, Generic, Sequence, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tracker_pkg.errors import TrackerError

T = TypeVar('T')
EYES = ('left', 'right')


class StereoError(TrackerError):
    """A pair of camera infos that is not a rectified stereo pair (one line, names the cause)."""


# --- pairing --------------------------------------------------------------------------------


@dataclass(frozen=True)
class PairCounts:
    """How the images of both eyes went: each image counted exactly once."""

    paired: int = 0
    unpaired_left: int = 0
    unpaired_right: int = 0
    dropped_old: int = 0
    pending_left: int = 0
    pending_right: int = 0


class StereoPairer(Generic[T]):
    """
    Pair left and right images by their stamp; bounded and counted.

    `add(eye, t_ns, item)` returns the pairs completed by that image, oldest first, as
    (t_ns, left_item, right_item). Not thread-safe: the caller holds a lock.
    """

    def __init__(self, max_pending: int = 4, max_age_ns: int = 200_000_000) -> None:
        """Keep at most max_pending images per eye, none older than max_age_ns."""
        if max_pending < 1:
            raise ValueError(f'max_pending must be >= 1, got {max_pending}')
        if max_age_ns < 0:
            raise ValueError(f'max_age_ns must be >= 0, got {max_age_ns}')
        self.max_pending = int(max_pending)
        self.max_age_ns = int(max_age_ns)
        self._pending: dict[str, OrderedDict[int, T]] = {e: OrderedDict() for e in EYES}
        self._newest_ns: int | None = None
        self._last_pair_ns: int | None = None
        self.paired = 0
        self.unpaired = dict.fromkeys(EYES, 0)
        self.dropped_old = 0

    @property
    def counts(self) -> PairCounts:
        """Return the counters (pending: waiting now for their partner)."""
        return PairCounts(self.paired, self.unpaired['left'], self.unpaired['right'],
                          self.dropped_old, len(self._pending['left']),
                          len(self._pending['right']))

    def add(self, eye: str, t_ns: int, item: T) -> list[tuple[int, T, T]]:
        """Add one eye's image; return the pairs it completes (at most one)."""
        if eye not in EYES:
            raise ValueError(f'eye must be one of {EYES}, got {eye!r}')
        t_ns = int(t_ns)
        other = 'right' if eye == 'left' else 'left'
        if self._last_pair_ns is not None and t_ns <= self._last_pair_ns:
            # A newer pair went out already (or this stamp's): too late to be tracked.
            self.dropped_old += 1
            if t_ns in self._pending[other]:
                del self._pending[other][t_ns]
                self.unpaired[other] += 1
            return []
        if self._newest_ns is None or t_ns > self._newest_ns:
            self._newest_ns = t_ns
        mine = self._pending[eye]
        if t_ns in self._pending[other]:
            partner = self._pending[other].pop(t_ns)
            left, right = (item, partner) if eye == 'left' else (partner, item)
            self.paired += 1
            self._last_pair_ns = t_ns
            # Anything older than this pair can no longer go out in order.
            for e in EYES:
                self._evict(e, lambda s: s < t_ns)
            self._evict_old()
            return [(t_ns, left, right)]
        if t_ns in mine:
            # The same eye twice with one stamp: the newer image replaces the older.
            self.unpaired[eye] += 1
            del mine[t_ns]
        mine[t_ns] = item
        while len(mine) > self.max_pending:
            oldest = min(mine)
            del mine[oldest]
            self.unpaired[eye] += 1
        self._evict_old()
        return []

    def flush(self) -> int:
        """Count every waiting image as unpaired and forget it; return how many."""
        n = 0
        for e in EYES:
            n += len(self._pending[e])
            self.unpaired[e] += len(self._pending[e])
            self._pending[e].clear()
        return n

    def _evict(self, eye: str, old: Callable[[int], bool]) -> None:
        table = self._pending[eye]
        for s in [s for s in table if old(s)]:
            del table[s]
            self.unpaired[eye] += 1

    def _evict_old(self) -> None:
        if self._newest_ns is None:
            return
        limit = self._newest_ns - self.max_age_ns
        for e in EYES:
            self._evict(e, lambda s: s < limit)


# --- triangulation --------------------------------------------------------------------------


_Rows = tuple[tuple[float, float, float, float], ...]


def _rows(p: NDArray[np.float64]) -> _Rows:
    """Return a 3x4 matrix as a tuple of rows of Python floats."""
    return tuple(tuple(float(c) for c in row) for row in np.asarray(p).tolist())


def _finite_matrix(p: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        m = np.asarray(p, dtype=np.float64).reshape(3, 4)
    except ValueError:
        raise StereoError(f'{name}: P must hold 12 numbers (3x4)') from None
    if not np.all(np.isfinite(m)):
        raise StereoError(f'{name}: P has non-finite values')
    return m


@dataclass(frozen=True)
class StereoCameras:
    """A rectified stereo pair from the two camera infos' P matrices (left is the reference)."""

    p_left: NDArray[np.float64]
    p_right: NDArray[np.float64]

    @staticmethod
    def from_projections(p_left: ArrayLike, p_right: ArrayLike,
                         rel_tol: float = 1e-6) -> 'StereoCameras':
        """
        Check and return a rectified pair.

        :raises StereoError: not 3x4, non-finite, non-positive focal lengths, a left P with a
            translation, rows 2 and 3 not the same (not rectified), or Tx >= 0.
        """
        pl = _finite_matrix(p_left, 'left camera info')
        pr = _finite_matrix(p_right, 'right camera info')
        fx, fy = pl[0, 0], pl[1, 1]
        if not (fx > 0.0 and fy > 0.0):
            raise StereoError(f'left camera info: P focal lengths must be > 0, got fx={fx:g} '
                              f'fy={fy:g}')
        scale = max(abs(fx), abs(fy), 1.0)
        if np.any(np.abs(pl[:, 3]) > rel_tol * scale):
            raise StereoError('left camera info: P[:, 3] must be 0 (the left camera is the '
                              f'reference), got {pl[:, 3].tolist()}')
        if not np.allclose(pl[1:], pr[1:], rtol=0.0, atol=rel_tol * scale) \
                or abs(pl[0, 0] - pr[0, 0]) > rel_tol * scale or abs(pr[0, 1] - pl[0, 1]) > \
                rel_tol * scale:
            raise StereoError('camera infos are not a rectified pair: P rows 2 and 3 and fx '
                              'must be the same in both')
        if not pr[0, 3] < 0.0:
            raise StereoError(f'right camera info: P Tx = {pr[0, 3]:g} must be < 0 '
                              '(Tx = -fx * baseline, right of the left camera)')
        return StereoCameras(pl.copy(), pr.copy())

    @cached_property
    def rows_left(self) -> _Rows:
        """Return the left P as plain floats (per-pair arithmetic on 3-vectors is cheaper so)."""
        return _rows(self.p_left)

    @cached_property
    def rows_right(self) -> _Rows:
        """Return the right P as plain floats."""
        return _rows(self.p_right)

    @cached_property
    def centre_left_m(self) -> tuple[float, float, float]:
        """Return the left camera's centre (the origin for a reference P = K [I | 0])."""
        return tuple(camera_centre(self.p_left).tolist())

    @cached_property
    def centre_right_m(self) -> tuple[float, float, float]:
        """Return the right camera's centre (the baseline along x, rectified)."""
        return tuple(camera_centre(self.p_right).tolist())

    @property
    def k_left(self) -> NDArray[np.float64]:
        """Return the left camera matrix (3x3)."""
        return self.p_left[:, :3].copy()

    @property
    def k_right(self) -> NDArray[np.float64]:
        """Return the right camera matrix (3x3)."""
        return self.p_right[:, :3].copy()

    @property
    def baseline_m(self) -> float:
        """Return the baseline, -Tx / fx (m)."""
        return float(-self.p_right[0, 3] / self.p_right[0, 0])

    def disparity_offset_px(self) -> float:
        """Return u_l - u_r of a point at infinity (cx_l - cx_r)."""
        return self.rows_left[0][2] - self.rows_right[0][2]

    def depth_m(self, disparity_px: float) -> float:
        """Return the depth of a disparity u_l - u_r (m; inf at no disparity)."""
        d = float(disparity_px) - self.disparity_offset_px()
        return -self.rows_right[0][3] / d if d > 0.0 else math.inf

    def disparity_px(self, depth_m: float) -> float:
        """Return the disparity u_l - u_r of a point at depth_m."""
        return -self.rows_right[0][3] / float(depth_m) + self.disparity_offset_px()

    def left_ray_point(self, uv_px: Sequence[float], depth_m: float) -> NDArray[np.float64]:
        """Return the point at depth_m on the left camera's ray through uv_px."""
        return np.array(self.left_ray_xyz(uv_px[0], uv_px[1], depth_m))

    def left_ray_xyz(self, u_px: float, v_px: float, depth_m: float
                     ) -> tuple[float, float, float]:
        """Return left_ray_point as plain floats."""
        k = self.rows_left
        z = float(depth_m)
        y = (float(v_px) - k[1][2]) / k[1][1] * z
        x = (float(u_px) - k[0][2] - k[0][1] * y / z) / k[0][0] * z
        return (x, y, z)

    def project(self, eye: str, xyz_m: ArrayLike) -> NDArray[np.float64]:
        """Return the pixel (u, v) of a left-frame point in one eye."""
        p = self.p_left if eye == 'left' else self.p_right
        h = p @ np.append(np.asarray(xyz_m, dtype=np.float64), 1.0)
        return h[:2] / h[2]


@dataclass(frozen=True)
class BandView:
    """One eye's view of the band, in its ideal (rectified) image."""

    centre_px: tuple[float, float]
    direction: tuple[float, float]           # unit, toward the tip
    caps_px: tuple[tuple[float, float], tuple[float, float]] | None = None


@dataclass(frozen=True)
class StereoConfig:
    """The triangulation's noise model and degeneracy threshold."""

    # From the measured error of each alone on suture_stereo (20 s, silhouettes corrected:
    # depth RMSE 0.67 mm from the points, with a bias of +0.26 mm, 0.42 mm from the lines):
    # the line's weight 11 sin^2(theta) times the point's. Fused 3D RMSE 0.447 mm against
    # 0.473 mm with 0.3 (point sigma 0.7: 0.452; line sigma 0.1 or 0.2: 0.454).
    point_sigma_px: float = 0.5
    line_sigma_px: float = 0.15
    min_epipolar_angle_deg: float = 10.0
    # The band's radius (m): each eye's measured centre is the middle of the band's silhouette,
    # which perspective puts off the image of the axis (by about r^2 / distance^2 of the
    # centre's image offset, outward, and differently in each eye: 0.05 - 0.1 px of disparity,
    # a depth r^2 / z short). With a radius the offset is modelled and taken off (one
    # iteration); None or 0: the centres are taken as the axis's images (a line, no radius).
    band_radius_m: float | None = None
    # Correction passes: each shrinks the centre's error by ~0.6 % (steps of 0.18 mm, 1.1 um,
    # 7 nm, 0.04 nm measured): one leaves ~1 um, far under the 0.4 mm of noise, for ~0.015 ms
    # a pair; the fixed point (1e-9) takes four. Stops early once a pass moves it < 1e-11 m.
    silhouette_passes: int = 1


@dataclass(frozen=True)
class StereoBand:
    """
    The band in 3D from a pair (left optical frame).

    xyz_m: the centre; axis: unit direction toward the tip; disparity_px: the fused
    disparity at the centre; epipolar_angle_deg: the left line's angle to the image rows;
    axis_from_ends: the axis came from the fallback (line along the epipolar direction).
    """

    xyz_m: tuple[float, float, float]
    axis: tuple[float, float, float]
    disparity_px: float
    epipolar_angle_deg: float
    axis_from_ends: bool


def image_line(point_px: Sequence[float], direction: Sequence[float]) -> NDArray[np.float64]:
    """Return the homogeneous line (a, b, c) through a point along a direction."""
    u, v = float(point_px[0]), float(point_px[1])
    du, dv = float(direction[0]), float(direction[1])
    # (u, v, 1) x (u + du, v + dv, 1)
    return np.array([-dv, du, u * dv - v * du])


def line_plane(p: NDArray[np.float64], line: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the plane (4-vector) through a camera's centre and an image line: P^T l."""
    return p.T @ line


def plane_intersection(a: NDArray[np.float64], b: NDArray[np.float64],
                       near: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                           NDArray[np.float64]]:
    """
    Return the line shared by two planes: its point nearest `near` and its unit direction.

    :raises ValueError: parallel planes.
    """
    na, nb = a[:3], b[:3]
    d = np.cross(na, nb)
    n = float(np.linalg.norm(d))
    if n == 0.0:
        raise ValueError('parallel planes have no single line in common')
    d = d / n
    # The point on both planes nearest `near`: planes' equations plus the step along d.
    m = np.stack([na, nb, d])
    rhs = np.array([-a[3], -b[3], float(d @ near)])
    return np.linalg.solve(m, rhs), d


def _epipolar_angle_deg(direction: Sequence[float]) -> float:
    """Return a direction's angle to the image rows, [0, 90] degrees."""
    return math.degrees(math.atan2(abs(float(direction[1])), abs(float(direction[0]))))


def _line_u_at_row(view: BandView, v_px: float) -> float | None:
    """Return the u where a view's line crosses row v (None: the line is a row)."""
    dy = float(view.direction[1])
    if abs(dy) < 1e-12:
        return None
    t = (v_px - view.centre_px[1]) / dy
    return float(view.centre_px[0] + t * view.direction[0])


def camera_centre(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the centre of a finite projective camera P = [M | p4]: -M^-1 p4."""
    return np.linalg.solve(p[:, :3], -p[:, 3])


def _cross(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _apply(p: Sequence[Sequence[float]], x: Sequence[float], w: float
           ) -> tuple[float, float, float]:
    """Return P (x, w): a 3x4 matrix times a homogeneous point (plain floats)."""
    x0, x1, x2 = x[0], x[1], x[2]
    r0, r1, r2 = p[0], p[1], p[2]
    return (r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * w,
            r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * w,
            r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * w)


def silhouette_offset_px(p: ArrayLike, centre_m: Sequence[float], axis: Sequence[float],
                         radius_m: float, camera_m: Sequence[float] | None = None
                         ) -> tuple[float, float]:
    """
    Return how far the middle of a cylinder's silhouette is from the image of its axis (px).

    The cylinder (its centre, axis, radius) seen by camera P (its centre camera_m: computed
    when not given): its two outlines are the images of the generators where the planes
    through the camera's centre touch it. Across the image of the axis at the centre's image,
    the outlines' midpoint minus that image: what a centre measured as the middle of the
    band's pixels carries on top of the axis's image. Zero when the camera is inside the
    cylinder or looks along its axis.
    """
    pm = np.asarray(p, dtype=np.float64)
    cam = camera_centre(pm).tolist() if camera_m is None else camera_m
    return _silhouette_offset(_rows(pm), cam, centre_m, axis, radius_m)


def _silhouette_offset(pl: _Rows, cam: Sequence[float], centre_m: Sequence[float],
                       axis: Sequence[float], radius_m: float) -> tuple[float, float]:
    """Return silhouette_offset_px for P as plain-float rows and its centre."""
    # Plain floats: this runs a few times a pair, and small numpy calls cost ~10 us each.
    x = (float(centre_m[0]), float(centre_m[1]), float(centre_m[2]))
    a0, a1, a2 = float(axis[0]), float(axis[1]), float(axis[2])
    n_a = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    a = (a0 / n_a, a1 / n_a, a2 / n_a)
    w0, w1, w2 = cam[0] - x[0], cam[1] - x[1], cam[2] - x[2]
    wa = w0 * a[0] + w1 * a[1] + w2 * a[2]
    p0, p1, p2 = w0 - wa * a[0], w1 - wa * a[1], w2 - wa * a[2]
    dist = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    if not dist > radius_m:
        return (0.0, 0.0)
    e1 = (p0 / dist, p1 / dist, p2 / dist)
    e2 = _cross(a, e1)
    cos_t = radius_m / dist
    sin_t = math.sqrt(1.0 - cos_t * cos_t)
    vanishing = _apply(pl, a, 0.0)
    m_h = _apply(pl, x, 1.0)
    axis_line = _cross(m_h, vanishing)
    n_line = math.hypot(axis_line[0], axis_line[1])
    if not n_line > 1e-12 * abs(axis_line[2]) or m_h[2] == 0.0:
        return (0.0, 0.0)
    mu, mv = m_h[0] / m_h[2], m_h[1] / m_h[2]
    nu, nv = axis_line[0] / n_line, axis_line[1] / n_line
    ts = []
    for sign in (1.0, -1.0):
        g = (x[0] + radius_m * (cos_t * e1[0] + sign * sin_t * e2[0]),
             x[1] + radius_m * (cos_t * e1[1] + sign * sin_t * e2[1]),
             x[2] + radius_m * (cos_t * e1[2] + sign * sin_t * e2[2]))
        outline = _cross(_apply(pl, g, 1.0), vanishing)
        across = outline[0] * nu + outline[1] * nv
        if across == 0.0:
            return (0.0, 0.0)
        ts.append(-(outline[0] * mu + outline[1] * mv + outline[2]) / across)
    t = 0.5 * (ts[0] + ts[1])
    return (t * nu, t * nv)


def triangulate_band(cams: StereoCameras, left: BandView, right: BandView,
                     config: StereoConfig = StereoConfig()) -> StereoBand:
    """
    Triangulate the band's centre and the shaft's axis from a rectified pair's two views.

    With `config.band_radius_m`, the views' centres are taken as the middles of the band's
    silhouettes: a first triangulation gives the cylinder, each centre is corrected by its
    `silhouette_offset_px` and the pair is triangulated again.

    :raises ValueError: a non-positive disparity (the band at or beyond infinity).
    """
    band = _triangulate_axis_images(cams, left, right, config)
    radius = config.band_radius_m
    if not radius:
        return band
    eyes = ((cams.rows_left, cams.centre_left_m, left),
            (cams.rows_right, cams.centre_right_m, right))
    for _ in range(config.silhouette_passes):
        views = []
        for rows, cam, view in eyes:
            off = _silhouette_offset(rows, cam, band.xyz_m, band.axis, radius)
            views.append(BandView((view.centre_px[0] - off[0], view.centre_px[1] - off[1]),
                                  view.direction, view.caps_px))
        previous = band.xyz_m
        band = _triangulate_axis_images(cams, views[0], views[1], config)
        if math.dist(previous, band.xyz_m) < 1e-11:
            break
    return band


def _plane_normal(rows: _Rows, view: BandView) -> tuple[float, float, float]:
    """Return the normal of the plane through a camera's centre and a view's line: (P^T l)[:3]."""
    u, v = float(view.centre_px[0]), float(view.centre_px[1])
    du, dv = float(view.direction[0]), float(view.direction[1])
    # image_line: (u, v, 1) x (u + du, v + dv, 1)
    l0, l1, l2 = -dv, du, u * dv - v * du
    r0, r1, r2 = rows[0], rows[1], rows[2]
    return (r0[0] * l0 + r1[0] * l1 + r2[0] * l2, r0[1] * l0 + r1[1] * l1 + r2[1] * l2,
            r0[2] * l0 + r1[2] * l1 + r2[2] * l2)


def _unit(x: Sequence[float]) -> tuple[float, float, float] | None:
    """Return x / |x| (None for a zero vector)."""
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    return (x[0] / n, x[1] / n, x[2] / n) if n > 0.0 else None


def _triangulate_axis_images(cams: StereoCameras, left: BandView, right: BandView,
                             config: StereoConfig) -> StereoBand:
    """Triangulate two views whose centres are the images of the band's axis centre."""
    # Plain floats throughout: every quantity is a 2- or 3-vector, and a numpy call on one
    # costs more than its arithmetic (this ran 0.09 ms a pair with numpy, 0.02 ms without).
    theta = _epipolar_angle_deg(left.direction)
    sin_t = math.sin(math.radians(theta))
    u_l, v_l = float(left.centre_px[0]), float(left.centre_px[1])
    # The points' disparity, and the lines' at the left centre's row.
    d_point = u_l - float(right.centre_px[0])
    weights = [1.0 / config.point_sigma_px ** 2]
    values = [d_point]
    u_line = _line_u_at_row(right, v_l)
    if u_line is not None and sin_t > 0.0:
        weights.append((sin_t / config.line_sigma_px) ** 2)
        values.append(u_l - u_line)
    disparity = sum(w * x for w, x in zip(weights, values)) / sum(weights)
    depth = cams.depth_m(disparity)
    if not math.isfinite(depth):
        raise ValueError(f"disparity {disparity:.3f} px is not beyond the pair's offset "
                         f'({cams.disparity_offset_px():.3f} px): no depth')
    centre = cams.left_ray_xyz(u_l, v_l, depth)
    from_ends = theta < config.min_epipolar_angle_deg
    axis = None
    if not from_ends:
        # The planes' normals' cross product is the axis's direction (the planes' common
        # point is not needed: the centre is on the left ray already).
        axis = _unit(_cross(_plane_normal(cams.rows_left, left),
                            _plane_normal(cams.rows_right, right)))
        from_ends = axis is None
    if axis is None and left.caps_px is not None and right.caps_px is not None:
        ends = []
        for cl, cr in zip(left.caps_px, right.caps_px):
            z = cams.depth_m(float(cl[0]) - float(cr[0]))
            if math.isfinite(z):
                ends.append(cams.left_ray_xyz(cl[0], cl[1], z))
        if len(ends) == 2:
            axis = _unit([ends[1][i] - ends[0][i] for i in range(3)])
    if axis is None:
        # No end points: the left line's direction at constant depth (tilt unknown).
        step = cams.left_ray_xyz(u_l + float(left.direction[0]), v_l + float(left.direction[1]),
                                 depth)
        axis = _unit([step[i] - centre[i] for i in range(3)])
        if axis is None:
            raise ValueError('the left view has no direction')
    # Toward the tip: the axis's image in the left eye goes the left direction's way.
    ahead = _apply(cams.rows_left, [centre[i] + 1e-3 * depth * axis[i] for i in range(3)], 1.0)
    du = ahead[0] / ahead[2] - u_l
    dv = ahead[1] / ahead[2] - v_l
    if du * float(left.direction[0]) + dv * float(left.direction[1]) < 0.0:
        axis = (-axis[0], -axis[1], -axis[2])
    return StereoBand(xyz_m=centre, axis=axis, disparity_px=disparity,
                      epipolar_angle_deg=theta, axis_from_ends=from_ends)


def axis_to_quat_wxyz(axis: Sequence[float]) -> tuple[float, float, float, float]:
    """
    Return an orientation whose x axis is the given direction (the marker site's convention).

    The roll about the shaft is not observable (the band is a cylinder): y is taken
    perpendicular to x and to the optical z axis (y = z_optical x x, normalised; the optical
    y axis when x is along z), z = x x y.
    """
    # Plain floats: this runs once a pair, and numpy's small-array calls cost ~0.1 ms here.
    x0, x1, x2 = (float(c) for c in axis)
    n = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / n, x1 / n, x2 / n
    # y = z_optical x x = (-x1, x0, 0)
    ny = math.hypot(x0, x1)
    if ny < 1e-9:
        y0, y1, y2 = 0.0, 1.0, 0.0
    else:
        y0, y1, y2 = -x1 / ny, x0 / ny, 0.0
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    return _quat_wxyz(((x0, y0, z0), (x1, y1, z1), (x2, y2, z2)))


def _quat_wxyz(m: Sequence[Sequence[float]]) -> tuple[float, float, float, float]:
    """Return image_geometry.matrix_to_quat_wxyz of a rotation as plain floats (w >= 0)."""
    # The same branches as matrix_to_quat_wxyz, which costs ~15 us a pair on a numpy array.
    trace = m[0][0] + m[1][1] + m[2][2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = (0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s,
             (m[1][0] - m[0][1]) / s)
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2])
        q = ((m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s,
             (m[0][2] + m[2][0]) / s)
    elif m[1][1] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2])
        q = ((m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s,
             (m[1][2] + m[2][1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1])
        q = ((m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s,
             0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
