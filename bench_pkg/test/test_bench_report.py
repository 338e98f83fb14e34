"""The benches' shared tail: aligned tables, JSON without NaN, one-line errors, --version."""
import argparse
import json
import math
from pathlib import Path

from bench_pkg.report import (bench_main, BenchError, json_safe, report, require, text_table,
                              write_json)
import pytest


def test_text_table_aligns_columns_and_leaves_the_last_unpadded() -> None:
    text = text_table([('a', '1', 'x'), ('bbb', '22', '')], ('name', 'n', 'note'), rule=True,
                      right={1})
    assert text.splitlines() == ['name   n  note', '----  --  ----', 'a      1  x',
                                 'bbb   22  ']


def test_json_has_null_for_figures_that_could_not_be_measured(tmp_path: Path) -> None:
    data = {'a': math.nan, 'b': [1.0, math.inf], 3: (1, 2)}
    assert json_safe(data) == {'a': None, 'b': [1.0, None], '3': [1, 2]}
    out = tmp_path / 'sub' / 'bench.json'
    write_json(out, data)
    assert json.loads(out.read_text()) == {'a': None, 'b': [1.0, None], '3': [1, 2]}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='bench_x')
    p.add_argument('--frames', type=int, default=1)
    p.add_argument('--json', type=Path, default=None)
    return p


def _run(args: argparse.Namespace) -> int:
    require(args.frames >= 1, '--frames must be >= 1')
    if args.frames == 99:
        raise KeyboardInterrupt
    return report('the table', {'frames': args.frames}, args.json)


def test_bench_main_reports_prints_and_fails_in_one_line(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    out = tmp_path / 'x.json'
    assert bench_main(_parser(), _run, ['--json', str(out)]) == 0
    assert capsys.readouterr().out == 'the table\n'
    assert json.loads(out.read_text()) == {'frames': 1}
    assert bench_main(_parser(), _run, ['--frames', '0']) == 1
    assert capsys.readouterr().err == 'bench_x: error: --frames must be >= 1\n'
    assert bench_main(_parser(), _run, ['--frames', '99']) == 130
    with pytest.raises(SystemExit) as info:
        bench_main(_parser(), _run, ['--version'])
    assert info.value.code == 0 and capsys.readouterr().out.startswith('bench_x ')
    assert issubclass(BenchError, Exception)
