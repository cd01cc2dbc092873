import numba
import numpy as np

from reflectfilter.prefilter.timing import WARM_UP, Timer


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
