"""
The tracker: stage 1, stage 2 and the final stage put together, with temporal state.

Two methods, selected by TrackerConfig.method:

- `paper`: faithful to the paper. Full-frame HSV threshold, contours, area > 90 px, centroid by
  contour moments, minimum-area rectangle; the V-RBR is drawn into a copy of the frame in the
  VM colour, the copy is converted to HSV and thresholded again, the VM contour (area > 100 px)
  gives the centroid, and cv2.fitLine through the VM contour gives the axis.
- `fast` (default): the same quantities without the redundant steps, and better. The search
  runs in a region of interest around the last position (full-frame fallback when the band is
  not found there or touches the region's edge); the axis is the least-squares line through
  the band's and the adjacent shaft's pixels (band_model, pixel moments: sub-pixel); the
  centre is the image of the band's 3D centre by the cylinder model of band_model (the plain
  centroid is off by up to half a band width when the shaft points at the camera); the V-RBR
  is computed, not drawn and re-detected; the depth can come from the band's apparent radius.

Both resolve the axis's sign toward the tool tip the same way (fit_line.DirectionResolver).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import time
from typing import Callable, Protocol

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.core.band_model import band_geometry, principal_direction
from tracker_pkg.core.fit_line import (axis_extent_px, DirectionResolver, fit_line, principal_axis,
                                       tip_side_cue)
from tracker_pkg.core.mono_3d import Mono3D, mono_3d
from tracker_pkg.core.projection import (paper_position_m, PaperCalibration, pinhole_position_m,
                                         PROJECTIONS)
from tracker_pkg.core.segmentation import (blob_from_contour, clean_mask, find_blobs,
                                           find_contours, HsvRange, MORPH_OPS, rgb_to_hsv,
                                           threshold_hsv)
from tracker_pkg.core.virtual_marker import detect_virtual_marker, draw_vrbr, vrbr_corners
from tracker_pkg.errors import TrackerConfigError

METHODS = ('fast', 'paper')
AXIS_SOURCES = ('shaft', 'band')
CENTRE_MODELS = ('cylinder', 'centroid')
DEPTH_SOURCES = ('fixed', 'band_width', 'cylinder')


@dataclass(frozen=True)
class TrackerConfig:
    """
    Every setting of the tracker, with the project's defaults.

    Hue is in OpenCV units (0..179); a band range with h_min > h_max wraps through 0 (red).
    The node's parameters (node_config.PARAMETERS) map one to one onto these fields; their
    descriptions and ranges are there and in docs/tracker.md.
    """

    method: str = 'fast'
    band_hsv: HsvRange = HsvRange(40, 85, 90, 255, 40, 255)
    min_area_px: float = 90.0
    morph_op: str = 'open'
    morph_kernel_px: int = 3
    vm_length_px: float = 60.0
    vm_width_px: float = 16.0
    vm_colour_rgb: tuple[int, int, int] = (0, 0, 255)
    vm_hsv: HsvRange = HsvRange(115, 125, 200, 255, 200, 255)
    vm_min_area_px: float = 100.0
    projection: str = 'pinhole'
    depth_m: float = 0.1
    depth_source: str = 'cylinder'
    paper_calibration: PaperCalibration = field(default_factory=PaperCalibration)
    roi_margin_px: int = 32
    axis_source: str = 'shaft'
    centre_model: str = 'cylinder'
    shaft_s_max: int = 20
    shaft_v_min: int = 70
    axis_radius_widths: float = 2.0
    band_length_m: float = 0.02
    band_radius_m: float = 0.0042
    shaft_radius_m: float = 0.004
    tip_min_contrast: float = 25.0
    tip_probe_widths: float = 2.0
    flip_confirm_frames: int = 3
    max_gap_frames: int = 15

    def validate(self) -> 'TrackerConfig':
        """
        Check every value and return self.

        :raises TrackerConfigError: naming the first bad field, its value and the allowed range.
        """
        def bad(name: str, value: object, allowed: str) -> TrackerConfigError:
            return TrackerConfigError(f'{name} = {value!r} is invalid: allowed {allowed}')

        if self.method not in METHODS:
            raise bad('method', self.method, f'one of {METHODS}')
        if self.projection not in PROJECTIONS:
            raise bad('projection', self.projection, f'one of {PROJECTIONS}')
        if self.morph_op not in MORPH_OPS:
            raise bad('morph_op', self.morph_op, f'one of {MORPH_OPS}')
        for name, allowed in (('axis_source', AXIS_SOURCES), ('centre_model', CENTRE_MODELS),
                              ('depth_source', DEPTH_SOURCES)):
            if getattr(self, name) not in allowed:
                raise bad(name, getattr(self, name), f'one of {allowed}')
        for name in ('shaft_s_max', 'shaft_v_min'):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and 0 <= v <= 255):
                raise bad(name, v, 'integers 0..255')
        for prefix, r in (('band', self.band_hsv), ('vm', self.vm_hsv)):
            for name, lo, hi in (('h', 0, 179), ('s', 0, 255), ('v', 0, 255)):
                for bound in ('min', 'max'):
                    v = getattr(r, f'{name}_{bound}')
                    if not (isinstance(v, (int, np.integer)) and lo <= v <= hi):
                        raise bad(f'{prefix}_{name}_{bound}', v, f'integers {lo}..{hi}')
            if r.s_min > r.s_max:
                raise bad(f'{prefix}_s_min', r.s_min, f'<= {prefix}_s_max ({r.s_max})')
            if r.v_min > r.v_max:
                raise bad(f'{prefix}_v_min', r.v_min, f'<= {prefix}_v_max ({r.v_max})')
        for name in ('min_area_px', 'vm_min_area_px', 'tip_min_contrast'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise bad(name, v, 'a finite number >= 0')
        for name in ('vm_length_px', 'vm_width_px', 'depth_m', 'tip_probe_widths',
                     'axis_radius_widths', 'band_length_m', 'band_radius_m', 'shaft_radius_m'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise bad(name, v, 'a finite number > 0')
        if self.vm_length_px * self.vm_width_px <= self.vm_min_area_px:
            raise bad('vm_length_px', self.vm_length_px,
                      f'vm_length_px * vm_width_px > vm_min_area_px ({self.vm_min_area_px})')
        for name, lo, hi in (('morph_kernel_px', 0, 31), ('roi_margin_px', 4, 4096),
                             ('flip_confirm_frames', 1, 1000), ('max_gap_frames', 0, 100000)):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and lo <= v <= hi):
                raise bad(name, v, f'integers {lo}..{hi}')
        if len(self.vm_colour_rgb) != 3 or not all(0 <= c <= 255 for c in self.vm_colour_rgb):
            raise bad('vm_colour_rgb', self.vm_colour_rgb, '3 integers 0..255')
        vm_hsv = cv2.cvtColor(np.array([[self.vm_colour_rgb]], np.uint8), cv2.COLOR_RGB2HSV)
        h, s, v = (int(c) for c in vm_hsv[0, 0])
        r = self.vm_hsv
        if not (r.contains_hue(h) and r.s_min <= s <= r.s_max and r.v_min <= v <= r.v_max):
            raise bad('vm_colour_rgb', self.vm_colour_rgb,
                      f'a colour inside the vm HSV range (its HSV is {h}, {s}, {v})')
        if self.shaft_radius_m > self.band_radius_m:
            raise bad('shaft_radius_m', self.shaft_radius_m,
                      f'<= band_radius_m ({self.band_radius_m})')
        c = self.paper_calibration
        if not (math.isfinite(c.cm_per_px) and c.cm_per_px > 0.0):
            raise bad('cm_per_px', c.cm_per_px, 'a finite number > 0')
        return self

    def with_changes(self, **changes: object) -> 'TrackerConfig':
        """Return a validated copy with some fields changed."""
        return replace(self, **changes).validate()


@dataclass(frozen=True)
class TrackTimings:
    """Where the time of one frame went, in milliseconds."""

    segment_ms: float = 0.0
    marker_ms: float = 0.0
    fit_ms: float = 0.0
    total_ms: float = 0.0


@dataclass(frozen=True)
class TrackResult:
    """
    The answer for one frame.

    centroid_px is the tracked point (the VM centroid for `paper`, the band's pixel centroid
    for `fast`); corners_px the V-RBR; band_corners_px stage 1's minimum-area rectangle;
    direction the unit image direction toward the tool tip; angle_deg the signed angle of
    image_geometry (range (-180, 180]); paper_angle_deg = acos([0, 1] . direction) = |angle_deg|.
    partial: the band touches the image border (part of it may be outside: its centre and
    axis are not trustworthy).
    """

    found: bool
    reason: str = ''
    centroid_px: tuple[float, float] | None = None
    band_centroid_px: tuple[float, float] | None = None
    corners_px: NDArray[np.float64] | None = None
    band_corners_px: NDArray[np.float64] | None = None
    direction: tuple[float, float] | None = None
    angle_deg: float | None = None
    paper_angle_deg: float | None = None
    xyz_m: tuple[float, float, float] | None = None
    band_area_px: float = 0.0
    marker_area_px: float = 0.0
    candidates: int = 0
    used_roi: bool = False
    partial: bool = False
    timings: TrackTimings = field(default_factory=TrackTimings)
    # The cylinder model's end caps (fast method): image centres (hidden cap A, visible cap
    # B) and apparent radii, in the image as it is; None without the model.
    caps_px: tuple[tuple[float, float], tuple[float, float]] | None = None
    cap_radii_px: tuple[float, float] | None = None
    # The 3D axis toward the tip from the cylinder model's caps (depth_source cylinder, with a
    # camera matrix; core/mono_3d.py) and its out-of-plane tilt (deg); None / NaN otherwise.
    axis_xyz: tuple[float, float, float] | None = None
    tilt_deg: float = math.nan


@dataclass(frozen=True)
class _Band:
    """Stage 1's answer inside the tracker: the chosen blob and what both methods need."""

    contour: NDArray[np.int32]
    area_px: float
    centroid_px: tuple[float, float]
    axis: tuple[float, float]
    rect_corners_px: NDArray[np.float64]
    width_px: float
    radius_px: float
    extent_px: tuple[float, float]  # along the axis, from centroid_px
    candidates: int
    box: tuple[int, int, int, int]  # x, y, w, h of the contour, full frame
    caps_px: tuple[tuple[float, float], tuple[float, float]] | None = None
    cap_radii_px: tuple[float, float] | None = None


