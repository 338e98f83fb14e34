"""
tracker_node: the instrument tracker on the ROS graph.

Subscribes to the camera image (sensor-data QoS) and camera info; publishes the estimate
(/PSM1/tracker/marker_pose, reliable, deep queue: tracked or predicted frames, nothing when
lost), the filtered estimate with covariance (/PSM1/tracker/marker_pose_cov), the per-frame
status (/PSM1/tracker/status), the overlay (rate-limited, optional) and /diagnostics.
Images go through a small bounded queue (frame_queue_size) to a worker thread:
never a queue without bound; when it is full the oldest frame is dropped and counted.
"""
from __future__ import annotations

from collections import deque
import sys
import threading
import time
from typing import Any

from common_pkg.contract import COMPRESSED_SUFFIX, DIAGNOSTICS_TOPIC
from common_pkg.node_kit import (declare_parameters, refuse_parameter_changes, run_node,
                                 warn_unknown_parameters)
from common_pkg.stamps import header_ns
import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
from rclpy.exceptions import InvalidTopicNameException, NameValidationException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from tracker_pkg.compressed_image import decode_compressed
from tracker_pkg.core.estimator import Estimate, Estimator
from tracker_pkg.core.image_geometry import angle_deg_to_quat_wxyz
from tracker_pkg.core.instruments import InstrumentEstimate, InstrumentSet, lost_in_most_frames
from tracker_pkg.core.overlay import draw_instruments_overlay, draw_overlay
from tracker_pkg.core.tracker import Tracker
from tracker_pkg.errors import CameraInfoError, ImageFormatError, TrackerConfigError
from tracker_pkg.estimate_messages import LEVELS, STATUS_NAME, status_values
from tracker_pkg.frame_queue import FrameQueue
from tracker_pkg.image_conversion import camera_info_matrix, fill_image_msg, image_msg_to_rgb
from tracker_pkg.node_config import node_config_from_values, NodeConfig, PARAMETERS
from tracker_pkg.stereo_tracking import StereoPair, StereoTracking

NODE_NAME = 'tracker_node'
_STATS_WINDOW = 300
_CAMERA_INFO_WAIT_S = 0.2


