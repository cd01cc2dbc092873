"""Per-stage wall-clock timings of one scan, with the kernels' loading kept apart.

The first scan a process filters loads each numba kernel from its cache (or compiles it):
hundreds of milliseconds that belong to no stage. Time spent under numba's compiler lock,
which both take, is counted as ``warm_up``, and each stage's figure is its own work.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

from numba.core import event as numba_event

#: The key of the time spent loading or compiling kernels, over all stages.
WARM_UP = "warm_up"


class Timer:
    """Milliseconds per named stage; a stage entered twice adds up.

    The compiler lock is process-wide: a kernel loaded by another thread while a stage runs
    is counted as this stage's warm-up too (only during the first scans of a process).
    """

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        loading = numba_event.TimingListener()  # type: ignore[no-untyped-call]
        with numba_event.install_listener("numba:compiler_lock", loading):
            t0 = time.perf_counter()
            yield
            wall = (time.perf_counter() - t0) * 1e3
        jit = loading.duration * 1e3 if loading.done else 0.0
        self.ms[name] = self.ms.get(name, 0.0) + wall - jit
        if jit > 0:
            self.ms[WARM_UP] = self.ms.get(WARM_UP, 0.0) + jit
