"""sim_node waits for min_stream_readers readers on its image, camera info and joint states."""
import os
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, JointState

pytestmark = pytest.mark.ros
RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
STREAMS = [(Image, '/ECM/camera/image_raw', qos_profile_sensor_data),
           (JointState, '/PSM1/measured_js', RELIABLE), (JointState, '/ECM/measured_js', RELIABLE)]


def test_the_first_frame_waits_for_the_second_reader_of_every_stream():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    first = rclpy.create_node('reader_one', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(first)
    got: list[int] = []
    for typ, topic, qos in STREAMS + [(CameraInfo, '/ECM/camera/camera_info', RELIABLE)]:
        first.create_subscription(typ, topic, lambda m: None, qos)
    first.create_subscription(JointState, '/PSM1/measured_js',
                              lambda m: got.append(m.header.stamp.nanosec), RELIABLE)
    proc = subprocess.Popen(
        [sys.executable, '-c', 'import sys; from sim_pkg.sim_node import main; sys.exit(main())',
         '--ros-args', '-p', 'duration_s:=0.5', '-p', 'width:=160', '-p', 'height:=120',
         '-p', 'start_delay_s:=0.2', '-p', 'min_stream_readers:=2',
         '-p', 'reader_timeout_s:=60.0', '-p', 'linger_s:=0.2'],
        env=os.environ.copy(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        t_end = time.monotonic() + 6.0
        while time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.05)
        assert proc.poll() is None and got == [], 'the sim started with one reader per stream'
        second = rclpy.create_node('reader_two', context=ctx)
        executor.add_node(second)
        for typ, topic, qos in STREAMS + [(CameraInfo, '/ECM/camera/camera_info', RELIABLE)]:
            second.create_subscription(typ, topic, lambda m: None, qos)
        t_end = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(10):
            executor.spin_once(timeout_sec=0.02)
        assert proc.wait(timeout=5) == 0, proc.stderr.read().decode()
        assert len(got) == 15  # every frame of 0.5 s at 30 Hz, none published unheard
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
