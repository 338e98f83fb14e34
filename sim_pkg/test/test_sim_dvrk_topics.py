"""The dVRK's own topics: measured_cp is the DH chain's tool tip, setpoint_js the commands."""
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from common_pkg import contract
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, JointState
from sim_pkg import dh, dvrk_topics
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import PSM_PREFIX, Simulator

RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)


def _quat_wxyz_to_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_measured_cp_is_the_tool_tip_of_the_dvrk_chain() -> None:
    scenario = load_scenario(contract.DEFAULT_SCENARIO)
    with Simulator(scenario) as sim:
        for _ in range(20):
            frame = sim.step(render=False)
            msg = dvrk_topics.measured_cp(sim, Time(sec=1))
            q = [frame.joint_positions[PSM_PREFIX + n] for n in dvrk_topics.PSM_DVRK_NAMES]
            want = dh.forward_kinematics(dh.PSM, q)
            p, o = msg.pose.position, msg.pose.orientation
            assert msg.header.frame_id == contract.RCM_SITE
            assert np.allclose([p.x, p.y, p.z], want[:3, 3], atol=1e-6)
            assert np.allclose(_quat_wxyz_to_matrix(o.w, o.x, o.y, o.z), want[:3, :3],
                               atol=1e-6)
            setpoint = dvrk_topics.setpoint_js(frame, msg.header.stamp)
            assert setpoint.name == dvrk_topics.PSM_DVRK_NAMES
            assert np.allclose(setpoint.position, [frame.joint_commands[PSM_PREFIX + n]
                                                   for n in setpoint.name])


@pytest.mark.ros
@pytest.mark.slow
def test_sim_node_publishes_the_dvrk_topics_when_asked() -> None:
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('dvrk_topics_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    got: dict[str, list] = {'cp': [], 'setpoint': [], 'js': []}
    node.create_subscription(PoseStamped, contract.PSM_MEASURED_CP_TOPIC, got['cp'].append,
                             RELIABLE)
    node.create_subscription(JointState, contract.PSM_SETPOINT_JS_TOPIC,
                             got['setpoint'].append, RELIABLE)
    node.create_subscription(JointState, contract.PSM_JS_TOPIC, got['js'].append, RELIABLE)
    # every reliable topic needs a reader for min_readers to let the simulator start at once
    for msg_type, topic in ((Clock, contract.CLOCK_TOPIC),
                            (CameraInfo, contract.CAMERA_INFO_TOPIC),
                            (JointState, contract.PSM_JAW_JS_TOPIC),
                            (JointState, contract.ECM_JS_TOPIC)):
        node.create_subscription(msg_type, topic, lambda _msg: None, RELIABLE)
    cmd = [sys.executable, '-c', 'import sys; from sim_pkg.sim_node import main; '
           'sys.exit(main())', '--ros-args']
    for p in ('duration_s:=0.5', 'width:=160', 'height:=120', 'min_readers:=1',
              'reader_timeout_s:=30.0', 'publish_dvrk_topics:=true'):
        cmd += ['-p', p]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        assert proc.poll() == 0, proc.stderr.read().decode()[-2000:]
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert len(got['js']) == 15  # 0.5 s at the scenario's 30 Hz
    assert len(got['cp']) == len(got['setpoint']) == len(got['js'])
    stamps = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in got['js']]
    assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in got['cp']] == stamps
    assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in got['setpoint']] == stamps
    for js, cp in zip(got['js'], got['cp']):
        want = dh.forward_kinematics(dh.PSM, list(js.position))
        p = cp.pose.position
        assert np.allclose([p.x, p.y, p.z], want[:3, 3], atol=1e-6)
