"""
sim_node: steps the MuJoCo scene, renders the ECM camera, publishes what a dVRK publishes.

Every frame (sim time advances exactly one frame period per frame) it publishes, in order,
/clock, /PSM1/measured_js, /PSM1/jaw/measured_js, /ECM/measured_js,
/ECM/camera/camera_info and /ECM/camera/image_raw (then, with ``publish_marker_mask``,
/PSM1/truth/marker_mask), all with the frame's stamp (with
``publish_dvrk_topics``, /PSM1/measured_cp and /PSM1/setpoint_js after the ECM's joints).
A stereo scenario (``camera.stereo``) publishes /ECM/left/camera_info, /ECM/left/image_raw,
/ECM/right/camera_info and /ECM/right/image_raw instead of the mono camera's two topics, one
stamp for the pair; the mask is the left eye's.
Pacing runs on the steady clock, so the node never waits on its own /clock.
"""
from __future__ import annotations

import os
from pathlib import Path
import re
import sys
import time
from typing import NamedTuple

from builtin_interfaces.msg import Time
from common_pkg.contract import (CAMERA_INFO_TOPIC, CLOCK_TOPIC, COMPRESSED_SUFFIX,
                                 DIAGNOSTICS_TOPIC, ECM_JS_TOPIC, IMAGE_TOPIC, OPTICAL_FRAME, PSM,
                                 PSM_JAW_JS_TOPIC, PSM_JS_TOPIC, PSM_MEASURED_CP_TOPIC,
                                 PSM_SETPOINT_JS_TOPIC, stereo_camera_info_topic, STEREO_EYES,
                                 stereo_image_topic, stereo_optical_frame)
from common_pkg.node_kit import (declare_parameters, refuse_parameter_changes, run_node,
                                 warn_unknown_parameters)
from common_pkg.stamps import ns_to_stamp
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
import numpy as np
from numpy.typing import NDArray
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
from sim_pkg import dh, dvrk_topics
from sim_pkg.arm_topics import OtherArmTopics
from sim_pkg.camera_info import camera_info, stereo_camera_infos
from sim_pkg.compressed_image import encode_jpeg, JPEG_FORMAT
from sim_pkg.errors import SimError
from sim_pkg.mask_transport import mask_message, mask_topic_and_type
from sim_pkg.run_stats import Pacer, RunStats
from sim_pkg.sim_config import config_from_values, load_config_scenario, PARAMETERS
from sim_pkg.simulator import ECM_PREFIX, PSM_PREFIX, SimFrame, Simulator

NODE_NAME = 'sim_node'
PSM_DVRK_NAMES = [j.name for j in dh.PSM_JOINTS]
ECM_DVRK_NAMES = [j.name for j in dh.ECM_JOINTS]
# Reliable and deep enough that a recorder on a busy 2-core machine loses nothing; KEEP_LAST
# so a stalled reader never blocks the publisher or grows its memory.
RELIABLE_DEEP = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)


class CameraOutput(NamedTuple):
    """One published camera: the mono camera, or one eye of a stereo pair."""

    frame_id: str
    pub_info: Publisher
    pub_image: Publisher
    info: CameraInfo  # the template, stamped per frame


