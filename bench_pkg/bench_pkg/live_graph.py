"""
Benchmark the live graph: latency from image stamp to published pose, and frames lost.

A camera process replays frames rendered by the simulator at a fixed rate (or as fast as it
can), stamped with the wall clock at publication; a consumer process (the real tracker_node,
or a bare rclpy relay as the floor) answers each image with a PoseStamped carrying the image's
stamp; a probe in this process measures `receive time - stamp` for every pose. Every process
uses the wall clock (no sim time), so the latency includes DDS transport both ways.

Run ``bench_live_graph --help``; `launch_scripts/run_bench` calls `measure_live_graph` for
its table.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

from bench_pkg.report import bench_main, BenchError
from common_pkg.contract import CAMERA_INFO_TOPIC, IMAGE_TOPIC, OPTICAL_FRAME, TRACKER_POSE_TOPIC
from common_pkg.stamps import stamp_to_ns
from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import Simulator
from validation_pkg.pipeline.supervisor import resolve_executable, resolve_share_file

INFO_TOPIC = CAMERA_INFO_TOPIC
POSE_TOPIC = TRACKER_POSE_TOPIC


@dataclass
class LiveGraphResult:
    """What one run of the live graph measured."""

    consumer: str
    rate_hz: float  # 0 = as fast as the camera can publish
    published: int
    received: int
    latency_median_ms: float
    latency_p95_ms: float
    latency_max_ms: float
    publish_rate_hz: float

    @property
    def lost(self) -> int:
        """Return the frames that got no pose back."""
        return self.published - self.received


def render_frames(count: int, path: Path, scenario: str = 'suture') -> Path:
    """Render `count` frames of a scenario with the simulator and save them with K (npz)."""
    frames = []
    with Simulator(load_scenario(scenario)) as sim:
        # Spread the frames over the trajectory so the tracker sees motion.
        stride = max(1, sim.frames_for_duration(sim.scenario.duration_s) // count)
        for i in range(count * stride):
            frame = sim.step(render=(i % stride == 0))
            if frame.rgb is not None:
                frames.append(frame.rgb)
        k = sim.K
    np.savez(path, frames=np.stack(frames), k=k)
    return path


# --- processes --------------------------------------------------------------------------


def _camera_main(args: argparse.Namespace) -> int:
    """Publish the saved frames and their camera info, stamped with the wall clock."""
    data = np.load(args.frames)
    frames, k = data['frames'], data['k']
    rclpy.init()
    node = rclpy.create_node('bench_camera')
    image_pub = node.create_publisher(Image, IMAGE_TOPIC, qos_profile_sensor_data)
    info_pub = node.create_publisher(CameraInfo, INFO_TOPIC,
                                     QoSProfile(depth=100,
                                                reliability=ReliabilityPolicy.RELIABLE))
    height, width = frames.shape[1:3]
    payloads = [f.tobytes() for f in frames]
    deadline = time.monotonic() + 20.0
    while image_pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # let the consumer's other subscriptions match too
    period = 1.0 / args.rate if args.rate > 0 else 0.0
    start = time.monotonic()
    for i in range(args.count):
        if period:
            target = start + i * period
            while time.monotonic() < target:
                time.sleep(min(0.002, max(0.0, target - time.monotonic())))
        stamp = node.get_clock().now().to_msg()
        info = CameraInfo()
        info.header.stamp, info.header.frame_id = stamp, OPTICAL_FRAME
        info.width, info.height = width, height
        info.k = [float(v) for v in k.reshape(-1)]
        info.p = [float(k[0, 0]), 0.0, float(k[0, 2]), 0.0, 0.0, float(k[1, 1]),
                  float(k[1, 2]), 0.0, 0.0, 0.0, 1.0, 0.0]
        info.distortion_model = 'plumb_bob'
        info.d = [0.0] * 5
        img = Image()
        img.header = info.header
        img.height, img.width, img.encoding, img.step = height, width, 'rgb8', width * 3
        img.data = payloads[i % len(payloads)]
        info_pub.publish(info)
        image_pub.publish(img)
    elapsed = time.monotonic() - start
    print(json.dumps({'published': args.count, 'elapsed_s': elapsed}), flush=True)
    time.sleep(1.0)  # let the last answers arrive before the graph goes away
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _relay_main(_args: argparse.Namespace) -> int:
    """Answer every image with a pose carrying its stamp: the floor of the live graph."""
    rclpy.init()
    node = rclpy.create_node('bench_relay')
    pub = node.create_publisher(PoseStamped, POSE_TOPIC,
                                QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def on_image(msg: Image) -> None:
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.orientation.w = 1.0
        pub.publish(pose)

    node.create_subscription(Image, IMAGE_TOPIC, on_image, qos_profile_sensor_data)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# --- the measurement ----------------------------------------------------------------------


class _Probe:
    """Receive poses and keep `now - stamp` of each, in ms."""

    def __init__(self) -> None:
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node('bench_probe', context=self._context)
        self.latencies_ms: list[float] = []
        self.ignored = 0
        self._created_ns = time.time_ns()
        self._subscription = self._node.create_subscription(
            PoseStamped, POSE_TOPIC, self._on_pose,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception:  # noqa: BLE001 - shut down under it
            pass

    def _on_pose(self, msg: PoseStamped) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if stamp_ns < self._created_ns:
            self.ignored += 1  # not an answer to this run's camera (another graph's pose)
            return
        self.latencies_ms.append((time.time_ns() - stamp_ns) / 1e6)

    def wait_for_publisher(self, timeout_s: float) -> bool:
        """Wait until the consumer's pose publisher is matched; return whether it was."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._subscription.get_publisher_count() > 0:
                return True
            time.sleep(0.05)
        return False

    def close(self) -> None:
        """Stop spinning and shut the probe's context down."""
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)


