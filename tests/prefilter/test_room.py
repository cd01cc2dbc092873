"""The room of a scan: bounded distances to it."""

import numpy as np

from reflectfilter.prefilter.room import IcpTarget


def test_room_distances_are_exact_up_to_any_bound_beyond_the_reach() -> None:
    # A wall x = 0 sampled every 2 cm; the target's voxels (1 cm) keep every sample. Queries
    # in front of it at known distances, asked with bounds past the reach (0.5 m): the wider
    # grids answer up to 4 m, the k-d tree beyond.
    y, z = np.meshgrid(np.arange(-1, 1, 0.02), np.arange(0, 2, 0.02))
    wall = np.c_[np.zeros(y.size), y.ravel(), z.ravel()]
    target = IcpTarget(wall, 0.01, reach=0.5)
    depth = np.array([0.05, 0.3, 0.7, 1.9, 3.5, 6.0, 9.0])
    query = np.c_[depth, np.full(depth.size, 0.0), np.full(depth.size, 1.0)]
    got = target.nearest_distance(query, 7.0)
    np.testing.assert_allclose(got[:-1], depth[:-1], atol=1e-9)
    assert got[-1] > 7.0  # beyond the bound: inf, or farther
    # Each bound just short of its wall: nothing is within it (the tree's exact answer, or
    # inf, where a bound lies past the widest grid).
    assert (target.nearest_distance(query, depth - 0.01) > depth - 0.01).all()
    assert np.isinf(target.nearest_distance(query[:5], depth[:5] - 0.01)).all()
    np.testing.assert_allclose(target.nearest_distance(query), depth, atol=1e-9)
