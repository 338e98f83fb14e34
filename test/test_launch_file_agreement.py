"""
The ROS 2 launch file and run_pipeline start the same nodes with the same parameters.

Same executables, parameter files and overrides, the tracker's hue window for a scenario's
band colour included. `launch` is not installable from PyPI, so the launch file runs here
against small stand-ins of the few launch classes it uses, which record what it asks for.
"""
import importlib.util
import os
from pathlib import Path
import sys
import types

from common_pkg.errors import ProjectError
import pytest
from sim_pkg.model_files import scenario_path
from validation_pkg.pipeline import pipeline_cli
from validation_pkg.pipeline.graph import pipeline_nodes
from validation_pkg.pipeline.pipeline_cli import child_env
from validation_pkg.pipeline.supervisor import node_command
import yaml

BLUE_BAND = [0.1, 0.2, 0.9]

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / 'validation_pkg' / 'launch' / 'pipeline.launch.py'


def _own_domain() -> str:
    # The test's own domain (root conftest): a fixed one is shared by parallel suites,
    # and run_pipeline refuses a domain where another run is starting.
    return os.environ['ROS_DOMAIN_ID']


class _Recorded:

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration:
    values: dict = {}

    def __init__(self, name):
        self.name = name

    def perform(self, _context):
        return self.values[self.name]


def _fake_launch_modules():
    mods = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.event_handlers', 'launch.events',
        'launch.substitutions', 'launch_ros', 'launch_ros.actions')}
    mods['launch'].LaunchDescription = lambda entities: list(entities)
    for cls in ('DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction', 'RegisterEventHandler',
                'SetEnvironmentVariable'):
        setattr(mods['launch.actions'], cls, type(cls, (_Recorded,), {}))
    mods['launch.event_handlers'].OnProcessExit = type('OnProcessExit', (_Recorded,), {})
    mods['launch.events'].Shutdown = type('Shutdown', (_Recorded,), {})
    mods['launch.substitutions'].LaunchConfiguration = _LaunchConfiguration
    mods['launch_ros.actions'].Node = type('Node', (_Recorded,), {})
    return mods


