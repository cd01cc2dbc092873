import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from reflectfilter.spatial.geometry import Plane, Rectangle
from reflectfilter.spatial.outline import (
    SPACING_QUERIES,
    _nearest_along,
    convex_hull_2d,
    even_sample,
    nearest_along_reference,
    sample_spacing,
)


def test_plane_fit_recovers_known_plane() -> None:
    rng = np.random.default_rng(1)
    uv = rng.uniform(-1, 1, (200, 2))
    pts = np.c_[uv, np.full(200, 2.0)]
    plane = Plane.fit(pts).facing(np.zeros(3))
    assert np.allclose(plane.normal, [0, 0, -1])
    assert np.isclose(plane.d, 2.0)


def test_rectangle_known_corners_and_size() -> None:
    # A 0.6 x 0.4 m pane in the plane x = 2, densely sampled.
    g = np.stack(np.meshgrid(np.linspace(-0.3, 0.3, 61), np.linspace(-0.2, 0.2, 41)), -1)
    pts = np.c_[np.full(g.shape[0] * g.shape[1], 2.0), g.reshape(-1, 2)]
    plane = Plane.fit(pts).facing(np.zeros(3))
    rect = Rectangle.from_points(plane, pts)
    assert np.isclose(rect.width, 0.6) and np.isclose(rect.height, 0.4)
    corners = rect.corners()
    assert np.allclose(np.sort(corners[:, 1]), [-0.3, -0.3, 0.3, 0.3])
    assert np.allclose(np.sort(corners[:, 2]), [-0.2, -0.2, 0.2, 0.2])
    assert np.allclose(corners[:, 0], 2.0)


@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5), st.floats(-3, 3))
def test_reflection_is_an_involution(a: float, b: float, c: float, d: float) -> None:
    n = np.array([a, b, c])
    if np.linalg.norm(n) < 1e-3:
        n = np.array([1.0, 0, 0])
    plane = Plane(n / np.linalg.norm(n), d)
    pts = np.random.default_rng(0).normal(size=(20, 3))
    assert np.allclose(plane.reflect(plane.reflect(pts)), pts)
    # The plane is the perpendicular bisector of a point and its image.
    mid = (pts + plane.reflect(pts)) / 2
    assert np.allclose(plane.signed_distance(mid), 0, atol=1e-9)
    homo = np.c_[pts, np.ones(20)] @ plane.reflection_matrix().T
    assert np.allclose(homo[:, :3], plane.reflect(pts))


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 400),
    seed=st.integers(0, 2**32 - 1),
    aspect=st.sampled_from([1.0, 0.1, 0.001]),
    k=st.integers(1, 10),
)
def test_nearest_along_equals_the_kdtree_form(n: int, seed: int, aspect: float, k: int) -> None:
    rng = np.random.default_rng(seed)
    uv = rng.normal(size=(n, 2)) * [1.0, aspect]
    kk = min(k, n - 1)
    every = np.arange(n, dtype=np.int64)
    np.testing.assert_array_equal(_nearest_along(uv, kk, every), nearest_along_reference(uv, kk))
    some = np.unique(rng.integers(0, n, max(1, n // 3))).astype(np.int64)
    np.testing.assert_array_equal(
        _nearest_along(uv, kk, some), nearest_along_reference(uv, kk, some)
    )


def test_sample_spacing_of_a_scan_grid_and_of_duplicates() -> None:
    rng = np.random.default_rng(2)
    g = np.stack(np.meshgrid(np.arange(30) * 0.04, np.arange(12) * 0.015), -1).reshape(-1, 2)
    g = g + rng.normal(0, 1e-4, g.shape)
    np.testing.assert_allclose(sample_spacing(g), [0.04, 0.015], atol=1e-3)
    dup = np.vstack([g, g])  # each point twice: a neighbour at distance 0 along both axes
    assert sample_spacing(dup).tolist() == [0.0, 0.0]


def test_sample_spacing_of_many_points_measures_a_subset_whatever_their_order() -> None:
    # 12,000 hits of a scan grid, 2 cm by 5 mm, jittered: more than are measured.
    rng = np.random.default_rng(3)
    g = np.stack(np.meshgrid(np.arange(200) * 0.02, np.arange(60) * 0.005), -1).reshape(-1, 2)
    g = g + rng.normal(0, 2e-4, g.shape)
    assert g.shape[0] > SPACING_QUERIES
    got = sample_spacing(g)
    np.testing.assert_allclose(got, [0.02, 0.005], rtol=0.05)
    every = np.median(nearest_along_reference(g, 8), axis=0)  # measured at every point
    np.testing.assert_allclose(got, every, rtol=0.01)
    assert sample_spacing(g[rng.permutation(g.shape[0])]).tolist() == got.tolist()


@settings(max_examples=60, deadline=None)
@given(n=st.integers(3, 300), seed=st.integers(0, 2**32 - 1), flat=st.sampled_from([1.0, 0.01]))
def test_convex_hull_has_qhulls_corners(n: int, seed: int, flat: float) -> None:
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(seed)
    uv = rng.normal(size=(n, 2)) * [1.0, flat]
    ours = convex_hull_2d(uv)
    theirs = uv[ConvexHull(uv).vertices]
    assert {tuple(p) for p in ours} == {tuple(p) for p in theirs}
    # Counter-clockwise: every turn is to the left.
    a, b, c = ours, np.roll(ours, -1, axis=0), np.roll(ours, -2, axis=0)
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    assert (cross > 0).all()


def test_convex_hull_of_points_on_a_line_is_its_two_ends() -> None:
    line = np.array([[0.0, 0.0], [2.0, 2.0], [1.0, 1.0]])
    assert sorted(convex_hull_2d(line).tolist()) == [[0.0, 0.0], [2.0, 2.0]]


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 3000), k=st.integers(1, 500), seed=st.integers(0, 2**32 - 1))
def test_even_sample_takes_the_same_points_in_any_order(n: int, k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = np.round(rng.normal(size=(n, 3)), 2)  # rounded: ties in the first coordinates
    perm = rng.permutation(n)
    a = pts[even_sample(pts, k)]
    b = pts[perm][even_sample(pts[perm], k)]
    assert len(a) == n if n <= k else 0 < len(a) <= k  # every point, or at most k
    assert sorted(map(tuple, a)) == sorted(map(tuple, b))
