"""The outline helpers against independent answers: scipy's Qhull and numpy's lexsort."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from reflectfilter.spatial.outline import (
    convex_hull_2d,
    coordinate_order,
    even_sample,
    rectangle_in_plane,
    rectangle_in_plane_reference,
    sample_spacing,
)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000), st.integers(3, 2000), st.sampled_from(["spread", "grid", "thin"]))
@example(27149, 3, "grid")  # three grid points on one line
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
    if np.linalg.matrix_rank(p - p[0]) < 2:
        # All on one line (three grid points can be): Qhull has no hull for it; the outline
        # is the segment between the least and the greatest point by x then y.
        order = np.lexsort((p[:, 1], p[:, 0]))
        assert {tuple(c) for c in hull} == {tuple(p[order[0]]), tuple(p[order[-1]])}
        return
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


def _tilted_frame(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    """A random plane: its unit normal, two in-plane unit axes (rows) and offset."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q[:, 2], q[:, :2].T, float(rng.uniform(-5, 5))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.integers(4, 3000))
def test_rectangle_of_a_rotated_pane_is_the_pane(seed: int, n: int) -> None:
    """Hits spread over a w × h pane at an angle in a tilted plane, with its four corners
    among them: the rectangle is the pane (centre, axes up to sign, half extents), whatever
    the frame, the points' order and their noise across the plane."""
    rng = np.random.default_rng(seed)
    normal, axes, d = _tilted_frame(rng)
    w, h = rng.uniform(0.3, 3.0), rng.uniform(0.3, 3.0)
    uv = rng.uniform(-0.5, 0.5, (n, 2)) * [w, h]
    uv[:4] = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [w / 2, h / 2]
    centre = -d * normal + rng.uniform(-3, 3, 2) @ axes
    pts = centre + uv @ axes + rng.normal(0, 0.01, n)[:, None] * normal
    got_c, got_axes, got_half = rectangle_in_plane(pts[rng.permutation(n)], normal, d, False)
    np.testing.assert_allclose(got_c, centre, atol=1e-9)
    major, minor = (0, 1) if w >= h else (1, 0)
    np.testing.assert_allclose(np.abs(got_axes @ axes[major]), [1, 0], atol=1e-9)
    np.testing.assert_allclose(np.abs(got_axes @ axes[minor]), [0, 1], atol=1e-9)
    np.testing.assert_allclose(got_half, sorted([w / 2, h / 2], reverse=True), atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 100_000), st.integers(2, 2048), st.sampled_from(["scan", "line", "blob"]))
@example(0, 3, "line")  # a triangle with no area
def test_rectangle_equals_the_numpy_outline(seed: int, n: int, kind: str) -> None:
    """The compiled outline and the numpy one from the principal axes give one rectangle
    (up to rounding), widened by the same sample spacing: on scan-like grids, on points
    along a line (no area: the principal axes) and on a blob. (Up to the number of points
    whose spacing is measured: beyond it, which are measured depends on the axes' signs.)"""
    rng = np.random.default_rng(seed)
    normal, axes, d = _tilted_frame(rng)
    if kind == "scan":
        cols = max(2, int(np.sqrt(n)))
        g = np.stack(np.meshgrid(np.arange(cols) * 0.01, np.arange(n // cols + 1) * 0.03), -1)
        uv = g.reshape(-1, 2)[:n] + rng.normal(0, 1e-4, (n, 2))
    elif kind == "line":
        uv = np.outer(rng.uniform(0, 2, n), [np.cos(1.0), np.sin(1.0)])
    else:
        uv = rng.normal(size=(n, 2))
    pts = -d * normal + uv @ axes + rng.normal(0, 0.005, n)[:, None] * normal
    if n == 3:
        # A triangle's rectangles flush with each side whose opposite corner falls over it
        # all have twice its area: a tie, and either outline may take any of them.
        _, _, half = rectangle_in_plane(pts, normal, d, False)
        _, _, rhalf = rectangle_in_plane_reference(pts, normal, d, False)
        # (On a line both areas are rounding, ~1e-16 m²: compared in m² to 1e-12.)
        np.testing.assert_allclose(half.prod(), rhalf.prod(), rtol=1e-9, atol=1e-12)
        return
    for sampled in (False, True):
        c, ax, half = rectangle_in_plane(pts, normal, d, sampled)
        rc, rax, rhalf = rectangle_in_plane_reference(pts, normal, d, sampled)
        np.testing.assert_allclose(c, rc, atol=1e-7)
        np.testing.assert_allclose(np.abs(ax @ rax.T), np.eye(2), atol=1e-7)
        np.testing.assert_allclose(half, rhalf, atol=1e-7)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 100_000), st.integers(2049, 20_000))
def test_rectangle_of_many_points_is_widened_by_their_sample_spacing(seed: int, n: int) -> None:
    """Beyond the points measured, the widening is half the spacing that
    :func:`sample_spacing` measures on the points in the rectangle's own axes."""
    rng = np.random.default_rng(seed)
    normal, axes, d = _tilted_frame(rng)
    uv = rng.uniform(0, 1, (n, 2)) * [3.0, 1.0]
    pts = -d * normal + uv @ axes
    _, ax, half = rectangle_in_plane(pts, normal, d, True)
    _, _, bare = rectangle_in_plane(pts, normal, d, False)
    on = pts - (pts @ normal + d)[:, None] * normal
    local = (on - on.mean(axis=0)) @ ax.T
    np.testing.assert_allclose(half - bare, 0.5 * sample_spacing(local), rtol=1e-9, atol=1e-12)
