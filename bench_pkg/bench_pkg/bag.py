"""
Bag benchmark: how fast bag_pkg writes and reads a recording of 640x480 images, without ROS.

Writes a synthetic recording (per camera frame: one rgb8 image of a rendered-looking scene,
a camera info, three joint states, two truth poses, one estimate) with BagWriter, and for
reference the same bytes with the mcap library's own Writer (one chunk stream, no lanes), both
at zstd level 1 (BagWriter's default) and level 3 (the library's only level), so that the two
writers are compared at equal levels; then reads it back: the small channels only (what the
scorer reads) and everything, from the MCAP bag and from the same messages in a sqlite3
(.db3) bag written with rosbags (which BagReader reads through rosbags' rosbag2 reader).
Prints MB/s of message bytes written and GB/s of bag read; ``--json FILE`` writes the same.
Run: ``bench_bag [--frames N] [--quick] [--json FILE]``.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import shutil
import sys
import tempfile
import time
from typing import Dict, Iterator, List, Optional, Tuple

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from bench_pkg.report import add_json_option, bench_main, report, require, text_table
import mcap.writer
from mcap.writer import CompressionType, Writer
import numpy as np
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import get_typestore, Stores
import zstandard

# The mcap library's Writer always compresses with zstandard.compress at its default level.
MCAP_LIBRARY_ZSTD_LEVEL = 3
LEVELS = (1, MCAP_LIBRARY_ZSTD_LEVEL)

IMAGE = '/ECM/camera/image_raw'
SMALL_TOPICS = {'/ECM/camera/camera_info': ('sensor_msgs/msg/CameraInfo', 300),
                '/PSM1/measured_js': ('sensor_msgs/msg/JointState', 220),
                '/PSM1/jaw/measured_js': ('sensor_msgs/msg/JointState', 90),
                '/ECM/measured_js': ('sensor_msgs/msg/JointState', 180),
                '/PSM1/truth/marker_pose': ('geometry_msgs/msg/PoseStamped', 100),
                '/PSM1/truth/tool_tip_pose': ('geometry_msgs/msg/PoseStamped', 100),
                '/PSM1/tracker/marker_pose': ('geometry_msgs/msg/PoseStamped', 100)}


def synthetic_frames(count: int, width: int, height: int, seed: int = 0) -> List[bytes]:
    """Return `count` CDR-like Image payloads of a smooth scene with a moving band and noise."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width]
    background = np.stack([(xx * 0.2 + 60), (yy * 0.15 + 50), (xx * 0.05 + yy * 0.05 + 40)],
                          axis=-1).astype(np.uint8)
    header = bytes([0, 1, 0, 0]) + bytes(8) + (19).to_bytes(4, 'little') + \
        b'ECM_camera_optical\0' + bytes(1)
    header += height.to_bytes(4, 'little') + width.to_bytes(4, 'little')
    header += (5).to_bytes(4, 'little') + b'rgb8\0' + bytes(3) + bytes(1) + bytes(3)
    header += (width * 3).to_bytes(4, 'little') + (width * height * 3).to_bytes(4, 'little')
    frames = []
    for i in range(count):
        image = background.copy()
        x0 = (i * 7) % max(1, width - 60)
        image[height // 3:height // 3 + 40, x0:x0 + 60] = (30, 200, 60)   # the coloured band
        noise = rng.integers(0, 4, image.shape, dtype=np.uint8)           # sensor noise
        frames.append(header + (image + noise).tobytes())
    return frames


def _messages(frames: List[bytes], period_ns: int = 33_333_333
              ) -> Iterator[Tuple[str, bytes, int]]:
    """Yield (topic, data, log_time_ns) of the recording, in receive order."""
    small = {topic: bytes(size) for topic, (_, size) in SMALL_TOPICS.items()}
    for i, image in enumerate(frames):
        t = 1_000_000_000 + i * period_ns
        yield IMAGE, image, t
        for k, (topic, data) in enumerate(small.items()):
            yield topic, data, t + 1000 * (k + 1)


def write_with_bag_pkg(path: Path, frames: List[bytes], compression: str,
                       level: int = 1) -> Tuple[float, int]:
    """Write the recording with BagWriter at a zstd level; return (seconds, message bytes)."""
    start = time.perf_counter()
    total = 0
    with BagWriter(path, compression=compression, compression_level=level) as writer:
        writer.add_topic(IMAGE, 'sensor_msgs/msg/Image')
        for topic, (msg_type, _) in SMALL_TOPICS.items():
            writer.add_topic(topic, msg_type)
        for topic, data, t in _messages(frames):
            writer.write(topic, data, t, t)
            total += len(data)
    return time.perf_counter() - start, total


class _ZstdAtLevel:
    """Stands in for the zstandard module inside mcap.writer: compress() at a given level."""

    def __init__(self, level: int) -> None:
        self.level = level

    def compress(self, data: bytes) -> bytes:
        return zstandard.compress(data, self.level)


def write_with_mcap_library(path: Path, frames: List[bytes],
                            level: int = MCAP_LIBRARY_ZSTD_LEVEL) -> float:
    """Write the same messages with mcap.writer.Writer (zstd, 4 MiB chunks); return seconds."""
    # The Writer has no level option: for another level its module's zstandard is swapped
    # for the benchmark's run only.
    library_zstd = mcap.writer.zstandard
    mcap.writer.zstandard = _ZstdAtLevel(level)
    try:
        return _write_with_mcap_library(path, frames)
    finally:
        mcap.writer.zstandard = library_zstd


def _write_with_mcap_library(path: Path, frames: List[bytes]) -> float:
    start = time.perf_counter()
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=4 * 2**20, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library='bench')
        schema = writer.register_schema('x', 'ros2msg', b'')
        ids = {topic: writer.register_channel(topic, 'cdr', schema)
               for topic in [IMAGE, *SMALL_TOPICS]}
        for topic, data, t in _messages(frames):
            writer.add_message(ids[topic], t, data, t)
        writer.finish()
    return time.perf_counter() - start


