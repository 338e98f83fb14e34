"""The pipeline's stereo wiring: the nodes' parameters and the graph a stereo scenario needs."""
from common_pkg import contract
import pytest
from sim_pkg.model_files import scenario_path
from validation_pkg.errors import PipelineError
from validation_pkg.pipeline.graph import pipeline_nodes
from validation_pkg.pipeline.monitor import PIPELINE_TOPICS, READY_SUBSCRIBERS, ready_subscribers
from validation_pkg.recording.recorder import DEFAULT_TOPICS

STEREO_TOPICS = (contract.LEFT_IMAGE_TOPIC, contract.LEFT_CAMERA_INFO_TOPIC,
                 contract.RIGHT_IMAGE_TOPIC, contract.RIGHT_CAMERA_INFO_TOPIC)


def _overrides(scenario: str) -> dict[str, dict[str, object]]:
    return {spec.name: spec.overrides for spec in pipeline_nodes(scenario=scenario)}


def test_a_stereo_scenario_sets_the_truth_frame_and_the_tracker_mode():
    nodes = _overrides('suture_stereo')
    assert nodes['kinematics_node'] == {'use_sim_time': True,
                                        'camera_frame': contract.LEFT_OPTICAL_FRAME,
                                        'stereo_baseline_m': contract.DEFAULT_STEREO_BASELINE_M}
    assert nodes['tracker_node']['camera_mode'] == 'stereo'
    assert nodes['sim_node']['scenario'] == 'suture_stereo'


def test_a_mono_scenario_keeps_the_defaults():
    nodes = _overrides('suture')
    assert nodes['kinematics_node'] == {'use_sim_time': True}
    assert 'camera_mode' not in nodes['tracker_node']


def test_the_graph_waits_for_both_eyes_in_stereo_and_the_recorder_records_them():
    mono, stereo = ready_subscribers(False), ready_subscribers(True)
    assert mono == READY_SUBSCRIBERS
    assert all(stereo[t] == 1 for t in STEREO_TOPICS)
    assert contract.IMAGE_TOPIC not in stereo and contract.CAMERA_INFO_TOPIC not in stereo
    assert {t: n for t, n in stereo.items() if t not in STEREO_TOPICS} == {
        t: n for t, n in mono.items() if t not in (contract.IMAGE_TOPIC,
                                                   contract.CAMERA_INFO_TOPIC)}
    assert set(STEREO_TOPICS) <= set(DEFAULT_TOPICS) and set(STEREO_TOPICS) <= set(
        PIPELINE_TOPICS)


def test_a_stereo_scenario_with_two_arms_is_refused_before_any_node_starts(tmp_path):
    # The stereo tracker tracks one instrument: the pipeline says so instead of starting the
    # nodes for the tracker to exit 1.
    text = scenario_path('bimanual_suture').read_text()
    stereo = '  rate_hz: 30.0\n  stereo: {baseline_m: 0.0055}\n'
    text = text.replace('  rate_hz: 30.0\n', stereo, 1)
    assert 'stereo:' in text
    path = tmp_path / 'stereo_bimanual.yaml'
    path.write_text(text)
    with pytest.raises(PipelineError, match='the stereo tracker tracks one instrument; the '
                       'scenario has 2 \\(PSM1, PSM2\\)'):
        pipeline_nodes(str(path))
