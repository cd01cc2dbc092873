"""The filter threads of a node: scans in through a drop-oldest queue, results out.

The driver's callbacks only :meth:`FilterWorker.submit` a :class:`Pending` scan (its stamp,
frame and a function that decodes it): they never wait for the filter. ``workers`` threads
each take the oldest waiting scan, decode it and run the pre-filter (in the thread, or in a
process of its own: :mod:`reflectfilter.node.pool`), so that several scans are filtered at
once when one filter run takes longer than the sensor's period. The filtered scans are
published strictly in the order they were taken from the queue (the order received, which
is the order of their stamps for a driver that publishes in stamp order): a scan filtered
sooner than the one before it waits for it. A second thread may build the labelled scan and
hand it to the node's ``publish`` (``pipeline``), so that a filter thread starts on the
next scan at once. What the threads saw is summed up in :meth:`FilterWorker.status` for
``/diagnostics``: scans per second, latency per scan (stamp to published), drops, and where
a scan's time went (:data:`STAGES`).

With ``place`` (the post-filter needs every scan in one fixed frame), the scan is moved to
the pose ``place`` gives before it is filtered, as ``reflectfilter postfilter`` does with
a pose file; the labelled scan is given back in the input frame.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from reflectfilter.errors import ConfigError
from reflectfilter.node.pool import (
    MODES,
    Mode,
    ProcessFilter,
    numba_threads,
    set_numba_threads,
    warm_up_scan,
)
from reflectfilter.node.queue import DropOldestQueue
from reflectfilter.scan import Pose, ScanTuple
from reflectfilter.spatial.geometry import FloatArray
from reflectfilter.stream import StreamFilter

if TYPE_CHECKING:
    from reflectfilter.config import Config
    from reflectfilter.prefilter.pipeline import Result

__all__ = ["STAGES", "FilterWorker", "Filtered", "Pending", "Status", "to_input_frame"]

Layout = tuple[int, int] | None

#: The longest the filter thread lets the previous scan's labelled cloud go out first (s):
#: building and sending it takes 1–2 ms alone; a longer wait would cost the filter thread
#: more of the sensor's period than it spares the labelled cloud.
YIELD_S = 0.005

#: Where a scan's latency goes, in order: ``receive`` (stamp to the node's callback: the
#: driver's serialisation, transport, rospy's decoding), ``wait`` (in the queue), ``decode``
#: (message → scan), ``pose`` (its tf pose, post-filter only), ``yield`` (for the previous
#: scan's labelled cloud to go out: at most :data:`YIELD_S`), ``filter`` (the pre-filter),
#: ``handoff`` (filtered to the publishing thread taking it), ``encode`` (labelled scan,
#: labelled cloud), ``send`` (its publisher's call); then, once it is out and not part of
#: the latency, ``after`` (the other outputs: valid cloud, markers).
STAGES = (
    "receive",
    "wait",
    "decode",
    "pose",
    "yield",
    "filter",
    "handoff",
    "encode",
    "send",
    "after",
)


@dataclass(frozen=True, slots=True)
class Pending:
    """A received scan, not decoded yet (decoding is the filter thread's work)."""

    topic: str
    stamp_ns: int
    frame_id: str
    decode: Callable[[], tuple[ScanTuple, Layout]]
    received_ns: int = 0  #: the clock when it was queued (set by :meth:`FilterWorker.submit`)
    #: the received cloud (:class:`~reflectfilter.node.convert.CloudView`) whose point bytes
    #: the outputs copy, when the scan is one cloud
    source: Any = None


@dataclass(slots=True)
class Filtered:
    """A filtered scan, ready to publish with the input's stamp and frame.

    ``labelled`` is in the input frame. With a pose, ``world`` is the scan in the fixed
    frame that was filtered, and ``result`` (labels, corrected positions, objects) is in
    that frame too. ``times`` holds the ns spent per stage; ``publish`` may add its own.
    ``publish`` calls :meth:`mark_sent` once the output the mapping waits for is out (else
    that is when ``publish`` returns): the scan's latency ends there, and the filter thread
    waits for it before its next filter run.
    """

    pending: Pending
    labelled: ScanTuple
    result: Result
    layout: Layout
    scan: ScanTuple | None = None  #: the scan as decoded (input frame)
    world: ScanTuple | None = None
    pose: Pose | None = None
    times: dict[str, int] = field(default_factory=dict)
    sent: threading.Event = field(default_factory=threading.Event)
    sent_ns: int = 0  #: the clock when :meth:`mark_sent` was called

    def mark_sent(self, now_ns: int) -> None:
        """The labelled cloud is out (``now_ns`` on the worker's clock)."""
        self.sent_ns = now_ns
        self.sent.set()


@dataclass(frozen=True, slots=True)
class _Result:
    """What the filter thread hands to the publishing thread."""

    pending: Pending
    scan: ScanTuple
    result: Result
    layout: Layout
    world: ScanTuple | None
    pose: Pose | None
    times: dict[str, int]
    filtered_ns: int  #: the clock when the filter was done
    sent: threading.Event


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
    #: per stage of :data:`STAGES` seen, then ``overhead`` (latency minus filter, per scan)
    #: and ``own`` (overhead minus wait): (median, 95th percentile) ms
    stages: tuple[tuple[str, float, float], ...] = ()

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
        out = [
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
        for name, med, p95 in self.stages:
            out.append((f"{name} median ms", f"{med:.1f}"))
            out.append((f"{name} p95 ms", f"{p95:.1f}"))
        return out


def to_input_frame(points: FloatArray, pose: Pose) -> FloatArray:
    """Points of the fixed frame back in the frame of a scan taken at ``pose``."""
    out: FloatArray = (points - pose.translation) @ pose.rotation_matrix()
    return out


class FilterWorker:
    """``workers`` pre-filter threads behind a :class:`DropOldestQueue` of ``queue_size``
    scans, and one publishing thread behind them that takes the filtered scans in order
    (without ``pipeline``, the filter thread that completes the next scan in order publishes
    it, and those after it that are done, before it takes another). ``mode`` is where the
    filter runs (:data:`~reflectfilter.node.pool.MODES`): ``thread``, or ``process`` (one
    child process per worker).

    A scan's place in the order is its ticket, given when it is taken from the queue. A
    filter thread holding a filtered scan waits while ``out_size + workers - 1`` or more
    scans taken before it are not yet published (with one worker: ``out_size`` filtered
    scans wait for the publishing thread); the scan next in order never waits. A filtered
    scan is never dropped: scans are dropped at the input, where none has cost a filter
    run yet. Publishing takes a few ms against the filter's tens: one waiting scan is
    enough, and each one more holds a scan's memory.

    ``clock`` gives the time the stamps are in (ns; the node's ROS clock). ``on_error`` is
    told about a scan that could not be decoded or filtered (the node logs it and goes on).
    ``place`` gives a scan's pose in the fixed frame, or None to filter it where it is (see
    the module doc).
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
        place: Callable[[Pending], Pose | None] | None = None,
        out_size: int = 1,
        pipeline: bool = True,
        workers: int = 1,
        mode: Mode = "thread",
    ) -> None:
        if workers < 1 or mode not in MODES:
            raise ConfigError(
                f"filter workers: need at least 1 thread or process, not {workers} {mode}"
            )
        self.stream = StreamFilter(config)
        self.workers, self.mode = workers, mode
        #: per worker, what filters its scans (``process(scan) -> Result``)
        self.runners: list[StreamFilter | ProcessFilter]
        if mode == "process":
            threads = numba_threads(workers)
            self.runners = [
                ProcessFilter(config, threads, f"reflectfilter-filter-{i}") for i in range(workers)
            ]
        else:
            self.runners = [self.stream, *(StreamFilter(config) for _ in range(workers - 1))]
        self.publish = publish
        self.queue: DropOldestQueue[Pending] = DropOldestQueue(queue_size)
        self.clock = clock
        self.on_error = on_error
        self.place = place
        self.published = 0
        self.errors = 0
        self.last_error = ""
        # (clock ns when published, latency ns, ns per stage) of the recent scans
        self._done: deque[tuple[int, int, dict[str, int]]] = deque(maxlen=window)
        self._lock = threading.Lock()
        self._reported = (0, 0)  # drops and errors at the previous status
        self._threads = [
            threading.Thread(target=self._run, args=(i,), name=f"reflectfilter-{i}", daemon=True)
            for i in range(workers)
        ]
        self._thread = self._threads[0]
        self._sender = threading.Thread(
            target=self._send, name="reflectfilter-publish", daemon=True
        )
        # The order: tickets given (``_issued``), the next to publish (``_next``), the filtered
        # scans waiting for their turn (None: the scan failed), filter threads running.
        self._order = threading.Condition(threading.Lock())
        self._take = threading.Lock()  # a scan taken and its ticket given as one step
        self._issued = self._next = self._alive = 0
        self._ready: dict[int, _Result | None] = {}
        self._delivering = False
        self._bound = max(1, out_size) + workers - 1
        self.pipeline = pipeline

    def warm_up(self) -> None:
        """Run the filter once on a small made-up scan, so that the compiled kernels are
        loaded before the first real scan arrives (filter processes: wait until each has)."""
        if self.mode == "process":
            for runner in self.runners:
                assert isinstance(runner, ProcessFilter)
                runner.wait_ready()
        else:
            self.stream.prefilter.process(warm_up_scan())

    def submit(self, item: Pending) -> None:
        """Queue a scan; never blocks (the oldest waiting scan is dropped when full)."""
        if not item.received_ns:
            item = replace(item, received_ns=self.clock())
        self.queue.put(item)

    def start(self) -> None:
        if self.workers > 1 and self.mode == "thread":
            from threadpoolctl import threadpool_limits

            # One BLAS thread for good, as the pipeline sets it per scan: its limit, entered
            # and left by several threads at once, could otherwise restore a wrong count.
            threadpool_limits(limits=1, user_api="blas")
        self._alive = self.workers
        if self.pipeline:
            self._sender.start()
        for t in self._threads:
            t.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Finish and publish the scans in hand, drop the queued ones, end the threads and
        the filter processes."""
        self.queue.close()
        with self._order:
            self._order.notify_all()
        for t in self._threads:
            t.join(timeout)
        if not any(t.is_alive() for t in self._threads) and self._sender.is_alive():
            self._sender.join(timeout)
        for runner in self.runners:
            if isinstance(runner, ProcessFilter):
                runner.close()

    def _run(self, index: int = 0) -> None:
        runner = self.runners[index]
        if self.workers > 1 and self.mode == "thread":
            set_numba_threads(numba_threads(self.workers))  # the cores shared out
        previous: threading.Event | None = None  # this thread's last scan's ``sent``
        try:
            while True:
                with self._take:
                    item = self.queue.get(timeout=None)
                    if item is None or self.queue.closed:
                        return
                    with self._order:
                        ticket = self._issued
                        self._issued += 1
                out = self.filter(item, runner, previous)
                if out is not None and self.pipeline:
                    previous = out.sent
                self._finish(ticket, out)
        finally:
            with self._order:
                self._alive -= 1  # the publishing thread ends after the last ticket
                self._order.notify_all()

    def _finish(self, ticket: int, out: _Result | None) -> None:
        """Put a filtered scan (None: failed) in its place in the order; without the
        publishing thread, publish what is next in order, if no other thread does."""
        with self._order:
            self._order.wait_for(lambda: ticket - self._next < self._bound)
            self._ready[ticket] = out
            self._order.notify_all()
            if self.pipeline or self._delivering:
                return
            self._delivering = True
        while True:
            with self._order:
                if self._next not in self._ready:
                    self._delivering = False
                    return
                done = self._ready.pop(self._next)
            if done is not None:
                self.deliver(done)
            with self._order:
                self._next += 1
                self._order.notify_all()

    def _send(self) -> None:
        while True:
            with self._order:
                self._order.wait_for(
                    lambda: (
                        self._next in self._ready
                        or (self._alive == 0 and self._next >= self._issued)
                    )
                )
                if self._next not in self._ready:
                    return
                out = self._ready.pop(self._next)
                self._next += 1  # taken: room for one more filtered scan
                self._order.notify_all()
            if out is not None:
                self.deliver(out)

    def handle(self, item: Pending) -> Filtered | None:
        """Decode, filter and publish one scan in the calling thread (both stages)."""
        out = self.filter(item)
        return None if out is None else self.deliver(out)

    def _failed(self, item: Pending, exc: Exception) -> None:
        with self._lock:
            self.errors += 1
            self.last_error = str(exc) or type(exc).__name__
        if self.on_error is not None:
            self.on_error(item, self.last_error)

    def filter(
        self,
        item: Pending,
        runner: StreamFilter | ProcessFilter | None = None,
        previous: threading.Event | None = None,
    ) -> _Result | None:
        """Decode and filter one scan (a filter thread's loop body) with ``runner`` (default:
        :attr:`stream`), after ``previous`` (that thread's last scan) is out; None if it
        failed."""
        times: dict[str, int] = {}
        clock, tick = self.clock, time.perf_counter_ns
        start = clock()
        if item.received_ns:
            times["receive"] = item.received_ns - item.stamp_ns
            times["wait"] = start - item.received_ns
        try:
            t0 = tick()
            scan, layout = item.decode()
            t1 = tick()
            times["decode"] = t1 - t0
            pose = self.place(item) if self.place is not None else None
            world = scan.transformed(pose) if pose is not None else None
            if self.place is not None:
                t0, t1 = t1, tick()
                times["pose"] = t1 - t0
            if previous is not None:
                # The filter's compiled kernels hold the interpreter: the previous scan's
                # labelled cloud (a ms or two of work) goes out before they start.
                previous.wait(YIELD_S)
                t0, t1 = t1, tick()
                times["yield"] = t1 - t0
            result = (runner or self.stream).process(world if world is not None else scan)
            times["filter"] = tick() - t1
        except Exception as exc:  # one bad scan must not end a live node
            self._failed(item, exc)
            return None
        return _Result(item, scan, result, layout, world, pose, times, clock(), threading.Event())

    def deliver(self, out: _Result) -> Filtered | None:
        """The labelled scan of a filtered one, published (the publishing thread's body)."""
        item, times = out.pending, out.times
        times["handoff"] = self.clock() - out.filtered_ns
        try:
            t0 = time.perf_counter_ns()
            if out.pose is None:
                labelled = out.result.labelled_scan(out.scan)
            else:
                corrected = to_input_frame(out.result.corrected, out.pose)
                labelled = replace(out.result, corrected=corrected).labelled_scan(out.scan)
            times["encode"] = time.perf_counter_ns() - t0
            res = out.result
            done = Filtered(item, labelled, res, out.layout, out.scan, out.world, out.pose, times)
            done.sent = out.sent
            self.publish(done)
        except Exception as exc:  # one bad scan must not end a live node
            self._failed(item, exc)
            return None
        finally:
            out.sent.set()
        now = self.clock()
        with self._lock:
            self.published += 1
            self._done.append((now, (done.sent_ns or now) - item.stamp_ns, times))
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
        stages = []
        for name in STAGES:
            ms = np.asarray([d[2][name] for d in done if name in d[2]], np.float64) / 1e6
            if ms.size:
                stages.append((name, float(np.median(ms)), float(np.percentile(ms, 95))))
        # Per scan, everything but the filter: what the node itself adds to the latency.
        over = np.asarray([d[1] - d[2].get("filter", 0) for d in done], np.float64) / 1e6
        if over.size:
            stages.append(("overhead", float(np.median(over)), float(np.percentile(over, 95))))
            # ... and of that, all but the wait for the filter to be free: what the node's
            # own work costs, whatever the filter's time against the sensor's period.
            own = over - np.asarray([d[2].get("wait", 0) for d in done], np.float64) / 1e6
            stages.append(("own", float(np.median(own)), float(np.percentile(own, 95))))
        filt = next((m for n, m, _ in stages if n == "filter"), 0.0)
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
            tuple(stages),
        )
