"""Two instruments' shared work: HSV regions, body lines in plain floats, the band's own axis."""
from __future__ import annotations

import cv2
import numpy as np
from tracker_pkg.core.band_model import principal_direction
from tracker_pkg.core.fit_line import principal_axis
from tracker_pkg.core.instruments import Body, body_contains, body_mask, body_of, FrameHsv
from tracker_pkg.core.segmentation import rgb_to_hsv
from tracker_pkg.core.tracker import TrackResult


def _reference_contains(raw: TrackResult, points: np.ndarray, half_widths: float,
                        tip_lengths: float) -> bool:
    """Return the body test as arrays: along <= ahead and |across| <= half width, any point."""
    c = np.asarray(raw.band_corners_px)
    e1, e2 = np.hypot(*(c[1] - c[0])), np.hypot(*(c[2] - c[1]))
    length, width = max(e1, e2), min(e1, e2)
    p = points - np.asarray(raw.band_centroid_px)
    dx, dy = raw.direction
    along = p[:, 0] * dx + p[:, 1] * dy
    across = np.abs(-p[:, 0] * dy + p[:, 1] * dx)
    return bool(np.any((along <= tip_lengths * length) & (across <= half_widths * width)))


def _band(rng: np.random.Generator) -> TrackResult:
    """Return a found band at a random place, direction and size."""
    centre = rng.uniform([50.0, 50.0], [590.0, 430.0])
    angle = rng.uniform(-np.pi, np.pi)
    d = np.array([np.cos(angle), np.sin(angle)])
    n = np.array([-d[1], d[0]])
    length, width = rng.uniform(15.0, 60.0), rng.uniform(8.0, 30.0)
    corners = np.array([centre + sa * 0.5 * length * d + sb * 0.5 * width * n
                        for sa, sb in ((1, 1), (1, -1), (-1, -1), (-1, 1))])
    return TrackResult(found=True, band_centroid_px=(float(centre[0]), float(centre[1])),
                       direction=(float(d[0]), float(d[1])), band_corners_px=corners)


def test_body_lines_decide_as_the_array_test_on_random_bands_and_points():
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(300):
        raw = _band(rng)
        body = body_of(raw)
        assert isinstance(body, Body)
        for half_widths, tip_lengths in ((0.75, 2.5), (1.5, 2.5)):
            points = rng.uniform([0.0, 0.0], [640.0, 480.0], size=(int(rng.integers(1, 16)), 2))
            want = _reference_contains(raw, points, half_widths, tip_lengths)
            assert body.contains(points.tolist(), half_widths, tip_lengths) == want
            assert body_contains(raw, points, half_widths, tip_lengths) == want
            assert body_contains(body, points, half_widths, tip_lengths) == want
            hits += want
    assert 50 < hits < 550   # both answers are exercised (measured: 145 of 600)
    assert body_of(TrackResult(found=False)) is None
    assert not body_contains(None, (1.0, 2.0))


def test_body_mask_of_a_body_line_equals_that_of_its_band():
    raw = _band(np.random.default_rng(3))
    box = (0, 0, 640, 480)
    want = body_mask([raw], box, 1.0, 3.0)
    assert want is not None and np.array_equal(body_mask([body_of(raw)], box, 1.0, 3.0), want)


def test_regions_touching_at_a_corner_convert_each_on_its_own():
    rgb = np.random.default_rng(1).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    hsv = FrameHsv(rgb)
    a, b = (100, 100, 200, 200), (190, 190, 290, 290)   # bounding box 36100 px, together 20000
    hsv.prepare([a, b])
    assert hsv.conversions == 2 and hsv.converted_px == 20000
    for x0, y0, x1, y1 in (a, b, (150, 150, 160, 160), (195, 195, 200, 200)):
        assert np.array_equal(hsv.region(x0, y0, x1, y1), rgb_to_hsv(rgb[y0:y1, x0:x1]))
    assert hsv.conversions == 2
    # A region across both but in neither is converted on request.
    assert np.array_equal(hsv.region(150, 150, 250, 250), rgb_to_hsv(rgb[150:250, 150:250]))
    assert hsv.conversions == 3


def test_band_pixel_moments_give_the_band_points_axis():
    # The own-axis check of a shaft fit (two instruments) uses the component's moments.
    rng = np.random.default_rng(5)
    for _ in range(20):
        comp = np.zeros((60, 80), np.uint8)
        box = ((float(rng.uniform(20, 60)), float(rng.uniform(20, 40))),
               (float(rng.uniform(10, 40)), float(rng.uniform(5, 20))), float(rng.uniform(0, 180)))
        cv2.fillPoly(comp, [cv2.boxPoints(box).astype(np.int32)], 255)
        ys, xs = np.nonzero(comp)
        want = principal_direction(np.stack([xs, ys], axis=1).astype(np.float64))
        m = cv2.moments(comp, binaryImage=True)
        got = principal_axis(m['mu20'], m['mu11'], m['mu02'])
        assert abs(abs(got[0] * want[0] + got[1] * want[1]) - 1.0) < 1e-9


def _drawn_mask(body: Body, box: tuple[int, int, int, int], half_widths: float,
                margin_px: float, tip_lengths: float = 2.5) -> np.ndarray | None:
    """Return the strip drawn into the window whatever its place (None: nothing there)."""
    x0, y0, x1, y1 = box
    cx, cy = body.cx - x0, body.cy - y0
    ahead = tip_lengths * body.length_px
    thickness = max(1, int(round(2.0 * (half_widths * body.width_px + margin_px))))
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.line(mask, (int(round(cx + ahead * body.dx)), int(round(cy + ahead * body.dy))),
             (int(round(cx - 4096.0 * body.dx)), int(round(cy - 4096.0 * body.dy))), 255,
             thickness)
    return mask if mask.any() else None


def test_body_mask_skips_only_windows_the_strip_misses():
    rng = np.random.default_rng(11)
    empty = 0
    for _ in range(3000):
        body = body_of(_band(rng))
        x0, y0 = int(rng.integers(0, 600)), int(rng.integers(0, 440))
        box = (x0, y0, x0 + int(rng.integers(3, 120)), y0 + int(rng.integers(3, 120)))
        want = _drawn_mask(body, box, 1.0, 3.0)
        got = body_mask([body], box, 1.0, 3.0)
        assert (got is None) == (want is None)
        assert got is None or np.array_equal(got, want)
        empty += want is None
    assert 1000 < empty < 2900   # both cases are exercised (measured: 2500 of 3000)
