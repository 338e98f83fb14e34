"""mutation_check: every mutant still applies to the code, and its table and errors."""
from pathlib import Path

from bench_pkg import mutation_check as mc
from bench_pkg.report import BenchError
import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_every_mutant_applies_once_and_changes_the_code() -> None:
    # A refactor that moves a mutant's line makes the check refuse to run: caught here.
    mc.check_mutants(ROOT)
    names = [m.name for m in mc.MUTANTS]
    assert len(names) == len(set(names)) >= 8
    for m in mc.MUTANTS:
        assert m.old != m.new and m.tests
        assert m.path.split('/')[0] in mc.PACKAGES


def test_the_areas_the_check_covers() -> None:
    modules = {m.path for m in mc.MUTANTS}
    for area in ('tracker_pkg/tracker_pkg/core/', 'validation_pkg/validation_pkg/scoring/',
                 'bag_pkg/bag_pkg/', 'sim_pkg/sim_pkg/dh.py',
                 'validation_pkg/validation_pkg/truth/', 'common_pkg/common_pkg/stamps.py'):
        assert any(path.startswith(area) for path in modules), area


def test_a_mutant_whose_text_moved_is_refused(tmp_path: Path) -> None:
    moved = mc.Mutant('moved', 'common_pkg/common_pkg/stamps.py', 'no such line', 'x',
                      ('common_pkg/test/test_common_stamps_yaml.py',), 'a moved line')
    with pytest.raises(BenchError, match='occurs 0 times'):
        mc.check_mutants(ROOT, [moved])


def test_unknown_mutant_names_are_one_line(capsys: pytest.CaptureFixture) -> None:
    assert mc.main(['--only', 'no_such_mutant']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('mutation_check: error: unknown mutant')


def test_table_names_survivors_and_failing_tests() -> None:
    killed = mc.Outcome(mc.MUTANTS[0], True, ['a/test_x.py::test_one', 'a/test_x.py::test_two'],
                        3.0)
    survived = mc.Outcome(mc.MUTANTS[1], False, [], 2.0)
    table = mc.format_table([killed, survived], 10.0)
    assert '1 of 2 mutants killed' in table
    lines = table.splitlines()
    assert 'killed' in lines[2] and 'test_one, test_two' in lines[2]
    assert 'SURVIVED' in lines[3]
