"""The per-stage peak memory of the timer, against allocations of a known size."""

import sys

import numba
import numpy as np
import pytest

from reflectfilter.prefilter.pipeline import PreFilter
from reflectfilter.prefilter.timing import WARM_UP, Timer, high_water_mb, reset_high_water
from reflectfilter.scan import ScanTuple

MB = 1 << 20


def _resettable() -> bool:
    return sys.platform.startswith("linux") and high_water_mb() is not None and reset_high_water()


@pytest.mark.skipif(not _resettable(), reason="needs Linux's /proc/self/clear_refs")
def test_each_stage_sees_its_own_peak_not_an_earlier_one() -> None:
    timer = Timer()
    with timer.stage("quiet"):
        pass
    with timer.stage("big"):
        block = np.ones(300 * MB // 8)  # written, so resident: 300 MB
        del block
    with timer.stage("after"):
        small = np.ones(MB // 8)
        del small
    mb = timer.memory_mb
    assert mb["big"] - mb["quiet"] >= 290
    # The mark was reset when "after" began: the freed 300 MB are not its peak.
    assert mb["big"] - mb["after"] >= 250
    assert mb["process"] >= mb["big"]


def test_a_stage_entered_twice_keeps_the_larger_peak_and_adds_its_times() -> None:
    timer = Timer()
    for size in (80, 1):
        with timer.stage("s"):
            block = np.ones(size * MB // 8)
            del block
    assert list(timer.ms) == ["s"] and timer.ms["s"] > 0
    if _resettable():
        with timer.stage("t"):
            pass
        assert timer.memory_mb["s"] - timer.memory_mb["t"] >= 70


def test_objects_json_carries_memory_beside_the_unchanged_timings() -> None:
    rng = np.random.default_rng(0)
    scan = ScanTuple.from_arrays(
        rng.random((500, 3)) + 1.0, intensity=np.ones(500), echo=np.ones(500), beam=np.arange(500)
    )
    doc = PreFilter().process(scan).objects_json()
    assert {"distance_threshold", "outlier", "total"} <= set(doc["timing_ms"])
    if _resettable():
        stages = set(doc["timing_ms"]) - {"total", WARM_UP}
        assert set(doc["memory_mb"]) == stages | {"process"}
        assert all(v > 0 for v in doc["memory_mb"].values())
        assert doc["memory_mb"]["process"] >= max(doc["memory_mb"].values())


def test_compiling_a_kernel_counts_as_warm_up_not_as_the_stage() -> None:
    @numba.njit  # defined here, so that no cache holds it: the first call compiles
    def twice(x: np.ndarray) -> np.ndarray:
        return x * 2.0

    timer = Timer()
    with timer.stage("first"):
        twice(np.ones(3))
    with timer.stage("second"):
        twice(np.ones(3))
    assert timer.ms[WARM_UP] > 0
    # The stage's own work is a multiplication of three numbers; the compile took longer.
    assert timer.ms["first"] < timer.ms[WARM_UP]
    assert set(timer.ms) == {"first", "second", WARM_UP}


def test_a_stage_without_kernels_to_load_has_no_warm_up() -> None:
    timer = Timer()
    with timer.stage("plain"):
        sum(range(100))
    with timer.stage("plain"):
        sum(range(100))
    assert set(timer.ms) == {"plain"}
