"""The truth of the second instrument: PSM2 by Pinocchio against the DH chain and MuJoCo."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from sim_pkg import dh
from sim_pkg.model_files import scene_model_path
from validation_pkg.truth.model import ECM_JOINTS, PSM_JOINTS, TruthModel


@pytest.fixture(scope='module')
def truth() -> TruthModel:
    return TruthModel(psm_prefix='PSM2')


def _pose_error(a: np.ndarray, b: np.ndarray) -> float:
    """Return the larger of the translation error (m) and the rotation error (rad)."""
    dr = a[:3, :3].T @ b[:3, :3]
    angle = math.acos(max(-1.0, min(1.0, (np.trace(dr) - 1.0) / 2.0)))
    return max(float(np.linalg.norm(a[:3, 3] - b[:3, 3])), angle)


def test_psm2_reads_its_own_sites(truth: TruthModel) -> None:
    assert truth.loaded_by == 'mjcf'
    assert truth.mjcf_psm_joints == tuple(f'PSM2_{n}' for n in PSM_JOINTS)
    q = np.array([0.3, -0.2, 0.1, 0.5, 0.2, -0.3])
    psm1 = TruthModel().rcm_poses(q)
    # the same chain on another mount: the same poses in its own RCM frame, other camera poses
    assert np.allclose(truth.rcm_poses(q).T_rcm_tooltip, psm1.T_rcm_tooltip, atol=1e-12)
    ecm = np.array([0.0, 0.0, 0.05, 0.0])
    assert not np.allclose(truth.poses(q, ecm).T_cam_marker,
                           TruthModel().poses(q, ecm).T_cam_marker, atol=1e-3)


def test_psm2_tool_tip_equals_the_dh_chain(truth: TruthModel) -> None:
    rng = np.random.default_rng(31)
    worst = 0.0
    for _ in range(300):
        q = rng.uniform(dh.PSM.lower, dh.PSM.upper)
        worst = max(worst, _pose_error(truth.rcm_poses(q).T_rcm_tooltip,
                                       dh.forward_kinematics(dh.PSM, q)))
    assert worst < 1e-6, worst


def test_psm2_truth_equals_mujoco_with_both_arms_moving(truth: TruthModel) -> None:
    mj = mujoco.MjModel.from_xml_path(str(scene_model_path()))
    data = mujoco.MjData(mj)
    rng = np.random.default_rng(32)
    worst = 0.0
    for _ in range(100):
        values = {}
        for arm in ('PSM1', 'PSM2'):
            values.update(zip((f'{arm}_{n}' for n in PSM_JOINTS),
                              rng.uniform(dh.PSM.lower, dh.PSM.upper)))
        ecm_values = rng.uniform(dh.ECM.lower, dh.ECM.upper)
        values.update(zip((f'ECM_{n}' for n in ECM_JOINTS), ecm_values))
        for name, value in values.items():
            data.joint(name).qpos[0] = value
        mujoco.mj_kinematics(mj, data)
        cam = np.eye(4)
        cam[:3, :3] = data.site('ECM_camera_optical').xmat.reshape(3, 3)
        cam[:3, 3] = data.site('ECM_camera_optical').xpos
        psm2 = np.array([values[f'PSM2_{n}'] for n in PSM_JOINTS])
        ecm = np.array([values[f'ECM_{n}'] for n in ECM_JOINTS])
        poses = truth.poses(psm2, ecm)
        for site, got in (('PSM2_marker', poses.T_cam_marker),
                          ('PSM2_tool_tip', poses.T_cam_tooltip)):
            want = np.eye(4)
            want[:3, :3] = data.site(site).xmat.reshape(3, 3)
            want[:3, 3] = data.site(site).xpos
            worst = max(worst, np.abs(got - np.linalg.inv(cam) @ want).max())
    assert worst < 1e-9, worst
