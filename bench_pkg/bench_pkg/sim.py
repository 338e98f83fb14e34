"""
Simulator benchmark: render-only and render+publish frames per second.

Prints one line per figure (and --json FILE writes them): MuJoCo's render alone with its
default quality (offsamples 4, shadowsize 4096, shadows on: the naive baseline), the tuned
render alone (with and without shadows), physics plus render, and sim_node's full frame
(physics, render, build and publish every topic) run as fast as it can in-process,
optionally with a live reader process or a stalled one (a reader that never takes its
messages), and the same for a stereo pair (``suture_stereo``: two eyes and the left eye's
visibility mask rendered per frame, both images published; a frame is a pair). Performance is
reported, never asserted.

Run: ``bench_sim [--frames N] [--quick] [--json FILE]``.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from typing import Any

from bench_pkg.report import add_json_option, bench_main, report, require, text_table
from common_pkg import contract
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sim_pkg.scenario import CameraConfig, load_scenario, Scenario
from sim_pkg.sim_node import SimNode
from sim_pkg.simulator import Simulator

READER_SCRIPT = r"""
import json, sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState, CameraInfo
stalled = sys.argv[1] == 'stalled'
topics = json.loads(sys.argv[2])
rclpy.init()
node = rclpy.create_node('bench_reader')
rel = QoSProfile(depth=1 if stalled else 100, reliability=ReliabilityPolicy.RELIABLE)
n = [0]
def cb(msg):
    n[0] += 1
for topic in topics['images']:
    node.create_subscription(Image, topic, cb, qos_profile_sensor_data)
for topic in topics['joints']:
    node.create_subscription(JointState, topic, cb, rel)
for topic in topics['infos']:
    node.create_subscription(CameraInfo, topic, cb, rel)
print('ready', flush=True)
try:
    if stalled:
        time.sleep(3600)  # never takes a message: the publisher must not care
    else:
        rclpy.spin(node)
except BaseException:
    pass
