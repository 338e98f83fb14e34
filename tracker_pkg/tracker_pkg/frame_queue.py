"""
A bounded drop-oldest frame queue between the subscription callback and the tracking worker.

The callback puts the newest frame; the worker takes the oldest waiting one. When the queue is
full, a put drops the oldest waiting frame and counts it, so the queue never grows: a short
stall (a few frame periods on a busy machine) costs no frame, and under sustained overload
the tracker keeps up with the newest images and says how many it skipped.
"""
from __future__ import annotations

from collections import deque
import threading
from typing import Generic, TypeVar

T = TypeVar('T')


class FrameQueue(Generic[T]):
    """Hold at most `capacity` items; put() into a full queue drops (and counts) the oldest."""

    def __init__(self, capacity: int = 1) -> None:
        if capacity < 1:
            raise ValueError(f'capacity must be at least 1, got {capacity}')
        self._cond = threading.Condition()
        self._items: deque[T] = deque()
        self._capacity = capacity
        self._closed = False
        self.dropped = 0
        self.put_count = 0

    @property
    def capacity(self) -> int:
        """Return how many items the queue holds at most."""
        return self._capacity

    def __len__(self) -> int:
        """Return how many items wait."""
        with self._cond:
            return len(self._items)

    def put(self, item: T) -> bool:
        """Store item; return True when the oldest waiting item was dropped for it."""
        with self._cond:
            dropped = len(self._items) >= self._capacity
            if dropped:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self.put_count += 1
            self._cond.notify()
            return dropped

    def take(self, timeout_s: float | None = None) -> T | None:
        """Wait for an item and return the oldest; None on timeout or when closed."""
        with self._cond:
            if not self._items and not self._closed:
                self._cond.wait(timeout_s)
            if not self._items:
                return None
            return self._items.popleft()

    def close(self) -> None:
        """Wake the waiting worker for good."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        """Return True once close() was called."""
        return self._closed
