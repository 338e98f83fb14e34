"""retrack_bag: write a recording, re-track it offline, read the estimates back; CLI errors."""
import os
import shutil
import subprocess
import sys

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from geometry_msgs.msg import PoseStamped
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, Image
from tracker_pkg import retrack_cli
from tracker_pkg.cdr_messages import camera_info_k_from_cdr, parse_image_cdr, pose_stamped_cdr
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.errors import ImageFormatError, RetrackError
from tracker_pkg.retrack import retrack_bag, RetrackOptions

EXE = os.path.join(os.path.dirname(sys.executable), 'retrack_bag')


@pytest.fixture(scope='module')
def recording(tmp_path_factory, sim_sequence, truth_bag_writer):
    path = tmp_path_factory.mktemp('rec') / 'bag'
    bad = Image()
    bad.encoding = 'mono8'
    truth_bag_writer(path, sim_sequence[:30],
                     extra_images=[(sim_sequence[29].t_ns + 5000, serialize_message(bad))])
    return path, sim_sequence[:30]


def _poses(path, topic='/PSM1/tracker/marker_pose'):
    with BagReader(path) as reader:
        return [deserialize_message(m.data, PoseStamped) for m in reader.messages([topic])]


def test_retrack_writes_estimates_with_image_stamps(recording, tmp_path):
    path, frames = recording
    out = tmp_path / 'out'
    calls = []
    stats = retrack_bag(str(path), str(out), progress=lambda d, t: calls.append((d, t)))
    assert stats.images == 31 and stats.bad_images == 1 and stats.estimates == 30
    assert calls and calls[-1] == (31, 31)
    with BagReader(out) as reader:
        topics = reader.topics
    assert '/ECM/camera/image_raw' not in topics
    assert topics['/PSM1/truth/marker_pose'].message_count == 30
    assert topics['/ECM/camera/camera_info'].message_count == 30
    assert topics['/PSM1/measured_js'].message_count == 30
    poses = _poses(out)
    assert len(poses) == 30     # fresh ones only, the input's old estimates are not copied
    errors = []
    for pose, f in zip(poses, frames):
        assert pose.header.stamp.sec * 1_000_000_000 + pose.header.stamp.nanosec == f.t_ns
        assert pose.header.frame_id == 'ECM_camera_optical'
        q = pose.pose.orientation
        errors.append(abs(float(ig.angle_difference_deg(
            ig.quat_wxyz_to_angle_deg((q.w, q.x, q.y, q.z)), f.angle_deg))))
        p = pose.pose.position
        uv = ig.project_points(f.k, [p.x, p.y, p.z])
        assert np.hypot(*(uv - f.uv_px)) < 4.0
    assert np.median(errors) < 1.0


def test_retrack_output_opens_with_rosbags(recording, tmp_path):
    # rosbags is a tool of the workspace's venv, not of a ROS install: imported only here.
    from rosbags.highlevel import AnyReader
    path, _ = recording
    out = tmp_path / 'out'
    retrack_bag(str(path), str(out), options=RetrackOptions(copy_images=True))
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/ECM/camera/image_raw'] == 31 and counts['/PSM1/tracker/marker_pose'] == 30


def test_fast_cdr_parse_matches_rclpy(recording):
    path, frames = recording
    with BagReader(path) as reader:
        msg = next(reader.messages(['/ECM/camera/image_raw']))
    parsed = parse_image_cdr(msg.data)
    full = deserialize_message(msg.data, Image)
    assert (parsed.height, parsed.width, parsed.encoding, parsed.step) == (
        full.height, full.width, full.encoding, full.step)
    assert parsed.stamp_ns == frames[0].t_ns and parsed.frame_id == full.header.frame_id
    assert bytes(parsed.data) == bytes(full.data)
    for cut in (0, 3, 10, 40, len(msg.data) - 1):
        with pytest.raises(Exception):
            parse_image_cdr(msg.data[:cut])


