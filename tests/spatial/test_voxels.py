import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reflectfilter.spatial.voxels import voxel_centroids


def _sorted(points: np.ndarray) -> np.ndarray:
    return points[np.lexsort(points.T[::-1])]


def _small_gicp(points: np.ndarray, size: float) -> np.ndarray:
    small_gicp = pytest.importorskip("small_gicp")
    cloud = small_gicp.voxelgrid_sampling(small_gicp.PointCloud(points), size)
    return np.asarray(cloud.points())[:, :3]


def test_centroids_equal_small_gicps_voxel_grid() -> None:
    rng = np.random.default_rng(3)
    pts = rng.normal(0, 2.0, (20_000, 3))
    ours = _sorted(voxel_centroids(pts, 0.1))
    theirs = _sorted(_small_gicp(pts, 0.1))
    assert ours.shape == theirs.shape
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)


def test_order_of_first_appearance_and_non_finite_points_left_out() -> None:
    pts = np.array([[1.01, 0, 0], [0.01, 0, 0], [np.nan, 0, 0], [1.03, 0, 0], [0, np.inf, 0]])
    np.testing.assert_allclose(voxel_centroids(pts, 0.05), [[1.02, 0, 0], [0.01, 0, 0]])


def test_empty_input_and_a_bad_size() -> None:
    assert voxel_centroids(np.zeros((0, 3)), 0.05).shape == (0, 3)
    with pytest.raises(ValueError, match="voxel size"):
        voxel_centroids(np.zeros((1, 3)), 0.0)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 400), seed=st.integers(0, 2**32 - 1), size=st.floats(0.01, 1.0))
def test_shuffling_points_keeps_the_voxels(n: int, seed: int, size: float) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-3, 3, (n, 3))
    a = _sorted(voxel_centroids(pts, size))
    b = _sorted(voxel_centroids(pts[rng.permutation(n)], size))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_a_mask_selects_as_indexing_does() -> None:
    rng = np.random.default_rng(9)
    pts = rng.uniform(-2, 2, (3000, 3))
    mask = rng.random(3000) < 0.4
    np.testing.assert_array_equal(voxel_centroids(pts, 0.2, mask), voxel_centroids(pts[mask], 0.2))
