"""
Offline re-tracking: run the Tracker over a recording's images, without a ROS graph.

The output bag holds the camera info, every other topic of the input copied through as is
(the truth /PSM1/truth/*, joint states, ...), and fresh estimates as tracker_node publishes
them, stamped with the image's stamp and logged at the image's log time: the pose topic
(tracked or predicted frames), the filtered pose with covariance and the per-frame status.
With smoother set, the filtered pose and the status's state are the forward-backward (RTS)
smoothed ones: the best offline estimate of every frame from all frames. The input's own
tracker outputs (/PSM1/tracker/*) are left out, and so are the camera's images (raw and
`/compressed`) unless copy_images is set (they make the output as big as the input).

Images are raw (sensor_msgs/Image) or image_transport's compressed (sensor_msgs/CompressedImage,
JPEG or PNG, what a real dVRK's video is recorded as); without an image topic given, the raw
topic is read when the bag has raw images, else the compressed one.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable

from bag_pkg.errors import BagError
from bag_pkg.qos import qos_profile
from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from common_pkg.contract import (CAMERA_INFO_TOPIC, COMPRESSED_SUFFIX, IMAGE_TOPIC, OPTICAL_FRAME,
                                 PSM, TRACKER_POSE_COV_TOPIC, TRACKER_POSE_TOPIC,
                                 TRACKER_STATUS_TOPIC)
import numpy as np
from tracker_pkg.cdr_messages import (camera_info_d_from_cdr, camera_info_k_from_cdr,
                                      diagnostic_status_cdr, pose_stamped_cdr,
                                      pose_with_covariance_stamped_cdr)
from tracker_pkg.compressed_image import (check_format, compressed_format_of,
                                          COMPRESSED_IMAGE_TYPE, frame_from_cdr, IMAGE_TYPE,
                                          IMAGE_TYPES)
from tracker_pkg.core.estimator import Estimate, Estimator, EstimatorConfig
from tracker_pkg.core.image_geometry import angle_deg_to_quat_wxyz
from tracker_pkg.core.instruments import InstrumentSet
from tracker_pkg.core.tracker import Tracker, TrackerConfig, TrackResult
from tracker_pkg.errors import CameraInfoError, ImageFormatError, RetrackError
from tracker_pkg.estimate_messages import LEVELS, STATUS_NAME, status_values
from tracker_pkg.image_conversion import camera_matrix_from_k
from tracker_pkg.node_config import InstrumentConfig

CAMERA_INFO_TYPE = 'sensor_msgs/msg/CameraInfo'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
POSE_COV_TYPE = 'geometry_msgs/msg/PoseWithCovarianceStamped'
STATUS_TYPE = 'diagnostic_msgs/msg/DiagnosticStatus'
TRACKER_PREFIX = f'/{PSM}/tracker/'


@dataclass(frozen=True)
class RetrackOptions:
    """Topics and choices of a re-tracking run."""

    # None: the raw image topic when the bag has raw images, else its /compressed topic.
    image_topic: str | None = None
    camera_info_topic: str = CAMERA_INFO_TOPIC
    pose_topic: str = TRACKER_POSE_TOPIC
    pose_cov_topic: str = TRACKER_POSE_COV_TOPIC
    status_topic: str = TRACKER_STATUS_TOPIC
    frame_id: str = OPTICAL_FRAME
    copy_images: bool = False
    compression: str = 'zstd'
    smoother: bool = False
    estimator: EstimatorConfig = EstimatorConfig()
    # Several instruments (tracker_node's instruments parameter): each with its tracker and
    # topics, instead of `config` and the three topics above. Empty: one instrument, PSM1.
    instruments: tuple[InstrumentConfig, ...] = ()


@dataclass(frozen=True)
class RetrackStats:
    """What a run did: counts and the time it took."""

    images: int
    estimates: int
    lost: int
    predicted: int
    bad_images: int
    bad_camera_infos: int
    copied: int
    seconds: float
    warnings: tuple[str, ...] = ()
    image_topic: str = ''

    @property
    def frames_per_s(self) -> float:
        """Return images per second of wall time."""
        return self.images / self.seconds if self.seconds > 0 else 0.0


def pose_cdr(stamp_ns: int, frame_id: str, result: TrackResult) -> bytes:
    """Return the serialized PoseStamped of a found result (same content as tracker_node)."""
    xyz = result.xyz_m if result.xyz_m is not None else (0.0, 0.0, 0.0)
    return pose_stamped_cdr(stamp_ns, frame_id, xyz, angle_deg_to_quat_wxyz(result.angle_deg))


def estimate_messages(e: Estimate, frame_id: str, name: str = PSM
                      ) -> tuple[bytes | None, bytes | None, bytes]:
    """Return the CDR of an Estimate's PoseStamped, PoseWithCovarianceStamped and status."""
    pose = cov = None
    if e.pose_uv_angle is not None:
        quat = angle_deg_to_quat_wxyz(e.pose_uv_angle[2])
        pose = pose_stamped_cdr(e.t_ns, frame_id, e.pose_xyz_m or (0.0, 0.0, 0.0), quat)
        if e.covariance_6x6 is not None and e.filtered_xyz_m is not None:
            cov = pose_with_covariance_stamped_cdr(
                e.t_ns, frame_id, e.filtered_xyz_m,
                angle_deg_to_quat_wxyz(e.filtered.angle_deg), e.covariance_6x6)
    status = diagnostic_status_cdr(LEVELS[e.status], STATUS_NAME, e.status, name,
                                   status_values(e))
    return pose, cov, status


