"""The bag benchmark runs end to end on a tiny recording, every figure reported (not timed)."""
import json
from pathlib import Path

from bench_pkg.bag import format_table, main, run_benchmark


def test_benchmark_figures_are_complete_and_consistent(tmp_path: Path):
    results = run_benchmark(frames=20, width=160, height=120, workdir=tmp_path)
    assert results['read_all_messages'] == 20 * 8
    assert results['read_small_messages'] == 20 * 7
    # The small channels live in chunks of their own: fewer chunks are decompressed.
    assert results['read_small_chunks'] < results['read_all_chunks']
    figures = ('write_zstd_MBps', 'write_none_MBps', 'write_mcap_library_zstd_MBps', 'bag_MB')
    assert all(results[k] > 0 for k in figures)
    assert 'read small channels only' in format_table(results)
    assert list(tmp_path.iterdir()) == []   # temporary bags removed


def test_main_writes_json(tmp_path: Path, capsys):
    out = tmp_path / 'bench.json'
    assert main(['--frames', '5', '--width', '64', '--height', '48', '--json', str(out),
                 '--workdir', str(tmp_path)]) == 0
    assert json.loads(out.read_text())['frames'] == 5
    assert 'bench_bag:' in capsys.readouterr().out
    assert main(['--frames', '0']) == 1
