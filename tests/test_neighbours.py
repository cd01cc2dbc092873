import numpy as np
from scipy.spatial import cKDTree

from reflectfilter.neighbours import count_neighbours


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
