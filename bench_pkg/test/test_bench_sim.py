"""bench_sim's command line: --help works, bad sizes are one clear line and exit 1."""
import json

from bench_pkg.sim import main
import pytest


def test_help_exits_0(capsys):
    with pytest.raises(SystemExit) as info:
        main(['--help'])
    assert info.value.code == 0
    assert 'frames' in capsys.readouterr().out


def test_bad_size_is_an_error(capsys):
    assert main(['--frames', '0']) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('bench_sim: error: ')


def test_quick_run_prints_every_figure_and_writes_json(tmp_path, capsys):
    out = tmp_path / 'bench.json'
    assert main(['--quick', '--frames', '3', '--width', '160', '--height', '120',
                 '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    for key in ('render_only_naive', 'render_only', 'render_only_with_shadows',
                'step_and_render', 'node_render_publish'):
        assert key in printed
        assert data[key]['fps'] > 0.0
    assert data['node_render_publish']['frames'] == 3
