"""
The channels the scorer needs, read from a recording through bag_pkg's index.

Only camera info, the truth marker pose, the tracker's marker pose and (when recorded) the
band's visibility mask are decompressed; the image count comes from the bag's index
(statistics or metadata), so the time taken does not grow with the camera images in the file.
Of each mask only its visible (255) and hidden (128) pixel counts are kept; a recording of a
compressed camera has the mask as PNG on the mask topic + `/compressed`, decoded here.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import importlib
from pathlib import Path
import sys
from typing import Callable

from bag_pkg.errors import BagError
from bag_pkg.reader import BagReader
from common_pkg import contract
from common_pkg.stamps import header_ns
import numpy as np
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message
from sim_pkg.mask_transport import decode_mask_png
from tracker_pkg.cdr_messages import parse_compressed_image_cdr, parse_image_cdr
from validation_pkg.errors import ScoringError

IMAGE_TOPIC = contract.IMAGE_TOPIC
CAMERA_INFO_TOPIC = contract.CAMERA_INFO_TOPIC
TRUTH_TOPIC = contract.TRUTH_MARKER_POSE_TOPIC
ESTIMATE_TOPIC = contract.TRACKER_POSE_TOPIC
MASK_TOPIC = contract.TRUTH_MARKER_MASK_TOPIC
STATUS_TOPIC = contract.TRACKER_STATUS_TOPIC
STATUS_TYPE = 'diagnostic_msgs/msg/DiagnosticStatus'
MASK_VISIBLE = 255
MASK_OCCLUDED = 128
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
CAMERA_INFO_TYPE = 'sensor_msgs/msg/CameraInfo'


@dataclass(frozen=True)
class Topics:
    """Topic names the scorer reads (defaults: the system contract)."""

    image: str = IMAGE_TOPIC
    camera_info: str = CAMERA_INFO_TOPIC
    truth: str = TRUTH_TOPIC
    estimate: str = ESTIMATE_TOPIC
    mask: str = MASK_TOPIC
    status: str = STATUS_TOPIC


@dataclass
class MaskSeries:
    """The visibility mask per frame: header stamps and its visible and hidden pixel counts."""

    t_ns: NDArray[np.int64]
    visible_px: NDArray[np.int64]
    occluded_px: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.t_ns.size)


def mask_counts(data: bytes | memoryview) -> tuple[int, int, int]:
    """
    Return (stamp_ns, pixels 255, pixels 128) of a serialized mono8 mask image.

    :raises ValueError: not mono8, or rows shorter than the width.
    """
    img = parse_image_cdr(data)
    if img.encoding != 'mono8':
        raise ValueError(f'mask encoding {img.encoding!r}, expected mono8')
    if img.step < img.width or len(img.data) < img.step * img.height:
        raise ValueError('mask rows shorter than the image width')
    rows = np.frombuffer(img.data, dtype=np.uint8, count=img.step * img.height)
    pixels = rows.reshape(img.height, img.step)[:, :img.width]
    return (img.stamp_ns, int(np.count_nonzero(pixels == MASK_VISIBLE)),
            int(np.count_nonzero(pixels == MASK_OCCLUDED)))


def compressed_mask_counts(data: bytes | memoryview) -> tuple[int, int, int]:
    """
    Return (stamp_ns, pixels 255, pixels 128) of a serialized PNG mask (CompressedImage).

    :raises ValueError: not PNG, or not a mono8 image.
    """
    msg = parse_compressed_image_cdr(data)
    if 'png' not in msg.format.lower():
        raise ValueError(f'mask format {msg.format!r}, expected a PNG')
    pixels = decode_mask_png(msg.data)
    return (msg.stamp_ns, int(np.count_nonzero(pixels == MASK_VISIBLE)),
            int(np.count_nonzero(pixels == MASK_OCCLUDED)))


@dataclass
class PoseSeries:
    """Poses of one topic in receive order: header stamps, log times, positions, rotations."""

    t_ns: NDArray[np.int64]
    log_ns: NDArray[np.int64]
    xyz_m: NDArray[np.float64]
    quat_wxyz: NDArray[np.float64]

    @staticmethod
    def empty() -> 'PoseSeries':
        """Return a series with no samples."""
        return PoseSeries(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)),
                          np.zeros((0, 4)))

    def __len__(self) -> int:
        return int(self.t_ns.size)

    def take(self, index: NDArray[np.int64]) -> 'PoseSeries':
        """Return the samples at the given indices."""
        return PoseSeries(self.t_ns[index], self.log_ns[index], self.xyz_m[index],
                          self.quat_wxyz[index])


@dataclass
class ScoringInputs:
    """What a recording gives the scorer."""

    k_matrix: NDArray[np.float64]
    image_size: tuple[int, int]
    truth: PoseSeries
    estimate: PoseSeries
    image_count: int
    warnings: list[str] = field(default_factory=list)
    truncated: bool = False
    bag_bytes: int = 0
    # The band's visibility truth; None when the recording has no mask topic.
    mask: MaskSeries | None = None
    # Stamps of the camera frames that were published (one camera info each).
    camera_t_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    # The tracker's per-frame status (stamps, 'tracked' / 'predicted' / 'lost'); None when
    # the recording has no status topic.
    status: tuple[NDArray[np.int64], NDArray[np.str_]] | None = None
    # What the estimate's orientation carries, from the status's `orientation` key:
    # 'image_angle' (Rz of the in-image angle: mono, or no status) or 'shaft_axis' (its x axis
    # is the 3D shaft direction: stereo).
    estimate_orientation: str = 'image_angle'


class Progress:
    """A one-line progress bar on stderr, shown only on a terminal and for long work."""

    def __init__(self, label: str, total: int, min_total: int = 20000,
                 stream: object = None) -> None:
        self.stream = stream or sys.stderr
        self.label = label
        self.total = max(1, total)
        self.enabled = total >= min_total and getattr(self.stream, 'isatty', lambda: False)()
        self.done = 0
        self._shown = -1

    def step(self, n: int = 1) -> None:
        """Count n items done."""
        self.done += n
        if self.enabled:
            pct = min(100, 100 * self.done // self.total)
            if pct != self._shown:
                self._shown = pct
                bar = '#' * (pct // 4)
                self.stream.write(f'\r{self.label} [{bar:<25}] {pct:3d}%')
                self.stream.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            self.stream.write('\n')
            self.stream.flush()


def _deserializer(msg_type: str) -> Callable[[bytes], object]:
    package, _, name = msg_type.split('/')
    cls = getattr(importlib.import_module(f'{package}.msg'), name)
    return lambda data: deserialize_message(data, cls)


def _cause_first(message: str, damage: list[str]) -> str:
    """Return the message after the damage that explains it (the real cause first)."""
    if not damage:
        return message
    more = f' (and {len(damage) - 1} more)' if len(damage) > 1 else ''
    return f'{damage[0]}{more}; then: {message}'


def _check_topic(topics: dict, name: str, msg_type: str, role: str, path: Path) -> None:
    info = topics.get(name)
    if info is None:
        raise ScoringError(f'{path}: no {role} topic {name} in the bag')
    if info.msg_type and info.msg_type != msg_type:
        raise ScoringError(f'{path}: topic {name} is {info.msg_type}, expected {msg_type}')


def _valid_k(k: NDArray[np.float64]) -> bool:
    return bool(np.all(np.isfinite(k)) and k[0, 0] > 0 and k[1, 1] > 0)


def read_scoring_inputs(path: str | Path, topics: Topics = Topics(),
                        show_progress: bool = True,
                        require_estimate: bool = True) -> ScoringInputs:
    """
    Read camera info, truth and estimate poses from a recording.

    :param require_estimate: False lets a recording without the estimate topic through
        (calibration from the truth alone); its estimate series is then empty.

    :raises ScoringError: naming the problem: missing path, not a bag, empty or unreadable
        file, missing topic, no valid camera info, no truth, no estimate.
    """
    path = Path(path)
    try:
        reader = BagReader(path)
    except BagError as exc:
        raise ScoringError(str(exc)) from None
    except OSError as exc:
        raise ScoringError(f'{path}: cannot read: {exc}') from None
    with reader:
        warnings = list(reader.warnings)
        available = reader.topics
        if reader.message_count == 0 and not reader.truncated:
            raise ScoringError(f'{path}: the bag holds no messages')
        if topics.camera_info not in available and topics.camera_info == CAMERA_INFO_TOPIC \
                and contract.LEFT_CAMERA_INFO_TOPIC in available:
            # A stereo recording: the left eye is the reference (truth and estimate in its
            # optical frame, Table III from its image).
            topics = replace(topics, camera_info=contract.LEFT_CAMERA_INFO_TOPIC,
                             image=contract.LEFT_IMAGE_TOPIC)
        try:
            _check_topic(available, topics.camera_info, CAMERA_INFO_TYPE, 'camera info', path)
            _check_topic(available, topics.truth, POSE_TYPE, 'truth pose', path)
            if require_estimate or topics.estimate in available:
                _check_topic(available, topics.estimate, POSE_TYPE, 'estimate pose', path)
        except ScoringError as exc:
            raise ScoringError(_cause_first(str(exc), reader.warnings)) from None
        image_info = available.get(topics.image)
        if image_info is None:
            # A compressed-only recording (image_transport's compressed, a real dVRK's video).
            image_info = available.get(topics.image + contract.COMPRESSED_SUFFIX)
        image_count = image_info.message_count if image_info is not None else 0
        if image_info is None:
            # Re-tracked bags keep the camera info (one per image) and leave the images out.
            image_count = available[topics.camera_info].message_count
            warnings.append(f'no image topic {topics.image}: frames.images counts the '
                            f'{topics.camera_info} messages (one per camera frame)')
        # the mask as recorded: raw mono8, else the PNG of a compressed camera's run
        mask_topic = topics.mask
        if mask_topic not in available and mask_topic + contract.COMPRESSED_SUFFIX in available:
            mask_topic += contract.COMPRESSED_SUFFIX
        read_mask = mask_counts if mask_topic == topics.mask else compressed_mask_counts
        wanted = [t for t in (topics.camera_info, topics.truth, topics.estimate, mask_topic,
                              topics.status) if t in available]
        total = sum(available[t].message_count for t in wanted)
        progress = Progress(f'score_bag: reading {path.name}', total if show_progress else 0)
        decode_info = _deserializer(CAMERA_INFO_TYPE)
        decode_pose = _deserializer(POSE_TYPE)
        k_matrix = None
        image_size = (0, 0)
        series: dict[str, list[tuple]] = {topics.truth: [], topics.estimate: []}
        frame_ids: dict[str, set[str]] = {topics.truth: set(), topics.estimate: set()}
        bad = {topics.camera_info: 0, topics.truth: 0, topics.estimate: 0, mask_topic: 0,
               topics.status: 0}
        masks: list[tuple[int, int, int]] = []
        statuses: list[tuple[int, str]] = []
        camera_t_ns: list[int] = []
        decode_status = _deserializer(STATUS_TYPE)
        try:
            for msg in reader.messages(topics=wanted):
                progress.step()
                try:
                    if msg.topic == topics.camera_info:
                        info = decode_info(msg.data)
                        # One camera info per published image: the frames that had one.
                        camera_t_ns.append(header_ns(info))
                        if k_matrix is None:
                            k = np.asarray(info.k, dtype=np.float64).reshape(3, 3)
                            if _valid_k(k):
                                k_matrix = k
                                image_size = (int(info.width), int(info.height))
                            else:
                                bad[msg.topic] += 1
                        continue
                    if msg.topic == mask_topic:
                        masks.append(read_mask(msg.data))
                        continue
                    if msg.topic == topics.status:
                        values = {kv.key: kv.value for kv in decode_status(msg.data).values}
                        statuses.append((int(values['stamp_ns']), values.get('status', ''),
                                         values.get('orientation', 'image_angle')))
                        continue
                    pose = decode_pose(msg.data)
                except Exception:  # a corrupt CDR payload: counted, never fatal
                    bad[msg.topic] += 1
                    continue
                frame_ids[msg.topic].add(pose.header.frame_id)
                p, o = pose.pose.position, pose.pose.orientation
                series[msg.topic].append((header_ns(pose), msg.log_time_ns,
                                          p.x, p.y, p.z, o.w, o.x, o.y, o.z))
        except BagError as exc:
            warnings.append(f'reading stopped early: {exc}')
        finally:
            progress.close()
        # Damage found while reading chunks is reported by the reader as it goes.
        warnings.extend(w for w in reader.warnings if w not in warnings)
        truncated = reader.truncated
        damage = list(reader.warnings) if truncated else []
    for topic, count in bad.items():
        if count:
            warnings.append(f'{count} unreadable or invalid messages on {topic} skipped')
    if truncated:
        warnings.append('the recording is truncated or damaged: scored from what could be read')
    truth_frames, estimate_frames = frame_ids[topics.truth], frame_ids[topics.estimate]
    if truth_frames and estimate_frames and truth_frames != estimate_frames:
        # Poses are compared as they are: another frame makes the score meaningless.
        warnings.append(f'estimate poses are in frame {", ".join(sorted(estimate_frames))} but '
                        f'truth poses in {", ".join(sorted(truth_frames))}: both are used as '
                        'if they were in the camera optical frame')
    if k_matrix is None:
        raise ScoringError(_cause_first(
            f'{path}: no valid camera info on {topics.camera_info} (missing, or K with zero, '
            'negative or non-finite focal lengths)', damage))
    out = {}
    for topic, role in ((topics.truth, 'truth'), (topics.estimate, 'estimate')):
        rows = series[topic]
        if not rows and role == 'estimate' and not require_estimate:
            out[role] = PoseSeries.empty()
            continue
        if not rows:
            raise ScoringError(_cause_first(f'{path}: no {role} poses on {topic}', damage))
        a = np.asarray(rows, dtype=np.float64)
        finite = np.all(np.isfinite(a[:, 2:]), axis=1)
        if not finite.any():
            raise ScoringError(f'{path}: every {role} pose on {topic} has non-finite values')
        if not finite.all():
            warnings.append(f'{int((~finite).sum())} {role} poses with non-finite values '
                            'skipped')
        out[role] = PoseSeries(
            t_ns=np.asarray([r[0] for r, ok in zip(rows, finite) if ok], dtype=np.int64),
            log_ns=np.asarray([r[1] for r, ok in zip(rows, finite) if ok], dtype=np.int64),
            xyz_m=a[finite, 2:5], quat_wxyz=a[finite, 5:9])
    try:
        size = sum(f.stat().st_size for f in (path.glob('*') if path.is_dir() else [path])
                   if f.is_file())
    except OSError:
        size = 0
    mask = None
    if mask_topic in available:
        a = np.asarray(masks, dtype=np.int64).reshape(-1, 3)
        mask = MaskSeries(t_ns=a[:, 0], visible_px=a[:, 1], occluded_px=a[:, 2])
    status = None
    if topics.status in available:
        status = (np.asarray([t for t, _, _ in statuses], dtype=np.int64),
                  np.asarray([n for _, n, _ in statuses], dtype=np.str_))
    orientations = {o for _, _, o in statuses}
    orientation = 'shaft_axis' if orientations == {'shaft_axis'} else 'image_angle'
    if len(orientations) > 1:
        warnings.append(f'the tracker status mixes orientations {sorted(orientations)}: the '
                        'estimates are scored as Rz(in-image angle), without a 3D axis')
    return ScoringInputs(k_matrix=k_matrix, image_size=image_size, truth=out['truth'],
                         estimate=out['estimate'], image_count=int(image_count),
                         warnings=warnings, truncated=truncated, bag_bytes=size, mask=mask,
                         status=status, camera_t_ns=np.asarray(camera_t_ns, dtype=np.int64),
                         estimate_orientation=orientation)
