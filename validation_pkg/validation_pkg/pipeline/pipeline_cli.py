"""
Run the whole pipeline: sim, tracker, kinematics and recorder as processes, then score.

This is what `launch_scripts/run_pipeline` executes. The nodes talk over DDS in a domain of
their own, limited to this machine.
"""
from __future__ import annotations

import argparse
from datetime import datetime
import json
import os
from pathlib import Path
import re
import sys
import time

from common_pkg.cli import run_cli
from common_pkg.contract import DEFAULT_SCENARIO
from validation_pkg.errors import ValidationError
from validation_pkg.pipeline.graph import (DDS_PROFILE_ENV, DDS_PROFILE_FILE, parse_tracker_param,
                                           pipeline_nodes, TrackerSettings)
from validation_pkg.pipeline.monitor import PipelineMonitor, Progress
from validation_pkg.pipeline.supervisor import resolve_share_file, RunOutcome, Supervisor
from validation_pkg.scoring.score_cli import score_and_print

SIM_NODE = 'sim_node'


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    parser = argparse.ArgumentParser(
        prog='run_pipeline',
        description='Simulate the dVRK, track the instrument, record an MCAP bag, score it '
                    "and print the paper's Table III beside ours.")
    parser.add_argument('--scenario', default=DEFAULT_SCENARIO,
                        help='scenario name (from share/sim_pkg/scenarios) or YAML path '
                             f'(default: {DEFAULT_SCENARIO})')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help="sim time to run in seconds (default: the scenario's duration)")
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='output folder, must not hold a bag yet '
                             '(default: a new folder under runs/)')
    parser.add_argument('--runs-root', type=Path, default=Path('runs'),
                        help='where the default output folders are made (default: ./runs)')
    parser.add_argument('--seed', type=int, default=None,
                        help="simulator seed (default: the scenario's seed)")
    parser.add_argument('--real-time-factor', type=float, default=None, metavar='F',
                        help='cap of sim time over wall time (default 1.0); 0 runs the '
                             'simulator as fast as it can')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID for the run (default: one derived from the '
                             'process id, in 10..99)')
    parser.add_argument('--timeout', type=float, default=None, metavar='S',
                        help='fail when the run takes longer than this wall time')
    parser.add_argument('--respawn', action='append', default=[], metavar='NODE',
                        choices=['tracker_node', 'kinematics_node'],
                        help='restart this node if it dies during the run (repeatable); the '
                             'frames it missed are scored as lost')
    parser.add_argument('--no-score', action='store_true', help='record only, do not score')
    parser.add_argument('--quiet', action='store_true', help='no progress line')
    add_tracker_arguments(parser)
    return parser


def add_tracker_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the tracker settings: method, params file, single overrides."""
    group = parser.add_argument_group(
        'tracker settings', "applied above the HSV range derived from the scenario's band "
        'colour, in this order: --tracker-params, --tracker-param, --method; checked against '
        "tracker_node's parameters before anything starts")
    group.add_argument('--method', choices=('fast', 'paper'), default=None,
                       help="the tracker's method (default: the params' method, fast)")
    group.add_argument('--tracker-params', metavar='FILE', default=None,
                       help='a ROS 2 params file of tracker_node (/**: ros__parameters:)')
    group.add_argument('--tracker-param', action='append', default=[], metavar='NAME=VALUE',
                       help='one tracker parameter, the value read as a YAML scalar '
                            '(repeatable), e.g. --tracker-param band_s_min=120')


def tracker_settings(args: argparse.Namespace) -> TrackerSettings:
    """
    Return the tracker settings of the parsed arguments.

    :raises PipelineError: a --tracker-param that is not NAME=VALUE or names no parameter.
    """
    overrides = dict(parse_tracker_param(text) for text in args.tracker_param)
    return TrackerSettings(method=args.method, params_file=args.tracker_params,
                           overrides=overrides)


def default_out_dir(runs_root: Path, scenario: str) -> Path:
    """Return a new, unused folder under runs_root named after the time and scenario."""
    stem = f'{datetime.now():%Y%m%d-%H%M%S}_{Path(scenario).stem}'
    out = runs_root / stem
    n = 1
    while out.exists():
        n += 1
        out = runs_root / f'{stem}_{n}'
    return out


def child_env(domain_id: int) -> dict[str, str]:
    """Return the environment of the nodes: own domain, discovery on this machine only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('MUJOCO_GL', 'egl')
    env['PYTHONUNBUFFERED'] = '1'
    # Camera images need Fast DDS shared memory larger than its default (see the profile).
    env.setdefault(DDS_PROFILE_ENV, str(resolve_share_file(DDS_PROFILE_FILE)))
    # The nodes log with colours only to a terminal; their output goes to files here.
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    return env


