"""run_pipeline's tracker settings and the band-colour HSV derivation, checked before a start."""
import colorsys
import os
from pathlib import Path

from common_pkg.contract import DEFAULT_BAND_RGB
import pytest
from sim_pkg.model_files import scenario_path
from validation_pkg.errors import PipelineError
from validation_pkg.pipeline import pipeline_cli
from validation_pkg.pipeline.graph import (parse_tracker_param, pipeline_nodes,
                                           tracker_overrides_for_band, tracker_parameters,
                                           TrackerSettings)
import yaml

RED = (0.8, 0.05, 0.05)


def _own_domain() -> str:
    # The test's own domain (root conftest): a fixed one is shared by parallel suites,
    # and run_pipeline refuses a domain where another run is starting.
    return os.environ['ROS_DOMAIN_ID']


def _scenario(tmp_path: Path, band_rgb) -> str:
    data = yaml.safe_load(scenario_path('suture').read_text())
    data['instrument']['band_rgb'] = list(band_rgb)
    path = tmp_path / 'band.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_the_red_band_gets_hue_saturation_and_value_ranges():
    red = tracker_overrides_for_band(RED)
    assert red['band_h_min'] > red['band_h_max']      # wraps through hue 0
    assert (red['band_h_min'], red['band_h_max']) == (168, 12)
    # Saturation floor 0.6 x 239 = 143: above the pink tissue (at most 120 in the red hue
    # window, measured on suture frames) and below the rendered band (238-240).
    assert 120 < red['band_s_min'] < 238
    assert red['band_s_max'] == 255 and red['band_v_max'] == 255
    assert red['band_v_min'] == round(0.2 * 0.8 * 255)


def test_the_default_green_band_keeps_the_shipped_range():
    assert tracker_overrides_for_band(DEFAULT_BAND_RGB) == {}


@pytest.mark.parametrize('rgb', [(0.1, 0.2, 0.9), (0.9, 0.8, 0.1), (0.6, 0.1, 0.7)])
def test_the_range_holds_the_band_colour(rgb):
    r = tracker_overrides_for_band(rgb)
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    hue = round(h * 180) % 180
    assert (r['band_h_min'] <= hue <= r['band_h_max'] if r['band_h_min'] <= r['band_h_max']
            else hue >= r['band_h_min'] or hue <= r['band_h_max'])
    assert r['band_s_min'] < s * 255 and r['band_v_min'] < v * 255


def test_user_settings_go_above_the_derivation_in_order(tmp_path: Path):
    params = tmp_path / 'tracker.yaml'
    params.write_text('/**:\n  ros__parameters:\n    band_s_min: 100\n    method: fast\n'
                      '    vm_length_px: 40.0\n')
    values = tracker_parameters(_scenario(tmp_path, RED), TrackerSettings(
        method='paper', params_file=str(params), overrides={'vm_length_px': 50}))
    assert values['band_h_min'] == 168             # derived, untouched
    assert values['band_s_min'] == 100             # the file above the derivation
    assert values['vm_length_px'] == 50.0 and isinstance(values['vm_length_px'], float)
    assert values['method'] == 'paper'             # --method above all


@pytest.mark.parametrize('text, value', [('band_s_min=120', 120), ('method=paper', 'paper'),
                                         ('publish_overlay=false', False),
                                         ('depth_m=0.12', 0.12), ('frame_id=', '')])
def test_overrides_are_yaml_scalars(text, value):
    assert parse_tracker_param(text) == (text.partition('=')[0], value)


@pytest.mark.parametrize('argv, words', [
    (['--tracker-param', 'band_s_mni=3'], "unknown tracker parameter 'band_s_mni'"),
    (['--tracker-param', 'band_s_min'], 'expected NAME=VALUE'),
    (['--tracker-param', 'band_s_min=300'], 'band_s_min = 300 is invalid'),
    (['--tracker-param', 'method=slow'], "method = 'slow' is invalid"),
    (['--tracker-params', '/nonexistent/t.yaml'], 'params file not found'),
])
def test_run_pipeline_refuses_a_bad_setting_in_one_line_before_starting(
        monkeypatch, tmp_path: Path, capsys, argv, words):
    started = []
    monkeypatch.setattr(pipeline_cli, 'Supervisor', lambda *a, **k: started.append(a))
    code = pipeline_cli.main(['--out', str(tmp_path / 'run'), '--domain-id', _own_domain(),
                              '--quiet', *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and not started
    assert len(err) == 1 and err[0].startswith('run_pipeline: error: ') and words in err[0]


def test_an_unknown_name_in_the_params_file_is_refused(tmp_path: Path):
    params = tmp_path / 'tracker.yaml'
    params.write_text('/**:\n  ros__parameters:\n    band_smin: 100\n')
    with pytest.raises(PipelineError, match='unknown tracker parameter.*band_smin'):
        tracker_parameters('suture', TrackerSettings(params_file=str(params)))


def test_the_tracker_node_gets_the_settings():
    tracker = next(s for s in pipeline_nodes(tracker=TrackerSettings(
        method='paper', overrides={'band_s_min': 120})) if s.name == 'tracker_node')
    assert tracker.overrides['method'] == 'paper' and tracker.overrides['band_s_min'] == 120
    assert tracker.overrides['use_sim_time'] is True
