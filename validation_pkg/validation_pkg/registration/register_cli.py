"""register_camera: T_cam_rcm from a recording's tracked marker and PSM joint states."""
from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

from common_pkg import contract
from common_pkg.cli import run_cli
from common_pkg.output_files import (atomic_bag_dir, bag_inputs, check_output, check_output_bag,
                                     check_outputs)
import numpy as np
from validation_pkg.errors import ValidationError
from validation_pkg.registration.from_bag import (arm_of_topic, BagRegistration, register_bag,
                                                  RegistrationTopics)
from validation_pkg.registration.plots import PATH_PLOT, RESIDUAL_PLOT, write_plots
from validation_pkg.registration.registration_file import (DVRK_REFERENCE_FRAME, Registration,
                                                           rounded, utc_now_iso, write_dvrk_json,
                                                           write_registration)
from validation_pkg.registration.solver import SolverOptions, transform_error
from validation_pkg.truth.model import TruthModel
from validation_pkg.truth.offline import write_truth_bag

PROG = 'register_camera'


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of register_camera."""
    d = SolverOptions()
    p = argparse.ArgumentParser(
        prog=PROG,
        description='Estimate the transform from the PSM remote-centre frame (PSM1_rcm) to the '
                    "camera's optical frame from a recording with the tracker's estimates "
                    '(retrack_bag first if it has none) and the PSM joint states: robust PnP '
                    '(RANSAC), then least squares on the reprojection error. Writes the '
                    "project's registration YAML, optionally the dVRK console's base-frame "
                    'JSON, the plots and a copy of the bag with the truth from the '
                    'registration.')
    p.add_argument('bag', metavar='BAG', help='bag directory (metadata.yaml + .mcap) or .mcap')
    p.add_argument('--out', metavar='FILE', required=True, help='registration YAML to write')
    p.add_argument('--dvrk-json', metavar='FILE',
                   help="also write the dVRK console's base-frame JSON of the PSM (camera in "
                        "the dVRK's x-left, y-up convention; docs/registration.md)")
    p.add_argument('--dvrk-reference-frame', default=DVRK_REFERENCE_FRAME, metavar='NAME',
                   help='reference-frame name in the dVRK JSON (default %(default)s)')
    p.add_argument('--plots', metavar='DIR', help='write the residual and image-path plots')
    p.add_argument('--truth-bag', metavar='OUT_BAG',
                   help='write a copy of BAG with the truth poses from the registration')
    p.add_argument('--model', metavar='FILE', default='',
                   help='MJCF model (default: the scene of sim_pkg)')
    p.add_argument('--estimate-topic', default=contract.TRACKER_POSE_TOPIC)
    p.add_argument('--psm-topic', default=contract.PSM_JS_TOPIC,
                   help='PSM joint states (default %(default)s; /PSM1/setpoint_js also works)')
    p.add_argument('--ecm-topic', default=contract.ECM_JS_TOPIC,
                   help='ECM joint states, only to compare with the ECM chain when recorded')
    p.add_argument('--camera-info-topic', default=contract.CAMERA_INFO_TOPIC)
    p.add_argument('--match-tolerance-ms', type=float, default=5.0, metavar='MS',
                   help='largest stamp difference of an estimate and its joint state '
                        '(default %(default)s)')
    p.add_argument('--ransac-threshold-px', type=float, default=d.ransac_threshold_px,
                   metavar='PX', help='inlier threshold of RANSAC (default %(default)s)')
    p.add_argument('--max-frames', type=int, default=d.max_frames, metavar='N',
                   help='frames selected for the solution, spread in 3D (default %(default)s)')
    p.add_argument('--max-condition', type=float, default=d.max_condition, metavar='C',
                   help='refuse a solution less well conditioned (default %(default)s)')
    p.add_argument('--fit-3d', action='store_true',
                   help="also fit the estimates' 3D positions (Kabsch-Umeyama); meaningful "
                        'for estimates with a measured depth (stereo)')
    p.add_argument('--force', action='store_true',
                   help='replace existing output files (and a --truth-bag bag), never an input')
    return p


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before the solve, an output that is an input or exists (without --force)."""
    inputs = bag_inputs(args.bag) + ([Path(args.model)] if args.model else [])
    files = [('--out', args.out), ('--dvrk-json', args.dvrk_json)]
    for option, path in files:
        if path:
            check_output(path, inputs, args.force, option)
    if args.out and args.dvrk_json and Path(args.out).resolve() == Path(args.dvrk_json).resolve():
        raise ValidationError('--out and --dvrk-json are the same file')
    if args.plots:
        check_outputs([Path(args.plots) / n for n in (RESIDUAL_PLOT, PATH_PLOT)], inputs,
                      args.force, '--plots')
    if args.truth_bag:
        check_output_bag(args.truth_bag, inputs, args.force, '--truth-bag')


