"""Many scans: one after the other, over a pool of processes, or as tasks on a Dask cluster.

Every scan is one independent task: read it, filter it, write its outputs, hand back a
one-line summary. Nothing but paths and that line travel between processes, and at most a
few tasks are in flight per worker, so memory stays that of a few scans however many the
folder holds. In a process pool each worker runs its numba kernels on
``cores // jobs`` threads, so the scans, not the threads, share the cores.

>>> from pathlib import Path
>>> list(filter_scans([], None, None))
[]
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError, MissingExtraError, ReflectFilterError, ScanDataError
from reflectfilter.io.atomic import defer_sync, durable_at_end
from reflectfilter.io.columns import DataKind
from reflectfilter.io.formats import read_scan
from reflectfilter.io.outputs import Target, summary_line, write_outputs
from reflectfilter.labels import Label
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.prefilter.range_filter import scan_ranges
from reflectfilter.profiles import load_config, profile_for_scan
from reflectfilter.scan import ScanTuple

if TYPE_CHECKING:
    from rich.progress import Progress

#: Tasks kept in flight per worker: enough to keep it busy, few enough for constant memory.
_IN_FLIGHT_PER_WORKER = 2

_filters: dict[tuple[str | None, str | None], PreFilter] = {}


def prefilter_for(config: Path | None, profile: str | None) -> PreFilter:
    """The pre-filter of a YAML configuration and a sensor profile, made once per process.

    Keyed by the YAML's bytes too, not its path alone: a file edited between two runs in one
    process (tests, a notebook) is read anew.
    """
    try:
        content = None if config is None else config.read_bytes()
    except OSError:
        load_config(config, profile)  # raises the ConfigError that names the file
        raise
    key = (None if config is None else f"{config}\n{content!r}", profile)
    if key not in _filters:
        _filters[key] = PreFilter(load_config(config, profile))
    return _filters[key]


@dataclass(frozen=True, slots=True)
class Done:
    """One scan's outcome: its summary line, or the one line that says why it failed; and
    warnings about it, one line each."""

    line: str
    failed: bool = False
    warnings: tuple[str, ...] = ()


def filter_one(
    target: Target, config: Path | None, profile: str | None, pcd_data: DataKind = "binary"
) -> Done:
    """Filter one scan file and write its outputs (a PCD one as ``pcd_data``); the summary
    line the CLI prints."""
    path, out_path, json_path = target
    scan = read_scan(path)
    prefilter = prefilter_for(config, profile or profile_for_scan(scan))
    try:
        result = prefilter.process(scan)
    except ScanDataError as exc:  # the pipeline's word on the scan: say which file held it
        raise ScanDataError(f"{path}: {exc}") from None
    write_outputs(out_path, json_path, result.labelled_scan(scan), result.objects_json(), pcd_data)
    line = summary_line(path.name, len(scan), result.objects, result.timing_ms["total"])
    return Done(line, warnings=_out_of_range(path, scan, result, prefilter.config))


def _out_of_range(path: Path, scan: ScanTuple, result: Result, cfg: Config) -> tuple[str, ...]:
    """A warning when no point of the scan lies within the range filter's distances: a
    scan in other units, or one whose sensor pose is missing, loses every point so."""
    if not np.all(result.labels == Label.FILTERED):
        return ()
    if scan_ranges(scan, cfg.range_filter)[1].any():
        return ()
    rf = cfg.range_filter
    return (
        f"{path}: every point lies outside the range filter's {rf.d_min:g}..{rf.d_max:g} m "
        "from the sensor (range_filter.d_min, d_max); check the units and the sensor pose",
    )


def _task(
    target: Target, config: Path | None, profile: str | None, pcd_data: DataKind = "binary"
) -> Done:
    """:func:`filter_one`, its error caught: a bad scan does not stop the others, whichever
    way they run (only the message travels back, so every error survives pickling)."""
    try:
        return filter_one(target, config, profile, pcd_data)
    except ReflectFilterError as exc:
        return Done(str(exc), failed=True)


def _init_worker(threads: int) -> None:
    import atexit
    import signal

    import numba

    # Ctrl-C reaches every process of the terminal's group: the process that hands out the
    # scans decides, and a worker finishes the scan it has (its outputs whole).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    numba.set_num_threads(threads)
    # The process that hands out the scans makes their outputs durable at the end.
    defer_sync()
    # Registered last, run first at exit: the worker has handed back every result by then,
    # and the interpreter's teardown of numba and LLVM (0.3 s a process, measured) is
    # skipped; the batch waits for it otherwise.
    atexit.register(_exit_now)


def _exit_now() -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def worker_threads(jobs: int) -> int:
    """numba threads per worker when ``jobs`` scans run at once on this machine."""
    return max(1, (os.cpu_count() or 1) // jobs)


def filter_scans(
    targets: Sequence[Target],
    config: Path | None,
    profile: str | None,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    progress: Progress | None = None,
    stop: Callable[[], bool] = lambda: False,
    pcd_data: DataKind = "binary",
) -> Iterator[Done]:
    """Filter every target; yields each scan's outcome as it is done.

    A scan that cannot be read, filtered or written fails alone: its outcome says why, and
    the other scans go on.

    ``jobs`` > 1 runs that many worker processes; ``scheduler`` (a Dask scheduler address)
    runs one task per scan on that cluster instead: the workers read and write the paths
    themselves, so the output folder must be reachable from them. With ``progress``, a
    rich progress bar advances per finished scan. Once ``stop()`` is true no further scan
    is started; those in progress finish, with their outputs, and are yielded. PCD
    outputs are written with ``pcd_data`` as their DATA kind.
    """
    if jobs < 1:
        raise ConfigError(f"--jobs: expected a number of processes >= 1, got {jobs}")
    bar = _Bar(progress, len(targets))
    if scheduler is not None:
        # Remote workers sync each output themselves: this process may not see their disks.
        yield from _on_dask(targets, config, profile, scheduler, bar, stop, pcd_data)
        return
    with durable_at_end([p for t in targets for p in t[1:] if p is not None]):
        if jobs == 1 or len(targets) <= 1:
            for target in targets:
                if stop():
                    return
                yield _task(target, config, profile, pcd_data)
                bar.advance()
        else:
            yield from _on_pool(targets, config, profile, jobs, bar, stop, pcd_data)


class _Bar:
    def __init__(self, progress: Progress | None, total: int) -> None:
        self.progress = progress
        self.task = progress.add_task("filtering", total=total) if progress else None

    def advance(self) -> None:
        if self.progress is not None and self.task is not None:
            self.progress.advance(self.task)


def _on_pool(
    targets: Sequence[Target],
    config: Path | None,
    profile: str | None,
    jobs: int,
    bar: _Bar,
    stop: Callable[[], bool],
    pcd_data: DataKind,
) -> Iterator[Done]:
    import multiprocessing

    # spawn: a forked child of a process that ran OpenMP threads (numba) can hang.
    context = multiprocessing.get_context("spawn")
    pending = iter(targets)
    running: set[Future[Done]] = set()
    with ProcessPoolExecutor(
        jobs, mp_context=context, initializer=_init_worker, initargs=(worker_threads(jobs),)
    ) as pool:
        try:
            while True:
                while len(running) < jobs * _IN_FLIGHT_PER_WORKER and not stop():
                    target = next(pending, None)
                    if target is None:
                        break
                    running.add(pool.submit(_task, target, config, profile, pcd_data))
                if not running:
                    return
                done, running = wait(running, return_when=FIRST_COMPLETED)
                if stop():  # what was queued but not started is not started
                    running = {f for f in running if not f.cancel()}
                for fut in done:
                    yield fut.result()
                    bar.advance()
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise


def _on_dask(
    targets: Sequence[Target],
    config: Path | None,
    profile: str | None,
    address: str,
    bar: _Bar,
    stop: Callable[[], bool],
    pcd_data: DataKind,
) -> Iterator[Done]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise MissingExtraError("dask.distributed", "dask") from None
    try:
        client_cm: AbstractContextManager[Any] = Client(address, timeout="10s")  # type: ignore[no-untyped-call]
    except OSError as exc:
        raise ConfigError(
            f"--scheduler: cannot reach the Dask scheduler at {address} ({exc})"
        ) from None
    with client_cm as client:
        # One task per scan; the cluster's own scheduler balances them (pure=False: a
        # scan written twice is filtered twice).
        futures = client.map(
            _task, list(targets), config=config, profile=profile, pcd_data=pcd_data, pure=False
        )
        try:
            for fut in as_completed(futures):  # type: ignore[no-untyped-call]
                if stop():
                    return  # the cluster's tasks are cancelled below
                yield fut.result()
                bar.advance()
        finally:
            client.cancel(futures)
