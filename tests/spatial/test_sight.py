"""The direction grid built once per scan against the per-call search and a k-d tree."""

import numpy as np
import pytest

from reflectfilter.spatial.nearest import nearest_within
from reflectfilter.spatial.sight import DirectionGrid, unit_rays
from reflectfilter.spatial.sight_reference import DirectionGridReference, unit_rays_reference


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1)[:, None]


def _check_summary(
    got: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    index: np.ndarray,
    ranges: np.ndarray,
    q_rng: np.ndarray,
) -> None:
    """A summary against the one computed from the k nearest returns ``index`` (the number
    of returns where none): nearest and farthest range, and the return nearest in range to
    each query's (ties to the first in the nearest-first order) with its gap."""
    low, high, src, gap = got
    n = ranges.shape[0]
    found = index < n
    nbr = np.where(found, ranges[np.minimum(index, n - 1)], np.nan)
    assert np.array_equal(low, np.where(found, nbr, np.inf).min(axis=1))
    assert np.array_equal(high, np.where(found, nbr, -np.inf).max(axis=1))
    d = np.abs(np.where(found, nbr, np.inf) - q_rng[:, None])
    best = np.argmin(d, axis=1)
    rows = np.arange(index.shape[0])
    assert np.array_equal(gap, d[rows, best])
    assert np.array_equal(src, np.where(found.any(axis=1), index[rows, best], -1))


def _lattice_directions() -> np.ndarray:
    # A scanner's regular grid of azimuth and elevation: many neighbours at equal angles.
    az, el = np.meshgrid(np.deg2rad(np.arange(-60, 60, 0.4)), np.deg2rad(np.arange(-15, 15, 1.0)))
    az, el = az.ravel(), el.ravel()
    return np.c_[np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]


@pytest.mark.parametrize("radius,k", [(0.005, 4), (0.03, 16), (0.1, 7)])
def test_look_equals_the_per_call_search_with_its_ties(radius: float, k: int) -> None:
    rng = np.random.default_rng(5)
    dirs = _lattice_directions()
    ranges = rng.uniform(1, 20, dirs.shape[0])
    query = np.r_[dirs[::37], _unit(rng.normal(size=(500, 3))), [[np.nan, 0, 0], [0, 0, 0]]]
    index, first = DirectionGrid(dirs, radius).look(query, ranges, k)
    _, want = nearest_within(query, dirs, radius, k)
    assert np.array_equal(index, want)
    found = want < dirs.shape[0]
    low = np.where(found, ranges[np.minimum(want, dirs.shape[0] - 1)], np.inf).min(axis=1)
    assert np.array_equal(first, low)
    assert np.isinf(first[-2:]).all() and (index[-2:] == dirs.shape[0]).all()


def test_look_equals_the_kdtree_reference_and_empty_grids() -> None:
    rng = np.random.default_rng(6)
    dirs = _unit(rng.normal(size=(20_000, 3)))
    ranges = rng.uniform(1, 20, dirs.shape[0])
    query = _unit(rng.normal(size=(3000, 3)))
    got = DirectionGrid(dirs, 0.04).look(query, ranges, 16)
    want = DirectionGridReference(dirs, 0.04).look(query, ranges, 16)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    assert (got[0] < dirs.shape[0]).sum(axis=1).max() == 16  # the cap is reached
    index, first = DirectionGrid(np.zeros((0, 3)), 0.04).look(query[:3], np.zeros(0), 2)
    assert (index == 0).all() and np.isinf(first).all()
    with pytest.raises(ValueError):
        DirectionGrid(dirs, 0.0)


def test_summary_reduces_what_the_kdtree_finds() -> None:
    # Least, greatest and nearest-in-range of the neighbours, computed from the reference's
    # table by hand; integer ranges make ties in range, broken by the nearest-first order.
    rng = np.random.default_rng(8)
    dirs = _lattice_directions()
    ranges = rng.integers(1, 6, dirs.shape[0]).astype(np.float64)
    query = np.r_[_unit(rng.normal(size=(800, 3))), dirs[::53], [[0.0, 0, 0]]]
    q_rng = rng.uniform(0, 7, query.shape[0])
    low, high, src, gap = DirectionGrid(dirs, 0.03).summary(query, q_rng, ranges, 9)
    index, _ = DirectionGridReference(dirs, 0.03).look(query, ranges, 9)
    found = index < dirs.shape[0]
    _check_summary((low, high, src, gap), index, ranges, q_rng)
    assert src[-1] == -1 and np.isinf(gap[-1]) and found.any(axis=1).sum() > 200
    plain = DirectionGridReference(dirs, 0.03).summary(query, q_rng, ranges, 9)
    for got, want in zip((low, high, src, gap), plain, strict=True):
        assert np.array_equal(got, want)


