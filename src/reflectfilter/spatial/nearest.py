"""The k nearest points within a radius, on a cell grid of the queries' box (numba)."""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.cells import (
    BITS,
    CELL_SLACK,
    MAX_CELLS_PER_AXIS,
    NEIGHBOUR_OFFSETS,
    Grid,
    box_around,
    build_grid,
    lookup,
)


@nb.njit(cache=True, nogil=True)
def keep_nearest(
    best_d: NDArray[np.float64], best_i: NDArray[np.int64], m: int, d2: float, i: int
) -> int:
    """Put candidate ``i`` at squared distance ``d2`` into the ``m`` nearest so far (sorted,
    at most ``len(best_d)``; an equal distance stays behind the earlier ones); the new ``m``."""
    k = best_d.shape[0]
    if m == k and d2 >= best_d[k - 1]:
        return m
    s = m if m < k else k - 1
    while s > 0 and best_d[s - 1] > d2:
        best_d[s] = best_d[s - 1]
        best_i[s] = best_i[s - 1]
        s -= 1
    best_d[s] = d2
    best_i[s] = i
    return m + 1 if m < k else m


#: Queries from which the search is shared out over the cores (fewer: waking the threads
#: costs more than the search). From 2,000 rather than 20,000, the family scans took 5-25 %
#: less wall time on two idle cores (the threads sleep between regions, see the package).
PARALLEL_QUERIES = 2_000


def _visit_order() -> NDArray[np.int64]:
    """The 27 cells by their rank in ``NEIGHBOUR_OFFSETS``, in the order visited: the own
    cell, then those sharing a face, an edge, a corner (the nearer first, so that the k-th
    nearest found early rules out the far cells)."""
    touching = np.abs(NEIGHBOUR_OFFSETS).sum(axis=1)
    return np.argsort(touching, kind="stable").astype(np.int64)


_VISIT = _visit_order()


@nb.njit(cache=True, nogil=True)
def _earlier(d2: float, rank: int, idx: int, bd: float, br: int, bi: int) -> bool:
    """Whether a candidate comes first: nearer, else found earlier in the 27-cell order of
    ``NEIGHBOUR_OFFSETS`` (``rank``), else of the lower index (its order within a cell)."""
    if d2 != bd:
        return d2 < bd
    if rank != br:
        return rank < br
    return idx < bi


@nb.njit(cache=True, nogil=True)
def sort_found(
    best: tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]], m: int
) -> None:
    """The first ``m`` of ``best`` nearest first, with the ties of ``_earlier``."""
    best_d, best_r, best_i = best
    for t in range(1, m):
        d, r, i = best_d[t], best_r[t], best_i[t]
        s = t
        while s > 0 and _earlier(d, r, i, best_d[s - 1], best_r[s - 1], best_i[s - 1]):
            best_d[s], best_r[s], best_i[s] = best_d[s - 1], best_r[s - 1], best_i[s - 1]
            s -= 1
        best_d[s], best_r[s], best_i[s] = d, r, i


