"""Scenario files: the built-in ones load; bad keys, types and values name key and file."""
from pathlib import Path

import pytest
from sim_pkg.bimanual import all_preset_params
from sim_pkg.errors import ScenarioError
from sim_pkg.model_files import scenario_names, scenario_path
from sim_pkg.scenario import load_scenario, scenario_from_dict
import yaml


def test_built_in_scenarios_load_and_cover_every_preset():
    names = scenario_names()
    assert {'suture', 'circle', 'figure8', 'random_smooth'} <= set(names)
    presets = set()
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name
        presets.add(sc.trajectory.preset)
    assert presets == set(all_preset_params())


def test_default_scenario_values():
    sc = load_scenario('suture')
    assert (sc.camera.width, sc.camera.height) == (640, 480)
    assert sc.band_rgb[1] > sc.band_rgb[0] and sc.band_rgb[1] > sc.band_rgb[2]


def _write(tmp_path: Path, data) -> str:
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _base() -> dict:
    return yaml.safe_load(scenario_path('suture').read_text())


@pytest.mark.parametrize('mutate, key', [
    (lambda d: d.update(colour='red'), 'colour'),
    (lambda d: d['camera'].update(widht=640), 'camera.widht'),
    (lambda d: d['ecm']['joint_positions'].update(elbow=0.0), 'ecm.joint_positions.elbow'),
    (lambda d: d['trajectory']['params'].update(sped=1.0), 'trajectory.params.sped'),
    (lambda d: d['lighting'].update(fog=1.0), 'lighting.fog'),
])
def test_unknown_key_is_named_with_the_file(tmp_path, mutate, key):
    data = _base()
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert key.split('.')[-1] in str(info.value)
    assert path in str(info.value)


@pytest.mark.parametrize('mutate, key', [
    (lambda d: d['camera'].update(width='640'), 'camera.width'),
    (lambda d: d['camera'].update(width=64.5), 'camera.width'),
    (lambda d: d['camera'].update(rate_hz=[30]), 'camera.rate_hz'),
    (lambda d: d.update(duration_s='long'), 'duration_s'),
    (lambda d: d.update(seed=True), 'seed'),
    (lambda d: d['lighting'].update(shadows='yes'), 'lighting.shadows'),
    (lambda d: d['instrument'].update(band_rgb=[0, 1]), 'instrument.band_rgb'),
    (lambda d: d['trajectory']['params'].update(speed='fast'), 'trajectory.params.speed'),
    (lambda d: d.update(camera=[640, 480]), 'camera'),
])
def test_wrong_type_is_named_with_the_file(tmp_path, mutate, key):
    data = _base()
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert key in str(info.value)
    assert path in str(info.value)


@pytest.mark.parametrize('mutate, key', [
    (lambda d: d['camera'].update(width=0), 'camera.width'),
    (lambda d: d['camera'].update(rate_hz=-5.0), 'camera.rate_hz'),
    (lambda d: d['camera'].update(fovy_deg=0.0), 'camera.fovy_deg'),
    (lambda d: d.update(duration_s=0.0), 'duration_s'),
    (lambda d: d['ecm']['joint_positions'].update(pitch=3.0), 'ecm.joint_positions.pitch'),
    (lambda d: d['instrument'].update(band_rgb=[0.0, 2.0, 0.0]), 'instrument.band_rgb'),
    (lambda d: d['lighting'].update(overhead_diffuse=-0.1), 'lighting.overhead_diffuse'),
    (lambda d: d['trajectory'].update(preset='spiral'), 'trajectory.preset'),
    (lambda d: d['trajectory']['params'].update(speed=0.0), 'trajectory.params.speed'),
])
def test_out_of_range_value_is_named(tmp_path, mutate, key):
    data = _base()
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert key in str(info.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ScenarioError, match='unknown scenario'):
        load_scenario('no_such_scenario')
    with pytest.raises(ScenarioError, match='not found'):
        load_scenario(str(tmp_path / 'missing.yaml'))
    bad = tmp_path / 'broken.yaml'
    bad.write_text('camera: [unclosed\n')
    with pytest.raises(ScenarioError, match='broken.yaml'):
        load_scenario(str(bad))


def test_missing_keys_take_defaults():
    sc = scenario_from_dict({'name': 'tiny', 'trajectory': {'preset': 'circle'}})
    assert sc.camera.width == 640 and sc.trajectory.preset == 'circle'
    assert sc.trajectory.params.period_s > 0.0