def test_retrack_errors(recording, tmp_path):
    path, _ = recording
    with pytest.raises(RetrackError, match='does not exist'):
        retrack_bag(str(tmp_path / 'none'), str(tmp_path / 'o1'))
    with pytest.raises(RetrackError, match='exists'):
        retrack_bag(str(path), str(path))
    with pytest.raises(RetrackError, match='no images'):
        retrack_bag(str(path), str(tmp_path / 'o2'),
                    options=RetrackOptions(image_topic='/nothing'))


def _missing(d):
    return d / 'missing'


def _not_mcap(d):
    (d / 'not_mcap.mcap').write_text('hello, not a bag')
    return d / 'not_mcap.mcap'


def _no_metadata(d):
    (d / 'nometa').mkdir()
    return d / 'nometa'


@pytest.mark.parametrize('make, words', [
    (_missing, 'does not exist'), (_not_mcap, 'MCAP'), (_no_metadata, 'metadata.yaml')])
def test_cli_errors_are_one_line(tmp_path, make, words):
    src = make(tmp_path)
    proc = subprocess.run([EXE, str(src), str(tmp_path / 'out'), '--no-progress'],
                          capture_output=True, text=True, timeout=60, env=os.environ.copy())
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('retrack_bag: error:') and words in lines[0]


def test_cli_runs_and_prints_a_summary(recording, tmp_path):
    path, _ = recording
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    method: paper\n')
    proc = subprocess.run([EXE, str(path), str(tmp_path / 'out'), '--params-file', str(params)],
                          capture_output=True, text=True, timeout=120, env=os.environ.copy())
    assert proc.returncode == 0, proc.stderr
    assert '30 estimates' in proc.stdout
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    band_h_max: 400\n')
    proc = subprocess.run([EXE, str(path), str(tmp_path / 'out2'), '--params-file', str(bad)],
                          capture_output=True, text=True, timeout=60, env=os.environ.copy())
    assert proc.returncode == 1 and 'band_h_max' in proc.stderr


def test_cli_names_unknown_params_file_names_in_a_warning_and_runs(recording, tmp_path):
    path, _ = recording
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    methd: paper\n    band_h_mx: 90\n'
                      '    method: paper\n')
    proc = subprocess.run([EXE, str(path), str(tmp_path / 'out'), '--params-file', str(params),
                           '--no-progress'],
                          capture_output=True, text=True, timeout=120, env=os.environ.copy())
    assert proc.returncode == 0, proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if 'unknown parameter' in line]
    assert len(warnings) == 1, proc.stderr
    assert warnings[0].startswith('retrack_bag: warning: '), warnings[0]
    assert 'band_h_mx, methd' in warnings[0] and 'method' in warnings[0], warnings[0]
    assert '30 estimates' in proc.stdout


def test_cli_prints_its_version():
    proc = subprocess.run([EXE, '--version'], capture_output=True, text=True, timeout=60,
                          env=os.environ.copy())
    assert proc.returncode == 0 and proc.stdout.startswith('retrack_bag '), proc.stdout


