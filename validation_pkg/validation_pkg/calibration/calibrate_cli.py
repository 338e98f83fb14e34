"""calibrate_tracker: fit the paper's calibration quadratics and working depth on a recording."""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import sys

from common_pkg.cli import run_cli
from common_pkg.output_files import check_output
import numpy as np
from validation_pkg.calibration.fit import format_residuals, write_calibration_file
from validation_pkg.calibration.from_bag import calibrate_from_bag, CALIBRATION_SOURCES
from validation_pkg.errors import CalibrationFitError, ValidationError


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = argparse.ArgumentParser(
        prog='calibrate_tracker',
        description="Fit, by least squares on a recording, the paper's SP->GP quadratics "
                    '(eq. 7-8), its rotation quadratic (eq. 24) and the working depth of the '
                    "pinhole projection; write the tracker's calibration YAML and print the "
                    'fit residuals.')
    p.add_argument('bag', help='bag directory (metadata.yaml + .mcap) or an .mcap file')
    p.add_argument('--out', required=True, metavar='FILE',
                   help='calibration YAML to write (the tracker default is '
                        'tracker_pkg/config/paper_calibration.yaml)')
    p.add_argument('--source', choices=CALIBRATION_SOURCES, default='auto',
                   help="image positions to fit from: the tracker's estimates, the truth "
                        'projected through K, or auto (estimates when present)')
    p.add_argument('--match-tolerance-ms', type=float, default=0.0, metavar='MS',
                   help='nearest-stamp pairing within MS (default 0: exact stamps)')
    p.add_argument('--force', action='store_true',
                   help='replace an existing --out file (never the recording itself)')
    return p


def recording_inputs(bag: str) -> list[Path]:
    """Return what a recording argument reads: the path, and its bag folder for an .mcap."""
    path = Path(bag)
    if path.is_file() and (path.parent / 'metadata.yaml').is_file():
        return [path, path.parent]
    return [path]


def _write_atomic(out: Path, fit: object, bag: str) -> None:
    """Write the calibration to a temporary file beside out, then rename it over out."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CalibrationFitError(f'{out}: cannot write calibration file: '
                                  f'{err.strerror or err} ({err.filename})') from None
    tmp = out.with_name(f'.{out.name}.{os.getpid()}.tmp')
    try:
        write_calibration_file(tmp, fit, bag)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()


def _run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.match_tolerance_ms) and args.match_tolerance_ms >= 0):
        raise ValidationError(f'--match-tolerance-ms must be a finite number >= 0, got '
                              f'{args.match_tolerance_ms}')
    out = check_output(args.out, inputs=recording_inputs(args.bag), force=args.force)
    # Absurd but finite values overflow into inf and NaN, which the fit refuses with its
    # own message: numpy's warnings about it would only clutter stderr.
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        fit = calibrate_from_bag(args.bag, args.source, args.match_tolerance_ms)
    _write_atomic(out, fit, args.bag)
    for warning in fit.warnings:
        print(f'calibrate_tracker: warning: {warning}', file=sys.stderr)
    print(format_residuals(fit))
    print(f'wrote {args.out}')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run calibrate_tracker; return the exit code."""
    return run_cli(build_parser(), _run, argv, distribution='validation_pkg')


if __name__ == '__main__':
    sys.exit(main())
