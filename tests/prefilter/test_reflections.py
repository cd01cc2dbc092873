import numpy as np

from reflectfilter.config import ReflectionConfig
from reflectfilter.prefilter.reflections import identify_reflections


def test_known_echo_discontinuities() -> None:
    # pulse 0: single echo; 1: two echoes 1.5 m apart; 2: two echoes 2 cm apart (one surface);
    # 3: three echoes, the first two close, the third far (listed out of range order).
    pulse = np.array([0, 1, 1, 2, 2, 3, 3, 3])
    ranges = np.array([2.0, 2.0, 3.5, 1.0, 1.02, 5.0, 2.0, 2.01])
    r = identify_reflections(pulse, ranges, ReflectionConfig(echo_distance=0.05))
    assert r.surface.tolist() == [False, True, False, False, False, False, True, False]
    assert r.affected.tolist() == [False, False, True, False, False, True, False, False]
    assert r.n_affected == 2


def test_threshold_is_respected() -> None:
    pulse = np.array([5, 5])
    ranges = np.array([1.0, 1.2])
    assert identify_reflections(pulse, ranges, ReflectionConfig(echo_distance=0.3)).n_affected == 0
    assert identify_reflections(pulse, ranges, ReflectionConfig(echo_distance=0.1)).n_affected == 1


def test_empty() -> None:
    r = identify_reflections(np.zeros(0, np.int64), np.zeros(0), ReflectionConfig())
    assert r.n_affected == 0 and r.surface.shape == (0,)


def test_fast_path_equals_the_sort_based_reference() -> None:
    from reflectfilter.prefilter.reflections import identify_reflections_reference

    rng = np.random.default_rng(0)
    cfg = ReflectionConfig()
    for pulse in (
        rng.integers(0, 3000, 6000),  # dense ids, unsorted: per-pulse slots
        rng.integers(-(2**62), 2**62, 6000) // 2**50,  # sparse ids: numbered first
        np.repeat(np.arange(3000), 2),
    ):
        ranges = rng.choice([1.0, 1.02, 2.0, 2.0, 5.0, np.nan], pulse.size)  # ties and NaN
        a = identify_reflections(pulse, ranges, cfg)
        b = identify_reflections_reference(pulse, ranges, cfg)
        assert np.array_equal(a.surface, b.surface) and np.array_equal(a.affected, b.affected)
