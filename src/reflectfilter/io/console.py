"""Terminal feedback for long runs: progress bars and warnings on stderr.

Kept out of the library functions (they take callbacks or a progress bar) and out of the
CLI module (which stays a thin layer): :func:`bag_feedback` yields the two callbacks
:func:`reflectfilter.stream.filter_bag` takes, :func:`progress_bar` the bar
:func:`reflectfilter.batch.filter_scans` advances. A bar is drawn only on a terminal: in
logs and pipes it would be noise (and leave a blank line behind).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.progress import Progress

    from reflectfilter.io.bag import Problem

__all__ = ["bag_feedback", "progress_bar"]

#: Warnings printed one by one; past this many only the summary counts them.
MAX_WARNINGS = 20


@contextlib.contextmanager
def bag_feedback(
    label: str, enabled: bool = True
) -> Iterator[tuple[Callable[[int, int, int], None], Callable[[Problem], None]]]:
    """``(progress, on_problem)`` callbacks drawing a transient bar with scans per second
    and printing each problem (up to :data:`MAX_WARNINGS`) as a warning line on stderr."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    console = Console(stderr=True)
    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("messages, {task.fields[scans]} scans, {task.fields[rate]:.1f} scans/s"),
        console=console,
        transient=True,
        disable=not (enabled and console.is_terminal),
    )
    task = bar.add_task(label, total=None, scans=0, rate=0.0)
    t0 = time.perf_counter()
    shown = 0

    def progress(done: int, total: int, scans: int) -> None:
        rate = scans / max(time.perf_counter() - t0, 1e-9)
        bar.update(task, completed=done, total=total, scans=scans, rate=rate)

    def on_problem(problem: Problem) -> None:
        nonlocal shown
        shown += 1
        if shown <= MAX_WARNINGS:
            console.print(f"reflectfilter: warning: {problem}", markup=False, highlight=False)
        elif shown == MAX_WARNINGS + 1:
            console.print("reflectfilter: warning: more problems; the summary counts them")

    with bar:
        yield progress, on_problem


def progress_bar(enabled: bool) -> AbstractContextManager[Progress | None]:
    """A transient rich progress bar on stderr, or nothing."""
    if not enabled:
        return contextlib.nullcontext(None)
    from rich.console import Console
    from rich.progress import Progress

    console = Console(stderr=True)
    return Progress(transient=True, console=console, disable=not console.is_terminal)
