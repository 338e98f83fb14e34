"""Command line of paper_table1: the paper's Table I (contour area against zoom distance)."""
from __future__ import annotations

import argparse
from pathlib import Path
import sys

from common_pkg import contract
from common_pkg.cli import run_cli
from common_pkg.output_files import check_outputs
from validation_pkg.errors import ValidationError
from validation_pkg.experiments.table1 import (check_insertions, DEFAULT_INSERTIONS_M, make_table1,
                                               TABLE1_FILES, table1_markdown, write_table1)

KERNEL_RANGE = (1, 31)
ITERATIONS_RANGE = (1, 100)


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    parser = argparse.ArgumentParser(
        prog='paper_table1',
        description='Render the instrument at several zoom distances (ECM insertion), measure '
                    "the band's contour area raw, after erosion and after dilation, beside "
                    "the constant V-RBR area and the paper's Table I.")
    parser.add_argument('--out', type=Path, default=Path('.'), metavar='DIR',
                        help='folder for table1.md and table1.csv (default: .)')
    parser.add_argument('--insertions', type=float, nargs='+', default=list(DEFAULT_INSERTIONS_M),
                        metavar='M', help='ECM insertion values in metres, 0..0.255 '
                        f'(default: {" ".join(str(v) for v in DEFAULT_INSERTIONS_M)})')
    parser.add_argument('--kernel', type=int, default=3, metavar='PX',
                        help='erosion / dilation kernel side in pixels, '
                        f'{KERNEL_RANGE[0]}..{KERNEL_RANGE[1]} (default: 3)')
    parser.add_argument('--iterations', type=int, default=1,
                        help='erosion / dilation iterations, '
                        f'{ITERATIONS_RANGE[0]}..{ITERATIONS_RANGE[1]} (default: 1)')
    parser.add_argument('--scenario', default=contract.DEFAULT_SCENARIO,
                        help='scenario for the scene and the instrument pose (default: '
                             f'{contract.DEFAULT_SCENARIO})')
    parser.add_argument('--jpeg-quality', type=int, default=None, metavar='Q',
                        help='measure each frame after a JPEG round trip at quality Q '
                             '(1..100), as the compressed image transport delivers it '
                             '(default: the raw frames)')
    parser.add_argument('--force', action='store_true',
                        help='replace an existing table1.md and table1.csv in --out')
    return parser


def _run(args: argparse.Namespace) -> int:
    # Bounded like the tracker's morph_kernel_px: a huge kernel or iteration count only makes
    # OpenCV allocate without end (100000 iterations asked it for 40 GB).
    bounded = [('--kernel', args.kernel, KERNEL_RANGE),
               ('--iterations', args.iterations, ITERATIONS_RANGE)]
    if args.jpeg_quality is not None:
        bounded.append(('--jpeg-quality', args.jpeg_quality, (1, 100)))
    for option, value, (lo, hi) in bounded:
        if not lo <= value <= hi:
            raise ValidationError(f'{option} {value} is out of range {lo}..{hi}')
    blocker = next((p for p in reversed([args.out, *args.out.parents])
                    if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        raise ValidationError(f'cannot write to {args.out}: {blocker} is not a directory')
    check_insertions(args.insertions)
    # Before the rendering: a refused output must not cost the minutes of the renders.
    scenario_file = Path(args.scenario)
    check_outputs([args.out / name for name in TABLE1_FILES],
                  inputs=[scenario_file] if scenario_file.is_file() else [], force=args.force,
                  option='--out')
    rendering = [False]

    def progress(done: int, total: int) -> None:
        rendering[0] = True
        print(f'\rpaper_table1: rendered {done}/{total} distances', end='', file=sys.stderr,
              flush=True)

    try:
        rows = make_table1(args.insertions, args.kernel, args.iterations, args.scenario,
                           progress=progress, jpeg_quality=args.jpeg_quality)
    finally:
        if rendering[0]:
            print(file=sys.stderr)  # end the progress line, also before an error
    md, csv_path = write_table1(rows, args.out)
    print(table1_markdown(rows), end='')
    print(f'paper_table1: wrote {md} and {csv_path}', file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of paper_table1."""
    return run_cli(build_parser(), _run, argv, distribution='validation_pkg')


if __name__ == '__main__':
    sys.exit(main())
