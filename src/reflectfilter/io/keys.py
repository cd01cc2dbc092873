"""Where a scan came from: the key every scan source yields beside its scan."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

__all__ = ["K", "ScanKey"]

#: The key type of a scan source (a :class:`ScanKey`, or a user's own).
K = TypeVar("K")


@dataclass(frozen=True, slots=True)
class ScanKey:
    """Where a scan came from: its file, its number in that file, and for bags the topic and
    header stamp (ns)."""

    source: str
    index: int = 0
    topic: str | None = None
    stamp_ns: int | None = None

    def __str__(self) -> str:
        if self.topic is None:
            return self.source
        stamp = "" if self.stamp_ns is None else f"@{self.stamp_ns / 1e9:.6f}"
        return f"{self.source}:{self.topic}{stamp}"
