"""The stereo endoscope: the scenario key, the eyes' renders and camera info; mono unchanged."""
from dataclasses import replace
from pathlib import Path

from common_pkg.contract import (DEFAULT_STEREO_BASELINE_M, LEFT_OPTICAL_FRAME, MARKER_SITE,
                                 OPTICAL_FRAME, RIGHT_OPTICAL_FRAME)
import cv2
import numpy as np
import pytest
from sim_pkg.camera_info import camera_info, stereo_camera_infos
from sim_pkg.errors import ScenarioError
from sim_pkg.marker_mask import VISIBLE
from sim_pkg.model_files import scenario_path
from sim_pkg.scenario import load_scenario, scenario_from_dict
from sim_pkg.scene_generator import generate_mjcf
from sim_pkg.simulator import camera_matrix, Simulator
from sim_pkg.stereo import projection_matrix, StereoConfig
import yaml


def _suture(**camera: object) -> dict:
    data = yaml.safe_load(scenario_path('suture').read_text())
    data['camera'].update(camera)
    return data


def _stereo(baseline_m: float = DEFAULT_STEREO_BASELINE_M, **camera_effects: object):
    sc = load_scenario('suture_stereo')
    cam = sc.camera
    if camera_effects:
        cam = replace(cam, effects=replace(cam.effects, **camera_effects))
    return replace(sc, camera=replace(cam, stereo=StereoConfig(baseline_m)))


# --- the scenario key ---------------------------------------------------------------------

def test_stereo_is_off_by_default_and_on_by_the_key():
    assert load_scenario('suture').camera.stereo is None
    assert scenario_from_dict(_suture(stereo={})).camera.stereo == StereoConfig(0.0055)
    assert scenario_from_dict(_suture(stereo=None)).camera.stereo == StereoConfig(0.0055)
    sc = scenario_from_dict(_suture(stereo={'baseline_m': 0.004}))
    assert sc.camera.stereo.baseline_m == 0.004
    built_in = load_scenario('suture_stereo')
    assert built_in.camera.stereo == StereoConfig(DEFAULT_STEREO_BASELINE_M)
    # the default suture motion, seen in stereo
    assert replace(built_in, name='suture', description='', source='',
                   camera=replace(built_in.camera, stereo=None)) \
        == replace(load_scenario('suture'), description='', source='')


@pytest.mark.parametrize('stereo, message', [
    ({'baselin_m': 0.005}, 'unknown key camera.stereo.baselin_m'),
    ({'baseline_m': '5 mm'}, 'camera.stereo.baseline_m must be a number'),
    ({'baseline_m': True}, 'camera.stereo.baseline_m must be a number'),
    ({'baseline_m': 0.0}, 'camera.stereo.baseline_m = 0.0 is out of range (0, 0.05]'),
    ({'baseline_m': -0.005}, 'camera.stereo.baseline_m = -0.005 is out of range'),
    ({'baseline_m': 0.06}, 'camera.stereo.baseline_m = 0.06 is out of range'),
    (True, 'camera.stereo must be a mapping'),
    ([0.0055], 'camera.stereo must be a mapping'),
])
def test_bad_stereo_keys_are_refused_with_key_and_file(tmp_path: Path, stereo, message):
    path = tmp_path / 'bad_stereo.yaml'
    path.write_text(yaml.safe_dump(_suture(stereo=stereo)))
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    assert message in str(info.value) and str(path) in str(info.value)


# --- camera info ----------------------------------------------------------------------------

def test_the_pair_is_rectified_with_the_right_tx_of_ros_stereo():
    k = camera_matrix(640, 480, 60.0)
    infos = stereo_camera_infos(k, 640, 480, [0.0] * 5, 0.0055)
    left, right = infos['left'], infos['right']
    assert (left.header.frame_id, right.header.frame_id) == (LEFT_OPTICAL_FRAME,
                                                             RIGHT_OPTICAL_FRAME)
    for info in (left, right):
        assert list(info.k) == list(k.reshape(-1))
        assert list(info.r) == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        assert list(info.d) == [0.0] * 5 and info.distortion_model == 'plumb_bob'
        assert (info.width, info.height) == (640, 480)
        p = np.reshape(info.p, (3, 4))
        assert np.array_equal(p[:, :3], k) and p[1, 3] == p[2, 3] == 0.0
    assert left.p[3] == 0.0
    assert right.p[3] == -k[0, 0] * 0.0055
    # a point z ahead of the left eye lands fx b / z further left in the right image
    xyz_left = np.array([0.01, -0.02, 0.1, 1.0])
    u_left = projection_matrix(k, 'left', 0.0055) @ xyz_left
    u_right = projection_matrix(k, 'right', 0.0055) @ xyz_left
    disparity_px = u_left[0] / u_left[2] - u_right[0] / u_right[2]
    assert disparity_px == pytest.approx(k[0, 0] * 0.0055 / 0.1, abs=1e-12)


def test_the_mono_camera_info_is_k_with_a_zero_column():
    k = camera_matrix(320, 240, 60.0)
    info = camera_info(k, 320, 240, [0.1, 0.0, 0.0, 0.0, 0.0])
    assert info.header.frame_id == OPTICAL_FRAME
    assert list(info.p) == [k[0, 0], 0.0, k[0, 2], 0.0, 0.0, k[1, 1], k[1, 2], 0.0,
                            0.0, 0.0, 1.0, 0.0]
    assert list(info.d) == [0.1, 0.0, 0.0, 0.0, 0.0]


# --- renders ----------------------------------------------------------------------------------

def _frames(scenario, n: int, model_path: Path | None = None, **kwargs):
    with Simulator(scenario, model_path=model_path, **kwargs) as sim:
        return [sim.step() for _ in range(n)]


