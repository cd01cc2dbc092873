"""The drop-oldest queue and the filter worker, without ROS."""

from __future__ import annotations

import threading
import time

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


def test_worker_slow_publisher_drops_oldest_and_driver_never_waits() -> None:
    """While the worker's publish is held up, the driver's submits return at once; what
    waited longest is dropped, the newest scan is the next one filtered."""
    release = threading.Event()
    published: list[Filtered] = []

    def publish(done: Filtered) -> None:
        release.wait(60)
        published.append(done)

    worker = FilterWorker(Config(), publish, queue_size=2, clock=lambda: 10**12)
    scan = _scan()
    decoded: list[int] = []

    def pending(k: int) -> Pending:
        def decode() -> tuple[ScanTuple, None]:
            decoded.append(k)
            return scan, None

        return Pending("/points", k, f"frame{k}", decode)

    worker.start()
    worker.submit(pending(0))
    deadline = time.monotonic() + 60
    while not decoded and time.monotonic() < deadline:  # scan 0 is in hand, publish waits
        time.sleep(0.01)
    t0 = time.monotonic()
    for k in range(1, 21):
        worker.submit(pending(k))
    assert time.monotonic() - t0 < 5.0  # 20 submits, none waited for the filter
    release.set()
    deadline = time.monotonic() + 60
    while len(published) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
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
