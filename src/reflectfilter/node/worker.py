"""The filter thread of a node: scans in through a drop-oldest queue, results out.

The driver's callbacks only :meth:`FilterWorker.submit` a :class:`Pending` scan (its stamp,
frame and a function that decodes it): they never wait for the filter. One thread takes
the oldest waiting scan, decodes it, runs the pre-filter and hands the labelled scan to the
node's ``publish``. What the thread saw is summed up in :meth:`FilterWorker.status` for
``/diagnostics``: scans per second, latency per scan (stamp to published) and drops.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from reflectfilter.node.queue import DropOldestQueue
from reflectfilter.scan import ScanTuple
from reflectfilter.stream import StreamFilter

if TYPE_CHECKING:
    from reflectfilter.config import Config
    from reflectfilter.prefilter.pipeline import Result

__all__ = ["FilterWorker", "Filtered", "Pending", "Status"]

Layout = tuple[int, int] | None


@dataclass(frozen=True, slots=True)
class Pending:
    """A received scan, not decoded yet (decoding is the filter thread's work)."""

    topic: str
    stamp_ns: int
    frame_id: str
    decode: Callable[[], tuple[ScanTuple, Layout]]


@dataclass(frozen=True, slots=True)
class Filtered:
    """A filtered scan, ready to publish with the input's stamp and frame."""

    pending: Pending
    labelled: ScanTuple
    result: Result
    layout: Layout


@dataclass(frozen=True, slots=True)
class Status:
    """The figures of ``/diagnostics``; rates and latencies over the recent ``window`` scans."""

    received: int
    published: int
    dropped: int
    errors: int
    queued: int
    scans_per_s: float
    latency_median_ms: float
    latency_p95_ms: float
    latency_max_ms: float
    filter_median_ms: float
    last_error: str
    new_drops: int = 0  # since the previous status
    new_errors: int = 0

    @property
    def level(self) -> int:
        """0 OK, 1 WARN (drops or failures since the previous status), as
        diagnostic_msgs/DiagnosticStatus: one early drop does not warn forever."""
        return 1 if self.new_drops or self.new_errors else 0

    @property
    def message(self) -> str:
        if self.new_errors:
            return f"{self.new_errors} scans failed: {self.last_error}"
        if self.new_drops:
            return f"{self.new_drops} scans dropped (filter slower than the sensor)"
        return "ok"

    def values(self) -> list[tuple[str, str]]:
        return [
            ("scans received", str(self.received)),
            ("scans published", str(self.published)),
            ("scans dropped", str(self.dropped)),
            ("scans failed", str(self.errors)),
            ("scans queued", str(self.queued)),
            ("scans/s", f"{self.scans_per_s:.2f}"),
            ("latency median ms", f"{self.latency_median_ms:.1f}"),
            ("latency p95 ms", f"{self.latency_p95_ms:.1f}"),
            ("latency max ms", f"{self.latency_max_ms:.1f}"),
            ("filter median ms", f"{self.filter_median_ms:.1f}"),
        ]


class FilterWorker:
    """One pre-filter thread behind a :class:`DropOldestQueue` of ``queue_size`` scans.

    ``clock`` gives the time the stamps are in (ns; the node's ROS clock). ``on_error`` is
    told about a scan that could not be decoded or filtered (the node logs it and goes on).
    """

    def __init__(
        self,
        config: Config,
        publish: Callable[[Filtered], None],
        *,
        queue_size: int = 1,
        clock: Callable[[], int] = time.time_ns,
        on_error: Callable[[Pending, str], None] | None = None,
        window: int = 100,
    ) -> None:
        self.stream = StreamFilter(config)
        self.publish = publish
        self.queue: DropOldestQueue[Pending] = DropOldestQueue(queue_size)
        self.clock = clock
        self.on_error = on_error
        self.published = 0
        self.errors = 0
        self.last_error = ""
        # (clock ns when published, latency ns, filter ns) of the recent scans
        self._done: deque[tuple[int, int, int]] = deque(maxlen=window)
        self._lock = threading.Lock()
        self._reported = (0, 0)  # drops and errors at the previous status
        self._thread = threading.Thread(target=self._run, name="reflectfilter", daemon=True)

    def warm_up(self) -> None:
        """Run the filter once on a small made-up scan (a wall with echoes behind a pane), so
        that the compiled kernels are loaded before the first real scan arrives."""
        az, el = np.meshgrid(np.linspace(-0.6, 0.6, 60), np.linspace(-0.4, 0.4, 40))
        dirs = np.column_stack(
            [
                np.cos(el.ravel()) * np.cos(az.ravel()),
                np.cos(el.ravel()) * np.sin(az.ravel()),
                np.sin(el.ravel()),
            ]
        )
        near, far = 2.0 / dirs[:, 0], 3.0 / dirs[:, 0]
        xyz = np.vstack([dirs * near[:, None], dirs * far[:, None]])
        n = dirs.shape[0]
        scan = ScanTuple.from_arrays(
            xyz,
            intensity=np.full(2 * n, 1000.0),
            echo=np.repeat([1, 2], n),
            beam=np.tile(np.arange(n), 2),
        )
        self.stream.prefilter.process(scan)

    def submit(self, item: Pending) -> None:
        """Queue a scan; never blocks (the oldest waiting scan is dropped when full)."""
        self.queue.put(item)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Finish the scan in hand, drop the queued ones, end the thread."""
        self.queue.close()
        self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            item = self.queue.get(timeout=None)
            if item is None or self.queue.closed:
                return
            self.handle(item)

    def handle(self, item: Pending) -> Filtered | None:
        """Decode, filter and publish one scan (the thread's loop body)."""
        try:
            scan, layout = item.decode()
            t0 = time.perf_counter_ns()
            labelled, result = self.stream.push(scan)
            filter_ns = time.perf_counter_ns() - t0
            done = Filtered(item, labelled, result, layout)
            self.publish(done)
        except Exception as exc:  # one bad scan must not end a live node
            with self._lock:
                self.errors += 1
                self.last_error = str(exc) or type(exc).__name__
            if self.on_error is not None:
                self.on_error(item, self.last_error)
            return None
        now = self.clock()
        with self._lock:
            self.published += 1
            self._done.append((now, now - item.stamp_ns, filter_ns))
        return done

    def status(self) -> Status:
        with self._lock:
            done = list(self._done)
            published, errors, last_error = self.published, self.errors, self.last_error
        rate = 0.0
        if len(done) >= 2 and done[-1][0] > done[0][0]:
            rate = (len(done) - 1) / ((done[-1][0] - done[0][0]) / 1e9)
        lat = np.asarray([d[1] for d in done], np.float64) / 1e6
        med, p95, top = (
            (float(np.median(lat)), float(np.percentile(lat, 95)), float(lat.max()))
            if lat.size
            else (0.0, 0.0, 0.0)
        )
        filt = float(np.median([d[2] for d in done])) / 1e6 if done else 0.0
        drops = self.queue.drops
        with self._lock:
            new_drops, new_errors = drops - self._reported[0], errors - self._reported[1]
            self._reported = (drops, errors)
        return Status(
            self.queue.puts,
            published,
            drops,
            errors,
            len(self.queue),
            rate,
            med,
            p95,
            top,
            filt,
            last_error,
            new_drops,
            new_errors,
        )
