"""Several filter workers, without ROS: the order kept, drops, failures, the processes."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError, ReflectFilterError
from reflectfilter.node.pool import ProcessFilter
from reflectfilter.node.worker import Filtered, FilterWorker, Pending
from reflectfilter.prefilter.pipeline import PreFilter
from reflectfilter.scan import ScanTuple


def _scan(seed: int = 0, n: int = 400) -> ScanTuple:
    rng = np.random.default_rng(seed)
    return ScanTuple.from_arrays(
        rng.random((n, 3)) + 1.0, intensity=np.ones(n), echo=np.ones(n), beam=np.arange(n)
    )


def _wait_for(cond: Callable[[], Any], timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.005)
    assert cond(), "timed out"


@pytest.fixture(scope="module")
def sim_scans() -> list[ScanTuple]:
    """Simulated scans of a mirror and of glass doors: labels that are not all alike."""
    from reflectfilter.sim import load_scene, simulate

    return [
        simulate(load_scene(name), seed=0).scan.in_sensor_frame()
        for name in ("paper-mirror", "paper-glass")
    ]


def _given(scan: ScanTuple) -> Callable[[], tuple[ScanTuple, None]]:
    return lambda: (scan, None)


def _gated(gates: dict[int, threading.Event], decoded: list[int]) -> Callable[[int], Pending]:
    """Scan ``k`` (stamp ``k``), whose decoding notes ``k`` and waits for ``gates[k]``."""

    def pending(k: int) -> Pending:
        def decode() -> tuple[ScanTuple, None]:
            decoded.append(k)
            if k in gates:
                assert gates[k].wait(60)
            return _scan(k), None

        return Pending("/points", k, f"frame{k}", decode)

    return pending


@pytest.mark.parametrize("pipeline", [False, True])
def test_a_scan_filtered_sooner_waits_for_the_one_before(pipeline: bool) -> None:
    """Two workers: scan 1 is held in its filter thread while scan 2 is filtered in the
    other; scan 2 is not published before scan 1, and both go out in the order received."""
    gates = {1: threading.Event()}
    decoded: list[int] = []
    published: list[int] = []
    filtered: list[int] = []
    worker = FilterWorker(
        Config(),
        lambda d: published.append(d.pending.stamp_ns),
        queue_size=4,
        workers=2,
        pipeline=pipeline,
    )
    for runner in worker.runners:
        process = runner.process

        def noted(scan: ScanTuple, process: Any = process) -> Any:
            out = process(scan)
            filtered.append(len(scan))
            return out

        runner.process = noted  # type: ignore[method-assign]
    pending = _gated(gates, decoded)
    worker.start()
    worker.submit(pending(1))
    _wait_for(lambda: decoded == [1])
    worker.submit(pending(2))
    _wait_for(lambda: len(filtered) == 1)  # scan 2, in the second worker
    time.sleep(0.3)
    assert published == []
    gates[1].set()
    _wait_for(lambda: len(published) == 2)
    for k in (3, 4, 5):
        worker.submit(pending(k))
    _wait_for(lambda: len(published) == 5)
    worker.stop()
    assert published == [1, 2, 3, 4, 5]
    assert not any(t.is_alive() for t in worker._threads)


def test_both_workers_busy_the_oldest_queued_is_dropped_and_counted() -> None:
    gates = {1: threading.Event(), 2: threading.Event()}
    decoded: list[int] = []
    published: list[Filtered] = []
    worker = FilterWorker(Config(), published.append, queue_size=1, workers=2, pipeline=False)
    pending = _gated(gates, decoded)
    worker.start()
    worker.submit(pending(1))
    _wait_for(lambda: decoded == [1])
    worker.submit(pending(2))
    _wait_for(lambda: decoded == [1, 2])  # each worker holds one
    for k in range(3, 11):
        worker.submit(pending(k))  # never waits: 3..9 are dropped in turn
    gates[2].set()
    gates[1].set()
    _wait_for(lambda: len(published) == 3)
    worker.stop()
    st = worker.status()
    assert [p.pending.stamp_ns for p in published] == [1, 2, 10]
    assert [p.pending.frame_id for p in published] == ["frame1", "frame2", "frame10"]
    assert (st.received, st.dropped, st.published, st.errors) == (10, 7, 3, 0)


def test_a_failing_worker_is_counted_and_the_order_goes_on() -> None:
    errors: list[tuple[int, str]] = []
    published: list[int] = []
    worker = FilterWorker(
        Config(),
        lambda d: published.append(d.pending.stamp_ns),
        queue_size=10,
        workers=2,
        on_error=lambda p, m: errors.append((p.stamp_ns, m)),
        pipeline=False,
    )
    empty = ScanTuple.from_arrays(np.zeros((0, 3)), intensity=np.zeros(0), echo=np.zeros(0))
    worker.start()
    for k in range(1, 7):
        scan = empty if k == 3 else _scan(k)
        worker.submit(Pending("/points", k, "laser", _given(scan)))
    _wait_for(lambda: len(published) + len(errors) == 6)
    worker.stop()
    assert published == [1, 2, 4, 5, 6]
    assert errors == [(3, "scan has no points")]
    assert worker.status().errors == 1


def test_two_processes_give_the_librarys_labels_in_order(sim_scans: list[ScanTuple]) -> None:
    """Filter processes built from the node's config (here not the default one) give the
    labels and corrected positions of ``PreFilter.process`` in the test process; an empty
    scan fails in its process, is counted, and the process goes on."""
    cfg = Config().updated(outlier={"n_inlier": 12})
    expected = [PreFilter(cfg).process(s) for s in sim_scans]
    assert {2, 3} <= set(np.concatenate([e.labels for e in expected]).tolist())
    done: list[Filtered] = []
    errors: list[str] = []
    worker = FilterWorker(
        cfg,
        done.append,
        queue_size=20,
        workers=2,
        mode="process",
        pipeline=False,
        on_error=lambda p, m: errors.append(m),
    )
    pids = [r.pid for r in worker.runners if isinstance(r, ProcessFilter)]
    empty = ScanTuple.from_arrays(np.zeros((0, 3)), intensity=np.zeros(0), echo=np.zeros(0))
    try:
        worker.warm_up()
        worker.start()
        for k in range(7):
            scan = empty if k == 4 else sim_scans[k % 2]
            worker.submit(Pending("/points", k, f"f{k}", _given(scan)))
        _wait_for(lambda: len(done) + len(errors) == 7)
    finally:
        worker.stop()
    assert [d.pending.stamp_ns for d in done] == [0, 1, 2, 3, 5, 6]
    assert errors == ["scan has no points"]
    for d in done:
        want = expected[d.pending.stamp_ns % 2]
        np.testing.assert_array_equal(d.result.labels, want.labels)
        np.testing.assert_array_equal(d.result.corrected, want.corrected)
        assert len(d.result.objects) == len(want.objects)
        np.testing.assert_array_equal(d.labelled.fields["label"], want.labels)
    # Stopped: the children are gone (reaped), and so are their shared-memory blocks.
    for pid in pids:
        assert pid is not None
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_a_filter_process_that_died_is_started_again() -> None:
    scan = _scan(3)
    want = PreFilter(Config()).process(scan).labels
    runner = ProcessFilter(Config())
    try:
        np.testing.assert_array_equal(runner.process(scan).labels, want)
        first = runner.pid
        assert first is not None
        os.kill(first, 9)
        _wait_for(lambda: runner._proc is not None and runner._proc.poll() is not None)
        np.testing.assert_array_equal(runner.process(scan).labels, want)
        assert runner.restarts == 1 and runner.pid != first
        assert runner._block_path is None  # the block's name is gone once the child has it
    finally:
        runner.close()
    assert runner.pid is None


def test_a_filter_process_killed_mid_scan_fails_that_scan() -> None:
    """The scan in hand when its process dies is a failed scan named by the process."""
    runner = ProcessFilter(Config())
    try:
        runner.wait_ready()
        pid = runner.pid
        assert pid is not None
        big = _scan(5, n=400_000)
        killer = threading.Timer(0.05, os.kill, (pid, 9))
        killer.start()
        with pytest.raises(ReflectFilterError, match=f"filter process {pid} ended"):
            for _ in range(50):  # until the kill lands in a scan
                runner.process(big)
        killer.join()
    finally:
        runner.close()


def test_workers_must_be_positive() -> None:
    with pytest.raises(ConfigError, match="at least 1"):
        FilterWorker(Config(), lambda d: None, workers=0)


def test_no_block_is_left_in_shared_memory(tmp_path: Path) -> None:
    shm = Path("/dev/shm")
    if not shm.is_dir():
        pytest.skip("no /dev/shm here")
    before = set(shm.glob("reflectfilter-*"))
    runner = ProcessFilter(Config())
    try:
        runner.process(_scan(1))
        runner.process(_scan(2, n=5000))  # a larger block is made for this one
    finally:
        runner.close()
    assert set(shm.glob("reflectfilter-*")) <= before
