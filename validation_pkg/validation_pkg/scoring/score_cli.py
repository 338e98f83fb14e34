"""score_bag: score a recording against its ground truth (Table III, errors, plots)."""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys

from common_pkg import contract
from common_pkg.cli import run_cli
from common_pkg.output_files import bag_inputs, check_output_dir, check_outputs
import numpy as np
from validation_pkg.errors import ValidationError
from validation_pkg.scoring.bag_input import Topics
from validation_pkg.scoring.evaluate import ScoreOptions
from validation_pkg.scoring.metrics import DerivativeOptions
from validation_pkg.scoring.report import json_ready
from validation_pkg.scoring.score import score_bag

# What score_bag writes into --out: these two and the plots, PNG files whose set depends on
# the recording (a test keeps every file written one of these).
SCORE_FILES = ('score.json', 'report.md')
PLOT_PATTERN = '*.png'


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = argparse.ArgumentParser(
        prog='score_bag',
        description='Score the tracker against the ground truth in a recording: R^2 as the '
                    "paper's eq. 33 (Table III), velocity and acceleration R^2, errors in px, "
                    'mm and degrees, frames and latency. Writes score.json, report.md and '
                    'plots into --out.')
    p.add_argument('bag', help='bag directory (metadata.yaml + .mcap) or an .mcap file')
    p.add_argument('--out', metavar='DIR', help='output folder (default: print only)')
    p.add_argument('--match-tolerance-ms', type=float, default=0.0, metavar='MS',
                   help='pair each estimate with the nearest truth stamp within MS '
                        '(default 0: exact stamps)')
    p.add_argument('--smooth-window', type=int, default=0, metavar='N',
                   help='Savitzky-Golay window (odd, >= 3) for velocity and acceleration '
                        '(default 0: central differences)')
    p.add_argument('--smooth-order', type=int, default=2, metavar='P',
                   help='Savitzky-Golay polynomial order (default 2)')
    p.add_argument('--gap-factor', type=float, default=2.5, metavar='F',
                   help='a step over F times the median frame period is a gap (default 2.5: '
                        'one lost frame is bridged, two are a gap)')
    p.add_argument('--calibration', metavar='FILE',
                   help="calibration YAML for the paper's chain (default: fitted on the bag)")
    p.add_argument('--no-plots', action='store_true', help='do not write the PNG plots')
    p.add_argument('--truth-topic', default=contract.TRUTH_MARKER_POSE_TOPIC)
    p.add_argument('--estimate-topic', default=contract.TRACKER_POSE_TOPIC)
    p.add_argument('--camera-info-topic', default=contract.CAMERA_INFO_TOPIC)
    p.add_argument('--image-topic', default=contract.IMAGE_TOPIC)
    p.add_argument('--json', action='store_true', help='print score.json to stdout as well')
    p.add_argument('--force', action='store_true',
                   help='replace the score files already in --out (never the recording)')
    return p


def score_and_print(bag: str | Path, out_dir: str | Path | None,
                    options: ScoreOptions | None = None, topics: Topics | None = None,
                    print_json: bool = False) -> int:
    """
    Score a bag, print the warnings (stderr) and Table III (stdout); return the exit code.

    A known error becomes one line on stderr and exit code 1 (what run_pipeline calls).
    """
    try:
        result = score_bag(bag, out_dir, options or ScoreOptions(), topics or Topics())
    except ValidationError as exc:
        print(f'score_bag: error: {exc}', file=sys.stderr)
        return 1
    for warning in result.warnings:
        print(f'score_bag: warning: {warning}', file=sys.stderr)
    print(result.table3())
    if print_json:
        print(json.dumps(json_ready(result.scores), indent=2))
    if result.out_dir is not None:
        print(f'wrote {", ".join(str(f.name) for f in result.files)} to {result.out_dir}')
    return 0


def _options(args: argparse.Namespace) -> tuple[ScoreOptions, Topics]:
    """Return the score options and topics of the command line, checked."""
    if args.smooth_window and (args.smooth_window < 3 or args.smooth_window % 2 == 0):
        raise ValidationError(f'--smooth-window must be odd and >= 3, got {args.smooth_window}')
    if args.smooth_window and not 1 <= args.smooth_order < args.smooth_window:
        raise ValidationError(f'--smooth-order must be in [1, window), got {args.smooth_order}')
    if not (math.isfinite(args.match_tolerance_ms) and args.match_tolerance_ms >= 0):
        raise ValidationError(f'--match-tolerance-ms must be a finite number >= 0, got '
                              f'{args.match_tolerance_ms}')
    if not (math.isfinite(args.gap_factor) and args.gap_factor > 1.0):
        raise ValidationError(f'--gap-factor must be a finite number > 1, got {args.gap_factor}')
    options = ScoreOptions(
        match_tolerance_ms=args.match_tolerance_ms,
        derivatives=DerivativeOptions(args.smooth_window, args.smooth_order, args.gap_factor),
        calibration_file=args.calibration, plots=not args.no_plots)
    topics = Topics(image=args.image_topic, camera_info=args.camera_info_topic,
                    truth=args.truth_topic, estimate=args.estimate_topic)
    return options, topics


def _run(args: argparse.Namespace) -> int:
    options, topics = _options(args)
    if args.out is not None:
        inputs = bag_inputs(args.bag) + ([Path(args.calibration)] if args.calibration else [])
        check_output_dir(args.out, inputs=inputs)
        out = Path(args.out)
        plots = [] if args.no_plots else sorted(out.glob(PLOT_PATTERN))
        check_outputs([out / name for name in SCORE_FILES] + plots, inputs, args.force)
    # Absurd but finite values (a position of 1e300 m) overflow into inf and NaN, which the
    # scores report as n/a: numpy's warnings about it would only clutter stderr.
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        return score_and_print(args.bag, args.out, options, topics, args.json)


def main(argv: list[str] | None = None) -> int:
    """Run score_bag; return the exit code."""
    return run_cli(build_parser(), _run, argv, distribution='validation_pkg')


if __name__ == '__main__':
    sys.exit(main())
