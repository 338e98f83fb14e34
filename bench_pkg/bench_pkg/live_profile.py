"""
Profile the live path with pyinstrument: where each frame's time goes, per stage.

Each target runs in this process, on one thread, on frames rendered by the simulator (the
suture scenario, 640x480), with a ROS context but no other process:

- `tracker`: Tracker.track per frame (the algorithm alone);
- `tracker_node`: what tracker_node does per image: deserialize the Image (as rclpy's take
  does), the worker's `_process` (convert, track, publish the pose, the overlay at its rate
  limit), paced at 30 Hz so that the overlay's rate limit acts as in the pipeline;
- `recorder`: what recorder_node does per camera frame: `Recording.submit` of every topic's
  CDR bytes (the callback), and BagWriter.write of the same (the writer thread's work) at the
  node's default zstd level, and at level 1 (the fastest) for the ratio;
- `kinematics`: kinematics_node's callback per PSM joint state (deserialize, FK, publish);
- `sim_node`: sim_node's frame (physics, render, build and publish every topic).

For each target: milliseconds per frame and the top functions by own time (pyinstrument's
self time, waiting in time.sleep excluded). Run:
``bench_profile [--frames N] [--only a,b] [--html DIR] [--json FILE]``.
"""
from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path
import sys
import tempfile
import time
from typing import Any, Callable

from bag_pkg.writer import BagWriter
from bench_pkg.report import add_json_option, bench_main, report, require
from common_pkg.contract import (CAMERA_INFO_TOPIC, ECM_JS_TOPIC, IMAGE_TOPIC, OPTICAL_FRAME,
                                 PSM_JAW_JS_TOPIC, PSM_JS_TOPIC)
from common_pkg.output_files import check_outputs, write_text_atomic
from common_pkg.stamps import ns_to_stamp
import cv2
from pyinstrument import Profiler
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, Image, JointState
from sim_pkg.scenario import load_scenario
from sim_pkg.sim_node import ECM_DVRK_NAMES, PSM_DVRK_NAMES, SimNode
from sim_pkg.simulator import ECM_PREFIX, PSM_PREFIX, Simulator
from tracker_pkg.core.tracker import Tracker, TrackerConfig
from tracker_pkg.tracker_node import TrackerNode
from validation_pkg.recording.recorder import Recording
from validation_pkg.recording.recorder_node import RecorderNodeConfig
from validation_pkg.truth.kinematics_node import KinematicsNode

IDLE_FUNCTIONS = {'sleep', 'wait', '_wait_for_tstate_lock'}


def _frames(count: int) -> tuple[list[Any], Any, list[tuple[dict, dict]]]:
    """Return `count` rendered frames (rgb), K, and their joint states (psm, ecm)."""
    rgbs, joints = [], []
    with Simulator(load_scenario('suture')) as sim:
        for _ in range(count):
            frame = sim.step()
            rgbs.append(frame.rgb)
            joints.append((dict(frame.joint_positions), dict(frame.joint_velocities)))
        k = sim.K.copy()
    return rgbs, k, joints


def self_times(session: Any) -> list[tuple[str, float]]:
    """Return (function at file:line, own seconds) of a pyinstrument session, largest first."""
    totals: dict[str, float] = defaultdict(float)

    def walk(frame: Any) -> None:
        name = frame.function or '?'
        own = frame.total_self_time
        for child in frame.children:
            if child.function == '[self]':  # pyinstrument's own-time leaf of this frame
                own += child.time
            else:
                walk(child)
        if name not in IDLE_FUNCTIONS:
            where = f'{name} ({Path(frame.file_path_short or "?").name}:{frame.line_no})'
            totals[where] += own

    root = session.root_frame()
    if root is not None:
        walk(root)
    return sorted(totals.items(), key=lambda kv: -kv[1])


