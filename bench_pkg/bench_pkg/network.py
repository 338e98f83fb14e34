"""
Benchmark the pipeline across hosts: frames, latency and link throughput per link condition.

Each run is `run_pipeline --hosts` (sim on host camera, tracker and kinematics on host
tracker, recorder on host recorder: network namespaces on one bridge, the UDP-only profile)
at 30 Hz for a few seconds of sim time, under one link condition on every cable; one run on
one host (shared memory, the default profile) is the reference. From each run's bag, run.json
and link.json:

- frames published (the simulator), tracked (estimates recorded), recorded (images);
- the reliable topics recorded against what was published: PSM and ECM joint states and the
  truth (one per frame), the estimates (against the tracker's own published count);
- latency stamp -> pose at the recorder: receive time of the estimate minus receive time of the
  `/clock` message of the same stamp, both on the recorder's wall clock (the recorder keeps
  the wall clock; every other node runs on sim time, so a stamp itself is not a wall time):
  the image's way to the tracker, the tracking and the estimate's way to the recorder, less
  the clock message's own way to the recorder;
- the link's throughput into the tracker host: the bytes its cable carried over the stream's
  duration (frames / 30 Hz), and the packets the cable dropped and the datagrams the hosts'
  sockets dropped (every loss counted).

Compressed runs keep the band's visibility mask, which follows the camera's transport (PNG,
about 2 KB a frame instead of 300 KB of raw mono8). Raw runs cross jumbo-frame cables (MTU
9000 and the jumbo profile), and the clean link once more at MTU 1500. A delay needs `netem`;
where the kernel has none the condition is reported as not measured with the reason. Run
``bench_network --help``; `run_bench` calls `measure_network`.
"""
from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import subprocess
import sys
from typing import Any, Sequence

from bag_pkg.reader import BagReader
from bench_pkg.report import bench_main, BenchError
from common_pkg.contract import (CLOCK_TOPIC, ECM_JS_TOPIC, IMAGE_COMPRESSED_TOPIC, IMAGE_TOPIC,
                                 PSM_JS_TOPIC, TRACKER_POSE_TOPIC, TRUTH_MARKER_POSE_TOPIC)
from common_pkg.errors import ProjectError
from common_pkg.output_files import write_text_atomic
from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from validation_pkg.pipeline.hosts import (ETHERNET_MTU_BYTES, JUMBO_MTU_BYTES, LinkCondition,
                                           missing_requirements)

TRANSPORTS = ('raw', 'compressed')
CONDITIONS = (
    LinkCondition('clean'),
    LinkCondition('loss_0.1', loss_percent=0.1),
    LinkCondition('loss_1', loss_percent=1.0),
    LinkCondition('cap_100mbit', rate_mbit=100.0),
    LinkCondition('delay_1ms', delay_ms=1.0, jitter_ms=0.5),
)
# The raw clean link once more with Ethernet's MTU and the default network profile.
MTU1500_RUN = 'raw_clean_mtu1500'


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec)


def bag_figures(bag: Path) -> dict[str, Any]:
    """
    Return the counts per topic and the latency stamp -> pose at the recorder.

    The stamp's wall time is when the recorder received the `/clock` of that stamp (published
    by the simulator just before the frame's image; small and reliable, so it is not held up
    by a lost image fragment the way the image itself is).
    """
    clock_rx: dict[int, int] = {}
    pose_rx: dict[int, int] = {}
    with BagReader(bag) as reader:
        counts = {t: info.message_count for t, info in reader.topics.items()}
        topics = [t for t in (CLOCK_TOPIC, TRACKER_POSE_TOPIC) if t in reader.topics]
        for msg in reader.messages(topics):
            if msg.topic == CLOCK_TOPIC:
                clock = deserialize_message(msg.data, Clock).clock
                stamp = int(clock.sec) * 10**9 + int(clock.nanosec)
                clock_rx.setdefault(stamp, msg.log_time_ns)
            else:
                stamp = _stamp_ns(deserialize_message(msg.data, PoseStamped).header)
                pose_rx[stamp] = msg.log_time_ns
    latency_ms = np.array([(pose_rx[s] - clock_rx[s]) / 1e6 for s in pose_rx if s in clock_rx])
    clock_t_ns = sorted(clock_rx.values())
    return {
        'counts': counts,
        # The stream's wall time at the recorder: a link that cannot carry the images slows
        # the camera itself (reliable images hold the publisher back), not only loses them.
        'stream_wall_s': ((clock_t_ns[-1] - clock_t_ns[0]) / 1e9 if len(clock_t_ns) > 1
                          else float('nan')),
        'latency_samples': int(latency_ms.size),
        'latency_median_ms': float(np.median(latency_ms)) if latency_ms.size else float('nan'),
        'latency_p95_ms': (float(np.percentile(latency_ms, 95)) if latency_ms.size
                           else float('nan')),
    }


