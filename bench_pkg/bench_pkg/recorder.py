"""
Recorder benchmark: recorder_node's throughput, CPU share and losses at a camera rate, over DDS.

Starts recorder_node as a process, publishes 640x480 rgb8 images (sensor-data QoS, as the
simulator does) plus a camera info, a joint state and a pose per frame (reliable) at
``--rate`` Hz for ``--duration`` seconds, stops the recorder with SIGINT and reads the bag.
Reports published vs recorded per topic, the recorder's CPU share (its process group's CPU
seconds over the wall time of the run) and MB/s, beside the floor: writing the same bytes with
BagWriter without ROS. Every process gets the pipeline's Fast DDS profile (shared-memory
segments big enough for an image, validation_pkg/config/fastdds_profile.xml; see
docs/recordings.md), since over UDP fragments best-effort images are lost on a busy machine.
Run: ``bench_recorder [--quick] [--json FILE]``.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Tuple

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from bench_pkg.bag import synthetic_frames
from bench_pkg.report import add_json_option, bench_main, BenchError, report, require, text_table
from common_pkg.contract import (CAMERA_INFO_TOPIC, IMAGE_TOPIC, PSM_JS_TOPIC,
                                 TRUTH_MARKER_POSE_TOPIC)
from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, Image, JointState
from sim_pkg.scenario import CameraConfig, load_scenario
from sim_pkg.simulator import Simulator
from validation_pkg.pipeline.graph import DDS_PROFILE_FILE
from validation_pkg.pipeline.supervisor import resolve_share_file

IMAGE = IMAGE_TOPIC
INFO = CAMERA_INFO_TOPIC
JOINTS = PSM_JS_TOPIC
POSE = TRUTH_MARKER_POSE_TOPIC
_TICKS = os.sysconf('SC_CLK_TCK')


def group_cpu_s(pgid: int) -> float:
    """Return the CPU seconds (user + system) of every live process in a process group."""
    total = 0
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat', 'rb') as stat:
                fields = stat.read().rsplit(b')', 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:   # fields after the name: state, ppid, pgrp, ...
            total += int(fields[11]) + int(fields[12])
    return total / _TICKS


def pipeline_dds_profile() -> str:
    """Return the pipeline's Fast DDS profile file (validation_pkg/config/fastdds_profile.xml)."""
    return str(resolve_share_file(DDS_PROFILE_FILE))


def camera_pixels(count: int, width: int, height: int) -> Tuple[List[bytes], str]:
    """Return `count` rgb8 frames rendered by the simulator (else synthetic) and the source."""
    try:
        scenario = load_scenario('suture')
        cam = scenario.camera
        scenario = scenario.with_overrides(camera=CameraConfig(width, height, cam.fovy_deg,
                                                               cam.rate_hz))
        with Simulator(scenario) as sim:
            return [sim.step().rgb.tobytes() for _ in range(count)], 'sim_pkg suture scenario'
    except Exception as exc:  # noqa: BLE001 - no GL here: synthetic frames, and say so
        print(f'bench_recorder: simulator frames unavailable ({exc}); synthetic frames',
              file=sys.stderr)
    return ([f[-width * height * 3:] for f in synthetic_frames(count, width, height)],
            'synthetic (noisy)')


