"""
Faults: score_bag and calibrate_tracker on bad recordings and options, as subprocesses.

Every known error must be one line on stderr ('score_bag: error: ...' or
'calibrate_tracker: error: ...'), exit code 1 and no traceback, and calibrate_tracker must not
leave a file behind; a truncated recording is used up to the damage with warnings. Complements
validation_pkg/test/test_validation_score_cli.py and test_validation_calibration.py, which run
score_bag through most of these inputs but calibrate_tracker through three only.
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
from geometry_msgs.msg import PoseStamped
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

TRUTH = '/PSM1/truth/marker_pose'
ESTIMATE = '/PSM1/tracker/marker_pose'
INFO = '/ECM/camera/camera_info'
TOOLS = {
    'score_bag': [sys.executable, '-m', 'validation_pkg.scoring.score_cli'],
    'calibrate_tracker': [str(Path(sys.executable).parent / 'calibrate_tracker')],
}


def run(tool: str, bag: Path | str, out: Path, *options: str) -> subprocess.CompletedProcess:
    """Run score_bag (--no-plots) or calibrate_tracker on a bag, output into out."""
    if tool == 'score_bag':
        args = [str(bag), '--out', str(out), '--no-plots', *options]
    else:
        args = [str(bag), '--out', str(out), *options]
    return subprocess.run(TOOLS[tool] + args, env=os.environ.copy(), capture_output=True,
                          text=True, timeout=120)


def assert_one_line_error(proc: subprocess.CompletedProcess, tool: str,
                          *fragments: str) -> str:
    """Assert exit 1, no traceback, one stderr line '<tool>: error: ...' holding fragments."""
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'{tool}: error: '), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def copy_bag(src: Path, dst: Path, topic: str,
             change: Callable[[PoseStamped], PoseStamped | None]) -> Path:
    """Copy a bag, passing each pose of one topic through change (None: leave it out)."""
    with BagReader(src) as reader, BagWriter(dst) as writer:
        for name, info in reader.topics.items():
            writer.add_topic(name, info.msg_type, info.offered_qos_profiles)
        for m in reader.messages():
            data = m.data
            if m.topic == topic:
                pose = change(deserialize_message(data, PoseStamped))
                if pose is None:
                    continue
                data = serialize_message(pose)
            writer.write(m.topic, data, m.log_time_ns, m.publish_time_ns)
    return dst


def copy_bag_without_messages_of(src: Path, dst: Path, topic: str) -> Path:
    """Copy a bag, keeping the topic itself but none of its messages."""
    return copy_bag(src, dst, topic, lambda pose: None)


@pytest.fixture(scope='module')
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('score_calibrate_faults') / 'good'
    write_synthetic_bag(path, SyntheticSpec(frames=60, pixel_noise_px=0.5,
                                            image_payload_size=(32, 24)))
    return path


def _copy(good: Path, d: Path, name: str) -> Path:
    shutil.copytree(good, d / name)
    return d / name


def _missing(good: Path, d: Path) -> Path:
    return d / 'missing'


def _plain_folder(good: Path, d: Path) -> Path:
    (d / 'plain').mkdir()
    (d / 'plain' / 'notes.txt').write_text('hello')
    return d / 'plain'


def _no_metadata(good: Path, d: Path) -> Path:
    bag = _copy(good, d, 'nometa')
    (bag / 'metadata.yaml').unlink()
    return bag


def _not_mcap_in_bag(good: Path, d: Path) -> Path:
    bag = _copy(good, d, 'garbage')
    next(bag.glob('*.mcap')).write_bytes(b'\x89PNG\r\n\x1a\n' + bytes(500))
    return bag


def _not_mcap_file(good: Path, d: Path) -> Path:
    (d / 'notes.mcap').write_text('plain text, not MCAP')
    return d / 'notes.mcap'


def _empty_mcap(good: Path, d: Path) -> Path:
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
    (bag / 'metadata.yaml').write_text('- a list\n- not rosbag2\n')
    return bag


def _empty_bag(good: Path, d: Path) -> Path:
    with BagWriter(d / 'empty'):
        pass
    return d / 'empty'


def _topics_without_any_message(good: Path, d: Path) -> Path:
    with BagWriter(d / 'silent') as writer:
        for topic in (TRUTH, ESTIMATE):
            writer.add_topic(topic, 'geometry_msgs/msg/PoseStamped')
        writer.add_topic(INFO, 'sensor_msgs/msg/CameraInfo')
    return d / 'silent'


def _truth_topic_without_messages(good: Path, d: Path) -> Path:
    return copy_bag_without_messages_of(good, d / 'notruth', TRUTH)


def _no_truth_topic(good: Path, d: Path) -> Path:
    write_synthetic_bag(d / 'notruthtopic', SyntheticSpec(frames=20, write_truth=False))
    return d / 'notruthtopic'


def _no_camera_info(good: Path, d: Path) -> Path:
    write_synthetic_bag(d / 'noinfo', SyntheticSpec(frames=20, write_camera_info=False))
    return d / 'noinfo'


def _zero_focal(good: Path, d: Path) -> Path:
    write_synthetic_bag(d / 'zerofocal', SyntheticSpec(frames=20, zero_focal_camera_info=True))
    return d / 'zerofocal'


# Inputs that test_validation_score_cli.py already gives score_bag: calibrate_tracker only.
BAD_FOR_CALIBRATION = [
    (_missing, ('does not exist',)),
    (_plain_folder, ('not a rosbag2 bag',)),
    (_no_metadata, ('metadata.yaml', 'recover_bag')),
    (_not_mcap_in_bag, ('good_0.mcap', 'not an MCAP file')),
    (_empty_mcap, ('empty',)),
    (_cut_to_header, ('stub',)),
    (_empty_bag, ('holds no messages',)),
    (_no_truth_topic, ('no truth pose topic',)),
    (_no_camera_info, ('no camera info topic',)),
    (_zero_focal, ('no valid camera info',)),
]
# Inputs that no test gave either tool.
BAD_FOR_BOTH = [
    (_not_mcap_file, ('notes.mcap', 'not an MCAP file')),
    (_metadata_not_rosbag2, ('metadata.yaml',)),
    (_topics_without_any_message, ('holds no messages',)),
    (_truth_topic_without_messages, ('truth',)),
]
CASES = ([('calibrate_tracker', *case) for case in BAD_FOR_CALIBRATION + BAD_FOR_BOTH]
         + [('score_bag', *case) for case in BAD_FOR_BOTH])


@pytest.mark.parametrize('tool, make, fragments', CASES,
                         ids=[f'{t}-{m.__name__.strip("_")}' for t, m, _ in CASES])
def test_bad_recording_is_one_line_error(good: Path, tmp_path: Path, tool: str,
                                         make: Callable[[Path, Path], Path],
                                         fragments: tuple[str, ...]) -> None:
    bag = make(good, tmp_path)
    out = tmp_path / ('out' if tool == 'score_bag' else 'cal.yaml')
    assert_one_line_error(run(tool, bag, out), tool, *fragments)
    if tool == 'calibrate_tracker':
        assert not out.exists()


def _no_estimate_topic(d: Path) -> Path:
    write_synthetic_bag(d / 'noest', SyntheticSpec(frames=20, write_estimate=False))
    return d / 'noest'


def _no_estimate_messages(d: Path) -> Path:
    write_synthetic_bag(d / 'alllost', SyntheticSpec(frames=20, lost_frames=range(20)))
    return d / 'alllost'


def _stamps_never_match(d: Path) -> Path:
    write_synthetic_bag(d / 'offset', SyntheticSpec(frames=20, estimate_stamp_offset_ns=3_000_000))
    return d / 'offset'


@pytest.mark.parametrize('make, fragment', [
    (_no_estimate_topic, 'no estimate pose topic'),
    (_no_estimate_messages, 'no estimate poses'),
    (_stamps_never_match, 'no estimate stamp matches a truth stamp'),
], ids=['no_estimate_topic', 'no_estimate_messages', 'stamps_never_match'])
def test_calibration_from_estimates_without_usable_estimates(tmp_path: Path, make,
                                                             fragment: str) -> None:
    bag = make(tmp_path)
    out = tmp_path / 'cal.yaml'
    assert_one_line_error(run('calibrate_tracker', bag, out, '--source', 'estimate'),
                          'calibrate_tracker', fragment)
    assert not out.exists()


def test_scoring_without_estimate_messages_is_one_line(tmp_path: Path) -> None:
    assert_one_line_error(run('score_bag', _no_estimate_messages(tmp_path), tmp_path / 'out'),
                          'score_bag', 'no estimate poses')


def test_calibration_auto_source_without_estimates_fits_the_truth(tmp_path: Path) -> None:
    proc = run('calibrate_tracker', _no_estimate_topic(tmp_path), tmp_path / 'cal.yaml')
    assert proc.returncode == 0, proc.stderr
    assert 'image positions: truth' in proc.stdout and (tmp_path / 'cal.yaml').is_file()


@pytest.fixture(scope='module')
def truncated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp('truncated') / 'cut'
    write_synthetic_bag(bag, SyntheticSpec(frames=600, image_payload_size=(32, 24),
                                           chunk_size_bytes=16 * 1024))
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * 0.6)])
    return bag


def test_truncated_recording_is_calibrated_with_a_warning(truncated: Path,
                                                          tmp_path: Path) -> None:
    out = tmp_path / 'cal.yaml'
    proc = run('calibrate_tracker', truncated, out)
    assert proc.returncode == 0 and 'Traceback' not in proc.stderr, proc.stderr
    assert out.is_file()
    warnings = [line for line in proc.stderr.splitlines()
                if line.startswith('calibrate_tracker: warning: ')]
    assert warnings and any('truncated' in line for line in warnings), proc.stderr
    samples = int(proc.stdout.split('calibration from ')[1].split()[0])
    assert 0 < samples < 600


@pytest.mark.parametrize('tool', sorted(TOOLS))
@pytest.mark.parametrize('value', ['nan', 'inf', '-1'])
def test_bad_match_tolerance_is_one_line(good: Path, tmp_path: Path, tool: str,
                                         value: str) -> None:
    out = tmp_path / ('out' if tool == 'score_bag' else 'cal.yaml')
    assert_one_line_error(run(tool, good, out, '--match-tolerance-ms', value), tool,
                          '--match-tolerance-ms')


@pytest.mark.parametrize('value', ['nan', 'inf', '1.0'])
def test_bad_gap_factor_is_one_line(good: Path, tmp_path: Path, value: str) -> None:
    assert_one_line_error(run('score_bag', good, tmp_path / 'out', '--gap-factor', value),
                          'score_bag', '--gap-factor')


@pytest.mark.parametrize('option', ['--estimate-topic', '--truth-topic'])
def test_pose_topic_of_another_type_is_one_line(good: Path, tmp_path: Path,
                                                option: str) -> None:
    assert_one_line_error(run('score_bag', good, tmp_path / 'out', option, INFO), 'score_bag',
                          'sensor_msgs/msg/CameraInfo', 'expected geometry_msgs/msg/PoseStamped')


def test_calibration_file_below_a_regular_file_is_one_line(good: Path, tmp_path: Path) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    assert_one_line_error(run('calibrate_tracker', good, blocker / 'cal.yaml'),
                          'calibrate_tracker', 'cal.yaml', 'cannot write')


def _in_frame(frame_id: str) -> Callable[[PoseStamped], PoseStamped]:
    def change(pose: PoseStamped) -> PoseStamped:
        pose.header.frame_id = frame_id
        return pose
    return change


@pytest.mark.parametrize('tool', sorted(TOOLS))
def test_estimates_in_another_frame_than_the_truth_are_warned_about(
        good: Path, tmp_path: Path, tool: str) -> None:
    bag = copy_bag(good, tmp_path / 'world', ESTIMATE, _in_frame('world'))
    out = tmp_path / ('out' if tool == 'score_bag' else 'cal.yaml')
    proc = run(tool, bag, out)
    assert proc.returncode == 0 and 'Traceback' not in proc.stderr, proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if 'frame world' in line]
    assert len(warnings) == 1 and warnings[0].startswith(f'{tool}: warning: '), proc.stderr
    assert 'ECM_camera_optical' in warnings[0]
    same = run(tool, good, tmp_path / ('same' if tool == 'score_bag' else 'same.yaml'))
    assert same.returncode == 0 and 'frame' not in same.stderr, same.stderr


def _absurd(pose: PoseStamped) -> PoseStamped:
    pose.pose.position.x = 1e300
    return pose


def _absurd_once(index: int) -> Callable[[PoseStamped], PoseStamped]:
    seen = {'n': 0}

    def change(pose: PoseStamped) -> PoseStamped:
        seen['n'] += 1
        return _absurd(pose) if seen['n'] == index + 1 else pose
    return change


# With absurd finite positions the two tools legitimately differ: score_bag scores the image
# series (the estimate's pixels) and only leaves out the paper chain with a warning, exit 0;
# calibrate_tracker has nothing but that fit to deliver, so it refuses, exit 1, no file.
@pytest.mark.parametrize('which', ['every', 'one'])
def test_score_bag_scores_absurd_positions_without_the_paper_chain(
        good: Path, tmp_path: Path, which: str) -> None:
    bag = copy_bag(good, tmp_path / 'absurd', ESTIMATE,
                   _absurd if which == 'every' else _absurd_once(30))
    proc = run('score_bag', bag, tmp_path / 'out')
    assert proc.returncode == 0 and 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines == [line for line in lines if line.startswith('score_bag: warning: ')]
    assert any('paper chain not evaluated: x (eq. 7)' in line for line in lines), lines
    assert (tmp_path / 'out' / 'score.json').is_file()


@pytest.mark.parametrize('which', ['every', 'one'])
def test_calibrate_tracker_refuses_absurd_positions_in_one_line(
        good: Path, tmp_path: Path, which: str) -> None:
    bag = copy_bag(good, tmp_path / 'absurd', ESTIMATE,
                   _absurd if which == 'every' else _absurd_once(30))
    out = tmp_path / 'cal.yaml'
    line = assert_one_line_error(run('calibrate_tracker', bag, out, '--source', 'estimate'),
                                 'calibrate_tracker', 'x (eq. 7)')
    # Every x at 1e300: no spread left to fit; one of them: the fit overflows.
    assert ('do not vary enough' if which == 'every' else 'absurd values') in line
    assert not out.exists()