def run_figures(out_dir: Path) -> dict[str, Any]:
    """Return the figures of one finished run_pipeline folder."""
    run = json.loads((out_dir / 'run.json').read_text())
    images = run.get('images', {})
    published = images.get('published')
    bag = bag_figures(out_dir / 'bag')
    counts = bag['counts']
    fig: dict[str, Any] = {
        'published': published,
        'images_recorded': counts.get(IMAGE_TOPIC, 0) + counts.get(IMAGE_COMPRESSED_TOPIC, 0),
        'tracker_received': images.get('tracker_received'),
        'tracked': counts.get(TRACKER_POSE_TOPIC, 0),
        'psm_js_recorded': counts.get(PSM_JS_TOPIC, 0),
        'ecm_js_recorded': counts.get(ECM_JS_TOPIC, 0),
        'truth_recorded': counts.get(TRUTH_MARKER_POSE_TOPIC, 0),
        'latency_median_ms': bag['latency_median_ms'],
        'latency_p95_ms': bag['latency_p95_ms'],
        'wall_s': run.get('outcome', {}).get('wall_time_s'),
        'stream_wall_s': bag['stream_wall_s'],
        'camera_rate_hz': ((published - 1) / bag['stream_wall_s']
                           if published and bag['stream_wall_s'] > 0 else float('nan')),
        'completed': run.get('outcome', {}).get('completed'),
    }
    if published:
        fig['tracked_percent'] = 100.0 * fig['tracked'] / published
        fig['recorded_percent'] = 100.0 * fig['images_recorded'] / published
        # Reliable topics: one joint state and one truth per frame, nothing lost.
        fig['reliable_lost'] = (3 * published - fig['psm_js_recorded'] -
                                fig['ecm_js_recorded'] - fig['truth_recorded'])
    link_path = out_dir / 'link.json'
    if link_path.exists():
        link = json.loads(link_path.read_text())['into_host']
        stream_s = bag['stream_wall_s']
        tracker = link['tracker']
        fig['tracker_link_mbit_s'] = (tracker['sent_bytes'] * 8 / 1e6 / stream_s
                                      if stream_s else float('nan'))
        fig['link_dropped_packets'] = sum(h['dropped'] for h in link.values())
        fig['socket_dropped_datagrams'] = sum(h.get('udp_receive_buffer_errors', 0)
                                              for h in link.values())
    return fig


def condition_arguments(c: LinkCondition) -> list[str]:
    """Return run_pipeline's link options of a condition."""
    args = []
    if c.loss_percent is not None:
        args += ['--link-loss', str(c.loss_percent)]
    if c.rate_mbit is not None:
        args += ['--link-rate', str(c.rate_mbit)]
    if c.delay_ms is not None:
        args += ['--link-delay', str(c.delay_ms), '--link-jitter', str(c.jitter_ms)]
    return args


def run_one(out_dir: Path, duration_s: float, hosts: bool, condition: LinkCondition,
            timeout_s: float, transport: str = 'raw', jumbo: bool = False) -> dict[str, Any]:
    """Run the pipeline once; return its figures, or why it was not measured."""
    cmd = [sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli', '--duration',
           str(duration_s), '--out', str(out_dir), '--quiet', '--no-score', '--min-frames', '0',
           '--timeout', str(timeout_s), '--image-transport', transport]
    if hosts:
        cmd += ['--hosts', *condition_arguments(condition)] + (['--jumbo'] if jumbo else [])
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env,
                              timeout=timeout_s + 120)
    except subprocess.TimeoutExpired:
        return {'not_measured': f'run_pipeline took longer than {timeout_s + 120:g} s'}
    if not (out_dir / 'run.json').exists():
        last = (proc.stderr.strip().splitlines() or ['no output'])[-1]
        if 'cannot emulate' in last:
            return {'not_measured': last.split('error: ', 1)[-1]}
        raise BenchError(f'run_pipeline {condition.name} failed: {last}')
    try:
        fig = run_figures(out_dir)
    except ProjectError as err:
        # e.g. a recorder killed after it did not stop in time on a starved machine: its bag
        # has no metadata; the other runs still count
        return {'not_measured': f'run_pipeline {condition.name}: {err}',
                'returncode': proc.returncode}
    warnings = [line.split('warning: ', 1)[1] for line in proc.stderr.splitlines()
                if 'warning: ' in line]
    return {**fig, 'returncode': proc.returncode, 'warnings': warnings}


