"""
Faults, issue 7: retrack_bag on bad recordings and bad options, as a subprocess.

Every known error must be one line on stderr starting 'retrack_bag: error:', exit code 1, no
traceback, and no output bag left behind; damaged but usable input is re-tracked with a
warning. Complements tracker_pkg/test/test_tracker_retrack.py (missing path, non-MCAP file,
folder without metadata.yaml, library-level errors) with the cases it leaves out.
"""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys
from typing import Callable

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, Image
from tracker_pkg.core.synthetic_scene import render_scene, SyntheticScene
from tracker_pkg.image_conversion import fill_image_msg

EXE = Path(sys.executable).parent / 'retrack_bag'
IMAGE = '/ECM/camera/image_raw'
INFO = '/ECM/camera/camera_info'
ESTIMATE = '/PSM1/tracker/marker_pose'
K = [400.0, 0.0, 159.5, 0.0, 400.0, 119.5, 0.0, 0.0, 1.0]
FRAMES = 8


def _stamped(msg, t_ns: int):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.header.frame_id = 'ECM_camera_optical'
    return msg


def good_image(i: int) -> bytes:
    """Return the CDR of a 320x240 rgb8 frame with the band in view."""
    rgb = render_scene(SyntheticScene(center_px=(150.0 + 3 * i, 120.0), angle_deg=10.0 + i,
                                      width=320, height=240))
    return serialize_message(_stamped(fill_image_msg(Image(), rgb), 10**9 + i * 33_333_333))


def camera_info(t_ns: int, k: list[float] = K) -> bytes:
    """Return the CDR of a camera info with the given K."""
    info = _stamped(CameraInfo(), t_ns)
    info.width, info.height, info.k = 320, 240, k
    return serialize_message(info)


def write_bag(path: Path, images: bool = True, info_k: list[float] | None = K,
              extra_images: list[bytes] = ()) -> Path:
    """Write a small recording: camera info and images only (no truth, no estimates)."""
    with BagWriter(path) as writer:
        writer.add_topic(IMAGE, 'sensor_msgs/msg/Image')
        if info_k is not None:
            writer.add_topic(INFO, 'sensor_msgs/msg/CameraInfo')
        for i in range(FRAMES):
            t_ns = 10**9 + i * 33_333_333
            if info_k is not None:
                writer.write(INFO, camera_info(t_ns, info_k), t_ns)
            if images:
                writer.write(IMAGE, good_image(i), t_ns + 1000)
        for j, data in enumerate(extra_images):
            writer.write(IMAGE, data, 2 * 10**9 + j)
    return path


def run(*args: str) -> subprocess.CompletedProcess:
    """Run retrack_bag with --no-progress."""
    return subprocess.run([str(EXE), *args, '--no-progress'], env=os.environ.copy(),
                          capture_output=True, text=True, timeout=120)


def assert_one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    """Assert exit 1, no traceback, one stderr line 'retrack_bag: error: ...' with fragments."""
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith('retrack_bag: error: '), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope='module')
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_bag(tmp_path_factory.mktemp('retrack_faults') / 'good')


def _copy(good: Path, folder: Path, name: str) -> Path:
    bag = folder / name
    shutil.copytree(good, bag)
    return bag


def _empty_bag(good: Path, d: Path) -> Path:
    with BagWriter(d / 'empty'):
        pass
    return d / 'empty'


def _topics_without_messages(good: Path, d: Path) -> Path:
    with BagWriter(d / 'silent') as writer:
        writer.add_topic(IMAGE, 'sensor_msgs/msg/Image')
        writer.add_topic(INFO, 'sensor_msgs/msg/CameraInfo')
    return d / 'silent'


def _no_camera_info(good: Path, d: Path) -> Path:
    return write_bag(d / 'noinfo', info_k=None)


def _zero_focal(good: Path, d: Path) -> Path:
    return write_bag(d / 'zerofocal', info_k=[0.0] * 9)


def _nan_focal(good: Path, d: Path) -> Path:
    return write_bag(d / 'nanfocal', info_k=[float('nan')] + K[1:])


def _not_mcap_in_bag(good: Path, d: Path) -> Path:
    bag = _copy(good, d, 'garbage')
    next(bag.glob('*.mcap')).write_bytes(b'PNG? no, not an MCAP file either' * 20)
    return bag


def _empty_mcap_in_bag(good: Path, d: Path) -> Path:
    bag = _copy(good, d, 'zero')
    next(bag.glob('*.mcap')).write_bytes(b'')
    return bag


def _cut_to_header(good: Path, d: Path) -> Path:
    bag = _copy(good, d, 'stub')
    mcap = next(bag.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:40])
    return bag


def _metadata_not_rosbag2(good: Path, d: Path) -> Path:
    bag = _copy(good, d, 'badmeta')
    (bag / 'metadata.yaml').write_text('just: a mapping\n')
    return bag


