"""
Stage 2 of the tracker: the Virtual Rotating Bounding Rectangle (V-RBR) of the paper.

A rectangle of constant pixel size (it does not scale with zoom), centred on stage 1's centroid
and rotated with stage 1's minimum-area rectangle, is drawn in a distinct "virtual marker" (VM)
colour into a copy of the frame; the VM colour is then thresholded again, its contour kept if
its area is over 100 px, and its centroid taken by moments (eq. 3-4).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core.segmentation import find_contours, HsvRange, rgb_to_hsv, threshold_hsv

# Sub-pixel precision of the drawing (cv2.fillPoly shift): 1/16 px.
_DRAW_SHIFT = 4


@dataclass(frozen=True)
class VirtualMarker:
    """The re-detected virtual marker: its contour, area and centroid (full-frame pixels)."""

    contour: NDArray[np.int32]
    area_px: float
    centroid_px: tuple[float, float]


def vrbr_corners(center_px: tuple[float, float], direction: tuple[float, float],
                 length_px: float, width_px: float) -> NDArray[np.float64]:
    """
    Return the 4 corners (4, 2) of a rectangle centred on center_px, long side along direction.

    The corners go round the rectangle: tip-left, tip-right, back-right, back-left (for the
    direction as given).
    """
    ux, uy = direction
    n = float(np.hypot(ux, uy))
    ux, uy = ux / n, uy / n
    a = np.array([ux, uy]) * (length_px / 2.0)
    b = np.array([-uy, ux]) * (width_px / 2.0)
    c = np.asarray(center_px, dtype=np.float64)
    return np.stack([c + a + b, c + a - b, c - a - b, c - a + b])


def draw_vrbr(image_rgb: NDArray[np.uint8], corners_px: NDArray[np.float64],
              colour_rgb: tuple[int, int, int]) -> None:
    """Fill the V-RBR polygon into image_rgb in place (sub-pixel corners)."""
    pts = np.round(np.asarray(corners_px) * (1 << _DRAW_SHIFT)).astype(np.int32)
    cv2.fillPoly(image_rgb, [pts.reshape(-1, 1, 2)], tuple(int(c) for c in colour_rgb),
                 lineType=cv2.LINE_8, shift=_DRAW_SHIFT)


def detect_virtual_marker(image_rgb: NDArray[np.uint8], vm_range: HsvRange,
                          min_area_px: float = 100.0) -> VirtualMarker | None:
    """
    Threshold the VM colour of a frame and return its largest contour over min_area_px.

    :returns: None when no contour of the VM colour is large enough.
    """
    mask = threshold_hsv(rgb_to_hsv(image_rgb), vm_range)
    best: VirtualMarker | None = None
    for contour in find_contours(mask):
        area = cv2.contourArea(contour)
        if area <= min_area_px or (best is not None and area <= best.area_px):
            continue
        m = cv2.moments(contour)
        if m['m00'] <= 0.0:
            continue
        best = VirtualMarker(contour=contour, area_px=float(m['m00']),
                             centroid_px=(m['m10'] / m['m00'], m['m01'] / m['m00']))
    return best
