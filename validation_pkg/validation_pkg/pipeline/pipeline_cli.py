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
import signal
import sys
import time

from bag_pkg.errors import BagError
from bag_pkg.reader import BagReader
from common_pkg.cli import run_cli
from common_pkg.contract import (COMPRESSED_SUFFIX, DEFAULT_SCENARIO, IMAGE_COMPRESSED_TOPIC,
                                 IMAGE_TOPIC, LEFT_IMAGE_TOPIC)
from common_pkg.output_files import write_text_atomic
from sim_pkg.errors import SimError
from sim_pkg.scenario import load_scenario
from validation_pkg.errors import PipelineError, ValidationError
from validation_pkg.pipeline.dds_profile import run_profile
from validation_pkg.pipeline.graph import (DDS_PROFILE_ENV, DDS_PROFILE_FILE, parse_tracker_param,
                                           pipeline_nodes, scenario_stereo, TrackerSettings)
from validation_pkg.pipeline.monitor import (PIPELINE_NODE_NAMES, PipelineMonitor, probe_domain,
                                             Progress, ready_subscribers)
from validation_pkg.pipeline.network_run import add_network_arguments, NetworkSetup
from validation_pkg.pipeline.run_checks import (bag_state, check_arguments, check_out_dir,
                                                DEFAULT_DOMAIN_RANGE, DEFAULT_MIN_FRAMES,
                                                environment_domain, exit_code_for_signal,
                                                frames_verdict, instruments_frames_verdict)
from validation_pkg.pipeline.supervisor import (resolve_share_file, RunOutcome, StopRequested,
                                                Supervisor)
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
                        help='output folder: new or empty (--force: beside other files; '
                             'never over a bag) (default: a new folder under runs/)')
    parser.add_argument('--runs-root', type=Path, default=Path('runs'),
                        help='where the default output folders are made (default: ./runs)')
    parser.add_argument('--seed', type=int, default=None,
                        help="simulator seed (default: the scenario's seed)")
    parser.add_argument('--real-time-factor', type=float, default=None, metavar='F',
                        help='cap of sim time over wall time (default 1.0); 0 runs the '
                             'simulator as fast as it can')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID for the run (default: $ROS_DOMAIN_ID when set, '
                             'else a free one in '
                             f'{DEFAULT_DOMAIN_RANGE.start}..{DEFAULT_DOMAIN_RANGE.stop - 1}); '
                             "refused when another node publishes the pipeline's topics there")
    parser.add_argument('--timeout', type=float, default=None, metavar='S',
                        help='fail when the run takes longer than this wall time')
    parser.add_argument('--respawn', action='append', default=[], metavar='NODE',
                        choices=['tracker_node', 'kinematics_node'],
                        help='restart this node if it dies during the run (repeatable); the '
                             'frames it missed are scored as lost')
    parser.add_argument('--no-score', action='store_true', help='record only, do not score')
    parser.add_argument('--quiet', action='store_true', help='no progress line')
    add_run_control_arguments(parser)
    add_tracker_arguments(parser)
    add_network_arguments(parser)
    return parser