class SimNode(Node):
    """The simulator as a ROS 2 node."""

    def __init__(self, context: Context | None = None,
                 parameter_overrides: list[Parameter] | None = None) -> None:
        """Declare and validate the parameters, load the scenario, set up publishers."""
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        self.first_frame_wall: float | None = None
        self.config = config_from_values(declare_parameters(self, PARAMETERS))
        warn_unknown_parameters(self)
        refuse_parameter_changes(self, [p.name for p in PARAMETERS])
        self.scenario = load_config_scenario(self.config)
        check_image_transport(self.scenario.camera.width, self.scenario.camera.height)
        self.sim = Simulator(self.scenario, marker_mask=self.config.publish_marker_mask)
        self.n_frames = self.sim.frames_for_duration(self.scenario.duration_s)
        self.finished = Future()
        self.exit_code = 0
        self.stats = RunStats()
        self._done_at: float | None = None

        self.pub_clock = self.create_publisher(ClockMsg, CLOCK_TOPIC, RELIABLE_DEEP)
        self.pub_psm = self.create_publisher(JointState, PSM_JS_TOPIC, RELIABLE_DEEP)
        self.pub_jaw = self.create_publisher(JointState, PSM_JAW_JS_TOPIC, RELIABLE_DEEP)
        self.pub_ecm = self.create_publisher(JointState, ECM_JS_TOPIC, RELIABLE_DEEP)
        # the mono camera or the stereo pair's eyes (the reference camera first)
        self.cameras = self._camera_outputs()
        self.pub_info, self.pub_image = self.cameras[0].pub_info, self.cameras[0].pub_image
        # the visibility truth: reliable and deep like the other truths the scorer needs; it
        # follows a compressed camera (PNG, 2 KB instead of 300 KB: sim_pkg.mask_transport)
        self._mask_png = self.config.image_transport == 'compressed'
        self.pub_mask = self.create_publisher(*mask_topic_and_type(self._mask_png),
                                              RELIABLE_DEEP) \
            if self.config.publish_marker_mask else None
        # PSM2's joint states and mask when the scenario has it (sim_pkg.arm_topics)
        self.other_arms = OtherArmTopics(self, self.scenario.arms, PSM, RELIABLE_DEEP,
                                         self.config.publish_marker_mask, self._mask_png)
        self.pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._dvrk_pubs = self._dvrk_publishers() if self.config.publish_dvrk_topics else None

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        steady = self._steady
        rtf = self.config.real_time_factor
        self._frame_period_s = 0.0 if rtf == 0.0 else 1.0 / (self.sim.rate_hz * rtf)
        self.frame_timer = None
        self._wait_since: float | None = None
        # a one-shot start: readers get start_delay_s to discover the publishers
        self.start_timer = self.create_timer(max(self.config.start_delay_s, 1e-3),
                                             self._on_start, clock=steady)
        self.diag_timer = self.create_timer(self.config.diagnostics_period_s,
                                            self._on_diagnostics, clock=steady)
        cam = self.scenario.camera
        stereo = '' if cam.stereo is None else f' stereo ({cam.stereo.baseline_m * 1e3:g} mm)'
        self.get_logger().info(
            f'scenario {self.scenario.name} ({self.scenario.source}): {cam.width}x{cam.height}'
            f'{stereo} '
            f'at {self.sim.rate_hz:g} Hz, {self.scenario.duration_s:g} s sim time '
            f'({self.n_frames} frames), seed {self.scenario.seed}, band rgb '
            f'{list(self.scenario.band_rgb)}, real-time factor cap '
            f'{rtf:g}{" (none)" if rtf == 0.0 else ""}')

    # --- messages ----------------------------------------------------------------------
    def _camera_outputs(self) -> list[CameraOutput]:
        """Create the camera publishers: mono /ECM/camera/*, or /ECM/left/* and /ECM/right/*."""
        sim, cam = self.sim, self.scenario.camera
        distortion = cam.effects.distortion
        if cam.stereo is None:
            cameras = [(OPTICAL_FRAME, CAMERA_INFO_TOPIC, IMAGE_TOPIC,
                        camera_info(sim.K, sim.width, sim.height, distortion))]
        else:
            infos = stereo_camera_infos(sim.K, sim.width, sim.height, distortion,
                                        cam.stereo.baseline_m)
            cameras = [(stereo_optical_frame(eye), stereo_camera_info_topic(eye),
                        stereo_image_topic(eye), infos[eye]) for eye in STEREO_EYES]
        image_qos = image_qos_profile(self.config.image_reliable)
        out = []
        for frame_id, info_topic, image_topic, info in cameras:
            pub_info = self.create_publisher(CameraInfo, info_topic, RELIABLE_DEEP)
            # compressed: only the JPEG topic, so that no raw image crosses a constrained link
            pub_image = (
                self.create_publisher(CompressedImage, image_topic + COMPRESSED_SUFFIX,
                                      image_qos)
                if self.config.image_transport == 'compressed'
                else self.create_publisher(Image, image_topic, image_qos))
            out.append(CameraOutput(frame_id, pub_info, pub_image, info))
        return out

    def _publish_image(self, camera: CameraOutput, stamp: Time,
                       rgb: NDArray[np.uint8]) -> Image:
        """Publish a camera's info and image with the frame's stamp; return the image's message."""
        info = camera.info
        info.header.stamp = stamp
        camera.pub_info.publish(info)
        img = Image()
        img.header.stamp = stamp
        img.header.frame_id = camera.frame_id
        img.height, img.width = rgb.shape[0], rgb.shape[1]
        img.encoding = 'rgb8'
        img.is_bigendian = 0
        img.step = 3 * img.width
        if self.config.image_transport == 'compressed':
            camera.pub_image.publish(CompressedImage(
                header=img.header, format=JPEG_FORMAT,
                data=encode_jpeg(rgb, self.config.jpeg_quality)))
        else:
            img.data = rgb.tobytes()
            camera.pub_image.publish(img)
        return img

    @staticmethod
    def _joint_state(stamp: Time, frame: SimFrame, prefix: str, names: list[str]) -> JointState:
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(names)
        msg.position = [frame.joint_positions[prefix + n] for n in names]
        msg.velocity = [frame.joint_velocities[prefix + n] for n in names]
        return msg

    def _dvrk_publishers(self) -> tuple:
        return (self.create_publisher(PoseStamped, PSM_MEASURED_CP_TOPIC, RELIABLE_DEEP),
                self.create_publisher(JointState, PSM_SETPOINT_JS_TOPIC, RELIABLE_DEEP))

    def _publish_dvrk(self, stamp: Time, frame: SimFrame) -> None:
        # the dVRK's own topics (a real PSM's set): tool tip in PSM1_rcm, commanded joints
        cp_pub, setpoint_pub = self._dvrk_pubs
        cp_pub.publish(dvrk_topics.measured_cp(self.sim, stamp))
        setpoint_pub.publish(dvrk_topics.setpoint_js(frame, stamp))

    def _publish(self, frame: SimFrame) -> None:
        stamp = ns_to_stamp(frame.t_ns)
        self.pub_clock.publish(ClockMsg(clock=stamp))
        self.pub_psm.publish(self._joint_state(stamp, frame, PSM_PREFIX, PSM_DVRK_NAMES))
        self.pub_jaw.publish(self._joint_state(stamp, frame, PSM_PREFIX, ['jaw']))
        self.pub_ecm.publish(self._joint_state(stamp, frame, ECM_PREFIX, ECM_DVRK_NAMES))
        self.other_arms.publish_joints(stamp, frame, self._joint_state, PSM_DVRK_NAMES)
        if self._dvrk_pubs is not None:
            self._publish_dvrk(stamp, frame)
        if frame.dropped:  # the camera lost this frame: neither image nor its camera info
            self.get_logger().debug(f'frame {frame.index} dropped by the camera')
            return
        # a stereo pair: both eyes with the one stamp of the frame, the left eye first
        images = (frame.rgb,) if frame.rgb_right is None else (frame.rgb, frame.rgb_right)
        sent = [self._publish_image(camera, stamp, rgb)
                for camera, rgb in zip(self.cameras, images)]
        if self.pub_mask is not None and frame.marker_mask is not None:
            # the (left) image's stamp and optical frame
            self.pub_mask.publish(mask_message(frame.marker_mask, sent[0].header,
                                               self._mask_png))
        self.other_arms.publish_masks(frame, sent[0].header)

    # --- timers ------------------------------------------------------------------------
    def _on_start(self) -> None:
        wants = []
        if self.config.min_readers > 0:
            wants += [(p, self.config.min_readers) for p in (
                self.pub_clock, self.pub_psm, self.pub_jaw, self.pub_ecm,
                *(c.pub_info for c in self.cameras), *self.other_arms.reliable())]
        if self.config.min_stream_readers > 0:
            wants += [(p, self.config.min_stream_readers) for p in (
                *(q for c in self.cameras for q in (c.pub_image, c.pub_info)),
                self.pub_psm, self.pub_ecm, *self.other_arms.streams())]
        if wants:
            if self._wait_since is None:
                self._wait_since = time.monotonic()
                self.start_timer.cancel()
                self.start_timer = self.create_timer(0.05, self._on_start, clock=self._steady)
            counts = [(p, p.get_subscription_count(), want) for p, want in wants]
            waited = time.monotonic() - self._wait_since
            if any(have < want for _, have, want in counts):
                if waited < self.config.reader_timeout_s:
                    return
                self.get_logger().warning(
                    f'starting without every reader after {waited:.1f} s (readers: ' +
                    ', '.join(f'{p.topic_name} {have}/{want}' for p, have, want in counts) + ')')
        self.start_timer.cancel()
        self.stats = RunStats()
        self.pacer = Pacer(self._frame_period_s)
        # poll a few times per period: rcl timers skip the periods a slow frame overran,
        # which would lose sim time; the pacer catches up instead
        poll_s = min(self._frame_period_s / 4.0, 0.005)
        self.frame_timer = self.create_timer(poll_s, self._on_frame, clock=self._steady)

    def _finish(self) -> None:
        """Stop stepping; exit once reliable readers acknowledged everything (or time is up)."""
        self._done_at = time.monotonic()
        if self.frame_timer is not None:
            self.frame_timer.cancel()
        self.finish_timer = self.create_timer(0.05, self._on_finish, clock=self._steady)

    def _on_finish(self) -> None:
        waited = time.monotonic() - self._done_at
        if waited < self.config.linger_s:
            return
        reliable = (self.pub_clock, self.pub_psm, self.pub_jaw, self.pub_ecm,
                    *(c.pub_info for c in self.cameras), *self.other_arms.reliable()) \
            + ((self.pub_mask,) if self.pub_mask is not None else ())
        pending = [p.topic_name for p in reliable
                   if not p.wait_for_all_acked(Duration(seconds=0))]
        if pending and waited < max(self.config.ack_timeout_s, self.config.linger_s):
            return
        if pending:
            self.get_logger().warning(f'exiting after {waited:.1f} s with messages not yet '
                                      f'acknowledged on {", ".join(pending)}')
        self.finish_timer.cancel()
        self._on_diagnostics()
        if not self.finished.done():
            self.finished.set_result(self.exit_code)

    def _on_frame(self) -> None:
        if self._done_at is not None or not self.pacer.due():
            return
        self.pacer.mark()
        try:
            frame = self.sim.step()
            start = time.perf_counter()
            self._publish(frame)
            publish_s = time.perf_counter() - start
        except SimError as exc:
            self.get_logger().error(f'simulation failed: {exc}')
            self.exit_code = 1
            self._finish()
            return
        except Exception:
            # SIGINT/SIGTERM shut the context down, possibly in the middle of publishing
            if not self.context.ok():
                return
            raise
        if self.first_frame_wall is None:
            self.first_frame_wall = time.monotonic()
        self.stats.record(frame.t_ns * 1e-9, frame.render_s, publish_s)
        if frame.index >= self.n_frames:
            self.get_logger().info(f'published {frame.index} frames '
                                   f'({frame.t_ns * 1e-9:.3f} s sim time, '
                                   f'{self.sim.frames_dropped} images dropped): done')
            self._finish()

    def _on_diagnostics(self) -> None:
        s = self.stats.summary()
        status = DiagnosticStatus()
        status.level = DiagnosticStatus.OK if self.exit_code == 0 else DiagnosticStatus.ERROR
        status.name = 'sim_node: simulation'
        status.hardware_id = 'mujoco'
        state = 'done' if self._done_at is not None else 'running'
        status.message = f'{state}: {s.fps:.1f} frames/s, real-time factor ' \
                         f'{s.real_time_factor:.2f}'
        values = {
            'frames_published': s.frames_total, 'frames_total': self.n_frames,
            'frames_dropped': self.sim.frames_dropped,
            # what an image consumer can expect: the frames whose image was not dropped
            'images_published': s.frames_total - self.sim.frames_dropped,
            'fps': f'{s.fps:.2f}', 'render_ms_mean': f'{s.render_ms_mean:.2f}',
            'render_ms_max': f'{s.render_ms_max:.2f}',
            'publish_ms_mean': f'{s.publish_ms_mean:.2f}',
            'real_time_factor': f'{s.real_time_factor:.3f}',
            'real_time_factor_cap': f'{self.config.real_time_factor:g}',
            'sim_time_s': f'{s.sim_time_s:.3f}', 'state': state,
        }
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = ns_to_stamp(round(s.sim_time_s * 1e9))
        msg.status = [status]
        self.pub_diag.publish(msg)

    def destroy_node(self) -> None:
        """Release the renderer, then the node."""
        self.sim.close()
        super().destroy_node()


