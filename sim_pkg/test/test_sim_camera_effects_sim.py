"""Camera effects in the simulator, the scenario keys and sim_node's camera_info and drops."""
from dataclasses import replace
import math

from common_pkg.yaml_io import load_yaml
import cv2
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sim_pkg.camera_effects import CameraEffects, decode_rgb8
from sim_pkg.errors import ParameterError, ScenarioError
from sim_pkg.model_files import scenario_path
from sim_pkg.scenario import load_scenario, scenario_from_dict
from sim_pkg.sim_node import SimNode
from sim_pkg.simulator import Simulator

ROBUST_CAMERA = ('robust_noise', 'robust_exposure', 'robust_motion_blur', 'robust_defocus',
                 'robust_jpeg', 'robust_distortion', 'robust_dropped_frames')


def _small(name: str, width: int = 160, height: int = 120, **effects):
    sc = load_scenario(name)
    eff = replace(sc.camera.effects, **effects)
    return sc.with_overrides(camera=replace(sc.camera, width=width, height=height,
                                            effects=eff))


def test_default_scenario_first_frame_is_the_plain_render():
    sc = load_scenario('suture')
    with Simulator(sc) as sim:
        assert sim._camera is None  # no camera key: the post-processing is never entered
        frame = sim.step()
    with Simulator(sc, camera_effects=False) as plain:
        bypassed = plain.step()
    assert frame.rgb.tobytes() == bypassed.rgb.tobytes()
    assert frame.dropped is False


@pytest.mark.parametrize('name', ['suture', 'circle', 'figure8', 'random_smooth'])
def test_existing_scenarios_have_every_camera_effect_off(name):
    effects = load_scenario(name).camera.effects
    assert effects == CameraEffects()
    assert not effects.image_effects_on


@pytest.mark.parametrize('name', ROBUST_CAMERA)
def test_robust_camera_scenarios_are_the_default_motion_with_one_effect(name):
    sc = load_scenario(name)
    base = load_scenario('suture')
    assert sc.duration_s == 12.0
    assert sc.trajectory == base.trajectory and sc.ecm == base.ecm
    assert sc.camera.effects != CameraEffects()
    assert (sc.camera.width, sc.camera.height) == (640, 480)


def test_effects_on_change_the_image_and_the_bypass_gives_the_render():
    sc = _small('robust_exposure')
    with Simulator(sc) as sim, Simulator(sc, camera_effects=False) as plain:
        a, b = sim.step(), plain.step()
    assert a.rgb.shape == b.rgb.shape == (120, 160, 3)
    assert not np.array_equal(a.rgb, b.rgb)
    assert a.joint_positions == b.joint_positions


def test_the_linear_light_path_alone_gives_the_render_byte_for_byte():
    # an exposure shorter than one sub-frame: decoded, averaged over 1, encoded again
    sc = _small('suture', exposure_time_s=0.0005)
    with Simulator(sc) as sim, Simulator(sc, camera_effects=False) as plain:
        assert sim._camera is not None and not sim._blur_steps
        for _ in range(3):
            assert sim.step().rgb.tobytes() == plain.step().rgb.tobytes()


def test_same_seed_same_bytes_with_noise_and_blur():
    sc = _small('robust_noise', exposure_time_s=0.01)
    runs = []
    for _ in range(2):
        with Simulator(sc) as sim:
            runs.append([sim.step().rgb.tobytes() for _ in range(3)])
    assert runs[0] == runs[1]
    assert runs[0][1] != runs[0][2]  # new noise every frame


def _streak_scenario(with_object: bool, exposure_time_s: float):
    raw = load_yaml(scenario_path('suture'))
    raw['camera'].update(width=320, height=240, exposure_time_s=exposure_time_s)
    if with_object:  # a small blue disc sweeping across the top of the view, in 1 s
        raw['scene'] = {'objects': [{
            'kind': 'patch', 'rgb': [0.1, 0.2, 1.0], 'size_m': [0.003, 0.003, 0.0004],
            'frame': 'scene', 'path': [{'t_s': 0.0, 'xyz_m': [-0.04, -0.02, 0.11]},
                                       {'t_s': 1.0, 'xyz_m': [0.04, -0.02, 0.11]}]}]}
    return scenario_from_dict(raw, 'streak.yaml')


def _moments_x(weight: np.ndarray) -> tuple[float, float]:
    xx = np.arange(weight.shape[1])[None, :]
    mass = weight.sum()
    mean = (weight * xx).sum() / mass
    return mean, (weight * (xx - mean) ** 2).sum() / mass