def test_cli_ctrl_c_is_exit_130_without_traceback(tmp_path, monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(retrack_cli, 'retrack_bag', interrupted)
    code = retrack_cli.main([str(tmp_path / 'in'), str(tmp_path / 'out'), '--no-progress'])
    assert code == 130 and 'retrack_bag: interrupted' in capsys.readouterr().err


@pytest.mark.parametrize('frame_id', ['', 'a', 'abc', 'ECM_camera_optical'])
def test_pose_cdr_reads_back_with_rclpy(frame_id):
    data = pose_stamped_cdr(5_000_000_007, frame_id, (0.1, -0.2, 0.3), (0.9, 0.1, 0.2, 0.3))
    pose = deserialize_message(data, PoseStamped)
    assert (pose.header.stamp.sec, pose.header.stamp.nanosec) == (5, 7)
    assert pose.header.frame_id == frame_id
    p, q = pose.pose.position, pose.pose.orientation
    assert (p.x, p.y, p.z, q.w, q.x, q.y, q.z) == (0.1, -0.2, 0.3, 0.9, 0.1, 0.2, 0.3)
    assert len(data) == len(serialize_message(pose))


@pytest.mark.parametrize('model, d', [('plumb_bob', [0.1, -0.2, 0.0, 0.01, 0.3]), ('', [])])
def test_camera_info_k_from_cdr_matches_rclpy(model, d):
    info = CameraInfo()
    info.header.frame_id = 'cam'
    info.distortion_model, info.d = model, d
    info.k = [415.7, 0.0, 319.5, 0.0, 415.7, 239.5, 0.0, 0.0, 1.0]
    data = serialize_message(info)
    assert camera_info_k_from_cdr(data) == tuple(info.k)
    with pytest.raises(ImageFormatError):
        camera_info_k_from_cdr(data[:40])
    with pytest.raises(ImageFormatError):
        camera_info_k_from_cdr(b'\x07\x07' + data[2:])


def _cut_copy(source, dest, chunk_size_bytes=None):
    """Copy a recording (re-chunked when asked) and cut its file at two thirds."""
    if chunk_size_bytes is None:
        shutil.copytree(source, dest)
    else:
        with BagReader(source) as reader, BagWriter(dest, chunk_size_bytes=chunk_size_bytes) \
                as writer:
            for name, info in reader.topics.items():
                writer.add_topic(name, info.msg_type, info.offered_qos_profiles)
            for m in reader.messages():
                writer.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    mcap = next(dest.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 2 // 3])
    return mcap


def _image_stamps_before_the_cut(mcap):
    """Return the stamps of the images the mcap library reads before the cut, in order."""
    topic_of, stamps = {}, []
    with open(mcap, 'rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Channel):
                    topic_of[record.id] = record.topic
                elif isinstance(record, Message) and \
                        topic_of.get(record.channel_id) == '/ECM/camera/image_raw':
                    msg = deserialize_message(record.data, Image)
                    if msg.encoding == 'rgb8':
                        stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        except EndOfFile:
            pass    # the cut
    return stamps


def _retrack(cut, out):
    return subprocess.run([EXE, str(cut), str(out), '--no-progress'], capture_output=True,
                          text=True, timeout=60, env=os.environ.copy())


def test_truncated_recording_is_retracked_up_to_the_damage(recording, tmp_path):
    # Chunks of 3000 bytes: camera info, truth and joints in chunks between the images, so the
    # part before the cut holds frames with their camera info (19 images here).
    path, _ = recording
    mcap = _cut_copy(path, tmp_path / 'cut', chunk_size_bytes=3000)
    expected = _image_stamps_before_the_cut(mcap)
    assert 0 < len(expected) < 30
    proc = _retrack(tmp_path / 'cut', tmp_path / 'out')
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('retrack_bag: warning: ') \
        and 'file truncated' in lines[0], proc.stderr
    assert f'{len(expected)} images, {len(expected)} estimates' in proc.stdout
    got = [p.header.stamp.sec * 10**9 + p.header.stamp.nanosec
           for p in _poses(tmp_path / 'out')]
    assert got == expected


def test_truncated_recording_without_its_camera_info_is_one_line(recording, tmp_path):
    # The default 4 MiB chunks: the small topics' only chunk comes after the images, so a cut
    # at two thirds keeps images but no camera info; the pinhole projection cannot run.
    path, _ = recording
    mcap = _cut_copy(path, tmp_path / 'cut')
    assert _image_stamps_before_the_cut(mcap)
    proc = _retrack(tmp_path / 'cut', tmp_path / 'out')
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1, proc.stderr
    assert lines[0].startswith('retrack_bag: error: ') and 'file truncated' in lines[0]
    assert 'no valid camera info' in lines[0]


def test_empty_bag_is_a_clear_error(tmp_path):
    empty = tmp_path / 'empty'
    with BagWriter(empty) as writer:
        writer.add_topic('/ECM/camera/image_raw', 'sensor_msgs/msg/Image')
    with pytest.raises(RetrackError, match='no images'):
        retrack_bag(str(empty), str(tmp_path / 'out'))
