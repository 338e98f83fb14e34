"""Camera registration: the solver on synthetic correspondences, the file forms, refusals."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from validation_pkg.errors import RegistrationError
from validation_pkg.registration.registration_file import (dvrk_base_frame, read_registration,
                                                           Registration, write_dvrk_json,
                                                           write_registration)
from validation_pkg.registration.solver import (condition_number, farthest_point_selection,
                                                kabsch_umeyama, path_geometry, project, solve_pnp,
                                                SolverOptions, transform_error, transform_from_rt)
from validation_pkg.truth.model import TruthModel

K = np.array([[415.7, 0.0, 319.5], [0.0, 415.7, 239.5], [0.0, 0.0, 1.0]])
# A camera 6 cm from the RCM looking down the shaft at 37 deg, as in the default scene.
T_TRUE = transform_from_rt([2.5, 0.0, 0.0], [0.002, -0.025, 0.06])


def _cloud(n: int = 400, seed: int = 3) -> np.ndarray:
    """Return marker-like points in the RCM frame: a 5 x 4 x 2 cm box in front of the RCM."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1.0, 1.0, (n, 3)) * [0.025, 0.02, 0.01]
    # centre so that the camera (T_TRUE) sees them 4-8 cm ahead
    centre = np.linalg.inv(T_TRUE) @ np.array([0.0, 0.0, 0.06, 1.0])
    return p + centre[:3]


def test_exact_correspondences_give_the_transform() -> None:
    xyz = _cloud()
    sol = solve_pnp(xyz, project(K, T_TRUE, xyz), K)
    dt_m, dr_deg = transform_error(sol.T_cam_rcm, T_TRUE)
    assert dt_m < 1e-8 and dr_deg < 1e-6
    assert sol.reprojection_rmse_px < 1e-6
    assert len(sol.inliers) == len(xyz)


def test_noise_and_outliers_are_rejected_not_averaged() -> None:
    rng = np.random.default_rng(7)
    xyz = _cloud(600)
    uv = project(K, T_TRUE, xyz) + rng.normal(0.0, 1.0, (600, 2))
    bad = rng.choice(600, 60, replace=False)  # 10 % of the frames tracked something else
    uv[bad] += rng.uniform(15.0, 60.0, (60, 2)) * rng.choice([-1, 1], (60, 2))
    sol = solve_pnp(xyz, uv, K, SolverOptions(max_frames=600))
    dt_m, dr_deg = transform_error(sol.T_cam_rcm, T_TRUE)
    # measured: 0.03 mm, 0.04 deg at 1 px noise with 10 % outliers
    assert dt_m < 0.1e-3 and dr_deg < 0.1
    assert not set(bad.tolist()) & set(sol.inliers.tolist())
    assert 1.0 < sol.reprojection_rmse_px < 1.6  # sqrt(2) for 1 px per axis
    # the same solve with the outliers averaged in is far off (measured 0.41 mm, 0.58 deg)
    plain = solve_pnp(xyz, uv, K, SolverOptions(max_frames=600, ransac_threshold_px=1e3,
                                                mad_factor=1e6))
    assert transform_error(plain.T_cam_rcm, T_TRUE)[0] > 5 * dt_m


def test_a_distorted_image_is_registered_through_its_distortion() -> None:
    d = np.array([-0.25, 0.08, 0.001, -0.001, 0.0])  # a strong barrel, as an endoscope's
    xyz = _cloud(400)
    uv = project(K, T_TRUE, xyz, d)
    assert np.abs(uv - project(K, T_TRUE, xyz)).max() > 5.0  # the lens matters here
    sol = solve_pnp(xyz, uv, K, dist_coeffs=d)
    dt_m, dr_deg = transform_error(sol.T_cam_rcm, T_TRUE)
    assert dt_m < 1e-8 and dr_deg < 1e-6 and sol.reprojection_rmse_px < 1e-6
    # ignoring the lens biases the solution (or leaves most frames as outliers)
    ideal = solve_pnp(xyz, uv, K, SolverOptions(ransac_threshold_px=50.0))
    assert transform_error(ideal.T_cam_rcm, T_TRUE)[0] > 1e-4


def test_collinear_planar_and_small_paths_are_refused() -> None:
    t = np.linspace(-0.02, 0.02, 100)[:, None]
    line = np.hstack([t, 0.5 * t, 0.0 * t]) + [0.0, 0.0, 0.05]
    with pytest.raises(RegistrationError, match='collinear'):
        solve_pnp(line, project(K, T_TRUE, line), K)
    rng = np.random.default_rng(1)
    plane = _cloud(200)
    plane[:, 2] = plane[:, 2].mean() + rng.normal(0.0, 1e-4, 200)
    with pytest.raises(RegistrationError, match='planar'):
        solve_pnp(plane, project(K, T_TRUE, plane), K)
    small = _cloud(200) * 0.001 + _cloud(1)[0]
    with pytest.raises(RegistrationError, match='too little motion'):
        solve_pnp(small, project(K, T_TRUE, small), K)
    with pytest.raises(RegistrationError, match='usable frames'):
        solve_pnp(_cloud(5), project(K, T_TRUE, _cloud(5)), K)


