"""
A recording with only the dVRK's own topics goes through the whole real-robot chain.

The bag holds what a dVRK and its video pipeline publish (camera image and info, the PSM's
measured_js, jaw measured_js, measured_cp and setpoint_js), no truth, no ECM and no project
topic. retrack_bag adds the estimates, register_camera finds T_cam_rcm and writes a copy with
the truth from the registration, and score_bag scores it; the registration is compared with
the simulator's own transform, and the score with the one of a truth by the ECM chain. A
second bag of the same frames holds the video as a real user records it: image_transport's
compressed topic only (JPEG, `rgb8; jpeg compressed bgr8`), no raw image.
"""
from __future__ import annotations

import json
from pathlib import Path

from bag_pkg.qos import qos_profile
from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from common_pkg import contract
from common_pkg.stamps import ns_to_stamp
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
from sim_pkg import dvrk_topics
from sim_pkg.compressed_image import encode_jpeg, JPEG_FORMAT
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import PSM_PREFIX, Simulator
from tracker_pkg import retrack_cli
from validation_pkg.registration import register_cli
from validation_pkg.registration.from_bag import read_correspondences
from validation_pkg.registration.registration_file import read_registration
from validation_pkg.registration.solver import solve_pnp, transform_error
from validation_pkg.scoring import score_cli
from validation_pkg.truth.model import TruthModel
from validation_pkg.truth.offline import write_truth_bag

DURATION_S = 20.0
DVRK_TOPICS = {
    contract.IMAGE_TOPIC: 'sensor_msgs/msg/Image',
    contract.CAMERA_INFO_TOPIC: 'sensor_msgs/msg/CameraInfo',
    contract.PSM_JS_TOPIC: 'sensor_msgs/msg/JointState',
    contract.PSM_JAW_JS_TOPIC: 'sensor_msgs/msg/JointState',
    contract.PSM_MEASURED_CP_TOPIC: 'geometry_msgs/msg/PoseStamped',
    contract.PSM_SETPOINT_JS_TOPIC: 'sensor_msgs/msg/JointState',
}
# The compressed recording: the same topics with the video as image_transport's compressed
# topic instead of the raw one, at the JPEG quality of the compressed-transport target.
DVRK_COMPRESSED_TOPICS = {
    **{t: m for t, m in DVRK_TOPICS.items() if t != contract.IMAGE_TOPIC},
    contract.IMAGE_COMPRESSED_TOPIC: 'sensor_msgs/msg/CompressedImage',
}
JPEG_QUALITY = 75

pytestmark = pytest.mark.slow


