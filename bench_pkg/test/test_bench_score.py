"""The scorer's benchmark runs and reports every figure (numbers are printed, not asserted)."""
from __future__ import annotations

import json
from pathlib import Path

from bench_pkg.score import main
import pytest


def test_bench_score_prints_the_table_and_writes_json(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'bench.json'
    assert main(['--quick', '--frames', '30', '--width', '64', '--height', '48',
                 '--json', str(out), '--workdir', str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert 'read needed channels' in text and 'score_bag, no plots' in text
    data = json.loads(out.read_text())
    assert data['frames'] == 30 and data['bag_bytes'] > 0
    for key in ('read_needed_channels', 'score_bag_no_plots', 'score_bag_with_plots'):
        assert data[f'{key}_s'] > 0 and data[f'{key}_gb_per_s'] > 0
    assert list(tmp_path.glob('bench_score_*')) == []      # the temporary bag is removed


def test_bench_score_rejects_bad_sizes(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['--frames', '3']) == 1
    assert 'bench_score: error' in capsys.readouterr().err
