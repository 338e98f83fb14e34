"""
Several instruments in one frame: one Estimator per instrument, one HSV conversion, identities.

Each instrument is found by its own band colour (colour first: a blob of one colour is only
ever a candidate of its own instrument, and the colour windows may not overlap,
`check_distinct_colours`), then by continuity (each instrument's own gate, filter and
re-acquisition rules, `core/estimator.py`). What one instrument's estimator cannot know alone
is decided here: when its band is not seen and its prediction lies on another instrument's
body found in the same frame (the other passes in front of it), it is reported lost (no
pose) at once instead of coasting on a prediction for a band that is hidden.

The frame is converted to HSV once for all instruments (`FrameHsv`): the regions the trackers
will search first are converted together (one bounding box where they overlap, unless it holds
more pixels than they do; the full frame when any tracker searches it), and every later
request is a view of what was converted. Each found band's body line (`Body`: its centre,
direction and size as plain floats) is computed once a frame and serves every occlusion test
of the others (a few points each: plain floats cost less than numpy arrays there); a body
strip that misses a shaft window is not drawn there.

With one instrument `InstrumentSet.step` is exactly `Estimator.step` (no shared frame, no
occlusion rule): the one-instrument behaviour and speed are those of the Estimator alone.

Pure numpy/OpenCV; no ROS.
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass
import math
from typing import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core.estimator import Estimate, Estimator, PREDICTED
from tracker_pkg.core.segmentation import HsvRange, rgb_to_hsv
from tracker_pkg.core.tracker import (CueVeto, DirectionFallback, ShaftExclude, ShaftHold,
                                      TrackResult)

Box = tuple[int, int, int, int]  # x0, y0, x1, y1 (x1, y1 excluded)

# A band colour other than the shipped green gets a hue window of +-BAND_HUE_HALF_WIDTH
# (OpenCV units) around its hue and saturation / value floors at these fractions of its own
# (the same rule the pipeline applies to a scenario's band colour).
BAND_HUE_HALF_WIDTH = 12
BAND_S_MIN_FRACTION = 0.6
BAND_V_MIN_FRACTION = 0.2


def band_hsv_for_rgb(band_rgb: Sequence[float]) -> HsvRange:
    """
    Return the HSV window (OpenCV units) of a band colour given as linear RGB in [0, 1].

    :raises ValueError: the colour is too grey (saturation < 0.3) to be told apart by hue.
    """
    rgb = tuple(float(c) for c in band_rgb)
    hue, saturation, value = colorsys.rgb_to_hsv(*rgb)
    if saturation < 0.3:
        raise ValueError(f'band colour {list(rgb)} is too grey to track by hue')
    h = round(hue * 180.0) % 180
    return HsvRange((h - BAND_HUE_HALF_WIDTH) % 180, (h + BAND_HUE_HALF_WIDTH) % 180,
                    int(round(BAND_S_MIN_FRACTION * saturation * 255.0)), 255,
                    int(round(BAND_V_MIN_FRACTION * value * 255.0)), 255)


def _hue_set(r: HsvRange) -> set[int]:
    if r.wraps:
        return set(range(r.h_min, 180)) | set(range(0, r.h_max + 1))
    return set(range(r.h_min, r.h_max + 1))


def hsv_ranges_overlap(a: HsvRange, b: HsvRange) -> bool:
    """Return whether some HSV colour lies in both windows (hue ranges may wrap)."""
    return (bool(_hue_set(a) & _hue_set(b)) and a.s_min <= b.s_max and b.s_min <= a.s_max
            and a.v_min <= b.v_max and b.v_min <= a.v_max)


def check_distinct_colours(ranges: Sequence[tuple[str, HsvRange]]) -> tuple[str, str] | None:
    """Return the first two names whose colour windows overlap (None: all distinct)."""
    for i, (name_a, a) in enumerate(ranges):
        for name_b, b in ranges[i + 1:]:
            if hsv_ranges_overlap(a, b):
                return name_a, name_b
    return None


def _union(a: Box, b: Box) -> Box:
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def _area(a: Box) -> int:
    return (a[2] - a[0]) * (a[3] - a[1])


def _within(a: Box, b: Box) -> bool:
    return b[0] <= a[0] and b[1] <= a[1] and a[2] <= b[2] and a[3] <= b[3]


def _overlap(a: Box, b: Box) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def merge_boxes(boxes: Sequence[Box]) -> list[Box]:
    """Return the boxes with every overlapping group replaced by its bounding box."""
    out = list(boxes)
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                if _overlap(out[i], out[j]):
                    out[i] = _union(out[i], out.pop(j))
                    merged = True
                    break
            if merged:
                break
    return out


class FrameHsv:
    """
    One frame's HSV, converted once for every tracker of the frame.

    `prepare` converts the regions the trackers will search; `region` returns a view of a
    converted region that holds the request, and converts (and keeps) the request otherwise.
    HSV is per pixel, so a view of a larger conversion equals the region's own conversion.
    """

    def __init__(self, rgb: NDArray[np.uint8]) -> None:
        """Hold the frame; nothing is converted yet."""
        self.rgb = rgb
        self.height, self.width = rgb.shape[:2]
        self._parts: list[tuple[Box, NDArray[np.uint8]]] = []
        self.conversions = 0
        self.converted_px = 0

    def _convert(self, box: Box) -> NDArray[np.uint8]:
        x0, y0, x1, y1 = box
        hsv = rgb_to_hsv(self.rgb[y0:y1, x0:x1])
        self.conversions += 1
        self.converted_px += (x1 - x0) * (y1 - y0)
        if box == (0, 0, self.width, self.height):
            self._parts = []  # every later request is a view of the full frame
        self._parts.append((box, hsv))
        return hsv

    def prepare(self, regions: Sequence[Box | None]) -> None:
        """
        Convert the regions trackers will search (None: the full frame), overlaps once.

        Overlapping regions are converted as their bounding box when it holds fewer pixels
        than they do together, else each on its own (two windows touching at a corner: their
        bounding box would be up to twice their pixels).
        """
        if not regions:
            return
        if any(r is None for r in regions):
            self._convert((0, 0, self.width, self.height))
            return
        boxes = [r for r in regions if r is not None]
        for union in merge_boxes(boxes):
            members = [b for b in boxes if _within(b, union)]
            parts = members if _area(union) > sum(_area(b) for b in members) else [union]
            for box in parts:
                if self._find(box) is None:
                    self._convert(box)

    def _find(self, box: Box) -> NDArray[np.uint8] | None:
        x0, y0, x1, y1 = box
        for (px0, py0, px1, py1), hsv in self._parts:
            if px0 <= x0 and py0 <= y0 and x1 <= px1 and y1 <= py1:
                return hsv[y0 - py0:y1 - py0, x0 - px0:x1 - px0]
        return None

    def region(self, x0: int, y0: int, x1: int, y1: int) -> NDArray[np.uint8]:
        """Return the HSV of rgb[y0:y1, x0:x1] (a view when already converted)."""
        box = (x0, y0, x1, y1)
        found = self._find(box)
        return found if found is not None else self._convert(box)


@dataclass(frozen=True)
class OcclusionConfig:
    """
    How far another instrument's body reaches, in its band's measured sizes.

    The body is a strip along the other band's axis: backwards over the whole shaft (to the
    image border), forwards tip_lengths band lengths (the wrist and the jaws). A band partly
    under it (any point of the band's rectangle within touch_half_widths band widths of the
    axis) is measured with a biased centre when it is the farther of the two; a band not seen
    at all whose prediction lies within hidden_half_widths band widths is behind it (of two
    the one that lost more of its own area is behind, and a band with at least whole_share of
    its running area is whole, hidden nowhere). An instrument's last found band marks its
    body for the others' tip-side cues for body_memory_frames frames.

    The other instruments' bodies are left out of each shaft fit: a strip shaft_half_widths
    band widths plus shaft_margin_px either side of the axis (the grey shaft is the band's
    width, wider nearer the camera, and moves a few pixels a frame), from this frame's answer
    when the other was tracked first, its last one otherwise (up to shaft_memory_frames old).
    A band whose direction neither history nor the tip cue decides takes the shaft's side: the
    shaft runs from the band to the image border, so the side of the band with shaft-grey
    pixels on at least shaft_fraction of entry_probe_widths band widths of its axis (and the
    other side not) is the shaft's, the tip the other's; else the sign nearest the band's last
    found direction, when it was found within direction_memory_frames and its axis lies within
    direction_memory_deg of it; undecided, the frame is refused (no pose).

    Each instrument pivots about its remote centre, so its image axis passes through the
    remote centre's image (`InstrumentSet.pivot_px`, learnt from pivot_min_frames uncut shaft
    fits whose directions spread at least pivot_min_spread_deg and whose lines meet within
    pivot_max_ratio): a shaft fit cut by another's body mask, or more than pivot_max_dev_deg
    off the line from its band to that pivot, takes the line.
    """

    tip_lengths: float = 2.5
    touch_half_widths: float = 0.75
    hidden_half_widths: float = 1.5
    whole_share: float = 0.97
    body_memory_frames: int = 150
    shaft_half_widths: float = 1.0
    shaft_margin_px: float = 3.0
    shaft_memory_frames: int = 15
    entry_probe_widths: float = 4.0
    shaft_fraction: float = 0.7
    direction_memory_frames: int = 90
    direction_memory_deg: float = 45.0
    pivot_min_frames: int = 30
    pivot_max_ratio: float = 0.05
    pivot_min_spread_deg: float = 1.0
    pivot_max_dev_deg: float = 5.0


def _band_size_px(raw: TrackResult) -> tuple[float, float] | None:
    """Return the (length, width) of a found band's minimum-area rectangle."""
    if raw.band_corners_px is None:
        return None
    c = np.asarray(raw.band_corners_px, dtype=np.float64)
    e1 = float(np.hypot(*(c[1] - c[0])))
    e2 = float(np.hypot(*(c[2] - c[1])))
    return max(e1, e2), min(e1, e2)


