"""
Recorder node: record topics to a rosbag2 bag directory (MCAP), as `ros2 bag record -s mcap`.

- Subscribes raw (serialized CDR, never deserialized) to each topic of ``topics`` as soon as
  a publisher of it appears; the graph is polled every ``discovery_period_s``, so topics that
  appear late are caught. The subscription's QoS follows the publishers' offers as in rosbag2:
  reliable only when every publisher is reliable (sensor-data images: best effort), transient
  local only when every publisher is. A publisher that restarts is matched again by DDS; when
  a new publisher offers less (best effort), the subscription is re-created to match it.
- Log time = the node's ROS clock when the message is taken (sim time with use_sim_time, as
  ``ros2 bag record --use-sim-time``); publish time = the DDS source timestamp of the message
  (the publisher's system clock), as rosbag2 Jazzy records ``send_timestamp``.
- Writing happens on a writer thread behind a bounded queue (validation_pkg.recording.recorder): a
  callback never waits for the disk; what does not fit is dropped, counted and reported.
- ``/diagnostics``: messages, bytes, drops per topic, queue and file size, write errors.
- On SIGINT or SIGTERM: write what is queued, finish the file and metadata.yaml, print the
  count per topic. Killed outright, at most the last chunk interval is lost and
  ``recover_bag`` finishes the file.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
import importlib
import signal
import sys
import time
from typing import Any, Dict, List, Tuple

from common_pkg import contract
from common_pkg.node_kit import (declare_parameters, refuse_parameter_changes, run_node,
                                 warn_unknown_parameters)
from common_pkg.params import ParamSpec
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from validation_pkg.errors import RecorderError
from validation_pkg.recording.publishers import Publisher, publishers_from_infos
from validation_pkg.recording.recorder import (adapt_qos_to_offers, DEFAULT_TOPICS,
                                               qos_dict_from_profile, Recording, RecordingSummary)

NODE_NAME = 'recorder_node'
DEPTH_RANGE = (1, 100000)
DISCOVERY_RANGE_S = (0.05, 10.0)
DIAGNOSTICS_RANGE_S = (0.1, 60.0)
CHUNK_INTERVAL_RANGE_S = (0.05, 10.0)
CHUNK_SIZE_RANGE_MB = (0.01, 1024.0)
LEVEL_RANGE = (1, 22)
QUEUE_MESSAGES_RANGE = (1, 10_000_000)
QUEUE_MB_RANGE = (1.0, 65536.0)
COMPRESSIONS = ('zstd', 'none')

PARAMETERS = (
    ParamSpec('output', '', 'bag directory to create (rosbag2 layout); an existing one is '
              'never overwritten'),
    ParamSpec('topics', list(DEFAULT_TOPICS),
              'topics to record (absolute names); recorded as soon as a publisher appears'),
    ParamSpec('qos_depth', 1000, 'history depth of the recording subscriptions', *DEPTH_RANGE),
    ParamSpec('discovery_period_s', 0.25,
              'period of the graph poll that finds new topics and publishers (s)',
              *DISCOVERY_RANGE_S),
    ParamSpec('diagnostics_period_s', 1.0, 'period of the /diagnostics status (s)',
              *DIAGNOSTICS_RANGE_S),
    ParamSpec('chunk_interval_s', 0.5,
              'close and write a chunk at least this often: the most a kill can lose (s)',
              *CHUNK_INTERVAL_RANGE_S),
    ParamSpec('chunk_size_mb', 4.0,
              'close a chunk when its uncompressed size exceeds this (MiB)', *CHUNK_SIZE_RANGE_MB),
    ParamSpec('compression', 'zstd', 'chunk compression', choices=COMPRESSIONS),
    # 2, not 1: on rendered frames zstd 2 is 2.2x faster than 1 and 3x smaller (docs).
    ParamSpec('compression_level', 2,
              'zstd level (2: fastest on rendered frames; 1 on noisy camera images)',
              *LEVEL_RANGE),
    ParamSpec('max_queue_messages', 10000,
              'messages waiting for the writer thread beyond which new ones are dropped',
              *QUEUE_MESSAGES_RANGE),
    ParamSpec('max_queue_mb', 512.0,
              'bytes waiting for the writer thread beyond which new ones are dropped (MiB)',
              *QUEUE_MB_RANGE),
)
_DEFAULTS = {spec.name: spec.default for spec in PARAMETERS}


@dataclass(frozen=True)
class RecorderNodeConfig:
    """Parameters of the recorder node, read once at start-up (defaults: `PARAMETERS`)."""

    output: str = _DEFAULTS['output']
    topics: Tuple[str, ...] = DEFAULT_TOPICS
    qos_depth: int = _DEFAULTS['qos_depth']
    discovery_period_s: float = _DEFAULTS['discovery_period_s']
    diagnostics_period_s: float = _DEFAULTS['diagnostics_period_s']
    chunk_interval_s: float = _DEFAULTS['chunk_interval_s']
    chunk_size_mb: float = _DEFAULTS['chunk_size_mb']
    compression: str = _DEFAULTS['compression']
    compression_level: int = _DEFAULTS['compression_level']
    max_queue_messages: int = _DEFAULTS['max_queue_messages']
    max_queue_mb: float = _DEFAULTS['max_queue_mb']

    def validate(self) -> None:
        """Raise RecorderError on what the specs cannot say: the output and the topic names."""
        if not self.output:
            raise RecorderError("parameter output='' must name the bag directory to create")
        for topic in self.topics:
            if not topic.startswith('/') or ' ' in topic or topic.endswith('/'):
                raise RecorderError(f'parameter topics: {topic!r} is not an absolute topic name')
        if len(set(self.topics)) != len(self.topics):
            raise RecorderError(f'parameter topics lists a topic twice: {list(self.topics)}')


def message_class(msg_type: str) -> Any:
    """Import the Python class of a type name like 'sensor_msgs/msg/Image'."""
    parts = msg_type.split('/')
    if len(parts) != 3 or not all(parts):
        raise RecorderError(f'type name {msg_type!r} is not pkg/msg/Name')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        raise RecorderError(f'message type {msg_type} is not installed') from None


class _Subscribed:
    """A topic being recorded."""

    def __init__(self, msg_type: str, reliability: str, durability: str, subscription: Any):
        self.msg_type = msg_type
        self.reliability = reliability
        self.durability = durability
        self.subscription = subscription


class RecorderNode(Node):
    """Record the configured topics into one bag directory."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, PARAMETERS)
        values['topics'] = tuple(values['topics'])
        self.config = RecorderNodeConfig(**{f.name: values[f.name]
                                            for f in fields(RecorderNodeConfig)})
        self.config.validate()
        refuse_parameter_changes(self, values)
        warn_unknown_parameters(self)
        c = self.config
        self.recording = Recording(
            c.output, max_queue_messages=c.max_queue_messages,
            max_queue_bytes=int(c.max_queue_mb * 2**20),
            compression=c.compression, compression_level=c.compression_level,
            chunk_size_bytes=int(c.chunk_size_mb * 2**20), chunk_interval_s=c.chunk_interval_s)
        self._subscribed: Dict[str, _Subscribed] = {}
        self._type_conflicts: Dict[str, str] = {}
        self._last_written: Dict[str, int] = {}
        self._graph_publishers: Dict[str, Tuple[Publisher, ...]] = {}
        self._diagnostics = self.create_publisher(DiagnosticArray,
                                                  contract.DIAGNOSTICS_TOPIC, 10)
        self.create_timer(c.discovery_period_s, self._poll_graph)
        self.create_timer(c.diagnostics_period_s, self._publish_diagnostics)
        self.get_logger().info(f'recording {len(c.topics)} topics to {c.output}')
        self._poll_graph()

    # -- discovery ---------------------------------------------------------------------------

    def _poll_graph(self) -> None:
        for topic in self.config.topics:
            try:
                infos = self.get_publishers_info_by_topic(topic)
            except Exception as exc:   # the graph query itself failing must not stop us
                self.get_logger().error(f'graph query for {topic} failed: {exc}',
                                        throttle_duration_sec=2.0)
                continue
            self._note_publishers(topic, infos)
            if infos:
                self._match_publishers(topic, infos)

    def _note_publishers(self, topic: str, infos: List[Any]) -> None:
        """Record who publishes a topic when that changed (the scorer's two-source check)."""
        publishers = publishers_from_infos(infos)
        if publishers == self._graph_publishers.get(topic, ()):
            return
        self._graph_publishers[topic] = publishers
        self.recording.record_publishers(topic, self.get_clock().now().nanoseconds, publishers)
        if len(publishers) > 1:
            self.get_logger().warning(
                f'{topic} has {len(publishers)} publishers: '
                f'{", ".join(sorted({p.node for p in publishers}))}')

    def _match_publishers(self, topic: str, infos: List[Any]) -> None:
        known = self._subscribed.get(topic)
        types = {info.topic_type for info in infos}
        msg_type = known.msg_type if known else sorted(types)[0]
        if types != {msg_type}:
            if self._type_conflicts.get(topic) != str(sorted(types)):
                self._type_conflicts[topic] = str(sorted(types))
                self.get_logger().error(
                    f'{topic}: publishers of several types {sorted(types)}; recording only '
                    f'{msg_type}')
            infos = [i for i in infos if i.topic_type == msg_type]
        offers = [qos_dict_from_profile(i.qos_profile) for i in infos]
        self.recording.note_publishers(topic, len(infos))
        reliability, durability = adapt_qos_to_offers(offers)
        if known is not None:
            weaker = (reliability == 'best_effort' and known.reliability == 'reliable') or (
                durability == 'volatile' and known.durability == 'transient_local')
            if not weaker:
                return
            # A restarted publisher offers less than we asked: re-subscribe so it connects.
            self.get_logger().warning(
                f'{topic}: a publisher offers {reliability}/{durability}; re-subscribing')
            self.destroy_subscription(known.subscription)
        else:
            try:
                message_class(msg_type)   # fails before the channel is written
                self.recording.add_topic(topic, msg_type, offers)
            except RecorderError as exc:
                self.get_logger().error(str(exc), throttle_duration_sec=10.0)
                return
        subscription = self._subscribe(topic, msg_type, reliability, durability)
        self._subscribed[topic] = _Subscribed(msg_type, reliability, durability, subscription)
        if known is None:
            self.get_logger().info(f'recording {topic} [{msg_type}] ({reliability})')

    def _subscribe(self, topic: str, msg_type: str, reliability: str, durability: str) -> Any:
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.config.qos_depth,
            reliability=(ReliabilityPolicy.RELIABLE if reliability == 'reliable'
                         else ReliabilityPolicy.BEST_EFFORT),
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if durability == 'transient_local'
                        else DurabilityPolicy.VOLATILE))

        def on_message(data: bytes, info: Dict[str, Any]) -> None:
            self._on_message(topic, data, info)

        return self.create_subscription(message_class(msg_type), topic, on_message, qos,
                                        raw=True)

    # -- messages ----------------------------------------------------------------------------

    def _on_message(self, topic: str, data: bytes, info: Dict[str, Any]) -> None:
        log_time_ns = self.get_clock().now().nanoseconds
        publish_time_ns = int(info.get('source_timestamp') or log_time_ns)
        sequence = int(info.get('publication_sequence_number') or 0)
        if not self.recording.submit(topic, data, log_time_ns, publish_time_ns, sequence):
            if self.recording.error is None:   # a write error is reported once, by spin
                self.get_logger().error(f'message on {topic} dropped: writer queue full',
                                        throttle_duration_sec=2.0)

    def _publish_diagnostics(self) -> None:
        stats = self.recording.stats()
        period = self.config.diagnostics_period_s
        values = [KeyValue(key='bag', value=self.config.output),
                  KeyValue(key='file_bytes', value=str(stats.file_bytes)),
                  KeyValue(key='queued_messages', value=str(stats.queued_messages)),
                  KeyValue(key='queued_bytes', value=str(stats.queued_bytes)),
                  KeyValue(key='dropped', value=str(stats.dropped)),
                  KeyValue(key='lost_in_transport', value=str(stats.lost_in_transport))]
        for topic, counters in stats.topics.items():
            written = stats.written.get(topic, 0)
            rate = (written - self._last_written.get(topic, 0)) / period
            self._last_written[topic] = written
            values += [KeyValue(key=f'{topic} received', value=str(counters.received)),
                       KeyValue(key=f'{topic} written', value=str(written)),
                       KeyValue(key=f'{topic} bytes', value=str(
                           stats.written_bytes.get(topic, 0))),
                       KeyValue(key=f'{topic} dropped', value=str(counters.dropped)),
                       KeyValue(key=f'{topic} lost_in_transport',
                                value=str(counters.lost_in_transport)),
                       KeyValue(key=f'{topic} rate_hz', value=f'{rate:.1f}')]
        missing = [t for t in self.config.topics if t not in self._subscribed]
        if missing:
            values.append(KeyValue(key='not_yet_published', value=' '.join(missing)))
        if stats.error:
            level, message = DiagnosticStatus.ERROR, f'write failed: {stats.error}'
        elif stats.dropped or stats.lost_in_transport:
            level, message = DiagnosticStatus.WARN, (
                f'recording; dropped {stats.dropped}, lost in transport '
                f'{stats.lost_in_transport}')
        else:
            level, message = DiagnosticStatus.OK, 'recording'
        status = DiagnosticStatus(level=level, name=f'{NODE_NAME}: recording',
                                  message=message, hardware_id='recorder', values=values)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def finish(self) -> RecordingSummary:
        """Stop recording: write the queue, finish the bag; return the summary."""
        try:   # the last graph sample: who still publishes when the recording ends
            for topic in self.config.topics:
                self._note_publishers(topic, self.get_publishers_info_by_topic(topic))
        except Exception:  # noqa: BLE001 - the context may be shut down already; not needed
            pass
        summary = self.recording.stop()
        for topic in self.config.topics:
            summary.written.setdefault(topic, 0)
        return summary