_SEGMENT_RE = re.compile(r'<segment_size>\s*(\d+)\s*</segment_size>')


# Reliable images kept for resending: 1 s at 30 Hz. A reliable KEEP_LAST writer forgets the
# oldest image once this many newer ones are written, acknowledged or not; with the sensor-data
# depth (5, 167 ms) a reader starved of CPU or waiting for a lost fragment lost whole images
# (83 of 300 at the recorder with 1 % loss on 2 loaded cores). At most 27 MB of 640x480 rgb8.
RELIABLE_IMAGE_DEPTH = 30


def image_qos_profile(reliable: bool) -> QoSProfile:
    """Return the camera images' QoS: sensor-data, or reliable and 1 s deep (lossy links)."""
    if not reliable:
        return qos_profile_sensor_data
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RELIABLE_IMAGE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE)


def check_image_transport(width_px: int, height_px: int) -> None:
    """
    Refuse images that the Fast DDS profile in force cannot carry by shared memory.

    A sample larger than the profile's shared-memory segment falls back to fragmented UDP,
    where camera images are mostly lost without a counter moving. Only a profile that sets a
    segment (as the project's does) is checked; run_pipeline writes one sized for the
    scenario.

    :raises SimError: naming the image size, the segment and the profile file.
    """
    profile = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
    try:
        found = _SEGMENT_RE.search(Path(profile).read_text()) if profile else None
    except OSError:
        return
    if found is None:
        return
    segment_bytes, image_bytes = int(found.group(1)), 3 * width_px * height_px
    if image_bytes > segment_bytes:
        raise SimError(f'a {width_px}x{height_px} rgb8 image ({image_bytes / 2**20:.1f} MiB) '
                       f'does not fit the {segment_bytes / 2**20:.1f} MiB shared-memory segment '
                       f'of {profile}: it would be lost in transport; run it through '
                       'run_pipeline (which sizes the segment) or give a profile with a larger '
                       'segment_size')


def _spin(node: SimNode, executor: SingleThreadedExecutor) -> int:
    """Spin until the node has finished its run; return its exit code."""
    executor.add_node(node)
    executor.spin_until_future_complete(node.finished)
    return node.exit_code


def main(args: list[str] | None = None) -> int:
    """Run the sim node; exit 0 when done or interrupted, 1 on a bad parameter."""
    return run_node(SimNode, args, name=NODE_NAME, spin=_spin)


if __name__ == '__main__':
    sys.exit(main())
