"""sim_node over DDS: every topic every frame with one stamp; bad parameters; signals."""
import os
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState

pytestmark = pytest.mark.ros

RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)


def _sim_cmd(*params: str) -> list[str]:
    args = [sys.executable, '-c', 'import sys; from sim_pkg.sim_node import main; '
            'sys.exit(main())', '--ros-args']
    for p in params:
        args += ['-p', p]
    return args


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.fixture
def probe():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('sim_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    got: dict[str, list] = {k: [] for k in ('clock', 'psm', 'jaw', 'ecm', 'info', 'image',
                                            'mask', 'diag')}
    topics = [('clock', Clock, '/clock', RELIABLE),
              ('psm', JointState, '/PSM1/measured_js', RELIABLE),
              ('jaw', JointState, '/PSM1/jaw/measured_js', RELIABLE),
              ('ecm', JointState, '/ECM/measured_js', RELIABLE),
              ('info', CameraInfo, '/ECM/camera/camera_info', RELIABLE),
              ('image', Image, '/ECM/camera/image_raw', qos_profile_sensor_data),
              ('mask', Image, '/PSM1/truth/marker_mask', RELIABLE),
              ('diag', DiagnosticArray, '/diagnostics', RELIABLE)]
    got['psm_wall'] = []

    def on_psm(msg):
        got['psm'].append(msg)
        got['psm_wall'].append(time.monotonic())
    for key, typ, topic, qos in topics:
        cb = on_psm if key == 'psm' else (lambda m, k=key: got[k].append(m))
        node.create_subscription(typ, topic, cb, qos)
    yield executor, got
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _spin_until_exit(executor, proc, timeout_s):
    deadline = time.monotonic() + timeout_s
    while proc.poll() is None and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
    if proc.poll() is None:
        proc.kill()
        pytest.fail('sim_node did not exit by itself')


