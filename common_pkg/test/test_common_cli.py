"""The CLI runner: one line and exit 1 for known errors, 130 on Ctrl-C, --version."""
import argparse

from common_pkg.cli import run_cli
from common_pkg.errors import ProjectError
import pytest


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='tool')
    p.add_argument('--what', default='ok')
    return p


def _run(args: argparse.Namespace) -> int:
    if args.what == 'known':
        raise ProjectError('the bag is damaged\nsecond line')
    if args.what == 'oserror':
        raise FileNotFoundError(2, 'No such file or directory', '/x/y')
    if args.what == 'interrupt':
        raise KeyboardInterrupt
    if args.what == 'bug':
        raise RuntimeError('a bug')
    return 0


def test_success_and_known_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(_parser(), _run, []) == 0
    assert run_cli(_parser(), _run, ['--what', 'known']) == 1
    assert capsys.readouterr().err == 'tool: error: the bag is damaged\n'
    assert run_cli(_parser(), _run, ['--what', 'oserror']) == 1
    assert capsys.readouterr().err == 'tool: error: No such file or directory: /x/y\n'


def test_interrupt_is_130(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(_parser(), _run, ['--what', 'interrupt']) == 130
    assert capsys.readouterr().err.strip() == 'tool: interrupted'


def test_a_bug_is_not_hidden() -> None:
    with pytest.raises(RuntimeError, match='a bug'):
        run_cli(_parser(), _run, ['--what', 'bug'])


def test_version_and_usage(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        run_cli(_parser(), _run, ['--version'], distribution='common_pkg')
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == 'tool 0.1.0'
    with pytest.raises(SystemExit) as exit_info:
        run_cli(_parser(), _run, ['--bogus'])
    assert exit_info.value.code == 2