def _run_launch_file(monkeypatch, **arguments):
    """Run the launch file's node function with its defaults and these arguments."""
    for name, mod in _fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location('pipeline_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    entities = module.generate_launch_description()
    defaults = {e.args[0] if e.args else e.kwargs['name']: e.kwargs['default_value']
                for e in entities if type(e).__name__ == 'DeclareLaunchArgument'}
    values = {**defaults, **arguments}
    monkeypatch.setattr(_LaunchConfiguration, 'values', values)
    opaque = [e for e in entities if type(e).__name__ == 'OpaqueFunction']
    assert len(opaque) == 1
    return opaque[0].kwargs['function'](None), values


@pytest.fixture
def launch_entities(monkeypatch):
    return _run_launch_file(monkeypatch)


def test_launch_file_starts_the_pipeline_nodes(launch_entities):
    actions, defaults = launch_entities
    nodes = [a for a in actions if type(a).__name__ == 'Node']
    specs = pipeline_nodes(scenario=defaults['scenario'], duration_s=float(defaults['duration']),
                           bag_dir=defaults['bag'])
    assert [(n.kwargs['package'], n.kwargs['executable']) for n in nodes] == [
        (s.package, s.executable) for s in specs]
    for node, spec in zip(nodes, specs):
        cmd = node_command(spec)
        files_run_pipeline = [cmd[i + 1] for i, a in enumerate(cmd) if a == '--params-file']
        *files_launch, overrides = node.kwargs['parameters']
        assert files_launch == files_run_pipeline
        assert overrides == spec.overrides
        assert Path(cmd[0]).name == spec.executable


def test_launch_ends_when_the_simulator_ends(launch_entities):
    actions, _ = launch_entities
    handlers = [a for a in actions if type(a).__name__ == 'RegisterEventHandler']
    assert len(handlers) == 1
    target = handlers[0].args[0].kwargs['target_action']
    assert target.kwargs['executable'] == 'sim_node'


def test_launch_file_sets_the_dds_profile_like_run_pipeline(monkeypatch):
    for name, mod in _fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    spec = importlib.util.spec_from_file_location('pipeline_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    entities = module.generate_launch_description()
    setenv = [e for e in entities if type(e).__name__ == 'SetEnvironmentVariable']
    assert len(setenv) == 1
    name, value = setenv[0].args
    assert value == child_env(0)[name]
    assert Path(value).is_file()


class _Captured(ProjectError):
    """Stops run_pipeline once it has built its supervisor: no process is started."""


def _run_pipeline_specs(monkeypatch, tmp_path: Path, scenario: str) -> list:
    """Return the node table run_pipeline builds for a scenario, without running it."""
    captured = []

    def fake_supervisor(specs, *args, **kwargs):
        captured.extend(specs)
        raise _Captured('captured')

    monkeypatch.setattr(pipeline_cli, 'Supervisor', fake_supervisor)
    code = pipeline_cli.main(['--scenario', scenario, '--out', str(tmp_path / 'run'),
                              '--domain-id', _own_domain(), '--no-score', '--quiet'])
    assert code == 1 and captured
    return captured


def test_a_non_default_band_colour_gives_the_same_tracker_window_to_both(monkeypatch,
                                                                         tmp_path: Path):
    data = yaml.safe_load(scenario_path('suture').read_text())
    data.setdefault('instrument', {})['band_rgb'] = BLUE_BAND
    scenario = tmp_path / 'blue.yaml'
    scenario.write_text(yaml.safe_dump(data))
    actions, values = _run_launch_file(monkeypatch, scenario=str(scenario))
    launched = {a.kwargs['name']: a.kwargs['parameters'][-1] for a in actions
                if type(a).__name__ == 'Node'}
    run = {s.name: s for s in _run_pipeline_specs(monkeypatch, tmp_path, str(scenario))}
    tracker = launched['tracker_node']
    # A hue window around blue (about 115 in OpenCV units), not the shipped green one.
    assert {'band_h_min', 'band_h_max'} <= tracker.keys()
    assert 90 < tracker['band_h_min'] < tracker['band_h_max'] < 140
    for name, overrides in launched.items():
        expected = {k: v for k, v in run[name].overrides.items()
                    if not (name == 'recorder_node' and k == 'output')}
        assert {k: v for k, v in overrides.items()
                if not (name == 'recorder_node' and k == 'output')} == expected, name
    cmd = node_command(run['tracker_node'])
    assert f'band_h_min:={tracker["band_h_min"]}' in cmd
    assert f'band_h_max:={tracker["band_h_max"]}' in cmd
    # The default scenario keeps the tracker's shipped window in both.
    actions, _ = _run_launch_file(monkeypatch)
    default_tracker = next(a.kwargs['parameters'][-1] for a in actions
                           if a.kwargs.get('name') == 'tracker_node')
    assert 'band_h_min' not in default_tracker


def test_method_and_tracker_params_reach_the_tracker_from_both(monkeypatch, tmp_path: Path):
    params = tmp_path / 'tracker.yaml'
    params.write_text('/**:\n  ros__parameters:\n    band_s_min: 120\n')
    actions, _ = _run_launch_file(monkeypatch, method='paper', tracker_params=str(params))
    launched = next(a.kwargs['parameters'][-1] for a in actions
                    if a.kwargs.get('name') == 'tracker_node')
    captured = []

    def fake_supervisor(specs, *args, **kwargs):
        captured.extend(specs)
        raise _Captured('captured')

    monkeypatch.setattr(pipeline_cli, 'Supervisor', fake_supervisor)
    assert pipeline_cli.main(['--out', str(tmp_path / 'run'), '--domain-id', _own_domain(),
                              '--quiet', '--method', 'paper', '--tracker-params',
                              str(params)]) == 1
    run = next(s for s in captured if s.name == 'tracker_node').overrides
    assert launched == run
    assert launched['method'] == 'paper' and launched['band_s_min'] == 120