def test_a_mono_scenario_renders_as_the_model_without_the_stereo_eyes(tmp_path: Path):
    without = tmp_path / 'mono_only.xml'
    without.write_text(generate_mjcf(stereo_eyes=False))
    for name in ('suture', 'robust_noise'):
        sc = load_scenario(name)
        now = _frames(sc, 3, marker_mask=True)
        before = _frames(sc, 3, model_path=without, marker_mask=True)
        for a, b in zip(now, before):
            assert a.rgb.tobytes() == b.rgb.tobytes(), name
            assert a.marker_mask.tobytes() == b.marker_mask.tobytes(), name
            assert a.joint_positions == b.joint_positions and a.rgb_right is None


def _band_centre_px(rgb: np.ndarray) -> tuple[float, float]:
    green = (rgb[..., 1] > 120) & (rgb[..., 0] < 90) & (rgb[..., 2] < 110)
    ys, xs = np.nonzero(green)
    assert len(xs) > 300
    return float(xs.mean()), float(ys.mean())


@pytest.mark.parametrize('baseline_m', [DEFAULT_STEREO_BASELINE_M, 0.012])
def test_the_eyes_see_the_band_apart_by_the_disparity_of_its_depth(baseline_m: float):
    with Simulator(_stereo(baseline_m), marker_mask=True) as sim:
        for _ in range(20):
            frame = sim.step()
        marker_left = sim.site_in_camera(MARKER_SITE, LEFT_OPTICAL_FRAME)[:3, 3]
        marker_right = sim.site_in_camera(MARKER_SITE, RIGHT_OPTICAL_FRAME)[:3, 3]
        eyes = sim.site_in_camera(RIGHT_OPTICAL_FRAME, LEFT_OPTICAL_FRAME)
        mono = sim.site_in_camera(OPTICAL_FRAME, LEFT_OPTICAL_FRAME)
        fx = sim.K[0, 0]
    # parallel eyes, the right one baseline along the left's x; the mono camera between them
    assert np.allclose(eyes[:3, :3], np.eye(3), atol=1e-12)
    assert np.allclose(eyes[:3, 3], [baseline_m, 0.0, 0.0], atol=1e-12)
    assert np.allclose(mono[:3, 3], [baseline_m / 2.0, 0.0, 0.0], atol=1e-12)
    assert marker_left[2] == pytest.approx(marker_right[2], abs=1e-12)
    (u_left, v_left), (u_right, v_right) = (_band_centre_px(frame.rgb),
                                            _band_centre_px(frame.rgb_right))
    expected_px = fx * baseline_m / marker_left[2]
    # the band's pixel centroids: 0.09 px (5.5 mm) and 0.16 px (12 mm) off the disparity of
    # the marker's depth (the centroid is not the projected centre), rows 0.04 px apart
    assert u_left - u_right == pytest.approx(expected_px, abs=0.3)
    assert v_left == pytest.approx(v_right, abs=0.3)
    # the mask is the left eye's: its visible band lies under the left image's green band
    ys, xs = np.nonzero(frame.marker_mask == VISIBLE)
    assert abs(xs.mean() - u_left) < 1.5 and abs(ys.mean() - v_left) < 1.5
    assert abs(xs.mean() - u_right) > expected_px - 1.5


def test_both_eyes_get_the_camera_effects_with_independent_noise():
    noisy = {'exposure': 0.125, 'gain': 8.0, 'full_well_e': 4000.0, 'read_noise_e': 6.0}
    plain = _frames(_stereo(), 2, camera_effects=False)[-1]
    a, b = (_frames(_stereo(**noisy), 2)[-1] for _ in range(2))
    # seeded: the same scenario gives the same pair, byte for byte
    assert a.rgb.tobytes() == b.rgb.tobytes() and a.rgb_right.tobytes() == b.rgb_right.tobytes()
    noise_left = a.rgb.astype(np.float64) - plain.rgb
    noise_right = a.rgb_right.astype(np.float64) - plain.rgb_right
    assert noise_left.std() > 3.0 and noise_right.std() > 3.0
    # on the tissue (rows 0..60, where neither eye sees the instrument), the two eyes' noise
    # is uncorrelated: |r| measured 0.003; the same noise in both would give 1
    left, right = noise_left[:60].ravel(), noise_right[:60].ravel()
    left, right = left - left.mean(), right - right.mean()
    r = float(left @ right / np.sqrt((left @ left) * (right @ right)))
    assert abs(r) < 0.05


def test_a_dropped_frame_drops_both_eyes_and_distortion_applies_to_both():
    distortion = (-0.35, 0.12, 0.001, -0.001, 0.0)
    sc = _stereo(drop_probability=0.5, distortion=distortion)
    with Simulator(sc, marker_mask=True) as sim, Simulator(sc, camera_effects=False) as plain:
        frames = [(sim.step(), plain.step()) for _ in range(8)]
        k = sim.K
    dropped = [f for f, _ in frames if f.dropped]
    assert dropped and len(dropped) < len(frames)
    assert all(f.rgb is None and f.rgb_right is None and f.marker_mask is None for f in dropped)
    for published, ideal in ((f, p) for f, p in frames if not f.dropped):
        for eye_published, eye_ideal in ((published.rgb, ideal.rgb),
                                         (published.rgb_right, ideal.rgb_right)):
            # each eye is distorted by the lens, and undistorts back to its pinhole render
            # (mean 0.33-0.34 grey levels off in the interior, against 5.9-6.0 distorted)
            back = cv2.undistort(eye_published, k, np.array(distortion))
            assert np.abs(eye_published.astype(int) - eye_ideal)[40:440, 40:600].mean() > 2.0
            assert np.abs(back.astype(int) - eye_ideal)[40:440, 40:600].mean() < 0.6
