"""
tracker_node's stereo mode (``camera_mode: stereo``): both eyes in, paired, triangulated.

`StereoTracking` belongs to a TrackerNode: it subscribes to the left and right images and
camera infos (the contract's ``/ECM/left/*`` and ``/ECM/right/*`` by default), pairs the
images by stamp (`core.stereo.StereoPairer`: bounded, counted) under a lock in the callbacks,
and puts each pair into the node's frame queue. The node's worker hands a pair to `process`,
which runs `core.stereo_estimator.StereoEstimator` and publishes on the node's publishers:
the pose in the left optical frame (x axis of the orientation: the shaft toward the tip), the
left eye's filtered pose with covariance (as in mono), the status (with ``orientation:
shaft_axis``, the 3D axis and the left image's in-image angle) and the overlay of the left
image. The camera infos' P matrices give the pair's geometry (`core.stereo.StereoCameras`).
"""
from __future__ import annotations

from dataclasses import dataclass
import threading
import time
from typing import Any

from common_pkg.stamps import header_ns
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from tracker_pkg.core.estimator import Estimator
from tracker_pkg.core.stereo import EYES, StereoCameras, StereoError, StereoPairer
from tracker_pkg.core.stereo_estimator import right_tracker, StereoEstimate, StereoEstimator
from tracker_pkg.core.tracker import Tracker
from tracker_pkg.errors import ImageFormatError, TrackerConfigError
from tracker_pkg.estimate_messages import ORIENTATION_SHAFT_AXIS
from tracker_pkg.image_conversion import image_msg_to_rgb
from tracker_pkg.stereo_config import StereoSettings


@dataclass(frozen=True)
class StereoPair:
    """One pair of images with their common stamp (a frame-queue item)."""

    t_ns: int
    left: Image
    right: Image


class StereoTracking:
    """The stereo half of a TrackerNode: subscriptions, pairing, triangulation, publishing."""

    def __init__(self, node: Any, settings: StereoSettings, image_qos: Any) -> None:
        """Create the subscriptions on node; pairs go to node's frame queue."""
        self.node = node
        self.settings = settings
        c = node.config
        if len(c.instruments) != 1:
            raise TrackerConfigError(
                f'parameter camera_mode = stereo tracks one instrument; instruments = '
                f'{[i.name for i in c.instruments]!r} lists {len(c.instruments)}')
        # The one instrument's publishers (the node's, by name).
        self.instrument = c.instruments[0].name
        self.estimator = StereoEstimator(
            Estimator(Tracker(c.instruments[0].tracker), c.estimator),
            right_tracker(c.instruments[0].tracker),
            config=settings.triangulation, max_row_error_px=settings.max_row_error_px)
        self._pairer: StereoPairer[tuple[Image, float]] = StereoPairer(
            settings.max_pending, int(round(settings.max_age_ms * 1e6)))
        self._lock = threading.Lock()
        self._p: dict[str, list[float] | None] = dict.fromkeys(EYES)
        self._cameras: StereoCameras | None = None
        self._cameras_in_use: StereoCameras | None = None
        self.bad_camera_info = 0
        self.no_camera_info = 0
        self.bad_images = 0
        for eye, topic in (('left', settings.left_image_topic),
                           ('right', settings.right_image_topic)):
            node.create_subscription(Image, topic, self._image_callback(eye), image_qos)
        for eye, topic in (('left', settings.left_camera_info_topic),
                           ('right', settings.right_camera_info_topic)):
            node.create_subscription(CameraInfo, topic, self._info_callback(eye),
                                     qos_profile_sensor_data)

    # --- callbacks ------------------------------------------------------------------------

    def _image_callback(self, eye: str) -> Any:
        def on_image(msg: Image) -> None:
            received = time.perf_counter()
            with self._lock:
                pairs = self._pairer.add(eye, header_ns(msg), (msg, received))
            for t_ns, (left, t_left), (right, t_right) in pairs:
                self.node._queue.put((StereoPair(t_ns, left, right), min(t_left, t_right)))
        return on_image

    def _info_callback(self, eye: str) -> Any:
        def on_info(msg: CameraInfo) -> None:
            with self._lock:
                self._p[eye] = [float(v) for v in msg.p]
                if self._p['left'] is None or self._p['right'] is None:
                    return
                try:
                    cams = StereoCameras.from_projections(self._p['left'], self._p['right'])
                except StereoError as exc:
                    self.bad_camera_info += 1
                    self.node.get_logger().error(f'stereo camera infos ignored: {exc}',
                                                 throttle_duration_sec=2.0)
                    return
                if self._cameras is None or not (
                        (cams.p_left == self._cameras.p_left).all()
                        and (cams.p_right == self._cameras.p_right).all()):
                    self._cameras = cams
        return on_info

    # --- the worker -----------------------------------------------------------------------

    def process(self, pair: StereoPair) -> tuple[StereoEstimate, Any] | None:
        """Track one pair; return its estimate and the left RGB image (None: not tracked)."""
        try:
            rgb_left = image_msg_to_rgb(pair.left)
            rgb_right = image_msg_to_rgb(pair.right)
        except ImageFormatError as exc:
            self.bad_images += 1
            self.node.get_logger().error(f'bad stereo image: {exc}', throttle_duration_sec=2.0)
            return None
        with self._lock:
            cams = self._cameras
        if cams is None:
            self.no_camera_info += 1
            self.node.get_logger().error(
                f'no valid camera infos on {self.settings.left_camera_info_topic} and '
                f'{self.settings.right_camera_info_topic} yet: pair not tracked',
                throttle_duration_sec=2.0)
            return None
        if cams is not self._cameras_in_use:
            self.estimator.set_cameras(cams)
            self._cameras_in_use = cams
        return self.estimator.step(pair.t_ns, rgb_left, rgb_right), rgb_left

    def status_args(self, s: StereoEstimate) -> dict[str, Any]:
        """Return the status_values keyword arguments of a pair's estimate."""
        return {'stereo': s.band, 'orientation': ORIENTATION_SHAFT_AXIS}

    def diagnostics_values(self) -> dict[str, float]:
        """Return the pairing and triangulation counters for /diagnostics."""
        with self._lock:
            c = self._pairer.counts
        return {'pairs': float(c.paired), 'unpaired_left': float(c.unpaired_left),
                'unpaired_right': float(c.unpaired_right), 'dropped_old': float(c.dropped_old),
                'pending_left': float(c.pending_left), 'pending_right': float(c.pending_right),
                'triangulated': float(self.estimator.triangulated),
                'stereo_rejected': float(self.estimator.rejected),
                'bad_stereo_images': float(self.bad_images),
                'no_stereo_camera_info': float(self.no_camera_info),
                'bad_stereo_camera_info': float(self.bad_camera_info)}
