"""The band's visibility truth: segmentation renders on frames with known occlusion."""
from dataclasses import replace

import numpy as np
import pytest
from sim_pkg.scenario import load_scenario, scenario_from_dict
from sim_pkg.simulator import Simulator

SIZE = {'width': 320, 'height': 240, 'fovy_deg': 60.0, 'rate_hz': 30.0}


def _scenario(**sections):
    raw = {'name': 'mask_test', 'duration_s': 1.0, 'seed': 3, 'camera': SIZE,
           'trajectory': {'preset': 'suture'}}
    raw.update(sections)
    return scenario_from_dict(raw, 'mask_test.yaml')


def _first_mask(scenario):
    with Simulator(scenario, marker_mask=True) as sim:
        frame = sim.step()
        marker_xyz_m = sim.site_in_camera('PSM1_marker')[:3, 3]
        return frame.marker_mask, frame.rgb, marker_xyz_m, sim.K


def test_unoccluded_band_is_all_visible_and_under_the_marker():
    mask, rgb, xyz_m, k = _first_mask(_scenario())
    assert mask.shape == rgb.shape[:2] and mask.dtype == np.uint8
    assert set(np.unique(mask)) == {0, 255}
    assert int((mask == 128).sum()) == 0
    visible = mask == 255
    assert visible.sum() > 100
    # the marker (band centre) projects inside the visible pixels
    u, v = (k @ (xyz_m / xyz_m[2]))[:2]
    assert visible[int(round(v)), int(round(u))]
    # the green pixels of the render are the band's: the mask covers them
    green = (rgb[..., 1] > 120) & (rgb[..., 0] < 80) & (rgb[..., 2] < 80)
    assert (green & ~visible).sum() <= 0.05 * green.sum()


def test_occluder_over_half_the_band_hides_half_its_footprint():
    clear, _, xyz_m, _ = _first_mask(_scenario())
    # an opaque box 2 cm in front of the band, its right edge on the line of sight through
    # the band's centre: it hides the left half of the band in the image
    box = {'kind': 'gauze', 'shape': 'box', 'size_m': [0.03, 0.03, 0.001], 'frame': 'marker',
           'xyz_m': [-0.03 - 0.0 * xyz_m[0], 0.0, -0.02], 'rgb': [0.9, 0.9, 0.9]}
    # the box's edge at depth z - 0.02 lies on the ray to the centre when shifted by x z'/z
    box['xyz_m'][0] = -0.03 - xyz_m[0] * 0.02 / xyz_m[2]
    mask, _, _, _ = _first_mask(_scenario(scene={'objects': [box]}))
    footprint = int((mask > 0).sum())
    hidden = int((mask == 128).sum())
    assert footprint == int((clear > 0).sum())  # the footprint does not depend on occluders
    assert 0.4 < hidden / footprint < 0.6  # measured 0.5 (+- a column of pixels)
    cols = np.nonzero(mask == 128)[1]
    assert cols.max() < np.nonzero(mask == 255)[1].min() + 1  # hidden part is on the left


def test_band_out_of_view_gives_an_empty_mask():
    sc = _scenario(ecm={'joint_positions': {'yaw': 0.6, 'pitch': 0.0, 'insertion': 0.05,
                                            'roll': 0.0}})
    mask, _, xyz_m, k = _first_mask(sc)
    u, v = (k @ (xyz_m / xyz_m[2]))[:2]
    assert not (0 <= u < SIZE['width'] and 0 <= v < SIZE['height']) or xyz_m[2] < 0
    assert int(mask.max()) == 0


def test_translucent_smoke_does_not_hide_the_band():
    smoke = {'kind': 'smoke', 'frame': 'marker', 'xyz_m': [0.0, 0.0, -0.03]}
    mask, _, _, _ = _first_mask(_scenario(scene={'objects': [smoke]}))
    assert int((mask == 128).sum()) == 0 and int((mask == 255).sum()) > 100


def test_masks_are_deterministic_with_moving_objects():
    rod = {'kind': 'rod', 'frame': 'scene', 'euler_deg': [0.0, 90.0, 0.0],
           'path': [{'t_s': 0.0, 'xyz_m': [-0.03, 0.01, 0.08]},
                    {'t_s': 0.3, 'xyz_m': [0.03, 0.01, 0.08]}]}
    sc = _scenario(scene={'objects': [rod]})
    runs = []
    for _ in range(2):
        with Simulator(sc, marker_mask=True) as sim:
            runs.append([sim.step().marker_mask for _ in range(9)])
    assert all(np.array_equal(a, b) for a, b in zip(*runs))
    assert any(int((m == 128).sum()) > 0 for m in runs[0])  # the rod crosses the band


def test_mask_is_off_unless_asked():
    with Simulator(replace(load_scenario('suture'), duration_s=0.1)) as sim:
        assert sim.step().marker_mask is None
        with pytest.raises(Exception, match='marker_mask'):
            sim.render_marker_mask()


def _green(rgb):
    return (rgb[..., 1] > 120) & (rgb[..., 0] < 80) & (rgb[..., 2] < 80)


def test_mask_follows_the_lens_distortion_of_the_published_image():
    # the ECM turned so that the band is off-centre, where the lens moves it most
    ecm = {'joint_positions': {'yaw': 0.25, 'pitch': 0.15, 'insertion': 0.05, 'roll': 0.0}}
    plain, _, _, _ = _first_mask(_scenario(ecm=ecm))
    lens = dict(SIZE, distortion=[-0.35, 0.12, 0.0, 0.0, 0.0])
    mask, rgb, _, _ = _first_mask(_scenario(camera=lens, ecm=ecm))
    green = _green(rgb)
    assert not np.array_equal(mask, plain)  # the band moved with the lens
    # the distorted image's green pixels are the distorted mask's, not the ideal one's
    assert (green & (mask == 255)).sum() >= 0.95 * green.sum()  # measured 297 of 297
    assert (green & (plain == 255)).sum() < 0.9 * green.sum()  # measured 246 of 297
    assert set(np.unique(mask)) <= {0, 255}
