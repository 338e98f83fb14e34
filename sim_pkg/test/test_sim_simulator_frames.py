"""The simulator: lockstep time, camera matrix, determinism, the band where K says it is."""
import math

import numpy as np
import pytest
from sim_pkg.model_files import scene_model_path
from sim_pkg.scenario import CameraConfig, EcmConfig, load_scenario
from sim_pkg.simulator import camera_matrix, PSM_JOINT_NAMES, Simulator, substeps_per_frame


def _marker_pixel(sim):
    t = sim.site_in_camera('PSM1_marker')
    p = sim.K @ t[:3, 3]
    return p[:2] / p[2], t


def test_camera_matrix_centre_and_focal():
    k = camera_matrix(640, 480, 60.0)
    assert k[0, 2] == 319.5 and k[1, 2] == 239.5
    assert math.isclose(k[1, 1], 240.0 / math.tan(math.radians(30.0)))
    assert k[0, 0] == k[1, 1]


def test_substeps_keep_the_timestep_at_most_1_ms():
    for rate in (1.0, 24.0, 30.0, 60.0, 333.0, 1000.0):
        n = substeps_per_frame(rate)
        assert 1.0 / (rate * n) <= 0.001 + 1e-12
        assert 1.0 / (rate * (n - 1 if n > 1 else 1)) > 0.001 or n == 1


def test_lockstep_time_and_measured_states():
    sim = Simulator(load_scenario('suture'), render=False)
    frames = [sim.step() for _ in range(90)]
    assert [f.index for f in frames] == list(range(1, 91))
    assert [f.t_ns for f in frames] == [round(k * 1e9 / 30.0) for k in range(1, 91)]
    assert math.isclose(sim.data.time, 3.0)
    last = frames[-1]
    assert set(PSM_JOINT_NAMES) <= set(last.joint_positions)
    assert 'ECM_insertion' in last.joint_velocities
    errors = [abs(f.joint_positions[n] - f.joint_commands[n]) for f in frames[30:]
              for n in PSM_JOINT_NAMES]
    # the servos follow the command closely but not exactly (physics, not teleporting)
    assert max(errors) < 0.05 and np.median(errors) > 1e-6
    speeds = [abs(f.joint_velocities['PSM1_yaw']) for f in frames]
    assert max(speeds) > 0.05


def test_same_seed_same_frames():
    sc = load_scenario('random_smooth').with_overrides(
        camera=CameraConfig(width=160, height=120, fovy_deg=60.0, rate_hz=30.0))
    runs = []
    for _ in range(2):
        with Simulator(sc) as sim:
            runs.append([sim.step() for _ in range(8)])
    for a, b in zip(*runs):
        assert a.t_ns == b.t_ns
        assert a.joint_positions == b.joint_positions
        assert a.joint_velocities == b.joint_velocities
        assert np.array_equal(a.rgb, b.rgb)
    other = sc.with_overrides(seed=sc.seed + 1)
    with Simulator(other, render=False) as sim:
        c = [sim.step() for _ in range(8)]
    assert c[-1].joint_positions != runs[0][-1].joint_positions


def test_frame_is_rgb_top_row_first():
    with Simulator(load_scenario('suture')) as sim:
        frame = sim.step()
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.rgb.flags['C_CONTIGUOUS']
    # the tissue is pinkish: red dominates over most of the image
    r, g = frame.rgb[..., 0].astype(int), frame.rgb[..., 1].astype(int)
    assert np.mean(r > g) > 0.5