def _node_values(diagnostics: dict[str, dict[str, str]], node: str) -> dict[str, str]:
    """Return the values of a node's latest diagnostics status (empty until it reported)."""
    return next((values for name, values in diagnostics.items() if name.startswith(node)), {})


def _diag_value(diagnostics: dict[str, dict[str, str]], node: str, key: str) -> str:
    """Return a value of a node's diagnostics ('?' until it reported it)."""
    return next((values[key] for name, values in diagnostics.items()
                 if name.startswith(node) and key in values), '?')


def _progress_line(monitor: PipelineMonitor, start: float) -> str:
    p = monitor.progress()
    diag = p.diagnostics or {}
    frames = _diag_value(diag, SIM_NODE, 'frames_published')
    lost = _diag_value(diag, 'tracker_node', 'lost')
    dropped = _diag_value(diag, 'tracker_node', 'dropped')
    return (f'sim {p.sim_time_s:6.2f} s | wall {time.monotonic() - start:6.1f} s | '
            f'frames {frames} | tracked {p.estimates} | lost {lost} | dropped {dropped} | '
            f'truth {p.truths}')


def published_frames(sim_values: dict[str, str]) -> int | None:
    """
    Return the number of frames the simulator published in all, from its diagnostics.

    With ``state`` done, ``frames_published`` is final. Still ``running`` in its last status
    (its run ended between two statuses): it is asked only after the simulator exited by
    itself with code 0, which it does once it has published ``frames_total``; that is an upper
    bound in any case (after an outside signal the wait ends by the quiet rule of `Settle`).
    None when the values are missing or not numbers.
    """
    key = 'frames_published' if sim_values.get('state') == 'done' else 'frames_total'
    try:
        return int(sim_values[key])
    except (KeyError, ValueError):
        return None


class Settle:
    """Decide when the consumers have handled every frame the simulator published."""

    def __init__(self, monitor: PipelineMonitor, sim_log: Path, quiet_s: float = 2.0) -> None:
        self._monitor = monitor
        self._sim_log = sim_log
        self._quiet_s = quiet_s
        self._last: tuple[int, int] | None = None
        self._since = time.monotonic()

    def published(self, progress: Progress | None = None) -> int | None:
        """Return the frame count the simulator published, if it said so."""
        p = progress if progress is not None else self._monitor.progress()
        sim_values = _node_values(p.diagnostics or {}, SIM_NODE)
        if sim_values:
            return published_frames(sim_values)
        # Fallback only: no /diagnostics of the simulator ever reached the monitor (it is
        # published at 1 Hz, so a run shorter than that may end before the first one); then
        # the simulator's last log line 'published N frames ... done' says it.
        try:
            found = re.findall(r'published (\d+) frames', self._sim_log.read_text())
        except OSError:
            return None
        return int(found[-1]) if found else None

    def __call__(self) -> bool:
        """Return True once every published frame has a truth and an estimate, or all is quiet."""
        p = self._monitor.progress()
        published = self.published(p)
        lost = _diag_value(p.diagnostics or {}, 'tracker_node', 'lost')
        lost_n = int(float(lost)) if lost != '?' else 0
        if published is not None and p.truths >= published and \
                p.estimates + lost_n >= published:
            return True
        now = (p.truths, p.estimates)
        if now != self._last:
            self._last, self._since = now, time.monotonic()
        return time.monotonic() - self._since >= self._quiet_s