def measure_network(workdir: Path, duration_s: float = 5.0,
                    conditions: Sequence[LinkCondition] = CONDITIONS,
                    transports: Sequence[str] = TRANSPORTS,
                    timeout_s: float = 300.0) -> dict[str, Any]:
    """
    Return the figures of a one-host run and of each condition across hosts, per transport.

    Keys: `<transport>_one_host` (the reference), `<transport>_<condition>`. Raw images cross
    jumbo-frame cables (MTU 9000, the jumbo profile: what a raw 221 Mbit/s camera stream needs
    on these 2 cores); `raw_clean_mtu1500` is the clean link with Ethernet's MTU and the
    default network profile, measured in the same run for comparison. Compressed images cross
    MTU 1500 cables (a constrained link is a plain one).
    """
    reason = missing_requirements()
    if reason is not None:
        return {'not_measured': reason}
    out: dict[str, Any] = {'duration_s': duration_s}
    for transport in transports:
        name = f'{transport}_one_host'
        print(f'  network: {transport}, one host (reference), {duration_s:g} s sim ...',
              file=sys.stderr, flush=True)
        out[name] = run_one(workdir / name, duration_s, False, LinkCondition(), timeout_s,
                            transport)
        jumbo = transport == 'raw'
        for c in conditions:
            runs = [(f'{transport}_{c.name}', jumbo)]
            if jumbo and c.name == 'clean':
                runs.append((MTU1500_RUN, False))
            for name, on_jumbo in runs:
                mtu = JUMBO_MTU_BYTES if on_jumbo else ETHERNET_MTU_BYTES
                print(f'  network: {transport}, three hosts, {c.describe()}, MTU {mtu}, '
                      f'{duration_s:g} s sim ...', file=sys.stderr, flush=True)
                out[name] = {'condition': c.describe(), 'transport': transport,
                             'mtu_bytes': mtu,
                             **run_one(workdir / name, duration_s, True, c, timeout_s,
                                       transport, on_jumbo)}
    return out


def format_summary(res: dict[str, Any]) -> str:
    """Return the figures as a text table."""
    if 'not_measured' in res:
        return f'network: not measured: {res["not_measured"]}'
    head = (f'{"run":<22} {"published":>9} {"tracked":>8} {"recorded":>8} {"rel.lost":>8} '
            f'{"lat.med":>8} {"lat.p95":>8} {"Mbit/s":>7} {"Hz":>5} {"link drop":>9} '
            f'{"sock drop":>9}')
    lines = [head]
    for name, fig in res.items():
        if not isinstance(fig, dict):
            continue
        if 'not_measured' in fig:
            lines.append(f'{name:<22} not measured: {fig["not_measured"]}')
            continue
        lines.append(
            f'{name:<22} {fig.get("published")!s:>9} {fig.get("tracked")!s:>8} '
            f'{fig.get("images_recorded")!s:>8} {fig.get("reliable_lost")!s:>8} '
            f'{fig.get("latency_median_ms", float("nan")):>8.1f} '
            f'{fig.get("latency_p95_ms", float("nan")):>8.1f} '
            f'{fig.get("tracker_link_mbit_s", float("nan")):>7.1f} '
            f'{fig.get("camera_rate_hz", float("nan")):>5.1f} '
            f'{fig.get("link_dropped_packets", "-")!s:>9} '
            f'{fig.get("socket_dropped_datagrams", "-")!s:>9}')
    return '\n'.join(lines)


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    parser = argparse.ArgumentParser(
        prog='bench_network',
        description='Run the pipeline across virtual hosts (network namespaces, needs root) '
                    'under each link condition and on one host; print frames published, '
                    'tracked and recorded, reliable messages lost, latency stamp -> pose and '
                    'the link throughput.')
    parser.add_argument('--duration', type=float, default=5.0, metavar='S',
                        help='sim time per run (default 5)')
    parser.add_argument('--out', type=Path, required=True, metavar='DIR',
                        help='new folder for the runs and network.json')
    parser.add_argument('--only', action='append', default=[], metavar='NAME',
                        choices=[c.name for c in CONDITIONS],
                        help='run only this condition (repeatable; default: all)')
    parser.add_argument('--transport', action='append', default=[], choices=TRANSPORTS,
                        help='run only this image transport (repeatable; default: both)')
    return parser


def _run(args: argparse.Namespace) -> int:
    if args.out.exists():
        raise BenchError(f'{args.out} exists: give a new folder')
    args.out.mkdir(parents=True)
    conditions = [c for c in CONDITIONS if not args.only or c.name in args.only]
    res = measure_network(args.out, args.duration, conditions,
                          args.transport or TRANSPORTS)
    write_text_atomic(args.out / 'network.json', json.dumps(res, indent=2) + '\n')
    print(format_summary(res))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run bench_network."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())


