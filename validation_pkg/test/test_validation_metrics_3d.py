"""The 3D scores: exact on known errors, and a stereo recording scored end to end."""
import json
import math
from pathlib import Path

from bag_pkg.writer import BagWriter
from common_pkg.contract import (LEFT_CAMERA_INFO_TOPIC, LEFT_OPTICAL_FRAME, TRACKER_POSE_TOPIC,
                                 TRACKER_STATUS_TOPIC, TRUTH_MARKER_POSE_TOPIC)
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo
from tracker_pkg.cdr_messages import diagnostic_status_cdr
from tracker_pkg.core.image_geometry import matrix_to_quat_wxyz, quat_wxyz_to_matrix
from tracker_pkg.core.stereo import axis_to_quat_wxyz
from tracker_pkg.estimate_messages import LEVELS, STATUS_NAME
from validation_pkg.scoring.metrics_3d import axis_errors_deg, rmse_3d_keys, scores_3d
from validation_pkg.scoring.score import score_bag

K = np.array([[415.7, 0.0, 319.5], [0.0, 415.7, 239.5], [0.0, 0.0, 1.0]])
OFFSET_MM = np.array([0.3, -0.4, 1.2])          # |offset| = 1.3 mm


def _rot(axis_deg, about):
    a = math.radians(axis_deg)
    c, s = math.cos(a), math.sin(a)
    if about == 'z':
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _truth(n):
    t = np.arange(n) / 30.0
    xyz = np.stack([0.01 * np.sin(t), 0.008 * np.cos(1.3 * t), 0.09 + 0.01 * np.sin(0.7 * t)],
                   axis=1)
    rots = np.stack([_rot(40.0 + 20.0 * math.sin(ti), 'z') @ _rot(-50.0, 'y') for ti in t])
    return t, xyz, rots


def test_known_offsets_and_axis_errors_are_scored_exactly():
    t, xyz, rots = _truth(50)
    est_xyz = xyz + OFFSET_MM / 1000.0
    # The estimate's x axis 2 deg off the truth's (turned about the truth's z), one flipped.
    est_rot = np.stack([r @ _rot(2.0, 'z') for r in rots])
    est_rot[7] = est_rot[7] @ np.diag([-1.0, -1.0, 1.0])
    quats = np.stack([matrix_to_quat_wxyz(r) for r in est_rot])
    block, series = scores_3d(t, xyz, est_xyz, rots, quats, shaft_axis=True)
    assert block['rmse_mm'] == pytest.approx(1.3, abs=1e-9)
    assert block['max_mm'] == pytest.approx(1.3, abs=1e-9)
    assert block['depth_rmse_mm'] == pytest.approx(1.2, abs=1e-9)
    for i, a in enumerate('xyz'):
        assert block['per_axis_bias_mm'][a] == pytest.approx(OFFSET_MM[i], abs=1e-9)
        assert block['per_axis_rmse_mm'][a] == pytest.approx(abs(OFFSET_MM[i]), abs=1e-9)
    axis = block['axis']
    assert axis['flipped_frames'] == 1
    assert axis['undirected_max_deg'] == pytest.approx(2.0, abs=1e-6)
    assert axis['undirected_rmse_deg'] == pytest.approx(2.0, abs=1e-6)
    assert axis['directed_max_deg'] == pytest.approx(178.0, abs=1e-6)
    assert rmse_3d_keys(block) == {'xyz_mm': block['rmse_mm'],
                                   'depth_mm': block['depth_rmse_mm'],
                                   'axis_deg': axis['undirected_rmse_deg']}
    assert series.error_mm.shape == (50, 3)


def test_without_a_3d_axis_there_is_no_axis_score():
    t, xyz, rots = _truth(10)
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (10, 1))
    block, _ = scores_3d(t, xyz, xyz, rots, quats, shaft_axis=False)
    assert block['axis'] is None and block['orientation'] == 'image_angle'
    assert set(rmse_3d_keys(block)) == {'xyz_mm', 'depth_mm'}
    assert block['rmse_mm'] == 0.0


def test_axis_errors_undirected_is_the_line_angle():
    rots = np.stack([np.eye(3)])
    flipped = matrix_to_quat_wxyz(_rot(180.0 - 30.0, 'z'))
    directed, undirected = axis_errors_deg(rots, np.array([flipped]))
    assert directed[0] == pytest.approx(150.0, abs=1e-9)
    assert undirected[0] == pytest.approx(30.0, abs=1e-9)


def _pose(t_ns, xyz, quat, frame):
    p = PoseStamped()
    p.header.stamp.sec, p.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
    p.header.frame_id = frame
    p.pose.position.x, p.pose.position.y, p.pose.position.z = (float(v) for v in xyz)
    o = p.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in quat)
    return serialize_message(p)


