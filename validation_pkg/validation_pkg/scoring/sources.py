"""
Is each scored topic from one source? Its publishers and its stamps say when it is not.

- Publishers: the recorder writes who publishes each topic into the bag
  (`validation_pkg.recording.publishers`). Two publishers (two endpoint GIDs) on a scored
  topic at once are two sources, unless they are one node being replaced: the same node
  name, and the pair lasts less than `REPLACEMENT_WINDOW_NS` (a node killed with SIGKILL
  stays in the graph until its DDS lease ends, 20 s by default with Fast DDS, 18.6 s
  measured, while its respawned successor already publishes). A bag written by another tool
  has no such records and gives no warning.
- Stamps: one tracker and one kinematics node publish their poses in stamp order (each
  handles its input in order, and DDS delivers one publisher's samples in order), so in a
  recording of one pipeline the header stamps of each pose topic never go backwards and never
  repeat. Two pipelines in one ROS domain interleave two timelines on the same topics: stamps
  go back and forth.

Such a score compares poses of different runs, so it is marked invalid.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

from bag_pkg.errors import BagError
from bag_pkg.reader import BagReader
import numpy as np
from numpy.typing import NDArray
from validation_pkg.recording.publishers import (is_unknown_node, parse_publisher_records,
                                                 PUBLISHERS_RECORD, PublisherSample)

# A pair of publishers of one node name shorter than this is a node replaced, not two sources.
REPLACEMENT_WINDOW_NS = 25 * 10**9


def stamp_order_problem(topic: str, t_ns: NDArray[np.int64]) -> str | None:
    """Return why a topic's stamps (in receive order) look like two sources, else None."""
    if t_ns.size < 2:
        return None
    steps = np.diff(np.asarray(t_ns, dtype=np.int64))
    backwards = int(np.count_nonzero(steps < 0))
    if backwards == 0:
        return None
    return (f'SCORE INVALID: {topic} has stamps going backwards {backwards} times in '
            f'{t_ns.size} messages: more than one source publishes it (another pipeline in '
            'the same ROS domain?)')


def mixed_source_warnings(series: dict[str, NDArray[np.int64]]) -> list[str]:
    """Return the loud warnings of every topic whose stamps go backwards."""
    found = (stamp_order_problem(topic, t_ns) for topic, t_ns in series.items())
    return [w for w in found if w]


def two_publisher_problem(topic: str, samples: list[PublisherSample], end_ns: int) -> str | None:
    """
    Return why a topic's recorded publishers are two sources, else None.

    :param samples: the topic's samples in time order.
    :param end_ns: the end of the recording (log time), for a pair still there at the end.
    """
    # A new endpoint's node may not be known yet (rmw's placeholder name, seen in
    # recordings): its name is the one a later sample gives its GID, and while there is none
    # it counts as any name, so that a restarted node sampled that early is still a
    # replacement (a second source lasts longer than the window all the same).
    names = {p.gid: p.node for s in samples for p in s.publishers if not is_unknown_node(p.node)}
    for i, sample in enumerate(samples):
        if len(sample.publishers) < 2:
            continue
        until_ns = next((s.t_ns for s in samples[i + 1:] if len(s.publishers) < 2),
                        max(end_ns, samples[-1].t_ns))
        nodes = [names.get(p.gid, p.node) for p in sample.publishers]
        same_node = len({n for n in nodes if not is_unknown_node(n)}) <= 1
        if same_node and until_ns - sample.t_ns < REPLACEMENT_WINDOW_NS:
            continue   # a node restarted while the killed one was still in the graph
        described = ', '.join(f'{n} (gid {p.gid[:16]})'
                              for n, p in sorted(zip(nodes, sample.publishers)))
        return (f'SCORE INVALID: {topic} has {len(sample.publishers)} publishers: {described}: '
                'more than one source publishes it (another pipeline or node in the same ROS '
                'domain?)')
    return None


def publisher_warnings(bag: str | Path, topics: Iterable[str], end_ns: int) -> list[str]:
    """
    Return the loud warnings of every scored topic with two publishers in the recording.

    A bag without the recorder's ``publishers`` records (another tool's) gives none.
    """
    try:
        with BagReader(bag) as reader:
            records = reader.metadata_records(PUBLISHERS_RECORD)
    except BagError:
        return []   # the scorer reports an unreadable bag itself
    by_topic = parse_publisher_records(records)
    found = (two_publisher_problem(topic, by_topic[topic], end_ns)
             for topic in dict.fromkeys(topics) if topic in by_topic)
    return [w for w in found if w]
