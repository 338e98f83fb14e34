"""The pipeline's nodes for two instruments: PSM2's kinematics node, the tracker's list."""
from pathlib import Path

from sim_pkg.model_files import scenario_path
from validation_pkg.pipeline.graph import pipeline_nodes, tracker_overrides_for_band
import yaml


def _by_name(scenario: str) -> dict:
    return {spec.name: spec for spec in pipeline_nodes(scenario)}


def test_one_arm_scenarios_get_the_nodes_and_parameters_they_always_had():
    nodes = _by_name('suture')
    assert list(nodes) == ['recorder_node', 'kinematics_node', 'tracker_node', 'sim_node']
    assert 'instruments' not in nodes['tracker_node'].overrides
    assert 'psm_prefix' not in nodes['kinematics_node'].overrides


def test_bimanual_starts_psm2s_kinematics_and_tracks_both():
    nodes = _by_name('bimanual_suture')
    assert list(nodes) == ['recorder_node', 'kinematics_node', 'kinematics_node_psm2',
                           'tracker_node', 'sim_node']
    psm2 = nodes['kinematics_node_psm2']
    assert (psm2.package, psm2.executable) == ('validation_pkg', 'kinematics_node')
    assert psm2.params_files == nodes['kinematics_node'].params_files
    assert psm2.overrides == {**nodes['kinematics_node'].overrides, 'psm_prefix': 'PSM2'}
    tracker = nodes['tracker_node'].overrides
    assert tracker['instruments'] == ['PSM1', 'PSM2']
    # the default blue: the tracker's own PSM2 window, nothing to override
    assert not any(name.startswith('PSM2.') for name in tracker)


def test_a_psm2_colour_of_its_own_gets_its_window(tmp_path: Path):
    d = yaml.safe_load(scenario_path('bimanual_suture').read_text())
    d['instruments']['PSM2']['band_rgb'] = [0.9, 0.1, 0.8]
    path = tmp_path / 'magenta.yaml'
    path.write_text(yaml.safe_dump(d))
    tracker = {spec.name: spec for spec in pipeline_nodes(str(path))}['tracker_node'].overrides
    window = tracker_overrides_for_band((0.9, 0.1, 0.8))
    assert {k: tracker[f'PSM2.{k}'] for k in window} == window
