"""The MJCF model against the independent DH chains, and as Pinocchio sees it."""
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from sim_pkg import dh
from sim_pkg.model_files import scene_model_path
from sim_pkg.scene_generator import generate_mjcf

N_CONFIGS = 300
PSM_NAMES = [f'PSM1_{n}' for n in dh.PSM.joint_names]
ECM_NAMES = [f'ECM_{n}' for n in dh.ECM.joint_names]


@pytest.fixture(scope='module')
def mj():
    model = mujoco.MjModel.from_xml_path(str(scene_model_path()))
    return model, mujoco.MjData(model)


def _site(data, name):
    t = np.eye(4)
    t[:3, :3] = data.site(name).xmat.reshape(3, 3)
    t[:3, 3] = data.site(name).xpos
    return t


def _pose_error(a, b):
    """Return (translation error m, rotation error rad) between two 4x4 poses."""
    dr = a[:3, :3].T @ b[:3, :3]
    angle = math.acos(max(-1.0, min(1.0, (np.trace(dr) - 1.0) / 2.0)))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), angle


def _random_state(rng, model, data):
    qp = rng.uniform(dh.PSM.lower, dh.PSM.upper)
    qe = rng.uniform(dh.ECM.lower, dh.ECM.upper)
    jaw = rng.uniform(*dh.PSM_JAW_LIMITS)
    for n, v in zip(PSM_NAMES + ['PSM1_jaw'] + ECM_NAMES, [*qp, jaw, *qe]):
        data.joint(n).qpos[0] = v
    mujoco.mj_kinematics(model, data)
    return qp, qe, jaw


def test_joint_names_and_limits_follow_the_contract(mj):
    model, _ = mj
    names = [model.joint(i).name for i in range(model.njnt)]
    # PSM2 after the ECM (test_sim_bimanual_model.py), so that PSM1 and the ECM keep theirs
    assert names[:len(PSM_NAMES) + 1 + len(ECM_NAMES)] == PSM_NAMES + ['PSM1_jaw'] + ECM_NAMES
    for joint, name in zip(dh.PSM_JOINTS + dh.ECM_JOINTS, PSM_NAMES + ECM_NAMES):
        assert np.allclose(model.joint(name).range, [joint.q_min, joint.q_max])
    assert np.allclose(model.joint('PSM1_jaw').range, dh.PSM_JAW_LIMITS)
    for site in ('PSM1_rcm', 'PSM1_tool_tip', 'PSM1_marker', 'ECM_rcm', 'ECM_tool_tip',
                 'ECM_camera_optical'):
        model.site(site)
    model.camera('ECM_camera')


def test_psm_tool_tip_equals_dh_chain(mj):
    model, data = mj
    rng = np.random.default_rng(11)
    worst = (0.0, 0.0)
    for _ in range(N_CONFIGS):
        qp, _, _ = _random_state(rng, model, data)
        got = np.linalg.inv(_site(data, 'PSM1_rcm')) @ _site(data, 'PSM1_tool_tip')
        err = _pose_error(got, dh.forward_kinematics(dh.PSM, qp))
        worst = (max(worst[0], err[0]), max(worst[1], err[1]))
    assert worst[0] < 1e-6 and worst[1] < 1e-6, worst


def test_ecm_tool_tip_equals_dh_chain(mj):
    model, data = mj
    rng = np.random.default_rng(12)
    for _ in range(N_CONFIGS):
        _, qe, _ = _random_state(rng, model, data)
        got = np.linalg.inv(_site(data, 'ECM_rcm')) @ _site(data, 'ECM_tool_tip')
        t, r = _pose_error(got, dh.forward_kinematics(dh.ECM, qe))
        assert t < 1e-6 and r < 1e-6
        # the optical frame is the ECM tool tip frame
        t, r = _pose_error(_site(data, 'ECM_tool_tip'), _site(data, 'ECM_camera_optical'))
        assert t < 1e-12 and r < 1e-6


def test_camera_is_the_optical_frame_turned_about_x(mj):
    model, data = mj
    rng = np.random.default_rng(13)
    _random_state(rng, model, data)
    mujoco.mj_forward(model, data)  # camera poses come from mj_camlight
    cam = data.camera('ECM_camera')
    optical = _site(data, 'ECM_camera_optical')
    assert np.allclose(cam.xpos, optical[:3, 3], atol=1e-12)
    r_cam = cam.xmat.reshape(3, 3)
    # MuJoCo camera: looks along -z, y up; optical: z forward, y down, x right (both)
    assert np.allclose(r_cam[:, 0], optical[:3, 0], atol=1e-9)
    assert np.allclose(r_cam[:, 1], -optical[:3, 1], atol=1e-9)
    assert np.allclose(r_cam[:, 2], -optical[:3, 2], atol=1e-9)


def test_ecm_base_is_mounted_pitched_minus_45_deg(mj):
    model, data = mj
    mujoco.mj_kinematics(model, data)
    rcm = _site(data, 'ECM_rcm')
    assert np.allclose(rcm[:3, :3], dh.rot_x(dh.ECM_MOUNT_PITCH_RAD)[:3, :3], atol=1e-9)


def test_jaw_does_not_move_the_tool_tip(mj):
    model, data = mj
    rng = np.random.default_rng(14)
    _random_state(rng, model, data)
    before = _site(data, 'PSM1_tool_tip')
    data.joint('PSM1_jaw').qpos[0] = 1.2
    mujoco.mj_kinematics(model, data)
    assert np.allclose(before, _site(data, 'PSM1_tool_tip'), atol=1e-12)


def test_marker_x_axis_points_along_the_shaft_toward_the_tip(mj):
    model, data = mj
    rng = np.random.default_rng(15)
    for _ in range(20):
        qp, _, _ = _random_state(rng, model, data)
        marker = _site(data, 'PSM1_marker')
        rcm = _site(data, 'PSM1_rcm')
        frame4 = rcm @ dh.frame_transforms(dh.PSM, qp)[3]
        shaft = frame4[:3, 2]
        assert np.allclose(marker[:3, 0], shaft, atol=1e-9)
        # the wrist (frame 4 origin) is ahead of the marker along +x
        assert float((frame4[:3, 3] - marker[:3, 3]) @ marker[:3, 0]) > 0.0


def test_pinocchio_frames_equal_mujoco_sites(mj):
    model, data = mj
    pm = pin.buildModelFromMJCF(str(scene_model_path()))
    pd = pm.createData()
    sites = ['PSM1_rcm', 'PSM1_tool_tip', 'PSM1_marker', 'ECM_rcm', 'ECM_tool_tip',
             'ECM_camera_optical']
    for s in sites:
        assert pm.existFrame(s), s
    rng = np.random.default_rng(16)
    for _ in range(100):
        qp, qe, jaw = _random_state(rng, model, data)
        q = pin.neutral(pm)
        for n, v in zip(PSM_NAMES + ['PSM1_jaw'] + ECM_NAMES, [*qp, jaw, *qe]):
            q[pm.joints[pm.getJointId(n)].idx_q] = v
        pin.framesForwardKinematics(pm, pd, q)
        for s in sites:
            assert np.allclose(pd.oMf[pm.getFrameId(s)].homogeneous, _site(data, s),
                               atol=1e-9), s


def test_committed_model_is_what_the_generator_makes():
    assert scene_model_path().read_text() == generate_mjcf()