@dataclass(frozen=True)
class Expectation:
    """Where the band should be and how large (from the motion filter): the candidates' gate."""

    centre_px: tuple[float, float]
    radius_px: float
    area_px: float = 0.0          # 0: no size gate
    area_factor: float = 3.0
    ideal: bool = False           # centre_px is in the ideal (undistorted) image

    def fits(self, contour: NDArray[np.int32], area_px: float, x0: int, y0: int,
             to_ideal: Callable[[ArrayLike], NDArray[np.float64]] | None = None) -> bool:
        """
        Return whether a contour (region coordinates, region origin x0, y0) fits.

        :param to_ideal: maps image points to the ideal image (with a lens distortion).
        """
        if self.area_px > 0.0 and not (self.area_px / self.area_factor <= area_px
                                       <= self.area_px * self.area_factor):
            return False
        m = cv2.moments(contour)
        if m['m00'] <= 0.0:
            return False
        u, v = m['m10'] / m['m00'] + x0, m['m01'] / m['m00'] + y0
        if self.ideal and to_ideal is not None:
            u, v = to_ideal([[u, v]])[0]
        du, dv = u - self.centre_px[0], v - self.centre_px[1]
        return du * du + dv * dv <= self.radius_px * self.radius_px


class HsvSource(Protocol):
    """A frame's HSV, region by region (shared by the trackers of several instruments)."""

    def region(self, x0: int, y0: int, x1: int, y1: int) -> NDArray[np.uint8]:
        """Return the HSV of rgb[y0:y1, x0:x1] (OpenCV units)."""


