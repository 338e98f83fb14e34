"""The node's parameter table: shipped YAML defaults, checks, calibration file, params files."""
from ament_index_python.packages import get_package_share_directory
import pytest
from tracker_pkg.core.tracker import TrackerConfig
from tracker_pkg.errors import TrackerConfigError
from tracker_pkg.node_config import (flatten_parameters, load_params_file, node_config_from_values,
                                     PARAMETERS, PARAMETERS_BY_NAME)
import yaml


def _shipped():
    path = f'{get_package_share_directory("tracker_pkg")}/config/tracker_node.yaml'
    return path, flatten_parameters(yaml.safe_load(open(path))['/**']['ros__parameters'])


def test_shipped_yaml_has_every_parameter_with_its_default():
    _, values = _shipped()
    assert set(values) == set(PARAMETERS_BY_NAME)
    for spec in PARAMETERS:
        assert values[spec.name] == spec.default, spec.name
        assert type(values[spec.name]) is type(spec.default), spec.name


def test_defaults_build_the_default_tracker():
    cfg = node_config_from_values({})
    assert cfg.tracker == TrackerConfig()
    assert cfg.pose_topic == '/PSM1/tracker/marker_pose' and cfg.pose_queue_depth >= 100
    path, _ = _shipped()
    assert load_params_file(path) == {s.name: s.default for s in PARAMETERS}


@pytest.mark.parametrize('name, value', [
    ('band_h_max', 180), ('band_h_min', -1), ('min_area_px', -1.0), ('vm_min_area_px', -5.0),
    ('projection', 'fisheye'), ('method', 'magic'), ('depth_m', 0.0), ('morph_op', 'blur'),
    ('overlay_max_rate_hz', -1.0), ('pose_queue_depth', 0), ('depth_m', float('nan')),
    ('publish_overlay', 1), ('band_s_min', 3.5), ('shaft_radius_m', 0.5),
])
def test_invalid_values_name_the_parameter(name, value):
    with pytest.raises(TrackerConfigError, match=name):
        node_config_from_values({name: value})


def test_unknown_parameter_and_bad_calibration_file(tmp_path):
    with pytest.raises(TrackerConfigError, match='bogus'):
        node_config_from_values({'bogus': 1})
    with pytest.raises(TrackerConfigError, match='calibration_file'):
        node_config_from_values({'calibration_file': str(tmp_path / 'none.yaml')})


def test_calibration_file_sets_depth_and_paper_coefficients(tmp_path):
    path = tmp_path / 'cal.yaml'
    path.write_text('format: tracker_calibration/1\ndepth_m: 0.2\n'
                    'paper: {cm_per_px: 0.03, x_coeffs: [1, 2, 3], y_coeffs: [4, 5, 6]}\n')
    cfg = node_config_from_values({'calibration_file': str(path)}).tracker
    assert cfg.depth_m == 0.2 and cfg.paper_calibration.x_coeffs == (1.0, 2.0, 3.0)


def test_red_band_range_wraps(tmp_path):
    cfg = node_config_from_values({'band_h_min': 170, 'band_h_max': 10}).tracker
    assert cfg.band_hsv.wraps


def test_params_file_errors(tmp_path):
    with pytest.raises(TrackerConfigError, match='not found'):
        load_params_file(str(tmp_path / 'x.yaml'))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('method: fast\n')
    with pytest.raises(TrackerConfigError, match='params file'):
        load_params_file(str(bad))
    named = tmp_path / 'named.yaml'
    named.write_text('tracker_node:\n  ros__parameters:\n    method: paper\n')
    assert load_params_file(str(named)) == {'method': 'paper'}


@pytest.mark.parametrize('spec', [s for s in PARAMETERS if s.min_value is not None],
                         ids=lambda s: s.name)
def test_every_out_of_range_value_is_rejected_with_the_range(spec):
    kind = type(spec.default)
    below = kind(spec.min_value) - (1 if kind is int else abs(spec.min_value) * 0.5 + 1e-3)
    with pytest.raises(TrackerConfigError, match=f'{spec.name}.*allowed'):
        node_config_from_values({spec.name: below})
    above = kind(spec.max_value) + (1 if kind is int else abs(spec.max_value) + 1.0)
    with pytest.raises(TrackerConfigError, match=spec.name):
        node_config_from_values({spec.name: above})
    assert node_config_from_values({spec.name: spec.default})


@pytest.mark.parametrize('spec', [s for s in PARAMETERS if s.choices], ids=lambda s: s.name)
def test_every_choice_parameter_rejects_an_unknown_value(spec):
    with pytest.raises(TrackerConfigError, match=f'{spec.name}.*one of'):
        node_config_from_values({spec.name: 'no-such-choice'})


@pytest.mark.parametrize('value', ['bad-topic', '', '/a//b', '/a/', '/1abc', 'a b', '/a__b'])
def test_invalid_topic_names_are_rejected(value):
    with pytest.raises(TrackerConfigError, match='image_topic.*topic name'):
        node_config_from_values({'image_topic': value})


@pytest.mark.parametrize('value', ['/ECM/camera/image_raw', 'camera/image', '~/image', '/_a1'])
def test_valid_topic_names_are_accepted(value):
    assert node_config_from_values({'pose_topic': value}).pose_topic == value