def add_run_control_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of how a run is judged and where it writes."""
    parser.add_argument('--min-frames', type=float, default=DEFAULT_MIN_FRAMES, metavar='F',
                        help='fail (exit 1) when fewer than this fraction of the published '
                             'frames have an estimate and a truth in the score (with '
                             f'--no-score: are in the bag) (default {DEFAULT_MIN_FRAMES}); with '
                             "several instruments: of the frames where each one's band is at "
                             'least half visible, that many with its estimate')
    parser.add_argument('--force', action='store_true',
                        help='write into an --out folder that holds other files (never over '
                             'a bag)')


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
    """Say which node failed and why (its own error line first), with its last log lines."""
    node = (sup.node(outcome.failed_node)
            if outcome.failed_node in {n.name for n in sup.nodes} else None)
    tail = node.tail() if node is not None else []
    errors = [line.strip() for line in tail if 'error' in line.lower()]
    cause = f': {errors[-1]}' if errors else ''
    print(f'run_pipeline: {outcome.failure}{cause}', file=sys.stderr)
    if node is not None:
        print(f'--- last lines of {node.log_path} ---', file=sys.stderr)
        for line in tail:
            print('  ' + line.rstrip(), file=sys.stderr)


def choose_domain(explicit: int | None, env_value: str | None,
                  ) -> tuple[int, PipelineMonitor]:
    """
    Return the run's domain and a monitor already in it.

    An explicit --domain-id, else the user's ROS_DOMAIN_ID, is kept but refused when another
    node publishes the pipeline's topics there; otherwise the first domain of the default
    range (starting at one derived from the process id) with no other node on it.

    :raises PipelineError: the chosen domain is taken, or every default one is.
    """
    wanted = explicit if explicit is not None else environment_domain(env_value)
    if wanted is not None:
        monitor, others, publishers = probe_domain(wanted)
        runs = sorted(set(others) & PIPELINE_NODE_NAMES)
        if publishers or runs:
            monitor.close()
            if publishers:
                taken = ', '.join(f'{t} ({n})' for t, n in sorted(publishers.items()))
                what = f'other nodes publish {taken}'
            else:
                # Another run still starting: its monitor or nodes are up, not yet publishing.
                what = f'another run is starting there (nodes {", ".join(runs)})'
            raise PipelineError(f'domain {wanted} is in use: {what}; '
                                'stop them or choose another --domain-id')
        return wanted, monitor
    domains = list(DEFAULT_DOMAIN_RANGE)
    first = os.getpid() % len(domains)
    for domain in domains[first:] + domains[:first]:
        monitor, others, publishers = probe_domain(domain)
        if not others and not publishers:
            return domain, monitor
        monitor.close()
    raise PipelineError(f'every domain of {domains[0]}..{domains[-1]} has nodes on it: '
                        'give a free one with --domain-id')


def scenario_image_size(scenario: str) -> tuple[int, int]:
    """Return the scenario's camera width and height in pixels."""
    try:
        camera = load_scenario(scenario).camera
    except SimError as err:
        raise PipelineError(f'scenario {scenario!r}: {err}') from None
    return camera.width, camera.height


def recorded_images(bag_dir: Path) -> int | None:
    """
    Return the camera images (raw or compressed) in a finished bag, None when unreadable.

    A stereo recording counts its left images (one per pair, as the simulator counts frames).
    """
    try:
        topics = BagReader(str(bag_dir)).topics
    except BagError:
        return None
    counted = (IMAGE_TOPIC, IMAGE_COMPRESSED_TOPIC, LEFT_IMAGE_TOPIC,
               LEFT_IMAGE_TOPIC + COMPRESSED_SUFFIX)
    return sum(topics[t].message_count for t in counted if t in topics)


def _images_summary(monitor: PipelineMonitor, recorded: int | None, restarted: bool,
                    ) -> dict[str, int | None]:
    """
    Return the camera images published, heard by the recorder and the tracker, and unheard.

    The published count is exact only from the simulator's last status (``state: done``);
    after an interruption its last status may be a second old, so nothing is called unheard.
    """
    diag = monitor.progress().diagnostics or {}

    def number(node: str, key: str) -> int | None:
        value = _diag_value(diag, node, key)
        try:
            return int(float(value))
        except ValueError:
            return None

    done = _node_values(diag, SIM_NODE).get('state') == 'done'
    published = number(SIM_NODE, 'frames_published')
    # The tracker's count is from its last status (1 Hz), so at least its estimates seen.
    tracker = number('tracker_node', 'received')
    if tracker is not None:
        tracker = max(tracker, monitor.progress().estimates)
    exact = published if done else None
    return {
        'published': published, 'published_final': done, 'recorded': recorded,
        'tracker_received': tracker,
        'unheard_by_recorder': None if exact is None or recorded is None
        else max(0, exact - recorded),
        # A restarted tracker counts from 0 again: its missed frames are scored as lost.
        'unheard_by_tracker': None if exact is None or tracker is None or restarted
        else max(0, exact - tracker)}


def _read_score(out_dir: Path) -> dict:
    """Return score.json (empty when there is no score)."""
    try:
        score = json.loads((out_dir / 'score.json').read_text())
    except (OSError, ValueError):
        return {}
    return score if isinstance(score, dict) else {}


