"""The overlay: V-RBR, crossbar, fit line, static graph and status, on a copy of the frame."""
import numpy as np
from tracker_pkg.core.overlay import draw_overlay, OverlayStyle, status_text
from tracker_pkg.core.synthetic_scene import render_scene, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig, TrackResult


def _changed(a, b):
    return np.any(a != b, axis=2)


def test_overlay_draws_on_a_copy_with_crossbar_through_the_centroid():
    rgb = render_scene(SyntheticScene(center_px=(300.0, 200.0), angle_deg=40.0))
    before = rgb.copy()
    result = Tracker(TrackerConfig(centre_model='centroid')).track(rgb)
    out = draw_overlay(rgb, result)
    assert np.array_equal(rgb, before) and out.shape == rgb.shape and out.dtype == np.uint8
    changed = _changed(out, rgb)
    u, v = (int(round(c)) for c in result.centroid_px)
    # The crossbar spans the frame: far from the band, its column and row are drawn on.
    assert changed[470, u] and changed[v, 630]
    assert not changed[470, u + 40] and not changed[v - 40, 630]
    # The crossbar is in its colour (anti-aliased: the nearest column) on the background.
    crossbar = np.array(OverlayStyle().crossbar_rgb)
    assert np.abs(out[470, u - 1:u + 2].astype(int) - crossbar).sum(axis=1).min() < 60
    # The static graph sits in the lower-left corner whatever the result.
    lost = draw_overlay(rgb, TrackResult(found=False, reason='nothing'))
    assert _changed(lost, rgb)[380:470, 10:110].any()
    assert _changed(lost, rgb)[0:30, 0:300].any()          # the status line
    assert not _changed(lost, rgb)[100:300, 200:600].any()  # no crossbar when lost


def test_status_text():
    assert status_text(TrackResult(found=False, reason='no contour')) == 'LOST (no contour)'
    result = Tracker(TrackerConfig(centre_model='centroid')).track(render_scene(SyntheticScene()))
    text = status_text(result)
    assert 'angle' in text and 'paper' in text and 'ms' in text
