"""Scene conditions: strict keys, off by default (same images), lights, materials, motion."""
from dataclasses import replace

import numpy as np
import pytest
from sim_pkg.errors import ScenarioError
from sim_pkg.scenario import load_scenario, scenario_from_dict
from sim_pkg.scene_generator import generate_mjcf
from sim_pkg.simulator import Simulator
from sim_pkg.trajectories import make_trajectory, params_from_dict, PRESET_PARAMS

SIZE = {'width': 160, 'height': 120, 'fovy_deg': 60.0, 'rate_hz': 30.0}


def _scenario(**sections):
    raw = {'name': 'conditions', 'duration_s': 1.0, 'seed': 5, 'camera': SIZE}
    raw.update(sections)
    return scenario_from_dict(raw, 'conditions.yaml')


def _frames(scenario, n=3, **kwargs):
    with Simulator(scenario, **kwargs) as sim:
        return [sim.step() for _ in range(n)]


@pytest.mark.parametrize('name', ['suture', 'circle', 'figure8', 'random_smooth'])
def test_scenarios_without_the_keys_render_as_the_model_without_the_new_elements(
        tmp_path, name):
    legacy = tmp_path / 'legacy.xml'
    legacy.write_text(generate_mjcf(scene_objects=False))
    sc = replace(load_scenario(name), duration_s=0.2)
    new = _frames(sc, 4)
    old = _frames(sc, 4, model_path=legacy)
    assert all(np.array_equal(a.rgb, b.rgb) for a, b in zip(new, old))


@pytest.mark.parametrize('section, words', [
    ({'lighting': {'scope_light': {'intensty': 2.0}}}, ['lighting.scope_light.intensty']),
    ({'lighting': {'scope_light': {'pos_m': [0, 0, 0]}}}, ['lighting.scope_light.pos_m']),
    ({'lighting': {'side_light': {'intensity': 'high'}}}, ['side_light.intensity', 'number']),
    ({'lighting': {'overhead_light': {'intensity': 25.0}}}, ['overhead_light.intensity']),
    ({'lighting': {'overhead_light': {'enabled': False}}}, ['enabled']),
    ({'lighting': {'side_light': {'attenuation': [0, 0, 0]}}}, ['attenuation']),
    ({'materials': {'tissue': {'texture': 'marble'}}}, ['materials.tissue.texture']),
    ({'materials': {'shaft': {'texture': 'noise'}}}, ['materials.shaft.texture']),
    ({'materials': {'jaws': {'specular': 1.5}}}, ['materials.jaws.specular']),
    ({'materials': {'skin': {}}}, ['materials.skin']),
    ({'scene': {'objects': [{'kind': 'rock', 'xyz_m': [0, 0, 0.1]}]}}, ['kind', 'rock']),
    ({'scene': {'objects': [{'kind': 'rod'}]}}, ['objects[0]', 'xyz_m']),
    ({'scene': {'objects': [{'kind': 'rod', 'xyz_m': [0, 0, 0.1], 'colour': [1, 0, 0]}]}},
     ['objects[0].colour']),
    ({'scene': {'objects': [{'kind': 'rod', 'shape': 'box', 'xyz_m': [0, 0, 0.1]}]}},
     ['size_m']),
    ({'scene': {'objects': [{'kind': 'rod', 'path': [
        {'t_s': 1.0, 'xyz_m': [0, 0, 0]}, {'t_s': 0.5, 'xyz_m': [0, 0, 0]}]}]}},
     ['increase']),
    ({'scene': {'objects': [{'kind': 'clip', 'xyz_m': [0, 0, 0.1],
                             'visible': [[1.0, 0.5]]}]}}, ['visible']),
    ({'scene': {'objects': [{'kind': 'patch', 'xyz_m': [0, 0, 0.1]}] * 5}}, ['holds 4']),
    ({'scene': {'fog': {'start_m': 0.2, 'end_m': 0.1}}}, ['fog.end_m']),
    ({'scene': {'fog': {'density': 0.5}}}, ['scene.fog.density']),
    ({'scene': {'objects': {'kind': 'rod'}}}, ['scene.objects', 'list']),
    ({'scene': {'objects': [{'kind': 'rod', 'xyz_m': [0, 0, 0.1], 'loop_s': -1.0}]}},
     ['loop_s']),
    ({'scene': {'objects': [{'kind': 'rod', 'xyz_m': [0, 0, 0.1], 'frame': 'tool'}]}},
     ['frame', 'tool']),
    ({'scene': {'objects': [{'kind': 'rod', 'xyz_m': [0, 0, 0.1], 'alpha': True}]}},
     ['alpha']),
    ({'materials': {'tissue': {'texture_scale_m': 0.5}}}, ['texture_scale_m']),
    ({'lighting': {'scope_light': {'castshadow': 'yes'}}}, ['castshadow']),
    ({'lighting': {'side_light': {'pos_m': [0, 0, 0], 'aim_m': [0, 0, 0]}}}, ['aim_m']),
    ({'ecm': {'motion': {'speed': 0.0}}}, ['ecm.motion.speed']),
    ({'ecm': {'motion': {'period_s': {'yaw': 0.0}}}}, ['ecm.motion.period_s.yaw']),
    ({'ecm': {'motion': {'amplitude': {'yaw': 'big'}}}}, ['ecm.motion.amplitude.yaw']),
    ({'ecm': {'motion': {'amplitude': {'tilt': 0.1}}}}, ['ecm.motion.amplitude.tilt']),
    ({'ecm': {'motion': {'amplitude': {'roll': 3.0}}}}, ['beyond its range']),
    ({'trajectory': {'preset': 'circle', 'params': {'speed': 0.0}}}, ['speed']),
])
def test_new_keys_are_strict(section, words):
    with pytest.raises(ScenarioError) as info:
        _scenario(**section)
    message = str(info.value)
    assert 'conditions.yaml' in message
    for w in words:
        assert w in message


