"""The node's memory as its allocator counts it, for ``/diagnostics``.

A process's resident size keeps the pages its allocator has taken and not given back: it
climbs in steps of tens of megabytes while the allocator's pools grow to their working
size, at moments that depend on the order of allocations, and then stays. The bytes the
allocator has handed out and not had back (glibc's ``mallinfo2``: in-use chunks plus
mapped blocks, over all arenas) are what the node holds: a queue that kept its clouds
shows in them at once. Python's small objects live in pools of their own and are not
counted; clouds, arrays and message buffers are. Without glibc the figure is absent.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from collections.abc import Callable
from functools import cache

__all__ = ["heap_in_use"]


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena",
            "ordblks",
            "smblks",
            "hblks",
            "hblkhd",
            "usmblks",
            "fsmblks",
            "uordblks",
            "fordblks",
            "keepcost",
        )
    ]


@cache
def _mallinfo2() -> Callable[[], _MallInfo2] | None:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        fn = ctypes.CDLL(name).mallinfo2  # glibc >= 2.33
    except (OSError, AttributeError):
        return None
    fn.restype = _MallInfo2
    fn.argtypes = []
    return fn


def heap_in_use() -> int | None:
    """Bytes the C allocator has handed out and not had back (None without glibc)."""
    fn = _mallinfo2()
    if fn is None:
        return None
    info = fn()
    return int(info.uordblks + info.hblkhd)