FIGURE_KEYS = ('published', 'tracked', 'images_recorded', 'reliable_lost', 'latency_median_ms',
               'latency_p95_ms', 'tracker_link_mbit_s', 'link_dropped_packets',
               'socket_dropped_datagrams', 'camera_rate_hz')


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float('nan')


def flat_figures(res: dict[str, Any]) -> dict[str, float]:
    """Return run_bench's flat figures `net_<transport>_<run>_<key>` of measure_network."""
    f: dict[str, float] = {}
    runs = [f'{t}_{r}' for t in TRANSPORTS for r in ('one_host', *(c.name for c in CONDITIONS))]
    for name in (*runs, MTU1500_RUN):
        fig = res.get(name, {})
        for key in FIGURE_KEYS:
            f[f'net_{name}_{key}'] = _float(fig.get(key))
        f[f'net_{name}_warned'] = (float(bool(fig.get('warnings')))
                                   if 'published' in fig else float('nan'))
    return f


def _fmt(x: float, spec: str = '.0f') -> str:
    return '-' if math.isnan(x) else format(x, spec)


def _check(cond: bool, *values: float) -> bool | None:
    return None if any(math.isnan(v) for v in values) else bool(cond)


def table_rows(f: dict[str, float]) -> list[tuple[str, str, str, str, str, bool | None]]:
    """
    Return run_bench's rows: (figure, value, target, baseline, ratio, met) per transport and run.

    Targets: a clean link tracks and records every frame with a p95 latency within 5 ms of
    the one-host run (raw); with loss, no reliable message is lost and images are lost at
    most at the link's loss rate; at a 100 Mbit/s cap raw images cannot fit (losses counted
    and warned), compressed ones arrive whole.
    """
    rows = []
    for transport in TRANSPORTS:
        base_p95 = f.get(f'net_{transport}_one_host_latency_p95_ms', float('nan'))
        runs = [(c, f'net_{transport}_{c.name}_', '') for c in CONDITIONS]
        if transport == 'raw':
            # the clean link at Ethernet's MTU, right after the jumbo-frame one it compares to
            runs.insert(1, (CONDITIONS[0], f'net_{MTU1500_RUN}_', ', MTU 1500'))
        for c, k, label in runs:

            def g(key: str) -> float:
                return f.get(k + key, float('nan'))

            pub, trk, rec = g('published'), g('tracked'), g('images_recorded')
            value = (f'{_fmt(pub)} / {_fmt(trk)} / {_fmt(rec)}; '
                     f'{_fmt(g("latency_median_ms"), ".1f")} / '
                     f'{_fmt(g("latency_p95_ms"), ".1f")} ms; '
                     f'{_fmt(g("tracker_link_mbit_s"), ".1f")} Mbit/s at '
                     f'{_fmt(g("camera_rate_hz"), ".1f")} Hz; dropped '
                     f'{_fmt(g("link_dropped_packets"))} + {_fmt(g("socket_dropped_datagrams"))}')
            base = f'one host p95 {_fmt(base_p95, ".1f")} ms'
            lost_frac = max(1.0 - trk / pub, 1.0 - rec / pub) if pub else float('nan')
            if label:
                target, met = 'reported: the default profile on Ethernet frames', None
            elif c.delay_ms is not None:
                target, met = 'not measured where the kernel has no netem', None
                value = value if not math.isnan(pub) else 'not measured (no netem)'
            elif c.loss_percent is not None:
                target = (f'reliable lost 0, images lost <= {c.loss_percent:g} %')
                # (1e-9: 3 of 300 is 1 % exactly, not a rounding above it)
                met = _check(g('reliable_lost') == 0
                             and lost_frac <= c.loss_percent / 100.0 + 1e-9,
                             pub, trk, rec)
            elif c.rate_mbit is not None and transport == 'raw':
                target = 'cannot fit: losses counted, a warning'
                met = _check((pub > trk or pub > rec) and g('warned') == 1.0
                             and g('link_dropped_packets') + g('socket_dropped_datagrams') > 0,
                             pub, trk, rec)
            elif c.rate_mbit is not None:
                target = '100 % tracked and recorded, reliable lost 0'
                met = _check(trk == pub and rec == pub and g('reliable_lost') == 0,
                             pub, trk, rec)
            else:
                target = '100 % tracked, recorded' + (
                    '; p95 <= one host + 5 ms' if transport == 'raw' else '')
                met = _check(trk == pub and rec == pub and (
                    transport != 'raw' or g('latency_p95_ms') <= base_p95 + 5.0),
                    pub, trk, rec, base_p95)
            rows.append((f'network {transport}, {c.describe()}{label} (published / tracked / '
                         'recorded; latency med / p95; into tracker; dropped link + sockets)',
                         value, target, base,
                         _fmt(g('latency_p95_ms') / base_p95, '.2f') + 'x'
                         if base_p95 else '-', met))
    return rows