def test_unrelated_pixels_find_no_consensus() -> None:
    rng = np.random.default_rng(2)
    xyz = _cloud(300)
    uv = rng.uniform([0, 0], [640, 480], (300, 2))
    with pytest.raises(RegistrationError, match='no consistent transform|ill-conditioned|'
                                                'behind the camera'):
        solve_pnp(xyz, uv, K)


def test_condition_number_grows_as_the_depth_spread_shrinks() -> None:
    xyz = _cloud(300)
    thin = xyz.copy()
    mean = thin.mean(axis=0)
    thin = mean + (thin - mean) * [1.0, 1.0, 0.1]
    assert condition_number(K, T_TRUE, thin) > condition_number(K, T_TRUE, xyz)
    g = path_geometry(xyz)
    assert g.sigma_m[0] >= g.sigma_m[1] >= g.sigma_m[2] > 0


def test_farthest_point_selection_spreads_over_a_lingering_path() -> None:
    rng = np.random.default_rng(4)
    cluster = rng.normal(0.0, 1e-4, (900, 3))
    spread = rng.uniform(-0.02, 0.02, (100, 3))
    xyz = np.vstack([cluster, spread])
    chosen = farthest_point_selection(xyz, 100)
    assert len(chosen) == 100 and len(set(chosen.tolist())) == 100
    assert (chosen >= 900).sum() > 80  # mostly the spread-out part, not the cluster
    assert np.array_equal(farthest_point_selection(xyz, 5000), np.arange(1000))


def test_kabsch_umeyama_recovers_rigid_and_similarity_fits() -> None:
    xyz = _cloud(50)
    moved = xyz @ T_TRUE[:3, :3].T + T_TRUE[:3, 3]
    t, s = kabsch_umeyama(xyz, moved)
    assert s == 1.0 and transform_error(t, T_TRUE)[0] < 1e-12
    t2, s2 = kabsch_umeyama(xyz, 1.5 * (xyz @ T_TRUE[:3, :3].T) + T_TRUE[:3, 3], True)
    assert math.isclose(s2, 1.5, rel_tol=1e-9) and transform_error(t2, T_TRUE)[1] < 1e-6
    with pytest.raises(RegistrationError, match='not collinear'):
        line = np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0])
        kabsch_umeyama(line, line)


def test_the_truth_model_splits_the_camera_chain_at_the_rcm() -> None:
    model = TruthModel()
    psm_q, ecm_q = [0.2, -0.1, 0.12, 0.3, 0.2, -0.1], [0.05, 0.1, 0.01, 0.2]
    t_cam_rcm = model.camera_rcm_transform(psm_q, ecm_q)
    chain = model.poses(psm_q, ecm_q)
    registered = model.poses_registered(psm_q, t_cam_rcm)
    assert np.abs(chain.T_cam_marker - registered.T_cam_marker).max() < 1e-12
    assert np.abs(chain.T_cam_tooltip - registered.T_cam_tooltip).max() < 1e-12
    moved = model.rcm_poses([0.1, 0.0, 0.1, 0.0, 0.0, 0.0]).T_rcm_marker
    assert np.linalg.norm(moved[:3, 3]) > 0.05  # the marker is on the shaft, off the RCM


def test_registration_file_round_trip_and_dvrk_form(tmp_path: Path) -> None:
    reg = Registration(T_cam_rcm=T_TRUE, stats={'reprojection_rmse_px': 0.5, 'frames_used': 12})
    path = tmp_path / 'reg.yaml'
    write_registration(path, reg)
    back = read_registration(path)
    assert np.abs(back.T_cam_rcm - T_TRUE).max() < 1e-12
    assert back.parent_frame == 'ECM_camera_optical' and back.child_frame == 'PSM1_rcm'
    assert back.stats['frames_used'] == 12
    text = path.read_text()
    for key in ('translation_m:', 'quaternion_xyzw:', 'matrix:'):
        assert key in text
    write_dvrk_json(tmp_path / 'dvrk.json', reg, 'ECM')
    doc = json.loads((tmp_path / 'dvrk.json').read_text())
    assert doc == dvrk_base_frame(reg, 'ECM')
    assert doc['base-frame']['reference-frame'] == 'ECM'
    # the dVRK's camera frame: x and y of the optical frame flipped
    assert np.allclose(doc['base-frame']['transform'], np.diag([-1, -1, 1, 1]) @ T_TRUE)


@pytest.mark.parametrize('edit, message', [
    ('translation_m: [1, 2]', 'translation_m must be 3 finite numbers'),
    ('quaternion_xyzw: [0, 0, 0, 2]', 'norm'),
    ('matrix: [[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]', 'not a rigid motion'),
    ('format: other/1', 'format'),
    ("parent_frame: ''", 'parent_frame must be a frame name'),
])
def test_bad_registration_files_are_refused_in_one_line(tmp_path: Path, edit: str,
                                                        message: str) -> None:
    path = tmp_path / 'reg.yaml'
    write_registration(path, Registration(T_cam_rcm=T_TRUE))
    key = edit.split(':')[0]
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith(key)
             and not (key == 'matrix' and ln.startswith('- '))]
    if key == 'matrix':
        lines = [ln for ln in lines if not ln.startswith(('translation_m', 'quaternion'))]
    path.write_text('\n'.join(lines + [edit]) + '\n')
    with pytest.raises(RegistrationError, match=message):
        read_registration(path)
    with pytest.raises(RegistrationError, match='cannot read'):
        read_registration(tmp_path / 'missing.yaml')
