"""PSM2 in the scene: its DH chain, its mount, hidden unless present; one-arm scenes unchanged."""
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from sim_pkg import dh
from sim_pkg.arms import load_scene_model
from sim_pkg.arms_config import KNOWN_ARMS
from sim_pkg.model_files import scene_model_path
from sim_pkg.scenario import load_scenario
from sim_pkg.scene_generator import (generate_mjcf, HIDDEN_GROUP, nominal_camera_optical_in_world,
                                     psm_base_in_world)
from sim_pkg.simulator import Simulator

N_CONFIGS = 300
JOINTS = [j.name for j in dh.PSM_JOINTS]


@pytest.fixture(scope='module')
def mj():
    model = mujoco.MjModel.from_xml_path(str(scene_model_path()))
    return model, mujoco.MjData(model)


def _site(data, name):
    t = np.eye(4)
    t[:3, :3] = data.site(name).xmat.reshape(3, 3)
    t[:3, 3] = data.site(name).xpos
    return t


def _set_random(rng, data, arms=('PSM1', 'PSM2')):
    out = {}
    for arm in arms:
        q = rng.uniform(dh.PSM.lower, dh.PSM.upper)
        for n, v in zip(JOINTS, q):
            data.joint(f'{arm}_{n}').qpos[0] = v
        data.joint(f'{arm}_jaw').qpos[0] = rng.uniform(*dh.PSM_JAW_LIMITS)
        out[arm] = q
    return out


def test_psm2_joints_sites_and_servos_follow_the_contract(mj):
    model, _ = mj
    names = [model.joint(i).name for i in range(model.njnt)]
    assert names[-7:] == [f'PSM2_{n}' for n in JOINTS] + ['PSM2_jaw']
    for joint in dh.PSM_JOINTS:
        assert np.allclose(model.joint(f'PSM2_{joint.name}').range, [joint.q_min, joint.q_max])
        model.actuator(f'PSM2_{joint.name}_servo')
    for site in ('PSM2_rcm', 'PSM2_tool_tip', 'PSM2_marker'):
        model.site(site)
    # everything of PSM2 is under the one root body Pinocchio reads
    robots = model.body('robots').id
    assert model.body_rootid[model.body('PSM2_base').id] == model.body_rootid[robots]


def test_psm2_tool_tip_equals_the_dh_chain(mj):
    model, data = mj
    rng = np.random.default_rng(21)
    worst = 0.0
    for _ in range(N_CONFIGS):
        q = _set_random(rng, data)['PSM2']
        mujoco.mj_kinematics(model, data)
        got = np.linalg.inv(_site(data, 'PSM2_rcm')) @ _site(data, 'PSM2_tool_tip')
        want = dh.forward_kinematics(dh.PSM, q)
        dr = got[:3, :3].T @ want[:3, :3]
        angle = math.acos(max(-1.0, min(1.0, (np.trace(dr) - 1.0) / 2.0)))
        worst = max(worst, float(np.linalg.norm(got[:3, 3] - want[:3, 3])), angle)
    assert worst < 1e-6, worst


def test_psm2_is_psm1_mirrored_about_the_camera_horizontal_plane():
    cam = nominal_camera_optical_in_world()
    rcm1 = np.linalg.inv(cam) @ psm_base_in_world('PSM1')
    rcm2 = np.linalg.inv(cam) @ psm_base_in_world('PSM2')
    assert np.allclose(rcm2[:3, 3], rcm1[:3, 3] * [1.0, -1.0, 1.0], atol=1e-12)
    # the shafts (-z0 at q = 0) mirrored too: 74 deg between them, converging on the work area
    shaft1, shaft2 = -rcm1[:3, 2], -rcm2[:3, 2]
    assert np.allclose(shaft2, shaft1 * [1.0, -1.0, 1.0], atol=1e-12)
    angle_deg = math.degrees(math.acos(float(shaft1 @ shaft2)))
    assert abs(angle_deg - 2.0 * math.degrees(math.atan(0.045 / 0.06))) < 1e-9


def test_pinocchio_frames_of_both_arms_equal_mujoco_sites(mj):
    model, data = mj
    pm = pin.buildModelFromMJCF(str(scene_model_path()))
    pd = pm.createData()
    sites = ['PSM1_marker', 'PSM1_tool_tip', 'PSM2_rcm', 'PSM2_marker', 'PSM2_tool_tip',
             'ECM_camera_optical']
    rng = np.random.default_rng(22)
    for _ in range(50):
        _set_random(rng, data)
        mujoco.mj_kinematics(model, data)
        q = pin.neutral(pm)
        for j in range(model.njnt):
            name = model.joint(j).name
            q[pm.joints[pm.getJointId(name)].idx_q] = data.qpos[model.jnt_qposadr[j]]
        pin.framesForwardKinematics(pm, pd, q)
        for s in sites:
            assert np.allclose(pd.oMf[pm.getFrameId(s)].homogeneous, _site(data, s),
                               atol=1e-9), s


def test_psm2_is_hidden_in_the_file(mj):
    model, _ = mj
    psm2 = [g for g in range(model.ngeom) if model.geom(g).name.startswith('PSM2_')]
    psm1 = [g for g in range(model.ngeom) if model.geom(g).name.startswith('PSM1_')]
    # shaft, band, clevis, wrist and the two jaws, as PSM1's
    assert len(psm2) == len(psm1) == 6
    assert all(model.geom_group[g] == HIDDEN_GROUP for g in psm2)


def test_a_one_arm_scene_compiles_to_the_model_without_psm2(tmp_path):
    one_arm = load_scene_model(scene_model_path(), ('PSM1',), KNOWN_ARMS)
    path = tmp_path / 'one_arm.xml'
    path.write_text(generate_mjcf(second_psm=False))
    reference = mujoco.MjModel.from_xml_path(str(path))
    differing = [name for name in dir(reference) if not name.startswith(('_', 'name'))
                 and isinstance(getattr(reference, name), np.ndarray)
                 and not np.array_equal(getattr(reference, name), getattr(one_arm, name))]
    assert differing == []
    assert one_arm.njnt == reference.njnt == 11


@pytest.mark.parametrize('scenario', ['suture', 'robust_occluder', 'robust_distortion'])
def test_one_arm_frames_are_byte_for_byte_those_of_the_scene_without_psm2(tmp_path, scenario):
    path = tmp_path / 'one_arm.xml'
    path.write_text(generate_mjcf(second_psm=False))
    sc = load_scenario(scenario)
    runs = []
    for model_path in (None, path):
        frames = []
        with Simulator(sc, model_path=model_path, marker_mask=True) as sim:
            for k in range(12):
                f = sim.step(render=k % 4 == 3)
                frames.append((f.rgb, f.marker_mask, f.joint_positions, f.joint_velocities))
        runs.append(frames)
    rendered = 0
    for with_file, without in zip(*runs):
        assert with_file[2] == without[2] and with_file[3] == without[3]
        if with_file[0] is not None:
            rendered += 1
            assert np.array_equal(with_file[0], without[0])
            assert np.array_equal(with_file[1], without[1])
    assert rendered == 3
