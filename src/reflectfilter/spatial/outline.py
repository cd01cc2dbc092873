"""The outline of a rectangular object's hits: sample spacing, convex hull, minimum-area axes."""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.nearest import keep_nearest

#: Coordinates and other float64 arrays.
FloatArray = NDArray[np.float64]
#: Points whose spacing is measured at most: a median over this many is within a fraction of
#: a per cent of the median over all (a pane's growth measures tens of thousands, many times).
SPACING_QUERIES = 2048


def even_sample(points: FloatArray, n: int) -> NDArray[np.int64]:
    """The indices of all the points, or of at most ``n`` of them taken evenly in the order
    of their coordinates (the first, then the second, ...): the subset does not depend on
    the order in which the points come.

    >>> p = np.array([[2.0, 0], [0.0, 1], [1.0, 0], [3.0, 5]])
    >>> even_sample(p, 2).tolist(), even_sample(p[::-1], 2).tolist()
    ([1, 0], [2, 3])
    """
    m = points.shape[0]
    if m <= n:
        return np.arange(m, dtype=np.int64)
    order = coordinate_order(np.asarray(points))
    return np.ascontiguousarray(order[:: -(-m // n)].astype(np.int64))


def coordinate_order(points: FloatArray) -> NDArray[np.intp]:
    """The order of the points by their first coordinate, then the second, ... (ties in
    all kept in input order): ``np.lexsort`` of the columns, last key first.

    Measured points rarely share a first coordinate: the order by it alone is the same but
    within the runs of equal ones, which are ordered by the other columns and then by
    index. One key sorts several times faster than all of them (113k points of a room:
    2.7 ms against 25 ms).

    >>> coordinate_order(np.array([[1.0, 2], [0.0, 5], [1.0, 1]])).tolist()
    [1, 2, 0]
    """
    first = points[:, 0]
    order = np.argsort(first)
    ranked = first[order]
    same = ranked[1:] == ranked[:-1]
    if points.shape[1] == 1 and same.any():
        return np.argsort(first, kind="stable")
    if not same.any():
        return order
    tied = np.zeros(first.shape[0], np.bool_)
    tied[1:] |= same
    tied[:-1] |= same
    at = np.flatnonzero(tied)
    run = np.cumsum(np.concatenate([[True], ~same]))[at]  # which run of equal firsts
    sub = order[at]
    keys = (sub, *(points[sub, c] for c in range(points.shape[1] - 1, 0, -1)), run)
    order[at] = sub[np.lexsort(keys)]
    return order


def spacing_queries(uv: FloatArray) -> NDArray[np.int64]:
    """The points whose spacing is measured: all, or at most :data:`SPACING_QUERIES` of
    them (:func:`even_sample`)."""
    return even_sample(uv, SPACING_QUERIES)


def sample_spacing(uv: FloatArray, k: int = 8) -> FloatArray:
    """Typical spacing of 2D samples along each axis.

    For each point, the nearest of its ``k`` neighbours whose offset lies within 45° of the
    axis; the median over the points (over :func:`spacing_queries` of them). A scanner
    samples unevenly (fine along a scan line, coarse between lines), so each axis gets its
    own spacing.

    >>> g = np.stack(np.meshgrid(np.arange(10) * 0.05, np.arange(20) * 0.01), -1).reshape(-1, 2)
    >>> sample_spacing(g).round(3).tolist()
    [0.05, 0.01]
    """
    n = uv.shape[0]
    if n < 2:
        return np.zeros(2)
    p = np.ascontiguousarray(uv, dtype=np.float64)
    if not np.isfinite(p).all():
        nearest = nearest_along_reference(p, min(k, n - 1))
    else:
        nearest = _nearest_along(p, min(k, n - 1), spacing_queries(p))
    out = np.zeros(2)
    for axis in range(2):
        d = nearest[:, axis]
        d = d[np.isfinite(d)]
        out[axis] = float(np.median(d)) if d.size else 0.0
    return out


def nearest_along_reference(
    uv: FloatArray, k: int, ask: NDArray[np.int64] | None = None
) -> FloatArray:
    """Per point (of those indexed by ``ask``, default all) and axis, the distance to the
    nearest of its ``k`` nearest neighbours whose offset lies within 45° of the axis (inf if
    none), from scipy's k-d tree."""
    from scipy.spatial import cKDTree

    query = uv if ask is None else uv[ask]
    dist, idx = cKDTree(uv).query(query, k=k + 1)
    offset = np.abs(uv[idx[:, 1:]] - query[:, None, :])  # (m, k, 2)
    out = np.empty((query.shape[0], 2))
    for axis in range(2):
        along = offset[..., axis] >= offset[..., 1 - axis]
        out[:, axis] = np.where(along, dist[:, 1:], np.inf).min(axis=1)
    return out


@nb.njit(cache=True, nogil=True)
def _nearest_along(uv: FloatArray, k: int, ask: NDArray[np.int64]) -> FloatArray:
    """:func:`nearest_along_reference` on a grid of about two points a cell: the rings of
    cells around a point are searched until no nearer neighbour can lie further out."""
    n = uv.shape[0]
    lx, ly, hx, hy = uv[0, 0], uv[0, 1], uv[0, 0], uv[0, 1]
    for i in range(n):
        lx, hx = min(lx, uv[i, 0]), max(hx, uv[i, 0])
        ly, hy = min(ly, uv[i, 1]), max(hy, uv[i, 1])
    extent = max(hx - lx, hy - ly, 1e-12)
    cell = max(np.sqrt(max((hx - lx) * (hy - ly), extent * extent / n) * 2.0 / n), 1e-12)
    nx = min(int((hx - lx) / cell) + 1, 4 * n)
    ny = min(int((hy - ly) / cell) + 1, 4 * n)
    cell = max((hx - lx) / nx, (hy - ly) / ny, 1e-12) * (1.0 + 1e-9)
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    start = np.zeros(nx * ny + 1, np.int64)
    for i in range(n):
        cx[i] = min(int((uv[i, 0] - lx) / cell), nx - 1)
        cy[i] = min(int((uv[i, 1] - ly) / cell), ny - 1)
        start[cy[i] * nx + cx[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        c = cy[i] * nx + cx[i]
        order[fill[c]] = i
        fill[c] += 1
    out = np.full((ask.shape[0], 2), np.inf)
    best_d = np.empty(k)
    best_j = np.empty(k, np.int64)
    for row in range(ask.shape[0]):
        i = ask[row]
        m = 0
        x, y = uv[i, 0], uv[i, 1]
        ring = 0
        while True:
            for gy in range(cy[i] - ring, cy[i] + ring + 1):
                if gy < 0 or gy >= ny:
                    continue
                edge = gy == cy[i] - ring or gy == cy[i] + ring
                step = 1 if edge else 2 * ring
                gx = cx[i] - ring
                while gx <= cx[i] + ring:
                    if 0 <= gx < nx:
                        c = gy * nx + gx
                        for t in range(start[c], start[c + 1]):
                            j = order[t]
                            if j == i:
                                continue
                            ex = uv[j, 0] - x
                            ey = uv[j, 1] - y
                            m = keep_nearest(best_d, best_j, m, ex * ex + ey * ey, j)
                    gx += step
            # Every point not yet seen lies at least ``ring`` cells away.
            reach = ring * cell
            if m == k and best_d[k - 1] <= reach * reach:
                break
            if ring > nx and ring > ny:
                break
            ring += 1
        for s in range(m):
            j = best_j[s]
            ax = abs(uv[j, 0] - x)
            ay = abs(uv[j, 1] - y)
            d = np.sqrt(best_d[s])
            if ax >= ay and d < out[row, 0]:
                out[row, 0] = d
            if ay >= ax and d < out[row, 1]:
                out[row, 1] = d
    return out


def convex_hull_2d(uv: FloatArray) -> FloatArray:
    """The corners of the convex hull of 2D points, counter-clockwise, without the points
    along its edges (Andrew's monotone chain).

    >>> convex_hull_2d(np.array([[0.0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.5, 0]])).tolist()
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    """
    p = np.ascontiguousarray(uv, dtype=np.float64)
    if p.shape[0] > 64:
        # Akl–Toussaint: no point inside the quadrilateral of the extreme points can be a
        # corner; only those outside it or on it are sorted (the same corners, in the
        # same order).
        p = p[_outside_extremes(p)]
    order = coordinate_order(p)
    out: FloatArray = p[_monotone_chain(p, order)]
    return out


@nb.njit(cache=True, nogil=True)
def _outside_extremes(p: FloatArray) -> NDArray[np.bool_]:
    """Which points lie outside or on the quadrilateral of the points of least and greatest
    x + y and x − y (counter-clockwise: least x + y, greatest x − y, greatest x + y, least
    x − y); the corners of the hull are among them."""
    n = p.shape[0]
    corner = np.zeros(4, np.int64)
    for i in range(1, n):
        s, d = p[i, 0] + p[i, 1], p[i, 0] - p[i, 1]
        if s < p[corner[0], 0] + p[corner[0], 1]:
            corner[0] = i
        if d > p[corner[1], 0] - p[corner[1], 1]:
            corner[1] = i
        if s > p[corner[2], 0] + p[corner[2], 1]:
            corner[2] = i
        if d < p[corner[3], 0] - p[corner[3], 1]:
            corner[3] = i
    keep = np.ones(n, np.bool_)
    for i in range(n):
        inside = True
        for e in range(4):
            a, b = corner[e], corner[(e + 1) % 4]
            cross = (p[b, 0] - p[a, 0]) * (p[i, 1] - p[a, 1]) - (p[b, 1] - p[a, 1]) * (
                p[i, 0] - p[a, 0]
            )
            if cross <= 0.0:  # on the edge or outside it (or the edge degenerate)
                inside = False
                break
        keep[i] = not inside
    return keep


@nb.njit(cache=True, nogil=True)
def _monotone_chain(p: FloatArray, order: NDArray[np.intp]) -> NDArray[np.intp]:
    n = order.shape[0]
    hull = np.empty(2 * n, np.intp)
    k = 0
    for half in range(2):  # the lower chain left to right, then the upper one back
        start = k
        for t in range(n):
            i = order[t] if half == 0 else order[n - 1 - t]
            while k >= start + 2:
                a, b = hull[k - 2], hull[k - 1]
                cross = (p[b, 0] - p[a, 0]) * (p[i, 1] - p[a, 1]) - (p[b, 1] - p[a, 1]) * (
                    p[i, 0] - p[a, 0]
                )
                if cross > 0:
                    break
                k -= 1
            hull[k] = i
            k += 1
        k -= 1  # the last point of a chain is the first of the next
    return hull[: max(k, 1)]


def min_area_axes(axes: FloatArray, uv: FloatArray) -> FloatArray:
    """In-plane axes of the minimum-area rectangle around 2D points (rotating calipers).

    ``axes`` are the starting (PCA) axes and ``uv`` the points in them; the result keeps the
    longer side first. Falls back to ``axes`` for degenerate point sets.
    """
    if uv.shape[0] < 3:
        return axes
    hull = convex_hull_2d(uv)
    if hull.shape[0] < 3:  # all on a line
        return axes
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    c, s = np.cos(angles), np.sin(angles)
    # Hull points in each candidate frame: (angles, points, 2).
    u = hull[None, :, 0] * c[:, None] + hull[None, :, 1] * s[:, None]
    v = -hull[None, :, 0] * s[:, None] + hull[None, :, 1] * c[:, None]
    width, height = np.ptp(u, axis=1), np.ptp(v, axis=1)
    best = int(np.argmin(width * height))
    a = np.array([c[best], s[best]]) @ axes
    b = np.array([-s[best], c[best]]) @ axes
    return np.stack([a, b]) if width[best] >= height[best] else np.stack([b, a])


def rectangle_in_plane(
    points: FloatArray, normal: FloatArray, d: float, sampled: bool, k: int = 8
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The centre, axes (major first) and half extents of the minimum-area rectangle around
    the points' feet on the plane n·x + d = 0; with ``sampled``, widened at each side by half
    the sample spacing along each axis (:func:`sample_spacing`).

    What :func:`min_area_axes` and :func:`sample_spacing` do on the projected points, in one
    pass of compiled code: objects are outlined a dozen times a scan, mostly from a few
    hundred points, where numpy's per-call overhead was 1-2 ms a rectangle. The hull's edge
    directions are measured in a fixed basis of the plane instead of the points' principal
    axes (the same rectangle, up to rounding); the principal axes are kept where the points
    have no area (all on a line).

    >>> p = np.array([[0.0, 0, 5], [2, 0, 5], [2, 1, 5], [0, 1, 5], [1, 0.5, 5]])
    >>> c, axes, half = rectangle_in_plane(p, np.array([0.0, 0, 1]), -5.0, False)
    >>> c.round(6).tolist(), np.abs(axes).round(6).tolist(), half.round(6).tolist()
    ([1.0, 0.5, 5.0], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [1.0, 0.5])
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.shape[0] < 2 or not np.isfinite(p).all():
        return rectangle_in_plane_reference(p, normal, d, sampled, k)
    out: tuple[FloatArray, FloatArray, FloatArray] = _rectangle_in_plane(
        p, np.ascontiguousarray(normal, dtype=np.float64), float(d), sampled, k, SPACING_QUERIES
    )
    return out


def rectangle_in_plane_reference(
    points: FloatArray, normal: FloatArray, d: float, sampled: bool, k: int = 8
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`rectangle_in_plane` in numpy, from the points' principal axes (also for the
    degenerate inputs: fewer than two points, or coordinates not finite)."""
    on = points - (points @ normal + d)[:, None] * normal
    mean = on.mean(axis=0)
    cov = np.cov((on - mean).T) if on.shape[0] > 1 else np.eye(3)
    w, v = np.linalg.eigh(cov)
    major = v[:, int(np.argmax(w))]
    major = major - (major @ normal) * normal
    major /= np.linalg.norm(major)
    minor = np.cross(normal, major)
    axes = min_area_axes(np.stack([major, minor]), (on - mean) @ np.stack([major, minor]).T)
    uv = (on - mean) @ axes.T
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    if sampled:
        pad = 0.5 * sample_spacing(uv, k)
        lo, hi = lo - pad, hi + pad
    centre: FloatArray = mean + ((lo + hi) / 2) @ axes
    return centre, axes, (hi - lo) / 2


@nb.njit(cache=True, nogil=True)
def _lexicographic(p: FloatArray) -> NDArray[np.int64]:
    """The order of 2D points by x, then y, then index (:func:`coordinate_order`)."""
    order = np.argsort(p[:, 0], kind="mergesort")
    n = order.shape[0]
    start = 0
    while start < n:
        end = start + 1
        while end < n and p[order[end], 0] == p[order[start], 0]:
            end += 1
        for t in range(start + 1, end):  # a run of equal x (short): insertion sort by y
            j = order[t]
            s = t - 1
            while s >= start and p[order[s], 1] > p[j, 1]:
                order[s + 1] = order[s]
                s -= 1
            order[s + 1] = j
        start = end
    return order


@nb.njit(cache=True, nogil=True)
def _rectangle_in_plane(
    points: FloatArray, normal: FloatArray, d: float, sampled: bool, k: int, max_queries: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    n = points.shape[0]
    on = np.empty((n, 3))
    mean = np.zeros(3)
    for i in range(n):
        s = points[i, 0] * normal[0] + points[i, 1] * normal[1] + points[i, 2] * normal[2] + d
        for c in range(3):
            on[i, c] = points[i, c] - s * normal[c]
            mean[c] += on[i, c]
    mean /= n
    # A basis of the plane: the coordinate axis least along the normal, made orthogonal.
    a = np.zeros(3)
    a[np.argmin(np.abs(normal))] = 1.0
    e1 = a - (a @ normal) * normal
    e1 /= np.sqrt(e1 @ e1)
    e2 = np.cross(normal, e1)
    flat = np.empty((n, 2))
    sxx = syy = sxy = 0.0
    for i in range(n):
        q = on[i] - mean
        flat[i, 0] = q @ e1
        flat[i, 1] = q @ e2
        sxx += flat[i, 0] * flat[i, 0]
        syy += flat[i, 1] * flat[i, 1]
        sxy += flat[i, 0] * flat[i, 1]
    # The principal axes in the plane: the fallback where the points have no area.
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    ax = np.array([[np.cos(theta), np.sin(theta)], [-np.sin(theta), np.cos(theta)]])
    cand = flat
    if n > 64:
        cand = flat[_outside_extremes(flat)]
    hull = cand[_monotone_chain(cand, _lexicographic(cand))]
    m = hull.shape[0]
    if n >= 3 and m >= 3:
        angles = np.empty(m)
        for e in range(m):
            nxt = (e + 1) % m
            angles[e] = np.arctan2(hull[nxt, 1] - hull[e, 1], hull[nxt, 0] - hull[e, 0])
            angles[e] = angles[e] % (0.5 * np.pi)
        angles.sort()
        best, best_area, best_w, best_h = 0.0, np.inf, 0.0, 0.0
        for e in range(m):
            co, si = np.cos(angles[e]), np.sin(angles[e])
            ulo = vlo = np.inf
            uhi = vhi = -np.inf
            for t in range(m):
                u = hull[t, 0] * co + hull[t, 1] * si
                v = -hull[t, 0] * si + hull[t, 1] * co
                ulo, uhi = min(ulo, u), max(uhi, u)
                vlo, vhi = min(vlo, v), max(vhi, v)
            area = (uhi - ulo) * (vhi - vlo)
            if area < best_area:
                best, best_area, best_w, best_h = angles[e], area, uhi - ulo, vhi - vlo
        co, si = np.cos(best), np.sin(best)
        if best_w >= best_h:
            ax = np.array([[co, si], [-si, co]])
        else:
            ax = np.array([[-si, co], [co, si]])
    axes = np.empty((2, 3))
    for r in range(2):
        axes[r] = ax[r, 0] * e1 + ax[r, 1] * e2
    uv = np.empty((n, 2))
    lo = np.full(2, np.inf)
    hi = np.full(2, -np.inf)
    for i in range(n):
        for r in range(2):
            uv[i, r] = flat[i, 0] * ax[r, 0] + flat[i, 1] * ax[r, 1]
            lo[r] = min(lo[r], uv[i, r])
            hi[r] = max(hi[r], uv[i, r])
    if sampled and n >= 2:
        if n <= max_queries:
            ask = np.arange(n)
        else:
            ask = _lexicographic(uv)[:: -(-n // max_queries)].copy()
        nearest = _nearest_along(uv, min(k, n - 1), ask)
        for r in range(2):
            col = nearest[:, r]
            col = col[np.isfinite(col)]
            pad = 0.5 * np.median(col) if col.size else 0.0
            lo[r] -= pad
            hi[r] += pad
    mid = 0.5 * (lo + hi)
    centre = mean + mid[0] * axes[0] + mid[1] * axes[1]
    return centre, axes, 0.5 * (hi - lo)
