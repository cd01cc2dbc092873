"""Per-stage wall-clock timings and peak memory of one scan, with the kernels' loading kept
apart.

The first scan a process filters loads each numba kernel from its cache (or compiles it):
hundreds of milliseconds that belong to no stage. Time spent under numba's compiler lock,
which both take, is counted as ``warm_up``, and each stage's figure is its own work.

The peak memory of a stage is the process's resident set high-water mark (``VmHWM``) over
the stage: the kernel's mark is reset to the current resident set when the stage starts
(``/proc/self/clear_refs``, value 5) and read when it ends (``getrusage``, whose
``ru_maxrss`` is that mark). That costs a few microseconds per stage (reading
``/proc/self/status`` instead took 0.1-0.3 ms in a process with numba's threads) and sees
every allocation (numpy, numba, native libraries), unlike tracemalloc, which is slow and
sees Python's allocations only. Where the mark cannot be
reset (not Linux, or a kernel that refuses), a stage's peak is known only when the
process's mark rose during it; otherwise it is left out. The mark belongs to the process:
two scans filtered in threads of one process at once see each other's memory.

Resetting the mark lowers what the kernel reports as the process's peak at its exit
(``/usr/bin/time``, ``wait4``) to the peak since the last stage began, so the timer keeps
the larger figure itself: ``process`` is the process's peak from its start to the end of the
last stage (the reading of the scan included).

>>> timer = Timer()
>>> with timer.stage("a"):
...     _ = bytearray(1 << 20)
>>> list(timer.ms), sorted(timer.memory_mb), timer.memory_mb["process"] >= timer.memory_mb["a"]
(['a'], ['a', 'process'], True)
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

from numba.core import event as numba_event

#: The key of the time spent loading or compiling kernels, over all stages.
WARM_UP = "warm_up"

_CLEAR_REFS = "/proc/self/clear_refs"


def high_water_mb() -> float | None:
    """The process's resident set high-water mark (MB), None where unknown.

    On Linux ``ru_maxrss`` (kB) is the larger of the mark and that of the image the process
    replaced at exec (a shell's few MB), so it follows the mark's reset.
    """
    if not sys.platform.startswith("linux"):
        return None
    import resource  # POSIX only

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def reset_high_water() -> bool:
    """Reset the process's resident set high-water mark to its current resident set."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        with open(_CLEAR_REFS, "w", encoding="ascii") as f:
            f.write("5")
    except OSError:
        return False
    return True


class Timer:
    """Milliseconds and peak resident memory (MB) per named stage; a stage entered twice
    adds up its times and keeps the larger peak.

    The compiler lock is process-wide: a kernel loaded by another thread while a stage runs
    is counted as this stage's warm-up too (only during the first scans of a process).
    """

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}
        #: Peak resident set per stage, and ``process``: the process's peak so far (MB).
        self.memory_mb: dict[str, float] = {}

    def _note_process(self, mark: float | None) -> None:
        if mark is not None:
            self.memory_mb["process"] = max(self.memory_mb.get("process", 0.0), mark)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        before = high_water_mb()
        self._note_process(before)  # the peak before the reset, which would be lost
        reset = before is not None and reset_high_water()
        loading = numba_event.TimingListener()  # type: ignore[no-untyped-call]
        with numba_event.install_listener("numba:compiler_lock", loading):
            t0 = time.perf_counter()
            yield
            wall = (time.perf_counter() - t0) * 1e3
        jit = loading.duration * 1e3 if loading.done else 0.0
        self.ms[name] = self.ms.get(name, 0.0) + wall - jit
        if jit > 0:
            self.ms[WARM_UP] = self.ms.get(WARM_UP, 0.0) + jit
        after = high_water_mb()
        if after is not None and before is not None and (reset or after > before):
            self.memory_mb[name] = max(self.memory_mb.get(name, 0.0), after)
        self._note_process(after)
