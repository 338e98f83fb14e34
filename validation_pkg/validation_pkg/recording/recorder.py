"""
The recorder's logic, without ROS: a bounded queue in front of a BagWriter thread.

Also the counters, and rosbag2's rules for the QoS of a recording subscription.

`Recording.submit` is what a subscription callback calls: it never blocks and never raises; a
message that does not fit into the queue (or comes after a write failure) is counted as dropped.
The writer thread writes, closes chunks by age (`BagWriter.flush_due`) while idle, and on
`stop()` drains the queue and finishes the bag (summary and metadata.yaml).
"""
from collections import deque
from dataclasses import dataclass, field
import threading
from typing import Any, Deque, Dict, List, Optional, Sequence, Tuple

from bag_pkg.errors import BagError
from bag_pkg.qos import qos_profile, QosDict
from bag_pkg.writer import BagWriter
from common_pkg import contract
from validation_pkg.errors import RecorderError
from validation_pkg.recording.publishers import Publisher, publisher_record, PUBLISHERS_RECORD

# The recorded set of the contract (DESIGN.md, "Recordings"); the overlay only when asked.
# What is recorded by default: the contract's recorded set (the YAML config lists it too).
DEFAULT_TOPICS = tuple(contract.RECORDED_TOPICS)


@dataclass
class TopicCounters:
    """Per-topic counts since the start of the recording."""

    received: int = 0
    received_bytes: int = 0
    dropped: int = 0
    # Messages that never reached the recorder: gaps in the publication sequence numbers of a
    # topic's only publisher (best-effort losses in DDS, or a reliable keep-last overflow).
    lost_in_transport: int = 0
    last_sequence: int = 0
    publishers: int = 0


@dataclass(frozen=True)
class RecordingStats:
    """A snapshot of a recording, for /diagnostics and the final report."""

    topics: Dict[str, TopicCounters]
    written: Dict[str, int]
    written_bytes: Dict[str, int]
    queued_messages: int
    queued_bytes: int
    file_bytes: int
    error: Optional[str]

    @property
    def dropped(self) -> int:
        """Messages received but not recorded (queue full, or after a write failure)."""
        return sum(c.dropped for c in self.topics.values())

    @property
    def lost_in_transport(self) -> int:
        """Messages published but never received (sequence gaps)."""
        return sum(c.lost_in_transport for c in self.topics.values())


@dataclass
class RecordingSummary:
    """What a finished recording holds."""

    bag_dir: str
    written: Dict[str, int] = field(default_factory=dict)
    dropped: Dict[str, int] = field(default_factory=dict)
    lost_in_transport: Dict[str, int] = field(default_factory=dict)
    error: Optional[str] = None
    finished: bool = False

    def lines(self) -> List[str]:
        """Return the per-topic report printed when the recorder stops."""
        head = (f'recorded {sum(self.written.values())} messages to {self.bag_dir}'
                if self.finished else f'recording {self.bag_dir} is NOT finished')
        out = [head]
        width = max((len(t) for t in self.written), default=0)
        for topic, count in self.written.items():
            dropped = self.dropped.get(topic, 0)
            lost = self.lost_in_transport.get(topic, 0)
            note = f'  (dropped {dropped}, lost in transport {lost})' if dropped or lost else ''
            out.append(f'  {topic:<{width}}  {count:>8}{note}')
        out.append(f'dropped {sum(self.dropped.values())} messages in the recorder (writer '
                   f'queue full or write failure); lost in transport before the recorder '
                   f'{sum(self.lost_in_transport.values())} (gaps in publication sequence '
                   'numbers of single-publisher topics)')
        return out


def adapt_qos_to_offers(offers: Sequence[QosDict]) -> Tuple[str, str]:
    """
    Return (reliability, durability) for a subscription that connects to every publisher.

    rosbag2's rule: reliable only when every publisher offers reliable, else best effort;
    transient local only when every publisher offers it, else volatile.
    """
    if not offers:
        return 'reliable', 'volatile'
    reliable = all(o.get('reliability') == 'reliable' for o in offers)
    latched = all(o.get('durability') == 'transient_local' for o in offers)
    return ('reliable' if reliable else 'best_effort',
            'transient_local' if latched else 'volatile')


def _policy_name(policy: Any) -> str:
    name = getattr(policy, 'name', str(policy))
    return str(name).lower()


