"""The truth on the real scene: Pinocchio equals MuJoCo, and it falls on the band in renders."""
from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest
from sim_pkg.model_files import scene_model_path
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import Simulator
from tracker_pkg.core.image_geometry import project_points
from validation_pkg.truth.model import ECM_JOINTS, PSM_JOINTS, TruthModel


def _dvrk(positions: dict[str, float], prefix: str, names: tuple[str, ...]) -> list[float]:
    return [positions[f'{prefix}_{n}'] for n in names]


def test_scene_truth_equals_mujoco_over_random_configurations() -> None:
    truth = TruthModel()          # the default model: sim_pkg's scene
    assert truth.model_path == scene_model_path()
    sim = Simulator(load_scenario('suture'), render=False)
    rng = np.random.default_rng(21)
    worst = 0.0
    qadr = {name: sim.model.joint(name).qposadr[0] for name in sim.joint_names}
    for _ in range(120):
        psm = rng.uniform([-1.5, -0.9, 0.0, -4.5, -1.3, -1.3], [1.5, 0.9, 0.24, 4.5, 1.3, 1.3])
        ecm = rng.uniform([-1.5, -0.7, 0.0, -1.5], [1.5, 1.1, 0.25, 1.5])
        for prefix, names, values in (('PSM1', PSM_JOINTS, psm), ('ECM', ECM_JOINTS, ecm)):
            for name, value in zip(names, values):
                sim.data.qpos[qadr[f'{prefix}_{name}']] = value
        mujoco.mj_kinematics(sim.model, sim.data)
        poses = truth.poses(psm, ecm)
        worst = max(worst,
                    np.abs(poses.T_cam_marker - sim.site_in_camera('PSM1_marker')).max(),
                    np.abs(poses.T_cam_tooltip - sim.site_in_camera('PSM1_tool_tip')).max())
    sim.close()
    assert worst < 1e-9


def _is_band(rgb: np.ndarray) -> np.ndarray:
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return (g > r + 40) & (g > b + 40)


@pytest.mark.slow
def test_truth_projected_through_k_falls_on_the_band_in_rendered_frames() -> None:
    scenario = load_scenario('suture')
    scenario = replace(scenario, camera=replace(scenario.camera, width=320, height=240))
    truth = TruthModel()
    hits, checked, off_band = 0, 0, 0
    with Simulator(scenario) as sim:
        for i in range(1, 151):
            frame = sim.step(render=i % 15 == 0)
            if frame.rgb is None:
                continue
            q = frame.joint_positions
            poses = truth.poses(_dvrk(q, 'PSM1', PSM_JOINTS), _dvrk(q, 'ECM', ECM_JOINTS))
            t = poses.T_cam_marker
            # The centre and two points 2 mm either way along the shaft.
            points = np.stack([t[:3, 3] + s * t[:3, 0] for s in (-0.002, 0.0, 0.002)])
            uv = np.rint(project_points(sim.K, points)).astype(int)
            inside = np.all((uv >= 0) & (uv < [sim.width, sim.height]), axis=1)
            if not inside.all():
                continue
            checked += 1
            band = _is_band(frame.rgb)
            on = band[uv[:, 1], uv[:, 0]]
            hits += int(on.all())
            # A point 3 band radii off the shaft, sideways in the image, is not on the band.
            side = np.array([-(uv[2, 1] - uv[0, 1]), uv[2, 0] - uv[0, 0]], dtype=float)
            side = side / (np.linalg.norm(side) or 1.0)
            radius_px = sim.K[0, 0] * 0.004 / t[2, 3]
            away = np.rint(uv[1] + side * 3.0 * radius_px + 2.0).astype(int)
            if 0 <= away[0] < sim.width and 0 <= away[1] < sim.height:
                off_band += int(not band[away[1], away[0]])
    assert checked >= 8
    assert hits >= checked - 1, f'{hits} of {checked} frames with the truth on the band'
    assert off_band >= checked - 2
