"""The drop-oldest queue and the filter worker, without ROS."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError
from reflectfilter.node.queue import DropOldestQueue
from reflectfilter.node.worker import Filtered, FilterWorker, Pending
from reflectfilter.scan import ScanTuple


def test_keeps_the_newest_and_counts_drops() -> None:
    q = DropOldestQueue[int](3)
    dropped = [q.put(i) for i in range(10)]
    assert dropped == [None, None, None, 0, 1, 2, 3, 4, 5, 6]
    assert (q.puts, q.drops, len(q)) == (10, 7, 3)
    assert [q.get(timeout=0) for _ in range(4)] == [7, 8, 9, None]


def test_size_must_be_positive() -> None:
    with pytest.raises(ConfigError, match="at least 1"):
        DropOldestQueue[int](0)


def test_put_never_waits_for_a_stuck_consumer() -> None:
    """A consumer holding nothing back: puts from a producer while nobody gets finish, and
    the queue never holds more than its size."""
    q = DropOldestQueue[bytes](2)
    done = threading.Event()

    def produce() -> None:
        for _ in range(10_000):
            q.put(b"x" * 1000)
        done.set()

    threading.Thread(target=produce, daemon=True).start()
    assert done.wait(60), "put blocked"
    assert len(q) == 2 and q.drops == 10_000 - 2


def test_counts_add_up_under_concurrency() -> None:
    q = DropOldestQueue[int](4)
    got: list[int] = []
    stop = threading.Event()

    def consume() -> None:
        while not (stop.is_set() and len(q) == 0):
            item = q.get(timeout=0.01)
            if item is not None:
                got.append(item)

    consumer = threading.Thread(target=consume)
    consumer.start()
    producers = [
        threading.Thread(target=lambda k=k: [q.put(k * 1000 + i) for i in range(1000)])
        for k in range(3)
    ]
    for p in producers:
        p.start()
    for p in producers:
        p.join()
    stop.set()
    consumer.join(60)
    assert q.puts == 3000
    assert len(got) + q.drops == 3000
    assert len(set(got)) == len(got)
    # Each producer's items come out in its own order (FIFO).
    for k in range(3):
        mine = [g for g in got if g // 1000 == k]
        assert mine == sorted(mine)


def test_get_wakes_on_close() -> None:
    q = DropOldestQueue[int](1)
    out: list[int | None] = []
    t = threading.Thread(target=lambda: out.append(q.get()))
    t.start()
    q.close()
    t.join(30)
    assert out == [None]


def _scan() -> ScanTuple:
    rng = np.random.default_rng(0)
    return ScanTuple.from_arrays(
        rng.random((400, 3)) + 1.0, intensity=np.ones(400), echo=np.ones(400), beam=np.arange(400)
    )


def _wait_for(cond: Any, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.005)


def _recorded(decoded: list[int], scan: ScanTuple) -> Callable[[int], Pending]:
    """Scan ``k`` as received (stamp ``k``), which notes ``k`` in ``decoded`` when decoded."""

    def pending(k: int) -> Pending:
        def decode() -> tuple[ScanTuple, None]:
            decoded.append(k)
            return scan, None

        return Pending("/points", k, "laser", decode)

    return pending


def _held(
    release: threading.Event, published: list[int], in_publish: list[int]
) -> Callable[[Filtered], None]:
    """A publish that notes a scan's stamp in ``in_publish``, waits for ``release``, then
    notes it in ``published``."""

    def publish(done: Filtered) -> None:
        in_publish.append(done.pending.stamp_ns)
        release.wait(60)
        published.append(done.pending.stamp_ns)

    return publish


def test_worker_slow_filter_drops_oldest_and_driver_never_waits() -> None:
    """While the filter thread is held up on a scan, the driver's submits return at once;
    what waited longest is dropped, the newest scan is the next one filtered."""
    release = threading.Event()
    published: list[Filtered] = []
    worker = FilterWorker(Config(), published.append, queue_size=2, clock=lambda: 10**12)
    scan = _scan()
    decoded: list[int] = []

    def pending(k: int) -> Pending:
        def decode() -> tuple[ScanTuple, None]:
            decoded.append(k)
            if k == 0:
                release.wait(60)
            return scan, None

        return Pending("/points", k, f"frame{k}", decode)

    worker.start()
    worker.submit(pending(0))
    _wait_for(lambda: bool(decoded))  # scan 0 is in hand
    t0 = time.monotonic()
    for k in range(1, 21):
        worker.submit(pending(k))
    assert time.monotonic() - t0 < 5.0  # 20 submits, none waited for the filter
    release.set()
    _wait_for(lambda: len(published) >= 3)
    worker.stop()
    st = worker.status()
    assert [p.pending.stamp_ns for p in published] == [0, 19, 20]
    assert decoded == [0, 19, 20]  # dropped scans are never decoded
    assert (st.received, st.dropped, st.published, st.errors) == (21, 18, 3, 0)
    assert st.level == 1 and "18 scans dropped" in st.message
    assert worker.status().level == 0  # no drop since: no warning
    # Latency is the clock at publish minus the stamp.
    assert st.latency_max_ms == pytest.approx((10**12 - 0) / 1e6)
    assert published[1].labelled.fields["label"].shape == (len(scan),)
    assert [p.pending.frame_id for p in published] == ["frame0", "frame19", "frame20"]


def test_filter_goes_on_while_a_scan_is_published_and_the_order_is_kept() -> None:
    """The publishing of a scan runs in its own thread: the filter thread takes the next
    scan while the previous one is still being published, every filtered scan is
    published, in the order received; the filter thread waits only when ``out_size``
    filtered scans are behind the publisher (none is dropped there)."""
    release = threading.Event()
    published: list[int] = []
    in_publish: list[int] = []
    publish = _held(release, published, in_publish)
    worker = FilterWorker(Config(), publish, queue_size=1, out_size=2)
    decoded: list[int] = []
    pending = _recorded(decoded, _scan())

    worker.start()
    worker.submit(pending(1))
    _wait_for(lambda: in_publish == [1])  # scan 1 is held in its publish
    for k in (2, 3, 4):
        worker.submit(pending(k))
        _wait_for(lambda k=k: k in decoded)  # taken by the filter thread, not dropped
    # Scans 2 and 3 wait to be published, scan 4 is filtered and waits for room.
    assert decoded == [1, 2, 3, 4] and published == [] and in_publish == [1]
    worker.submit(pending(5))  # waits in the input queue: the filter thread is held
    worker.submit(pending(6))  # drops 5
    release.set()
    _wait_for(lambda: len(published) == 5)
    worker.stop()
    st = worker.status()
    assert published == [1, 2, 3, 4, 6]
    assert decoded == [1, 2, 3, 4, 6]
    assert (st.received, st.dropped, st.published, st.errors, st.queued) == (6, 1, 5, 0, 0)


def test_by_default_one_filtered_scan_waits_for_the_publisher() -> None:
    release = threading.Event()
    published: list[int] = []
    in_publish: list[int] = []
    worker = FilterWorker(Config(), _held(release, published, in_publish), queue_size=1)
    decoded: list[int] = []
    pending = _recorded(decoded, _scan())

    worker.start()
    worker.submit(pending(1))
    _wait_for(lambda: in_publish == [1])
    for k in (2, 3):
        worker.submit(pending(k))
        _wait_for(lambda k=k: k in decoded)
    worker.submit(pending(4))  # 2 waits to be published, 3 for room: 4 stays queued
    worker.submit(pending(5))  # and is dropped for 5
    release.set()
    _wait_for(lambda: len(published) == 4)
    worker.stop()
    assert published == [1, 2, 3, 5] and decoded == [1, 2, 3, 5]
    assert worker.queue.drops == 1


def test_stop_publishes_the_scan_in_hand_then_ends_both_threads() -> None:
    published: list[int] = []
    started = threading.Event()
    release = threading.Event()

    def decode() -> tuple[ScanTuple, None]:
        started.set()
        release.wait(60)
        return _scan(), None

    worker = FilterWorker(Config(), lambda d: published.append(d.pending.stamp_ns))
    worker.start()
    worker.submit(Pending("/points", 7, "laser", decode))
    assert started.wait(60)
    stopper = threading.Thread(target=worker.stop, kwargs={"timeout": 60.0})
    stopper.start()
    release.set()
    stopper.join(120)
    assert published == [7]
    assert not worker._thread.is_alive() and not worker._sender.is_alive()


def test_a_failed_publish_is_counted_and_the_next_scan_goes_out() -> None:
    errors: list[str] = []
    published: list[int] = []

    def publish(done: Filtered) -> None:
        if done.pending.stamp_ns == 1:
            raise OSError("socket closed")
        published.append(done.pending.stamp_ns)

    worker = FilterWorker(Config(), publish, on_error=lambda p, m: errors.append(m))
    worker.start()
    for k in (1, 2):
        worker.submit(Pending("/points", k, "laser", lambda: (_scan(), None)))
        _wait_for(lambda k=k: worker.status().published + worker.errors >= k)
    worker.stop()
    st = worker.status()
    assert published == [2] and errors == ["socket closed"]
    assert (st.published, st.errors) == (1, 1)


def test_worker_counts_a_bad_scan_and_goes_on() -> None:
    errors: list[str] = []
    published: list[Filtered] = []
    worker = FilterWorker(Config(), published.append, on_error=lambda p, m: errors.append(m))

    def bad() -> tuple[ScanTuple, None]:
        raise ValueError("garbled cloud")

    assert worker.handle(Pending("/points", 1, "f", bad)) is None
    assert worker.handle(Pending("/points", 2, "f", lambda: (_scan(), None))) is not None
    st = worker.status()
    assert (st.errors, st.published) == (1, 1)
    assert errors == ["garbled cloud"] and st.last_error == "garbled cloud"
    assert st.level == 1 and st.message == "1 scans failed: garbled cloud"
    assert [p.pending.stamp_ns for p in published] == [2]


def test_the_next_filter_run_waits_for_the_previous_labelled_cloud(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Scan 2 is queued while scan 1 is filtered; its filter run starts only once scan 1's
    publish has said that its labelled cloud is out (``sent``), not while it is built."""
    import reflectfilter.node.worker as worker_module

    monkeypatch.setattr(worker_module, "YIELD_S", 60.0)
    events: list[str] = []

    def publish(done: Filtered) -> None:
        time.sleep(0.2)  # building and sending the labelled cloud
        events.append(f"sent {done.pending.stamp_ns}")
        done.mark_sent(0)
        events.append(f"published {done.pending.stamp_ns}")

    worker = FilterWorker(Config(), publish, queue_size=2)
    process = worker.stream.process

    def filtered(scan: ScanTuple) -> Any:
        events.append("filter")
        return process(scan)

    monkeypatch.setattr(worker.stream, "process", filtered)
    for k in (1, 2):
        worker.submit(Pending("/points", k, "laser", lambda: (_scan(), None)))
    worker.start()
    _wait_for(lambda: len(events) == 6)
    worker.stop()
    second = events.index("filter", 1)
    assert events[0] == "filter" and events.index("sent 1") < second < events.index("sent 2")


