"""
Faults: parameters out of range, scenario files with an unknown key or a wrong type.

On the real executables of kinematics_node, recorder_node and sim_node.

Every numeric parameter gets a value below and one above its declared range; the node must
stop at start-up with exit code 1 and one line on stderr naming the parameter and both bounds,
never a traceback (and the recorder creates no bag). A bad scenario file given to sim_node must
give one line naming the key and the file.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import pytest
from sim_pkg.model_files import scenario_path
from sim_pkg.sim_config import PARAMETERS as SIM_PARAMETERS
from validation_pkg.recording import recorder_node
from validation_pkg.truth import kinematics_node
import yaml

BIN = Path(sys.executable).parent
_NUMBER = re.compile(r'[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?')
# The recorder's output: a bag that must never be created (set by the module's fixture).
_OUT = {'bag': Path('/nonexistent/faults_params/bag')}


@dataclass(frozen=True)
class Numeric:
    """A numeric parameter of a node and its allowed range."""

    node: str
    name: str
    is_int: bool
    lo: float
    hi: float

    @property
    def ident(self) -> str:
        """Return the test id: node.parameter."""
        return f'{self.node}.{self.name}'


def _numeric(node: str, specs) -> list[Numeric]:
    """Return the numeric parameters of a node's ParamSpec table with their ranges."""
    return [Numeric(node, s.name, s.element_type is int, s.min_value, s.max_value)
            for s in specs if s.element_type in (int, float) and not s.is_list]


def _kinematics() -> list[Numeric]:
    return _numeric('kinematics_node', kinematics_node.PARAMETERS)


def _recorder() -> list[Numeric]:
    return _numeric('recorder_node', recorder_node.PARAMETERS)


def _sim() -> list[Numeric]:
    return [Numeric('sim_node', p.name, isinstance(p.default, int), p.min_value, p.max_value)
            for p in SIM_PARAMETERS if p.min_value is not None and not p.is_list]


NUMERIC = _kinematics() + _recorder() + _sim()


def out_of_range_values(param: Numeric) -> tuple[str, str]:
    """
    Return a value below and a value above the parameter's range, as command-line text.

    :param param: the parameter.
    :return: (below, above); floats are always written with a decimal point.
    """
    if param.is_int:
        return str(int(param.lo) - 1), str(int(param.hi) + 1)
    return (f'{param.lo - abs(param.lo) * 0.5 - 1.0:.6f}',
            f'{param.hi + abs(param.hi) + 1.0:.6f}')


def node_command(node: str, *params: str) -> list[str]:
    """Return the command line of a node with -p assignments (the recorder gets an output)."""
    args = [str(BIN / node), '--ros-args']
    if node == 'recorder_node':
        args += ['-p', f'output:={_OUT["bag"]}']
    for param in params:
        args += ['-p', param]
    return args


def run(args: list[str]) -> subprocess.CompletedProcess:
    """Run a command to its end (30 s at most: a node that accepted the value would spin)."""
    return subprocess.run(args, env=os.environ.copy(), capture_output=True, text=True,
                          timeout=30)


def one_line(proc: subprocess.CompletedProcess) -> str:
    """Assert exit code 1, no traceback and exactly one non-empty stderr line; return it."""
    assert proc.returncode == 1, (proc.args, proc.returncode, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.fixture(scope='module')
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[subprocess.CompletedProcess]]:
    """Start each node once per bad value, a few at a time; return the runs by parameter."""
    _OUT['bag'] = tmp_path_factory.mktemp('faults_params') / 'bag'
    jobs = [(p.ident, node_command(p.node, f'{p.name}:={value}'))
            for p in NUMERIC for value in out_of_range_values(p)]
    with ThreadPoolExecutor(max_workers=4) as pool:
        procs = list(pool.map(run, [args for _, args in jobs]))
    by_ident: dict[str, list[subprocess.CompletedProcess]] = {}
    for (ident, _), proc in zip(jobs, procs):
        by_ident.setdefault(ident, []).append(proc)
    return by_ident


@pytest.mark.parametrize('param', NUMERIC, ids=lambda p: p.ident)
def test_every_numeric_parameter_out_of_range_is_one_line_with_the_range(
        param: Numeric, runs: dict[str, list[subprocess.CompletedProcess]]) -> None:
    assert len(runs[param.ident]) == 2
    for proc in runs[param.ident]:
        line = one_line(proc)
        assert param.name in line, line
        numbers = {float(n) for n in _NUMBER.findall(line.replace(param.name, ''))}
        assert float(param.lo) in numbers and float(param.hi) in numbers, (
            f'{param.ident}: the allowed range [{param.lo}, {param.hi}] is not in: {line}')
    assert not _OUT['bag'].exists()


