"""A moving endoscope: the truth from the ECM's joint states follows the rendered camera."""
import numpy as np
from sim_pkg import dh
from sim_pkg.scenario import scenario_from_dict
from sim_pkg.simulator import Simulator
from validation_pkg.truth.model import TruthModel


def test_truth_of_the_measured_joints_is_the_marker_seen_by_the_moving_camera():
    sc = scenario_from_dict({
        'name': 'ecm_motion_truth', 'duration_s': 1.0, 'seed': 2,
        'camera': {'width': 64, 'height': 48},
        'ecm': {'motion': {'amplitude': {'yaw': 0.1, 'pitch': 0.08, 'insertion': 0.01,
                                         'roll': 0.3},
                           'period_s': {'yaw': 1.0, 'pitch': 1.3, 'insertion': 1.7,
                                        'roll': 2.1}, 'ramp_s': 0.2}},
    }, 'ecm_motion_truth.yaml')
    truth = TruthModel()
    moved = []
    with Simulator(sc, render=False) as sim:
        for _ in range(30):
            frame = sim.step(render=False)
            q = frame.joint_positions
            psm = {j.name: q[f'PSM1_{j.name}'] for j in dh.PSM_JOINTS}
            ecm = {j.name: q[f'ECM_{j.name}'] for j in dh.ECM_JOINTS}
            poses = truth.poses_from_names(psm, ecm)
            seen = sim.site_in_camera('PSM1_marker')
            # Pinocchio against MuJoCo on the same joint values: measured 1e-15 (a stale ECM
            # pose, the joint_positions instead of the measured ones, is 0.3 off)
            assert np.abs(poses.T_cam_marker - seen).max() < 1e-9
            moved.append(ecm['roll'])
    assert max(moved) - min(moved) > 0.1  # the ECM did move (roll by 0.3 rad amplitude)