def _scored_frames(score: dict) -> dict[str, int]:
    """Return score.json's frame counts."""
    frames = score.get('frames', {})
    if not isinstance(frames, dict):
        return {}
    return {k: int(v) for k, v in frames.items() if isinstance(v, (int, float))}


def _failed_nodes(sup: Supervisor, outcome: RunOutcome) -> list[str]:
    """Return a line per node that exited non-zero, with its last error line."""
    lines = []
    for node in sup.nodes:
        code = outcome.exit_codes.get(node.name)
        if code in (0, None) or node.name in outcome.killed:
            continue
        errors = [line.strip() for line in node.tail(40) if 'error' in line.lower()]
        cause = f': {errors[-1]}' if errors else ''
        lines.append(f'{node.name} exited with code {code}{cause}')
    return lines


def run(args: argparse.Namespace) -> int:
    """Run the pipeline as the arguments say; return the exit code."""
    check_arguments(args)
    out_dir = args.out if args.out is not None else default_out_dir(args.runs_root,
                                                                    args.scenario)
    bag_dir = out_dir / 'bag'
    check_out_dir(out_dir, args.force)
    net = NetworkSetup(args, resolve_share_file)
    width_px, height_px = scenario_image_size(args.scenario)
    stereo = scenario_stereo(args.scenario) is not None
    if stereo and net.image_transport != 'raw':
        # The stereo tracker reads raw images: every pair would go untracked and unrecorded.
        raise PipelineError(f'scenario {args.scenario!r} is stereo: the stereo tracker takes '
                            f'raw images only, not --image-transport {net.image_transport}')
    # the graph is ready when the tracker has the mono camera, or both eyes, subscribed
    ready = ready_subscribers(stereo)
    # The same node table as the launch file: the tracker's hue window follows the scenario.
    specs = pipeline_nodes(scenario=args.scenario, duration_s=args.duration,
                           bag_dir=bag_dir.resolve(), seed=args.seed,
                           real_time_factor=args.real_time_factor,
                           tracker=tracker_settings(args))
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValidationError(f'cannot create the output folder {out_dir}: '
                              f'{err.strerror or err}') from None
    shipped = Path(os.environ.get(DDS_PROFILE_ENV) or resolve_share_file(DDS_PROFILE_FILE))
    profile = net.profile(lambda: run_profile(shipped, out_dir, width_px, height_px))
    os.environ[DDS_PROFILE_ENV] = str(profile)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = net.discovery_range
    # With --hosts: the hosts are built and the monitor joins the recorder's; removed below.
    net.enter()
    try:
        domain_id, monitor = choose_domain(args.domain_id, os.environ.get('ROS_DOMAIN_ID'))
        env = child_env(domain_id)
        env[DDS_PROFILE_ENV] = str(profile)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = net.discovery_range
        os.environ['ROS_DOMAIN_ID'] = str(domain_id)
        sup = Supervisor(specs, out_dir / 'logs', env, respawn=args.respawn)
        net.place(sup.nodes)
    except BaseException:
        net.close()
        raise
    print(f'run_pipeline: scenario {args.scenario}, output {out_dir}, domain {domain_id}',
          file=sys.stderr)
    start = time.monotonic()
    tty = sys.stderr.isatty()

    def progress() -> None:
        if args.quiet:
            return
        line = _progress_line(monitor, start)
        print(('\r' + line) if tty else line, end='' if tty else '\n', file=sys.stderr,
              flush=True)

    settle = Settle(monitor, sup.node(SIM_NODE).log_path)
    restore = sup.install_signal_handlers()
    try:
        outcome = sup.run(ready=lambda: monitor.missing(ready), progress=progress,
                          run_timeout_s=args.timeout, settled=settle)
        if tty and not args.quiet:
            print(file=sys.stderr)
        return finish_run(args, sup, outcome, monitor, settle, out_dir, bag_dir)
    finally:
        restore()
        monitor.close()
        net.finish(out_dir)