def test_latency_ends_when_the_labelled_cloud_is_out() -> None:
    """What is published after the labelled cloud (valid cloud, markers) is not latency;
    a publish that does not say when its labelled cloud went out counts until it returns."""

    def publish(done: Filtered) -> None:
        if done.pending.topic == "/marked":
            done.mark_sent(6 * 10**8)

    worker = FilterWorker(Config(), publish, clock=lambda: 10**12, window=1)
    worker.handle(Pending("/marked", 10**8, "laser", lambda: (_scan(), None)))
    assert worker.status().latency_max_ms == pytest.approx(500.0)
    worker.handle(Pending("/unmarked", 10**8, "laser", lambda: (_scan(), None)))
    assert worker.status().latency_max_ms == pytest.approx((10**12 - 10**8) / 1e6)


def test_without_the_publishing_thread_the_filter_thread_publishes_first() -> None:
    release = threading.Event()
    published: list[int] = []
    decoded: list[int] = []

    def publish(done: Filtered) -> None:
        release.wait(60)
        published.append(done.pending.stamp_ns)

    pending = _recorded(decoded, _scan())
    worker = FilterWorker(Config(), publish, queue_size=1, pipeline=False)
    worker.start()
    worker.submit(pending(1))
    _wait_for(lambda: decoded == [1])
    worker.submit(pending(2))
    time.sleep(0.5)  # the filter thread is held in scan 1's publish: 2 stays queued
    assert decoded == [1] and len(worker.queue) == 1
    release.set()
    _wait_for(lambda: len(published) == 2)
    worker.stop()
    assert published == [1, 2] and decoded == [1, 2]
    assert not worker._sender.is_alive()