@pytest.mark.parametrize('band_rgb, channel', [((0.0, 0.8, 0.1), 1), ((0.1, 0.2, 0.9), 2)])
def test_marker_projects_onto_the_rendered_band(band_rgb, channel):
    sc = load_scenario('suture').with_overrides(band_rgb=band_rgb)
    hits = 0
    with Simulator(sc) as sim:
        for i in range(1, 541):
            render = i % 60 == 0
            frame = sim.step(render=render)
            if not render:
                continue
            uv, _ = _marker_pixel(sim)
            u, v = int(round(uv[0])), int(round(uv[1]))
            rgb = frame.rgb.astype(int)
            others = [c for c in range(3) if c != channel]
            mask = (rgb[..., channel] > 100) & (rgb[..., channel] > rgb[..., others[0]] + 50) \
                & (rgb[..., channel] > rgb[..., others[1]] + 50)
            assert mask.sum() > 50, f'no band pixels in frame {i}'
            ys, xs = np.nonzero(mask)
            # the band's axis centre is inside the cylinder: seen obliquely, its projection
            # lands on the band's visible surface, not necessarily on its 2D centroid
            nearest = np.hypot(xs - uv[0], ys - uv[1]).min()
            assert nearest <= 1.0, f'frame {i}: marker at {(u, v)} is {nearest:.1f} px off'
            assert math.hypot(xs.mean() - uv[0], ys.mean() - uv[1]) < 25.0
            hits += 1
    assert hits == 9


def test_camera_matrix_matches_the_rendered_image_to_a_fifth_of_a_pixel(tmp_path):
    # A small blue sphere at a known point in the optical frame, off the axis so that a
    # flip or a half-pixel offset of the principal point would show; its rendered centroid
    # must be K's projection of its centre.
    sc = load_scenario('suture')
    probe = Simulator(sc, render=False)
    optical = probe.site_pose('ECM_camera_optical')
    results = []
    for xyz_opt in ([-0.03, -0.02, 0.1], [0.035, 0.025, 0.12]):
        centre = optical[:3, :3] @ np.array(xyz_opt) + optical[:3, 3]
        xml = scene_model_path().read_text().replace(
            '  <worldbody>\n',
            '  <worldbody>\n    <geom name="probe" type="sphere" size="0.003" pos="'
            + ' '.join(repr(float(v)) for v in centre)
            + '" rgba="0 0 1 1"/>\n', 1)
        path = tmp_path / 'probe.xml'
        path.write_text(xml)
        with Simulator(sc, model_path=path) as sim:
            rgb = sim.render()[0].astype(int)
            k = sim.K
        mask = (rgb[..., 2] > rgb[..., 0] + 40) & (rgb[..., 2] > rgb[..., 1] + 40)
        assert mask.sum() > 100
        ys, xs = np.nonzero(mask)
        uv = (k @ np.array(xyz_opt))[:2] / xyz_opt[2]
        results.append((xs.mean() - uv[0], ys.mean() - uv[1]))
    for du, dv in results:
        assert abs(du) < 0.2 and abs(dv) < 0.2, results  # a half-pixel slip shows as 0.5


@pytest.mark.parametrize('rate_hz', [24.0, 29.97, 60.0])
def test_lockstep_at_other_rates(rate_hz):
    sc = load_scenario('circle')
    sc = sc.with_overrides(camera=CameraConfig(64, 48, 60.0, rate_hz), duration_s=1.0)
    sim = Simulator(sc, render=False)
    n = sim.frames_for_duration(sc.duration_s)
    assert n == int(rate_hz * 1.0 + 1e-9)
    frames = [sim.step() for _ in range(n)]
    assert [f.t_ns for f in frames] == [round(k * 1e9 / rate_hz) for k in range(1, n + 1)]
    assert sim.model.opt.timestep * sim.n_substeps * rate_hz == pytest.approx(1.0, abs=1e-12)
    assert math.isclose(sim.data.time, n / rate_hz)


def test_ecm_joint_positions_move_the_camera():
    base = Simulator(load_scenario('suture'), render=False)
    deeper = Simulator(load_scenario('suture').with_overrides(
        ecm=EcmConfig(insertion=0.08)), render=False)
    a = base.site_pose('ECM_camera_optical')
    b = deeper.site_pose('ECM_camera_optical')
    # insertion moves the scope tip 3 cm along its viewing axis
    assert np.allclose(b[:3, 3] - a[:3, 3], 0.03 * a[:3, 2], atol=1e-9)
    assert np.allclose(a[:3, :3], b[:3, :3], atol=1e-12)
    assert deeper.joint_state()[0]['ECM_insertion'] == pytest.approx(0.08)