"""


def _rss_mb() -> float:
    try:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float('nan')


STEREO_SCENARIO = 'suture_stereo'
JOINT_TOPICS = (contract.PSM_JS_TOPIC, contract.PSM_JAW_JS_TOPIC, contract.ECM_JS_TOPIC)


def reader_topics(stereo: bool) -> dict[str, list[str]]:
    """Return what the reader process subscribes to: the camera's (or both eyes') and joints."""
    eyes = contract.STEREO_EYES
    return {'images': ([contract.stereo_image_topic(e) for e in eyes] if stereo
                       else [contract.IMAGE_TOPIC]),
            'infos': ([contract.stereo_camera_info_topic(e) for e in eyes] if stereo
                      else [contract.CAMERA_INFO_TOPIC]),
            'joints': list(JOINT_TOPICS)}


def scenario_at_size(width: int, height: int, name: str = 'suture') -> Scenario:
    """Return a scenario (the default one) with its camera at `width` x `height`."""
    sc = load_scenario(name)
    cam = sc.camera
    return sc.with_overrides(camera=CameraConfig(width, height, cam.fovy_deg, cam.rate_hz,
                                                 stereo=cam.stereo))


def bench_render(scenario: Scenario, frames: int, naive: bool) -> dict[str, float]:
    """Return render-only figures (the state advanced once, then rendered frames times)."""
    sim = Simulator(scenario, render=False)
    if naive:
        m = sim.model
        m.vis.quality.offsamples = 4
        m.vis.quality.shadowsize = 4096
        m.light_castshadow[m.light('overhead').id] = True
    sim._make_renderer()
    try:
        sim.step(render=False)
        sim.render()  # first render compiles shaders
        start = time.perf_counter()
        for _ in range(frames):
            sim.render()
        wall = time.perf_counter() - start
    finally:
        sim.close()
    return {'fps': frames / wall, 'ms_per_frame': 1e3 * wall / frames}


def bench_step_render(scenario: Scenario, frames: int,
                      marker_mask: bool = False) -> dict[str, float]:
    """Return physics + render figures (Simulator.step; stereo: both eyes per step)."""
    with Simulator(scenario, marker_mask=marker_mask) as sim:
        sim.step()
        start = time.perf_counter()
        for _ in range(frames):
            sim.step()
        wall = time.perf_counter() - start
    return {'fps': frames / wall, 'ms_per_frame': 1e3 * wall / frames}


def bench_node(frames: int, width: int, height: int, reader: str | None,
               real_time_factor: float = 0.0, scenario: str = 'suture') -> dict[str, float]:
    """
    Return sim_node's frames per second (real_time_factor 0: as fast as it can).

    :param scenario: a stereo one (``suture_stereo``) renders and publishes a pair per frame,
        and its reader takes both eyes.
    """
    proc = None
    if reader is not None:
        stereo = load_scenario(scenario).camera.stereo is not None
        proc = subprocess.Popen([sys.executable, '-c', READER_SCRIPT, reader,
                                 json.dumps(reader_topics(stereo))],
                                stdout=subprocess.PIPE, env=os.environ.copy())
        proc.stdout.readline()  # 'ready'
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    rate = 30.0
    overrides = [Parameter('scenario', value=scenario),
                 Parameter('duration_s', value=frames / rate), Parameter('width', value=width),
                 Parameter('height', value=height),
                 Parameter('real_time_factor', value=float(real_time_factor)),
                 Parameter('start_delay_s', value=1.0 if reader else 0.0),
                 Parameter('linger_s', value=0.0)]
    rss_start = _rss_mb()
    node = SimNode(context=ctx, parameter_overrides=overrides)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    rss_warm = float('nan')
    deadline = time.monotonic() + 600.0
    try:
        # spin by hand to take the memory once warmed up (30 frames) and at the end
        while not node.finished.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            if rss_warm != rss_warm and node.stats.frames_total >= 30:
                rss_warm = _rss_mb()
        n = node.stats.frames_total
        wall = (node._done_at or time.monotonic()) - (node.first_frame_wall or time.monotonic())
        st = node.stats
        out = {'fps': n / wall if wall > 0 else float('nan'), 'frames': n,
               'render_ms_mean': 1e3 * st.render_s_total / max(n, 1),
               'publish_ms_mean': 1e3 * st.publish_s_total / max(n, 1),
               'pacer_restarts': getattr(getattr(node, 'pacer', None), 'restarts', 0),
               'rss_mb_before_node': rss_start, 'rss_mb_start': rss_warm,
               'rss_mb_end': _rss_mb()}
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        if proc is not None:
            proc.kill()  # our own reader process
            proc.wait(timeout=10)
    return out


def run_benchmark(frames: int = 150, width: int = 640, height: int = 480,
                  readers: bool = True) -> dict[str, Any]:
    """Run every figure and return them as a dict (what --json writes)."""
    sc = scenario_at_size(width, height)
    results: dict[str, Any] = {'width': width, 'height': height, 'frames': frames,
                               'mujoco_gl': os.environ.get('MUJOCO_GL', '')}
    steps = [
        ('render_only_naive', lambda: bench_render(sc, max(frames // 3, 10), naive=True)),
        ('render_only', lambda: bench_render(sc, frames, naive=False)),
        ('render_only_with_shadows', lambda: bench_render(
            sc.with_overrides(lighting=type(sc.lighting)(**{**vars(sc.lighting),
                                                            'shadows': True})),
            frames, naive=False)),
        ('step_and_render', lambda: bench_step_render(sc, frames)),
        ('node_render_publish', lambda: bench_node(frames, width, height, None)),
        # a frame is a pair: both eyes, the left eye's mask, as sim_node renders them
        ('stereo_step_and_render', lambda: bench_step_render(
            scenario_at_size(width, height, STEREO_SCENARIO), frames, marker_mask=True)),
    ]
    if readers:
        steps += [('node_render_publish_live_reader',
                   lambda: bench_node(frames, width, height, 'live')),
                  ('node_render_publish_stalled_reader',
                   lambda: bench_node(frames, width, height, 'stalled')),
                  ('stereo_node_render_publish_live_reader',
                   lambda: bench_node(frames, width, height, 'live',
                                      scenario=STEREO_SCENARIO))]
    for name, fn in steps:
        print(f'  running {name} ...', file=sys.stderr, flush=True)
        results[name] = fn()
    return results


def format_table(res: dict[str, Any]) -> str:
    """Return the figures as a table: frames/s and ms/frame of each, the node's breakdown."""
    rows = []
    for key, value in res.items():
        if not isinstance(value, dict):
            continue
        note = ''
        if 'render_ms_mean' in value:
            note = (f'(render {value["render_ms_mean"]:.1f} ms, publish '
                    f'{value["publish_ms_mean"]:.1f} ms, RSS after 30 frames '
                    f'{value["rss_mb_start"]:.0f} MB, at the end {value["rss_mb_end"]:.0f} MB)')
        rows.append((key, f'{value["fps"]:.1f}', f'{1e3 / value["fps"]:.2f}', note))
    head = (f'sim benchmark, {res["width"]}x{res["height"]}, {res["frames"]} frames, '
            f'MUJOCO_GL={res["mujoco_gl"]} (stereo_*: a frame is a pair of images)')
    table = text_table(rows, ('figure', 'frames/s', 'ms/frame', ''), right={1, 2})
    return head + '\n' + table


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of bench_sim."""
    parser = argparse.ArgumentParser(prog='bench_sim',
                                     description='Benchmark the simulator (frames per second).')
    parser.add_argument('--frames', type=int, default=150, help='frames per figure')
    parser.add_argument('--width', type=int, default=640, help='image width')
    parser.add_argument('--height', type=int, default=480, help='image height')
    parser.add_argument('--quick', action='store_true', help='few frames, no reader processes')
    add_json_option(parser)
    parser.add_argument('--real-time-factor', type=float, default=0.0,
                        help='cap of the --stalled-only run (1: real time; default 0: none)')
    parser.add_argument('--stalled-only', action='store_true',
                        help='only the stalled-reader run (use with many --frames to watch '
                        'memory over a long run)')
    parser.add_argument('--stereo-only', action='store_true',
                        help='only the stereo figures (pairs per second, a frame is a pair) '
                        'beside the mono node with a live reader')
    return parser


def run_stereo_benchmark(frames: int, width: int, height: int) -> dict[str, Any]:
    """Return the stereo figures and the mono node's with a live reader (for the ratio)."""
    results: dict[str, Any] = {'width': width, 'height': height, 'frames': frames,
                               'mujoco_gl': os.environ.get('MUJOCO_GL', '')}
    steps = [
        ('node_render_publish_live_reader', lambda: bench_node(frames, width, height, 'live')),
        ('stereo_step_and_render', lambda: bench_step_render(
            scenario_at_size(width, height, STEREO_SCENARIO), frames, marker_mask=True)),
        ('stereo_node_render_publish_live_reader',
         lambda: bench_node(frames, width, height, 'live', scenario=STEREO_SCENARIO)),
    ]
    for name, fn in steps:
        print(f'  running {name} ...', file=sys.stderr, flush=True)
        results[name] = fn()
    return results


def _run(args: argparse.Namespace) -> int:
    require(args.frames >= 1 and args.width >= 1 and args.height >= 1,
            '--frames, --width and --height must be >= 1')
    frames = min(args.frames, 30) if args.quick else args.frames
    if args.stalled_only:
        res = {'width': args.width, 'height': args.height, 'frames': frames,
               'mujoco_gl': os.environ.get('MUJOCO_GL', ''),
               'node_render_publish_stalled_reader':
                   bench_node(frames, args.width, args.height, 'stalled', args.real_time_factor)}
    elif args.stereo_only:
        res = run_stereo_benchmark(frames, args.width, args.height)
    else:
        res = run_benchmark(frames, args.width, args.height, readers=not args.quick)
    return report(format_table(res), res, args.json)


def main(argv: list[str] | None = None) -> int:
    """Print the simulator's frames per second (render only, render + publish)."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
