"""
Watch a running pipeline over ROS: readiness of the graph and progress for the display.

A small rclpy node in its own context and thread. It subscribes to `/clock`, `/diagnostics`
and (raw, not deserialized) to the tracker's and the truth's poses, so it costs next to nothing
beside the pipeline. The simulator's diagnostics (``frames_published``, ``frames_total``,
``state``) also tell run_pipeline how many frames the consumers must have handled at the end.
"""
from __future__ import annotations

from dataclasses import dataclass
import threading
import time
from typing import Iterable, Mapping

from common_pkg import contract
from common_pkg.stamps import ns_to_s, stamp_to_ns
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

TRACKER_POSE = contract.TRACKER_POSE_TOPIC
TRUTH_POSE = contract.TRUTH_MARKER_POSE_TOPIC

# Before the simulator starts, its consumers must be subscribed: topic -> subscribers needed
# (this monitor's own subscriptions not counted). The recorder subscribes to a topic only once
# a publisher offers it (as rosbag2 does), so it is counted here only for the poses; for the
# simulator's topics, sim_node itself waits for its subscribers (wait_for_subscribers).
READY_SUBSCRIBERS = {
    contract.IMAGE_TOPIC: 1,          # tracker
    contract.CAMERA_INFO_TOPIC: 1,    # tracker
    contract.PSM_JS_TOPIC: 1,         # kinematics
    contract.ECM_JS_TOPIC: 1,         # kinematics
    TRACKER_POSE: 1,                  # recorder
    TRUTH_POSE: 1,                    # recorder
}
READY_PUBLISHERS = {TRACKER_POSE: 1, TRUTH_POSE: 1}
# A stereo scenario's tracker subscribes to both eyes instead of the mono camera.
MONO_CAMERA_TOPICS = (contract.IMAGE_TOPIC, contract.CAMERA_INFO_TOPIC)
STEREO_CAMERA_TOPICS = (contract.LEFT_IMAGE_TOPIC, contract.LEFT_CAMERA_INFO_TOPIC,
                        contract.RIGHT_IMAGE_TOPIC, contract.RIGHT_CAMERA_INFO_TOPIC)


def ready_subscribers(stereo: bool) -> dict[str, int]:
    """Return the subscribers the simulator's consumers need for a mono or stereo camera."""
    if not stereo:
        return dict(READY_SUBSCRIBERS)
    ready = {t: n for t, n in READY_SUBSCRIBERS.items() if t not in MONO_CAMERA_TOPICS}
    return {**dict.fromkeys(STEREO_CAMERA_TOPICS, 1), **ready}  # the tracker's


@dataclass
class Progress:
    """What the display shows."""

    sim_time_s: float = 0.0
    estimates: int = 0
    truths: int = 0
    diagnostics: dict[str, dict[str, str]] | None = None


class PipelineMonitor:
    """Run a monitoring node in a background thread with a private context."""

    def __init__(self, domain_id: int) -> None:
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        self._node = Node('pipeline_monitor', context=self._context)
        self._lock = threading.Lock()
        self._progress = Progress(diagnostics={})
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._node.create_subscription(Clock, contract.CLOCK_TOPIC, self._on_clock, best_effort)
        self._node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, self._on_diag,
                                       reliable)
        self._node.create_subscription(PoseStamped, TRACKER_POSE, self._on_estimate, reliable,
                                       raw=True)
        self._node.create_subscription(PoseStamped, TRUTH_POSE, self._on_truth, reliable,
                                       raw=True)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception:  # noqa: BLE001 - the context is shut down under it at the end
            pass

    def _on_clock(self, msg: Clock) -> None:
        with self._lock:
            self._progress.sim_time_s = ns_to_s(stamp_to_ns(msg.clock))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        with self._lock:
            for status in msg.status:
                self._progress.diagnostics[status.name] = {
                    kv.key: kv.value for kv in status.values}

    def _on_estimate(self, _raw: bytes) -> None:
        with self._lock:
            self._progress.estimates += 1

    def _on_truth(self, _raw: bytes) -> None:
        with self._lock:
            self._progress.truths += 1

    def progress(self) -> Progress:
        """Return a copy of the progress so far."""
        with self._lock:
            return Progress(self._progress.sim_time_s, self._progress.estimates,
                            self._progress.truths, dict(self._progress.diagnostics))

    def missing(self, subscribers: Mapping[str, int] = READY_SUBSCRIBERS) -> list[str]:
        """
        Return what the pipeline still waits for on the graph; empty when it is ready.

        :param subscribers: topic -> subscribers needed (`ready_subscribers` of the camera).
        """
        own = {TRACKER_POSE: 1, TRUTH_POSE: 1}
        out = []
        for topic, needed in subscribers.items():
            have = self._node.count_subscribers(topic) - own.get(topic, 0)
            if have < needed:
                out.append(f'{topic}: {have}/{needed} subscribers')
        for topic, needed in READY_PUBLISHERS.items():
            have = self._node.count_publishers(topic)
            if have < needed:
                out.append(f'{topic}: {have}/{needed} publishers')
        return out

    def other_nodes(self) -> list[str]:
        """
        Return the names of the ROS nodes in the domain other than this monitor.

        Another run's monitor has this one's name: only one node of that name is this one.
        """
        names = sorted(name for name, _ns in self._node.get_node_names_and_namespaces())
        own = self._node.get_name()
        if own in names:
            names.remove(own)
        return names

    def publishers(self, topics: Iterable[str]) -> dict[str, int]:
        """Return the publisher count of each topic that has any."""
        counts = {t: self._node.count_publishers(t) for t in topics}
        return {t: n for t, n in counts.items() if n}

    def close(self) -> None:
        """Stop the thread and release the context."""
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)
        self._thread.join(timeout=2.0)


# The names of a run's own nodes (its monitor and the supervisor's nodes): one of them in a
# domain is another run there, even before its nodes publish anything.
PIPELINE_NODE_NAMES = frozenset({'pipeline_monitor', 'sim_node', 'tracker_node',
                                 'kinematics_node', 'kinematics_node_psm2', 'recorder_node'})

# Topics that only the pipeline's own nodes may publish: a publisher of one of them before the
# pipeline starts is another run (or a bag being played) in the same domain.
PIPELINE_TOPICS = (contract.CLOCK_TOPIC, contract.IMAGE_TOPIC, contract.CAMERA_INFO_TOPIC,
                   *STEREO_CAMERA_TOPICS,
                   contract.PSM_JS_TOPIC, contract.ECM_JS_TOPIC, TRACKER_POSE, TRUTH_POSE)
# Fast DDS participants on this machine find each other within a few hundred ms (initial
# announcements every 0.1 s); this wait is what a domain check costs.
DISCOVERY_WAIT_S = 1.0


def probe_domain(domain_id: int, wait_s: float = DISCOVERY_WAIT_S,
                 ) -> tuple[PipelineMonitor, list[str], dict[str, int]]:
    """
    Start a monitor in a domain and return it with the other nodes and pipeline publishers.

    The caller keeps the monitor for the run, or closes it to try another domain.
    """
    monitor = PipelineMonitor(domain_id)
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        time.sleep(0.05)
    return monitor, monitor.other_nodes(), monitor.publishers(PIPELINE_TOPICS)
