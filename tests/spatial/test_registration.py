import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from reflectfilter.spatial.registration import ReachGrid, ReachGridReference


def _corner(rng: np.random.Generator, n: int = 1500) -> np.ndarray:
    """Samples of a floor and two walls meeting in a corner: a shape that pins all six
    degrees of freedom (no plane alone does)."""
    u = rng.uniform(0, 3, (n, 2))
    floor = np.c_[u, np.zeros(n)]
    wall_x = np.c_[np.zeros(n), u]
    wall_y = np.c_[u[:, 0], np.zeros(n), u[:, 1]]
    out: np.ndarray = np.vstack([floor, wall_x, wall_y])
    return out


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    reach=st.floats(0.05, 2.0),
    spread=st.floats(0.5, 50.0),
)
def test_nearest_within_reach_equals_a_kd_tree(seed: int, reach: float, spread: float) -> None:
    rng = np.random.default_rng(seed)
    ref = rng.uniform(-spread, spread, (400, 3))
    ref[:100, 2] = 0.0  # a plane: many points on a few cells
    query = np.vstack([rng.uniform(-1.2 * spread, 1.2 * spread, (300, 3)), ref[:50] + 0.01])
    got = ReachGrid(ref, reach).nearest_distance(query)
    want, _ = cKDTree(ref).query(query, distance_upper_bound=reach)
    assert np.array_equal(np.isinf(got), np.isinf(want))
    finite = np.isfinite(want)
    assert np.allclose(got[finite], want[finite], rtol=0, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), reach=st.floats(0.1, 2.0))
def test_nearest_within_a_bound_per_query_equals_a_kd_tree(seed: int, reach: float) -> None:
    # Each query asks only up to its own bound (below or above the reach): nearer than the
    # lesser of the two is exact, anything else inf, as the plain form says.
    rng = np.random.default_rng(seed)
    ref = rng.uniform(-3, 3, (500, 3))
    query = rng.uniform(-4, 4, (400, 3))
    upper = rng.uniform(0.0, 2 * reach, 400)
    got = ReachGrid(ref, reach).nearest_distance(query, upper)
    want, _ = cKDTree(ref).query(query)
    inside = want < np.minimum(upper, reach)
    assert np.array_equal(np.isfinite(got), inside)
    assert np.allclose(got[inside], want[inside], rtol=0, atol=1e-12)
    plain = ReachGridReference(ref, reach).nearest_distance(query, upper)
    assert np.array_equal(np.isfinite(plain), inside)


def test_far_and_non_finite_queries_find_nothing() -> None:
    grid = ReachGrid(np.array([[0.0, 0, 0], [0.2, 0, 0]]), 0.5)
    query = np.array([[1e9, 0, 0], [np.nan, 0, 0], [0.0, -1e12, 0], [0.3, 0, 0]])
    assert grid.nearest_distance(query).round(6).tolist() == [np.inf, np.inf, np.inf, 0.1]


def test_small_bounds_far_and_at_the_edges_of_the_grid() -> None:
    # Bounds within one fine cell (the coarse occupancy is not asked then): queries far
    # outside the points' box, just beyond its faces, and on points find what a k-d tree does.
    rng = np.random.default_rng(4)
    ref = rng.uniform(0, 2, (300, 3))
    query = np.r_[
        ref[:50] + rng.normal(0, 0.05, (50, 3)),
        rng.uniform(-0.3, 2.3, (200, 3)),
        [[-50.0, 1, 1], [1.0, 1, 80], [2.2, 2.2, 2.2]],
    ]
    upper = rng.uniform(0.0, 0.2, query.shape[0])
    got = ReachGrid(ref, 0.5).nearest_distance(query, upper)
    want, _ = cKDTree(ref).query(query)
    inside = want < upper
    assert np.array_equal(np.isfinite(got), inside) and inside.sum() > 20
    assert np.allclose(got[inside], want[inside], rtol=0, atol=1e-12)


def test_a_box_too_wide_for_the_cell_keys_is_still_answered() -> None:
    ref = np.array([[0.0, 0, 0], [5e6, 0, 0]])
    grid = ReachGrid(ref, 0.5)
    assert not grid.fits
    assert grid.nearest_distance(np.array([[5e6, 0.3, 0]])).round(6).tolist() == [0.3]
    assert grid.register(ref, 0.5, 10) is None


def test_icp_recovers_a_known_rigid_motion() -> None:
    rng = np.random.default_rng(7)
    room = _corner(rng, 8000)  # 3 cm apart: the sampling floor of point-to-point ICP
    truth = np.eye(4)
    truth[:3, :3] = Rotation.from_euler("xyz", [2.0, -1.5, 3.0], degrees=True).as_matrix()
    truth[:3, 3] = [0.08, -0.05, 0.04]
    # The source: other samples of the same room, moved by the inverse of the truth, so
    # that registering it back must give the truth.
    sample = _corner(np.random.default_rng(8), 400)
    inv = np.linalg.inv(truth)
    source = sample @ inv[:3, :3].T + inv[:3, 3]
    r = ReachGrid(room, 0.5).register(source, 0.5, 60)
    assert r is not None and r.converged
    assert np.abs(r.transform[:3, 3] - truth[:3, 3]).max() < 0.01
    angle = Rotation.from_matrix(r.transform[:3, :3] @ truth[:3, :3].T).magnitude()
    assert np.rad2deg(angle) < 0.3


def test_icp_without_correspondences_does_not_converge() -> None:
    grid = ReachGrid(_corner(np.random.default_rng(1)), 0.5)
    r = grid.register(np.full((50, 3), 20.0), 0.5, 30)
    assert r is not None and not r.converged and r.correspondences == 0
    assert np.array_equal(r.transform, np.eye(4))


def test_icp_on_the_grid_equals_its_k_d_tree_form() -> None:
    rng = np.random.default_rng(3)
    room = _corner(rng, 3000)
    truth = Rotation.from_euler("xyz", [1.0, 2.0, -4.0], degrees=True).as_matrix()
    source = _corner(np.random.default_rng(4), 300) @ truth.T + [0.1, 0.05, -0.08]
    source = np.vstack([source, rng.uniform(10, 20, (50, 3))])  # far: no correspondence
    fast = ReachGrid(room, 0.5).register(source, 0.5, 40)
    plain = ReachGridReference(room, 0.5).register(source, 0.5, 40)
    assert fast is not None and plain is not None
    assert (fast.iterations, fast.converged, fast.correspondences) == (
        plain.iterations,
        plain.converged,
        plain.correspondences,
    )
    assert np.allclose(fast.transform, plain.transform, rtol=0, atol=1e-9)
