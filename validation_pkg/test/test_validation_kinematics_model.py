"""Ground truth by Pinocchio against MuJoCo's own kinematics, and joint-state validation."""
from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from sim_pkg.model_files import scene_model_path
from tracker_pkg.core.image_geometry import quat_wxyz_to_matrix
from validation_pkg.errors import JointStateError, KinematicsError
from validation_pkg.truth.model import (ECM_JOINTS, joint_positions_by_name,
                                        matrix_to_position_quat, PSM_JOINTS, TruthModel)

# A small dVRK-like scene made for these tests (see the comment in the file).
TEST_MJCF = (Path(__file__).parent / 'data' / 'kinematics_test_scene.xml').read_text()


@pytest.fixture
def model_file(tmp_path: Path) -> Path:
    path = tmp_path / 'scene.xml'
    path.write_text(TEST_MJCF)
    return path


def _mujoco_site_pose(mj: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    sid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, name)
    t = np.eye(4)
    t[:3, :3] = data.site_xmat[sid].reshape(3, 3)
    t[:3, 3] = data.site_xpos[sid]
    return t


def _random_joints(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    psm = rng.uniform([-1.5, -0.9, 0.0, -4.5, -1.3, -1.3], [1.5, 0.9, 0.24, 4.5, 1.3, 1.3])
    ecm = rng.uniform([-1.5, -0.7, 0.0, -1.5], [1.5, 1.1, 0.25, 1.5])
    return psm, ecm


def test_kinematics_matches_mujoco_over_random_configurations(model_file: Path) -> None:
    truth = TruthModel(model_file)
    mj = mujoco.MjModel.from_xml_path(str(model_file))
    data = mujoco.MjData(mj)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(150):
        psm, ecm = _random_joints(rng)
        data.qpos[:] = 0.0
        for arm, names, values in (('PSM1', PSM_JOINTS, psm), ('ECM', ECM_JOINTS, ecm)):
            for name, value in zip(names, values):
                jid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, f'{arm}_{name}')
                data.qpos[mj.jnt_qposadr[jid]] = value
        data.qpos[mj.jnt_qposadr[mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT,
                                                   'PSM1_jaw')]] = rng.uniform(-0.6, 1.3)
        mujoco.mj_kinematics(mj, data)
        cam = _mujoco_site_pose(mj, data, 'ECM_camera_optical')
        expected_marker = np.linalg.inv(cam) @ _mujoco_site_pose(mj, data, 'PSM1_marker')
        expected_tip = np.linalg.inv(cam) @ _mujoco_site_pose(mj, data, 'PSM1_tool_tip')
        poses = truth.poses(psm, ecm)
        worst = max(worst, np.abs(poses.T_cam_marker - expected_marker).max(),
                    np.abs(poses.T_cam_tooltip - expected_tip).max())
    assert worst < 1e-9


def test_joint_names_are_mapped_by_name_not_position(model_file: Path) -> None:
    truth = TruthModel(model_file)
    rng = np.random.default_rng(3)
    psm, ecm = _random_joints(rng)
    order = [5, 2, 0, 4, 1, 3]
    by_name = truth.poses_from_names({PSM_JOINTS[i]: psm[i] for i in order},
                                     dict(zip(reversed(ECM_JOINTS), reversed(ecm))))
    direct = truth.poses(psm, ecm)
    np.testing.assert_allclose(by_name.T_cam_marker, direct.T_cam_marker, atol=1e-12)
    # A swapped pair of values must change the answer: the mapping is not positional.
    swapped = psm.copy()
    swapped[[0, 1]] = swapped[[1, 0]]
    assert np.abs(truth.poses(swapped, ecm).T_cam_marker - direct.T_cam_marker).max() > 1e-6


def test_jaw_does_not_move_marker_or_tip_and_is_accepted(model_file: Path) -> None:
    truth = TruthModel(model_file)
    names = list(PSM_JOINTS) + ['jaw']
    q = truth.psm_positions(names, [0.1, 0.2, 0.05, 0.3, 0.1, -0.1, 0.9])
    np.testing.assert_allclose(q, [0.1, 0.2, 0.05, 0.3, 0.1, -0.1])


@pytest.mark.parametrize('names, positions, fragment', [
    ([], [], 'empty'),
    (['yaw', 'pitch'], [0.0, 0.0], 'missing names: insertion'),
    (list(PSM_JOINTS) + ['elbow'], [0.0] * 7, 'unknown names: elbow'),
    (list(PSM_JOINTS) + ['yaw'], [0.0] * 7, 'duplicated names: yaw'),
    (list(PSM_JOINTS), [0.0] * 5, '6 names but 5 positions'),
    (list(PSM_JOINTS), [0.0, math.nan, 0.0, 0.0, 0.0, 0.0], 'non-finite positions: pitch=nan'),
    (list(PSM_JOINTS), [0.0, 0.0, math.inf, 0.0, 0.0, 0.0], 'insertion=inf'),
])
def test_bad_joint_states_name_the_problem(names: list[str], positions: list[float],
                                           fragment: str) -> None:
    with pytest.raises(JointStateError, match='PSM1 joint state') as info:
        joint_positions_by_name(names, positions, PSM_JOINTS, 'PSM1', ignored=('jaw',))
    assert fragment in str(info.value)


def test_mismatched_velocity_length_is_an_error() -> None:
    with pytest.raises(JointStateError, match='4 names but 3 velocities'):
        joint_positions_by_name(list(ECM_JOINTS), [0.0] * 4, ECM_JOINTS, 'ECM',
                                velocities=[0.0] * 3)


def test_missing_model_and_missing_frame_are_kinematics_errors(tmp_path: Path) -> None:
    with pytest.raises(KinematicsError, match='model file not found'):
        TruthModel(tmp_path / 'nope.xml')
    bad = tmp_path / 'bad.xml'
    bad.write_text(TEST_MJCF.replace('PSM1_marker', 'PSM1_band_centre'))
    with pytest.raises(KinematicsError, match='site PSM1_marker not in model'):
        TruthModel(bad)
    bad.write_text(TEST_MJCF.replace('ECM_roll', 'ECM_spin'))
    with pytest.raises(KinematicsError, match='joint ECM_roll not in model'):
        TruthModel(bad)


def test_pose_to_position_and_quaternion_round_trip(model_file: Path) -> None:
    poses = TruthModel(model_file).poses([0.2, -0.3, 0.1, 1.0, 0.2, 0.3], [0.1, 0.2, 0.05, 0.3])
    xyz, quat = matrix_to_position_quat(poses.T_cam_marker)
    np.testing.assert_allclose(xyz, poses.T_cam_marker[:3, 3])
    np.testing.assert_allclose(quat_wxyz_to_matrix(quat), poses.T_cam_marker[:3, :3], atol=1e-12)


def test_the_project_scene_is_read_by_pinocchios_own_mjcf_parser() -> None:
    assert TruthModel(scene_model_path()).loaded_by == 'mjcf'


def test_a_file_with_several_trees_goes_through_the_mujoco_skeleton(model_file: Path) -> None:
    # The test scene has the PSM and the ECM as separate trees under the worldbody, which
    # Pinocchio's parser cuts to the first: the camera frame is missing there.
    assert TruthModel(model_file).loaded_by == 'skeleton'