def finish_run(args: argparse.Namespace, sup: Supervisor, outcome: RunOutcome,
               monitor: PipelineMonitor, settle: Settle, out_dir: Path, bag_dir: Path) -> int:
    """Report the run, score it, write run.json; return the exit code (0 only when all held)."""
    # Signals stay handled by the supervisor: scoring a long bag can be interrupted too.
    problems = _failed_nodes(sup, outcome)
    state = bag_state(bag_dir)
    score_code = None
    if outcome.completed and not args.no_score and state.finished:
        print(f'run_pipeline: run finished in {outcome.wall_time_s:.1f} s; bag {bag_dir}',
              file=sys.stderr)
        try:
            score_code = score_and_print(bag_dir, out_dir)
        except StopRequested as stop:
            outcome.interrupted, outcome.signal_number = True, stop.signum
        if score_code:
            problems.append('scoring failed (see score_bag: error above)')
    published = settle.published()
    score = _read_score(out_dir) if score_code == 0 else {}
    frames = _scored_frames(score)
    images = _images_summary(monitor, recorded_images(bag_dir) if state.finished else None,
                             'tracker_node' in outcome.restarts)
    if score_code is None and outcome.completed and images['published_final']:
        # Not scored (--no-score): the recorded camera images are what made it.
        verdict = frames_verdict(images['recorded'] or 0, images['published'], args.min_frames,
                                 'recorded')
        if verdict:
            problems.append(verdict)
    if score.get('valid') is False:
        problems.append('the score is invalid: its poses come from more than one source '
                        '(see the SCORE INVALID warning above)')
    if score_code == 0:
        if score.get('instruments'):
            verdict = instruments_frames_verdict(score['instruments'], args.min_frames)
        else:
            verdict = frames_verdict(frames.get('matched', 0), published, args.min_frames)
        if verdict:
            problems.append(verdict)
    for name, count in outcome.restarts.items():
        print(f'run_pipeline: {name} died and was restarted {count} time(s); see '
              f'{sup.node(name).log_path}', file=sys.stderr)
    if outcome.killed:
        print(f'run_pipeline: had to kill {", ".join(outcome.killed)} (did not stop on SIGINT'
              + (' before the second stop signal)' if outcome.escalated else ' in time)'),
              file=sys.stderr)
    for key in ('unheard_by_recorder', 'unheard_by_tracker'):
        if images.get(key):
            who, total = key.removeprefix('unheard_by_'), images['published']
            print(f'run_pipeline: warning: {images[key]} of {total} camera images never '
                  f'reached the {who}', file=sys.stderr)
    summary = {'outcome': {'completed': outcome.completed, 'interrupted': outcome.interrupted,
                           'signal': (signal.Signals(outcome.signal_number).name
                                      if outcome.signal_number else None),
                           'failed_node': outcome.failed_node, 'failure': outcome.failure,
                           'exit_codes': outcome.exit_codes, 'killed': outcome.killed,
                           'not_started': outcome.not_started,
                           'restarts': outcome.restarts,
                           'wall_time_s': outcome.wall_time_s},
               'bag': {'path': str(bag_dir), 'finished': state.finished},
               'score_exit_code': score_code, 'min_frames': args.min_frames,
               'images': images, 'problems': problems}
    write_text_atomic(out_dir / 'run.json', json.dumps(summary, indent=2) + '\n')
    if outcome.interrupted:
        name = signal.Signals(outcome.signal_number or signal.SIGINT).name
        print(f'run_pipeline: interrupted by {name}; {state.message}', file=sys.stderr)
        return exit_code_for_signal(outcome.signal_number or signal.SIGINT)
    if not outcome.completed:
        report_failure(sup, outcome)
        print(f'run_pipeline: {state.message}', file=sys.stderr)
        return 1
    if not state.finished:
        problems.insert(0, state.message)
    if args.no_score and state.finished:
        print(f'run_pipeline: run finished in {outcome.wall_time_s:.1f} s; bag {bag_dir}',
              file=sys.stderr)
    for problem in problems:
        print(f'run_pipeline: error: {problem}', file=sys.stderr)
    return 0 if outcome.clean and not problems else 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of run_pipeline."""
    return run_cli(build_parser(), run, argv, distribution='validation_pkg')


if __name__ == '__main__':
    sys.exit(main())