class TrackerNode(Node):
    """The tracker node: parameters, subscriptions, worker thread, publishers."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare and check the parameters, start the worker, create the interfaces."""
        super().__init__(NODE_NAME, **kwargs)
        self.config: NodeConfig = node_config_from_values(
            declare_parameters(self, PARAMETERS))
        warn_unknown_parameters(self)
        refuse_parameter_changes(self, [p.name for p in PARAMETERS])
        if self.config.opencv_threads > 0:
            cv2.setNumThreads(self.config.opencv_threads)
        # One tracker and estimator per instrument (one: exactly the single-instrument path).
        self._trackers = [Tracker(i.tracker) for i in self.config.instruments]
        self._instruments = InstrumentSet(
            [(i.name, Estimator(t, self.config.estimator))
             for i, t in zip(self.config.instruments, self._trackers)])
        self._k: np.ndarray | None = None
        self._k_lock = threading.Lock()
        self._distortion: tuple[str, tuple[float, ...]] = ('', ())
        self._distortion_in_use: tuple[str, tuple[float, ...]] = ('', ())
        self._k_event = threading.Event()
        self._queue: FrameQueue[tuple[Image, float]] = FrameQueue(self.config.frame_queue_size)
        self.processed = 0
        # Frames without a pose, summed over the instruments, and per instrument (several
        # instruments: the warning judges each against the frames processed).
        self.lost = 0
        self.lost_by: dict[str, int] = dict.fromkeys(self._instruments.names, 0)
        self.predicted = 0
        self.bad_images = 0
        self.no_camera_info = 0
        self.bad_camera_info = 0
        self._proc_ms: deque[float] = deque(maxlen=_STATS_WINDOW)
        self._latency_ms: deque[float] = deque(maxlen=_STATS_WINDOW)
        self._in_node_ms: deque[float] = deque(maxlen=_STATS_WINDOW)
        self._stats_lock = threading.Lock()
        self._last_overlay = -1e18
        self._stereo: StereoTracking | None = None
        c = self.config
        try:
            self._make_interfaces()
        except (InvalidTopicNameException, NameValidationException) as exc:
            # node_config checks the names; rclpy's own rules (e.g. substitutions) come last.
            raise TrackerConfigError(f'invalid topic name: {exc}') from None
        self._worker = threading.Thread(target=self._work, name='tracker_worker', daemon=True)
        self._worker.start()
        self.get_logger().info(
            f'tracking {c.image_topic} with method={c.tracker.method}, '
            f'projection={c.tracker.projection}; estimates on '
            f'{", ".join(i.pose_topic for i in c.instruments)}')

    def _make_interfaces(self) -> None:
        c = self.config
        pose_qos = QoSProfile(depth=c.pose_queue_depth, reliability=ReliabilityPolicy.RELIABLE,
                              history=HistoryPolicy.KEEP_LAST)
        self._pubs = {i.name: (
            self.create_publisher(PoseStamped, i.pose_topic, pose_qos),
            self.create_publisher(PoseWithCovarianceStamped, i.pose_cov_topic, pose_qos),
            self.create_publisher(DiagnosticStatus, i.status_topic, pose_qos))
            for i in c.instruments}
        self._overlay_pub = (self.create_publisher(Image, c.overlay_topic,
                                                   qos_profile_sensor_data)
                             if c.publish_overlay else None)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        image_qos = qos_profile_sensor_data if not c.image_reliable else QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=qos_profile_sensor_data.depth,
            reliability=ReliabilityPolicy.RELIABLE)
        if c.camera_mode == 'stereo':
            # Both eyes, paired by stamp, instead of the mono camera (stereo_tracking.py).
            self._stereo = StereoTracking(self, c.stereo, image_qos)
            self.create_timer(c.diagnostics_period_s, self._publish_diagnostics)
            return
        self.create_subscription(Image, c.image_topic, self._on_image, image_qos)
        if c.image_transport == 'compressed':
            # image_transport's compressed topic beside the raw one: frames of either count
            self.create_subscription(CompressedImage, c.image_topic + COMPRESSED_SUFFIX,
                                     self._on_image, image_qos)
        self.create_subscription(CameraInfo, c.camera_info_topic, self._on_camera_info,
                                 qos_profile_sensor_data)
        self.create_timer(c.diagnostics_period_s, self._publish_diagnostics)

    @property
    def dropped(self) -> int:
        """Return how many frames were replaced before they were tracked."""
        return self._queue.dropped

    # --- callbacks ------------------------------------------------------------------------

    def _on_image(self, msg: Image) -> None:
        self._queue.put((msg, time.perf_counter()))

    def _on_camera_info(self, msg: CameraInfo) -> None:
        try:
            k = camera_info_matrix(msg)
        except CameraInfoError as exc:
            self.bad_camera_info += 1
            self.get_logger().error(f'bad camera info ignored: {exc}', throttle_duration_sec=2.0)
            return
        with self._k_lock:
            self._k = k
            self._distortion = (msg.distortion_model, tuple(float(c) for c in msg.d))
        self._k_event.set()

    # --- the worker -----------------------------------------------------------------------

    def _work(self) -> None:
        while not self._queue.closed:
            item = self._queue.take(timeout_s=0.2)
            if item is None:
                continue
            try:
                self._process(*item)
            except Exception as exc:  # noqa: BLE001 - the worker must survive any frame
                self.bad_images += 1
                self.get_logger().error(f'frame not tracked: {type(exc).__name__}: {exc}',
                                        throttle_duration_sec=2.0)

    def _process(self, msg: Image, received: float) -> None:
        if isinstance(msg, StereoPair):
            self._process_stereo(msg, received)
            return
        t0 = time.perf_counter()
        try:
            rgb = (decode_compressed(msg.format, msg.data)
                   if isinstance(msg, CompressedImage) else image_msg_to_rgb(msg))
        except ImageFormatError as exc:
            self.bad_images += 1
            self.get_logger().error(f'bad image on {self.config.image_topic}: {exc}',
                                    throttle_duration_sec=2.0)
            return
        with self._k_lock:
            k = self._k
        if k is None and self.config.tracker.projection == 'pinhole':
            # The first camera info may trail the first image by a moment: wait a little.
            self._k_event.wait(_CAMERA_INFO_WAIT_S)
            with self._k_lock:
                k = self._k
        if k is None and self.config.tracker.projection == 'pinhole':
            self.no_camera_info += 1
            self.get_logger().error(
                f'no valid camera info on {self.config.camera_info_topic} yet: frame not '
                'tracked', throttle_duration_sec=2.0)
            return
        with self._k_lock:
            distortion = self._distortion
        for tracker in self._trackers:
            if k is not None and (tracker.camera_matrix is None
                                  or not np.array_equal(k, tracker.camera_matrix)):
                tracker.set_camera_matrix(k)
            if distortion != self._distortion_in_use:
                tracker.set_distortion(*distortion)
        self._distortion_in_use = distortion
        answers = self._instruments.step(header_ns(msg), rgb)
        self.processed += 1
        for answer in answers:
            estimate = answer.estimate
            if estimate.pose_uv_angle is not None:
                self._publish_pose(msg, answer.name, estimate)
                self.predicted += estimate.status == 'predicted'
            else:
                self.lost += 1
                self.lost_by[answer.name] += 1
            self._publish_status(answer.name, estimate)
        now_ns = self.get_clock().now().nanoseconds
        t1 = time.perf_counter()
        with self._stats_lock:
            self._proc_ms.append((t1 - t0) * 1e3)
            self._in_node_ms.append((t1 - received) * 1e3)
            self._latency_ms.append((now_ns - header_ns(msg)) / 1e6)
        self._maybe_publish_overlay(msg, rgb, answers)

    def _process_stereo(self, pair: StereoPair, received: float) -> None:
        t0 = time.perf_counter()
        out = self._stereo.process(pair)
        if out is None:
            return
        s, rgb_left = out
        e = s.left
        name = self._stereo.instrument
        self.processed += 1
        if s.pose_xyz_m is not None:
            pose = PoseStamped()
            pose.header.stamp = pair.left.header.stamp
            pose.header.frame_id = self._stereo.settings.frame_id or pair.left.header.frame_id
            p = pose.pose.position
            p.x, p.y, p.z = s.pose_xyz_m
            o = pose.pose.orientation
            o.w, o.x, o.y, o.z = s.pose_quat_wxyz
            self._pubs[name][0].publish(pose)
            self._publish_pose_cov(name, pose.header, e)
            self.predicted += e.status == 'predicted'
        else:
            self.lost += 1
        self._publish_status(name, e, **self._stereo.status_args(s))
        now_ns = self.get_clock().now().nanoseconds
        t1 = time.perf_counter()
        with self._stats_lock:
            self._proc_ms.append((t1 - t0) * 1e3)
            self._in_node_ms.append((t1 - received) * 1e3)
            self._latency_ms.append((now_ns - pair.t_ns) / 1e6)
        self._maybe_publish_overlay(pair.left, rgb_left, [InstrumentEstimate(name, e)])

    def _publish_pose(self, msg: Image, name: str, e: Estimate) -> None:
        pose = PoseStamped()
        pose.header.stamp = msg.header.stamp
        pose.header.frame_id = self.config.frame_id or msg.header.frame_id
        _fill_pose(pose.pose, e.pose_xyz_m, e.pose_uv_angle[2])
        self._pubs[name][0].publish(pose)
        self._publish_pose_cov(name, pose.header, e)

    def _publish_pose_cov(self, name: str, header: Any, e: Estimate) -> None:
        """Publish the filtered pose with its covariance, when the filter gives one."""
        if e.covariance_6x6 is None or e.filtered_xyz_m is None:
            return
        cov = PoseWithCovarianceStamped()
        cov.header = header
        _fill_pose(cov.pose.pose, e.filtered_xyz_m, e.filtered.angle_deg)
        cov.pose.covariance = np.asarray(e.covariance_6x6, dtype=np.float64)
        self._pubs[name][1].publish(cov)

    def _publish_status(self, name: str, e: Estimate, **stereo: Any) -> None:
        status = DiagnosticStatus()
        status.level = bytes([LEVELS[e.status]])
        status.name = STATUS_NAME
        status.message = e.status
        status.hardware_id = name
        status.values = [KeyValue(key=k, value=v) for k, v in status_values(e, **stereo)]
        self._pubs[name][2].publish(status)

    def _maybe_publish_overlay(self, msg: Image, rgb: np.ndarray,
                               answers: list[InstrumentEstimate]) -> None:
        if self._overlay_pub is None:
            return
        rate = self.config.overlay_max_rate_hz
        now = time.monotonic()
        if rate > 0.0 and now - self._last_overlay < 1.0 / rate:
            return
        self._last_overlay = now
        out = Image()
        out.header = msg.header
        if len(answers) == 1:
            drawn = draw_overlay(rgb, answers[0].estimate.raw)
        else:
            drawn = draw_instruments_overlay(rgb, [(a.name, a.estimate) for a in answers])
        fill_image_msg(out, drawn, 'rgb8')
        self._overlay_pub.publish(out)

    # --- diagnostics ----------------------------------------------------------------------

    def diagnostics_values(self) -> dict[str, float]:
        """Return the counters and timing statistics published on /diagnostics."""
        with self._stats_lock:
            proc = np.array(self._proc_ms) if self._proc_ms else np.zeros(1)
            lat = np.array(self._latency_ms) if self._latency_ms else np.zeros(1)
            in_node = np.array(self._in_node_ms) if self._in_node_ms else np.zeros(1)
        return {
            'received': float(self._queue.put_count), 'processed': float(self.processed),
            'dropped': float(self.dropped), 'lost': float(self.lost),
            'predicted': float(self.predicted),
            'bad_images': float(self.bad_images), 'no_camera_info': float(self.no_camera_info),
            'bad_camera_info': float(self.bad_camera_info),
            'processing_ms_median': float(np.median(proc)),
            'processing_ms_p95': float(np.percentile(proc, 95)),
            'latency_ms_median': float(np.median(lat)),
            'latency_ms_p95': float(np.percentile(lat, 95)),
            'in_node_ms_median': float(np.median(in_node)),
            'in_node_ms_p95': float(np.percentile(in_node, 95)),
            **(self._stereo.diagnostics_values() if self._stereo is not None else {}),
            **({f'lost_{name}': float(n) for name, n in self.lost_by.items()}
               if len(self.lost_by) > 1 else {}),
        }

    def _publish_diagnostics(self) -> None:
        values = self.diagnostics_values()
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: tracking'
        status.hardware_id = ','.join(self._instruments.names)
        if values['processed'] == 0:
            status.level, status.message = DiagnosticStatus.WARN, 'no frame tracked yet'
        elif len(self.lost_by) > 1 and lost_in_most_frames(self.lost_by, self.processed):
            names = lost_in_most_frames(self.lost_by, self.processed)
            status.level = DiagnosticStatus.WARN
            status.message = f'{", ".join(names)} lost in most frames'
        elif len(self.lost_by) <= 1 and values['lost'] > 0.5 * values['processed']:
            status.level, status.message = DiagnosticStatus.WARN, 'target lost in most frames'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'tracking'
        status.values = [KeyValue(key=k, value=f'{v:.6g}') for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        self._diag_pub.publish(arr)

    def destroy_node(self) -> None:
        """Stop the worker, then destroy the node."""
        self._queue.close()
        if self._worker.is_alive():
            self._worker.join(timeout=2.0)
        super().destroy_node()


def _fill_pose(pose: Any, xyz_m: tuple[float, float, float] | None, angle_deg: float) -> None:
    x, y, z = xyz_m if xyz_m is not None else (0.0, 0.0, 0.0)
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    o = pose.orientation
    o.w, o.x, o.y, o.z = angle_deg_to_quat_wxyz(angle_deg)


def main(args: list[str] | None = None) -> int:
    """Run tracker_node until shutdown; exit code 1 on an invalid parameter."""
    return run_node(TrackerNode, args, name=NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