def _duration_ns(duration: Any) -> Optional[int]:
    ns = getattr(duration, 'nanoseconds', duration)
    return int(ns) if isinstance(ns, (int, float)) else None


def qos_dict_from_profile(profile: Any) -> QosDict:
    """Convert an rclpy QoSProfile (duck-typed: no rclpy import here) to a bag_pkg dict."""
    known = {'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
             'reliability': ('system_default', 'reliable', 'best_effort', 'unknown',
                             'best_available'),
             'durability': ('system_default', 'transient_local', 'volatile', 'unknown',
                            'best_available'),
             'liveliness': ('system_default', 'automatic', 'manual_by_topic', 'unknown',
                            'best_available')}
    names = {}
    for key, allowed in known.items():
        name = _policy_name(getattr(profile, key, 'unknown'))
        names[key] = name if name in allowed else 'unknown'

    def duration(attr: str) -> Optional[int]:
        ns = _duration_ns(getattr(profile, attr, None))
        return None if ns is None or ns >= 2**63 - 1 else ns

    return qos_profile(
        reliability=names['reliability'], durability=names['durability'],
        history=names['history'], depth=int(getattr(profile, 'depth', 0) or 0),
        deadline_ns=duration('deadline'), lifespan_ns=duration('lifespan'),
        liveliness=names['liveliness'],
        liveliness_lease_duration_ns=duration('liveliness_lease_duration'),
        avoid_ros_namespace_conventions=bool(
            getattr(profile, 'avoid_ros_namespace_conventions', False)))


