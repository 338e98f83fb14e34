"""Fixtures of tracker_pkg's tests: frames rendered by the project's simulator, with truth."""
from __future__ import annotations

from dataclasses import dataclass

from bag_pkg.writer import BagWriter
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, Image, JointState
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import Simulator
from tracker_pkg.core import image_geometry as ig
from tracker_pkg.image_conversion import fill_image_msg


@dataclass(frozen=True)
class TruthFrame:
    """One rendered frame and the projected truth of PSM1_marker."""

    rgb: np.ndarray
    k: np.ndarray
    uv_px: np.ndarray
    angle_deg: float
    xyz_m: np.ndarray
    t_ns: int
    axis: np.ndarray | None = None   # the marker's x axis (along the shaft toward the tip)


def _render(scenario_name: str, n_frames: int, every: int, seed: int | None = None
            ) -> list[TruthFrame]:
    scenario = load_scenario(scenario_name)
    if seed is not None:
        scenario = scenario.with_overrides(seed=seed)
    frames = []
    with Simulator(scenario) as sim:
        for i in range(n_frames * every):
            frame = sim.step(render=(i % every) == every - 1)
            if frame.rgb is None:
                continue
            t = sim.site_in_camera('PSM1_marker')
            p, axis = t[:3, 3], t[:3, 0]
            frames.append(TruthFrame(
                rgb=frame.rgb, k=sim.K.copy(), uv_px=ig.project_points(sim.K, p),
                angle_deg=ig.axis_image_angle_deg(sim.K, p, axis), xyz_m=p.copy(),
                t_ns=frame.t_ns, axis=axis.copy()))
    return frames


@pytest.fixture(scope='session')
def sim_sweep() -> list[TruthFrame]:
    """Return 48 frames spread over two scenarios (poses far apart)."""
    return _render('random_smooth', 24, 12) + _render('figure8', 24, 12)


@pytest.fixture(scope='session')
def sim_sequence() -> list[TruthFrame]:
    """Return 60 consecutive frames (30 Hz) of the circle scenario (smooth motion)."""
    return _render('circle', 60, 1)


def write_truth_bag(path, frames: list[TruthFrame], encoding: str = 'rgb8',
                    extra_images: list[tuple[int, bytes]] = ()) -> None:
    """Write a recording like the pipeline's: images, camera info, truth poses, joint states."""
    with BagWriter(path) as writer:
        writer.add_topic('/ECM/camera/image_raw', 'sensor_msgs/msg/Image')
        writer.add_topic('/ECM/camera/camera_info', 'sensor_msgs/msg/CameraInfo')
        writer.add_topic('/PSM1/truth/marker_pose', 'geometry_msgs/msg/PoseStamped')
        writer.add_topic('/PSM1/measured_js', 'sensor_msgs/msg/JointState')
        writer.add_topic('/PSM1/tracker/marker_pose', 'geometry_msgs/msg/PoseStamped')
        for f in frames:
            sec, nsec = divmod(f.t_ns, 1_000_000_000)
            img = Image()
            fill_image_msg(img, f.rgb, encoding)
            img.header.stamp.sec, img.header.stamp.nanosec = sec, nsec
            img.header.frame_id = 'ECM_camera_optical'
            info = CameraInfo()
            info.header = img.header
            info.height, info.width = f.rgb.shape[:2]
            info.k = [float(v) for v in f.k.ravel()]
            truth = PoseStamped()
            truth.header = img.header
            truth.pose.position.x, truth.pose.position.y, truth.pose.position.z = (
                float(v) for v in f.xyz_m)
            js = JointState()
            js.header = img.header
            js.name, js.position = ['yaw'], [0.0]
            old = PoseStamped()
            old.header = img.header
            writer.write('/ECM/camera/camera_info', serialize_message(info), f.t_ns)
            writer.write('/ECM/camera/image_raw', serialize_message(img), f.t_ns + 1000)
            writer.write('/PSM1/measured_js', serialize_message(js), f.t_ns)
            writer.write('/PSM1/truth/marker_pose', serialize_message(truth), f.t_ns + 2000)
            writer.write('/PSM1/tracker/marker_pose', serialize_message(old), f.t_ns + 3000)
        for t_ns, data in extra_images:
            writer.write('/ECM/camera/image_raw', data, t_ns)


@pytest.fixture(scope='session')
def truth_bag_writer():
    """Return write_truth_bag (a fixture, so that test modules need not import conftest)."""
    return write_truth_bag