def _consumer_command(consumer: str) -> list[str]:
    if consumer == 'relay':
        return [sys.executable, '-m', 'bench_pkg.live_graph', 'relay']
    return [str(resolve_executable('tracker_pkg', 'tracker_node')), '--ros-args',
            '--params-file', str(resolve_share_file('tracker_pkg/config/tracker_node.yaml'))]


def measure_live_graph(frames_npz: Path, consumer: str, rate_hz: float, count: int,
                       domain_id: int) -> LiveGraphResult:
    """
    Run camera -> consumer -> probe once and return what was measured.

    :param consumer: 'tracker' (the real tracker_node) or 'relay' (bare rclpy floor).
    :param rate_hz: camera rate; 0 publishes as fast as the camera process can.
    """
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    old_domain = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    probe = _Probe()
    consumer_proc = subprocess.Popen(_consumer_command(consumer), env=env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     start_new_session=True)
    try:
        # The camera starts once the consumer's image subscription is matched; the poses it
        # answers with must reach the probe from the first image on, so wait for that too.
        if not probe.wait_for_publisher(30.0):
            raise BenchError(f'{consumer}: no pose publisher within 30 s')
        camera = subprocess.run(
            [sys.executable, '-m', 'bench_pkg.live_graph', 'camera',
             '--frames', str(frames_npz), '--rate', str(rate_hz), '--count', str(count)],
            env=env, capture_output=True, text=True, timeout=120 + count / 5)
        if camera.returncode != 0:
            raise BenchError(f'camera process failed: {camera.stderr[-2000:]}')
        info = json.loads(camera.stdout.strip().splitlines()[-1])
    finally:
        os.killpg(consumer_proc.pid, signal.SIGINT)
        try:
            consumer_proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(consumer_proc.pid, signal.SIGKILL)
        probe.close()
        if old_domain is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = old_domain
    lat = np.asarray(probe.latencies_ms)
    stats = (float(np.median(lat)), float(np.percentile(lat, 95)), float(lat.max())) \
        if lat.size else (float('nan'),) * 3
    return LiveGraphResult(consumer, rate_hz, int(info['published']), int(lat.size), *stats,
                           publish_rate_hz=info['published'] / max(info['elapsed_s'], 1e-9))


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of bench_live_graph."""
    parser = argparse.ArgumentParser(prog='bench_live_graph', description=__doc__.split('\n')[1])
    sub = parser.add_subparsers(dest='command')
    cam = sub.add_parser('camera', help='(internal) publish frames')
    cam.add_argument('--frames', type=Path, required=True)
    cam.add_argument('--rate', type=float, default=30.0)
    cam.add_argument('--count', type=int, default=300)
    sub.add_parser('relay', help='(internal) the bare relay consumer')
    run = sub.add_parser('run', help='measure tracker and relay at a rate')
    run.add_argument('--rate', type=float, default=30.0, help='camera rate, 0 = flat out')
    run.add_argument('--count', type=int, default=300)
    run.add_argument('--domain-id', type=int, default=77)
    return parser


def _run(args: argparse.Namespace) -> int:
    if args.command == 'camera':
        return _camera_main(args)
    if args.command == 'relay':
        return _relay_main(args)
    if args.command == 'run':
        with tempfile.TemporaryDirectory() as tmp:
            frames = render_frames(60, Path(tmp) / 'frames.npz')
            for consumer in ('relay', 'tracker'):
                result = measure_live_graph(frames, consumer, args.rate, args.count,
                                            args.domain_id)
                print(json.dumps({**asdict(result), 'lost': result.lost}))
        return 0
    build_parser().print_help()
    return 2


def main(argv: list[str] | None = None) -> int:
    """Run the live-graph benchmark, or one of its processes; return the exit code."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
