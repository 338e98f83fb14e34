"""
Faults: every command-line tool's outputs, never over an input or an existing file.

Each tool that writes a file or a bag (the console scripts of every package's setup.py) is
run as a user would: an output that is the input, or inside it, is refused with one line and
exit 1 even with --force; an existing output is refused unless --force, and replaced whole
with it; a tool killed (SIGKILL) while it writes leaves no half output under the output's name
(temporary file or folder, then a rename). run_pipeline and calibrate_tracker are in
test_faults_pipeline.py; recover_bag repairs a bag in place by design (a temporary file and a
rename, `bag_pkg/test/test_bag_recovery.py`).
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from bag_pkg.reader import BagReader
from common_pkg.output_files import atomic_bag_dir, atomic_path, check_output_bag, OutputFileError
import pytest
from validation_pkg.scoring.score_cli import SCORE_FILES
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

BIN = Path(sys.executable).parent


def run(tool: str, *args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """Run a console script of the venv."""
    return subprocess.run([str(BIN / tool), *args], env=os.environ.copy(), capture_output=True,
                          text=True, timeout=timeout_s)


def one_line(proc: subprocess.CompletedProcess, tool: str, *fragments: str) -> str:
    """Assert exit 1, no traceback and one line '<tool>: error: ...' holding fragments."""
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f'{tool}: error: '), proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def snapshot(folder: Path) -> dict[str, bytes]:
    """Return every file below a folder with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob('*'))
            if p.is_file()}


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('outputs') / 'bag'
    write_synthetic_bag(path, SyntheticSpec(frames=30))
    return path


# -- retrack_bag -------------------------------------------------------------------------------

@pytest.mark.parametrize('where', ['the input', 'inside the input', 'the mcap file'])
def test_retrack_bag_never_writes_over_or_into_its_input(bag: Path, where: str) -> None:
    out = {'the input': bag, 'inside the input': bag / 'retracked',
           'the mcap file': bag / 'bag_0.mcap'}[where]
    before = snapshot(bag)
    one_line(run('retrack_bag', str(bag), str(out), '--no-progress', '--force'), 'retrack_bag',
             'the input', 'refusing')
    assert snapshot(bag) == before


def test_retrack_bag_output_that_holds_the_input_is_refused(bag: Path) -> None:
    # IN_BAG inside OUT_BAG: replacing OUT_BAG (--force) would delete the input.
    one_line(run('retrack_bag', str(bag), str(bag.parent), '--no-progress', '--force'),
             'retrack_bag', 'holds the input')
    assert (bag / 'metadata.yaml').is_file()


