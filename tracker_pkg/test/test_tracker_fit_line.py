"""Unit tests of the fit line, the band cylinder model and the tip-direction resolver."""
import math

import numpy as np
import pytest
from tracker_pkg.core.band_model import band_geometry, principal_direction
from tracker_pkg.core.fit_line import (axis_extent_px, DirectionResolver, fit_line, principal_axis,
                                       tip_side_cue)


def _line_points(angle_rad, n=50, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(-20, 20, n)
    pts = np.stack([10 + t * math.cos(angle_rad), 5 + t * math.sin(angle_rad)], 1)
    return pts + rng.normal(0, noise, pts.shape)


@pytest.mark.parametrize('angle', [0.0, 0.4, 1.2, 2.0, 3.0])
def test_fit_line_and_principal_axis_agree(angle):
    pts = _line_points(angle, noise=0.3, seed=3)
    (x0, y0), (vx, vy) = fit_line(pts)
    d = pts - pts.mean(0)
    pa = principal_axis(float(d[:, 0] @ d[:, 0]), float(d[:, 0] @ d[:, 1]),
                        float(d[:, 1] @ d[:, 1]))
    pd = principal_direction(pts)
    truth = (math.cos(angle), math.sin(angle))
    for u in ((vx, vy), pa, pd):
        assert abs(u[0] * truth[0] + u[1] * truth[1]) == pytest.approx(1.0, abs=1e-3)
    assert (x0, y0) == pytest.approx(tuple(pts.mean(0)), abs=1e-3)
    with pytest.raises(ValueError):
        fit_line(pts[:1])


def test_axis_extent():
    pts = _line_points(0.0)
    assert axis_extent_px(pts, (10.0, 5.0), (1.0, 0.0)) == pytest.approx((-20.0, 20.0))


def test_tip_cue_points_to_the_dark_side():
    rgb = np.full((100, 200, 3), 150, np.uint8)   # grey shaft everywhere
    rgb[40:60, 130:160] = 20                      # dark wrist right of the band
    cue = tip_side_cue(rgb, (100.0, 50.0), (1.0, 0.0), (-15.0, 15.0), 20.0)
    assert cue > 100
    assert tip_side_cue(rgb, (100.0, 50.0), (-1.0, 0.0), (-15.0, 15.0), 20.0) < -100
    assert math.isnan(tip_side_cue(rgb, (5.0, 50.0), (-1.0, 0.0), (-15.0, 15.0), 20.0))


def test_resolver_follows_a_full_turn_without_flips():
    r = DirectionResolver(min_contrast=25.0, flip_confirm_frames=3)
    previous = None
    for a in np.linspace(0, 4 * math.pi, 400):
        line = (math.cos(a), math.sin(a))
        # The line's sign is arbitrary frame to frame; no cue at all.
        given = line if int(a * 7) % 2 else (-line[0], -line[1])
        d = r.resolve(given, math.nan)
        if previous is not None:
            assert d[0] * previous[0] + d[1] * previous[1] > 0.9
        previous = d


def test_resolver_uses_the_cue_first_and_flips_only_when_confirmed():
    r = DirectionResolver(min_contrast=25.0, flip_confirm_frames=3)
    assert r.resolve((1.0, 0.0), -60.0) == (-1.0, 0.0)      # the cue says -x is the tip
    # Two contrary frames are outvoted by continuity, the third flips.
    assert r.resolve((1.0, 0.0), 60.0) == (-1.0, 0.0)
    assert r.resolve((1.0, 0.0), 60.0) == (-1.0, 0.0)
    assert r.resolve((1.0, 0.0), 60.0) == (1.0, 0.0)
    # A weak cue does not count.
    assert r.resolve((1.0, 0.0), -10.0) == (1.0, 0.0)
    r.reset()
    assert r.resolve((0.0, -1.0), math.nan) == (0.0, 1.0)   # no cue, no history: +y
    for _ in range(20):
        r.mark_lost()
    assert r.previous is None


def _band_pixels(center, axis, length, width):
    """Pixels of a plain rectangle (a band seen from the side: no cap to correct)."""
    ux, uy = axis
    ys, xs = np.mgrid[0:200, 0:200]
    s = (xs - center[0]) * ux + (ys - center[1]) * uy
    n = -(xs - center[0]) * uy + (ys - center[1]) * ux
    inside = (np.abs(s) <= length / 2) & (np.abs(n) <= width / 2)
    return np.stack([xs[inside], ys[inside]], 1).astype(float)


def test_band_geometry_of_a_side_view_is_its_centre():
    axis = (math.cos(0.5), math.sin(0.5))
    px = _band_pixels((101.3, 98.7), axis, 80.0, 30.0)
    g = band_geometry(px, axis, length_over_radius=20.0 / 4.2)
    assert g.center_px == pytest.approx((101.3, 98.7), abs=0.6)
    assert g.width_px == pytest.approx(31.0, abs=1.5)
    plain = band_geometry(px, axis, correct_caps=False)
    assert plain.center_px == pytest.approx(tuple(px.mean(0)))