def _stats(reg: BagRegistration, bag: str) -> dict:
    s, d = reg.solution, reg.data
    used = s.residual_px[s.inliers]
    matched = s.residual_px[np.isfinite(s.residual_px)]
    stats: dict = {
        'reprojection_rmse_px': rounded(s.reprojection_rmse_px),
        'residual_px': {
            'used': {'median': rounded(float(np.median(used))),
                     'p95': rounded(float(np.percentile(used, 95))),
                     'max': rounded(float(used.max()))},
            'all_matched': {'median': rounded(float(np.median(matched))),
                            'p95': rounded(float(np.percentile(matched, 95))),
                            'max': rounded(float(matched.max()))},
        },
        'frames_used': int(len(s.inliers)),
        'frames_selected': int(len(s.selected)),
        'frames_matched': int(len(d.t_ns)),
        'outliers_rejected': int(len(s.selected) - len(s.inliers)),
        'condition_number': rounded(s.condition_number, 3),
        'path_extent_mm': [rounded(v * 1e3, 3) for v in s.geometry.sigma_m],
        'camera_matrix': [[float(v) for v in row] for row in d.k_matrix],
        'created_utc': utc_now_iso(),
        'source_bag': str(Path(bag).resolve()),
    }
    diff = reg.ecm_difference()
    if diff is not None:
        stats['ecm_chain_difference'] = {'translation_mm': rounded(diff[0] * 1e3),
                                         'rotation_deg': rounded(diff[1])}
    if reg.fit_3d_T_cam_rcm is not None:
        dt, dr = transform_error(reg.fit_3d_T_cam_rcm, s.T_cam_rcm)
        stats['fit_3d'] = {'matrix': [[float(v) for v in row] for row in reg.fit_3d_T_cam_rcm],
                           'difference_from_pnp': {'translation_mm': rounded(dt * 1e3),
                                                   'rotation_deg': rounded(dr)}}
    return stats


def _say(text: str) -> None:
    print(f'{PROG}: {text}', file=sys.stderr, flush=True)


def _run(args: argparse.Namespace) -> int:
    _check_outputs(args)
    topics = RegistrationTopics(camera_info=args.camera_info_topic,
                                estimate=args.estimate_topic, psm_js=args.psm_topic,
                                ecm_js=args.ecm_topic)
    options = SolverOptions(ransac_threshold_px=args.ransac_threshold_px,
                            max_frames=args.max_frames, max_condition=args.max_condition)
    _say(f'reading {args.bag}')
    reg = register_bag(args.bag, args.model or None, topics, options,
                       args.match_tolerance_ms, args.fit_3d)
    for w in reg.data.warnings:
        _say(f'warning: {w}')
    result = Registration(T_cam_rcm=reg.solution.T_cam_rcm, stats=_stats(reg, args.bag))
    write_registration(args.out, result)
    s = reg.solution
    t_mm = s.T_cam_rcm[:3, 3] * 1e3
    print(f'T_cam_rcm translation (mm): {t_mm[0]:.2f} {t_mm[1]:.2f} {t_mm[2]:.2f}')
    print(f'reprojection RMSE {s.reprojection_rmse_px:.3f} px over {len(s.inliers)} frames '
          f'({len(s.selected) - len(s.inliers)} outliers of {len(s.selected)} selected, '
          f'{len(reg.data.t_ns)} matched); condition number {s.condition_number:.1f}')
    diff = reg.ecm_difference()
    if diff is not None and math.isfinite(diff[0]):
        print(f'against the ECM chain of the recording: {diff[0] * 1e3:.3f} mm, '
              f'{diff[1]:.3f} deg')
    print(f'wrote {args.out}')
    if args.dvrk_json:
        write_dvrk_json(args.dvrk_json, result, args.dvrk_reference_frame)
        print(f'wrote {args.dvrk_json}')
    if args.plots:
        for path in write_plots(reg, args.plots):
            print(f'wrote {path}')
    if args.truth_bag:
        _say(f'writing the truth from the registration into {args.truth_bag}')
        model = TruthModel(args.model or None, psm_prefix=arm_of_topic(topics.psm_js))
        with atomic_bag_dir(args.truth_bag) as partial_bag:
            stats = write_truth_bag(args.bag, partial_bag, s.T_cam_rcm, model, args.psm_topic)
        print(f'wrote {args.truth_bag} ({stats.truths} truth poses, {stats.rejected} joint '
              'states rejected)')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run register_camera; exit 1 with one line on a known error."""
    return run_cli(build_parser(), _run, argv, distribution='validation_pkg')


if __name__ == '__main__':
    sys.exit(main())
