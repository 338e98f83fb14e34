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
- Writing happens on a writer thread behind a bounded queue (validation_pkg.recorder): a
  callback never waits for the disk; what does not fit is dropped, counted and reported.
- ``/diagnostics``: messages, bytes, drops per topic, queue and file size, write errors.
- On SIGINT or SIGTERM: write what is queued, finish the file and metadata.yaml, print the
  count per topic. Killed outright, at most the last chunk interval is lost and
  ``recover_bag`` finishes the file.
"""
from __future__ import annotations

from dataclasses import dataclass
import importlib
import signal
import sys
from typing import Any, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from validation_pkg.errors import RecorderError, ValidationError
from validation_pkg.node_parameters import warn_unknown_parameters
from validation_pkg.recorder import (
    adapt_qos_to_offers, DEFAULT_TOPICS, qos_dict_from_profile, Recording, RecordingSummary)

DEPTH_RANGE = (1, 100000)
DISCOVERY_RANGE_S = (0.05, 10.0)
DIAGNOSTICS_RANGE_S = (0.1, 60.0)
CHUNK_INTERVAL_RANGE_S = (0.05, 10.0)
CHUNK_SIZE_RANGE_MB = (0.01, 1024.0)
LEVEL_RANGE = (1, 22)
QUEUE_MESSAGES_RANGE = (1, 10_000_000)
QUEUE_MB_RANGE = (1.0, 65536.0)
COMPRESSIONS = ('zstd', 'none')


@dataclass(frozen=True)
class RecorderNodeConfig:
    """Parameters of the recorder node, read once at start-up."""

    output: str = ''
    topics: Tuple[str, ...] = DEFAULT_TOPICS
    qos_depth: int = 1000
    discovery_period_s: float = 0.25
    diagnostics_period_s: float = 1.0
    chunk_interval_s: float = 0.5
    chunk_size_mb: float = 4.0
    compression: str = 'zstd'
    # 2, not 1: on rendered frames zstd 2 is 2.2x faster than 1 and 3x smaller (docs)
    compression_level: int = 2
    max_queue_messages: int = 10000
    max_queue_mb: float = 512.0

    def validate(self) -> None:
        """Raise RecorderError naming the first bad parameter, its value and what is allowed."""
        if not self.output:
            raise RecorderError("parameter output='' must name the bag directory to create")
        for name, lo, hi in (
                ('qos_depth', *DEPTH_RANGE), ('discovery_period_s', *DISCOVERY_RANGE_S),
                ('diagnostics_period_s', *DIAGNOSTICS_RANGE_S),
                ('chunk_interval_s', *CHUNK_INTERVAL_RANGE_S),
                ('chunk_size_mb', *CHUNK_SIZE_RANGE_MB),
                ('compression_level', *LEVEL_RANGE),
                ('max_queue_messages', *QUEUE_MESSAGES_RANGE),
                ('max_queue_mb', *QUEUE_MB_RANGE)):
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise RecorderError(f'parameter {name}={value!r} is out of range [{lo}, {hi}]')
        if self.compression not in COMPRESSIONS:
            raise RecorderError(f'parameter compression={self.compression!r} is not one of '
                                f'{", ".join(COMPRESSIONS)}')
        if not self.topics:
            raise RecorderError('parameter topics=[] must list at least one topic')
        for topic in self.topics:
            if not topic.startswith('/') or ' ' in topic or topic.endswith('/'):
                raise RecorderError(f'parameter topics: {topic!r} is not an absolute topic name')
        if len(set(self.topics)) != len(self.topics):
            raise RecorderError(f'parameter topics lists a topic twice: {list(self.topics)}')


def _descriptor(description: str, kind: int, int_range: Optional[Tuple[int, int]] = None,
                float_range: Optional[Tuple[float, float]] = None) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, type=kind)
    if int_range is not None:
        descriptor.integer_range = [IntegerRange(from_value=int_range[0],
                                                 to_value=int_range[1], step=1)]
    if float_range is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float_range[0], to_value=float_range[1], step=0.0)]
    return descriptor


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

    def __init__(self) -> None:
        super().__init__('recorder_node')
        self.config = self._read_config()
        self.config.validate()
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
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(c.discovery_period_s, self._poll_graph)
        self.create_timer(c.diagnostics_period_s, self._publish_diagnostics)
        self.get_logger().info(f'recording {len(c.topics)} topics to {c.output}')
        self._poll_graph()

    def _read_config(self) -> RecorderNodeConfig:
        d = RecorderNodeConfig()
        string, integer, double = (ParameterType.PARAMETER_STRING,
                                   ParameterType.PARAMETER_INTEGER,
                                   ParameterType.PARAMETER_DOUBLE)
        declare = self.declare_parameter
        declare('output', d.output, _descriptor(
            'bag directory to create (rosbag2 layout); an existing one is never overwritten',
            string))
        declare('topics', list(d.topics), _descriptor(
            'topics to record (absolute names); recorded as soon as a publisher appears',
            ParameterType.PARAMETER_STRING_ARRAY))
        declare('qos_depth', d.qos_depth, _descriptor(
            'history depth of the recording subscriptions', integer, DEPTH_RANGE))
        declare('discovery_period_s', d.discovery_period_s, _descriptor(
            'period of the graph poll that finds new topics and publishers (s)', double,
            float_range=DISCOVERY_RANGE_S))
        declare('diagnostics_period_s', d.diagnostics_period_s, _descriptor(
            'period of the /diagnostics status (s)', double, float_range=DIAGNOSTICS_RANGE_S))
        declare('chunk_interval_s', d.chunk_interval_s, _descriptor(
            'close and write a chunk at least this often: the most a kill can lose (s)',
            double, float_range=CHUNK_INTERVAL_RANGE_S))
        declare('chunk_size_mb', d.chunk_size_mb, _descriptor(
            'close a chunk when its uncompressed size exceeds this (MiB)', double,
            float_range=CHUNK_SIZE_RANGE_MB))
        declare('compression', d.compression, _descriptor(
            'chunk compression: zstd or none', string))
        declare('compression_level', d.compression_level, _descriptor(
            'zstd level (2: fastest on rendered frames; 1 on noisy camera images)', integer, LEVEL_RANGE))
        declare('max_queue_messages', d.max_queue_messages, _descriptor(
            'messages waiting for the writer thread beyond which new ones are dropped',
            integer, QUEUE_MESSAGES_RANGE))
        declare('max_queue_mb', d.max_queue_mb, _descriptor(
            'bytes waiting for the writer thread beyond which new ones are dropped (MiB)',
            double, float_range=QUEUE_MB_RANGE))
        get = self.get_parameter
        return RecorderNodeConfig(
            output=str(get('output').value), topics=tuple(get('topics').value or ()),
            qos_depth=int(get('qos_depth').value),
            discovery_period_s=float(get('discovery_period_s').value),
            diagnostics_period_s=float(get('diagnostics_period_s').value),
            chunk_interval_s=float(get('chunk_interval_s').value),
            chunk_size_mb=float(get('chunk_size_mb').value),
            compression=str(get('compression').value),
            compression_level=int(get('compression_level').value),
            max_queue_messages=int(get('max_queue_messages').value),
            max_queue_mb=float(get('max_queue_mb').value))

    # -- discovery ---------------------------------------------------------------------------

    def _poll_graph(self) -> None:
        for topic in self.config.topics:
            try:
                infos = self.get_publishers_info_by_topic(topic)
            except Exception as exc:   # the graph query itself failing must not stop us
                self.get_logger().error(f'graph query for {topic} failed: {exc}',
                                        throttle_duration_sec=2.0)
                continue
            if infos:
                self._match_publishers(topic, infos)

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
            error = self.recording.error
            self.get_logger().error(
                f'message on {topic} dropped: ' + (error or 'writer queue full'),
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
        status = DiagnosticStatus(level=level, name='recorder_node: recording',
                                  message=message, hardware_id='recorder', values=values)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def finish(self) -> RecordingSummary:
        """Stop recording: write the queue, finish the bag; return the summary."""
        summary = self.recording.stop()
        for topic in self.config.topics:
            summary.written.setdefault(topic, 0)
        return summary


def _print_summary(summary: RecordingSummary, never: List[str]) -> None:
    for line in summary.lines():
        print(f'recorder_node: {line}', file=sys.stdout if summary.finished else sys.stderr)
    if never:
        print(f'recorder_node: never published: {" ".join(never)}')
    sys.stdout.flush()
    if summary.error:
        print(f'recorder_node: error: {summary.error}', file=sys.stderr)


def main(args: Optional[List[str]] = None) -> None:
    """Run the recorder node until SIGINT or SIGTERM, then finish the bag."""
    rclpy.init(args=args)
    node = None
    summary = None
    try:
        node = RecorderNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValidationError, ParameterException) as exc:
        # Start-up failures (bad parameter, existing bag): one message, exit code 1.
        print(f'recorder_node: {exc}', file=sys.stderr)
        raise SystemExit(1)
    except Exception:
        # A signal shut the context down while the executor was between waits: rclpy then
        # raises RCLError ('context is not valid') instead of ExternalShutdownException.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            # A second signal must not interrupt finishing the file.
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            summary = node.finish()
            never = [t for t in node.config.topics if t not in node._subscribed]
            _print_summary(summary, never)
            node.destroy_node()
        rclpy.try_shutdown()
    if summary is not None and (not summary.finished or summary.error):
        raise SystemExit(1)


if __name__ == '__main__':
    main()