def write_db3_copy(bag: Path, path: Path) -> int:
    """Write the messages of `bag` as a sqlite3 bag with rosbags; return its bytes."""
    store = get_typestore(Stores.ROS2_JAZZY)
    with BagReader(bag) as reader, RosbagsWriter(
            path, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {name: writer.add_connection(name, info.msg_type, typestore=store)
                 for name, info in reader.topics.items()}
        for msg in reader.messages():
            writer.write(conns[msg.topic], msg.log_time_ns, msg.data)
    return sum(f.stat().st_size for f in path.glob('*.db3'))


def read_timed(path: Path, topics: Optional[List[str]]) -> Tuple[float, int, int]:
    """Read messages; return (seconds, messages, chunks decompressed)."""
    start = time.perf_counter()
    with BagReader(path) as reader:
        count = sum(1 for _ in reader.messages(topics))
        chunks = reader.chunks_read
    return time.perf_counter() - start, count, chunks


def run_benchmark(frames: int = 300, width: int = 640, height: int = 480,
                  workdir: Optional[Path] = None) -> Dict[str, float]:
    """Run the benchmark; return the figures as a flat dict."""
    images = synthetic_frames(frames, width, height)
    base = Path(tempfile.mkdtemp(prefix='bench_bag_', dir=workdir))
    try:
        results: Dict[str, float] = {'frames': frames, 'width': width, 'height': height}
        for compression in ('zstd', 'none'):
            seconds, total = write_with_bag_pkg(base / f'bag_{compression}', images,
                                                compression)
            results[f'write_{compression}_MBps'] = total / seconds / 1e6
            results[f'write_{compression}_fps'] = frames / seconds
        results['message_MB'] = total / 1e6
        for level in LEVELS:
            seconds, _ = write_with_bag_pkg(base / f'bag_zstd{level}', images, 'zstd', level)
            results[f'write_zstd{level}_MBps'] = total / seconds / 1e6
            path = base / f'reference_zstd{level}.mcap'
            seconds = write_with_mcap_library(path, images, level)
            results[f'write_mcap_library_zstd{level}_MBps'] = total / seconds / 1e6
            results[f'mcap_library_zstd{level}_MB'] = path.stat().st_size / 1e6
            size = sum(f.stat().st_size for f in (base / f'bag_zstd{level}').iterdir())
            results[f'bag_zstd{level}_MB'] = size / 1e6
        # The reference run_bench reports next to write_zstd_MBps: the same level (1).
        results['write_mcap_library_zstd_MBps'] = results['write_mcap_library_zstd1_MBps']
        bag = base / 'bag_zstd'
        size = sum(f.stat().st_size for f in bag.iterdir())
        results['bag_MB'] = size / 1e6
        results['compression_ratio'] = total / size
        for label, topics in (('small', list(SMALL_TOPICS)), ('all', None)):
            seconds, count, chunks = read_timed(bag, topics)
            results[f'read_{label}_s'] = seconds
            results[f'read_{label}_GBps_of_bag'] = size / seconds / 1e9
            results[f'read_{label}_messages'] = count
            results[f'read_{label}_chunks'] = chunks
        results['db3_MB'] = write_db3_copy(bag, base / 'bag_db3') / 1e6
        for label, topics in (('small', list(SMALL_TOPICS)), ('all', None)):
            seconds, count, _ = read_timed(base / 'bag_db3', topics)
            expected = results[f'read_{label}_messages']
            require(count == expected, f'the .db3 copy gave {count} messages, not {expected}')
            results[f'read_db3_{label}_s'] = seconds
        return results
    finally:
        shutil.rmtree(base, ignore_errors=True)


def format_table(results: Dict[str, float]) -> str:
    """Return the figures as a small table."""
    r = results
    rows = [
        ('write, bag_pkg zstd-1 (MB/s of messages)', f'{r["write_zstd_MBps"]:.0f}',
         f'{r["write_zstd_fps"]:.0f} frames/s'),
        ('write, bag_pkg uncompressed (MB/s)', f'{r["write_none_MBps"]:.0f}',
         f'{r["write_none_fps"]:.0f} frames/s'),
    ]
    for level in LEVELS:
        rows += [
            (f'write at zstd-{level}: bag_pkg (MB/s)', f'{r[f"write_zstd{level}_MBps"]:.0f}',
             f'{r[f"bag_zstd{level}_MB"]:.1f} MB'),
            (f'write at zstd-{level}: mcap library Writer (MB/s)',
             f'{r[f"write_mcap_library_zstd{level}_MBps"]:.0f}',
             f'{r[f"mcap_library_zstd{level}_MB"]:.1f} MB'
             + (' (its own level)' if level == MCAP_LIBRARY_ZSTD_LEVEL else '')),
        ]
    rows += [
        ('read small channels only (GB/s of bag)', f'{r["read_small_GBps_of_bag"]:.2f}',
         f'{r["read_small_chunks"]} chunks, {r["read_small_messages"]} msgs'),
        ('read everything (GB/s of bag)', f'{r["read_all_GBps_of_bag"]:.2f}',
         f'{r["read_all_chunks"]} chunks, {r["read_all_messages"]} msgs'),
        ('read small channels only, MCAP / .db3 (ms)',
         f'{r["read_small_s"] * 1e3:.1f}', f'{r["read_db3_small_s"] * 1e3:.1f} ms from .db3'),
        ('read everything, MCAP / .db3 (s)', f'{r["read_all_s"]:.2f}',
         f'{r["read_db3_all_s"]:.2f} s from .db3 ({r["db3_MB"]:.0f} MB, uncompressed)'),
    ]
    head = (f'bench_bag: {r["frames"]} frames {r["width"]}x{r["height"]} rgb8, '
            f'{r["message_MB"]:.0f} MB of messages, bag {r["bag_MB"]:.0f} MB '
            f'(ratio {r["compression_ratio"]:.1f})')
    return head + '\n' + text_table(rows, right={1}, indent='  ')


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of bench_bag."""
    parser = argparse.ArgumentParser(prog='bench_bag', description=__doc__.strip().split('\n')[0])
    parser.add_argument('--frames', type=int, default=300, help='camera frames (default 300)')
    parser.add_argument('--quick', action='store_true', help='60 frames (a smoke test)')
    parser.add_argument('--width', type=int, default=640)
    parser.add_argument('--height', type=int, default=480)
    parser.add_argument('--workdir', type=Path, default=None,
                        help='where to write the temporary bags (default: system temp)')
    add_json_option(parser)
    return parser


def _run(args: argparse.Namespace) -> int:
    frames = 60 if args.quick else args.frames
    require(frames >= 1 and args.width >= 1 and args.height >= 1,
            '--frames, --width and --height must be positive')
    results = run_benchmark(frames, args.width, args.height, args.workdir)
    return report(format_table(results), results, args.json)


def main(argv: Optional[List[str]] = None) -> int:
    """Run bench_bag from the command line; return the exit code."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
