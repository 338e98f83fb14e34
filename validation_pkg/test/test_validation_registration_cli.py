"""register_camera on synthetic recordings; the kinematics node's truth from a registration."""
from __future__ import annotations

from pathlib import Path
import time

from bag_pkg.qos import qos_profile
from bag_pkg.writer import BagWriter
from common_pkg import contract
from common_pkg.stamps import ns_to_stamp
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, JointState
from tracker_pkg.core.image_geometry import quat_wxyz_to_matrix
from validation_pkg.errors import RegistrationError
from validation_pkg.registration import register_cli
from validation_pkg.registration.registration_file import (read_registration, Registration,
                                                           write_registration)
from validation_pkg.registration.solver import project, transform_error
from validation_pkg.truth.kinematics_node import KinematicsNode
from validation_pkg.truth.model import PSM_JOINTS, TruthModel

K = np.array([[415.7, 0.0, 319.5], [0.0, 415.7, 239.5], [0.0, 0.0, 1.0]])
PSM_Q0 = np.array([0.0, 0.0, 0.12, 0.0, 0.0, 0.0])


@pytest.fixture(scope='module')
def model() -> TruthModel:
    """Return the scene's truth model."""
    return TruthModel()


def _camera(model: TruthModel) -> np.ndarray:
    return model.camera_rcm_transform(PSM_Q0, [0.0, 0.0, 0.0, 0.0])


def _write_bag(path: Path, model: TruthModel, joints: np.ndarray, noise_px: float = 0.0,
               estimates: bool = True, dist: list[float] | None = None,
               distortion_model: str = 'plumb_bob') -> np.ndarray:
    """Write camera info, PSM joint states and estimates projected from the truth; return T."""
    t_cam_rcm = _camera(model)
    rng = np.random.default_rng(0)
    info = CameraInfo(width=640, height=480, distortion_model=distortion_model)
    info.k = [float(v) for v in K.reshape(-1)]
    info.d = list(dist or [0.0] * 5)
    reliable = [qos_profile(reliability='reliable', depth=100)]
    with BagWriter(path) as writer:
        writer.add_topic(contract.CAMERA_INFO_TOPIC, 'sensor_msgs/msg/CameraInfo', reliable)
        writer.add_topic(contract.PSM_JS_TOPIC, 'sensor_msgs/msg/JointState', reliable)
        if estimates:
            writer.add_topic(contract.TRACKER_POSE_TOPIC, 'geometry_msgs/msg/PoseStamped',
                             reliable)
        for i, q in enumerate(joints):
            t_ns = 1_000_000_000 + i * 33_333_333
            stamp = ns_to_stamp(t_ns)
            info.header.stamp = stamp
            js = JointState(name=list(PSM_JOINTS), position=[float(v) for v in q])
            js.header.stamp = stamp
            writer.write(contract.CAMERA_INFO_TOPIC, serialize_message(info), t_ns, t_ns)
            writer.write(contract.PSM_JS_TOPIC, serialize_message(js), t_ns, t_ns)
            if not estimates:
                continue
            xyz = model.poses_registered(q, t_cam_rcm).T_cam_marker[:3, 3]
            # the pixel in the image as the lens makes it (what the tracker measures)
            uv = np.append(project(K, np.eye(4), xyz, dist)[0], 1.0)
            uv[:2] += rng.normal(0.0, noise_px, 2)
            depth_m = 0.1  # a working depth: register_camera uses the direction only
            pose = PoseStamped()
            pose.header.stamp, pose.header.frame_id = stamp, contract.OPTICAL_FRAME
            ray = np.linalg.solve(K, [uv[0], uv[1], 1.0]) * depth_m
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, ray)
            pose.pose.orientation.w = 1.0
            writer.write(contract.TRACKER_POSE_TOPIC, serialize_message(pose), t_ns, t_ns)
    return t_cam_rcm


def _moving_joints(n: int = 300) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n)
    q = np.tile(PSM_Q0, (n, 1))
    q[:, 0] = 0.25 * np.sin(t)
    q[:, 1] = 0.2 * np.sin(2 * t + 0.4)
    q[:, 2] = 0.12 + 0.02 * np.sin(3 * t)
    q[:, 3] = 0.5 * np.sin(t)
    return q


def test_register_camera_writes_the_transform_and_its_forms(tmp_path: Path, model: TruthModel,
                                                            capsys: pytest.CaptureFixture
                                                            ) -> None:
    bag = tmp_path / 'bag'
    t_true = _write_bag(bag, model, _moving_joints(), noise_px=0.5)
    out = tmp_path / 'reg.yaml'
    assert register_cli.main([str(bag), '--out', str(out), '--dvrk-json',
                              str(tmp_path / 'd.json'), '--fit-3d']) == 0
    text = capsys.readouterr().out
    assert 'reprojection RMSE' in text and 'wrote' in text
    reg = read_registration(out)
    dt_m, dr_deg = transform_error(reg.T_cam_rcm, t_true)
    assert dt_m < 0.3e-3 and dr_deg < 0.2  # measured: 0.11 mm, 0.08 deg at 0.5 px
    for key in ('reprojection_rmse_px', 'residual_px', 'frames_used', 'condition_number',
                'created_utc', 'source_bag', 'fit_3d'):
        assert key in reg.stats, key
    assert reg.stats['frames_used'] >= 290
    assert (tmp_path / 'd.json').is_file()


