"""score_bag as a subprocess: every bad input gives one line on stderr and exit code 1."""
from __future__ import annotations

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
import pytest
from validation_pkg.scoring.score_cli import score_and_print
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'validation_pkg.scoring.score_cli', *args],
                          env=os.environ.copy(), capture_output=True, text=True, timeout=120)


def _assert_one_line_error(proc: subprocess.CompletedProcess, fragment: str) -> None:
    assert proc.returncode == 1, proc.stderr
    assert 'Traceback' not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith('score_bag: error: ') and fragment in lines[0], lines[0]


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('score_cli') / 'good'
    write_synthetic_bag(path, SyntheticSpec(frames=90, pixel_noise_px=1.0,
                                            image_payload_size=(160, 120)))
    return path


def test_good_bag_prints_table3_and_writes_outputs(good_bag: Path, tmp_path: Path) -> None:
    proc = _run(str(good_bag), '--out', str(tmp_path / 'out'), '--no-plots', '--json')
    assert proc.returncode == 0, proc.stderr
    assert 'Table III' in proc.stdout and '93.86' in proc.stdout
    assert (tmp_path / 'out' / 'score.json').is_file()
    start = proc.stdout.index('{')
    end = proc.stdout.rindex('}') + 1
    assert json.loads(proc.stdout[start:end])['frames']['matched'] == 90


def test_help() -> None:
    proc = _run('--help')
    assert proc.returncode == 0 and '--match-tolerance-ms' in proc.stdout


def test_missing_path() -> None:
    _assert_one_line_error(_run('/nonexistent/bag'), '/nonexistent/bag does not exist')


def test_directory_that_is_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / 'notes.txt').write_text('hello')
    _assert_one_line_error(_run(str(tmp_path)), 'not a rosbag2 bag')


def test_directory_without_metadata(good_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / 'nometa'
    shutil.copytree(good_bag, bag)
    (bag / 'metadata.yaml').unlink()
    _assert_one_line_error(_run(str(bag)), 'metadata.yaml')


def test_file_that_is_not_mcap(good_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / 'garbage'
    shutil.copytree(good_bag, bag)
    mcap = next(bag.glob('*.mcap'))
    mcap.write_bytes(b'this is not an MCAP file at all' * 10)
    proc = _run(str(bag))
    _assert_one_line_error(proc, str(mcap.name))


def test_empty_file(good_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / 'emptyfile'
    shutil.copytree(good_bag, bag)
    next(bag.glob('*.mcap')).write_bytes(b'')
    _assert_one_line_error(_run(str(bag)), 'empty')


def test_empty_bag(tmp_path: Path) -> None:
    with BagWriter(tmp_path / 'empty'):
        pass
    _assert_one_line_error(_run(str(tmp_path / 'empty')), 'holds no messages')


@pytest.mark.parametrize('spec, fragment', [
    (SyntheticSpec(frames=20, write_estimate=False), 'no estimate pose topic'),
    (SyntheticSpec(frames=20, write_truth=False), 'no truth pose topic'),
    (SyntheticSpec(frames=20, write_camera_info=False), 'no camera info topic'),
    (SyntheticSpec(frames=20, estimate_stamp_offset_ns=3_000_000), 'no estimate stamp matches'),
    (SyntheticSpec(frames=20, zero_focal_camera_info=True), 'no valid camera info'),
])
def test_missing_topics_and_stamps_that_never_match(tmp_path: Path, spec: SyntheticSpec,
                                                    fragment: str) -> None:
    write_synthetic_bag(tmp_path / 'bag', spec)
    _assert_one_line_error(_run(str(tmp_path / 'bag')), fragment)


def test_truncated_recording_is_scored_with_a_warning(tmp_path: Path) -> None:
    bag = tmp_path / 'cut'
    write_synthetic_bag(bag, SyntheticSpec(frames=600, image_payload_size=(64, 48),
                                           chunk_size_bytes=32 * 1024))
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * 0.7)])
    proc = _run(str(bag), '--out', str(tmp_path / 'out'), '--no-plots')
    assert proc.returncode == 0, proc.stderr
    assert 'Traceback' not in proc.stderr
    assert 'warning' in proc.stderr and 'truncated' in proc.stderr
    score = json.loads((tmp_path / 'out' / 'score.json').read_text())
    assert score['truncated'] is True and 0 < score['frames']['matched'] < 600


def test_truncated_to_nothing_is_an_error(good_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / 'stub'
    shutil.copytree(good_bag, bag)
    mcap = next(bag.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:40])
    proc = _run(str(bag))
    assert proc.returncode == 1 and 'Traceback' not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith('score_bag: error: ')


def test_bad_options_are_one_line_errors(good_bag: Path) -> None:
    _assert_one_line_error(_run(str(good_bag), '--smooth-window', '4'), '--smooth-window')
    _assert_one_line_error(_run(str(good_bag), '--calibration', '/nonexistent.yaml'),
                           'not found')


def test_score_and_print_for_the_pipeline(good_bag: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert score_and_print(good_bag, tmp_path / 'out') == 0
    out = capsys.readouterr().out
    assert 'Table III' in out and (tmp_path / 'out' / 'report.md').is_file()
    assert score_and_print(tmp_path / 'missing', None) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('score_bag: error: ')


def test_corrupt_chunk_is_skipped_with_a_warning(tmp_path: Path) -> None:
    bag = tmp_path / 'corrupt'
    write_synthetic_bag(bag, SyntheticSpec(frames=600, image_payload_size=(64, 48),
                                           chunk_size_bytes=32 * 1024))
    with BagReader(bag) as reader:
        truth_channels = {c for c, ch in reader._channels.items()
                          if ch.topic == '/PSM1/truth/marker_pose'}
        chunks = [c for c in reader._chunks if truth_channels & c.message_index_offsets.keys()]
    victim = chunks[len(chunks) // 2]
    mcap = next(bag.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    for i in range(victim.data_offset + 10, victim.data_offset + 150):
        data[i] ^= 0x5A
    mcap.write_bytes(bytes(data))
    proc = _run(str(bag), '--out', str(tmp_path / 'out'), '--no-plots')
    assert proc.returncode == 0 and 'Traceback' not in proc.stderr
    assert 'skipped' in proc.stderr and 'damaged' in proc.stderr
    score = json.loads((tmp_path / 'out' / 'score.json').read_text())
    assert score['truncated'] is True and 0 < score['frames']['truth'] < 600


def test_unwritable_output_folder(good_bag: Path, tmp_path: Path) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    _assert_one_line_error(_run(str(good_bag), '--out', str(blocker / 'out'), '--no-plots'),
                           'cannot write the outputs')