def run_recorder_benchmark(duration_s: float = 10.0, rate_hz: float = 30.0, width: int = 640,
                           height: int = 480, workdir: Optional[Path] = None,
                           domain_id: Optional[int] = None,
                           large_shm: bool = True,
                           recorder_params: Optional[Dict[str, object]] = None
                           ) -> Dict[str, object]:
    """
    Run the recorder at a camera rate; return the figures.

    Images are frames rendered by the simulator (what the pipeline records: compression
    depends much on the content), synthetic noisy frames when no GL is available.

    :param large_shm: give Fast DDS shared-memory segments that hold an image (else its
        defaults: images go as UDP fragments)
    :param recorder_params: extra recorder_node parameters (e.g. compression_level); the
        floor writes with the same compression level
    """
    saved_env = dict(os.environ)   # restored at the end: the settings are for this run only
    base = Path(tempfile.mkdtemp(prefix='recorder_bench_', dir=workdir))
    if large_shm:
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = pipeline_dds_profile()
    else:
        os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    bag = base / 'bag'
    exe = Path(sys.executable).parent / 'recorder_node'
    extra = [a for k, v in (recorder_params or {}).items() for a in ('-p', f'{k}:={v}')]
    level = int((recorder_params or {}).get('compression_level', 0)) or None
    recorder = subprocess.Popen(
        [str(exe), '--ros-args', '-p', f'output:={bag}',
         '-p', f'topics:=[{IMAGE},{INFO},{JOINTS},{POSE}]', *extra],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    frames = max(1, int(duration_s * rate_hz))
    frame_bytes, source = camera_pixels(min(frames, 30), width, height)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('recorder_bench', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        pubs = {IMAGE: node.create_publisher(Image, IMAGE, qos_profile_sensor_data),
                INFO: node.create_publisher(CameraInfo, INFO, QoSProfile(depth=100)),
                JOINTS: node.create_publisher(JointState, JOINTS, QoSProfile(depth=100)),
                POSE: node.create_publisher(PoseStamped, POSE, QoSProfile(depth=100))}
        deadline = time.monotonic() + 30.0
        while any(p.get_subscription_count() == 0 for p in pubs.values()):
            if time.monotonic() > deadline or recorder.poll() is not None:
                raise BenchError('recorder_node did not subscribe within 30 s')
            executor.spin_once(timeout_sec=0.05)
        pixels = [np.frombuffer(f, np.uint8) for f in frame_bytes]
        image = Image(height=height, width=width, encoding='rgb8', step=width * 3)
        info = CameraInfo(height=height, width=width)
        joints = JointState(name=[f'j{i}' for i in range(7)], position=[0.0] * 7)
        pose = PoseStamped()
        published = dict.fromkeys(pubs, 0)
        cpu0, wall0 = group_cpu_s(recorder.pid), time.monotonic()
        for i in range(frames):
            stamp = node.get_clock().now().to_msg()
            image.header.stamp = info.header.stamp = stamp
            joints.header.stamp = pose.header.stamp = stamp
            image.data = pixels[i % len(pixels)].tobytes()
            for topic, msg in ((IMAGE, image), (INFO, info), (JOINTS, joints), (POSE, pose)):
                pubs[topic].publish(msg)
                published[topic] += 1
            next_tick = wall0 + (i + 1) / rate_hz
            while time.monotonic() < next_tick:
                executor.spin_once(timeout_sec=max(0.0, next_tick - time.monotonic()))
        wall = time.monotonic() - wall0
        cpu = group_cpu_s(recorder.pid) - cpu0
        time.sleep(2.0)   # late (re-sent) messages still count as recorded, not lost
        os.killpg(recorder.pid, signal.SIGINT)
        _, err = recorder.communicate(timeout=60)
        if recorder.returncode != 0:
            raise BenchError(f'recorder_node failed: {err.strip().splitlines()[-1:]}')
        with BagReader(bag) as reader:
            recorded = {t: reader.topics[t].message_count if t in reader.topics else 0
                        for t in pubs}
            message_bytes = sum(len(m.data) for m in reader.messages())
        floor_frames = []
        for data in frame_bytes:
            image.data = data
            floor_frames.append(serialize_message(image))
        floor_frames = (floor_frames * 3)[:max(len(floor_frames), min(frames, 90))]
        start = time.perf_counter()
        with BagWriter(base / 'floor',
                       **({'compression_level': level} if level else {})) as writer:
            writer.add_topic(IMAGE, 'sensor_msgs/msg/Image')
            for k, data in enumerate(floor_frames):
                writer.write(IMAGE, data, k + 1)
        floor_s_per_frame = (time.perf_counter() - start) / len(floor_frames)
        return {
            'large_shm': large_shm, 'rate_hz': rate_hz, 'frames': frames, 'width': width,
            'images': source, 'recorder_params': dict(recorder_params or {}),
            'bag_MB': sum(f.stat().st_size for f in bag.iterdir()) / 1e6,
            'height': height,
            'wall_s': wall, 'published': published, 'recorded': recorded,
            'lost': {t: published[t] - recorded[t] for t in pubs},
            'recorder_cpu_share': cpu / wall,
            'recorder_MBps': message_bytes / wall / 1e6,
            'floor_cpu_share_at_rate': floor_s_per_frame * rate_hz,
            'floor_write_MBps': len(floor_frames[0]) / floor_s_per_frame / 1e6,
        }
    finally:
        if recorder.poll() is None:
            os.killpg(recorder.pid, signal.SIGKILL)
            recorder.wait()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        shutil.rmtree(base, ignore_errors=True)
        os.environ.clear()
        os.environ.update(saved_env)


def format_table(r: Dict[str, object]) -> str:
    """Return the figures as a small table."""
    lines = [f'bench_recorder: {r["frames"]} frames at {r["rate_hz"]:.0f} Hz, '
             f'{r["width"]}x{r["height"]} rgb8 ({r["images"]}), {r["wall_s"]:.1f} s, bag '
             f'{r["bag_MB"]:.0f} MB, Fast DDS '
             + ('profile of the pipeline (large shared memory)' if r['large_shm']
                else 'default transports')]
    rows = [('recorder CPU share', f'{100 * r["recorder_cpu_share"]:.1f} % of a core',
             f'(floor, BagWriter alone: {100 * r["floor_cpu_share_at_rate"]:.1f} %)'),
            ('recorder throughput', f'{r["recorder_MBps"]:.1f} MB/s',
             f'(floor writes {r["floor_write_MBps"]:.0f} MB/s)')]
    rows += [(topic, f'published {count}', f'recorded {r["recorded"][topic]}  lost '
              f'{r["lost"][topic]}') for topic, count in r['published'].items()]
    return '\n'.join(lines) + '\n' + text_table(rows, right={1}, indent='  ')


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of bench_recorder."""
    parser = argparse.ArgumentParser(prog='bench_recorder',
                                     description=__doc__.strip().split('\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='seconds (default 10)')
    parser.add_argument('--rate', type=float, default=30.0, help='frames per second')
    parser.add_argument('--quick', action='store_true', help='2 s (a smoke test)')
    parser.add_argument('--default-transport', action='store_true',
                        help="keep Fast DDS's default transports (images as UDP fragments)")
    parser.add_argument('--compression-level', type=int, default=None, metavar='N',
                        help="recorder_node's zstd level (default: the node's default)")
    add_json_option(parser)
    return parser


def _run(args: argparse.Namespace) -> int:
    require(args.duration > 0 and args.rate > 0, '--duration and --rate must be positive')
    params = ({} if args.compression_level is None
              else {'compression_level': args.compression_level})
    results = run_recorder_benchmark(2.0 if args.quick else args.duration, args.rate,
                                     large_shm=not args.default_transport,
                                     recorder_params=params)
    return report(format_table(results), results, args.json)


def main(argv: Optional[List[str]] = None) -> int:
    """Run bench_recorder from the command line; return the exit code."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
