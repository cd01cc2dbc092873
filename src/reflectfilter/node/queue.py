"""A bounded queue that drops its oldest item when full, so the producer never waits; the
pairing of a dual-return lidar's two clouds; the count of messages lost before the node.

The driver's callback puts; the filter thread gets. When the filter is slower than the
sensor the oldest waiting scan is dropped (the newest one is what the mapping wants) and the
drop is counted. Memory is bounded by ``maxsize`` items.

>>> q = DropOldestQueue[int](2)
>>> [q.put(i) for i in range(4)]
[None, None, 0, 1]
>>> q.drops, q.get(timeout=0), q.get(timeout=0), q.get(timeout=0)
(2, 2, 3, None)
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any, Generic, TypeVar

from reflectfilter.errors import ConfigError

__all__ = ["DropOldestQueue", "Pairer", "SeqGaps"]

T = TypeVar("T")


class DropOldestQueue(Generic[T]):
    """Thread-safe FIFO of at most ``maxsize`` items; :meth:`put` never blocks."""

    def __init__(self, maxsize: int) -> None:
        if maxsize < 1:
            raise ConfigError(f"queue size must be at least 1, got {maxsize}")
        self.maxsize = maxsize
        self._items: deque[T] = deque()
        self._cond = threading.Condition(threading.Lock())
        self._closed = False
        self.puts = 0
        self.drops = 0
        self.gets = 0

    def put(self, item: T) -> T | None:
        """Add ``item``; returns the item dropped to make room (counted), if any."""
        with self._cond:
            dropped: T | None = None
            if len(self._items) >= self.maxsize:
                dropped = self._items.popleft()
                self.drops += 1
            self._items.append(item)
            self.puts += 1
            self._cond.notify()
            return dropped

    def get(self, timeout: float | None = None) -> T | None:
        """The oldest item, waiting up to ``timeout`` s (None: until one comes or the queue
        is closed); None when there is none."""
        with self._cond:
            if not self._items and not self._closed and (timeout is None or timeout > 0):
                self._cond.wait_for(lambda: bool(self._items) or self._closed, timeout)
            if not self._items:
                return None
            self.gets += 1
            return self._items.popleft()

    def close(self) -> None:
        """Wake every waiting :meth:`get`; items still queued can be taken."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)


class Pairer:
    """The two returns' clouds of one scan, matched by header stamp (within 1 ms)."""

    def __init__(self, first: str, second: str, keep: int = 8, tolerance_ns: int = 1_000_000):
        self.first, self.second = first, second
        self.waiting: dict[str, deque[tuple[int, Any]]] = {first: deque(), second: deque()}
        self.keep, self.tolerance_ns = keep, tolerance_ns
        self.unpaired = 0
        self._lock = threading.Lock()

    def add(self, topic: str, stamp: int, msg: Any) -> tuple[Any, Any] | None:
        with self._lock:
            other = self.waiting[self.second if topic == self.first else self.first]
            while other and other[0][0] < stamp - self.tolerance_ns:
                other.popleft()
                self.unpaired += 1
            if other and abs(other[0][0] - stamp) <= self.tolerance_ns:
                _, partner = other.popleft()
                return (msg, partner) if topic == self.first else (partner, msg)
            mine = self.waiting[topic]
            mine.append((stamp, msg))
            if len(mine) > self.keep:
                mine.popleft()
                self.unpaired += 1
            return None


class SeqGaps:
    """Messages lost before the node's callback (transport, rospy's own queue), from the gaps
    in the header ``seq`` that ROS 1 publishers number their messages with."""

    def __init__(self) -> None:
        self.last: dict[str, int] = {}
        self.lost = 0
        self._lock = threading.Lock()

    def see(self, topic: str, header: Any) -> None:
        seq = int(getattr(header, "seq", 0))
        with self._lock:
            last = self.last.get(topic)
            if last is not None and seq > last + 1:
                self.lost += seq - last - 1
            self.last[topic] = seq
