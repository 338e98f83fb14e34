"""
Stamps: integer nanoseconds (``t_ns``) <-> ``builtin_interfaces/Time``; the one place for it.

Works on any object with ``sec`` and ``nanosec`` (a message's ``header.stamp``, a Clock
message's ``clock``), so pure code can use it without a ROS message in hand.
"""
from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp: Any) -> int:
    """Return the integer nanoseconds of a ``builtin_interfaces/Time``-like stamp."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def header_ns(msg: Any) -> int:
    """Return the integer nanoseconds of a stamped message's ``header.stamp``."""
    return stamp_to_ns(msg.header.stamp)


def ns_to_stamp(t_ns: int) -> Time:
    """Return the ``builtin_interfaces/Time`` of integer nanoseconds (``t_ns >= 0``)."""
    t_ns = int(t_ns)
    return Time(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)


def ns_to_s(t_ns: int) -> float:
    """Return seconds as a float (for display and rates, never for matching)."""
    return t_ns / NS_PER_S