@pytest.mark.slow
def test_a_moving_object_streaks_by_its_motion_during_the_exposure():
    # a full-period exposure: the streak's length is the motion from one frame to the next
    runs = {}
    for key, args in (('blur', (True, 1.0 / 30.0)), ('sharp', (True, 0.0)),
                      ('tissue', (False, 0.0))):
        with Simulator(_streak_scenario(*args)) as sim:
            runs[key] = [decode_rgb8(sim.step().rgb) for _ in range(13)]
    for i in range(5, 13):  # frames 6-13: the disc in full view, away from the instrument
        tissue = runs['tissue'][i]
        # the disc's weight per pixel: what it changes in linear light (blur is linear)
        now, before, blurred = (np.abs(runs[k][j] - tissue).sum(axis=2) for k, j in
                                (('sharp', i), ('sharp', i - 1), ('blur', i)))
        x_now, var_sharp = _moments_x(now)
        x_before, _ = _moments_x(before)
        x_blur, var_blur = _moments_x(blurred)
        motion_px = x_now - x_before
        # a box of length L widens the variance by L^2 / 12
        streak_px = math.sqrt(12.0 * (var_blur - var_sharp))
        assert motion_px > 3.0
        assert abs(streak_px - motion_px) < 0.6, (i, streak_px, motion_px)  # measured <= 0.26
        assert abs(x_blur - (x_now + x_before) / 2.0) < 0.4  # centred on the exposure


@pytest.mark.slow
def test_motion_blur_keeps_joint_states_and_stamps_and_blurs():
    sc = _small('suture', exposure_time_s=1.0 / 30.0)
    with Simulator(sc) as blurred, Simulator(_small('suture')) as sharp:
        assert len(blurred._blur_steps) == 16  # 17 sub-frames, 2 ms apart, end at the frame
        differ = []
        for _ in range(50):
            a, b = blurred.step(), sharp.step()
            assert (a.t_ns, a.joint_positions, a.joint_velocities) == \
                (b.t_ns, b.joint_positions, b.joint_velocities)
            differ.append(not np.array_equal(a.rgb, b.rgb))
    # still at the start (frames 1-10: identical), moving from about 1.3 s on (blurred)
    assert not any(differ[:10]) and all(differ[40:])


def test_dropped_frames_publish_no_image_and_keep_joint_states():
    sc = _small('robust_dropped_frames', drop_probability=0.3)
    with Simulator(sc) as sim, Simulator(_small('suture'), render=False) as ref:
        frames = [sim.step() for _ in range(60)]
        refs = [ref.step() for _ in range(60)]
    dropped = [f for f in frames if f.dropped]
    assert 5 <= len(dropped) <= 35 and sim.frames_dropped == len(dropped)
    assert all(f.rgb is None for f in dropped)
    assert all(f.rgb is not None for f in frames if not f.dropped)
    assert [f.joint_positions for f in frames] == [r.joint_positions for r in refs]


def _green(rgb: np.ndarray) -> np.ndarray:
    c = rgb.astype(int)
    return (c[..., 1] > c[..., 0] + 40) & (c[..., 1] > c[..., 2] + 40)


def _centroid(mask: np.ndarray) -> np.ndarray:
    yy, xx = np.nonzero(mask)
    return np.array([xx.mean(), yy.mean()])


@pytest.mark.slow
def test_opencv_undistorts_the_published_image_back_to_the_pinhole_render():
    sc = load_scenario('robust_distortion')
    d = np.array(sc.camera.effects.distortion)
    shifts_px = []
    with Simulator(sc) as sim, Simulator(sc, camera_effects=False) as plain:
        for i in range(1, 181):
            published, ideal = sim.step(), plain.step()
            if i % 20:
                continue
            undistorted = cv2.undistort(published.rgb, sim.K, d)
            mu, mp = _green(undistorted), _green(ideal.rgb)
            assert (mu & mp).sum() / (mu | mp).sum() > 0.92  # measured IoU >= 0.928
            assert np.linalg.norm(_centroid(mu) - _centroid(mp)) < 0.5  # measured <= 0.42 px
            interior = np.abs(undistorted.astype(int) - ideal.rgb)[40:440, 40:600]
            assert interior.mean() < 0.6  # measured <= 0.45 grey levels
            shifts_px.append(np.linalg.norm(_centroid(_green(published.rgb)) - _centroid(mp)))
    assert max(shifts_px) > 5.0  # the lens moves the band (measured up to 19 px)