# (centre_px, axis, extent_px along it, width_px) of a band -> its tip probes are not its own
CueVeto = Callable[[tuple[float, float], tuple[float, float], tuple[float, float], float], bool]
# (x0, y0, x1, y1) of a window, full frame -> mask of its pixels (255) that belong to another
# instrument and are no shaft evidence of this one (None: none there)
ShaftExclude = Callable[[tuple[int, int, int, int]], NDArray[np.uint8] | None]
# (rgb, centre_px, axis, extent_px, width_px) of a band whose sign neither history nor the tip
# cue decides -> a cue for +axis as tip_side_cue gives it (NaN: undecided, the frame refused)
DirectionFallback = Callable[[NDArray[np.uint8], tuple[float, float], tuple[float, float],
                              tuple[float, float], float], float]
# (band centroid_px, width_px, shaft fit axis or None, whether shaft_exclude cut shaft pixels
# from the fit) -> the axis to use instead of the fit (None: keep the fit)
ShaftHold = Callable[[tuple[float, float], float, tuple[float, float] | None, bool],
                     tuple[float, float] | None]

_MAX_SHAFT_FILL = 0.5
_STRIP_REFITS = 3
_STRIP_FRACTION = 0.9
# Several instruments: a band at least this long for its width has an axis of its own, and a
# shaft fit within acos(_SHAFT_BAND_COS_MIN) = 15 deg of it is this instrument's shaft.
_BAND_AXIS_ASPECT = 1.3
_SHAFT_BAND_COS_MIN = math.cos(math.radians(20.0))


def _ms(t0: int, t1: int) -> float:
    return (t1 - t0) / 1e6


def _otsu_threshold(hist: NDArray[np.float64]) -> int:
    """Return Otsu's threshold of a 256-bin histogram (values <= it are the low class)."""
    total = float(hist.sum())
    if total <= 0.0:
        return 255
    levels = np.arange(hist.size, dtype=np.float64)
    w0 = np.cumsum(hist)
    m0 = np.cumsum(hist * levels)
    w1 = total - w0
    mean_all = m0[-1]
    with np.errstate(divide='ignore', invalid='ignore'):
        between = (mean_all * w0 - m0 * total) ** 2 / (w0 * w1)
    between[~np.isfinite(between)] = -1.0
    return int(np.argmax(between))


