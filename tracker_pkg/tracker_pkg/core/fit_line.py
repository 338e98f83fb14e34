"""
Final stage of the tracker: the Virtual Fit Line (V-FL) and the direction toward the tool tip.

A line through the virtual marker (paper) or through the band's pixels (fast) gives the axis of
the shaft up to its sign. The sign is resolved toward the tool tip: beyond the band, the tip
side is the dark wrist and the other side the grey shaft, and on smooth motion the direction
stays close to the previous frame's (temporal continuity), so the angle does not flip.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import cv2
import numpy as np
from numpy.typing import NDArray

_STEPS = np.arange(64, dtype=np.float64)


def fit_line(points_px: NDArray) -> tuple[tuple[float, float], tuple[float, float]]:
    """
    Fit a line through points (N, 2) or a contour (N, 1, 2) by least squares (cv2.fitLine).

    :returns: (point on the line, unit direction); the direction's sign is arbitrary.
    """
    pts = np.asarray(points_px, dtype=np.float32).reshape(-1, 2)
    if len(pts) < 2:
        raise ValueError('a line needs at least 2 points')
    vx, vy, x0, y0 = cv2.fitLine(pts, cv2.DIST_L2, 0, 0.01, 0.01).ravel()
    return (float(x0), float(y0)), (float(vx), float(vy))


def principal_axis(mu20: float, mu11: float, mu02: float) -> tuple[float, float]:
    """
    Return the unit direction of the major axis of a region from its central moments.

    This is the least-squares line through the region's pixels (the same as cv2.fitLine with
    DIST_L2 over all of them), in closed form.
    """
    theta = 0.5 * math.atan2(2.0 * mu11, mu20 - mu02)
    return (math.cos(theta), math.sin(theta))


def axis_extent_px(points_px: NDArray, center_px: tuple[float, float],
                   direction: tuple[float, float]) -> tuple[float, float]:
    """Return (min, max) of the points' coordinates along the direction from center_px."""
    pts = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    s = (pts[:, 0] - center_px[0]) * direction[0] + (pts[:, 1] - center_px[1]) * direction[1]
    return float(s.min()), float(s.max())


def _side_minimum_value(rgb: NDArray[np.uint8], center_px: tuple[float, float],
                        direction: tuple[float, float], start_px: float,
                        stop_px: float, samples: int) -> float:
    """Return the darkest HSV value (max of R, G, B) on a segment of the axis; NaN outside."""
    s = start_px + (stop_px - start_px) / max(samples - 1, 1) * _STEPS[:samples]
    xs = (center_px[0] + s * direction[0] + 0.5).astype(np.intp)
    ys = (center_px[1] + s * direction[1] + 0.5).astype(np.intp)
    h, w = rgb.shape[:2]
    inside = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
    if not inside.any():
        return math.nan
    return float(rgb[ys[inside], xs[inside]].max(axis=1).min())


def tip_side_cue(rgb: NDArray[np.uint8], center_px: tuple[float, float],
                 direction: tuple[float, float], extent_px: tuple[float, float],
                 width_px: float, probe_widths: float = 2.0, samples: int = 9) -> float:
    """
    Return how much darker the +direction side of the band is than the -direction side.

    Samples the axis just beyond each end of the band over probe_widths band widths and takes
    the darkest value on each side: the tip side is the dark wrist, the other side the grey
    shaft (the background beyond the wrist does not matter because the minimum is taken).

    :returns: value(-side) - value(+side) in 0..255 units; positive means +direction is the tip;
        NaN when a side is outside the image.
    """
    gap = 0.15 * width_px + 1.0
    probe = max(probe_widths * width_px, 3.0)
    plus = _side_minimum_value(rgb, center_px, direction, extent_px[1] + gap,
                               extent_px[1] + gap + probe, samples)
    minus = _side_minimum_value(rgb, center_px, direction, extent_px[0] - gap,
                                extent_px[0] - gap - probe, samples)
    return minus - plus


@dataclass
class DirectionResolver:
    """
    Choose the sign of an axis direction so that it points toward the tool tip, without flips.

    With a recent previous direction, the sign closest to it wins (continuity) unless the image
    cue has contradicted it with confidence for flip_confirm_frames frames in a row. Without
    one, a confident cue decides; with neither, the direction pointing down the image (+y) is
    taken.

    :param min_contrast: smallest |cue| (0..255 value units) taken as confident.
    :param flip_confirm_frames: consecutive confident contradictions needed to flip.
    :param max_gap_frames: frames without a direction after which the history is forgotten.
    """

    min_contrast: float = 25.0
    flip_confirm_frames: int = 3
    max_gap_frames: int = 15
    _previous: tuple[float, float] | None = field(default=None, init=False, repr=False)
    _frames_since: int = field(default=0, init=False, repr=False)
    _disagreements: int = field(default=0, init=False, repr=False)

    def reset(self) -> None:
        """Forget the history."""
        self._previous = None
        self._frames_since = 0
        self._disagreements = 0

    def mark_lost(self) -> None:
        """Record a frame without a direction."""
        self._frames_since += 1
        if self._frames_since > self.max_gap_frames:
            self.reset()

    @property
    def previous(self) -> tuple[float, float] | None:
        """Return the last resolved direction, if still remembered."""
        return self._previous

    def resolve(self, direction: tuple[float, float], cue: float) -> tuple[float, float]:
        """
        Return direction or its opposite, pointing toward the tip.

        :param cue: tip_side_cue for +direction (NaN when unknown).
        """
        dx, dy = direction
        confident = not math.isnan(cue) and abs(cue) >= self.min_contrast
        by_cue = (dx, dy) if cue > 0.0 else (-dx, -dy)
        if self._previous is not None:
            px, py = self._previous
            by_continuity = (dx, dy) if dx * px + dy * py >= 0.0 else (-dx, -dy)
            chosen = by_continuity
            if confident and by_cue != by_continuity:
                self._disagreements += 1
                if self._disagreements >= self.flip_confirm_frames:
                    chosen = by_cue
                    self._disagreements = 0
            else:
                self._disagreements = 0
        elif confident:
            chosen = by_cue
        else:
            chosen = (dx, dy) if dy > 0.0 or (dy == 0.0 and dx < 0.0) else (-dx, -dy)
        self._previous = chosen
        self._frames_since = 0
        return chosen
