"""
Synthetic recordings with a known answer, for the scorer's tests and benchmark.

The marker moves in front of a pinhole camera on smooth curves; its x axis turns in the image
through more than a full turn (so the in-image angle crosses +-180 degrees). The estimate is
the truth's pixel plus a chosen offset and seeded noise, back-projected at a chosen depth, with
the truth's angle plus an offset and noise; chosen frames have no estimate (lost frames).
The arrays returned let a test compute the expected score by the formula.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Sequence

from bag_pkg.writer import BagWriter
from common_pkg import contract
from common_pkg.stamps import ns_to_stamp
from geometry_msgs.msg import PoseStamped
import numpy as np
from numpy.typing import NDArray
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, Image
from tracker_pkg.core.image_geometry import (angle_deg_to_quat_wxyz, axis_image_angle_deg,
                                             back_project_pixel, matrix_to_quat_wxyz,
                                             project_points)

K_DEFAULT = ((500.0, 0.0, 320.0), (0.0, 500.0, 240.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class SyntheticSpec:
    """What a synthetic recording holds."""

    frames: int = 300
    rate_hz: float = 30.0
    seed: int = 0
    start_s: int = 100
    pixel_offset_px: tuple[float, float] = (0.0, 0.0)
    pixel_noise_px: float = 0.0
    angle_offset_deg: float = 0.0
    angle_noise_deg: float = 0.0
    angle_turns: float = 1.3
    estimate_depth_m: float | None = None     # None: the truth's depth (exact 3D estimate)
    lost_frames: Sequence[int] = ()
    estimate_stamp_offset_ns: int = 0
    image_size: tuple[int, int] = (640, 480)
    image_payload_size: tuple[int, int] | None = (32, 24)   # None: no image topic
    write_truth: bool = True
    write_estimate: bool = True
    write_camera_info: bool = True
    latency_ms: float = 4.0
    k_matrix: tuple = K_DEFAULT
    chunk_size_bytes: int = 4 * 2**20
    depth_m: float = 0.12
    zero_focal_camera_info: bool = False     # K with fx = fy = 0 (an invalid camera info)
    depth_amplitude_m: float = 0.015
    # The visibility mask per frame (a 40 x 30 mono8 image whose band footprint is 100
    # pixels): the visible fraction of each frame, NaN for an empty footprint (the band out
    # of view); None writes no mask topic.
    mask_visible_fraction: Sequence[float] | None = None
    # Frames the camera drops: no image, camera info or mask (the truth is still written).
    dropped_frames: Sequence[int] = ()


@dataclass
class SyntheticTruth:
    """The series written, for expected values."""

    t_ns: NDArray[np.int64]
    truth_xyz_m: NDArray[np.float64]
    truth_rot: NDArray[np.float64]
    truth_uv: NDArray[np.float64]
    truth_angle_deg: NDArray[np.float64]
    est_uv: NDArray[np.float64]               # NaN at lost frames
    est_angle_deg: NDArray[np.float64]        # NaN at lost frames
    est_xyz_m: NDArray[np.float64]
    k_matrix: NDArray[np.float64] = field(default_factory=lambda: np.asarray(K_DEFAULT))


def _rot_from_x_axis(x_axis: NDArray[np.float64]) -> NDArray[np.float64]:
    x = x_axis / np.linalg.norm(x_axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def make_series(spec: SyntheticSpec) -> SyntheticTruth:
    """Return the truth and estimate series of a spec (no file written)."""
    n = spec.frames
    k = np.asarray(spec.k_matrix, dtype=np.float64)
    period_ns = int(round(1e9 / spec.rate_hz))
    t_ns = spec.start_s * 1_000_000_000 + period_ns * np.arange(n, dtype=np.int64)
    s = np.arange(n) / max(1, n - 1)
    w = 2.0 * math.pi
    xyz = np.stack([0.035 * np.sin(w * 1.0 * s), 0.025 * np.sin(w * 1.5 * s + 0.7),
                    spec.depth_m + spec.depth_amplitude_m * np.sin(w * 0.5 * s)], axis=1)
    phi = w * spec.angle_turns * s + 0.3
    axes = np.stack([np.cos(phi), np.sin(phi), 0.35 * np.ones(n)], axis=1)
    rot = np.stack([_rot_from_x_axis(a) for a in axes])
    uv = project_points(k, xyz)
    angle = np.array([axis_image_angle_deg(k, p, r[:, 0]) for p, r in zip(xyz, rot)])
    rng = np.random.default_rng(spec.seed)
    est_uv = uv + np.asarray(spec.pixel_offset_px) + rng.normal(0.0, spec.pixel_noise_px,
                                                                (n, 2))
    est_angle = angle + spec.angle_offset_deg + rng.normal(0.0, spec.angle_noise_deg, n)
    depth = xyz[:, 2] if spec.estimate_depth_m is None else np.full(n, spec.estimate_depth_m)
    est_xyz = np.stack([back_project_pixel(k, u, v, d) for (u, v), d in zip(est_uv, depth)])
    lost = np.zeros(n, dtype=bool)
    lost[list(spec.lost_frames)] = True
    est_uv[lost] = np.nan
    est_angle[lost] = np.nan
    est_xyz[lost] = np.nan
    return SyntheticTruth(t_ns, xyz, rot, uv, angle, est_uv, est_angle, est_xyz, k)


def _mask_msg(t_ns: int, visible_fraction: float) -> bytes:
    """Return a serialized 40 x 30 mono8 mask: a footprint of 100 pixels, that fraction 255."""
    pixels = np.zeros(40 * 30, dtype=np.uint8)
    if math.isfinite(visible_fraction):
        visible = int(round(100 * visible_fraction))
        pixels[200:200 + visible] = 255
        pixels[200 + visible:300] = 128
    img = Image(width=40, height=30, encoding='mono8', step=40)
    img.header.stamp = ns_to_stamp(t_ns)
    img.header.frame_id = contract.OPTICAL_FRAME
    img.data = pixels.tobytes()
    return serialize_message(img)


def write_synthetic_bag(path: str | Path, spec: SyntheticSpec = SyntheticSpec()
                        ) -> SyntheticTruth:
    """Write a bag directory with camera info, images, truth and estimate poses."""
    truth = make_series(spec)
    k = truth.k_matrix
    width, height = spec.image_size

    def pose_msg(t: int, xyz: NDArray[np.float64], quat: Sequence[float]) -> bytes:
        msg = PoseStamped()
        msg.header.stamp = ns_to_stamp(t)
        msg.header.frame_id = contract.OPTICAL_FRAME
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz)
        o = msg.pose.orientation
        o.w, o.x, o.y, o.z = (float(v) for v in quat)
        return serialize_message(msg)

    image_bytes = b''
    if spec.image_payload_size is not None:
        iw, ih = spec.image_payload_size
        img = Image(width=iw, height=ih, encoding='rgb8', step=3 * iw)
        img.header.frame_id = contract.OPTICAL_FRAME
        img.data = np.random.default_rng(spec.seed).integers(
            0, 255, 3 * iw * ih, dtype=np.uint8).tobytes()
    info = CameraInfo(width=width, height=height, distortion_model='plumb_bob')
    info.header.frame_id = contract.OPTICAL_FRAME
    info.k = [0.0] * 9 if spec.zero_focal_camera_info else [float(v) for v in k.ravel()]
    info.p = [k[0, 0], 0.0, k[0, 2], 0.0, 0.0, k[1, 1], k[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0]
    info.d = [0.0] * 5
    latency_ns = int(spec.latency_ms * 1e6)
    with BagWriter(path, chunk_size_bytes=spec.chunk_size_bytes) as writer:
        if spec.image_payload_size is not None:
            writer.add_topic(contract.IMAGE_TOPIC, 'sensor_msgs/msg/Image')
        if spec.write_camera_info:
            writer.add_topic(contract.CAMERA_INFO_TOPIC, 'sensor_msgs/msg/CameraInfo')
        if spec.write_truth:
            writer.add_topic(contract.TRUTH_MARKER_POSE_TOPIC, 'geometry_msgs/msg/PoseStamped')
        if spec.write_estimate:
            writer.add_topic(contract.TRACKER_POSE_TOPIC, 'geometry_msgs/msg/PoseStamped')
        if spec.mask_visible_fraction is not None:
            writer.add_topic(contract.TRUTH_MARKER_MASK_TOPIC, 'sensor_msgs/msg/Image')
        dropped = set(spec.dropped_frames)
        for i, t in enumerate(truth.t_ns.tolist()):
            if i in dropped:
                if spec.write_truth:
                    writer.write(contract.TRUTH_MARKER_POSE_TOPIC,
                                 pose_msg(t, truth.truth_xyz_m[i],
                                          matrix_to_quat_wxyz(truth.truth_rot[i])),
                                 t + 2_000_000, t)
                continue
            if spec.mask_visible_fraction is not None:
                writer.write(contract.TRUTH_MARKER_MASK_TOPIC,
                             _mask_msg(t, spec.mask_visible_fraction[i]), t + 1_000_000, t)
            if spec.image_payload_size is not None:
                img.header.stamp = ns_to_stamp(t)
                image_bytes = serialize_message(img)
                writer.write(contract.IMAGE_TOPIC, image_bytes, t + 1_000_000, t)
            if spec.write_camera_info:
                info.header.stamp = ns_to_stamp(t)
                writer.write(contract.CAMERA_INFO_TOPIC, serialize_message(info), t + 1_000_000,
                             t)
            if spec.write_truth:
                writer.write(contract.TRUTH_MARKER_POSE_TOPIC,
                             pose_msg(t, truth.truth_xyz_m[i],
                                      matrix_to_quat_wxyz(truth.truth_rot[i])),
                             t + 2_000_000, t)
            if spec.write_estimate and math.isfinite(truth.est_angle_deg[i]):
                te = t + spec.estimate_stamp_offset_ns
                writer.write(contract.TRACKER_POSE_TOPIC,
                             pose_msg(te, truth.est_xyz_m[i],
                                      angle_deg_to_quat_wxyz(float(truth.est_angle_deg[i]))),
                             t + latency_ns, te)
    return truth
