"""Local planes in closed form against planes built by hand and against LAPACK."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from reflectfilter.spatial.normals import local_planes


def test_a_tilted_plane_gives_its_normal_and_no_spread_across_it() -> None:
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    u = np.cross(n, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    g = np.arange(-2, 3) * 0.1
    pts = np.array([a * u + b * v + 0.5 * n for a in g for b in g])  # 25 points, 0.5 m off
    idx = np.arange(25)[None, :]
    normal, spread, count = local_planes(pts, idx, np.ones((1, 25), np.bool_))
    assert count.tolist() == [25]
    assert abs(abs(normal[0] @ n) - 1.0) < 1e-12
    assert spread[0, 0] < 1e-20
    # A 5 × 5 grid of spacing 0.1: the scatter along either in-plane axis is 5 · Σ g².
    assert np.allclose(spread[0, 1:], 5 * np.sum(g**2))


def test_a_line_and_too_few_points() -> None:
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    idx = np.array([[0, 1, 2, 3], [0, 1, 2, 3]])
    near = np.array([[True, True, True, True], [True, True, False, False]])
    _, spread, count = local_planes(pts, idx, near)
    assert count.tolist() == [4, 2]
    # A line spreads along one axis only: the two smaller spreads are zero.
    assert spread[0, 0] < 1e-12 and spread[0, 1] < 1e-12 and np.isclose(spread[0, 2], 5.0)
    assert (spread[1] == 0).all()


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.floats(1e-3, 1.0))
def test_equals_lapack_on_random_neighbourhoods(seed: int, flat: float) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(200, 3)) * [1.0, 0.5, flat] + rng.normal(size=3) * 10
    idx = rng.integers(0, 200, (50, 12))
    near = rng.random((50, 12)) < 0.9
    near[:, :3] = True
    normal, spread, _ = local_planes(pts, idx, near)
    p = pts[idx]
    w = near[:, :, None]
    centre = (p * w).sum(axis=1) / w.sum(axis=1)
    d = (p - centre[:, None, :]) * w
    evals, evecs = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))
    scale = evals[:, 2:]
    assert np.allclose(spread, np.maximum(evals, 0.0), atol=1e-9 * scale.max(), rtol=1e-9)
    # The normal is the smallest axis wherever that axis is well apart from the next.
    apart = evals[:, 0] < 0.5 * evals[:, 1]
    dots = np.abs(np.sum(normal * evecs[:, :, 0], axis=1))
    assert np.allclose(dots[apart], 1.0, atol=1e-7)