@dataclass(frozen=True)
class Body:
    """A found instrument's body line: its band's centre, direction and size, plain floats."""

    cx: float
    cy: float
    dx: float
    dy: float
    length_px: float
    width_px: float

    def contains(self, points_px: Sequence[tuple[float, float]], half_widths: float,
                 tip_lengths: float) -> bool:
        """Return whether any point lies on the body (see body_contains)."""
        ahead, across_max = tip_lengths * self.length_px, half_widths * self.width_px
        cx, cy, dx, dy = self.cx, self.cy, self.dx, self.dy
        # Plain floats: a few points cost less than the numpy arrays that would hold them.
        for x, y in points_px:
            px, py = x - cx, y - cy
            if px * dx + py * dy <= ahead and abs(py * dx - px * dy) <= across_max:
                return True
        return False


def body_of(raw: TrackResult) -> Body | None:
    """Return a found band's body line (None: not found, or no axis or rectangle)."""
    if not raw.found or raw.band_centroid_px is None or raw.direction is None:
        return None
    size = _band_size_px(raw)
    if size is None:
        return None
    return Body(float(raw.band_centroid_px[0]), float(raw.band_centroid_px[1]),
                float(raw.direction[0]), float(raw.direction[1]), size[0], size[1])


def body_contains(raw: TrackResult | Body | None,
                  points_px: NDArray[np.float64] | Sequence[float],
                  half_widths: float = OcclusionConfig.hidden_half_widths,
                  tip_lengths: float = OcclusionConfig.tip_lengths) -> bool:
    """
    Return whether a point (or any of N points, (N, 2)) lies on a found instrument's body.

    The body: the strip along the band's axis, half_widths band widths either side, from the
    image border behind the band (the shaft) to tip_lengths band lengths ahead of its centre.
    """
    body = raw if isinstance(raw, Body) or raw is None else body_of(raw)
    if body is None:
        return False
    points = np.asarray(points_px, dtype=np.float64).reshape(-1, 2).tolist()
    return body.contains(points, half_widths, tip_lengths)