def test_every_topic_every_frame_with_the_frame_stamp(probe):
    executor, got = probe
    proc = subprocess.Popen(_sim_cmd('duration_s:=1.5', 'width:=320', 'height:=240',
                                     'start_delay_s:=0.5', 'min_readers:=1',
                                     'reader_timeout_s:=30.0', 'linger_s:=0.5',
                                     'diagnostics_period_s:=0.5'),
                            env=os.environ.copy(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    _spin_until_exit(executor, proc, 40.0)
    out, err = proc.communicate()
    assert proc.returncode == 0, err.decode()
    expected = [round(k * 1e9 / 30.0) for k in range(1, 46)]
    for key in ('clock', 'psm', 'jaw', 'ecm', 'info', 'mask'):
        stamps = [_ns(m.clock if key == 'clock' else m.header.stamp) for m in got[key]]
        assert stamps == expected, key
    # real_time_factor 1 caps the pace: 44 frame periods take at least about 44 / 30 s
    assert got['psm_wall'][-1] - got['psm_wall'][0] > 0.9 * 44 / 30.0
    image_stamps = [_ns(m.header.stamp) for m in got['image']]
    assert len(image_stamps) >= 0.8 * len(expected)
    assert set(image_stamps) <= set(expected)
    psm = got['psm'][-1]
    assert list(psm.name) == ['yaw', 'pitch', 'insertion', 'roll', 'wrist_pitch', 'wrist_yaw']
    assert len(psm.position) == 6 and len(psm.velocity) == 6
    assert list(got['jaw'][-1].name) == ['jaw']
    assert list(got['ecm'][-1].name) == ['yaw', 'pitch', 'insertion', 'roll']
    assert abs(got['ecm'][-1].position[2] - 0.05) < 1e-3
    img = got['image'][-1]
    assert (img.width, img.height, img.encoding, img.step) == (320, 240, 'rgb8', 960)
    assert img.header.frame_id == 'ECM_camera_optical' and len(img.data) == 320 * 240 * 3
    # the visibility mask of every image, with its stamp, size and frame
    masks = {_ns(m.header.stamp): m for m in got['mask']}
    for image in got['image']:
        mask = masks[_ns(image.header.stamp)]
        assert (mask.width, mask.height, mask.encoding, mask.step) == (320, 240, 'mono8', 320)
        assert mask.header.frame_id == image.header.frame_id
    pixels = np.frombuffer(bytes(masks[expected[-1]].data), dtype=np.uint8)
    assert set(np.unique(pixels)) <= {0, 128, 255} and (pixels == 255).sum() > 50
    info = got['info'][-1]
    assert info.header.frame_id == 'ECM_camera_optical'
    assert (info.width, info.height, info.distortion_model) == (320, 240, 'plumb_bob')
    assert info.k[2] == 159.5 and info.k[5] == 119.5 and info.k[0] == info.k[4] > 0.0
    assert list(info.d) == [0.0] * 5 and info.p[0] == info.k[0] and info.p[3] == 0.0
    keys = {kv.key: kv.value for a in got['diag'] for s in a.status for kv in s.values}
    assert {'frames_published', 'render_ms_mean', 'real_time_factor'} <= set(keys)
    finals = [int(kv.value) for a in got['diag'] for s in a.status for kv in s.values
              if kv.key == 'frames_published']
    assert max(finals) == 45


@pytest.mark.parametrize('param, words', [
    ('rate_hz:=-5.0', ['rate_hz', '-5.0']),
    ('width:=0', ['width', '0']),
    ('scenario:=no_such_scenario', ['scenario', 'no_such_scenario']),
    ('band_rgb:=[0.0,2.0,0.0]', ['band_rgb']),
    ('band_rgb:=[0,2,0]', ['band_rgb']),
    ('duration_s:=-3', ['duration_s', '-3', '86400']),
    ('seed:=1.5', ['seed', '1.5', 'an integer']),
])
def test_bad_parameter_is_one_clear_line_and_exit_1(param, words):
    proc = subprocess.run(_sim_cmd(param), env=os.environ.copy(), capture_output=True,
                          timeout=60)
    err = proc.stderr.decode()
    assert proc.returncode == 1
    assert 'Traceback' not in err
    lines = [line for line in err.splitlines() if 'error' in line]
    assert len(lines) == 1
    for w in words:
        assert w in lines[0]


def test_a_misspelt_parameter_is_named_in_one_warning_and_the_run_goes_on():
    proc = subprocess.run(_sim_cmd('duraton_s:=5.0', 'duration_s:=0.1', 'width:=160',
                                   'height:=120', 'real_time_factor:=0.0',
                                   'start_delay_s:=0.0', 'linger_s:=0.0', 'ack_timeout_s:=0.0'),
                          env=os.environ.copy(), capture_output=True, timeout=60)
    err = proc.stderr.decode()
    assert proc.returncode == 0 and 'Traceback' not in err, err
    warnings = [line for line in err.splitlines() if 'unknown parameter' in line]
    assert len(warnings) == 1, err
    assert 'duraton_s' in warnings[0] and 'duration_s' in warnings[0], warnings[0]
    assert 'published 3 frames' in err, err


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly_with_exit_0(probe, sig):
    executor, got = probe
    proc = subprocess.Popen(_sim_cmd('duration_s:=600.0', 'width:=160', 'height:=120',
                                     'start_delay_s:=0.2'),
                            env=os.environ.copy(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 30.0
    while not got['psm'] and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert got['psm'], 'no joint states from sim_node'
    proc.send_signal(sig)
    try:
        proc.wait(timeout=15.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f'sim_node ignored {sig!r}')
    assert proc.returncode == 0, proc.stderr.read().decode()
    assert b'Traceback' not in proc.stderr.read()


def test_a_stalled_reader_does_not_block_the_sim():
    # A reader that matches every reliable topic with depth 1 and never takes a message.
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('stalled_probe', context=ctx)
    shallow = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    for typ, topic in [(JointState, '/PSM1/measured_js'), (JointState, '/ECM/measured_js'),
                       (CameraInfo, '/ECM/camera/camera_info'), (Clock, '/clock')]:
        node.create_subscription(typ, topic, lambda m: None, shallow)
    node.create_subscription(Image, '/ECM/camera/image_raw', lambda m: None,
                             qos_profile_sensor_data)
    try:
        proc = subprocess.run(_sim_cmd('duration_s:=4.0', 'width:=320', 'height:=240',
                                       'real_time_factor:=0.0', 'start_delay_s:=1.0',
                                       'linger_s:=0.0', 'ack_timeout_s:=3.0'),
                              env=os.environ.copy(), capture_output=True, timeout=120)
        assert proc.returncode == 0, proc.stderr.decode()
        assert b'published 120 frames' in proc.stderr
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