def report_failure(sup: Supervisor, outcome: RunOutcome) -> None:
    """Say which node failed and why, with its last log lines."""
    print(f'run_pipeline: {outcome.failure}', file=sys.stderr)
    if outcome.failed_node and outcome.failed_node in {n.name for n in sup.nodes}:
        node = sup.node(outcome.failed_node)
        print(f'--- last lines of {node.log_path} ---', file=sys.stderr)
        for line in node.tail():
            print('  ' + line.rstrip(), file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    """Run the pipeline as the arguments say; return the exit code."""
    out_dir = args.out if args.out is not None else default_out_dir(args.runs_root,
                                                                    args.scenario)
    bag_dir = out_dir / 'bag'
    if bag_dir.exists():
        raise ValidationError(f'{bag_dir} exists already: choose another --out')
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValidationError(f'cannot create the output folder {out_dir}: '
                              f'{err.strerror or err}') from None
    domain_id = args.domain_id if args.domain_id is not None else 10 + os.getpid() % 90
    env = child_env(domain_id)
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ[DDS_PROFILE_ENV] = env[DDS_PROFILE_ENV]

    # The same node table as the launch file: the tracker's hue window follows the scenario.
    specs = pipeline_nodes(scenario=args.scenario, duration_s=args.duration,
                           bag_dir=bag_dir.resolve(), seed=args.seed,
                           real_time_factor=args.real_time_factor,
                           tracker=tracker_settings(args))
    sup = Supervisor(specs, out_dir / 'logs', env, respawn=args.respawn)
    print(f'run_pipeline: scenario {args.scenario}, output {out_dir}, domain {domain_id}',
          file=sys.stderr)
    monitor = PipelineMonitor(domain_id)
    start = time.monotonic()
    tty = sys.stderr.isatty()

    def progress() -> None:
        if args.quiet:
            return
        line = _progress_line(monitor, start)
        print(('\r' + line) if tty else line, end='' if tty else '\n', file=sys.stderr,
              flush=True)

    try:
        outcome = sup.run(ready=monitor.missing, progress=progress,
                          run_timeout_s=args.timeout,
                          settled=Settle(monitor, sup.node(SIM_NODE).log_path))
    finally:
        if tty and not args.quiet:
            print(file=sys.stderr)
        monitor.close()
    summary = {'outcome': {'completed': outcome.completed, 'interrupted': outcome.interrupted,
                           'failed_node': outcome.failed_node, 'failure': outcome.failure,
                           'exit_codes': outcome.exit_codes, 'killed': outcome.killed,
                           'restarts': outcome.restarts,
                           'wall_time_s': outcome.wall_time_s}}
    (out_dir / 'run.json').write_text(json.dumps(summary, indent=2) + '\n')
    for name, count in outcome.restarts.items():
        print(f'run_pipeline: {name} died and was restarted {count} time(s); see '
              f'{sup.node(name).log_path}', file=sys.stderr)
    if outcome.killed:
        print(f'run_pipeline: had to kill {", ".join(outcome.killed)} (did not stop on SIGINT)',
              file=sys.stderr)
    if outcome.interrupted:
        print(f'run_pipeline: interrupted; the bag is kept in {bag_dir}', file=sys.stderr)
        return 130
    if not outcome.completed:
        report_failure(sup, outcome)
        return 1
    print(f'run_pipeline: run finished in {outcome.wall_time_s:.1f} s; bag {bag_dir}',
          file=sys.stderr)
    if args.no_score:
        return 0 if outcome.clean else 1
    score_and_print(bag_dir, out_dir)
    return 0 if outcome.clean else 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of run_pipeline."""
    return run_cli(build_parser(), run, argv, distribution='validation_pkg')


if __name__ == '__main__':
    sys.exit(main())