@nb.njit(cache=True, nogil=True, inline="always")
def cell_gaps(
    x: float, y: float, z: float, inv: float, gap: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Lower bounds of the distance from (x, y, z) to the cells below (column 0) and above
    (column 2) along each axis, cells of 1 / ``inv``: to the query cell's faces, less a hair
    for the rounding of the floor that placed the points (cells are a hair wider than the
    radius, see CELL_SLACK). Written into ``gap`` (3, 3), one buffer for many queries."""
    cell = 1.0 / inv
    hair = 1e-9 * (abs(x) + abs(y) + abs(z) + cell)
    for a in range(3):
        v = x if a == 0 else (y if a == 1 else z)
        f = np.floor(v * inv)
        gap[a, 0] = max(v - f * cell - hair, 0.0)
        gap[a, 1] = 0.0
        gap[a, 2] = max((f + 1.0) * cell - v - hair, 0.0)
    return gap


@nb.njit(cache=True, nogil=True, inline="always")
def offset_gap2(gap: NDArray[np.float64], o: int) -> float:
    """The squared lower bound of the distance from the query to the cell at offset ``o`` of
    ``NEIGHBOUR_OFFSETS``, from its :func:`cell_gaps`."""
    gx = gap[0, NEIGHBOUR_OFFSETS[o, 0] + 1]
    gy = gap[1, NEIGHBOUR_OFFSETS[o, 1] + 1]
    gz = gap[2, NEIGHBOUR_OFFSETS[o, 2] + 1]
    return float(gx * gx + gy * gy + gz * gz)


@nb.njit(cache=True, nogil=True, inline="always")
def take_cell(
    x: float,
    y: float,
    z: float,
    r2: float,
    o: int,
    b: int | np.int64,
    gap: NDArray[np.float64],
    ref_sorted: NDArray[np.float64],
    r_start: NDArray[np.int64],
    r_index: NDArray[np.int64],
    best: tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]],
    m: int,
) -> int:
    """Put the references of cell ``b`` (offset ``o`` of ``NEIGHBOUR_OFFSETS`` from the
    query's) closer than √r2 into the ``m`` nearest so far, ``best`` = (squared distances,
    cell ranks, indices; sorted, at most k), with the ties of :func:`_earlier`; the new ``m``."""
    best_d, best_r, best_i = best
    k = best_d.shape[0]
    if m == k and offset_gap2(gap, o) > best_d[k - 1]:
        return m  # every point there is farther than the k-th found
    rx, ry, rz = ref_sorted[0], ref_sorted[1], ref_sorted[2]
    for j in range(r_start[b], r_start[b + 1]):
        ex = rx[j] - x
        ey = ry[j] - y
        ez = rz[j] - z
        d2 = ex * ex + ey * ey + ez * ez
        if d2 >= r2:
            continue
        idx = r_index[j]
        if m == k and not _earlier(d2, o, idx, best_d[k - 1], best_r[k - 1], best_i[k - 1]):
            continue
        s = m if m < k else k - 1
        while s > 0 and _earlier(d2, o, idx, best_d[s - 1], best_r[s - 1], best_i[s - 1]):
            best_d[s] = best_d[s - 1]
            best_r[s] = best_r[s - 1]
            best_i[s] = best_i[s - 1]
            s -= 1
        best_d[s], best_r[s], best_i[s] = d2, o, idx
        if m < k:
            m += 1
    return m


@nb.njit(cache=True, nogil=True)
def _query_cell(
    query: NDArray[np.float64],
    radius: float,
    grid: Grid,
    dist: NDArray[np.float64],
    index: NDArray[np.int64],
    missing: int,
    c: int,
    inv: float,
    visit: NDArray[np.int64],
) -> None:
    """The ``k`` nearest references closer than ``radius`` to each query of cell ``c``."""
    table, ids, cell_key, ref_sorted, r_start, q_start, q_order, r_index = grid
    field = np.int64((1 << BITS) - 1)
    k = dist.shape[1]
    r2 = radius * radius
    best_d = np.empty(k, np.float64)
    best_i = np.empty(k, np.int64)
    best = (best_d, np.empty(k, np.int64), best_i)
    nid = np.empty(27, np.int64)
    gap = np.empty((3, 3))
    key = cell_key[c]
    cx, cy, cz = key >> 42, (key >> 21) & field, key & field
    for o in range(27):
        nid[o] = lookup(
            table,
            ids,
            ((cx + NEIGHBOUR_OFFSETS[o, 0]) << 42)
            | ((cy + NEIGHBOUR_OFFSETS[o, 1]) << 21)
            | (cz + NEIGHBOUR_OFFSETS[o, 2]),
        )
    for t in range(q_start[c], q_start[c + 1]):
        i = q_order[t]
        x, y, z = query[i, 0], query[i, 1], query[i, 2]
        cell_gaps(x, y, z, inv, gap)
        m = 0
        for u in range(27):
            o = visit[u]
            if nid[o] >= 0:
                m = take_cell(x, y, z, r2, o, nid[o], gap, ref_sorted, r_start, r_index, best, m)
        for s in range(k):
            if s < m:
                dist[i, s] = np.sqrt(best_d[s])
                index[i, s] = best_i[s]
            else:
                dist[i, s] = np.inf
                index[i, s] = missing


@nb.njit(cache=True, nogil=True)
def _nearest_cells(
    query: NDArray[np.float64],
    radius: float,
    grid: Grid,
    dist: NDArray[np.float64],
    index: NDArray[np.int64],
    missing: int,
    inv: float,
    visit: NDArray[np.int64],
) -> None:
    """The ``k`` nearest references closer than ``radius`` to each query, nearest first:
    as if the 27 cells around its own were searched in the order of ``NEIGHBOUR_OFFSETS``,
    each in index order, keeping the first of equally near ones."""
    q_start = grid[5]
    for c in range(grid[2].shape[0]):
        if q_start[c + 1] > q_start[c]:
            _query_cell(query, radius, grid, dist, index, missing, c, inv, visit)


@nb.njit(cache=True, nogil=True, parallel=True)
def _nearest_cells_parallel(
    query: NDArray[np.float64],
    radius: float,
    grid: Grid,
    dist: NDArray[np.float64],
    index: NDArray[np.int64],
    missing: int,
    inv: float,
    visit: NDArray[np.int64],
) -> None:
    """:func:`_nearest_cells` with the cells shared out over the cores (each query's answer
    is its own: the same whatever the thread count)."""
    q_start = grid[5]
    for c in nb.prange(grid[2].shape[0]):
        if q_start[c + 1] > q_start[c]:
            _query_cell(query, radius, grid, dist, index, missing, c, inv, visit)


def nearest_within(
    query: NDArray[np.float64], ref: NDArray[np.float64], radius: float, k: int
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The ``k`` nearest ``ref`` points closer than ``radius`` to each query, nearest first.

    As scipy's ``cKDTree(ref).query(query, k, distance_upper_bound=radius)`` answers: shape
    ``(n, k)`` distances and indices, ``inf`` and ``len(ref)`` where there are fewer. Built
    per call on the cells of the queries' box only, so a few queries on a large reference set
    cost one pass over it, not a tree.

    >>> ref = np.array([[0.0, 0, 0], [0.05, 0, 0], [1.0, 0, 0]])
    >>> d, i = nearest_within(np.array([[0.04, 0, 0]]), ref, 0.1, 3)
    >>> d.round(2).tolist(), i.tolist()
    ([[0.01, 0.04, inf]], [[1, 0, 3]])
    """
    q = np.ascontiguousarray(query, dtype=np.float64).reshape(-1, 3)
    p = np.ascontiguousarray(ref, dtype=np.float64).reshape(-1, 3)
    if not radius > 0 or k < 1:
        raise ValueError("nearest_within: the radius must be positive and k at least 1")
    n = q.shape[0]
    finite = np.isfinite(q).all(axis=1)
    sel = np.flatnonzero(finite)
    if sel.size == 0 or p.shape[0] == 0:
        return np.full((n, k), np.inf), np.full((n, k), p.shape[0], np.int64)
    # Every selected row is written by the search; only the others are filled here.
    dist = np.empty((n, k))
    index = np.empty((n, k), np.int64)
    dist[~finite] = np.inf
    index[~finite] = p.shape[0]
    r = np.full(n, float(radius))
    lo, hi, _ = box_around(q, r, sel)
    cell = radius * CELL_SLACK
    if float(np.max((hi - lo) / cell)) + 3 >= MAX_CELLS_PER_AXIS:
        return nearest_within_reference(q, p, radius, k)
    grid = build_grid(p, q, sel, cell, lo, hi)
    search = _nearest_cells_parallel if sel.size >= PARALLEL_QUERIES else _nearest_cells
    search(q, float(radius), grid, dist, index, p.shape[0], 1.0 / cell, _VISIT)
    return dist, index


def nearest_within_reference(
    query: NDArray[np.float64], ref: NDArray[np.float64], radius: float, k: int
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """:func:`nearest_within` by scipy's k-d tree over all of ``ref``.

    >>> ref = np.array([[0.0, 0, 0], [0.05, 0, 0], [1.0, 0, 0]])
    >>> d, i = nearest_within_reference(np.array([[0.04, 0, 0]]), ref, 0.1, 3)
    >>> d.round(2).tolist(), i.tolist()
    ([[0.01, 0.04, inf]], [[1, 0, 3]])
    """
    from scipy.spatial import cKDTree

    q = np.ascontiguousarray(query, dtype=np.float64).reshape(-1, 3)
    p = np.ascontiguousarray(ref, dtype=np.float64).reshape(-1, 3)
    n = q.shape[0]
    dist = np.full((n, k), np.inf)
    index = np.full((n, k), p.shape[0], np.int64)
    ok = np.isfinite(q).all(axis=1)
    finite = np.flatnonzero(np.isfinite(p).all(axis=1))
    if not ok.any() or finite.size == 0:
        return dist, index
    d, i = cKDTree(p[finite]).query(q[ok], k=k, distance_upper_bound=radius)
    d, i = np.asarray(d).reshape(-1, k), np.asarray(i).reshape(-1, k)
    hit = np.isfinite(d)
    dist[ok] = d
    index[ok] = np.where(hit, finite[np.minimum(i, finite.size - 1)], p.shape[0])
    return dist, index