@pytest.mark.parametrize('preset', sorted(PRESET_PARAMS))
def test_speed_is_a_time_scale_for_every_preset(preset):
    slow = make_trajectory(preset, params_from_dict(preset, {}), 7)
    fast = make_trajectory(preset, params_from_dict(preset, {'speed': 2.0}), 7)
    t = np.linspace(0.0, 9.0, 50)
    assert np.allclose(fast(t), slow(2.0 * t), atol=1e-12)


def test_ecm_motion_moves_the_camera_from_rest():
    sc = _scenario(ecm={'joint_positions': {'yaw': 0.0, 'pitch': 0.0, 'insertion': 0.05,
                                            'roll': 0.0},
                        'motion': {'amplitude': {'yaw': 0.1, 'roll': 0.3},
                                   'period_s': {'yaw': 2.0, 'roll': 3.0}, 'ramp_s': 0.3}})
    frames = _frames(sc, 30)
    yaw = np.array([f.joint_positions['ECM_yaw'] for f in frames])
    roll = np.array([f.joint_positions['ECM_roll'] for f in frames])
    assert abs(yaw[0]) < 1e-3  # starts at rest on joint_positions
    assert yaw.max() > 0.05 and roll.max() > 0.15  # the servo follows the commanded sine
    assert not np.array_equal(frames[0].rgb, frames[-1].rgb)


def _mean(rgb, mask=None):
    return float(rgb.mean() if mask is None else rgb[mask].mean())


