"""The truth in the stereo eyes' frames: Pinocchio's eyes are MuJoCo's, a baseline apart."""
from __future__ import annotations

from dataclasses import replace
import time

from common_pkg import contract
from geometry_msgs.msg import PoseStamped
import mujoco
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from sim_pkg.scenario import load_scenario
from sim_pkg.scene_generator import generate_mjcf
from sim_pkg.simulator import Simulator
from sim_pkg.stereo import StereoConfig
from tracker_pkg.core.image_geometry import quat_wxyz_to_matrix
from validation_pkg.errors import KinematicsError
from validation_pkg.truth.kinematics_node import KinematicsNode
from validation_pkg.truth.model import ECM_JOINTS, PSM_JOINTS, TruthModel

EYES = (contract.LEFT_OPTICAL_FRAME, contract.RIGHT_OPTICAL_FRAME)
PSM_Q = [0.3, -0.2, 0.12, 0.8, 0.4, -0.3]
ECM_Q = [0.1, 0.2, 0.05, -0.2]


def _random_configurations(sim: Simulator, n: int, seed: int) -> list[dict[str, float]]:
    """Return n random joint configurations within the limits, by MJCF joint name."""
    rng = np.random.default_rng(seed)
    m = sim.model
    arms = [f'{contract.PSM}_{j}' for j in PSM_JOINTS] + [f'{contract.ECM}_{j}'
                                                          for j in ECM_JOINTS]
    return [{name: float(rng.uniform(*m.jnt_range[m.joint(name).id])) for name in arms}
            for _ in range(n)]


@pytest.mark.parametrize('baseline_m', [contract.DEFAULT_STEREO_BASELINE_M, 0.004, 0.012])
def test_pinocchio_eyes_equal_the_simulator_sites_and_are_a_baseline_apart(baseline_m: float):
    sc = load_scenario('suture_stereo')
    sc = replace(sc, camera=replace(sc.camera, stereo=StereoConfig(baseline_m)))
    # 0: the model file's placement, which is the default baseline's
    truth = TruthModel(stereo_baseline_m=0.0 if baseline_m == contract.DEFAULT_STEREO_BASELINE_M
                       else baseline_m)
    worst = 0.0
    with Simulator(sc, render=False) as sim:
        for q in _random_configurations(sim, 40, seed=3):
            for name, value in q.items():
                sim.data.joint(name).qpos[0] = value
            sim.data.qvel[:] = 0.0
            mujoco.mj_kinematics(sim.model, sim.data)  # MuJoCo's own forward kinematics
            psm = [q[f'{contract.PSM}_{j}'] for j in PSM_JOINTS]
            ecm = [q[f'{contract.ECM}_{j}'] for j in ECM_JOINTS]
            poses = truth.frame_poses_world(psm, ecm, EYES + (contract.OPTICAL_FRAME,))
            for name, pose in zip(EYES + (contract.OPTICAL_FRAME,), poses):
                worst = max(worst, float(np.abs(pose - sim.site_pose(name)).max()))
            left, right, mono = poses
            right_in_left = np.linalg.inv(left) @ right
            assert np.allclose(right_in_left[:3, :3], np.eye(3), atol=1e-12)
            assert np.allclose(right_in_left[:3, 3], [baseline_m, 0.0, 0.0], atol=1e-12)
            assert np.allclose((np.linalg.inv(left) @ mono)[:3, 3], [baseline_m / 2, 0.0, 0.0],
                               atol=1e-12)
    assert worst < 1e-9  # measured 3e-16


def test_the_truth_in_the_left_eye_is_the_mono_truth_moved_by_half_the_baseline():
    mono = TruthModel().poses(PSM_Q, ECM_Q)
    left = TruthModel(camera_frame=contract.LEFT_OPTICAL_FRAME,
                      stereo_baseline_m=0.012).poses(PSM_Q, ECM_Q)
    for a, b in ((mono.T_cam_marker, left.T_cam_marker), (mono.T_cam_tooltip,
                                                          left.T_cam_tooltip)):
        assert np.allclose(b[:3, :3], a[:3, :3], atol=1e-12)
        assert np.allclose(b[:3, 3], a[:3, 3] + [0.006, 0.0, 0.0], atol=1e-12)


def test_a_baseline_on_a_model_without_stereo_eyes_is_refused(tmp_path):
    path = tmp_path / 'mono_only.xml'
    path.write_text(generate_mjcf(stereo_eyes=False))
    TruthModel(path)  # mono: fine without the eyes
    with pytest.raises(KinematicsError, match='site ECM_left_optical not in model'):
        TruthModel(path, stereo_baseline_m=0.0055)


@pytest.mark.ros
def test_the_kinematics_node_publishes_the_truth_in_the_left_eye():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = KinematicsNode(context=ctx, parameter_overrides=[
            Parameter('camera_frame', value=contract.LEFT_OPTICAL_FRAME),
            Parameter('stereo_baseline_m', value=0.012)])
        helper = rclpy.create_node('stereo_truth_helper', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        executor.add_node(helper)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        psm = helper.create_publisher(JointState, contract.PSM_JS_TOPIC, qos)
        ecm = helper.create_publisher(JointState, contract.ECM_JS_TOPIC, qos)
        markers: list[PoseStamped] = []
        helper.create_subscription(PoseStamped, contract.TRUTH_MARKER_POSE_TOPIC,
                                   markers.append, qos)
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not (psm.get_subscription_count()
                                              and ecm.get_subscription_count()
                                              and node._marker_pub.get_subscription_count()):
            executor.spin_once(timeout_sec=0.02)
        ecm.publish(JointState(name=list(ECM_JOINTS), position=ECM_Q))
        psm.publish(JointState(name=list(PSM_JOINTS), position=PSM_Q))
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not markers:
            executor.spin_once(timeout_sec=0.02)
        executor.shutdown()
        node.destroy_node()
        helper.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert markers and markers[0].header.frame_id == contract.LEFT_OPTICAL_FRAME
    expected = TruthModel(camera_frame=contract.LEFT_OPTICAL_FRAME,
                          stereo_baseline_m=0.012).poses(PSM_Q, ECM_Q).T_cam_marker
    p, o = markers[0].pose.position, markers[0].pose.orientation
    assert np.allclose([p.x, p.y, p.z], expected[:3, 3], atol=1e-12)
    assert np.allclose(quat_wxyz_to_matrix((o.w, o.x, o.y, o.z)), expected[:3, :3], atol=1e-9)
