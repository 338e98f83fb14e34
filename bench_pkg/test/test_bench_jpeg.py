"""bench_jpeg's verdict, table and refusals from given figures (no pipeline run here)."""
from __future__ import annotations

from pathlib import Path

from bench_pkg.jpeg_cost import format_table, main, target_met
import pytest


def _source(r2: float) -> dict[str, float]:
    return {'r2_x': r2, 'r2_y': r2, 'r2_angle': r2, 'rmse_x_px': 0.5, 'rmse_y_px': 0.8,
            'rmse_angle_deg': 0.4, 'matched': 600, 'images': 600}


def _run(r2_live: float, r2_retracked: float, bag_ratio: float) -> dict:
    return {'live': _source(r2_live), 'retracked': _source(r2_retracked),
            'bag_bytes': int(31.5e6 / bag_ratio), 'bag_size_ratio': bag_ratio,
            'image_messages': 600, 'image_bytes': int(553e6 / 58), 'image_bytes_ratio': 58.0}


@pytest.mark.parametrize('live, retracked, ratio, met', [
    (99.99, 99.99, 12.0, True),
    (99.99, 99.99, 6.4, False),       # the accuracy holds, the bag is not 10x smaller
    (99.4, 99.99, 12.0, False),       # the live tracker below 99.5 %
    (99.99, 99.4, 12.0, False),       # the re-tracked bag below 99.5 %
])
def test_the_target_needs_accuracy_live_and_retracked_and_the_size(live, retracked, ratio,
                                                                   met):
    assert target_met(_run(live, retracked, ratio)) is met


def test_the_table_has_a_line_per_run_and_source_and_the_verdict():
    res = {'runs': {'raw': _run(99.998, 99.998, 1.0), 'jpeg75': _run(99.99, 99.99, 6.4)}}
    lines = format_table(res).splitlines()
    assert len(lines) == 2 + 4 + 1
    assert lines[2].split()[:2] == ['raw', 'live'] and lines[5].split()[:2] == ['jpeg75',
                                                                                'retracked']
    assert '6.4' in lines[4] and lines[-1].endswith('NOT met')


@pytest.mark.parametrize('argv, words', [
    (['--qualities', '0'], '--qualities 0: expected 1..100'),
    (['--duration', '0'], '--duration 0: expected above 0 s'),
])
def test_bad_arguments_are_one_line(tmp_path: Path, capsys, argv, words):
    assert main(['--out', str(tmp_path / 'new'), *argv]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f'bench_jpeg: error: {words}']
    assert not (tmp_path / 'new').exists()


def test_an_existing_out_folder_is_refused(tmp_path: Path, capsys):
    assert main(['--out', str(tmp_path)]) == 1
    assert 'exists: give a new folder' in capsys.readouterr().err