def test_scope_light_intensity_colour_and_falloff():
    base = _frames(_scenario(), 1)[0].rgb
    bright = _frames(_scenario(lighting={'scope_light': {'intensity': 3.0}}), 1)[0].rgb
    red = _frames(_scenario(lighting={'scope_light': {'rgb': [1.0, 0.2, 0.2],
                                                      'intensity': 2.0}}), 1)[0].rgb
    falloff = _frames(_scenario(lighting={'scope_light': {
        'attenuation': [1.0, 0.0, 200.0]}}), 1)[0].rgb
    assert _mean(bright) > _mean(base) + 20 and (bright == 255).sum() > (base == 255).sum()
    assert _mean(red[..., 0]) - _mean(red[..., 2]) > _mean(base[..., 0]) - _mean(base[..., 2])
    assert _mean(falloff) < _mean(base) - 5


def test_side_light_shadow_of_an_object_falls_on_the_band():
    # a plate between the side light (right of the lens) and the band, off the camera's ray
    plate = {'kind': 'gauze', 'shape': 'box', 'size_m': [0.0005, 0.012, 0.012],
             'frame': 'marker', 'xyz_m': [0.03, -0.003, -0.017]}
    green = {}
    for shadows in (False, True):
        light = {'side_light': {'enabled': True, 'intensity': 1.5, 'castshadow': shadows,
                                'pos_m': [0.1, 0.0, 0.05], 'aim_m': [0.0, 0.01, 0.11],
                                'cutoff_deg': 30.0}}
        lit = _frames(_scenario(lighting=light), 1, marker_mask=True)[0]
        shaded = _frames(_scenario(lighting=light, scene={'objects': [plate]}), 1,
                         marker_mask=True)[0]
        band = (lit.marker_mask == 255) & (shaded.marker_mask == 255)
        assert band.sum() > 20  # the plate does not hide the band from the camera
        green[shadows] = (_mean(lit.rgb[..., 1], band), _mean(shaded.rgb[..., 1], band))
    assert green[False][0] == green[False][1]  # no shadow without castshadow
    assert green[True][1] < green[True][0] - 20  # measured 223 -> 190


def test_materials_and_seeded_texture():
    base = _frames(_scenario(), 1)[0].rgb
    tex = {'materials': {'tissue': {'texture': 'noise', 'texture_contrast': 0.5,
                                    'texture_scale_m': 0.004}}}
    a = _frames(_scenario(**tex), 2)
    b = _frames(_scenario(**tex), 2)
    assert all(np.array_equal(x.rgb, y.rgb) for x, y in zip(a, b))
    assert np.abs(a[0].rgb.astype(int) - base.astype(int)).mean() > 3
    other_seed = _frames(replace(_scenario(**tex), seed=6), 1)[0].rgb
    assert not np.array_equal(other_seed, a[0].rgb)
    wet = _frames(_scenario(materials={'tissue': {'rgb': [0.6, 0.2, 0.2], 'specular': 1.0,
                                                  'shininess': 1.0},
                                       'shaft': {'specular': 1.0, 'shininess': 1.0},
                                       'jaws': {'specular': 1.0}}), 1)[0].rgb
    assert _mean(wet[..., 1]) < _mean(base[..., 1]) - 10


def test_distractor_schedule_and_fog():
    patch = {'kind': 'patch', 'frame': 'camera', 'xyz_m': [0.0, 0.0, 0.08],
             'size_m': [0.01, 0.01, 0.0005], 'euler_deg': [0.0, 0.0, 0.0],
             'visible': [[0.05, 0.08]]}
    frames = _frames(_scenario(scene={'objects': [patch]}), 4)
    green = [int(((f.rgb[..., 1] > 120) & (f.rgb[..., 0] < 80)).sum()) for f in frames]
    # shown in [0.05, 0.08) s only: frames 2 (0.067 s) of 1..4
    assert green[1] > green[0] + 300 and abs(green[2] - green[0]) < 50  # measured +441
    fog = _frames(_scenario(scene={'fog': {'start_m': 0.0, 'end_m': 0.2,
                                           'rgb': [0.9, 0.9, 0.9]}}), 1)[0].rgb
    base = _frames(_scenario(), 1)[0].rgb
    assert _mean(fog[..., 2]) > _mean(base[..., 2]) + 20
