"""Accuracy on frames rendered by the project's simulator against the projected truth."""
import dataclasses

import numpy as np
import pytest
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import Simulator
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.core.tracker import Tracker, TrackerConfig
from tracker_pkg.image_conversion import image_to_rgb, rgb_to_encoding, SUPPORTED_ENCODINGS


def _errors(frames, config, reset=True):
    tracker = Tracker(config)
    centre, angle, position_mm, roi = [], [], [], 0
    lost = 0
    for f in frames:
        if reset:
            tracker.reset()
        tracker.set_camera_matrix(f.k)
        r = tracker.track(f.rgb)
        if not r.found:
            lost += 1
            continue
        centre.append(float(np.hypot(*(np.array(r.centroid_px) - f.uv_px))))
        angle.append(abs(float(ig.angle_difference_deg(r.angle_deg, f.angle_deg))))
        position_mm.append(float(np.linalg.norm(np.array(r.xyz_m) - f.xyz_m) * 1e3))
        roi += r.used_roi
    return np.array(centre), np.array(angle), np.array(position_mm), lost, roi


def test_default_method_meets_the_accuracy_targets(sim_sweep):
    centre, angle, position_mm, lost, _ = _errors(sim_sweep, TrackerConfig())
    print(f'fast: centre median {np.median(centre):.2f} px p90 {np.percentile(centre, 90):.2f}; '
          f'angle median {np.median(angle):.3f} deg max {angle.max():.2f}; '
          f'position median {np.median(position_mm):.1f} mm')
    # Thresholds: 2x what the method measures on these 48 frames (measured: centre median
    # 0.41 px, p90 1.19 px; angle median 0.135 deg, max 0.37 deg; position median 2.0 mm).
    # A 1 px bias of the centroid fails the centre median.
    assert lost == 0
    assert np.median(centre) <= 0.8
    assert np.percentile(centre, 90) <= 2.4
    assert np.median(angle) <= 0.27
    assert angle.max() < 0.75
    assert np.median(position_mm) < 4.0


def test_paper_method_finds_the_band_and_is_beaten_by_fast(sim_sweep):
    centre, angle, _, lost, _ = _errors(sim_sweep, TrackerConfig(method='paper'))
    fast_centre, fast_angle, _, _, _ = _errors(sim_sweep, TrackerConfig())
    print(f'paper: centre median {np.median(centre):.2f} px; angle median '
          f'{np.median(angle):.2f} deg')
    # Measured: paper centre median 9.99 px (the VM centroid sits off the band's centre),
    # angle median 1.14 deg; thresholds 2x.
    assert lost == 0
    assert np.median(centre) <= 20.0
    assert np.median(angle) <= 2.3
    assert np.median(fast_centre) < np.median(centre)
    assert np.median(fast_angle) < np.median(angle)


def test_cap_model_and_shaft_axis_are_what_make_fast_accurate(sim_sweep):
    plain, _, _, _, _ = _errors(sim_sweep, TrackerConfig(centre_model='centroid'))
    band_only = _errors(sim_sweep, TrackerConfig(axis_source='band'))[1]
    modelled, shaft, _, _, _ = _errors(sim_sweep, TrackerConfig())
    # Measured: centre median 0.41 px with the cap model against 9.67 px without (ratio
    # 0.042); angle median 0.135 deg with the shaft axis against 1.59 deg from the band alone
    # (ratio 0.085); thresholds about 2.4x the ratios.
    assert np.median(modelled) < 0.1 * np.median(plain)
    assert np.median(shaft) < 0.2 * np.median(band_only)


def test_smooth_sequence_tracked_in_the_roi_without_flips(sim_sequence):
    centre, angle, _, lost, roi = _errors(sim_sequence, TrackerConfig(), reset=False)
    # Measured: every frame but the first in the ROI; centre median 0.34 px, max 1.29 px;
    # angle max 0.39 deg; thresholds 2x (the ROI count is exact: the frames are rendered
    # deterministically).
    assert lost == 0
    assert roi == len(sim_sequence) - 1
    assert angle.max() < 0.8
    assert np.median(centre) <= 0.7
    assert centre.max() < 2.6


def test_band_of_the_shaft_colour_is_lost():
    scenario = load_scenario('suture').with_overrides(band_rgb=(0.62, 0.63, 0.65))
    with Simulator(scenario) as sim:
        frames = [sim.step().rgb for _ in range(3)]
    for method in ('fast', 'paper'):
        tracker = Tracker(TrackerConfig(method=method))
        assert not any(tracker.track(f).found for f in frames)


def test_every_supported_encoding_gives_the_same_result_on_sim_frames(sim_sweep):
    for f in sim_sweep[::12]:
        answers = set()
        for encoding in SUPPORTED_ENCODINGS:
            step, data = rgb_to_encoding(f.rgb, encoding)
            rgb = image_to_rgb(f.rgb.shape[0], f.rgb.shape[1], encoding, step, data)
            r = Tracker(TrackerConfig(), f.k).track(rgb)
            answers.add((r.centroid_px, r.angle_deg, r.xyz_m))
        assert len(answers) == 1


# Measured per lighting scale on the 20 rendered frames: centre median (px), angle median
# (deg), frames with an angle error over 1 deg. Washed out (1.5), 7 of the 20 frames are off
# by more than 1 deg (p90 36.9 deg, max 52.5 deg): a known weakness, held where it is.
LIGHTING_MEASURED = {0.4: (0.95, 0.116, 0), 1.5: (0.65, 0.070, 7)}


@pytest.mark.parametrize('scale', [0.4, 1.5])
def test_dim_and_washed_out_lighting(scale):
    """The shaft thresholds follow the lighting (dim: value; bright tissue: Otsu on S)."""
    base = load_scenario('random_smooth')
    light = base.lighting
    light = dataclasses.replace(
        light, headlight_ambient=light.headlight_ambient * scale,
        headlight_diffuse=light.headlight_diffuse * scale,
        overhead_diffuse=light.overhead_diffuse * scale,
        scope_light_diffuse=light.scope_light_diffuse * scale)
    centre, angle = [], []
    with Simulator(base.with_overrides(lighting=light)) as sim:
        tracker = Tracker(TrackerConfig(), sim.K)
        for i in range(200):
            frame = sim.step(render=i % 10 == 9)
            if frame.rgb is None:
                continue
            t = sim.site_in_camera('PSM1_marker')
            r = tracker.track(frame.rgb)
            assert r.found
            uv = ig.project_points(sim.K, t[:3, 3])
            centre.append(float(np.hypot(*(np.array(r.centroid_px) - uv))))
            angle.append(abs(float(ig.angle_difference_deg(
                r.angle_deg, ig.axis_image_angle_deg(sim.K, t[:3, 3], t[:3, 0])))))
    centre_px, angle_deg, off_frames = LIGHTING_MEASURED[scale]
    # Thresholds: 2x the measured medians; at most 2 frames more than measured off by 1 deg.
    assert len(angle) == 20
    assert np.median(centre) <= 2.0 * centre_px
    assert np.median(angle) <= 2.0 * angle_deg
    assert sum(a > 1.0 for a in angle) <= off_frames + 2