def _camera_matrix(data: bytes) -> np.ndarray:
    """Return the checked K of a serialized CameraInfo (CameraInfoError / ImageFormatError)."""
    return camera_matrix_from_k(camera_info_k_from_cdr(data))


def _cause_first(message: str, damage: list[str]) -> str:
    """Return the message after the bag damage that explains it (the real cause first)."""
    if not damage:
        return message
    more = f' (and {len(damage) - 1} more)' if len(damage) > 1 else ''
    return f'{damage[0]}{more}; then: {message}'


def _first_camera_matrix(reader: BagReader, topic: str) -> np.ndarray | None:
    for msg in reader.messages(topics=[topic]):
        try:
            return _camera_matrix(msg.data)
        except (CameraInfoError, ImageFormatError):
            continue
    return None


def choose_image_topic(topics: dict, requested: str | None) -> str:
    """
    Return the image topic to re-track: the requested one, else raw, else compressed images.

    Without a request: IMAGE_TOPIC when it holds images, else IMAGE_TOPIC + /compressed when
    that does (a compressed-only recording), else IMAGE_TOPIC (refused by the caller).
    """
    if requested:
        return requested
    for topic in (IMAGE_TOPIC, IMAGE_TOPIC + COMPRESSED_SUFFIX):
        info = topics.get(topic)
        if info is not None and info.message_count > 0:
            return topic
    return IMAGE_TOPIC


def camera_image_topics(image_topic: str) -> tuple[str, str]:
    """Return the camera's raw and compressed topics, of either one of them."""
    raw = (image_topic[:-len(COMPRESSED_SUFFIX)] if image_topic.endswith(COMPRESSED_SUFFIX)
           else image_topic)
    return raw, raw + COMPRESSED_SUFFIX


def _check_first_compressed(reader: BagReader, topic: str, in_bag: str) -> None:
    """Refuse a compressed topic whose first image has a format the tracker cannot decode."""
    for msg in reader.messages(topics=[topic]):
        try:
            check_format(compressed_format_of(msg.data))
        except ImageFormatError as exc:
            raise RetrackError(f'{in_bag}: {topic}: {exc}') from None
        return