def test_register_camera_uses_the_camera_info_distortion(
        tmp_path: Path, model: TruthModel, capsys: pytest.CaptureFixture) -> None:
    dist = [-0.2, 0.05, 0.0, 0.0, 0.0]
    t_true = _write_bag(tmp_path / 'bag', model, _moving_joints(), dist=dist)
    assert register_cli.main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'r.yaml')]) == 0
    reg = read_registration(tmp_path / 'r.yaml')
    dt_m, dr_deg = transform_error(reg.T_cam_rcm, t_true)
    assert dt_m < 1e-6 and dr_deg < 1e-4 and reg.stats['reprojection_rmse_px'] < 1e-3
    _write_bag(tmp_path / 'fisheye', model, _moving_joints(50), dist=[0.1, 0.0, 0.0, 0.0],
               distortion_model='equidistant')
    assert register_cli.main([str(tmp_path / 'fisheye'), '--out', str(tmp_path / 'f.yaml')]) == 1
    assert "distortion model 'equidistant' is not supported" in capsys.readouterr().err


def test_register_camera_refuses_a_path_along_one_line(tmp_path: Path, model: TruthModel,
                                                       capsys: pytest.CaptureFixture) -> None:
    q = np.tile(PSM_Q0, (200, 1))
    q[:, 2] = np.linspace(0.08, 0.16, 200)  # insertion only: the marker moves on a line
    _write_bag(tmp_path / 'bag', model, q)
    assert register_cli.main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'r.yaml')]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith('register_camera: error: the marker path is collinear')
    assert not (tmp_path / 'r.yaml').exists()


def test_register_camera_without_estimates_says_to_retrack(tmp_path: Path, model: TruthModel,
                                                           capsys: pytest.CaptureFixture
                                                           ) -> None:
    _write_bag(tmp_path / 'bag', model, _moving_joints(50), estimates=False)
    assert register_cli.main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'r.yaml')]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert 'no tracker estimate topic' in err and 'retrack_bag' in err
    assert register_cli.main([str(tmp_path / 'missing'), '--out', 'x.yaml']) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith(
        'register_camera: error: ')


@pytest.mark.ros
def test_kinematics_node_takes_the_camera_from_a_registration(tmp_path: Path,
                                                              model: TruthModel) -> None:
    t_cam_rcm = _camera(model)
    t_cam_rcm[:3, 3] += [0.01, -0.02, 0.03]  # not the ECM chain's: the file must be used
    reg_file = tmp_path / 'reg.yaml'
    write_registration(reg_file, Registration(T_cam_rcm=t_cam_rcm))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = helper = None
    try:
        node = KinematicsNode(context=ctx, parameter_overrides=[
            Parameter('camera_registration_file', value=str(reg_file))])
        helper = rclpy.create_node('registration_test_helper', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        executor.add_node(helper)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        psm = helper.create_publisher(JointState, contract.PSM_JS_TOPIC, qos)
        ecm = helper.create_publisher(JointState, contract.ECM_JS_TOPIC, qos)
        got: list[PoseStamped] = []
        helper.create_subscription(PoseStamped, contract.TRUTH_MARKER_POSE_TOPIC, got.append,
                                   qos)
        end = time.monotonic() + 10.0
        while time.monotonic() < end and (psm.get_subscription_count() == 0
                                          or node._marker_pub.get_subscription_count() == 0):
            executor.spin_once(timeout_sec=0.02)
        q = [0.2, -0.1, 0.13, 0.4, 0.1, -0.2]
        js = JointState(name=list(PSM_JOINTS), position=q)
        js.header.stamp.sec = 3
        psm.publish(js)  # no ECM state at all: published from the registration alone
        while time.monotonic() < end and not got:
            executor.spin_once(timeout_sec=0.02)
        assert ecm.get_subscription_count() == 0
        assert len(got) == 1 and got[0].header.stamp.sec == 3
        p, o = got[0].pose.position, got[0].pose.orientation
        want = model.poses_registered(q, t_cam_rcm).T_cam_marker
        assert np.allclose([p.x, p.y, p.z], want[:3, 3], atol=1e-9)
        assert np.allclose(quat_wxyz_to_matrix([o.w, o.x, o.y, o.z]), want[:3, :3], atol=1e-9)
    finally:
        for n in (helper, node):
            if n is not None:
                n.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.ros
def test_kinematics_node_refuses_a_registration_of_other_frames(tmp_path: Path,
                                                                model: TruthModel) -> None:
    reg_file = tmp_path / 'reg.yaml'
    write_registration(reg_file, Registration(T_cam_rcm=_camera(model), child_frame='PSM2_rcm'))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        with pytest.raises(RegistrationError, match='registers PSM2_rcm in ECM_camera_optical'):
            KinematicsNode(context=ctx, parameter_overrides=[
                Parameter('camera_registration_file', value=str(reg_file))])
        with pytest.raises(RegistrationError, match='camera_registration_file'):
            KinematicsNode(context=ctx, parameter_overrides=[
                Parameter('camera_registration_file', value=str(tmp_path / 'none.yaml'))])
    finally:
        rclpy.try_shutdown(context=ctx)