def body_mask(raws: Sequence[TrackResult | Body], box: Box, half_widths: float,
              margin_px: float, tip_lengths: float = OcclusionConfig.tip_lengths
              ) -> NDArray[np.uint8] | None:
    """
    Return the mask (255) of a window's pixels on the found instruments' bodies (None: none).

    Each body is the strip along its band's axis, half_widths band widths plus margin_px
    either side, from tip_lengths band lengths ahead of the band's centre back past the image
    border (the shaft).
    """
    x0, y0, x1, y1 = box
    mask: NDArray[np.uint8] | None = None
    for raw in raws:
        body = raw if isinstance(raw, Body) else body_of(raw)
        if body is None:
            continue
        cx, cy = body.cx - x0, body.cy - y0
        dx, dy = body.dx, body.dy
        ahead, behind = tip_lengths * body.length_px, 4096.0
        thickness = max(1, int(round(2.0 * (half_widths * body.width_px + margin_px))))
        # A strip that misses the window draws nothing there: skip it (the common case of
        # two instruments apart). The reach allows for the line's caps and its endpoints'
        # rounding, so that nothing the drawing would mark is skipped.
        reach = 0.5 * thickness + 3.0
        corners = ((-cx, -cy), (x1 - x0 - cx, -cy), (-cx, y1 - y0 - cy),
                   (x1 - x0 - cx, y1 - y0 - cy))
        across = [py * dx - px * dy for px, py in corners]
        if min(across) > reach or max(across) < -reach \
                or min(px * dx + py * dy for px, py in corners) > ahead + reach:
            continue
        if mask is None:
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.line(mask, (int(round(cx + ahead * dx)), int(round(cy + ahead * dy))),
                 (int(round(cx - behind * dx)), int(round(cy - behind * dy))), 255, thickness)
    if mask is None or not mask.any():
        return None
    return mask


