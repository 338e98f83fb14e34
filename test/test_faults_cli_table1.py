"""
Faults: paper_table1 with bad options, as a subprocess.

Every bad value is one line on stderr ('paper_table1: ...'), exit code 1, no traceback, and
nothing is written. Complements validation_pkg/test/test_validation_table1.py (an insertion out
of the joint range). A huge --iterations made OpenCV try to allocate 40 GB and end in a
traceback before the options were bounded.
"""
from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest


def run(*args: str) -> subprocess.CompletedProcess:
    """Run paper_table1 with the given options."""
    return subprocess.run([str(Path(sys.executable).parent / 'paper_table1'), *args],
                          env=os.environ.copy(), capture_output=True, text=True, timeout=120)


def one_line(proc: subprocess.CompletedProcess) -> str:
    """Assert exit 1, no traceback, one stderr line 'paper_table1: ...'; return it."""
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith('paper_table1: '), proc.stderr
    return lines[0]


@pytest.mark.parametrize('option, value, allowed', [
    ('--kernel', '0', '1..31'), ('--kernel', '32', '1..31'), ('--kernel', '-3', '1..31'),
    ('--iterations', '0', '1..100'), ('--iterations', '100000', '1..100'),
])
def test_kernel_and_iterations_out_of_range(tmp_path: Path, option: str, value: str,
                                            allowed: str) -> None:
    line = one_line(run('--out', str(tmp_path / 'out'), option, value))
    assert option in line and value in line and allowed in line, line
    assert not (tmp_path / 'out').exists()


def test_output_below_a_regular_file(tmp_path: Path) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    line = one_line(run('--out', str(blocker / 'out'), '--insertions', '0.0'))
    assert 'not a directory' in line and str(blocker) in line, line


def test_insertion_that_is_not_a_number(tmp_path: Path) -> None:
    line = one_line(run('--out', str(tmp_path), '--insertions', 'nan'))
    assert 'nan' in line and 'joint range' in line, line
    assert not (tmp_path / 'table1.md').exists()


@pytest.mark.parametrize('content, words', [
    ('colour: red\n', ('unknown key colour',)),
    ('camera: {width: wide}\n', ('camera.width',)),
])
def test_bad_scenario_file_names_the_key_and_the_file(tmp_path: Path, content: str,
                                                      words: tuple[str, ...]) -> None:
    scenario = tmp_path / 'bad.yaml'
    scenario.write_text(content)
    line = one_line(run('--out', str(tmp_path / 'out'), '--scenario', str(scenario)))
    assert str(scenario) in line and all(w in line for w in words), line
