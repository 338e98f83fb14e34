"""The scenario keys of the arms: arms, instruments, and the two-arm preset they need."""
from pathlib import Path

from common_pkg.contract import DEFAULT_BAND_RGB, DEFAULT_BAND_RGB_PSM2
import pytest
from sim_pkg.errors import ScenarioError
from sim_pkg.model_files import scenario_path
from sim_pkg.scenario import load_scenario, scenario_from_dict
import yaml


def _bimanual() -> dict:
    return yaml.safe_load(scenario_path('bimanual_suture').read_text())


def _suture() -> dict:
    return yaml.safe_load(scenario_path('suture').read_text())


def test_one_arm_scenarios_have_psm1_only():
    sc = load_scenario('suture')
    assert sc.arms == ('PSM1',) and sc.instrument_bands == ()
    assert sc.band_rgb_of('PSM1') == DEFAULT_BAND_RGB


def test_the_bimanual_scenario_has_both_arms_and_their_colours():
    sc = load_scenario('bimanual_suture')
    assert sc.arms == ('PSM1', 'PSM2')
    assert sc.trajectory.preset == 'bimanual_suture'
    assert sc.band_rgb_of('PSM1') == DEFAULT_BAND_RGB
    assert sc.band_rgb_of('PSM2') == DEFAULT_BAND_RGB_PSM2


def test_arms_in_any_order_and_default_colours():
    d = _bimanual()
    d['arms'] = ['PSM2', 'PSM1']
    del d['instruments']
    sc = scenario_from_dict(d, 'x.yaml')
    assert sc.arms == ('PSM1', 'PSM2')
    assert sc.band_rgb_of('PSM2') == DEFAULT_BAND_RGB_PSM2


def test_a_colour_per_instrument():
    d = _bimanual()
    d['instruments']['PSM2']['band_rgb'] = [0.9, 0.1, 0.8]
    assert scenario_from_dict(d, 'x.yaml').band_rgb_of('PSM2') == (0.9, 0.1, 0.8)
    # PSM1's colour through the one-arm key works with two arms too
    d = _bimanual()
    del d['instruments']['PSM1']
    d['instrument'] = {'band_rgb': [0.1, 0.7, 0.2]}
    assert scenario_from_dict(d, 'x.yaml').band_rgb == (0.1, 0.7, 0.2)


@pytest.mark.parametrize('mutate, words', [
    (lambda d: d.update(arms=['PSM1', 'PSM3']), ["unknown arm 'PSM3'"]),
    (lambda d: d.update(arms=['PSM1', 'PSM1']), ['arms lists an arm twice']),
    (lambda d: d.update(arms=['PSM2']), ['arms must include PSM1']),
    (lambda d: d.update(arms='PSM1'), ['arms must be a non-empty list']),
    (lambda d: d.update(arms=[]), ['arms must be a non-empty list']),
    (lambda d: d['instruments'].update(PSM3={'band_rgb': [0, 0, 1]}),
     ['unknown key instruments.PSM3']),
    (lambda d: d['instruments']['PSM2'].update(colour=[0, 0, 1]),
     ['unknown key instruments.PSM2.colour']),
    (lambda d: d['instruments']['PSM2'].update(band_rgb=[0, 0]), ['instruments.PSM2.band_rgb']),
    (lambda d: d['instruments']['PSM2'].update(band_rgb=[0, 0, 2]),
     ['instruments.PSM2.band_rgb', 'out of range']),
    (lambda d: d['instruments']['PSM2'].update(band_rgb=[0.0, 0.8, 0.1]),
     ["PSM1's band colour"]),
    (lambda d: d.update(instrument={'band_rgb': [0, 1, 0]}), ['both set']),
    (lambda d: d.update(instruments=[1]), ['instruments must be a mapping']),
    (lambda d: d.update(arms=['PSM1'], instruments=None),
     ['bimanual_suture commands PSM1, PSM2']),
    (lambda d: d['trajectory'].update(preset='suture', params={}),
     ['need a two-arm trajectory.preset']),
    (lambda d: d['trajectory']['params'].update(sped=1.0), ['trajectory.params.sped']),
])
def test_bad_arm_keys_name_the_key_and_the_file(tmp_path: Path, mutate, words):
    d = _bimanual()
    mutate(d)
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(d))
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(path))
    message = str(err.value)
    assert str(path) in message and '\n' not in message
    for w in words:
        assert w in message, message


def test_an_instrument_of_an_absent_arm_is_refused(tmp_path: Path):
    d = _suture()
    d['instruments'] = {'PSM2': {'band_rgb': [0, 0, 1]}}
    path = tmp_path / 'one_arm.yaml'
    path.write_text(yaml.safe_dump(d))
    with pytest.raises(ScenarioError, match='instruments.PSM2: PSM2 is not in arms'):
        load_scenario(str(path))
