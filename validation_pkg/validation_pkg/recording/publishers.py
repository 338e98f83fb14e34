"""
Who publishes each recorded topic: the recorder's ``publishers`` records in the bag.

The recorder samples the ROS graph (``get_publishers_info_by_topic``) when it starts, at every
discovery poll where a topic's publishers changed, and when it stops, and writes each sample
as an MCAP metadata record named ``publishers``: string pairs ``topic``, ``t_ns`` (the
recorder's clock, the bag's log time) and ``publishers`` (JSON, a list of ``{"node": "/ns/name",
"gid": "hex"}``). rosbag2, Foxglove and the rosbags library read only the ``rosbag2`` record
and ignore these; a bag written by another tool has none. The scorer reads them to see two
sources on one topic (`validation_pkg.scoring.sources`).
"""
from __future__ import annotations

import json
from typing import Any, Iterable, NamedTuple

PUBLISHERS_RECORD = 'publishers'
# rmw's node name for an endpoint whose participant's node list is not discovered yet.
UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'


class Publisher(NamedTuple):
    """One publisher of a topic: its node's full name and its endpoint GID (hex)."""

    node: str
    gid: str


class PublisherSample(NamedTuple):
    """The publishers of one topic at one time (log time, ns)."""

    t_ns: int
    publishers: tuple[Publisher, ...]


def is_unknown_node(node: str) -> bool:
    """Return True for the placeholder name of a node not yet discovered."""
    return node.endswith(UNKNOWN_NODE_NAME)


def node_full_name(namespace: str, name: str) -> str:
    """Return '/ns/name' from a node's namespace and name ('/name' in the root namespace)."""
    return f'{namespace.rstrip("/")}/{name}'


def publishers_from_infos(infos: Iterable[Any]) -> tuple[Publisher, ...]:
    """Return the sorted publishers of rclpy's TopicEndpointInfo list (no rclpy import)."""
    found = {Publisher(node_full_name(i.node_namespace, i.node_name), bytes(i.endpoint_gid).hex())
             for i in infos}
    return tuple(sorted(found))


def publisher_record(topic: str, t_ns: int, publishers: Iterable[Publisher]) -> dict[str, str]:
    """Return the string pairs of one ``publishers`` metadata record."""
    return {'topic': topic, 't_ns': str(int(t_ns)),
            'publishers': json.dumps([{'node': p.node, 'gid': p.gid} for p in publishers])}


def parse_publisher_records(records: Iterable[dict[str, str]]
                            ) -> dict[str, list[PublisherSample]]:
    """
    Return each topic's samples in time order; a malformed record is skipped.

    A record is malformed when a key is missing, ``t_ns`` is not an integer or
    ``publishers`` is not a JSON list of objects with string ``node`` and ``gid``.
    """
    by_topic: dict[str, list[PublisherSample]] = {}
    for record in records:
        try:
            topic = record['topic']
            t_ns = int(record['t_ns'])
            items = json.loads(record['publishers'])
            publishers = tuple(sorted(Publisher(str(item['node']), str(item['gid']))
                                      for item in items))
        except (KeyError, ValueError, TypeError):
            continue
        by_topic.setdefault(topic, []).append(PublisherSample(t_ns, publishers))
    for samples in by_topic.values():
        samples.sort(key=lambda s: s.t_ns)
    return by_topic