# After a write error: how long the node keeps spinning so that its ERROR status goes out.
ERROR_REPORT_S = 0.3


def spin(node: RecorderNode, executor: SingleThreadedExecutor) -> int:
    """
    Spin until shutdown or a write error; return 1 after a write error.

    A write error (full disk, I/O error, permission; on a write, a chunk flush or the close)
    ends the recording at once: the status on /diagnostics turns ERROR, nothing more is
    queued, and the node finishes the bag with what was written and exits 1.
    """
    executor.add_node(node)
    while rclpy.ok(context=node.context) and node.recording.error is None:
        executor.spin_once(timeout_sec=0.1)
    if node.recording.error is None:
        return 0
    node._publish_diagnostics()
    deadline = time.monotonic() + ERROR_REPORT_S
    while time.monotonic() < deadline and rclpy.ok(context=node.context):
        executor.spin_once(timeout_sec=0.05)
    return 1


def _print_summary(summary: RecordingSummary, never: List[str]) -> None:
    for line in summary.lines():
        print(f'{NODE_NAME}: {line}', file=sys.stdout if summary.finished else sys.stderr)
    if never:
        print(f'{NODE_NAME}: never published: {" ".join(never)}')
    sys.stdout.flush()
    if summary.error:
        print(f'{NODE_NAME}: error: {summary.error}', file=sys.stderr)


def finish(node: RecorderNode) -> int:
    """Finish the bag with signals ignored, print the summary; 1 if unfinished or failed."""
    # A second signal must not interrupt finishing the file.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    summary = node.finish()
    never = [t for t in node.config.topics if t not in node._subscribed]
    _print_summary(summary, never)
    return 1 if not summary.finished or summary.error else 0


def main(args: List[str] | None = None) -> int:
    """Run the recorder node until SIGINT or SIGTERM, then finish the bag."""
    return run_node(RecorderNode, args, name=NODE_NAME, spin=spin, finish=finish)


if __name__ == '__main__':
    sys.exit(main())