def _parse(camera: dict):
    return scenario_from_dict({'camera': camera}, 'test.yaml')


def test_camera_keys_parse():
    effects = _parse({'exposure_time_s': 0.01, 'exposure': 1.5, 'gain': 2.0,
                      'full_well_e': 5000, 'read_noise_e': 3, 'gamma': 2.2,
                      'white_balance': [1.1, 1.0, 0.9], 'vignetting': 0.5,
                      'distortion': [-0.2, 0.05, 0.0, 0.0, 0.0], 'defocus_radius_px': 1.5,
                      'jpeg_quality': 60, 'drop_probability': 0.05}).camera.effects
    assert effects == CameraEffects(0.01, 1.5, 2.0, 5000.0, 3.0, 2.2, (1.1, 1.0, 0.9), 0.5,
                                    (-0.2, 0.05, 0.0, 0.0, 0.0), 1.5, 60, 0.05)
    assert _parse({'gamma': 'srgb'}).camera.effects.gamma is None


@pytest.mark.parametrize('camera, message', [
    ({'exposure_tme_s': 0.01}, 'unknown key camera.exposure_tme_s'),
    ({'exposure_time_s': 0.05}, 'camera.exposure_time_s = 0.05 is out of range'),
    ({'read_noise_e': 3.0}, 'camera.read_noise_e needs camera.full_well_e'),
    ({'full_well_e': 0.5}, 'at least 1 electron'),
    ({'gamma': 'linear'}, 'camera.gamma'),
    ({'white_balance': [1.0, 1.0]}, 'camera.white_balance must be a list of 3'),
    ({'distortion': [0.1, 0.0, 0.0, 0.0]}, 'camera.distortion must be a list of 5'),
    ({'jpeg_quality': 101}, 'camera.jpeg_quality = 101 is out of range'),
    ({'jpeg_quality': 50.0}, 'camera.jpeg_quality must be an integer'),
    ({'drop_probability': 1.5}, 'camera.drop_probability = 1.5 is out of range'),
    ({'vignetting': True}, 'camera.vignetting must be a number'),
])
def test_bad_camera_keys_are_refused_with_key_and_file(camera, message):
    with pytest.raises(ScenarioError, match='test.yaml') as err:
        _parse(camera)
    assert message in str(err.value)


def test_a_lens_that_cannot_be_inverted_is_refused_at_start():
    sc = _parse({'distortion': [3.0, -4.0, 0.0, 0.0, 0.0]})
    with pytest.raises(ParameterError, match='test.yaml: camera.distortion'):
        Simulator(sc, render=False)


@pytest.mark.ros
def test_node_publishes_d_and_counts_dropped_frames():
    assert scenario_path('robust_distortion').is_file()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    published: dict[str, list] = {'image': [], 'info': [], 'psm': [], 'diag': []}
    try:
        node = SimNode(context=ctx, parameter_overrides=[
            Parameter('scenario', value='robust_distortion'), Parameter('width', value=160),
            Parameter('height', value=120)])
        try:
            assert node.cameras[0].info.distortion_model == 'plumb_bob'
            assert list(node.cameras[0].info.d) == [-0.35, 0.12, 0.001, -0.001, 0.0]
        finally:
            node.destroy_node()
        node = SimNode(context=ctx, parameter_overrides=[
            Parameter('scenario', value='robust_dropped_frames'), Parameter('width', value=160),
            Parameter('height', value=120)])
        try:
            assert list(node.cameras[0].info.d) == [0.0] * 5
            for key, pub in (('image', node.pub_image), ('info', node.pub_info),
                             ('psm', node.pub_psm), ('diag', node.pub_diag)):
                pub.publish = published[key].append
            frames = [node.sim.step() for _ in range(60)]
            for frame in frames:  # what _on_frame does, without its pacing
                node._publish(frame)
                node.stats.record(frame.t_ns * 1e-9, frame.render_s, 0.0)
            node._on_diagnostics()
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    n_dropped = sum(f.dropped for f in frames)
    assert n_dropped >= 1  # seed 1 drops frames 2, 22, 49 and 56 of 60 (measured)
    assert len(published['psm']) == 60
    assert len(published['image']) == len(published['info']) == 60 - n_dropped
    values = {kv.key: kv.value for kv in published['diag'][-1].status[0].values}
    assert values['frames_dropped'] == str(n_dropped)
    assert values['images_published'] == str(len(published['image']))
