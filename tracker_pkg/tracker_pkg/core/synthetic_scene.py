"""
Synthetic frames of the instrument with known truth, for tests and benchmarks.

A pink background, a grey shaft entering from outside the frame, a coloured band on the shaft
and a dark wrist at the shaft's end, drawn with anti-aliased sub-pixel polygons. The truth is
the band's centre in pixels and the in-image angle of the shaft toward the tip.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core import image_geometry as ig

_SHIFT = 4

BACKGROUND_RGB = (205, 120, 135)
SHAFT_RGB = (150, 150, 155)
BAND_RGB = (40, 190, 70)
WRIST_RGB = (35, 35, 40)


@dataclass(frozen=True)
class SyntheticScene:
    """What to draw: band centre and angle, sizes in pixels, colours, image size."""

    center_px: tuple[float, float] = (320.0, 240.0)
    angle_deg: float = 30.0
    band_length_px: float = 40.0
    shaft_width_px: float = 14.0
    wrist_length_px: float = 26.0
    gap_px: float = 6.0
    width: int = 640
    height: int = 480
    band_rgb: tuple[int, int, int] = BAND_RGB
    background_rgb: tuple[int, int, int] = BACKGROUND_RGB
    noise_std: float = 0.0
    seed: int = 0


def _fill_strip(img: NDArray[np.uint8], p0: NDArray, p1: NDArray, normal: NDArray,
                half_width: float, colour: tuple[int, int, int]) -> None:
    pts = np.stack([p0 + normal * half_width, p1 + normal * half_width,
                    p1 - normal * half_width, p0 - normal * half_width])
    q = np.round(pts * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(img, [q], colour, lineType=cv2.LINE_AA, shift=_SHIFT)


def render_scene(scene: SyntheticScene) -> NDArray[np.uint8]:
    """Draw a scene and return the RGB image (height, width, 3)."""
    return render_scenes([scene])


def render_scenes(scenes: Sequence[SyntheticScene]) -> NDArray[np.uint8]:
    """
    Draw several instruments into one image, each later one in front of the earlier ones.

    The image size, background and noise are the first scene's.
    """
    first = scenes[0]
    img = np.empty((first.height, first.width, 3), np.uint8)
    img[:] = first.background_rgb
    for scene in scenes:
        _draw_instrument(img, scene)
    if first.noise_std > 0.0:
        rng = np.random.default_rng(first.seed)
        noisy = img.astype(np.float32) + rng.normal(0.0, first.noise_std, img.shape)
        img = np.clip(noisy, 0, 255).astype(np.uint8)
    return img


def _draw_instrument(img: NDArray[np.uint8], scene: SyntheticScene) -> None:
    u = np.array(ig.angle_deg_to_direction(scene.angle_deg))
    n = np.array([-u[1], u[0]])
    c = np.asarray(scene.center_px, dtype=np.float64)
    half_band = scene.band_length_px / 2.0
    shaft_end = c + u * (half_band + scene.gap_px)
    far = c - u * 4.0 * (scene.width + scene.height)
    hw = scene.shaft_width_px / 2.0
    _fill_strip(img, far, shaft_end, n, hw, SHAFT_RGB)
    _fill_strip(img, shaft_end, shaft_end + u * scene.wrist_length_px, n, hw * 0.9, WRIST_RGB)
    _fill_strip(img, c - u * half_band, c + u * half_band, n, hw, scene.band_rgb)
