"""
The one runner of every command-line tool of the project.

A tool is a parser and a function of the parsed arguments; `run_cli` adds ``--version``,
parses, calls the function and turns what can go wrong into what a user expects:

- a known error (`ProjectError`, or an `OSError` such as a full disk or a missing
  permission): one line ``<prog>: error: ...`` on stderr, exit code 1, never a traceback;
- Ctrl-C: ``<prog>: interrupted`` and exit code 130 (128 + SIGINT), as a shell reports it;
- a closed pipe (``| head``): exit quietly with code 1;
- a usage error: argparse's own message and exit code 2.
"""
from __future__ import annotations

import argparse
from importlib import metadata
import os
import sys
from typing import Callable, Sequence

from common_pkg.errors import ProjectError

EXIT_ERROR = 1
EXIT_INTERRUPTED = 130


def package_version(distribution: str) -> str:
    """Return an installed distribution's version, or 'unknown'."""
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return 'unknown'


def error_line(exc: BaseException) -> str:
    """Return the one line that reports an exception (its first line, or its type)."""
    if isinstance(exc, OSError) and not isinstance(exc, ProjectError) and exc.strerror:
        where = f': {exc.filename}' if exc.filename else ''
        return f'{exc.strerror}{where}'
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def run_cli(parser: argparse.ArgumentParser, run: Callable[[argparse.Namespace], int | None],
            argv: Sequence[str] | None = None, *, distribution: str | None = None,
            known_errors: tuple[type[BaseException], ...] = ()) -> int:
    """
    Parse the command line, run the tool and return its exit code.

    :param parser: the tool's parser; its ``prog`` starts every line the runner prints.
    :param run: the tool's body; its int result is the exit code (None means 0).
    :param argv: the arguments (None: sys.argv[1:]).
    :param distribution: the package whose version ``--version`` prints (None: no option).
    :param known_errors: more exception types to report in one line, beside `ProjectError`
        and `OSError`.
    """
    prog = parser.prog
    if distribution is not None:
        parser.add_argument('--version', action='version',
                            version=f'%(prog)s {package_version(distribution)}')
    try:
        args = parser.parse_args(argv)
        return run(args) or 0
    except (ProjectError, OSError, *known_errors) as exc:
        if isinstance(exc, BrokenPipeError):
            return _broken_pipe()
        print(f'{prog}: error: {error_line(exc)}', file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f'\n{prog}: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED


def _broken_pipe() -> int:
    # The reader went away: say nothing, and keep Python from complaining at exit.
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except OSError:
        pass
    return EXIT_ERROR