def profile(fn: Callable[[], tuple[int, float]], html: Path | None, name: str
            ) -> dict[str, Any]:
    """
    Run fn once plain, once under pyinstrument; return ms per frame and the top functions.

    fn returns (frames done, seconds busy: its wall time less any pacing sleep).
    """
    # once without the profiler: the true time per frame (the profiler slows Python down)
    plain_frames, plain_s = fn()
    profiler = Profiler(interval=0.001)
    t0 = time.perf_counter()
    profiler.start()
    frames, _ = fn()
    profiler.stop()
    wall_s = time.perf_counter() - t0
    tops = self_times(profiler.last_session)
    busy_s = sum(s for _, s in tops)
    if html is not None:
        html.mkdir(parents=True, exist_ok=True)
        write_text_atomic(html / f'{name}.html', profiler.output_html())
    return {'frames': frames, 'wall_s': wall_s, 'ms_per_frame': 1e3 * plain_s / plain_frames,
            'busy_ms_per_frame': 1e3 * busy_s / frames,
            'top': [{'function': f, 'ms_per_frame': 1e3 * s / frames,
                     'share': s / busy_s if busy_s else 0.0} for f, s in tops[:8]]}


def _image_msg(rgb: Any, t_ns: int) -> Any:
    img = Image()
    img.header.stamp = ns_to_stamp(t_ns)
    img.header.frame_id = OPTICAL_FRAME
    img.height, img.width = rgb.shape[:2]
    img.encoding, img.step = 'rgb8', rgb.shape[1] * 3
    img.data = rgb.tobytes()
    return img


def _camera_info(k: Any, width: int, height: int) -> Any:
    info = CameraInfo()
    info.width, info.height = width, height
    info.k = [float(v) for v in k.reshape(-1)]
    info.p = [float(k[0, 0]), 0.0, float(k[0, 2]), 0.0, 0.0, float(k[1, 1]), float(k[1, 2]),
              0.0, 0.0, 0.0, 1.0, 0.0]
    info.d = [0.0] * 5
    info.distortion_model = 'plumb_bob'
    return info


def _joint_state(t_ns: int, names: list[str], prefix: str, pos: dict, vel: dict) -> Any:
    js = JointState()
    js.header.stamp = ns_to_stamp(t_ns)
    js.name = list(names)
    js.position = [float(pos[prefix + n]) for n in names]
    js.velocity = [float(vel[prefix + n]) for n in names]
    return js


PERIOD_NS = 33_333_333


def target_tracker(rgbs: list, k: Any, joints: list, ctx: Any, html: Path | None
                   ) -> dict[str, Any]:
    """Profile Tracker.track per frame."""
    cv2.setNumThreads(1)
    tracker = Tracker(TrackerConfig(), k)

    def run() -> tuple[int, float]:
        t0 = time.perf_counter()
        for _ in range(3):
            for rgb in rgbs:
                tracker.track(rgb)
        return 3 * len(rgbs), time.perf_counter() - t0
    return profile(run, html, 'tracker')


def target_tracker_node(rgbs: list, k: Any, joints: list, ctx: Any, html: Path | None
                        ) -> dict[str, Any]:
    """Profile tracker_node's per-image work (deserialize, _process), paced at 30 Hz."""
    node = TrackerNode(context=ctx)
    try:
        h, w = rgbs[0].shape[:2]
        node._on_camera_info(_camera_info(k, w, h))
        wire = [serialize_message(_image_msg(rgb, 10**9 + i * PERIOD_NS))
                for i, rgb in enumerate(rgbs)]

        def run() -> tuple[int, float]:
            start = time.monotonic()
            busy_s = 0.0
            for i, data in enumerate(wire):
                t0 = time.perf_counter()
                msg = deserialize_message(data, Image)
                node._process(msg, time.perf_counter())
                busy_s += time.perf_counter() - t0
                pause = start + (i + 1) / 30.0 - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
            return len(wire), busy_s
        return profile(run, html, 'tracker_node')
    finally:
        node.destroy_node()


