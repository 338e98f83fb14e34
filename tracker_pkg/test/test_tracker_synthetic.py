"""The Tracker on synthetic frames it is told the truth of: both methods, lost, blobs, colours."""
import numpy as np
import pytest
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.core.segmentation import HsvRange
from tracker_pkg.core.synthetic_scene import render_scene, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig
from tracker_pkg.errors import TrackerConfigError
from tracker_pkg.image_conversion import image_to_rgb, rgb_to_encoding, SUPPORTED_ENCODINGS

K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
# Synthetic frames are flat drawings: no cylinder caps for the cap model to correct.
FLAT = TrackerConfig(centre_model='centroid')


@pytest.mark.parametrize('method', ['fast', 'paper'])
def test_sweep_of_positions_and_angles(method):
    tracker = Tracker(FLAT.with_changes(method=method), K)
    rng = np.random.default_rng(7)
    for i, angle in enumerate(np.linspace(-175.0, 175.0, 24)):
        centre = (float(rng.uniform(150, 490)), float(rng.uniform(120, 360)))
        scene = SyntheticScene(center_px=centre, angle_deg=float(angle), noise_std=2.0, seed=i)
        tracker.reset()
        r = tracker.track(render_scene(scene))
        assert r.found, (centre, angle)
        assert np.hypot(*(np.array(r.centroid_px) - centre)) < 1.5
        assert abs(float(ig.angle_difference_deg(r.angle_deg, angle))) < 2.0
        assert r.paper_angle_deg == pytest.approx(abs(r.angle_deg))
        assert r.band_area_px > 90 and r.marker_area_px > 100
        assert r.corners_px.shape == (4, 2) and r.timings.total_ms > 0.0
        # The first two corners are the tip end of the V-RBR.
        tip_end = r.corners_px[:2].mean(0) - np.array(r.centroid_px)
        assert tip_end @ np.array(r.direction) > 0


def test_pinhole_position_at_the_working_depth():
    tracker = Tracker(FLAT.with_changes(depth_source='fixed', depth_m=0.2), K)
    r = tracker.track(render_scene(SyntheticScene(center_px=(369.5, 189.5))))
    assert r.xyz_m == pytest.approx((0.02, -0.02, 0.2), abs=4e-4)
    assert Tracker(FLAT).track(render_scene(SyntheticScene())).xyz_m is None


def test_paper_projection_uses_the_screen_plane():
    tracker = Tracker(FLAT.with_changes(projection='paper', depth_source='fixed', depth_m=0.1))
    r = tracker.track(render_scene(SyntheticScene(center_px=(300.0, 200.0))))
    assert r.xyz_m[:2] == pytest.approx((3.0 * 0.0245 / 100 * 100, 2.0 * 0.0245), abs=3e-4)


@pytest.mark.parametrize('method', ['fast', 'paper'])
def test_frame_without_the_target_is_lost(method):
    tracker = Tracker(FLAT.with_changes(method=method), K)
    grey_band = SyntheticScene(band_rgb=(150, 150, 155))
    r = tracker.track(render_scene(grey_band))
    assert not r.found and r.reason and r.centroid_px is None and r.xyz_m is None
    # A speck of the colour below the area threshold is not a target either.
    img = render_scene(grey_band)
    img[100:106, 100:106] = (40, 190, 70)
    assert not tracker.track(img).found


@pytest.mark.parametrize('method', ['fast', 'paper'])
def test_two_blobs_the_larger_is_tracked(method):
    img = render_scene(SyntheticScene(center_px=(400.0, 300.0), angle_deg=20.0))
    img[60:80, 60:80] = (40, 190, 70)     # a smaller patch of the band colour
    r = Tracker(FLAT.with_changes(method=method), K).track(img)
    assert r.found and r.candidates == 2
    assert r.centroid_px == pytest.approx((400.0, 300.0), abs=1.5)


def test_red_band_with_a_wrapping_hue_range():
    scene = SyntheticScene(band_rgb=(200, 30, 40), background_rgb=(60, 120, 200),
                           center_px=(250.0, 260.0))
    img = render_scene(scene)
    assert not Tracker(FLAT, K).track(img).found
    red = FLAT.with_changes(band_hsv=HsvRange(170, 10, 120, 255, 60, 255))
    r = Tracker(red, K).track(img)
    assert r.found and r.centroid_px == pytest.approx((250.0, 260.0), abs=1.0)


@pytest.mark.parametrize('method', ['fast', 'paper'])
def test_every_supported_encoding_gives_the_same_result(method):
    rgb = render_scene(SyntheticScene(center_px=(333.3, 222.2), angle_deg=-61.0, noise_std=3))
    results = []
    for encoding in SUPPORTED_ENCODINGS:
        step, data = rgb_to_encoding(rgb, encoding)
        frame = image_to_rgb(rgb.shape[0], rgb.shape[1], encoding, step, data)
        r = Tracker(FLAT.with_changes(method=method), K).track(frame)
        results.append((r.centroid_px, r.angle_deg, r.xyz_m, r.band_area_px))
    assert all(x == results[0] for x in results)


def test_paper_and_signed_angles_agree_where_they_should():
    tracker = Tracker(FLAT, K)
    for angle in (0.0, 30.0, 89.0, 150.0, 179.0):
        for sign in (1.0, -1.0):
            tracker.reset()
            r = tracker.track(render_scene(SyntheticScene(angle_deg=sign * angle)))
            # paper = |signed| always; they are equal for shafts pointing left (angle >= 0).
            assert r.paper_angle_deg == pytest.approx(abs(r.angle_deg))
            assert r.paper_angle_deg == pytest.approx(angle, abs=1.5)
            if sign > 0:
                assert r.paper_angle_deg == pytest.approx(r.angle_deg)


def test_smooth_rotation_has_no_flips_and_uses_the_roi():
    tracker = Tracker(FLAT, K)
    used_roi = 0
    for i, angle in enumerate(np.linspace(-170.0, 530.0, 120)):
        centre = (320.0 + 60.0 * np.cos(i / 20.0), 240.0 + 40.0 * np.sin(i / 15.0))
        r = tracker.track(render_scene(SyntheticScene(center_px=centre, angle_deg=angle)))
        assert r.found
        assert abs(float(ig.angle_difference_deg(r.angle_deg, angle))) < 2.0
        used_roi += r.used_roi
    assert used_roi >= 110


def test_invalid_configs_are_rejected_with_the_field_name():
    for changes, name in (({'method': 'x'}, 'method'), ({'min_area_px': -1.0}, 'min_area_px'),
                          ({'band_hsv': HsvRange(0, 200)}, 'band_h_max'),
                          ({'vm_colour_rgb': (255, 0, 0)}, 'vm_colour_rgb'),
                          ({'vm_length_px': 5.0, 'vm_width_px': 5.0}, 'vm_length_px')):
        with pytest.raises(TrackerConfigError, match=name):
            TrackerConfig().with_changes(**changes)
    with pytest.raises(ValueError):
        Tracker().track(np.zeros((10, 10), np.uint8))