def _camera_info(sim: Simulator) -> CameraInfo:
    # as camera_calibration's file gives it: plumb_bob, K, R = I, P = [K | 0]
    k = sim.K
    msg = CameraInfo(width=sim.width, height=sim.height, distortion_model='plumb_bob')
    msg.header.frame_id = contract.OPTICAL_FRAME
    msg.d = [0.0] * 5
    msg.k = [float(v) for v in k.reshape(-1)]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [k[0, 0], 0.0, k[0, 2], 0.0, 0.0, k[1, 1], k[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def _joint_state(stamp: object, positions: dict[str, float], names: list[str]) -> JointState:
    msg = JointState(name=list(names))
    msg.header.stamp = stamp
    msg.position = [float(positions[PSM_PREFIX + n]) for n in names]
    return msg


def _write_dvrk_bag(path: Path, compressed_path: Path) -> tuple[np.ndarray, int]:
    """Simulate the default scenario into bags of the dVRK's topics; return T_cam_rcm."""
    scenario = load_scenario(contract.DEFAULT_SCENARIO)
    reliable = [qos_profile(reliability='reliable', depth=100)]
    model = TruthModel()
    t_cam_rcm = None
    frames = 0
    with Simulator(scenario) as sim, BagWriter(path) as writer, \
            BagWriter(compressed_path) as packed:
        for topic, msg_type in DVRK_TOPICS.items():
            writer.add_topic(topic, msg_type, reliable)
        for topic, msg_type in DVRK_COMPRESSED_TOPICS.items():
            packed.add_topic(topic, msg_type, reliable)
        info = _camera_info(sim)
        for _ in range(sim.frames_for_duration(DURATION_S)):
            frame = sim.step()
            stamp = ns_to_stamp(frame.t_ns)
            info.header.stamp = stamp
            img = Image(height=sim.height, width=sim.width, encoding='rgb8',
                        step=3 * sim.width, data=frame.rgb.tobytes())
            img.header.stamp, img.header.frame_id = stamp, contract.OPTICAL_FRAME
            psm = _joint_state(stamp, frame.joint_positions, dvrk_topics.PSM_DVRK_NAMES)
            out = {contract.PSM_JS_TOPIC: psm,
                   contract.PSM_JAW_JS_TOPIC: _joint_state(stamp, frame.joint_positions, ['jaw']),
                   contract.PSM_MEASURED_CP_TOPIC: dvrk_topics.measured_cp(sim, stamp),
                   contract.PSM_SETPOINT_JS_TOPIC: dvrk_topics.setpoint_js(frame, stamp),
                   contract.CAMERA_INFO_TOPIC: info, contract.IMAGE_TOPIC: img}
            for topic, msg in out.items():
                writer.write(topic, serialize_message(msg), frame.t_ns, frame.t_ns)
            jpeg = CompressedImage(format=JPEG_FORMAT,
                                   data=encode_jpeg(frame.rgb, JPEG_QUALITY))
            jpeg.header = img.header
            out[contract.IMAGE_COMPRESSED_TOPIC] = jpeg
            for topic in DVRK_COMPRESSED_TOPICS:
                packed.write(topic, serialize_message(out[topic]), frame.t_ns, frame.t_ns)
            if t_cam_rcm is None:
                # the model's own transform: the reference the registration is judged by
                ecm = [frame.joint_positions[f'{contract.ECM}_{n}'] for n in
                       ('yaw', 'pitch', 'insertion', 'roll')]
                t_cam_rcm = np.linalg.inv(sim.site_pose(contract.OPTICAL_FRAME)) @ \
                    sim.site_pose(contract.RCM_SITE)
                chain = model.camera_rcm_transform(psm.position, ecm)
                assert transform_error(chain, t_cam_rcm)[0] < 1e-9  # Pinocchio = MuJoCo
            frames += 1
    return t_cam_rcm, frames


@pytest.fixture(scope='module')
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Return the raw and compressed dVRK-topic bags (keys raw, compressed) and the truth."""
    folder = tmp_path_factory.mktemp('dvrk_recording')
    paths = {'raw': folder / 'dvrk_raw', 'compressed': folder / 'dvrk_compressed'}
    t_ref, frames = _write_dvrk_bag(paths['raw'], paths['compressed'])
    return {**paths, 'folder': folder, 't_ref': t_ref, 'frames': frames}


@pytest.fixture(scope='module')
def recording(recordings: dict) -> tuple[Path, Path, np.ndarray, int]:
    """Return the dVRK-topic bag, its re-tracked copy, the true T_cam_rcm and the frames."""
    raw, tracked = recordings['raw'], recordings['folder'] / 'tracked'
    assert retrack_cli.main([str(raw), str(tracked), '--no-progress']) == 0
    return raw, tracked, recordings['t_ref'], recordings['frames']


def _score(bag: Path, out: Path, capsys: pytest.CaptureFixture) -> dict:
    assert score_cli.main([str(bag), '--out', str(out), '--no-plots']) == 0
    capsys.readouterr()
    return json.loads((out / 'score.json').read_text())


def test_dvrk_topic_set_through_retrack_register_truth_and_score(
        recording: tuple, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    raw, tracked, t_ref, frames = recording
    with BagReader(raw) as reader:
        assert set(reader.topics) == set(DVRK_TOPICS)  # nothing the project adds
    reg_file = tmp_path / 'registration.yaml'
    truth_bag = tmp_path / 'with_truth'
    assert register_cli.main([str(tracked), '--out', str(reg_file), '--dvrk-json',
                              str(tmp_path / 'dvrk.json'), '--plots', str(tmp_path / 'plots'),
                              '--truth-bag', str(truth_bag)]) == 0
    printed = capsys.readouterr().out
    assert 'ECM chain' not in printed  # no ECM topic: nothing to compare with in the bag
    reg = read_registration(reg_file)
    dt_m, dr_deg = transform_error(reg.T_cam_rcm, t_ref)
    # measured on this 20 s recording: 0.28 mm, 0.17 deg, 0.58 px (targets 1 mm, 0.3 deg, 1 px)
    assert dt_m < 0.5e-3 and dr_deg < 0.25
    assert reg.stats['reprojection_rmse_px'] < 0.8
    assert reg.stats['frames_matched'] == frames
    assert (tmp_path / 'plots' / 'registration_residual.png').stat().st_size > 0
    assert (tmp_path / 'plots' / 'registration_image_path.png').stat().st_size > 0
    dvrk = json.loads((tmp_path / 'dvrk.json').read_text())
    assert np.allclose(dvrk['base-frame']['transform'], np.diag([-1, -1, 1, 1]) @ reg.T_cam_rcm)
    registered = _score(truth_bag, tmp_path / 'score_registered', capsys)
    # the same bag with the truth from the simulator's own T_cam_rcm (the ECM chain)
    chain_bag = tmp_path / 'with_chain_truth'
    write_truth_bag(tracked, chain_bag, t_ref)
    chain = _score(chain_bag, tmp_path / 'score_chain', capsys)
    assert registered['frames']['matched'] == frames
    for key in ('x', 'y', 'angle', 'overall'):
        # measured: within 0.005 % (target 0.5 %)
        assert abs(registered['r2_percent'][key] - chain['r2_percent'][key]) < 0.05, key


def test_registration_with_noisy_tracked_pixels(recording: tuple) -> None:
    # Image noise: Gaussian noise (2 px per axis) and 5 % gross outliers added to the tracked
    # pixels of a clean recording's estimates (the robustness scenarios' noise is not in the
    # simulator's scenario keys here).
    _, tracked, t_ref, _ = recording
    data = read_correspondences(tracked, TruthModel())
    worst_m = 0.0
    for seed in range(5):
        rng = np.random.default_rng(seed)
        uv = data.uv_px + rng.normal(0.0, 2.0, data.uv_px.shape)
        out = rng.choice(len(uv), len(uv) // 20, replace=False)
        uv[out] += rng.uniform(10.0, 50.0, (len(out), 2)) * rng.choice([-1, 1], (len(out), 2))
        solution = solve_pnp(data.xyz_rcm_m, uv, data.k_matrix)
        worst_m = max(worst_m, transform_error(solution.T_cam_rcm, t_ref)[0])
    assert worst_m < 1.0e-3  # measured: 0.65 mm at worst over 10 seeds (target 2 mm)


def test_compressed_dvrk_recording_through_retrack_register_truth_and_score(
        recordings: dict, recording: tuple, tmp_path: Path,
        capsys: pytest.CaptureFixture) -> None:
    # What a real user records: the video as JPEG CompressedImage only, no raw image.
    packed, t_ref, frames = recordings['compressed'], recordings['t_ref'], recordings['frames']
    with BagReader(packed) as reader:
        assert set(reader.topics) == set(DVRK_COMPRESSED_TOPICS)
        assert contract.IMAGE_TOPIC not in reader.topics
    tracked = tmp_path / 'tracked'
    assert retrack_cli.main([str(packed), str(tracked), '--no-progress']) == 0
    assert f'{frames} images, {frames} estimates' in capsys.readouterr().out
    reg_file, truth_bag = tmp_path / 'registration.yaml', tmp_path / 'with_truth'
    assert register_cli.main([str(tracked), '--out', str(reg_file),
                              '--truth-bag', str(truth_bag)]) == 0
    capsys.readouterr()
    reg = read_registration(reg_file)
    dt_m, dr_deg = transform_error(reg.T_cam_rcm, t_ref)
    # measured at JPEG quality 75: 0.34 mm, 0.17 deg, 0.61 px (raw: 0.28 mm, 0.17 deg,
    # 0.58 px; targets 1 mm, 0.3 deg, 1 px)
    assert dt_m < 0.5e-3 and dr_deg < 0.25
    assert reg.stats['reprojection_rmse_px'] < 0.8
    assert reg.stats['frames_matched'] == frames
    packed_score = _score(truth_bag, tmp_path / 'score', capsys)
    assert packed_score['frames']['images'] == frames      # counted on the compressed topic
    assert packed_score['frames']['matched'] == frames
    raw_truth = tmp_path / 'raw_truth'   # the raw images' estimates, the model's own truth
    write_truth_bag(recording[1], raw_truth, t_ref)
    raw_score = _score(raw_truth, tmp_path / 'raw_score', capsys)
    for key in ('x', 'y', 'angle'):
        # the target: JPEG at quality 75 keeps R^2 >= 99.5 %; measured 99.998 / 99.997 /
        # 99.982 % on x / y / angle
        assert packed_score['r2_percent'][key] >= 99.5, key
        # measured: within 0.0001 / 0.0034 / 0.016 % of the raw images' R^2 (x / y / angle)
        assert abs(packed_score['r2_percent'][key] - raw_score['r2_percent'][key]) < 0.1, key


NOISY_SCENARIO = 'robust_noise'   # sensor shot and read noise, about 7 grey levels
NOISY_EVERY = 3                   # a frame in three (10 Hz) over the 20 s: a shorter render


def _write_noisy_compressed_bag(path: Path) -> tuple[np.ndarray, int]:
    """Simulate robust_noise into a compressed-only dVRK-topic bag; return T_cam_rcm."""
    scenario = load_scenario(NOISY_SCENARIO)
    reliable = [qos_profile(reliability='reliable', depth=100)]
    frames = 0
    with Simulator(scenario) as sim, BagWriter(path) as writer:
        for topic, msg_type in DVRK_COMPRESSED_TOPICS.items():
            writer.add_topic(topic, msg_type, reliable)
        info = _camera_info(sim)
        t_cam_rcm = None
        for i in range(sim.frames_for_duration(DURATION_S)):
            frame = sim.step(render=i % NOISY_EVERY == 0)
            if frame.rgb is None:
                continue
            if t_cam_rcm is None:   # the ECM holds still: the first frame's transform
                t_cam_rcm = np.linalg.inv(sim.site_pose(contract.OPTICAL_FRAME)) @ \
                    sim.site_pose(contract.RCM_SITE)
            stamp = ns_to_stamp(frame.t_ns)
            info.header.stamp = stamp
            jpeg = CompressedImage(format=JPEG_FORMAT, data=encode_jpeg(frame.rgb, JPEG_QUALITY))
            jpeg.header.stamp, jpeg.header.frame_id = stamp, contract.OPTICAL_FRAME
            out = {contract.PSM_JS_TOPIC: _joint_state(stamp, frame.joint_positions,
                                                       dvrk_topics.PSM_DVRK_NAMES),
                   contract.PSM_JAW_JS_TOPIC: _joint_state(stamp, frame.joint_positions, ['jaw']),
                   contract.PSM_MEASURED_CP_TOPIC: dvrk_topics.measured_cp(sim, stamp),
                   contract.PSM_SETPOINT_JS_TOPIC: dvrk_topics.setpoint_js(frame, stamp),
                   contract.CAMERA_INFO_TOPIC: info, contract.IMAGE_COMPRESSED_TOPIC: jpeg}
            for topic, msg in out.items():
                writer.write(topic, serialize_message(msg), frame.t_ns, frame.t_ns)
            frames += 1
    return t_cam_rcm, frames


def test_registration_of_a_noisy_compressed_recording(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    # The image noise of the robustness scenarios, in the images themselves (not added to the
    # tracked pixels), recorded as a real user does: JPEG CompressedImage only.
    packed, tracked = tmp_path / 'noisy', tmp_path / 'tracked'
    t_ref, frames = _write_noisy_compressed_bag(packed)
    assert retrack_cli.main([str(packed), str(tracked), '--no-progress']) == 0
    reg_file = tmp_path / 'registration.yaml'
    assert register_cli.main([str(tracked), '--out', str(reg_file)]) == 0
    capsys.readouterr()
    reg = read_registration(reg_file)
    dt_m, dr_deg = transform_error(reg.T_cam_rcm, t_ref)
    # measured: 0.30 mm, 0.30 deg, 0.59 px over 200 frames (target 2 mm)
    assert dt_m < 1.0e-3 and dr_deg < 0.5
    assert reg.stats['reprojection_rmse_px'] < 1.0
    assert reg.stats['frames_matched'] == frames
