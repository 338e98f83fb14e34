"""retrack_bag on compressed recordings: JPEG and PNG CompressedImage, as a real dVRK records."""
import os
import subprocess
import sys

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
import cv2
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from sim_pkg.compressed_image import encode_jpeg, JPEG_FORMAT
from tracker_pkg.cdr_messages import parse_compressed_image_cdr
from tracker_pkg.compressed_image import frame_from_cdr
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.errors import ImageFormatError, RetrackError
from tracker_pkg.image_conversion import fill_image_msg
from tracker_pkg.retrack import retrack_bag, RetrackOptions

EXE = os.path.join(os.path.dirname(sys.executable), 'retrack_bag')
RAW = '/ECM/camera/image_raw'
COMPRESSED = '/ECM/camera/image_raw/compressed'
INFO = '/ECM/camera/camera_info'
POSE = '/PSM1/tracker/marker_pose'
TRUTH = '/PSM1/truth/marker_pose'
FRAMES = 20
PNG_FORMAT = 'bgr8; png compressed bgr8'


def _png(rgb: np.ndarray) -> bytes:
    ok, data = cv2.imencode('.png', cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return data.tobytes()


def _header(msg, t_ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.header.frame_id = 'ECM_camera_optical'


def write_bag(path, frames, fmt: str | None = JPEG_FORMAT, encode=None, raw: bool = False
              ) -> None:
    """Write camera info, truth and images: compressed with fmt (None: none), raw if asked."""
    encode = encode or (lambda rgb: encode_jpeg(rgb, 90))
    with BagWriter(path) as writer:
        writer.add_topic(INFO, 'sensor_msgs/msg/CameraInfo')
        writer.add_topic(TRUTH, 'geometry_msgs/msg/PoseStamped')
        if fmt is not None:
            writer.add_topic(COMPRESSED, 'sensor_msgs/msg/CompressedImage')
        if raw:
            writer.add_topic(RAW, 'sensor_msgs/msg/Image')
        for f in frames:
            info = CameraInfo()
            _header(info, f.t_ns)
            info.height, info.width = f.rgb.shape[:2]
            info.k = [float(v) for v in f.k.ravel()]
            truth = PoseStamped()
            _header(truth, f.t_ns)
            truth.pose.position.x, truth.pose.position.y, truth.pose.position.z = (
                float(v) for v in f.xyz_m)
            writer.write(INFO, serialize_message(info), f.t_ns)
            writer.write(TRUTH, serialize_message(truth), f.t_ns + 2000)
            if fmt is not None:
                msg = CompressedImage(format=fmt, data=encode(f.rgb))
                _header(msg, f.t_ns)
                writer.write(COMPRESSED, serialize_message(msg), f.t_ns + 1000)
            if raw:
                img = Image()
                fill_image_msg(img, f.rgb, 'rgb8')
                _header(img, f.t_ns)
                writer.write(RAW, serialize_message(img), f.t_ns + 1000)


def _poses(path) -> list[PoseStamped]:
    with BagReader(path) as reader:
        return [deserialize_message(m.data, PoseStamped) for m in reader.messages([POSE])]


def _pixels(poses, k) -> np.ndarray:
    return np.array([ig.project_points(k, [p.pose.position.x, p.pose.position.y,
                                           p.pose.position.z]) for p in poses])


def _angles(poses) -> np.ndarray:
    return np.array([ig.quat_wxyz_to_angle_deg((p.pose.orientation.w, p.pose.orientation.x,
                                                p.pose.orientation.y, p.pose.orientation.z))
                     for p in poses])


@pytest.fixture(scope='module')
def frames(sim_sequence):
    return sim_sequence[:FRAMES]


@pytest.fixture(scope='module')
def raw_poses(frames, tmp_path_factory):
    folder = tmp_path_factory.mktemp('raw')
    write_bag(folder / 'in', frames, fmt=None, raw=True)
    retrack_bag(str(folder / 'in'), str(folder / 'out'))
    return _poses(folder / 'out')


def test_a_compressed_only_bag_is_retracked_near_its_raw_images(frames, raw_poses, tmp_path):
    write_bag(tmp_path / 'in', frames)
    stats = retrack_bag(str(tmp_path / 'in'), str(tmp_path / 'out'))
    assert stats.image_topic == COMPRESSED
    assert (stats.images, stats.estimates, stats.bad_images) == (FRAMES, FRAMES, 0)
    with BagReader(tmp_path / 'out') as reader:
        topics = reader.topics
    assert COMPRESSED not in topics and RAW not in topics   # the images are left out
    assert topics[TRUTH].message_count == FRAMES
    poses = _poses(tmp_path / 'out')
    assert [p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec
            for p in poses] == [f.t_ns for f in frames]
    k = frames[0].k
    moved_px = np.hypot(*(_pixels(poses, k) - _pixels(raw_poses, k)).T)
    turned_deg = np.abs(ig.angle_difference_deg(_angles(poses), _angles(raw_poses)))
    # JPEG q90 against the raw frames, measured: 0.39 px median, 0.84 px max, 0.40 deg max
    # (q75: 0.76 px, 1.6 px, 1.0 deg): bounds at 2x the q90 figures
    assert np.median(moved_px) < 0.8 and moved_px.max() < 1.7
    assert turned_deg.max() < 0.8


@pytest.mark.parametrize('fmt', [PNG_FORMAT, 'png', 'rgb8; png compressed bgr8'])
def test_png_formats_give_the_raw_images_estimates_exactly(frames, raw_poses, tmp_path, fmt):
    write_bag(tmp_path / 'in', frames, fmt=fmt, encode=_png)
    retrack_bag(str(tmp_path / 'in'), str(tmp_path / 'out'))
    poses = _poses(tmp_path / 'out')
    # PNG is lossless: the same pixels, the same estimates, bit for bit
    assert [serialize_message(p) for p in poses] == [serialize_message(p) for p in raw_poses]


def test_a_plain_jpeg_format_reads_as_image_transports(frames, tmp_path):
    write_bag(tmp_path / 'a', frames, fmt=JPEG_FORMAT)
    write_bag(tmp_path / 'b', frames, fmt='jpeg')
    retrack_bag(str(tmp_path / 'a'), str(tmp_path / 'a_out'))
    retrack_bag(str(tmp_path / 'b'), str(tmp_path / 'b_out'))
    a, b = _poses(tmp_path / 'a_out'), _poses(tmp_path / 'b_out')
    assert len(a) == FRAMES and [serialize_message(p) for p in a] == \
        [serialize_message(p) for p in b]


def test_raw_images_are_chosen_over_compressed_unless_asked(frames, raw_poses, tmp_path):
    # the compressed copy holds black frames: which topic was tracked shows in the estimates
    write_bag(tmp_path / 'in', frames, raw=True,
              encode=lambda rgb: encode_jpeg(np.zeros_like(rgb), 90))
    default = retrack_bag(str(tmp_path / 'in'), str(tmp_path / 'out'))
    assert default.image_topic == RAW and default.estimates == FRAMES
    assert [serialize_message(p) for p in _poses(tmp_path / 'out')] == \
        [serialize_message(p) for p in raw_poses]
    with BagReader(tmp_path / 'out') as reader:
        assert RAW not in reader.topics and COMPRESSED not in reader.topics
    asked = retrack_bag(str(tmp_path / 'in'), str(tmp_path / 'out2'),
                        options=RetrackOptions(image_topic=COMPRESSED, copy_images=True))
    assert asked.image_topic == COMPRESSED and asked.estimates == 0 and asked.lost == FRAMES
    with BagReader(tmp_path / 'out2') as reader:
        assert reader.topics[RAW].message_count == FRAMES
        assert reader.topics[COMPRESSED].message_count == FRAMES


def test_an_unknown_format_is_refused_in_one_line_naming_it(frames, tmp_path):
    write_bag(tmp_path / 'in', frames[:3], fmt='rgb8; tiff compressed')
    with pytest.raises(RetrackError, match="'rgb8; tiff compressed': only jpeg and png"):
        retrack_bag(str(tmp_path / 'in'), str(tmp_path / 'o'))
    assert not (tmp_path / 'o').exists()
    proc = subprocess.run([EXE, str(tmp_path / 'in'), str(tmp_path / 'out'), '--no-progress'],
                          capture_output=True, text=True, timeout=60, env=os.environ.copy())
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('retrack_bag: error:'), lines
    assert "compressed format 'rgb8; tiff compressed'" in lines[0] and COMPRESSED in lines[0]
    assert not (tmp_path / 'out').exists()


def test_the_cli_retracks_a_compressed_bag_and_names_the_topic(frames, tmp_path):
    write_bag(tmp_path / 'in', frames[:5])
    proc = subprocess.run([EXE, str(tmp_path / 'in'), str(tmp_path / 'out'), '--no-progress'],
                          capture_output=True, text=True, timeout=60, env=os.environ.copy())
    assert proc.returncode == 0, proc.stderr
    assert '5 images, 5 estimates' in proc.stdout and f'(images of {COMPRESSED})' in proc.stdout


def test_compressed_cdr_parse_matches_rclpy():
    msg = CompressedImage(format=JPEG_FORMAT, data=b'\x01\x02\x03\x04\x05')
    _header(msg, 12_000_000_345)
    data = serialize_message(msg)
    parsed = parse_compressed_image_cdr(data)
    assert (parsed.stamp_ns, parsed.frame_id, parsed.format, bytes(parsed.data)) == (
        12_000_000_345, 'ECM_camera_optical', JPEG_FORMAT, b'\x01\x02\x03\x04\x05')
    for cut in (0, 3, 10, 30, len(data) - 3):
        with pytest.raises(ImageFormatError):
            parse_compressed_image_cdr(data[:cut])


def test_frame_from_cdr_decodes_both_types_and_refuses_others(frames):
    rgb = frames[0].rgb
    img = Image()
    fill_image_msg(img, rgb, 'bgr8')
    _header(img, frames[0].t_ns)
    raw = frame_from_cdr('sensor_msgs/msg/Image', serialize_message(img))
    png = CompressedImage(format=PNG_FORMAT, data=_png(rgb))
    _header(png, frames[0].t_ns)
    packed = frame_from_cdr('sensor_msgs/msg/CompressedImage', serialize_message(png))
    assert np.array_equal(raw.rgb, rgb) and np.array_equal(packed.rgb, rgb)
    assert raw.stamp_ns == packed.stamp_ns == frames[0].t_ns
    with pytest.raises(ImageFormatError, match='sensor_msgs/msg/CameraInfo is not a camera'):
        frame_from_cdr('sensor_msgs/msg/CameraInfo', serialize_message(CameraInfo()))