def retrack_bag(in_bag: str, out_bag: str, config: TrackerConfig | None = None,
                options: RetrackOptions | None = None,
                progress: Callable[[int, int], None] | None = None) -> RetrackStats:
    """
    Re-track the images of in_bag into a new bag out_bag.

    :param progress: called as progress(done, total) every few images.
    :raises RetrackError: unreadable input, no images, no usable camera info (pinhole), a
        compressed format that is neither JPEG nor PNG, existing or unwritable output.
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
        image_topic = choose_image_topic(topics, opts.image_topic)
        image_info = topics.get(image_topic)
        if image_info is None or image_info.message_count == 0:
            raise RetrackError(_cause_first(
                f'{in_bag}: no images on {image_topic} (topics: '
                f'{", ".join(topics) or "none"})', reader.warnings))
        if image_info.msg_type not in IMAGE_TYPES:
            raise RetrackError(_cause_first(
                f'{in_bag}: {image_topic} is {image_info.msg_type or "of unknown type"}, '
                f'not {IMAGE_TYPE} or {COMPRESSED_IMAGE_TYPE}', reader.warnings))
        if image_info.msg_type == COMPRESSED_IMAGE_TYPE:
            _check_first_compressed(reader, image_topic, in_bag)
        k = None
        if opts.camera_info_topic in topics:
            k = _first_camera_matrix(reader, opts.camera_info_topic)
        if k is None and cfg.projection == 'pinhole':
            raise RetrackError(_cause_first(
                f'{in_bag}: no valid camera info on {opts.camera_info_topic} (the pinhole '
                'projection needs K)', reader.warnings))
        arms = opts.instruments or (InstrumentConfig(PSM, cfg, opts.pose_topic,
                                                     opts.pose_cov_topic, opts.status_topic),)
        outputs = {t for a in arms for t in (a.pose_topic, a.pose_cov_topic, a.status_topic)}
        prefixes = (TRACKER_PREFIX, *(f'/{a.name}/tracker/' for a in arms))
        copied_topics = [t for t in topics
                         if t not in outputs and not t.startswith(prefixes)
                         and (t not in camera_image_topics(image_topic) or opts.copy_images)]
        try:
            writer = BagWriter(out_bag, compression=opts.compression)
        except BagError as exc:
            raise RetrackError(f'cannot create {out_bag}: {exc}') from None
        trackers = [Tracker(a.tracker.validate(), k) for a in arms]
        instruments = InstrumentSet([(a.name, Estimator(t, opts.estimator,
                                                        keep_history=opts.smoother))
                                     for a, t in zip(arms, trackers)])
        log_times: list[tuple[int, str]] = []
        images = estimates = lost = predicted = bad_images = bad_infos = copied = 0
        total = image_info.message_count
        try:
            for name in copied_topics:
                info = topics[name]
                writer.add_topic(name, info.msg_type, info.offered_qos_profiles or None)
            reliable = [qos_profile(reliability='reliable', depth=100)]
            for a in arms:
                writer.add_topic(a.pose_topic, POSE_TYPE, reliable)
                writer.add_topic(a.pose_cov_topic, POSE_COV_TYPE, reliable)
                writer.add_topic(a.status_topic, STATUS_TYPE, reliable)
            wanted = copied_topics + ([image_topic] if not opts.copy_images else [])
            for msg in reader.messages(topics=wanted):
                if msg.topic != image_topic:
                    writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)
                    copied += 1
                    if msg.topic == opts.camera_info_topic:
                        try:
                            k_info = _camera_matrix(msg.data)
                            d_info = camera_info_d_from_cdr(msg.data)
                            for tracker in trackers:
                                tracker.set_camera_matrix(k_info)
                                tracker.set_distortion(*d_info)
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
                    img = frame_from_cdr(image_info.msg_type, msg.data)
                except ImageFormatError:
                    bad_images += 1
                    continue
                answers = instruments.step(img.stamp_ns, img.rgb)
                frame_id = opts.frame_id or img.frame_id
                t_log = msg.log_time_ns
                for a, answer in zip(arms, answers):
                    e = answer.estimate
                    pose, cov, status = estimate_messages(e, frame_id, a.name)
                    if pose is None:
                        lost += 1
                    else:
                        writer.write(a.pose_topic, pose, t_log, t_log)
                        estimates += 1
                        predicted += e.status == 'predicted'
                    if opts.smoother:
                        continue
                    if cov is not None:
                        writer.write(a.pose_cov_topic, cov, t_log, t_log)
                    writer.write(a.status_topic, status, t_log, t_log)
                if opts.smoother:
                    log_times.append((t_log, frame_id))
            if opts.smoother:
                smoothed = [est.smoothed() for est in instruments.estimators]
                for i, (t_log, frame_id) in enumerate(log_times):
                    for a, steps in zip(arms, smoothed):
                        _, cov, status = estimate_messages(steps[i], frame_id, a.name)
                        if cov is not None:
                            writer.write(a.pose_cov_topic, cov, t_log, t_log)
                        writer.write(a.status_topic, status, t_log, t_log)
            writer.close()
        except BagError as exc:
            try:
                writer.close()
            except BagError:
                pass
            raise RetrackError(f'{exc}') from None
        warnings = tuple(reader.warnings)
    return RetrackStats(images=images, estimates=estimates, lost=lost, predicted=predicted,
                        bad_images=bad_images,
                        bad_camera_infos=bad_infos, copied=copied,
                        seconds=time.perf_counter() - start, warnings=warnings,
                        image_topic=image_topic)
