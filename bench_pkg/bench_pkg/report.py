"""
The one tail of every benchmark's command line: a text table on stdout, the figures as JSON.

Every bench's main is `bench_main(build_parser(), _run, argv)`: the project's CLI runner
(`--version`, one-line errors and exit 1, Ctrl-C exit 130), a `BenchError` for a benchmark
that cannot run as asked, and `report()` to print the table and write the same figures to
``--json FILE``. JSON has no NaN: a figure that could not be measured is null.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Callable, Collection, Sequence

from common_pkg.cli import run_cli
from common_pkg.errors import ProjectError
from common_pkg.output_files import check_output, write_text_atomic

DISTRIBUTION = 'bench_pkg'


class BenchError(ProjectError):
    """A benchmark cannot run as asked (a bad size, a process it started failed)."""


def require(condition: bool, message: str) -> None:
    """Raise `BenchError(message)` unless `condition` holds (argument checks)."""
    if not condition:
        raise BenchError(message)


def json_safe(x: Any) -> Any:
    """Return `x` with non-finite floats as None, keys as str and tuples as lists."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    return x


def write_json(path: Path, data: Any) -> None:
    """Write `data` as indented JSON (see `json_safe`), creating the parent folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(json_safe(data), indent=2, default=str) + '\n')


def text_table(rows: Sequence[Sequence[str]], header: Sequence[str] | None = None, *,
               rule: bool = False, right: Collection[int] = (), indent: str = '') -> str:
    """
    Return rows of cells as aligned text: two spaces between columns, the last one unpadded.

    :param header: a first row (with a rule of dashes below it when `rule` is set).
    :param right: indexes of the columns aligned right (numbers).
    """
    table = [list(header)] if header is not None else []
    table += [list(r) for r in rows]
    ncols = max(len(r) for r in table)
    widths = [max(len(r[c]) for r in table if c < len(r)) for c in range(ncols)]

    def line(cells: Sequence[str]) -> str:
        out = []
        for c, cell in enumerate(cells):
            last = c == len(cells) - 1
            if c in right:
                out.append(cell.rjust(widths[c]))
            else:
                out.append(cell if last else cell.ljust(widths[c]))
        return indent + '  '.join(out)

    lines = [line(r) for r in table]
    if header is not None and rule:
        lines.insert(1, indent + '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


def add_json_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--json FILE`` (and ``--force`` to replace it) to a bench's parser."""
    parser.add_argument('--json', type=Path, default=None, metavar='FILE',
                        help='also write the figures as JSON (a new file)')
    parser.add_argument('--force', action='store_true', help='replace an existing --json FILE')


def report(table: str, results: Any, json_path: Path | None) -> int:
    """Print a bench's table, write its figures to `json_path` if given; return 0."""
    print(table)
    if json_path is not None:
        write_json(json_path, results)
    return 0


def bench_main(parser: argparse.ArgumentParser, run: Callable[[argparse.Namespace], int | None],
               argv: Sequence[str] | None) -> int:
    """
    Run a bench's command line through the project's CLI runner; return the exit code.

    A ``--json`` file that exists is refused before the bench runs, unless ``--force``.
    """
    def checked(args: argparse.Namespace) -> int | None:
        if getattr(args, 'json', None) is not None:
            check_output(args.json, force=getattr(args, 'force', False), option='--json')
        return run(args)

    return run_cli(parser, checked, argv, distribution=DISTRIBUTION)
