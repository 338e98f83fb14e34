"""retrack_bag IN_BAG OUT_BAG: re-track a recording's images offline (thin CLI)."""
from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from common_pkg.cli import run_cli
from common_pkg.contract import (CAMERA_INFO_TOPIC, IMAGE_COMPRESSED_TOPIC, IMAGE_TOPIC, PSM,
                                 TRACKER_POSE_TOPIC)
from common_pkg.output_files import atomic_bag_dir, bag_inputs, check_output_bag
from common_pkg.params import unknown_names_message
# Measured: these two make `retrack_bag --help` take 0.25 s instead of 0.08 s (numpy, OpenCV
# and the bag reader load). Kept at the top: still instant to a person, and a run takes seconds.
from tracker_pkg.node_config import load_params_file, node_config_from_values, PARAMETERS_BY_NAME
from tracker_pkg.retrack import retrack_bag, RetrackOptions

PROG = 'retrack_bag'


class _ProgressBar:
    """A one-line progress bar on stderr (only when stderr is a terminal, unless forced)."""

    def __init__(self, label: str, enabled: bool) -> None:
        """Start the clock; draw nothing unless enabled."""
        self.label = label
        self.enabled = enabled
        self.start = time.perf_counter()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        """Redraw the bar for `done` of `total` frames."""
        if not self.enabled:
            return
        frac = done / total if total else 1.0
        width = 30
        bar = '#' * int(frac * width) + '-' * (width - int(frac * width))
        rate = done / max(time.perf_counter() - self.start, 1e-9)
        sys.stderr.write(f'\r{self.label} [{bar}] {done}/{total} {rate:6.0f} frames/s')
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        """End the bar's line, if one was drawn."""
        if self.shown:
            sys.stderr.write('\n')


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of retrack_bag."""
    p = argparse.ArgumentParser(
        prog=PROG,
        description='Run the tracker over the images of a recording (no ROS graph) and write '
                    'a new bag with the camera info, the other topics copied through (truth, '
                    'joint states) and fresh estimates: the pose topic, the filtered pose with '
                    'covariance and the per-frame status, as tracker_node publishes them.')
    p.add_argument('in_bag', metavar='IN_BAG', help='input bag directory (or .mcap file)')
    p.add_argument('out_bag', metavar='OUT_BAG',
                   help='output bag directory: new (written beside it, then renamed into '
                        'place), never the input or inside it')
    p.add_argument('--force', action='store_true',
                   help='replace an existing OUT_BAG (only a bag folder, never the input)')
    p.add_argument('--params-file',
                   help="tracker_node's ROS 2 params file (defaults: the values of "
                        'share/tracker_pkg/config/tracker_node.yaml); unknown names are '
                        'named in a warning and ignored')
    p.add_argument('--method', choices=('fast', 'paper'), help='override the method')
    p.add_argument('--projection', choices=('pinhole', 'paper'),
                   help='override the projection')
    p.add_argument('--calibration-file', help='calibration YAML (depth_m, paper coefficients)')
    p.add_argument('--smoother', action='store_true',
                   help='write the forward-backward (RTS) smoothed filter estimates on the '
                        'filtered pose and status topics (the pose topic stays the forward '
                        "pass's)")
    p.add_argument('--copy-images', action='store_true',
                   help='copy the images too (the output is then as large as the input)')
    p.add_argument('--image-topic', default=None,
                   help=f'the images to track, sensor_msgs/Image or CompressedImage (JPEG, '
                        f'PNG) (default: {IMAGE_TOPIC} when the bag has raw images, else '
                        f'{IMAGE_COMPRESSED_TOPIC})')
    p.add_argument('--camera-info-topic', default=CAMERA_INFO_TOPIC)
    p.add_argument('--pose-topic', default=TRACKER_POSE_TOPIC)
    p.add_argument('--no-progress', action='store_true',
                   help='no progress bar (it is shown only when stderr is a terminal)')
    return p


def _warn(text: str) -> None:
    print(f'{PROG}: warning: {text}', file=sys.stderr)


def _params(args: argparse.Namespace) -> dict[str, Any]:
    """Return the params file's values (unknown names dropped with a warning) and options."""
    values = load_params_file(args.params_file) if args.params_file else {}
    unknown = sorted(n for n in values if n not in PARAMETERS_BY_NAME)
    if unknown:
        # The nodes' policy: a misspelt name is named in a warning, not an error.
        _warn(unknown_names_message(unknown, PARAMETERS_BY_NAME))
        values = {k: v for k, v in values.items() if k in PARAMETERS_BY_NAME}
    for key in ('method', 'projection', 'calibration_file'):
        value = getattr(args, key)
        if value is not None:
            values[key] = value
    return values


def _run(args: argparse.Namespace) -> int:
    node_cfg = node_config_from_values(_params(args))
    options = RetrackOptions(image_topic=args.image_topic,
                             camera_info_topic=args.camera_info_topic,
                             pose_topic=args.pose_topic, frame_id=node_cfg.frame_id,
                             copy_images=args.copy_images, smoother=args.smoother,
                             estimator=node_cfg.estimator,
                             # Another instrument list than PSM1 alone: each its own topics.
                             instruments=(node_cfg.instruments
                                          if [i.name for i in node_cfg.instruments] != [PSM]
                                          else ()))
    check_output_bag(args.out_bag, inputs=bag_inputs(args.in_bag), force=args.force)
    bar = _ProgressBar(PROG, enabled=not args.no_progress and sys.stderr.isatty())
    try:
        # A kill or an error mid-way leaves no half bag under OUT_BAG's name.
        with atomic_bag_dir(args.out_bag) as partial_bag:
            stats = retrack_bag(args.in_bag, str(partial_bag), node_cfg.tracker, options, bar)
    finally:
        bar.close()
    for warning in stats.warnings:
        _warn(warning)
    print(f'{PROG}: {stats.images} images, {stats.estimates} estimates '
          f'({stats.predicted} predicted), {stats.lost} lost, {stats.bad_images} bad images, '
          f'{stats.copied} messages copied; '
          f'{stats.frames_per_s:.0f} frames/s -> {args.out_bag} (images of {stats.image_topic})')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run retrack_bag; exit code 1 with one line on stderr on a known error, 130 on Ctrl-C."""
    return run_cli(build_parser(), _run, argv, distribution='tracker_pkg')


if __name__ == '__main__':
    sys.exit(main())