def test_unit_rays_round_as_numpy_and_drop_points_at_no_distance() -> None:
    rng = np.random.default_rng(7)
    xyz = rng.normal(0, 30, (5000, 3))
    xyz[[3, 9, 11]] = [[1.0, 2.0, 3.0], [np.nan, 0, 0], [np.inf, 0, 0]]
    origin = np.array([1.0, 2.0, 3.0])
    got, want = unit_rays(xyz, origin), unit_rays_reference(xyz, origin)
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w)
    assert got[2].size == 4997 and not {3, 9, 11} & set(got[2].tolist())


def _wall_scene() -> tuple[np.ndarray, np.ndarray]:
    """A sensor at the origin sees a wall at x = 10 and, in front of it, a narrow post at
    x = 2 covering the directions |y / x| < 0.1: directions and ranges."""
    ys, zs = np.meshgrid(np.arange(-8, 8, 0.02), np.arange(-0.2, 0.2, 0.02))
    wall = np.c_[np.full(ys.size, 10.0), ys.ravel(), zs.ravel()]
    py, pz = np.meshgrid(np.arange(-0.2, 0.2, 0.004), np.arange(-0.04, 0.04, 0.004))
    post = np.c_[np.full(py.size, 2.0), py.ravel(), pz.ravel()]
    seen = np.r_[wall[np.abs(wall[:, 1] / wall[:, 0]) >= 0.1], post]
    r = np.linalg.norm(seen, axis=1)
    return seen / r[:, None], r


def test_crossings_of_a_seen_wall_and_of_a_shadow() -> None:
    dirs, ranges = _wall_scene()
    step = 0.002
    grid = DirectionGrid(dirs, step * 5)
    start = np.array(
        [
            [8.0, 3.0, 0.0],  # towards (12, 3.5): through the wall at x = 10
            [3.0, 1.0, 0.0],  # towards (3, 0): out of free space into the post's shadow
            [3.0, 1.0, 0.0],  # towards (3, 0.5): stays in free space before the wall
        ]
    )
    end = np.array([[12.0, 3.5, 0.0], [3.0, 0.0, 0.0], [3.0, 0.5, 0.0]])
    out = grid.crossings(start, end, np.zeros(3), ranges, 12, 16, (0.1, 1.0, step))
    # The wall is crossed; the shadow is entered beside the post, not through a surface;
    # nothing says the last one passes beside a surface.
    assert out.tolist() == [True, False, True]


def test_look_and_summary_in_crowded_and_sparse_directions() -> None:
    # Queries with at most k, between k and WITHIN × k, and more directions within the
    # radius (each search path), on duplicated directions (exact ties): the answer of the
    # per-call search, counted by brute force.
    rng = np.random.default_rng(11)
    dense = _unit(np.array([1.0, 0, 0]) + rng.normal(0, 0.01, (3000, 3)))
    sparse = _unit(np.array([0.0, 1, 0]) + rng.normal(0, 0.2, (3000, 3)))
    dirs = np.r_[dense, sparse, dense[:500]]
    ranges = rng.integers(1, 9, dirs.shape[0]).astype(np.float64)
    query = np.r_[dense[::50], sparse[::20], _unit(rng.normal(size=(200, 3)))]
    radius, k = 0.02, 8
    d2 = ((query[:, None, :] - dirs[None, :, :]) ** 2).sum(axis=2)
    within = (d2 < radius**2).sum(axis=1)
    assert (within <= k).any() and ((within > k) & (within <= 4 * k)).any()
    assert (within > 4 * k).any()
    index, first = DirectionGrid(dirs, radius).look(query, ranges, k)
    _, want = nearest_within(query, dirs, radius, k)
    assert np.array_equal(index, want)
    found = want < dirs.shape[0]
    nbr = np.where(found, ranges[np.minimum(want, dirs.shape[0] - 1)], np.nan)
    assert np.array_equal(first, np.where(found, nbr, np.inf).min(axis=1))
    q_rng = rng.uniform(0, 10, query.shape[0])
    _check_summary(
        DirectionGrid(dirs, radius).summary(query, q_rng, ranges, k), want, ranges, q_rng
    )