def test_retrack_bag_replaces_an_existing_bag_only_with_force(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / 'out'
    assert run('retrack_bag', str(bag), str(out), '--no-progress').returncode == 0
    first = snapshot(out)
    one_line(run('retrack_bag', str(bag), str(out), '--no-progress'), 'retrack_bag',
             'exists already', '--force')
    assert snapshot(out) == first
    proc = run('retrack_bag', str(bag), str(out), '--no-progress', '--force')
    assert proc.returncode == 0, proc.stderr
    with BagReader(out) as reader:
        # The synthetic payload has no band to find: one status per frame, no pose.
        assert reader.topics['/PSM1/tracker/status'].message_count == 30
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out']   # no partial folder left


def test_retrack_bag_never_replaces_a_folder_that_is_not_a_bag(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / 'mine'
    out.mkdir()
    (out / 'notes.txt').write_text('mine')
    one_line(run('retrack_bag', str(bag), str(out), '--no-progress', '--force'), 'retrack_bag',
             'not a bag folder', 'notes.txt')
    assert (out / 'notes.txt').read_text() == 'mine'


@pytest.mark.slow
def test_retrack_bag_killed_while_writing_leaves_no_output(tmp_path: Path) -> None:
    big = tmp_path / 'big'
    # 6000 frames of 160x120 payload: retracking takes ~3 s here (1800 frames/s measured),
    # long enough to kill it while the partial bag grows.
    write_synthetic_bag(big, SyntheticSpec(frames=6000, image_payload_size=(160, 120)))
    out = tmp_path / 'out'
    proc = subprocess.Popen([str(BIN / 'retrack_bag'), str(big), str(out), '--no-progress',
                             '--copy-images'], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60.0
    partial = None
    while time.monotonic() < deadline and proc.poll() is None:
        found = [p for p in tmp_path.glob('.out.partial-*/out/out_0.mcap')
                 if p.stat().st_size > 100_000]
        if found:
            partial = found[0]
            break
        time.sleep(0.01)
    assert partial is not None, 'retrack_bag ended before it had written 100 kB'
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    assert not out.exists()


# -- score_bag ---------------------------------------------------------------------------------

def test_score_bag_refuses_existing_score_files_without_force(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / 'scores'
    out.mkdir()
    (out / 'report.md').write_text('my notes\n')
    one_line(run('score_bag', str(bag), '--out', str(out), '--no-plots'), 'score_bag',
             'report.md', 'exists already', '--force')
    assert sorted(p.name for p in out.iterdir()) == ['report.md']
    assert (out / 'report.md').read_text() == 'my notes\n'
    proc = run('score_bag', str(bag), '--out', str(out), '--no-plots', '--force')
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(SCORE_FILES)
    assert (out / 'report.md').read_text().startswith('#')


def test_score_bag_writes_only_the_files_it_checks(bag: Path, tmp_path: Path) -> None:
    # What is checked before scoring must cover what is written: the two files and PNGs.
    out = tmp_path / 'scores'
    proc = run('score_bag', str(bag), '--out', str(out))
    assert proc.returncode == 0, proc.stderr
    written = sorted(p.name for p in out.iterdir())
    assert set(SCORE_FILES) <= set(written) and len(written) > len(SCORE_FILES)
    assert all(name in SCORE_FILES or name.endswith('.png') for name in written), written
    # A plot already there (of an earlier score) is refused too, and replaced with --force.
    (out / 'score.json').unlink()
    (out / 'report.md').unlink()
    one_line(run('score_bag', str(bag), '--out', str(out)), 'score_bag', '.png',
             'exists already')
    assert run('score_bag', str(bag), '--out', str(out), '--force').returncode == 0


def test_score_bag_never_writes_over_its_calibration_file(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / 'scores'
    out.mkdir()
    calibration = out / 'score.json'
    calibration.write_text('{}\n')
    one_line(run('score_bag', str(bag), '--out', str(out), '--no-plots', '--force',
                 '--calibration', str(calibration)), 'score_bag', 'is the input')
    assert calibration.read_text() == '{}\n'


# -- paper_table1 ------------------------------------------------------------------------------

def test_paper_table1_refuses_an_existing_table_before_rendering(tmp_path: Path) -> None:
    (tmp_path / 'table1.csv').write_text('mine\n')
    started = time.monotonic()
    one_line(run('paper_table1', '--out', str(tmp_path), '--insertions', '0.0'), 'paper_table1',
             'table1.csv', 'exists already', '--force')
    # Refused before the first render (a render alone takes over a second here).
    assert time.monotonic() - started < 30.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ['table1.csv']
    assert (tmp_path / 'table1.csv').read_text() == 'mine\n'


def test_paper_table1_never_writes_over_its_scenario_file(tmp_path: Path) -> None:
    scenario = tmp_path / 'table1.md'
    scenario.write_text('{}\n')
    one_line(run('paper_table1', '--out', str(tmp_path), '--insertions', '0.0', '--force',
                 '--scenario', str(scenario)), 'paper_table1', 'is the input')
    assert scenario.read_text() == '{}\n'


def test_paper_table1_replaces_its_tables_with_force(tmp_path: Path) -> None:
    (tmp_path / 'table1.md').write_text('old\n')
    proc = run('paper_table1', '--out', str(tmp_path), '--insertions', '0.0', '--force')
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / 'table1.md').read_text().startswith('# Table I')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['table1.csv', 'table1.md']


# -- register_camera ---------------------------------------------------------------------------

@pytest.mark.parametrize('option, name, words', [
    ('--out', 'registration.yaml', 'exists already'),
    ('--dvrk-json', 'base.json', 'exists already'),
    ('--plots', 'registration_residual.png', 'exists already'),
])
def test_register_camera_refuses_existing_outputs_before_solving(
        bag: Path, tmp_path: Path, option: str, name: str, words: str) -> None:
    (tmp_path / name).write_text('mine\n')
    args = [str(bag), '--out', str(tmp_path / ('registration.yaml' if option == '--out'
                                               else 'new.yaml'))]
    if option != '--out':
        args += [option, str(tmp_path / name) if option == '--dvrk-json' else str(tmp_path)]
    line = one_line(run('register_camera', *args), 'register_camera', words, '--force')
    assert option in line, line
    assert (tmp_path / name).read_text() == 'mine\n'
    assert not (tmp_path / 'new.yaml').exists()


def test_register_camera_truth_bag_is_never_the_input(bag: Path, tmp_path: Path) -> None:
    before = snapshot(bag)
    one_line(run('register_camera', str(bag), '--out', str(tmp_path / 'r.yaml'), '--truth-bag',
                 str(bag), '--force'), 'register_camera', '--truth-bag', 'the input')
    one_line(run('register_camera', str(bag), '--out', str(bag / 'metadata.yaml'), '--force'),
             'register_camera', 'inside the input')
    assert snapshot(bag) == before


# -- run_matrix, the benchmarks ----------------------------------------------------------------

def test_run_matrix_refuses_a_folder_with_a_matrix_file(tmp_path: Path) -> None:
    (tmp_path / 'matrix.png').write_bytes(b'png')
    one_line(run('run_matrix', '--out', str(tmp_path), '--quick', '--quiet'), 'run_matrix',
             'matrix.png', 'holds a matrix already')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['matrix.png']


@pytest.mark.parametrize('tool, option', [('bench_bag', '--json'), ('run_bench', '--out')])
def test_benchmarks_refuse_an_existing_json_before_running(tmp_path: Path, tool: str,
                                                           option: str) -> None:
    mine = tmp_path / 'figures.json'
    mine.write_text('{"mine": 1}\n')
    started = time.monotonic()
    one_line(run(tool, option, str(mine)), tool, 'exists already', '--force')
    assert time.monotonic() - started < 20.0   # refused up front, not after the benchmark
    assert mine.read_text() == '{"mine": 1}\n'


# -- the helpers themselves ----------------------------------------------------------------------

def test_atomic_path_leaves_the_old_file_when_the_writer_fails(tmp_path: Path) -> None:
    target = tmp_path / 'plot.png'
    target.write_bytes(b'old')
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as partial:
            assert partial.suffix == '.png' and partial.parent == tmp_path
            partial.write_bytes(b'half')
            raise KeyboardInterrupt
    assert target.read_bytes() == b'old'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['plot.png']


def test_atomic_bag_dir_replaces_a_bag_whole_and_cleans_up(tmp_path: Path) -> None:
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'out_0.mcap').write_bytes(b'old')
    check_output_bag(out, force=True)
    with pytest.raises(RuntimeError):
        with atomic_bag_dir(out) as partial:
            partial.mkdir()
            (partial / 'out_0.mcap').write_bytes(b'half')
            raise RuntimeError('writer failed')
    assert (out / 'out_0.mcap').read_bytes() == b'old'
    with atomic_bag_dir(out) as partial:
        assert partial.name == 'out'
        partial.mkdir()
        (partial / 'out_0.mcap').write_bytes(b'new')
    assert (out / 'out_0.mcap').read_bytes() == b'new'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out']
    with pytest.raises(OutputFileError, match='exists already'):
        check_output_bag(out)
