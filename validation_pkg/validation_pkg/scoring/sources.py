"""
Is each scored topic from one source? Stamps in receive order say when it is not.

One tracker and one kinematics node publish their poses in stamp order (each handles its
input in order, and DDS delivers one publisher's samples in order), so in a recording of one
pipeline the header stamps of each pose topic never go backwards and never repeat. Two
pipelines in one ROS domain interleave two timelines on the same topics: stamps go back and
forth. Such a score compares poses of different runs, so it is marked invalid.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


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
