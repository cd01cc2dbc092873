import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from reflectfilter.spatial.nearest import nearest_within, nearest_within_reference
from reflectfilter.spatial.radius import count_neighbours, count_neighbours_reference


def test_counts_match_kdtree_fixed_radius() -> None:
    rng = np.random.default_rng(2)
    pts = rng.uniform(-3, 3, (3000, 3))
    got = count_neighbours(pts, pts, 0.4, stop_at=10_000)
    want = cKDTree(pts).query_ball_point(pts, 0.4, return_length=True)
    assert np.array_equal(got, want)


def test_counts_match_kdtree_per_point_radius_and_stop() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(-3, 3, (3000, 3))
    radius = rng.uniform(0.1, 1.5, 3000)
    got = count_neighbours(pts, pts, radius, stop_at=25)
    want = cKDTree(pts).query_ball_point(pts, radius, return_length=True)
    assert np.array_equal(got, np.minimum(want, 25))


def test_negative_coordinates_and_empty_inputs() -> None:
    pts = np.array([[-0.05, -0.05, -0.05], [0.04, 0.04, 0.04]])
    assert count_neighbours(pts, pts, 0.2, 5).tolist() == [2, 2]
    assert count_neighbours(np.zeros((0, 3)), pts, 0.2, 5).shape == (0,)
    assert count_neighbours(pts, np.zeros((0, 3)), 0.2, 5).tolist() == [0, 0]
    assert count_neighbours(pts, pts, 0.2, 0).tolist() == [0, 0]


