"""
Kinematics node: the ground-truth poses of the marker and the tool tip, by Pinocchio.

Subscribes ``/PSM1/measured_js`` and ``/ECM/measured_js`` (reliable, deep queues) and publishes
``/PSM1/truth/marker_pose`` and ``/PSM1/truth/tool_tip_pose`` (PoseStamped in
``ECM_camera_optical``, stamp = the PSM joint state's stamp) with the latest ECM state.

``camera_frame`` is any optical site of the model: in stereo (``camera.stereo``) the pipeline
sets the left eye's ``ECM_left_optical``, the frame the tracker reports in, and passes the
scenario's baseline as ``stereo_baseline_m``, so the eyes sit where the simulator put them.

With ``camera_registration_file`` set (a ``register_camera`` output), T_cam_rcm comes from
that file instead of the ECM's joint states, and the ECM topic is not subscribed: a real
robot's recording gets its truth from the PSM joint states and the registration.

- PSM states that arrive before the first ECM state are kept (up to ``pending_limit``) and
  published as soon as an ECM state arrives, so the first frames are not lost.
- A bad joint state (missing, unknown or duplicated names, non-finite positions, arrays of
  different lengths, empty) gets a throttled error naming the problem and no output.
- A PSM stamp earlier than (or equal to) the previous one is still published (the truth of a
  joint state does not depend on its order), with a throttled warning; the count is in
  ``/diagnostics``. A backward ECM stamp replaces the latest ECM state all the same: the last
  state received is the one in force.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, fields
import sys
import time
from typing import Any

from common_pkg import contract
from common_pkg.node_kit import (declare_parameters, refuse_parameter_changes, run_node,
                                 warn_unknown_parameters)
from common_pkg.params import ParamSpec
from common_pkg.stamps import header_ns
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from sim_pkg.stereo import MAX_STEREO_BASELINE_M
from validation_pkg.errors import (JointStateError, KinematicsError, RegistrationError,
                                   ValidationError)
from validation_pkg.registration.registration_file import read_registration
from validation_pkg.truth.model import matrix_to_position_quat, TruthModel
from validation_pkg.truth.offline import truth_poses

NODE_NAME = 'kinematics_node'
DEPTH_RANGE = (1, 100000)
PERIOD_RANGE_S = (0.1, 60.0)
PENDING_RANGE = (0, 100000)

PARAMETERS = (
    ParamSpec('model_path', '', 'MJCF model file; empty: sim_pkg.model_files.scene_model_path()'),
    ParamSpec('psm_prefix', contract.PSM,
              'arm name of the PSM: topics /<psm>/..., MJCF joints <psm>_<dVRK name>'),
    ParamSpec('ecm_prefix', contract.ECM,
              'arm name of the ECM: topic /<ecm>/measured_js, MJCF joints <ecm>_<dVRK name>'),
    ParamSpec('camera_frame', contract.OPTICAL_FRAME,
              'site of the camera optical frame; frame_id of the published poses '
              f'({contract.LEFT_OPTICAL_FRAME} for a stereo scenario)'),
    ParamSpec('stereo_baseline_m', 0.0,
              'stereo eyes at -b/2 and +b/2 along the mono optical x axis, as the simulator '
              "places them for camera.stereo.baseline_m; 0: the model file's placement",
              0.0, MAX_STEREO_BASELINE_M),
    ParamSpec('qos_depth', 100,
              'queue depth of the reliable joint-state subscriptions and pose publishers',
              *DEPTH_RANGE),
    ParamSpec('pending_limit', 1000,
              'PSM states kept while no ECM state has arrived yet (oldest dropped beyond)',
              *PENDING_RANGE),
    ParamSpec('diagnostics_period_s', 1.0, 'period of the /diagnostics status (s)',
              *PERIOD_RANGE_S),
    ParamSpec('camera_registration_file', '',
              'register_camera YAML: T_cam_rcm from it instead of the ECM joint states '
              '(the ECM topic is then not needed); empty: the ECM chain'),
)
_DEFAULTS = {spec.name: spec.default for spec in PARAMETERS}


@dataclass(frozen=True)
class KinematicsNodeConfig:
    """Parameters of the kinematics node, read once at start-up (defaults: `PARAMETERS`)."""

    model_path: str = _DEFAULTS['model_path']
    psm_prefix: str = _DEFAULTS['psm_prefix']
    ecm_prefix: str = _DEFAULTS['ecm_prefix']
    camera_frame: str = _DEFAULTS['camera_frame']
    stereo_baseline_m: float = _DEFAULTS['stereo_baseline_m']
    qos_depth: int = _DEFAULTS['qos_depth']
    pending_limit: int = _DEFAULTS['pending_limit']
    diagnostics_period_s: float = _DEFAULTS['diagnostics_period_s']
    camera_registration_file: str = _DEFAULTS['camera_registration_file']

    def validate(self) -> None:
        """Raise ValidationError naming an empty name parameter (the specs check the rest)."""
        for name in ('psm_prefix', 'ecm_prefix', 'camera_frame'):
            if not getattr(self, name):
                raise ValidationError(f'parameter {name}={getattr(self, name)!r} must not be '
                                      'empty')


class KinematicsNode(Node):
    """Publish the truth poses computed by TruthModel from the measured joint states."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, PARAMETERS)
        self.config = KinematicsNodeConfig(**{f.name: values[f.name]
                                              for f in fields(KinematicsNodeConfig)})
        self.config.validate()
        refuse_parameter_changes(self, values)
        c = self.config
        try:
            self.truth = TruthModel(c.model_path or None, c.psm_prefix, c.ecm_prefix,
                                    c.camera_frame, stereo_baseline_m=c.stereo_baseline_m)
        except KinematicsError as exc:
            # Name the parameters that chose the model, the joints and the frame.
            raise KinematicsError(
                f'{exc} (parameters model_path={c.model_path!r}, psm_prefix={c.psm_prefix!r}, '
                f'ecm_prefix={c.ecm_prefix!r}, camera_frame={c.camera_frame!r}, '
                f'stereo_baseline_m={c.stereo_baseline_m!r})') from None
        self._T_cam_rcm = None
        if c.camera_registration_file:
            self._T_cam_rcm = self._read_registration(c.camera_registration_file)
        warn_unknown_parameters(self)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.config.qos_depth,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        psm, ecm = self.config.psm_prefix, self.config.ecm_prefix
        self._marker_pub = self.create_publisher(PoseStamped,
                                                 contract.truth_marker_pose_topic(psm), qos)
        self._tip_pub = self.create_publisher(PoseStamped,
                                              contract.truth_tool_tip_pose_topic(psm), qos)
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, 10)
        self.create_subscription(JointState, contract.measured_js_topic(psm), self._on_psm, qos)
        if self._T_cam_rcm is None:
            self.create_subscription(JointState, contract.measured_js_topic(ecm), self._on_ecm,
                                     qos)
        self._ecm_q = None
        self._pending: deque[JointState] = deque(maxlen=max(1, self.config.pending_limit))
        self._last_psm_ns: int | None = None
        self._last_ecm_ns: int | None = None
        self.counts = {'psm_received': 0, 'ecm_received': 0, 'published': 0, 'rejected': 0,
                       'stamps_backwards': 0, 'pending_dropped': 0}
        self._compute_s = 0.0
        self._period_rejected = 0
        self._period_published = 0
        self._period_start = time.monotonic()
        self.create_timer(self.config.diagnostics_period_s, self._publish_diagnostics)
        source = (f'the camera registration {c.camera_registration_file}'
                  if self._T_cam_rcm is not None else 'the ECM joint states')
        self.get_logger().info(f'ground truth from {self.truth.model_path}, camera from '
                               f'{source}')

    def _read_registration(self, path: str) -> Any:
        c = self.config
        try:
            reg = read_registration(path)
        except RegistrationError as exc:
            raise RegistrationError(f'{exc} (parameter camera_registration_file)') from None
        rcm = contract.site_name(c.psm_prefix, 'rcm')
        if reg.parent_frame != c.camera_frame or reg.child_frame != rcm:
            raise RegistrationError(
                f'{path}: registers {reg.child_frame} in {reg.parent_frame}, this node needs '
                f'{rcm} in {c.camera_frame} (parameters psm_prefix, camera_frame)')
        return reg.T_cam_rcm

    def _reject(self, exc: JointStateError) -> None:
        self.counts['rejected'] += 1
        self._period_rejected += 1
        self.get_logger().error(f'joint state ignored: {exc}', throttle_duration_sec=2.0)

    def _on_ecm(self, msg: JointState) -> None:
        self.counts['ecm_received'] += 1
        try:
            q = self.truth.ecm_positions(msg.name, msg.position, msg.velocity, msg.effort)
        except JointStateError as exc:
            self._reject(exc)
            return
        t_ns = header_ns(msg)
        if self._last_ecm_ns is not None and t_ns < self._last_ecm_ns:
            self.get_logger().warning(
                f'ECM stamp went backwards ({t_ns} < {self._last_ecm_ns} ns); using it',
                throttle_duration_sec=2.0)
        self._last_ecm_ns = t_ns
        self._ecm_q = q
        while self._pending:
            self._handle_psm(self._pending.popleft())

    def _on_psm(self, msg: JointState) -> None:
        self.counts['psm_received'] += 1
        if self._ecm_q is None and self._T_cam_rcm is None:
            # Beyond pending_limit the oldest is dropped; with a limit of 0, every one is.
            if self.config.pending_limit == 0 or len(self._pending) == self._pending.maxlen:
                self.counts['pending_dropped'] += 1
            if self.config.pending_limit > 0:
                self._pending.append(msg)
            self.get_logger().warning('waiting for the first ECM joint state',
                                      throttle_duration_sec=2.0)
            return
        self._handle_psm(msg)

    def _handle_psm(self, msg: JointState) -> None:
        start = time.perf_counter()
        try:
            q = self.truth.psm_positions(msg.name, msg.position, msg.velocity, msg.effort)
        except JointStateError as exc:
            self._reject(exc)
            return
        t_ns = header_ns(msg)
        if self._last_psm_ns is not None and t_ns <= self._last_psm_ns:
            self.counts['stamps_backwards'] += 1
            self.get_logger().warning(
                f'PSM stamp did not increase ({t_ns} <= {self._last_psm_ns} ns); '
                'publishing it anyway', throttle_duration_sec=2.0)
        self._last_psm_ns = t_ns
        poses = truth_poses(self.truth, q, T_cam_rcm=self._T_cam_rcm, ecm_q=self._ecm_q)
        for pub, t in ((self._marker_pub, poses.T_cam_marker),
                       (self._tip_pub, poses.T_cam_tooltip)):
            pub.publish(self._pose_msg(msg, t))
        self.counts['published'] += 1
        self._period_published += 1
        self._compute_s += time.perf_counter() - start

    def _pose_msg(self, js: JointState, t: Any) -> PoseStamped:
        xyz_m, quat_wxyz = matrix_to_position_quat(t)
        out = PoseStamped()
        out.header.stamp = js.header.stamp
        out.header.frame_id = self.config.camera_frame
        out.pose.position.x, out.pose.position.y, out.pose.position.z = (float(v) for v in xyz_m)
        o = out.pose.orientation
        o.w, o.x, o.y, o.z = quat_wxyz
        return out

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(name=f'{NODE_NAME}: ground truth',
                                  hardware_id=str(self.truth.model_path))
        if self._ecm_q is None and self._T_cam_rcm is None:
            status.level, status.message = DiagnosticStatus.WARN, 'waiting for ECM joint state'
        elif self._period_rejected:
            status.level = DiagnosticStatus.WARN
            status.message = f'{self._period_rejected} joint states rejected'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'publishing'
        mean_us = 1e6 * self._compute_s / max(1, self.counts['published'])
        status.values = [KeyValue(key=k, value=str(v)) for k, v in self.counts.items()]
        now = time.monotonic()
        rate_hz = self._period_published / max(1e-9, now - self._period_start)
        status.values.append(KeyValue(key='mean_compute_us', value=f'{mean_us:.1f}'))
        status.values.append(KeyValue(key='publish_rate_hz', value=f'{rate_hz:.1f}'))
        self._period_rejected = 0
        self._period_published = 0
        self._period_start = now
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)


def main(args: list[str] | None = None) -> int:
    """Run the kinematics node; exit 1 on a bad parameter or model."""
    return run_node(KinematicsNode, args, name=NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