class Recording:
    """
    A bag being recorded: thread-safe submit, one writer thread.

    :param bag_dir: the bag directory to create (BagExistsError if it exists)
    :param max_queue_messages: messages waiting for the writer beyond this are dropped
    :param max_queue_bytes: bytes waiting for the writer beyond this are dropped
    :param writer_args: passed to BagWriter (compression, chunk sizes, ...)
    """

    def __init__(self, bag_dir: str, max_queue_messages: int = 10000,
                 max_queue_bytes: int = 512 * 2**20, **writer_args: Any):
        try:
            self._writer = BagWriter(bag_dir, **writer_args)
        except BagError as err:
            raise RecorderError(str(err)) from None
        self.bag_dir = str(bag_dir)
        self._max_messages = int(max_queue_messages)
        self._max_bytes = int(max_queue_bytes)
        self._queue: Deque[tuple] = deque()
        self._queued_bytes = 0
        self._cond = threading.Condition()
        self._counters: Dict[str, TopicCounters] = {}
        self._error: Optional[str] = None
        self._stopping = False
        self._summary: Optional[RecordingSummary] = None
        self._thread = threading.Thread(target=self._run, name='bag-writer', daemon=True)
        self._thread.start()

    def add_topic(self, topic: str, msg_type: str, offered_qos_profiles: Sequence[QosDict],
                  ) -> None:
        """Declare a topic; its channel is written at once (before any of its messages)."""
        # Not under the queue's lock: the writer may be busy with a chunk, and submit() must
        # not wait for it. The channel record goes to the file now, before any message of the
        # topic can be queued (MCAP needs it only before the topic's own messages).
        try:
            self._writer.add_topic(topic, msg_type, offered_qos_profiles)
        except BagError as err:
            raise RecorderError(f'cannot record {topic}: {err}') from None
        with self._cond:
            self._counters.setdefault(topic, TopicCounters())

    def note_publishers(self, topic: str, count: int) -> None:
        """Tell how many publishers a topic has (sequence gaps count only with one)."""
        with self._cond:
            counters = self._counters.setdefault(topic, TopicCounters())
            if count != counters.publishers:
                counters.last_sequence = 0   # another writer: its numbers start afresh
            counters.publishers = count

    def record_publishers(self, topic: str, t_ns: int, publishers: Sequence[Publisher]) -> None:
        """
        Write who publishes a topic now into the bag (a ``publishers`` metadata record).

        A write error stops the recording as a message's would; after one, nothing is written.
        """
        if self._error is None and not self._stopping:
            self._guarded(self._writer.add_metadata, PUBLISHERS_RECORD,
                          publisher_record(topic, t_ns, publishers))

    def submit(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int,
               sequence: int = 0) -> bool:
        """
        Queue one message for writing; False (and counted as dropped) when it cannot be.

        :param sequence: the publisher's sequence number of the message (0: unknown)
        """
        size = len(data)
        with self._cond:
            counters = self._counters.setdefault(topic, TopicCounters())
            counters.received += 1
            counters.received_bytes += size
            if counters.publishers == 1 and sequence > 0:
                if counters.last_sequence and sequence > counters.last_sequence + 1:
                    counters.lost_in_transport += sequence - counters.last_sequence - 1
                counters.last_sequence = sequence   # smaller: a restarted publisher
            if (self._stopping or self._error is not None
                    or len(self._queue) >= self._max_messages
                    or (self._queue and self._queued_bytes + size > self._max_bytes)):
                counters.dropped += 1
                return False
            self._queue.append((topic, data, log_time_ns, publish_time_ns, sequence))
            self._queued_bytes += size
            self._cond.notify()
        return True

    def stats(self) -> RecordingStats:
        """Return a snapshot of the counters."""
        written = self._writer.topic_stats
        with self._cond:
            topics = {t: TopicCounters(c.received, c.received_bytes, c.dropped,
                                       c.lost_in_transport, c.last_sequence, c.publishers)
                      for t, c in self._counters.items()}
            return RecordingStats(
                topics=topics, written={t: s.messages for t, s in written.items()},
                written_bytes={t: s.bytes for t, s in written.items()},
                queued_messages=len(self._queue), queued_bytes=self._queued_bytes,
                file_bytes=self._writer.bytes_written, error=self._error)

    @property
    def error(self) -> Optional[str]:
        """Return the write failure that stopped the recording, if any."""
        return self._error

    def stop(self, timeout_s: float = 60.0) -> RecordingSummary:
        """Write what is queued, finish the bag and return the summary; idempotent."""
        with self._cond:
            self._stopping = True
            self._cond.notify()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            self._error = self._error or f'writer thread did not finish in {timeout_s} s'
        if self._summary is None:
            finished = False
            try:
                self._writer.close()
                finished = True
            except (BagError, OSError) as err:
                self._error = self._error or (str(err) if isinstance(err, BagError) else
                                              f'closing {self.bag_dir} failed: '
                                              f'{err.strerror or err}')
            stats = self.stats()
            self._summary = RecordingSummary(
                bag_dir=self.bag_dir, written=dict(stats.written),
                # Received but not in the file: queue overflow, or lost with a failed chunk.
                dropped={t: max(0, c.received - stats.written.get(t, 0))
                         for t, c in stats.topics.items()},
                lost_in_transport={t: c.lost_in_transport for t, c in stats.topics.items()},
                error=self._error, finished=finished)
        return self._summary

    def _run(self) -> None:
        while True:
            with self._cond:
                if not self._queue and not self._stopping:
                    self._cond.wait(0.1)
                if not self._queue:
                    if self._stopping:
                        return
                    item = None
                else:
                    item = self._queue.popleft()
                    self._queued_bytes -= len(item[1])
            if item is None:
                # Close chunks by age even when nothing arrives: a write that fails here is a
                # write failure like any other.
                self._guarded(self._writer.flush_due)
                continue
            if self._error is not None:
                self._count_dropped(item[0])
                continue
            if not self._guarded(self._writer.write, *item):
                self._count_dropped(item[0])

    def _guarded(self, action: Any, *args: Any) -> bool:
        """Run a writer call; on a write error stop the recording and return False."""
        try:
            action(*args)
            return True
        except (BagError, OSError) as err:
            self._fail(str(err) if isinstance(err, BagError) else
                       f'writing {self.bag_dir} failed: {err.strerror or err}')
            return False
        except Exception as err:  # noqa: BLE001 - the writer thread must never die silently
            self._fail(f'writing {self.bag_dir} failed: {type(err).__name__}: {err}')
            return False

    def _fail(self, reason: str) -> None:
        """Record the first write error and drop what is queued: nothing more is kept."""
        with self._cond:
            self._error = self._error or reason
            for topic, *_rest in self._queue:
                self._counters.setdefault(topic, TopicCounters()).dropped += 1
            self._queue.clear()
            self._queued_bytes = 0

    def _count_dropped(self, topic: str) -> None:
        with self._cond:
            self._counters.setdefault(topic, TopicCounters()).dropped += 1