def _scan_like(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points on a few walls around a sensor, denser near it, like one lidar scan."""
    azimuth = rng.uniform(-np.pi, np.pi, n)
    elevation = rng.uniform(-0.6, 0.6, n)
    rng_m = rng.choice([1.5, 3.0, 7.0, 15.0], n) + rng.normal(0, 0.01, n)
    d = np.c_[np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth)]
    return np.c_[d * rng_m[:, None], np.sin(elevation) * rng_m] - 2.0


def test_range_adaptive_radii_on_a_scan_like_cloud() -> None:
    rng = np.random.default_rng(4)
    pts = _scan_like(rng, 20_000)
    radius = np.maximum(0.1, 0.08 * np.linalg.norm(pts + 2.0, axis=1))
    for stop in (1, 6, 21, 10_000):
        assert np.array_equal(
            count_neighbours(pts, pts, radius, stop),
            count_neighbours_reference(pts, pts, radius, stop),
        )


def test_points_in_scan_order_are_decided_beside_themselves_with_the_same_counts() -> None:
    # A scan line: each point's neighbours lie beside it in the array, so the scan-order
    # pass decides most of them; its counts must equal those of the cell search alone (a
    # copy of the points as reference skips that pass) and of the k-d tree.
    rng = np.random.default_rng(8)
    t = np.linspace(0, 20, 40_000)
    line = np.c_[np.cos(t) * 3, np.sin(t) * 3, 0.05 * np.floor(t)] + rng.normal(
        0, 0.002, (40_000, 3)
    )
    line[::97] = np.nan
    radius = np.full(len(line), 0.02)
    radius[::13] = 0.0
    for stop in (1, 5, 16):
        shared = count_neighbours(line, line, radius, stop)
        assert np.array_equal(shared, count_neighbours(line, line.copy(), radius, stop))
        assert np.array_equal(shared, count_neighbours_reference(line, line, radius, stop))
        assert (shared == stop).mean() > 0.5


def test_parallel_and_serial_paths_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    from reflectfilter.spatial import radius

    rng = np.random.default_rng(5)
    pts = _scan_like(rng, 6000)
    serial = count_neighbours(pts, pts, 0.3, 21)
    monkeypatch.setattr(radius, "PARALLEL_MIN_QUERIES", 1)
    assert np.array_equal(count_neighbours(pts, pts, 0.3, 21), serial)


def test_separate_query_and_reference_sets() -> None:
    rng = np.random.default_rng(6)
    ref = rng.uniform(-1, 1, (2000, 3))
    query = rng.uniform(-1.5, 1.5, (700, 3))  # partly outside the reference's box
    radius = rng.uniform(0.05, 0.5, 700)
    want = cKDTree(ref).query_ball_point(query, radius, return_length=True)
    assert np.array_equal(count_neighbours(query, ref, radius, 10**6), want)


def test_exact_at_the_radius_and_at_cell_boundaries() -> None:
    # Points exactly one radius apart along an axis count (distance <= radius); so do points
    # that straddle cell boundaries at every multiple of the cell size.
    r = 0.25
    line = np.c_[np.arange(-8, 9) * r, np.zeros(17), np.zeros(17)]
    got = count_neighbours(line, line, r, 100)
    assert got.tolist() == count_neighbours_reference(line, line, r, 100).tolist()
    assert got[1:-1].tolist() == [3] * 15 and got[0] == got[-1] == 2


def test_radii_of_one_band_count_at_their_own_radius_across_cells() -> None:
    # One band (radii 0.1 to 0.19, cells of the largest): lattice neighbours exactly at a
    # query's radius, in the own cell and in cells beyond a face, edge and corner, count;
    # those just beyond it do not. Hand count: spacing 0.1, radius 0.1 reaches the 6 axis
    # neighbours, radius √2·0.1 also the 12 diagonal ones, √3·0.1 the 8 corners too.
    g = np.arange(-6, 7) * 0.1
    lattice = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    inner = np.flatnonzero((np.abs(lattice) < 0.45).all(axis=1))
    radius = np.full(lattice.shape[0], 0.19)
    picks = np.array_split(inner, 4)
    for part, r in zip(picks, (0.1, np.sqrt(2) * 0.1, np.sqrt(3) * 0.1, 0.0999), strict=True):
        radius[part] = r
    got = count_neighbours(lattice, lattice, radius, 1000)
    want = count_neighbours_reference(lattice, lattice, radius, 1000)
    assert np.array_equal(got, want)
    # The kd-tree and the lattice agree on the hand counts wherever the rounding of the
    # lattice leaves a neighbour exactly at the radius.
    assert set(got[picks[3]].tolist()) == {1}
    assert 7 in got[picks[0]].tolist() and 19 in got[picks[1]].tolist()


def test_zero_radius_counts_duplicates_and_non_finite_points_have_none() -> None:
    pts = np.array([[0.0, 0, 0], [0.0, 0, 0], [1.0, 0, 0], [np.nan, 0, 0], [np.inf, 0, 0]])
    radius = np.array([0.0, 0.5, 0.0, 0.5, 0.5])
    assert count_neighbours(pts, pts, radius, 10).tolist() == [2, 2, 1, 0, 0]
    assert count_neighbours_reference(pts, pts, radius, 10).tolist() == [2, 2, 1, 0, 0]


def test_negative_radius_is_an_error() -> None:
    with pytest.raises(ValueError, match="non-negative"):
        count_neighbours(np.zeros((1, 3)), np.zeros((1, 3)), -1.0, 3)


def test_far_apart_points_fall_back_to_the_tree() -> None:
    # 21 bits of 1 cm cells span 20 km: beyond that the tree answers, with the same counts.
    pts = np.array([[0.0, 0, 0], [0.005, 0, 0], [5e4, 0, 0], [5e4 + 0.005, 0, 0]])
    assert count_neighbours(pts, pts, 0.01, 10).tolist() == [2, 2, 2, 2]


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 120),
    seed=st.integers(0, 2**32 - 1),
    scale=st.sampled_from([0.3, 3.0, 300.0]),
    stop=st.integers(1, 30),
)
def test_matches_reference_on_random_clouds(n: int, seed: int, scale: float, stop: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.normal(0, scale, (n, 3)).round(2)  # rounding makes duplicates and ties
    radius = rng.uniform(0.01, 1.0, n) * scale
    assert np.array_equal(
        count_neighbours(pts, pts, radius, stop), count_neighbours_reference(pts, pts, radius, stop)
    )


def test_clusters_equal_the_all_pairs_form() -> None:
    from reflectfilter.spatial.clusters import connected_within, connected_within_reference

    rng = np.random.default_rng(7)
    pts = _scan_like(rng, 4000)
    tol = np.maximum(0.05, 0.06 * np.linalg.norm(pts + 2.0, axis=1))  # reach too wide: tree
    assert np.array_equal(connected_within(pts, tol), connected_within_reference(pts, tol))
    plane = np.c_[rng.uniform(0, 1, (3000, 2)), np.zeros(3000)] + [3.0, -1.0, 0.5]
    plane = np.vstack([plane, plane[:500] + [2.0, 0, 0]])  # two patches, one pair of clusters
    for spread in (0.0, 0.5, 1.5):  # equal, mixed and widely mixed tolerances
        tol = 0.02 * (1 + spread * rng.uniform(0, 1, plane.shape[0]))
        got = connected_within(plane, tol)
        assert np.array_equal(got, connected_within_reference(plane, tol))
    assert connected_within(np.zeros((0, 3)), np.zeros(0)).shape == (0,)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 150), seed=st.integers(0, 2**32 - 1), wide=st.booleans())
def test_clusters_match_reference_on_random_clouds(n: int, seed: int, wide: bool) -> None:
    from reflectfilter.spatial.clusters import connected_within, connected_within_reference

    rng = np.random.default_rng(seed)
    pts = rng.normal(0, 1, (n, 3)).round(2)  # duplicates and exact ties
    tol = rng.uniform(0.05, 1.0 if wide else 0.1, n).round(2)
    assert np.array_equal(connected_within(pts, tol), connected_within_reference(pts, tol))


# --- k nearest within a radius -------------------------------------------------------------


def test_nearest_within_equals_the_kdtree_query() -> None:
    rng = np.random.default_rng(5)
    ref = rng.normal(size=(4000, 3))
    query = rng.normal(size=(500, 3))
    for k in (1, 4, 16):
        d, i = nearest_within(query, ref, 0.3, k)
        d_ref, i_ref = cKDTree(ref).query(query, k=k, distance_upper_bound=0.3)
        np.testing.assert_array_equal(i, np.asarray(i_ref).reshape(-1, k))
        np.testing.assert_allclose(d, np.asarray(d_ref).reshape(-1, k))


def test_nearest_within_skips_non_finite_points() -> None:
    ref = np.array([[0.0, 0, 0], [np.nan, 0, 0], [0.1, 0, 0]])
    query = np.array([[0.0, 0, 0], [np.inf, 0, 0]])
    d, i = nearest_within(query, ref, 0.5, 3)
    assert i.tolist() == [[0, 2, 3], [3, 3, 3]]
    assert np.isinf(d[1]).all() and d[0, 2] == np.inf
    _, i_ref = nearest_within_reference(query, ref, 0.5, 3)
    np.testing.assert_array_equal(i, i_ref)


def test_nearest_within_rejects_a_bad_radius() -> None:
    with pytest.raises(ValueError, match="radius"):
        nearest_within(np.zeros((1, 3)), np.zeros((1, 3)), 0.0, 1)


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(0, 300),
    m=st.integers(0, 60),
    seed=st.integers(0, 2**32 - 1),
    radius=st.floats(0.01, 2.0),
    k=st.integers(1, 8),
)
def test_nearest_within_matches_reference_on_random_clouds(
    n: int, m: int, seed: int, radius: float, k: int
) -> None:
    rng = np.random.default_rng(seed)
    ref, query = rng.random((n, 3)), rng.random((m, 3))
    d, i = nearest_within(query, ref, radius, k)
    d_ref, i_ref = nearest_within_reference(query, ref, radius, k)
    np.testing.assert_array_equal(i, i_ref)
    np.testing.assert_allclose(d, d_ref)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(0, 2**31 - 1), st.floats(1.0, 200.0))
def test_clusters_with_tolerances_far_apart_equal_the_kdtree_form(seed: int, spread: float) -> None:
    """Tolerances spanning more than the cell reach (ranges 1 to 30 m): taken in bands."""
    from reflectfilter.spatial.clusters import connected_within, connected_within_reference

    rng = np.random.default_rng(seed)
    pts = np.vstack([rng.normal(c, 0.3, (150, 3)) for c in rng.uniform(-3, 3, (4, 3))])
    tol = 0.01 * np.exp(rng.uniform(0, np.log(spread), len(pts)))
    np.testing.assert_array_equal(connected_within(pts, tol), connected_within_reference(pts, tol))


@pytest.mark.parametrize("parallel", [False, True])
def test_nearest_within_dense_with_duplicates_equals_brute_force(
    parallel: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Hundreds of points within the radius (the far cells are ruled out by the k-th found)
    # and exact duplicates, which tie: the lower index comes first.
    import reflectfilter.spatial.nearest as nearest

    monkeypatch.setattr(nearest, "PARALLEL_QUERIES", 1 if parallel else 10**9)
    rng = np.random.default_rng(11)
    base = rng.random((6000, 3)) * [1.0, 1.0, 0.05]
    ref = np.vstack([base, base[:1500]])
    query = rng.random((300, 3)) * [1.0, 1.0, 0.05]
    radius, k = 0.1, 12
    d, i = nearest_within(query, ref, radius, k)
    for q in range(query.shape[0]):
        e = ref - query[q]
        d2 = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2]
        inside = np.flatnonzero(d2 < radius * radius)
        best = inside[np.lexsort((inside, d2[inside]))][:k]
        np.testing.assert_array_equal(i[q, : best.size], best)
        np.testing.assert_array_equal(d[q, : best.size], np.sqrt(d2[best]))
        assert (i[q, best.size :] == ref.shape[0]).all()


def test_radius_bands_split_at_powers_of_two_of_the_smallest() -> None:
    from reflectfilter.spatial.radius import _bands

    below = np.nextafter(1.0, 0.0)
    ratio = np.array([1.0, 2 * below, 2.0, 4 * below, 4.0, 1.5])
    radius = 0.1 * ratio
    order, starts = _bands(np.zeros((6, 3)), radius, np.ones(6, bool))
    band = np.empty(6, np.int64)
    for b in range(starts.size - 1):
        band[order[starts[b] : starts[b + 1]]] = b
    assert band.tolist() == [0, 0, 1, 1, 2, 0]
