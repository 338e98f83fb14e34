"""sim_node parameters without a graph: ranges, sentinels, overrides, the shipped YAML."""
from dataclasses import fields, replace

from common_pkg.errors import ParameterError
import pytest
from sim_pkg.errors import SimError
from sim_pkg.model_files import config_path
from sim_pkg.scenario import load_scenario
from sim_pkg.sim_config import (apply_overrides, config_from_values, load_config_scenario,
                                PARAMETERS, SimNodeConfig, validate_config)
import yaml


def test_yaml_defaults_match_the_declared_parameters():
    raw = yaml.safe_load(config_path('sim_node').read_text())
    params = raw['/**']['ros__parameters']
    assert set(params) == {p.name for p in PARAMETERS}
    assert {f.name for f in fields(SimNodeConfig)} == {p.name for p in PARAMETERS}
    for p in PARAMETERS:
        assert params[p.name] == p.default, p.name
        assert p.description
    validate_config(SimNodeConfig())


@pytest.mark.parametrize('spec', [p for p in PARAMETERS
                                  if p.min_value is not None and not p.is_list],
                         ids=lambda p: p.name)
def test_every_numeric_parameter_rejects_values_out_of_range(spec):
    kind = type(spec.default)
    for bad in (spec.min_value - 1, spec.max_value + 1):
        config = replace(SimNodeConfig(), **{spec.name: kind(bad)})
        with pytest.raises(ParameterError) as info:
            validate_config(config)
        assert spec.name in str(info.value) and spec.allowed() in str(info.value)


def test_sim_parameter_errors_are_sim_errors_too():
    with pytest.raises(SimError):
        validate_config(SimNodeConfig(width=0))


def test_values_build_the_config_and_unknown_names_stay_out():
    config = config_from_values({'duration_s': 3.0, 'band_rgb': [0.0, 1.0, 0.0],
                                 'no_such_name': 1})
    assert config.duration_s == 3.0 and config.band_rgb == (0.0, 1.0, 0.0)
    assert config_from_values({}) == SimNodeConfig()


@pytest.mark.parametrize('changes, name', [
    ({'width': 0}, 'width'), ({'height': 0}, 'height'),
    ({'band_rgb': (0.0, 1.5, 0.0)}, 'band_rgb'), ({'band_rgb': (0.0, 1.0)}, 'band_rgb'),
    ({'scenario': ''}, 'scenario'), ({'rate_hz': float('nan')}, 'rate_hz'),
])
def test_special_bad_values(changes, name):
    with pytest.raises(ParameterError, match=name):
        validate_config(replace(SimNodeConfig(), **changes))


def test_unknown_scenario_names_the_parameter():
    with pytest.raises(ParameterError, match="scenario = 'nowhere'"):
        load_config_scenario(SimNodeConfig(scenario='nowhere'))


def test_sentinels_keep_the_scenario_and_overrides_replace_it():
    base = load_scenario('suture')
    same = apply_overrides(base, SimNodeConfig())
    assert same == base
    changed = apply_overrides(base, SimNodeConfig(duration_s=3.0, rate_hz=15.0, width=320,
                                                  height=200, fovy_deg=50.0, seed=9,
                                                  band_rgb=(0.1, 0.2, 0.9)))
    assert changed.duration_s == 3.0 and changed.seed == 9
    assert (changed.camera.width, changed.camera.height) == (320, 200)
    assert changed.camera.rate_hz == 15.0 and changed.camera.fovy_deg == 50.0
    assert changed.band_rgb == (0.1, 0.2, 0.9)
