"""The outline helpers against independent answers: scipy's Qhull and numpy's lexsort."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from reflectfilter.spatial.outline import convex_hull_2d, coordinate_order, even_sample


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000), st.integers(3, 2000), st.sampled_from(["spread", "grid", "thin"]))
def test_hull_corners_are_qhulls(seed: int, n: int, kind: str) -> None:
    rng = np.random.default_rng(seed)
    if kind == "grid":  # ties and points along the edges
        p = np.round(rng.uniform(0.0, 6.0, (n, 2)))
    elif kind == "thin":
        p = rng.uniform(0.0, 1.0, (n, 2)) * [8.0, 0.05]
    else:
        p = rng.normal(size=(n, 2))
    if np.unique(p, axis=0).shape[0] < 3:
        return
    hull = convex_hull_2d(p)
    truth = p[ConvexHull(p).vertices]  # counter-clockwise corners, none along an edge
    assert {tuple(c) for c in hull} == {tuple(c) for c in truth}
    # Counter-clockwise, from the least point by x then y.
    assert tuple(hull[0]) == tuple(p[np.lexsort((p[:, 1], p[:, 0]))[0]])
    area = 0.5 * np.sum(hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1])
    assert area > 0


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.booleans())
def test_coordinate_order_is_lexsort_and_samples_do_not_depend_on_order(
    seed: int, ties: bool
) -> None:
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(500, 3))
    if ties:
        p = np.round(p * 2.0)
    assert np.array_equal(coordinate_order(p), np.lexsort(p.T[::-1]))
    shuffled = rng.permutation(500)
    a = p[even_sample(p, 50)]
    b = p[shuffled][even_sample(p[shuffled], 50)]
    assert np.array_equal(a, b)