def target_recorder(rgbs: list, k: Any, joints: list, ctx: Any, html: Path | None
                    ) -> dict[str, Any]:
    """Profile the recorder's callback (submit) and its writer (BagWriter.write)."""
    h, w = rgbs[0].shape[:2]
    psm_names = ['outer_yaw', 'outer_pitch', 'outer_insertion', 'outer_roll', 'outer_wrist_pitch',
                 'outer_wrist_yaw']
    per_frame = []
    for i, rgb in enumerate(rgbs):
        t_ns = 10**9 + i * PERIOD_NS
        info = _camera_info(k, w, h)
        info.header.stamp = ns_to_stamp(t_ns)
        js = _joint_state(t_ns, psm_names, '', dict.fromkeys(psm_names, 0.1),
                          dict.fromkeys(psm_names, 0.0))
        per_frame.append([(IMAGE_TOPIC, serialize_message(_image_msg(rgb, t_ns))),
                          (CAMERA_INFO_TOPIC, serialize_message(info)),
                          (PSM_JS_TOPIC, serialize_message(js)),
                          (ECM_JS_TOPIC, serialize_message(js)),
                          (PSM_JAW_JS_TOPIC, serialize_message(js))])
    types = {IMAGE_TOPIC: 'sensor_msgs/msg/Image',
             CAMERA_INFO_TOPIC: 'sensor_msgs/msg/CameraInfo',
             PSM_JS_TOPIC: 'sensor_msgs/msg/JointState',
             ECM_JS_TOPIC: 'sensor_msgs/msg/JointState',
             PSM_JAW_JS_TOPIC: 'sensor_msgs/msg/JointState'}
    with tempfile.TemporaryDirectory(prefix='bench_profile_') as tmp:
        rec = Recording(str(Path(tmp) / 'submit'))
        for topic, msg_type in types.items():
            rec.add_topic(topic, msg_type, [])

        def run_submit() -> tuple[int, float]:
            t0 = time.perf_counter()
            for i, msgs in enumerate(per_frame * 3):
                for topic, data in msgs:
                    rec.submit(topic, data, 10**9 + i * PERIOD_NS, 10**9 + i * PERIOD_NS, i + 1)
            return 3 * len(per_frame), time.perf_counter() - t0
        out = {'callback_submit': profile(run_submit, html, 'recorder_submit')}
        rec.stop()
        runs = iter(range(100))
        level = [RecorderNodeConfig().compression_level]

        def run_write() -> tuple[int, float]:
            t0 = time.perf_counter()
            writer = BagWriter(Path(tmp) / f'write_{next(runs)}', compression_level=level[0])
            for topic, msg_type in types.items():
                writer.add_topic(topic, msg_type)
            for i, msgs in enumerate(per_frame * 3):
                for topic, data in msgs:
                    writer.write(topic, data, 10**9 + i * PERIOD_NS, 10**9 + i * PERIOD_NS)
            writer.close()
            return 3 * len(per_frame), time.perf_counter() - t0
        out['writer'] = profile(run_write, html, 'recorder_writer')
        level[0] = 1   # zstd's fastest level, for the ratio
        out['writer_zstd_level_1'] = profile(run_write, html, 'recorder_writer_level_1')
    return out


def target_kinematics(rgbs: list, k: Any, joints: list, ctx: Any, html: Path | None
                      ) -> dict[str, Any]:
    """Profile kinematics_node's callback per PSM joint state."""
    node = KinematicsNode(context=ctx)
    try:
        pos, vel = joints[0]
        node._on_ecm(_joint_state(10**9, ECM_DVRK_NAMES, ECM_PREFIX, pos, vel))
        wire = [serialize_message(_joint_state(10**9 + i * PERIOD_NS, PSM_DVRK_NAMES,
                                               PSM_PREFIX, p, v))
                for i, (p, v) in enumerate(joints)]

        def run() -> tuple[int, float]:
            t0 = time.perf_counter()
            n = 0
            for _ in range(10):
                for data in wire:
                    node._on_psm(deserialize_message(data, JointState))
                    n += 1
            return n, time.perf_counter() - t0
        return profile(run, html, 'kinematics')
    finally:
        node.destroy_node()


