"""
Offline re-tracking: run the Tracker over a recording's images, without a ROS graph.

The output bag holds the camera info, every other topic of the input copied through as is
(the truth /PSM1/truth/*, joint states, ...), and fresh estimates on the pose topic, one per
image where the target was found, stamped with the image's stamp and logged at the image's
log time. The input's own tracker outputs (/PSM1/tracker/*) are left out, and so are the
images unless copy_images is set (they make the output as big as the input).
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable

from bag_pkg.errors import BagError
from bag_pkg.qos import qos_profile
from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from common_pkg.contract import (CAMERA_INFO_TOPIC, IMAGE_TOPIC, OPTICAL_FRAME, PSM,
                                 TRACKER_POSE_TOPIC)
import numpy as np
from tracker_pkg.cdr_messages import camera_info_k_from_cdr, parse_image_cdr, pose_stamped_cdr
from tracker_pkg.core.image_geometry import angle_deg_to_quat_wxyz
from tracker_pkg.core.tracker import Tracker, TrackerConfig, TrackResult
from tracker_pkg.errors import CameraInfoError, ImageFormatError, RetrackError
from tracker_pkg.image_conversion import camera_matrix_from_k, image_to_rgb

IMAGE_TYPE = 'sensor_msgs/msg/Image'
CAMERA_INFO_TYPE = 'sensor_msgs/msg/CameraInfo'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
TRACKER_PREFIX = f'/{PSM}/tracker/'


@dataclass(frozen=True)
class RetrackOptions:
    """Topics and choices of a re-tracking run."""

    image_topic: str = IMAGE_TOPIC
    camera_info_topic: str = CAMERA_INFO_TOPIC
    pose_topic: str = TRACKER_POSE_TOPIC
    frame_id: str = OPTICAL_FRAME
    copy_images: bool = False
    compression: str = 'zstd'


@dataclass(frozen=True)
class RetrackStats:
    """What a run did: counts and the time it took."""

    images: int
    estimates: int
    lost: int
    bad_images: int
    bad_camera_infos: int
    copied: int
    seconds: float
    warnings: tuple[str, ...] = ()

    @property
    def frames_per_s(self) -> float:
        """Return images per second of wall time."""
        return self.images / self.seconds if self.seconds > 0 else 0.0


def pose_cdr(stamp_ns: int, frame_id: str, result: TrackResult) -> bytes:
    """Return the serialized PoseStamped of a found result (same content as tracker_node)."""
    xyz = result.xyz_m if result.xyz_m is not None else (0.0, 0.0, 0.0)
    return pose_stamped_cdr(stamp_ns, frame_id, xyz, angle_deg_to_quat_wxyz(result.angle_deg))


def _camera_matrix(data: bytes) -> np.ndarray:
    """Return the checked K of a serialized CameraInfo (CameraInfoError / ImageFormatError)."""
    return camera_matrix_from_k(camera_info_k_from_cdr(data))


def _first_camera_matrix(reader: BagReader, topic: str) -> np.ndarray | None:
    for msg in reader.messages(topics=[topic]):
        try:
            return _camera_matrix(msg.data)
        except (CameraInfoError, ImageFormatError):
            continue
    return None


def retrack_bag(in_bag: str, out_bag: str, config: TrackerConfig | None = None,
                options: RetrackOptions | None = None,
                progress: Callable[[int, int], None] | None = None) -> RetrackStats:
    """
    Re-track the images of in_bag into a new bag out_bag.

    :param progress: called as progress(done, total) every few images.
    :raises RetrackError: unreadable input, no images, no usable camera info (pinhole),
        existing or unwritable output.
    """
    opts = options or RetrackOptions()
    cfg = (config or TrackerConfig()).validate()
    start = time.perf_counter()
    try:
        reader = BagReader(in_bag)
    except BagError as exc:
        raise RetrackError(f'cannot read {in_bag}: {exc}') from None
    with reader:
        topics = reader.topics
        image_info = topics.get(opts.image_topic)
        if image_info is None or image_info.message_count == 0:
            raise RetrackError(f'{in_bag}: no images on {opts.image_topic} (topics: '
                               f'{", ".join(topics) or "none"})')
        if image_info.msg_type != IMAGE_TYPE:
            raise RetrackError(f'{in_bag}: {opts.image_topic} is {image_info.msg_type}, '
                               f'not {IMAGE_TYPE}')
        k = None
        if opts.camera_info_topic in topics:
            k = _first_camera_matrix(reader, opts.camera_info_topic)
        if k is None and cfg.projection == 'pinhole':
            raise RetrackError(f'{in_bag}: no valid camera info on {opts.camera_info_topic} '
                               '(the pinhole projection needs K)')
        copied_topics = [t for t in topics
                         if t != opts.pose_topic and not t.startswith(TRACKER_PREFIX)
                         and (t != opts.image_topic or opts.copy_images)]
        try:
            writer = BagWriter(out_bag, compression=opts.compression)
        except BagError as exc:
            raise RetrackError(f'cannot create {out_bag}: {exc}') from None
        tracker = Tracker(cfg, k)
        images = estimates = lost = bad_images = bad_infos = copied = 0
        total = image_info.message_count
        try:
            for name in copied_topics:
                info = topics[name]
                writer.add_topic(name, info.msg_type, info.offered_qos_profiles or None)
            writer.add_topic(opts.pose_topic, POSE_TYPE,
                             [qos_profile(reliability='reliable', depth=100)])
            wanted = copied_topics + ([opts.image_topic] if not opts.copy_images else [])
            for msg in reader.messages(topics=wanted):
                if msg.topic != opts.image_topic:
                    writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)
                    copied += 1
                    if msg.topic == opts.camera_info_topic:
                        try:
                            tracker.set_camera_matrix(_camera_matrix(msg.data))
                        except (CameraInfoError, ImageFormatError):
                            bad_infos += 1  # keep the last good K
                    continue
                if opts.copy_images:
                    writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)
                    copied += 1
                images += 1
                if progress is not None and (images % 25 == 0 or images == total):
                    progress(images, total)
                try:
                    img = parse_image_cdr(msg.data)
                    rgb = image_to_rgb(img.height, img.width, img.encoding, img.step, img.data)
                except ImageFormatError:
                    bad_images += 1
                    continue
                result = tracker.track(rgb)
                if not result.found:
                    lost += 1
                else:
                    writer.write(opts.pose_topic,
                                 pose_cdr(img.stamp_ns, opts.frame_id or img.frame_id, result),
                                 msg.log_time_ns, msg.log_time_ns)
                    estimates += 1
            writer.close()
        except BagError as exc:
            try:
                writer.close()
            except BagError:
                pass
            raise RetrackError(f'{exc}') from None
        warnings = tuple(reader.warnings)
    return RetrackStats(images=images, estimates=estimates, lost=lost, bad_images=bad_images,
                        bad_camera_infos=bad_infos, copied=copied,
                        seconds=time.perf_counter() - start, warnings=warnings)
