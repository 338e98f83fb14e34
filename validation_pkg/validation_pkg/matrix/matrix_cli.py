"""run_matrix: every scenario with every method, scored against the targets (thin CLI)."""
from __future__ import annotations

import argparse
from datetime import datetime
import os
from pathlib import Path
import shlex
import sys
import time
from typing import Callable

from common_pkg.cli import run_cli
from sim_pkg.errors import SimError
from sim_pkg.model_files import scenario_path
from validation_pkg.errors import ValidationError
from validation_pkg.matrix.runner import (check_methods, discover_scenarios, DOMAIN_RANGE,
                                          FULL_DURATION_S, MatrixOptions, MatrixRunner, METHODS,
                                          QUICK_DURATION_S, quick_scenarios, rescore_matrix)

PROG = 'run_matrix'
MAX_JOBS = 8
# What a matrix writes into --out.
MATRIX_OUTPUTS = ('matrix.json', 'matrix.md', 'matrix.png', 'runs', 'strips')
# Two pipelines at a time: each spends much of its wall time starting and stopping (DDS
# discovery, imports), which the other one fills on 2 cores.
DEFAULT_JOBS = 2


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='The robustness matrix: each scenario through the live pipeline once (the '
                    'fast method), the other method by retrack_bag on the same recording; '
                    'each scored; DIR/matrix.json, DIR/matrix.md, DIR/matrix.png and, for '
                    'each cell that misses a target, DIR/strips/<scenario>_<method>.png.')
    parser.add_argument('--quick', action='store_true',
                        help=f'{QUICK_DURATION_S:g} s per scenario and a subset (the baseline '
                             'and hard) unless --scenarios says otherwise')
    parser.add_argument('--scenarios', default=None, metavar='A,B',
                        help='comma-separated scenario names or YAML paths (default: suture, '
                             'every robust_* scenario, hard)')
    parser.add_argument('--methods', default=','.join(METHODS), metavar='M,N',
                        help=f'comma-separated methods of {", ".join(METHODS)} (default: both)')
    parser.add_argument('--jobs', type=int, default=DEFAULT_JOBS, metavar='N',
                        help='pipelines run at the same time, each in its own ROS domain '
                             f'(default {DEFAULT_JOBS}; at most {MAX_JOBS})')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help=f'sim time per scenario (default {FULL_DURATION_S:g} s, '
                             f'{QUICK_DURATION_S:g} s with --quick)')
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='output folder, must not hold a matrix yet (default: '
                             'runs/matrix_<time>)')
    parser.add_argument('--rescore', type=Path, default=None, metavar='DIR',
                        help='score the recordings of an existing matrix folder again (its '
                             'live and retrack bags; no pipeline runs) and write its '
                             'matrix.json, matrix.md, matrix.png and strips anew; the '
                             'scenarios, methods and settings are the folder ones')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return parser


def _options(args: argparse.Namespace, argv: list[str]) -> MatrixOptions:
    if not 1 <= args.jobs <= MAX_JOBS:
        raise ValidationError(f'--jobs {args.jobs}: expected 1..{MAX_JOBS}')
    methods = check_methods([m.strip() for m in args.methods.split(',') if m.strip()])
    if args.scenarios is not None:
        scenarios = [s.strip() for s in args.scenarios.split(',') if s.strip()]
        if not scenarios:
            raise ValidationError('--scenarios: no scenario given')
    else:
        scenarios = quick_scenarios() if args.quick else discover_scenarios()
    for name in scenarios:
        try:
            scenario_path(name)
        except SimError as err:
            raise ValidationError(f'--scenarios: {err}') from None
    duration = args.duration if args.duration is not None else (
        QUICK_DURATION_S if args.quick else FULL_DURATION_S)
    if duration <= 0:
        raise ValidationError(f'--duration {duration:g}: expected > 0')
    out = args.out if args.out is not None else (
        Path('runs') / f'matrix_{datetime.now():%Y%m%d-%H%M%S}')
    # A matrix's folder is its own: never one with a matrix's files (rescore that with
    # --rescore), and never a file or folder of the same names written by something else.
    present = [name for name in MATRIX_OUTPUTS if os.path.lexists(out / name)]
    if present:
        raise ValidationError(f'--out {out} holds a matrix already ({", ".join(present)}): '
                              'choose another --out (or --rescore that folder)')
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValidationError(f'cannot create {out}: {err.strerror or err}') from None
    # Two matrices at once start far apart in the domain range (by process id).
    start = DOMAIN_RANGE.start + (os.getpid() * 37) % len(DOMAIN_RANGE)
    return MatrixOptions(scenarios=tuple(scenarios), methods=methods, duration_s=duration,
                         out_dir=out, jobs=args.jobs, domain_start=start,
                         command=' '.join([PROG] + [shlex.quote(a) for a in argv]))


def _rescore(args: argparse.Namespace, argv: list[str],
             progress: Callable[[str], None]) -> int:
    given = [flag for flag, value in (('--quick', args.quick), ('--scenarios', args.scenarios),
                                      ('--duration', args.duration), ('--out', args.out),
                                      ('--methods', args.methods != ','.join(METHODS)))
             if value not in (None, False)]
    if given:
        raise ValidationError(f'--rescore takes the settings of its folder: drop '
                              f'{", ".join(given)}')
    command = ' '.join([PROG] + [shlex.quote(a) for a in argv])
    started = time.monotonic()
    cells = rescore_matrix(args.rescore, command, progress)
    passed = sum(c.passed for c in cells)
    print(f'run_matrix: rescored {len(cells)} cells in {time.monotonic() - started:.0f} s, '
          f'{passed} meet every target; {args.rescore / "matrix.md"}, '
          f'{args.rescore / "matrix.png"}')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of run_matrix."""
    argv = list(sys.argv[1:] if argv is None else argv)

    def run(args: argparse.Namespace) -> int:
        def progress(line: str) -> None:
            if not args.quiet:
                print(line, file=sys.stderr, flush=True)

        if args.rescore is not None:
            return _rescore(args, argv, progress)
        options = _options(args, argv)
        progress(f'run_matrix: {len(options.scenarios)} scenarios x {len(options.methods)} '
                 f'methods, {options.duration_s:g} s each, {options.jobs} job(s) -> '
                 f'{options.out_dir}')
        runner = MatrixRunner(options, progress)
        cells = runner.run()
        passed = sum(c.passed for c in cells)
        print(f'run_matrix: {passed} of {len(cells)} cells meet every target in '
              f'{runner.settings()["wall_s"]:.0f} s; {options.out_dir / "matrix.md"}, '
              f'{options.out_dir / "matrix.png"}')
        return 0

    return run_cli(build_parser(), run, argv, distribution='validation_pkg')


if __name__ == '__main__':
    sys.exit(main())