def _write_stereo_bag(path: Path, n: int = 60, with_status: bool = True) -> None:
    t, xyz, rots = _truth(n)
    t_ns = (10**10 + np.round(t * 1e9)).astype(np.int64)
    with BagWriter(path) as w:
        w.add_topic(LEFT_CAMERA_INFO_TOPIC, 'sensor_msgs/msg/CameraInfo')
        w.add_topic(TRUTH_MARKER_POSE_TOPIC, 'geometry_msgs/msg/PoseStamped')
        w.add_topic(TRACKER_POSE_TOPIC, 'geometry_msgs/msg/PoseStamped')
        if with_status:
            w.add_topic(TRACKER_STATUS_TOPIC, 'diagnostic_msgs/msg/DiagnosticStatus')
        for i in range(n):
            info = CameraInfo()
            info.header.stamp.sec, info.header.stamp.nanosec = divmod(int(t_ns[i]), 10**9)
            info.header.frame_id = LEFT_OPTICAL_FRAME
            info.width, info.height = 640, 480
            info.k = [float(v) for v in K.ravel()]
            w.write(LEFT_CAMERA_INFO_TOPIC, serialize_message(info), int(t_ns[i]))
            w.write(TRUTH_MARKER_POSE_TOPIC, _pose(t_ns[i], xyz[i], matrix_to_quat_wxyz(rots[i]),
                                                   LEFT_OPTICAL_FRAME), int(t_ns[i]) + 1000)
            est = xyz[i] + OFFSET_MM / 1000.0
            w.write(TRACKER_POSE_TOPIC, _pose(t_ns[i], est, axis_to_quat_wxyz(rots[i][:, 0]),
                                              LEFT_OPTICAL_FRAME), int(t_ns[i]) + 2000)
            if with_status:
                values = [('stamp_ns', str(int(t_ns[i]))), ('status', 'tracked'),
                          ('orientation', 'shaft_axis')]
                w.write(TRACKER_STATUS_TOPIC,
                        diagnostic_status_cdr(LEVELS['tracked'], STATUS_NAME, 'tracked', 'PSM1',
                                              values), int(t_ns[i]) + 3000)


@pytest.mark.slow
def test_a_stereo_recording_is_scored_in_3d_from_the_left_camera(tmp_path):
    """The whole of score_bag with its plots (12 s on the loaded 2-core machine)."""
    _write_stereo_bag(tmp_path / 'bag')
    result = score_bag(tmp_path / 'bag', tmp_path / 'out')
    s = json.loads((tmp_path / 'out' / 'score.json').read_text())
    assert s['rmse']['xyz_mm'] == pytest.approx(1.3, abs=1e-6)
    assert s['rmse']['depth_mm'] == pytest.approx(1.2, abs=1e-6)
    # The estimate's axis is the truth's x axis exactly (its roll differs: not scored).
    assert s['rmse']['axis_deg'] < 1e-5
    assert s['position_3d']['orientation'] == 'shaft_axis'
    # The in-image angle from the projected 3D axis: the truth's axis, projected at a point
    # 1.3 mm off (measured: R^2 of the angle 99.90 %, RMSE 0.32 deg); read as Rz it is 87 deg
    # off (the next test).
    assert s['r2_percent']['angle'] > 99.8
    assert s['rmse']['angle_deg'] < 0.65
    assert (tmp_path / 'out' / 'error_3d_time.png').exists()
    assert (tmp_path / 'out' / 'error_3d_depth.png').exists()
    report = (tmp_path / 'out' / 'report.md').read_text()
    assert 'axis, undirected (deg)' in report
    assert result.scores['frames']['matched'] == 60


def test_without_a_status_the_orientation_is_read_as_mono(tmp_path):
    _write_stereo_bag(tmp_path / 'bag', with_status=False)
    s = score_bag(tmp_path / 'bag', None).scores
    assert 'axis_deg' not in s['rmse']
    assert s['position_3d']['axis'] is None
    assert s['rmse']['xyz_mm'] == pytest.approx(1.3, abs=1e-6)
    # Read as Rz(in-image angle), the axis-carrying quaternions give the wrong angles
    # (measured RMSE 87 deg).
    assert s['rmse']['angle_deg'] > 40.0


def test_quaternion_helpers_agree():
    r = _rot(25.0, 'z') @ _rot(-40.0, 'y')
    assert np.allclose(quat_wxyz_to_matrix(matrix_to_quat_wxyz(r)), r, atol=1e-12)
