"""
Faults, issue 7: every numeric tracker_node parameter out of range, on the real executable.

Each parameter is given a value below and one above its declared range (a few processes
at once); the node must stop at start-up with exit code 1 and one line on stderr that names the
parameter and both bounds of the allowed range, never a traceback.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import os
from pathlib import Path
import re
import subprocess
import sys

import pytest
from tracker_pkg.node_config import PARAMETERS, ParamSpec

EXE = Path(sys.executable).parent / 'tracker_node'
NUMERIC = [s for s in PARAMETERS if s.min_value is not None and not isinstance(s.default, bool)]
_NUMBER = re.compile(r'[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?')


def out_of_range_values(default: int | float, lo: float, hi: float) -> tuple[str, str]:
    """
    Return a value below and a value above [lo, hi] as ROS command-line text of the type.

    :param default: the parameter's default (gives the type: int or float).
    :param lo: the smallest allowed value.
    :param hi: the largest allowed value.
    :return: (below, above), floats always written with a decimal point.
    """
    if isinstance(default, int):
        return str(int(lo) - 1), str(int(hi) + 1)
    return f'{lo - abs(lo) * 0.5 - 1.0:.6f}', f'{hi + abs(hi) + 1.0:.6f}'


def run_node(*params: str) -> subprocess.CompletedProcess:
    """Run tracker_node with the given -p assignments; return the finished process."""
    args = [str(EXE), '--ros-args']
    for param in params:
        args += ['-p', param]
    return subprocess.run(args, env=os.environ.copy(), capture_output=True, text=True,
                          timeout=30)


def assert_rejected(proc: subprocess.CompletedProcess, name: str, lo: float, hi: float) -> None:
    """Assert exit 1 and one stderr line naming the parameter and both bounds."""
    assert proc.returncode == 1, (name, proc.returncode, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert name in lines[0], lines[0]
    numbers = {float(n) for n in _NUMBER.findall(lines[0].replace(name, ''))}
    assert float(lo) in numbers and float(hi) in numbers, (
        f'{name}: the allowed range [{lo}, {hi}] is not in: {lines[0]}')


@pytest.fixture(scope='module')
def runs() -> dict[str, list[subprocess.CompletedProcess]]:
    """Start the node once per bad value, a few at a time; return the runs by parameter."""
    jobs = []
    for spec in NUMERIC:
        for value in out_of_range_values(spec.default, spec.min_value, spec.max_value):
            jobs.append((spec.name, f'{spec.name}:={value}'))
    with ThreadPoolExecutor(max_workers=4) as pool:
        procs = list(pool.map(run_node, [param for _, param in jobs]))
    by_name: dict[str, list[subprocess.CompletedProcess]] = {}
    for (name, _), proc in zip(jobs, procs):
        by_name.setdefault(name, []).append(proc)
    return by_name


@pytest.mark.parametrize('spec', NUMERIC, ids=lambda s: s.name)
def test_tracker_node_rejects_every_numeric_parameter_out_of_range(
        spec: ParamSpec, runs: dict[str, list[subprocess.CompletedProcess]]) -> None:
    assert len(runs[spec.name]) == 2
    for proc in runs[spec.name]:
        assert_rejected(proc, spec.name, spec.min_value, spec.max_value)


def test_every_numeric_tracker_parameter_is_covered() -> None:
    # A negative control of the list itself: the table has integer and float parameters.
    kinds = {type(s.default) for s in NUMERIC}
    assert kinds == {int, float} and len(NUMERIC) >= 25


@pytest.mark.parametrize('param, name', [
    ('depth_m:=.nan', 'depth_m'), ('min_area_px:=.inf', 'min_area_px'),
    ('band_h_min:=abc', 'band_h_min'), ('method:=7', 'method'),
])
def test_tracker_node_rejects_non_finite_and_wrong_types(param: str, name: str) -> None:
    proc = run_node(param)
    assert proc.returncode == 1 and 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and name in lines[0], proc.stderr


@pytest.mark.parametrize('param, name', [
    ('image_topic:=bad-topic', 'image_topic'), ('pose_topic:=', 'pose_topic'),
])
def test_tracker_node_rejects_an_invalid_topic_name_in_one_line(param: str, name: str) -> None:
    proc = run_node(param)
    assert proc.returncode == 1 and 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and name in lines[0], proc.stderr