class Tracker:
    """
    Track the instrument's band frame after frame.

    Holds a validated TrackerConfig, the camera matrix (needed by the pinhole projection) and
    the temporal state: the last position (the fast method's region of interest) and the last
    direction (sign continuity).
    """

    def __init__(self, config: TrackerConfig | None = None,
                 camera_matrix: ArrayLike | None = None) -> None:
        self.config = (config or TrackerConfig()).validate()
        self._k: NDArray[np.float64] | None = None
        self._k_inv: NDArray[np.float64] | None = None
        self._dist: NDArray[np.float64] | None = None
        if camera_matrix is not None:
            self.set_camera_matrix(camera_matrix)
        c = self.config
        self._resolver = DirectionResolver(c.tip_min_contrast, c.flip_confirm_frames,
                                           c.max_gap_frames)
        self._last_box: tuple[int, int, int, int] | None = None
        self._last_width_px = 0.0
        self._expect: Expectation | None = None
        # The frame's HSV regions when several trackers share one frame (core/instruments.py);
        # None: each region is converted here.
        self._hsv: HsvSource | None = None
        # Whether the tip-side probes lie on another instrument (core/instruments.py): the cue
        # there is that instrument's colour, no evidence of this one's tip side.
        self.cue_veto: CueVeto | None = None
        # Other instruments' bodies, left out of the shaft fit, and the direction rule when
        # nothing else decides (core/instruments.py); None: one instrument, as the paper.
        self.shaft_exclude: ShaftExclude | None = None
        self.direction_fallback: DirectionFallback | None = None
        self.shaft_hold: ShaftHold | None = None
        # Whether the last band's shaft fit lost shaft-coloured pixels to shaft_exclude, and
        # whether shaft_hold replaced it (core/instruments.py learns its pivot from the rest).
        self.last_shaft_cut = False
        self.last_shaft_held = False
        self._shaft_cut = False

    @property
    def camera_matrix(self) -> NDArray[np.float64] | None:
        """Return the 3x3 camera matrix in use, if any."""
        return self._k

    def set_camera_matrix(self, camera_matrix: ArrayLike) -> None:
        """Set the 3x3 intrinsics used by the pinhole projection."""
        self._k = np.asarray(camera_matrix, dtype=np.float64).reshape(3, 3).copy()
        # (The distortion, if any, stays: it comes with the same camera info.)
        self._k_inv = np.linalg.inv(self._k)

    def set_distortion(self, model: str, d: ArrayLike) -> None:
        """
        Set the lens distortion of the images (camera info's plumb_bob D; zeros: none).

        With a distortion, positions and angles are measured in the image as it is and then
        mapped to the ideal (undistorted) image before the projection, so that the estimate
        agrees with K.
        """
        coeffs = np.asarray(d, dtype=np.float64).ravel()
        if model in ('plumb_bob', 'rational_polynomial') and coeffs.size in (4, 5, 8) \
                and np.any(coeffs != 0.0) and np.all(np.isfinite(coeffs)):
            self._dist = coeffs.copy()
        else:
            self._dist = None

    @property
    def distorted(self) -> bool:
        """Return whether the images have a lens distortion set (set_distortion)."""
        return self._dist is not None and self._k is not None

    def undistort_px(self, points_px: ArrayLike) -> NDArray[np.float64]:
        """Return image points (N, 2) in the ideal image (as they are without a distortion)."""
        pts = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
        if self._dist is None or self._k is None:
            return pts
        return cv2.undistortPoints(pts.reshape(-1, 1, 2), self._k, self._dist,
                                   P=self._k).reshape(-1, 2)

    def reset(self) -> None:
        """Forget the temporal state (region of interest, direction history, expectation)."""
        self._resolver.reset()
        self._last_box = None
        self._expect = None

    def expect(self, expectation: Expectation | None) -> None:
        """
        Gate the next frames' candidates (fast method): only a blob that fits is taken.

        A blob fits when its centroid is within radius_px of centre_px and its area within a
        factor area_factor of area_px; the largest fitting blob is the band. With an
        expectation and no region of interest, the search starts in a window around it (the
        full frame when nothing fits there). None: no gate (the largest blob).
        """
        self._expect = expectation
        if expectation is not None and self._last_box is None:
            cx, cy = expectation.centre_px
            r = expectation.radius_px
            self._last_box = (int(cx - r), int(cy - r), int(2 * r) + 1, int(2 * r) + 1)

    def forget_search_box(self) -> None:
        """Drop the region of interest (the next frame searches the full frame or the gate)."""
        self._last_box = None

    def search_region(self, height: int, width: int) -> tuple[int, int, int, int] | None:
        """Return the region (x0, y0, x1, y1) the next frame is searched in first; None: all."""
        return None if self.config.method == 'paper' else self._roi(height, width)

    def position_m(self, u: float, v: float, depth_m: float, ideal: bool = False
                   ) -> tuple[float, float, float] | None:
        """
        Return the position of pixel (u, v) at depth_m by the configured projection.

        :param ideal: (u, v) is already in the ideal (undistorted) image.
        """
        if self._dist is not None and not ideal:
            u, v = (float(c) for c in self.undistort_px([[u, v]])[0])
        if self.config.projection == 'paper':
            return paper_position_m(u, v, self.config.paper_calibration, depth_m)
        if self._k is not None:
            return pinhole_position_m(self._k, u, v, depth_m)
        return None

    def track(self, rgb: NDArray[np.uint8], hsv: HsvSource | None = None) -> TrackResult:
        """
        Track the band in one RGB frame (H, W, 3), uint8.

        :param hsv: the frame's HSV regions, shared with other trackers of the same frame
            (``region(x0, y0, x1, y1)``); None: converted here.
        :returns: TrackResult with found=False (and a reason) when the band is not seen.
        """
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f'expected an RGB uint8 image (H, W, 3), got {rgb.dtype} '
                             f'{rgb.shape}')
        t0 = time.perf_counter_ns()
        self._hsv = hsv
        try:
            if self.config.method == 'paper':
                result = self._track_paper(rgb, t0)
            else:
                result = self._track_fast(rgb, t0)
        finally:
            self._hsv = None
        if not result.found:
            self._resolver.mark_lost()
            self._last_box = None
        return result

    # --- the paper's method ---------------------------------------------------------------

    def _track_paper(self, rgb: NDArray[np.uint8], t0: int) -> TrackResult:
        c = self.config
        mask = clean_mask(threshold_hsv(self._hsv_of(rgb, (0, 0, rgb.shape[1], rgb.shape[0])),
                                        c.band_hsv), c.morph_op, c.morph_kernel_px)
        blobs = find_blobs(mask, c.min_area_px)
        t1 = time.perf_counter_ns()
        if not blobs:
            return TrackResult(found=False, reason=f'no contour over {c.min_area_px:g} px',
                               timings=TrackTimings(_ms(t0, t1), 0.0, 0.0, _ms(t0, t1)))
        blob = blobs[0]
        corners = vrbr_corners(blob.centroid_px, blob.axis_direction, c.vm_length_px,
                               c.vm_width_px)
        frame = rgb.copy()
        draw_vrbr(frame, corners, c.vm_colour_rgb)
        marker = detect_virtual_marker(frame, c.vm_hsv, c.vm_min_area_px)
        t2 = time.perf_counter_ns()
        if marker is None:
            return TrackResult(found=False, reason='virtual marker not re-detected',
                               band_centroid_px=blob.centroid_px, band_area_px=blob.area_px,
                               candidates=len(blobs),
                               timings=TrackTimings(_ms(t0, t1), _ms(t1, t2), 0.0, _ms(t0, t2)))
        _, axis = fit_line(marker.contour)
        band = _Band(contour=blob.contour, area_px=blob.area_px, centroid_px=blob.centroid_px,
                     axis=axis, rect_corners_px=blob.rect_corners_px, width_px=blob.width_px,
                     radius_px=0.5 * blob.width_px,
                     extent_px=axis_extent_px(blob.contour, blob.centroid_px, axis),
                     candidates=len(blobs), box=cv2.boundingRect(blob.contour))
        return self._finish(rgb, band, marker.centroid_px, corners, marker.area_px, False,
                            t0, t1, t2)

    # --- the fast method ------------------------------------------------------------------

    def _hsv_of(self, rgb: NDArray[np.uint8], roi: tuple[int, int, int, int]
                ) -> NDArray[np.uint8]:
        x0, y0, x1, y1 = roi
        if self._hsv is not None:
            return self._hsv.region(x0, y0, x1, y1)
        return rgb_to_hsv(rgb[y0:y1, x0:x1])

    def _roi(self, height: int, width: int) -> tuple[int, int, int, int] | None:
        if self._last_box is None:
            return None
        c = self.config
        x, y, w, h = self._last_box
        # Room for the motion since the last frame and for the shaft disc around the band.
        disc = c.axis_radius_widths * self._last_width_px - 0.5 * min(w, h) + 8.0
        m = max(c.roi_margin_px, int(math.ceil(disc)))
        x0, y0 = max(0, x - m), max(0, y - m)
        x1, y1 = min(width, x + w + m), min(height, y + h + m)
        if x1 - x0 < 3 or y1 - y0 < 3:
            return None
        return (x0, y0, x1, y1)

    def _segment_fast(self, rgb: NDArray[np.uint8], roi: tuple[int, int, int, int]
                      ) -> _Band | None:
        c = self.config
        x0, y0, x1, y1 = roi
        hsv = self._hsv_of(rgb, roi)
        mask = clean_mask(threshold_hsv(hsv, c.band_hsv), c.morph_op, c.morph_kernel_px)
        best, best_area, candidates = None, c.min_area_px, 0
        e = self._expect
        to_ideal = self.undistort_px if self.distorted else None
        for contour in find_contours(mask):
            area = cv2.contourArea(contour)
            if area > c.min_area_px:
                candidates += 1
                if area > best_area and (e is None or e.fits(contour, area, x0, y0, to_ideal)):
                    best, best_area = contour, area
        if best is None:
            return None
        bx, by, bw, bh = cv2.boundingRect(best)
        # Pixels of this component only (other blobs may overlap its bounding box).
        comp = np.zeros((bh, bw), np.uint8)
        cv2.drawContours(comp, [best], -1, 255, thickness=-1, offset=(-bx, -by))
        comp &= mask[by:by + bh, bx:bx + bw]
        ys, xs = np.nonzero(comp)
        if len(xs) < 3:
            return None
        band_px = np.stack([xs + (bx + x0), ys + (by + y0)], axis=1).astype(np.float64)
        centroid = (float(band_px[:, 0].mean()), float(band_px[:, 1].mean()))
        contour = best + np.array([[[x0, y0]]], dtype=np.int32)
        blob = blob_from_contour(contour)
        # The minimum-area rectangle's short side is the band's width (the shaft's apparent
        # diameter) whatever its orientation: it sizes the shaft disc.
        width_guess = blob.width_px if blob is not None else float(min(bw, bh))
        axis = None
        self._shaft_cut = False
        self.last_shaft_held = False
        if c.axis_source == 'shaft':
            axis = self._shaft_axis(hsv, comp, (bx, by), roi, centroid, width_guess)
            whole = (bx + x0 > 0 and by + y0 > 0 and bx + x0 + bw < rgb.shape[1]
                     and by + y0 + bh < rgb.shape[0])
            if axis is not None and self.shaft_exclude is not None and blob is not None \
                    and whole and blob.length_px >= _BAND_AXIS_ASPECT * blob.width_px:
                # With other instruments in view, a shaft fit far off an elongated band's own
                # axis (a band cut by the border has none) took another instrument's shaft:
                # the band's axis instead. (The component's pixel moments: the same axis as
                # principal_direction(band_px), 3.5x cheaper on a 1200 px band.)
                m = cv2.moments(comp, binaryImage=True)
                own = principal_axis(m['mu20'], m['mu11'], m['mu02'])
                if abs(axis[0] * own[0] + axis[1] * own[1]) < _SHAFT_BAND_COS_MIN:
                    axis = None
            self.last_shaft_cut = self._shaft_cut
            if self.shaft_hold is not None:
                held = self.shaft_hold(centroid, width_guess, axis, self._shaft_cut)
                if held is not None:
                    axis = held
                    self.last_shaft_held = True
        if axis is None:
            axis = principal_direction(band_px)
        geometry = band_geometry(
            band_px, axis, length_over_radius=c.band_length_m / c.band_radius_m,
            radius_ratio=c.shaft_radius_m / c.band_radius_m,
            correct_caps=c.centre_model == 'cylinder', k_inv=self._k_inv)
        rect = blob.rect_corners_px if blob is not None else vrbr_corners(
            centroid, axis, bw, bh)
        return _Band(contour=contour, area_px=float(best_area),
                     centroid_px=geometry.center_px, axis=axis, rect_corners_px=rect,
                     width_px=geometry.width_px, radius_px=geometry.radius_px,
                     extent_px=geometry.extent_px, candidates=candidates,
                     box=(bx + x0, by + y0, bw, bh), caps_px=geometry.caps_px,
                     cap_radii_px=geometry.cap_radii_px)

    def _shaft_axis(self, hsv: NDArray[np.uint8], comp: NDArray[np.uint8],
                    comp_xy: tuple[int, int], roi: tuple[int, int, int, int],
                    centroid: tuple[float, float], width_px: float
                    ) -> tuple[float, float] | None:
        """Return the axis through the band and the shaft pixels near it (None: no shaft)."""
        c = self.config
        x0, y0, x1, y1 = roi
        radius = c.axis_radius_widths * max(width_px, 4.0)
        # The disc around the band, cut to the region of interest (region coordinates).
        cx, cy = centroid[0] - x0, centroid[1] - y0
        sx0, sy0 = max(0, int(cx - radius)), max(0, int(cy - radius))
        sx1 = min(x1 - x0, int(cx + radius) + 2)
        sy1 = min(y1 - y0, int(cy + radius) + 2)
        if sx1 <= sx0 or sy1 <= sy0:
            return None
        window = hsv[sy0:sy1, sx0:sx1]
        disc = np.zeros(window.shape[:2], np.uint8)
        cv2.circle(disc, (int(round(cx)) - sx0, int(round(cy)) - sy0), int(radius), 255, -1)
        # The band's pixels in the same window (the disc covers the band's box).
        band = np.zeros_like(disc)
        bx, by = comp_xy[0] - sx0, comp_xy[1] - sy0
        h, w = comp.shape
        wx0, wy0 = max(0, bx), max(0, by)
        wx1, wy1 = min(disc.shape[1], bx + w), min(disc.shape[0], by + h)
        if wx1 > wx0 and wy1 > wy0:
            band[wy0:wy1, wx0:wx1] = comp[wy0 - by:wy1 - by, wx0 - bx:wx1 - bx]
        band_count = cv2.countNonZero(band)
        if band_count == 0:
            return None
        # Thresholds that follow the lighting: the shaft is at least ~0.4 of the band's value
        # (the dark wrist is ~0.2), and less saturated than the tissue around it (Otsu's split
        # of the saturations in the disc), both capped by the parameters.
        band_v = cv2.mean(window, mask=band)[2]
        v_min = int(min(c.shaft_v_min, 0.45 * band_v))
        around = cv2.bitwise_and(disc, cv2.bitwise_not(band))
        other = None
        if self.shaft_exclude is not None:
            other = self.shaft_exclude((x0 + sx0, y0 + sy0, x0 + sx1, y0 + sy1))
            if other is not None:
                around &= cv2.bitwise_not(other)
        # Every other row and column is plenty for a histogram and 10x cheaper.
        sat = np.ascontiguousarray(window[::2, ::2, 1])
        hist = cv2.calcHist([sat], [0], np.ascontiguousarray(around[::2, ::2]), [256],
                            [0, 256]).ravel()
        s_max = min(c.shaft_s_max, _otsu_threshold(hist))
        shaft = cv2.inRange(window, (0, 0, v_min), (179, s_max, 255))
        if other is not None:
            # Another instrument's body took shaft pixels of this disc: the fit may be biased.
            self._shaft_cut = cv2.countNonZero(shaft & other & disc) > 0
        shaft &= around
        shaft_count = cv2.countNonZero(shaft)
        if shaft_count < max(10, 0.5 * band_count):
            return None
        # A shaft is a strip through the disc; most of the disc 'shaft-coloured' means the
        # colours do not separate it from the background (e.g. washed-out tissue).
        if shaft_count > _MAX_SHAFT_FILL * cv2.countNonZero(around):
            return None
        shaft |= band
        m = cv2.moments(shaft, binaryImage=True)
        if m['m00'] <= 0.0:
            return None
        axis = principal_axis(m['mu20'], m['mu11'], m['mu02'])
        # The shaft is a strip about one band width wide: when pixels of its colour lie off
        # the strip along the fitted axis (background of a similar colour), refit on the strip.
        centre = (cx - sx0, cy - sy0)
        thickness = max(3, int(round(1.3 * width_px)))
        total = cv2.countNonZero(shaft)
        for _ in range(_STRIP_REFITS):
            strip = np.zeros_like(shaft)
            dx, dy = radius * axis[0], radius * axis[1]
            p0 = (int(round(centre[0] - dx)), int(round(centre[1] - dy)))
            p1 = (int(round(centre[0] + dx)), int(round(centre[1] + dy)))
            cv2.line(strip, p0, p1, 255, thickness)
            inside = shaft & strip
            kept = cv2.countNonZero(inside)
            if kept >= _STRIP_FRACTION * total or kept < band_count:
                break
            m = cv2.moments(inside, binaryImage=True)
            axis = principal_axis(m['mu20'], m['mu11'], m['mu02'])
            shaft, total = inside, kept
        return axis

    def _track_fast(self, rgb: NDArray[np.uint8], t0: int) -> TrackResult:
        c = self.config
        height, width = rgb.shape[:2]
        band = None
        used_roi = False
        roi = self._roi(height, width)
        if roi is not None:
            band = self._segment_fast(rgb, roi)
            if band is not None:
                x, y, w, h = band.box
                x0, y0, x1, y1 = roi
                # A band cut by the region's edge (not the image's) may be larger: search again.
                cut = ((x <= x0 and x0 > 0) or (y <= y0 and y0 > 0)
                       or (x + w >= x1 and x1 < width) or (y + h >= y1 and y1 < height))
                if cut:
                    band = None
                else:
                    used_roi = True
        if band is None:
            band = self._segment_fast(rgb, (0, 0, width, height))
        t1 = time.perf_counter_ns()
        if band is None:
            return TrackResult(found=False, reason=f'no contour over {c.min_area_px:g} px',
                               timings=TrackTimings(_ms(t0, t1), 0.0, 0.0, _ms(t0, t1)))
        corners = vrbr_corners(band.centroid_px, band.axis, c.vm_length_px, c.vm_width_px)
        return self._finish(rgb, band, band.centroid_px, corners,
                            c.vm_length_px * c.vm_width_px, used_roi, t0, t1, t1)

    # --- common final stage ---------------------------------------------------------------

    def _finish(self, rgb: NDArray[np.uint8], band: _Band, centroid_px: tuple[float, float],
                corners: NDArray[np.float64], marker_area_px: float, used_roi: bool,
                t0: int, t1: int, t2: int) -> TrackResult:
        c = self.config
        cue = tip_side_cue(rgb, band.centroid_px, band.axis, band.extent_px, band.width_px,
                           c.tip_probe_widths)
        if self.cue_veto is not None and self.cue_veto(band.centroid_px, band.axis,
                                                       band.extent_px, band.width_px):
            cue = math.nan
        if (self.direction_fallback is not None and self._resolver.previous is None
                and not abs(cue) >= c.tip_min_contrast):
            cue = self.direction_fallback(rgb, band.centroid_px, band.axis, band.extent_px,
                                          band.width_px)
            if not abs(cue) >= c.tip_min_contrast:
                t3 = time.perf_counter_ns()
                return TrackResult(
                    found=False, reason='direction undecided: no history, no tip cue',
                    band_centroid_px=band.centroid_px, band_area_px=band.area_px,
                    candidates=band.candidates,
                    timings=TrackTimings(_ms(t0, t1), _ms(t1, t2), _ms(t2, t3), _ms(t0, t3)))
        direction = self._resolver.resolve(band.axis, cue)
        tip_end = corners[:2].mean(axis=0) - np.asarray(centroid_px)
        if tip_end[0] * direction[0] + tip_end[1] * direction[1] < 0.0:
            corners = corners[[2, 3, 0, 1]]  # keep the tip-first corner order
        if self._dist is not None:
            # The axis in the ideal image: its two points a band width apart, undistorted.
            c0 = np.asarray(band.centroid_px)
            step = max(band.width_px, 4.0) * np.asarray(direction)
            a, b = self.undistort_px([c0 - step, c0 + step])
            n = float(np.hypot(*(b - a)))
            if n > 0.0:
                direction = (float((b - a)[0] / n), float((b - a)[1] / n))
        angle = ig.direction_to_angle_deg(*direction)
        paper_angle = ig.paper_angle_deg(*direction)
        u, v = centroid_px
        depth_m = c.depth_m
        axis_xyz, tilt_deg = None, math.nan
        if c.depth_source == 'band_width' and self._k is not None and band.radius_px > 0.0:
            depth_m = float(self._k[0, 0]) * c.band_radius_m / band.radius_px
        elif c.depth_source == 'cylinder' and self._k is not None and band.radius_px > 0.0:
            est = self._cylinder_3d(centroid_px, direction, band)
            depth_m, axis_xyz, tilt_deg = est.xyz_m[2], est.axis, est.tilt_deg
        xyz = self.position_m(u, v, depth_m)
        self._last_box = band.box
        self._last_width_px = band.width_px
        bx, by, bw, bh = band.box
        partial = bx <= 0 or by <= 0 or bx + bw >= rgb.shape[1] or by + bh >= rgb.shape[0]
        t3 = time.perf_counter_ns()
        return TrackResult(
            found=True, centroid_px=(float(u), float(v)), band_centroid_px=band.centroid_px,
            corners_px=corners, band_corners_px=band.rect_corners_px, direction=direction,
            angle_deg=angle, paper_angle_deg=paper_angle, xyz_m=xyz, band_area_px=band.area_px,
            marker_area_px=float(marker_area_px), candidates=band.candidates, used_roi=used_roi,
            partial=partial,
            timings=TrackTimings(_ms(t0, t1), _ms(t1, t2), _ms(t2, t3), _ms(t0, t3)),
            caps_px=band.caps_px, cap_radii_px=band.cap_radii_px, axis_xyz=axis_xyz,
            tilt_deg=tilt_deg)

    def _cylinder_3d(self, centroid_px: tuple[float, float], direction: tuple[float, float],
                     band: _Band) -> Mono3D:
        """Return the band's 3D centre and axis by the cylinder model (ideal image)."""
        c = self.config
        centre = centroid_px
        caps = band.caps_px
        if self._dist is not None:
            pts = self.undistort_px([centroid_px, *(caps or ())])
            centre = (float(pts[0][0]), float(pts[0][1]))
            if caps is not None:
                caps = ((float(pts[1][0]), float(pts[1][1])), (float(pts[2][0]), float(pts[2][1])))
        return mono_3d(self._k, centre, direction, band.radius_px, c.band_radius_m, caps,
                       band.cap_radii_px, k_inv=self._k_inv)