def test_the_lists_cover_every_numeric_parameter_of_the_nodes() -> None:
    assert all(p.lo is not None and p.hi is not None for p in NUMERIC), NUMERIC
    for node, config in (('kinematics_node', kinematics_node.KinematicsNodeConfig()),
                         ('recorder_node', recorder_node.RecorderNodeConfig())):
        numeric = {f.name for f in fields(config)
                   if type(getattr(config, f.name)) in (int, float)}
        assert numeric == {p.name for p in NUMERIC if p.node == node}, node
    # Read from sim_pkg's own table, so a new parameter is covered without a change here.
    assert len([p for p in NUMERIC if p.node == 'sim_node']) >= 13


@pytest.mark.parametrize('node, param, name', [
    ('kinematics_node', 'diagnostics_period_s:=.inf', 'diagnostics_period_s'),
    ('kinematics_node', 'qos_depth:=abc', 'qos_depth'),
    ('recorder_node', 'chunk_interval_s:=.nan', 'chunk_interval_s'),
    ('recorder_node', 'compression_level:=fast', 'compression_level'),
    ('sim_node', 'real_time_factor:=.nan', 'real_time_factor'),
    ('sim_node', 'width:=abc', 'width'),
])
def test_non_finite_and_wrong_type_values_are_one_line(node: str, param: str,
                                                       name: str) -> None:
    assert name in one_line(run(node_command(node, param)))


def _scenario_file(folder: Path, mutate) -> Path:
    data = yaml.safe_load(scenario_path('suture').read_text())
    mutate(data)
    path = folder / 'bad_scenario.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize('mutate, key', [
    (lambda d: d.update(colour='red'), 'colour'),
    (lambda d: d['camera'].update(widht=640), 'widht'),
    (lambda d: d['trajectory']['params'].update(sped=1.0), 'sped'),
    (lambda d: d['camera'].update(width='640'), 'camera.width'),
    (lambda d: d['lighting'].update(shadows='yes'), 'lighting.shadows'),
    (lambda d: d.update(duration_s=[20]), 'duration_s'),
], ids=['unknown-top', 'unknown-nested', 'unknown-param', 'str-for-int', 'str-for-bool',
        'list-for-number'])
def test_sim_node_names_the_bad_key_and_the_scenario_file(tmp_path: Path, mutate,
                                                          key: str) -> None:
    path = _scenario_file(tmp_path, mutate)
    line = one_line(run(node_command('sim_node', f'scenario:={path}')))
    assert key in line and str(path) in line, line


@pytest.mark.parametrize('param, name', [
    ('psm_prefix:=PSM9', 'psm_prefix'), ('ecm_prefix:=ECM9', 'ecm_prefix'),
    ('camera_frame:=no_such_site', 'camera_frame'),
    ('model_path:=/nonexistent/scene.xml', 'model_path'),
])
def test_kinematics_model_errors_name_the_parameter(param: str, name: str) -> None:
    line = one_line(run(node_command('kinematics_node', param)))
    assert f"{name}='{param.split(':=')[1]}'" in line, line


def test_recorder_output_below_a_regular_file_says_why(tmp_path: Path) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    args = [str(BIN / 'recorder_node'), '--ros-args', '-p', f'output:={blocker / "bag"}']
    line = one_line(run(args))
    assert 'not a directory' in line and 'exists already' not in line, line


@pytest.mark.parametrize('node, typo, right', [
    ('kinematics_node', 'diagnostics_perod_s:=0.5', 'diagnostics_period_s'),
    ('recorder_node', 'chunk_intervl_s:=0.1', 'chunk_interval_s'),
])
def test_a_misspelt_parameter_is_named_in_a_warning(tmp_path: Path, node: str, typo: str,
                                                    right: str) -> None:
    args = [str(BIN / node), '--ros-args', '-p', typo]
    if node == 'recorder_node':
        args += ['-p', f'output:={tmp_path / "bag"}']
    log = tmp_path / 'stderr.txt'
    proc = subprocess.Popen(args, env=os.environ.copy(), stdout=subprocess.DEVNULL,
                            stderr=log.open('w'))
    try:
        deadline = time.monotonic() + 20.0
        while 'unknown parameter' not in log.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    text = log.read_text()
    warnings = [line for line in text.splitlines() if 'unknown parameter' in line]
    assert len(warnings) == 1, text
    assert typo.split(':=')[0] in warnings[0] and right in warnings[0], warnings[0]
    assert proc.returncode == 0 and 'Traceback' not in text, text