def _metadata_names_missing_file(good: Path, d: Path) -> Path:
    bag = _copy(good, d, 'moved')
    next(bag.glob('*.mcap')).rename(bag / 'elsewhere.bin')
    return bag


BAD_RECORDINGS = [
    (_empty_bag, ('no images on /ECM/camera/image_raw',)),
    (_topics_without_messages, ('no images on /ECM/camera/image_raw',)),
    (_no_camera_info, ('no valid camera info',)),
    (_zero_focal, ('no valid camera info',)),
    (_nan_focal, ('no valid camera info',)),
    (_not_mcap_in_bag, ('good_0.mcap', 'not an MCAP file')),
    (_empty_mcap_in_bag, ('empty',)),
    (_cut_to_header, ('stub',)),
    (_metadata_not_rosbag2, ('metadata.yaml',)),
    (_metadata_names_missing_file, ('good_0.mcap',)),
]


@pytest.mark.parametrize('make, fragments', BAD_RECORDINGS,
                         ids=[m.__name__.strip('_') for m, _ in BAD_RECORDINGS])
def test_bad_recording_is_one_line_and_no_output(good: Path, tmp_path: Path,
                                                 make: Callable[[Path, Path], Path],
                                                 fragments: tuple[str, ...]) -> None:
    src = make(good, tmp_path)
    out = tmp_path / 'out'
    assert_one_line_error(run(str(src), str(out)), *fragments)
    assert not out.exists()


def test_existing_output_is_refused_and_left_alone(good: Path, tmp_path: Path) -> None:
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    assert_one_line_error(run(str(good), str(out)), 'exists already')
    assert [p.name for p in out.iterdir()] == ['keep.txt']


def test_output_below_a_regular_file_says_why(good: Path, tmp_path: Path) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    line = assert_one_line_error(run(str(good), str(blocker / 'out')), 'not a directory')
    assert 'exists already' not in line


@pytest.mark.parametrize('option, fragment', [
    ('--params-file', 'params file not found'),
    ('--calibration-file', 'calibration file not found'),
])
def test_missing_option_files_are_one_line(good: Path, tmp_path: Path, option: str,
                                           fragment: str) -> None:
    out = tmp_path / 'out'
    assert_one_line_error(run(str(good), str(out), option, str(tmp_path / 'none.yaml')),
                          fragment)
    assert not out.exists()


def test_params_file_that_is_not_yaml_is_one_line(good: Path, tmp_path: Path) -> None:
    params = tmp_path / 'params.yaml'
    params.write_text('/**: [unclosed\n')
    assert_one_line_error(run(str(good), str(tmp_path / 'out'), '--params-file', str(params)),
                          'params.yaml')


def test_image_topic_of_another_type_is_one_line(good: Path, tmp_path: Path) -> None:
    assert_one_line_error(run(str(good), str(tmp_path / 'out'), '--image-topic', INFO),
                          'sensor_msgs/msg/CameraInfo')


def test_bag_without_truth_or_estimates_is_retracked(good: Path, tmp_path: Path) -> None:
    out = tmp_path / 'out'
    proc = run(str(good), str(out))
    assert proc.returncode == 0, proc.stderr
    with BagReader(out) as reader:
        assert reader.topics[ESTIMATE].message_count == FRAMES


def test_malformed_and_undecodable_images_are_counted_and_the_rest_tracked(
        tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    wrong = _stamped(Image(height=2, width=2, encoding='mono8', step=2, data=bytes(4)), 5)
    short = _stamped(Image(height=240, width=320, encoding='rgb8', step=960,
                           data=bytes(100)), 6)
    good_cdr = good_image(0)
    cut_cdr = good_cdr[:len(good_cdr) // 3]
    noise = rng.integers(0, 256, 300, dtype=np.uint8).tobytes()
    bag = write_bag(tmp_path / 'mixed', extra_images=[
        serialize_message(wrong), serialize_message(short), cut_cdr, noise])
    out = tmp_path / 'out'
    proc = run(str(bag), str(out))
    assert proc.returncode == 0 and 'Traceback' not in proc.stderr, proc.stderr
    assert f'{FRAMES + 4} images, {FRAMES} estimates' in proc.stdout, proc.stdout
    with BagReader(out) as reader:
        assert reader.topics[ESTIMATE].message_count == FRAMES


def test_only_malformed_images_give_no_estimates_and_no_crash(tmp_path: Path) -> None:
    wrong = _stamped(Image(height=2, width=2, encoding='32FC1', step=8, data=bytes(16)), 5)
    bag = write_bag(tmp_path / 'allbad', images=False,
                    extra_images=[serialize_message(wrong)] * 5)
    proc = run(str(bag), str(tmp_path / 'out'))
    assert proc.returncode == 0 and 'Traceback' not in proc.stderr, proc.stderr
    assert '5 images, 0 estimates' in proc.stdout and '5 bad images' in proc.stdout, proc.stdout