def target_sim_node(rgbs: list, k: Any, joints: list, ctx: Any, html: Path | None
                    ) -> dict[str, Any]:
    """Profile sim_node's frame: sim.step (physics and render) and _publish."""
    node = SimNode(context=ctx, parameter_overrides=[
        Parameter('duration_s', value=60.0), Parameter('real_time_factor', value=0.0),
        Parameter('start_delay_s', value=0.0), Parameter('min_readers', value=0)])
    try:
        node.sim.step()

        def run() -> tuple[int, float]:
            t0 = time.perf_counter()
            for _ in range(len(rgbs)):
                node._publish(node.sim.step())
            return len(rgbs), time.perf_counter() - t0
        return profile(run, html, 'sim_node')
    finally:
        node.destroy_node()


TARGETS = {'tracker': target_tracker, 'tracker_node': target_tracker_node,
           'recorder': target_recorder, 'kinematics': target_kinematics,
           'sim_node': target_sim_node}


def format_profile(name: str, r: dict[str, Any], top: int = 3) -> str:
    """Return one target's ms per frame and top functions as text."""
    lines = [f'{name}: {r["ms_per_frame"]:.3f} ms per frame ({r["frames"]} frames; under the '
             f'profiler {r["busy_ms_per_frame"]:.3f} ms; shares below are of that)']
    for t in r['top'][:top]:
        lines.append(f'    {t["ms_per_frame"]:8.3f} ms  {100 * t["share"]:5.1f} %  '
                     f'{t["function"]}')
    return '\n'.join(lines)


def run_profiles(frames: int, only: list[str], html: Path | None) -> dict[str, Any]:
    """Render the frames once, then run each target; return the results."""
    print(f'bench_profile: rendering {frames} frames ...', file=sys.stderr, flush=True)
    rgbs, k, joints = _frames(frames)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    results: dict[str, Any] = {}
    try:
        for name in only:
            print(f'bench_profile: {name} ...', file=sys.stderr, flush=True)
            results[name] = TARGETS[name](rgbs, k, joints, ctx, html)
    finally:
        rclpy.try_shutdown(context=ctx)
    return results


def format_results(results: dict[str, Any], top: int) -> str:
    """Return every target's ms per frame and top functions as text."""
    parts = []
    for name, r in results.items():
        if name == 'recorder':
            parts += [format_profile(f'recorder {part}', rr, top) for part, rr in r.items()]
        else:
            parts.append(format_profile(name, r, top))
    return '\n'.join(parts)


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of bench_profile."""
    p = argparse.ArgumentParser(prog='bench_profile', description=__doc__.split('\n\n')[0])
    p.add_argument('--frames', type=int, default=90, help='frames rendered (default 90)')
    p.add_argument('--only', default='', help=f'targets, comma-separated ({",".join(TARGETS)})')
    p.add_argument('--top', type=int, default=5, help='functions shown per target')
    p.add_argument('--html', type=Path, default=None, help='write pyinstrument HTML here')
    add_json_option(p)
    return p


def _run(args: argparse.Namespace) -> int:
    only = [t for t in args.only.split(',') if t] or list(TARGETS)
    unknown = [t for t in only if t not in TARGETS]
    require(not unknown and args.frames >= 2,
            f'unknown target(s) {unknown} or --frames < 2')
    if args.html is not None:
        check_outputs([args.html / f'{name}.html' for name in only], force=args.force,
                      option='--html')
    results = run_profiles(args.frames, only, args.html)
    return report(format_results(results, args.top), results, args.json)


def main(argv: list[str] | None = None) -> int:
    """Profile the live path's stages and print the top functions of each."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