def shaft_side_cue(rgb: NDArray[np.uint8], centre_px: tuple[float, float],
                   axis: tuple[float, float], extent_px: tuple[float, float], width_px: float,
                   others: Sequence[TrackResult | Body] = (),
                   config: OcclusionConfig = OcclusionConfig(), s_max: int = 40,
                   v_min: int = 70, contrast: float = 255.0) -> float:
    """
    Return a cue for +axis as the tip from the shaft's side: +contrast, -contrast or NaN.

    Samples the axis beyond each end of the band over config.entry_probe_widths band widths;
    a sample is shaft-grey when its saturation <= s_max and value >= v_min (HSV, OpenCV
    units), and samples outside the image are not counted. The side with shaft on
    config.shaft_fraction of its counted samples (at least 3) while the other side has not is
    the shaft's: the tip is the other one. NaN: undecided, also when a sample lies near
    another instrument's body (config.hidden_half_widths), whose grey shaft it may be.
    """
    h, w = rgb.shape[:2]
    gap = 0.15 * width_px + 1.0
    probe = max(config.entry_probe_widths * width_px, 6.0)
    bodies = [b for b in (r if isinstance(r, Body) else body_of(r) for r in others)
              if b is not None]
    fractions = []
    for sign, end in ((1.0, extent_px[1]), (-1.0, extent_px[0])):
        s = sign * np.linspace(abs(end) + gap, abs(end) + gap + probe, 12)
        xs = centre_px[0] + s * axis[0]
        ys = centre_px[1] + s * axis[1]
        keep = (xs >= 0) & (xs <= w - 1) & (ys >= 0) & (ys <= h - 1)
        pts = np.stack([xs[keep], ys[keep]], axis=1).tolist()
        if any(b.contains(pts, config.hidden_half_widths, config.tip_lengths) for b in bodies):
            return math.nan
        if int(keep.sum()) < 3:
            fractions.append(math.nan)
            continue
        px = rgb[(ys[keep] + 0.5).astype(np.intp), (xs[keep] + 0.5).astype(np.intp)]
        px = px.astype(np.int32)
        v = px.max(axis=1)
        s_px = np.where(v > 0, (v - px.min(axis=1)) * 255 // np.maximum(v, 1), 0)
        fractions.append(float(np.mean((s_px <= s_max) & (v >= v_min))))
    plus, minus = fractions

    def shaft(f: float) -> bool:
        return not math.isnan(f) and f >= config.shaft_fraction

    def not_shaft(f: float) -> bool:
        return math.isnan(f) or f < 0.5 * config.shaft_fraction

    if shaft(minus) and not_shaft(plus):
        return contrast
    if shaft(plus) and not_shaft(minus):
        return -contrast
    return math.nan


def band_points_px(raw: TrackResult) -> NDArray[np.float64] | None:
    """Return points over a found band's rectangle: 5 along its length, 3 across (15, 2)."""
    if raw.band_corners_px is None:
        return None
    c = np.asarray(raw.band_corners_px, dtype=np.float64)
    a, b, d = c[0], c[1] - c[0], c[3] - c[0]
    s = np.linspace(0.0, 1.0, 5)
    t = np.linspace(0.0, 1.0, 3)
    if float(b @ b) < float(d @ d):
        s, t = t, s
    return np.array([a + i * b + j * d for i in s for j in t])


@dataclass(frozen=True)
class InstrumentEstimate:
    """One instrument's answer for a frame."""

    name: str
    estimate: Estimate


class InstrumentSet:
    """Track several instruments in the same frames, each by its own Estimator."""

    def __init__(self, estimators: Sequence[tuple[str, Estimator]],
                 occlusion: OcclusionConfig = OcclusionConfig()) -> None:
        """Hold (name, estimator) pairs, in the order given; names must be distinct."""
        if not estimators:
            raise ValueError('no instrument to track')
        names = [n for n, _ in estimators]
        if len(set(names)) != len(names):
            raise ValueError(f'instrument names repeat: {names}')
        self.names = tuple(names)
        self.estimators = tuple(e for _, e in estimators)
        self.occlusion = occlusion
        self.last_hsv_conversions = 0
        # Each instrument's last found band and its frame number: where its body is for the
        # others' tip-side cues (it moves a few pixels a frame, and its shaft stays in view
        # while its band is hidden), for up to occlusion.body_memory_frames.
        self._last_found: list[tuple[int, TrackResult] | None] = [None] * len(self.estimators)
        # Their body lines (body_of), computed once per found band.
        self._last_body: list[Body | None] = [None] * len(self.estimators)
        # Each instrument's axes as lines l (l . p = 0), summed as l l^T: its pivot.
        self._pivot_lines = [np.zeros((3, 3)) for _ in self.estimators]
        self._pivot_frames = [0] * len(self.estimators)
        self._frame = 0

    def __len__(self) -> int:
        """Return the number of instruments."""
        return len(self.estimators)

    def _veto(self, others: Sequence[Body], probe_widths: float) -> CueVeto | None:
        """
        Return a tip-cue veto: True when a band's tip-side probes lie on another's body.

        The cue compares the darkness just beyond the band's two ends (dark wrist, grey
        shaft); where another instrument lies there its shaft or wrist is measured instead,
        and the direction keeps its continuity rather than flip on that.
        """
        found = list(others)
        if not found:
            return None
        c = self.occlusion

        def veto(centre: tuple[float, float], axis: tuple[float, float],
                 extent: tuple[float, float], width_px: float) -> bool:
            gap = 0.15 * width_px + 1.0
            probe = max(probe_widths * width_px, 3.0)
            # 5 probes beyond each end (np.linspace's), as plain floats.
            s = [extent[1] + gap + probe * k / 4.0 for k in range(5)] \
                + [extent[0] - gap - probe * k / 4.0 for k in range(5)]
            points = [(centre[0] + t * axis[0], centre[1] + t * axis[1]) for t in s]
            return any(b.contains(points, c.touch_half_widths, c.tip_lengths) for b in found)
        return veto

    def _bodies(self, i: int, bodies: Sequence[Body | None]) -> list[Body]:
        """Return the other instruments' bodies for instrument i: this frame's, else recent."""
        out = []
        for j, last in enumerate(self._last_found):
            if j == i:
                continue
            if j < len(bodies) and bodies[j] is not None:
                out.append(bodies[j])
            elif last is not None and self._last_body[j] is not None and \
                    self._frame - last[0] <= self.occlusion.shaft_memory_frames:
                out.append(self._last_body[j])
        return out

    def _shaft_exclude(self, bodies: Sequence[Body]) -> ShaftExclude:
        """
        Return the shaft fit's mask of the other instruments' bodies.

        Set even when no other is found: with it the tracker also refuses a shaft fit far off
        its band's own axis (an other's shaft that no mask covered).
        """
        found = list(bodies)
        c = self.occlusion

        def exclude(box: Box) -> NDArray[np.uint8] | None:
            if not found:
                return None
            return body_mask(found, box, c.shaft_half_widths, c.shaft_margin_px, c.tip_lengths)
        return exclude

    def _fallback(self, i: int, bodies: Sequence[Body]) -> DirectionFallback:
        """Return instrument i's direction rule for a band no history or tip cue decides."""
        tracker = self.estimators[i].tracker
        found = list(bodies)
        c = self.occlusion

        contrast = 2.0 * tracker.config.tip_min_contrast
        last = self._last_found[i]
        remembered = None
        if last is not None and last[1].direction is not None \
                and self._frame - last[0] <= c.direction_memory_frames:
            remembered = last[1].direction

        def fallback(rgb: NDArray[np.uint8], centre: tuple[float, float],
                     axis: tuple[float, float], extent: tuple[float, float],
                     width_px: float) -> float:
            cue = shaft_side_cue(rgb, centre, axis, extent, width_px, found, c,
                                 2 * tracker.config.shaft_s_max, tracker.config.shaft_v_min,
                                 contrast)
            if math.isnan(cue) and remembered is not None:
                # The instrument pivots about its remote centre: a band back after a short
                # absence points near where it last did (an axis far from it decides nothing).
                dot = axis[0] * remembered[0] + axis[1] * remembered[1]
                if abs(dot) >= math.cos(math.radians(c.direction_memory_deg)):
                    cue = contrast if dot > 0.0 else -contrast
            return cue
        return fallback

    def pivot_px(self, i: int) -> NDArray[np.float64] | None:
        """
        Return instrument i's pivot in the image, homogeneous (3,), or None while unknown.

        The shaft passes through the remote centre, fixed under a fixed endoscope: every
        image axis of the shaft passes through the remote centre's image (homogeneous, so a
        point far outside the image or at infinity is fine). It is the least-squares meeting
        point of the axes of the frames whose shaft fit was neither cut by another body nor
        replaced, once occlusion.pivot_min_frames of them are in, their directions spread
        (RMS) at least occlusion.pivot_min_spread_deg, and they meet at a point (smallest
        eigenvalue at most occlusion.pivot_max_ratio of the next).
        """
        c = self.occlusion
        if self._pivot_frames[i] < c.pivot_min_frames:
            return None
        lines = self._pivot_lines[i] / self._pivot_frames[i]
        # The lines' normals: their spread of directions (RMS about the mean, as a sine); axes
        # that all point one way meet nowhere in particular. (The 2x2's smaller eigenvalue in
        # closed form.)
        a, b, d = float(lines[0, 0]), float(lines[0, 1]), float(lines[1, 1])
        smaller = 0.5 * (a + d) - math.hypot(0.5 * (a - d), b)
        if smaller < math.sin(math.radians(c.pivot_min_spread_deg)) ** 2 * (a + d):
            return None
        values, vectors = np.linalg.eigh(lines)
        if values[0] > c.pivot_max_ratio * values[1]:
            return None
        return vectors[:, 0]

    def _hold(self, i: int) -> ShaftHold:
        """
        Return instrument i's shaft rule: the axis toward its pivot when its own fit is unsure.

        A shaft fit cut by another instrument's body mask, or none, or one more than
        occlusion.pivot_max_dev_deg off the line from the band to the pivot (the fit took
        another's shaft that no mask covered), is replaced by that line.
        """
        pivot = self.pivot_px(i)
        cos_max = math.cos(math.radians(self.occlusion.pivot_max_dev_deg))

        def hold(centroid: tuple[float, float], width_px: float,
                 fit: tuple[float, float] | None, cut: bool) -> tuple[float, float] | None:
            if pivot is None:
                return None
            px, py, pw = pivot
            dx, dy = px - pw * centroid[0], py - pw * centroid[1]
            norm = math.hypot(dx, dy)
            if norm == 0.0:
                return None
            if not cut and fit is not None and abs(fit[0] * dx + fit[1] * dy) >= cos_max * norm:
                return None
            return (dx / norm, dy / norm)
        return hold

    def _learn_pivot(self, i: int, raw: TrackResult) -> None:
        """Add a found band's axis to instrument i's pivot when its own shaft fit decided it."""
        tracker = self.estimators[i].tracker
        if tracker.last_shaft_cut or tracker.last_shaft_held or raw.partial \
                or raw.band_centroid_px is None or raw.direction is None:
            return
        cx, cy = raw.band_centroid_px
        dx, dy = raw.direction
        line = np.array([-dy, dx, dy * cx - dx * cy])
        self._pivot_lines[i] += np.outer(line, line)
        self._pivot_frames[i] += 1

    def _share(self, i: int, raw: TrackResult) -> float:
        """Return the found band's area over its own running area (1 before a model)."""
        model = self.estimators[i].area_model_px
        return raw.band_area_px / model if model > 0.0 else 1.0

    def _behind(self, i: int, raw_i: TrackResult, j: int, raw_j: TrackResult) -> bool:
        """
        Return whether found band i is partly hidden by instrument j (found, touching it).

        Where two instruments overlap only the front one is seen, so the hidden band is the
        one that lost part of its area; two whole bands merely touch. (The bands' depths are
        no help: a band partly hidden is measured too wide or too narrow.)
        """
        share_i = self._share(i, raw_i)
        return share_i < self.occlusion.whole_share and share_i < self._share(j, raw_j)

    def _occluder(self, i: int, raws: Sequence[TrackResult], bodies: Sequence[Body | None]
                  ) -> str:
        """Return the name of a found instrument in front of found band i (empty: none)."""
        raw = raws[i]
        # A whole band is hidden nowhere (the common case: no geometry to test).
        if not raw.found or self._share(i, raw) >= self.occlusion.whole_share:
            return ''
        points = band_points_px(raw)
        if points is None:
            return ''
        c = self.occlusion
        listed = points.tolist()
        for j, other in enumerate(raws):
            body = bodies[j]
            if j != i and body is not None \
                    and body.contains(listed, c.touch_half_widths, c.tip_lengths) \
                    and self._behind(i, raw, j, other):
                return self.names[j]
        return ''

    def step(self, t_ns: int, rgb: NDArray[np.uint8]) -> list[InstrumentEstimate]:
        """Track every instrument in one frame stamped t_ns."""
        if len(self.estimators) == 1:
            return [InstrumentEstimate(self.names[0], self.estimators[0].step(t_ns, rgb))]
        hsv = FrameHsv(rgb)
        for e in self.estimators:
            e.prepare(t_ns)
        h, w = rgb.shape[:2]
        hsv.prepare([e.tracker.search_region(h, w) for e in self.estimators])
        self._frame += 1
        memory = self.occlusion.body_memory_frames
        for i, e in enumerate(self.estimators):
            others = [self._last_body[j] for j, last in enumerate(self._last_found)
                      if j != i and last is not None and self._frame - last[0] <= memory
                      and self._last_body[j] is not None]
            e.tracker.cue_veto = self._veto(others, e.tracker.config.tip_probe_widths)
        raws: list[TrackResult] = []
        bodies: list[Body | None] = []
        for i, e in enumerate(self.estimators):
            near = self._bodies(i, bodies)
            e.tracker.shaft_exclude = self._shaft_exclude(near)
            e.tracker.direction_fallback = self._fallback(i, near)
            e.tracker.shaft_hold = self._hold(i)
            raws.append(e.tracker.track(rgb, hsv))
            bodies.append(body_of(raws[-1]))
        for i, raw in enumerate(raws):
            if raw.found:
                self._last_found[i] = (self._frame, raw)
                self._last_body[i] = bodies[i]
                self._learn_pivot(i, raw)
        self.last_hsv_conversions = hsv.conversions
        out = []
        for i, (e, raw) in enumerate(zip(self.estimators, raws)):
            front = self._occluder(i, raws, bodies)
            out.append(e.update(t_ns, rgb, raw, f'{front} in front of it' if front else ''))
        c = self.occlusion
        for i, est in enumerate(out):
            if est.status != PREDICTED or est.raw.found or est.pose_uv_angle is None:
                continue
            point = [tuple(est.pose_uv_angle[:2])]
            for j, body in enumerate(bodies):
                if j != i and body is not None \
                        and body.contains(point, c.hidden_half_widths, c.tip_lengths):
                    out[i] = self.estimators[i].drop_track(
                        est, f'hidden: {self.names[j]} in front of the predicted band')
                    break
        return [InstrumentEstimate(n, e) for n, e in zip(self.names, out)]

    def reset(self) -> None:
        """Forget every instrument's state."""
        for e in self.estimators:
            e.reset()
        self._last_found = [None] * len(self.estimators)
        self._last_body = [None] * len(self.estimators)
        self._pivot_lines = [np.zeros((3, 3)) for _ in self.estimators]
        self._pivot_frames = [0] * len(self.estimators)


def lost_in_most_frames(lost_by: dict[str, int], processed: int) -> list[str]:
    """Return the instruments without a pose in more than half of the processed frames."""
    return [name for name, lost in lost_by.items() if processed > 0 and lost > 0.5 * processed]


__all__ = ['band_hsv_for_rgb', 'band_points_px', 'Body', 'body_contains', 'body_mask', 'body_of',
           'check_distinct_colours', 'FrameHsv', 'hsv_ranges_overlap', 'InstrumentEstimate',
           'InstrumentSet', 'lost_in_most_frames', 'merge_boxes', 'OcclusionConfig',
           'shaft_side_cue']
