"""Radius neighbour counting on cell grids (numba): the kernel of the outlier filters.

Exact counts, stopped as soon as a point has enough neighbours: a point only needs to know
whether it has ``n`` neighbours, not how many. How it stays fast:

* one O(n) build per cell size: every occupied cell gets a dense id from an open-addressing
  hash table, and a counting sort puts the points of each cell next to each other, so no
  ``argsort`` and no binary search;
* the query points are grouped by cell too, so the 27 neighbouring cells are looked up once
  per occupied cell, not once per point, and the points a cell's queries read are contiguous;
* the query's own cell is read first (it holds most neighbours), so dense points stop early;
* the cells are shared out over the cores (``prange``);
* when the queries are the reference points in scan order (the outlier filters), each is
  first counted against the ``stop_at`` points on either side of it in the array: on a scan
  line these are its neighbours, and 9 in 10 points of a simulated Hokuyo scan have enough
  there, so only the rest go through the cells.

Radii may differ per point (range-adaptive outlier test): points are then handled in radius
bands (largest radius at most twice the smallest), each with cells of its largest radius.
:func:`count_neighbours_reference` is the plain k-d tree count the tests and the benchmark
compare against.
"""

from __future__ import annotations

import math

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

_BLOCK = 16
#: Fewer queries than this are counted on one thread: waking the others costs more.
PARALLEL_MIN_QUERIES = 30_000


@nb.njit(cache=True, nogil=True)
def _bands(
    query: NDArray[np.float64], radius: NDArray[np.float64], pending: NDArray[np.bool_]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The pending queries grouped by radius band: ``order[starts[b]:starts[b + 1]]`` is
    band ``b``.

    Band b holds radii in [2^b, 2^(b+1)) × the smallest radius. Queries with a non-finite
    coordinate or a zero radius are in no band (they are counted elsewhere, or are 0).
    """
    n = query.shape[0]
    r_min = np.inf
    valid = np.zeros(n, np.bool_)
    for i in range(n):
        if (
            pending[i]
            and np.isfinite(query[i, 0])
            and np.isfinite(query[i, 1])
            and np.isfinite(query[i, 2])
            and radius[i] > 0
        ):
            valid[i] = True
            r_min = min(r_min, radius[i])
    band = np.full(n, -1, np.int64)
    n_bands = 0
    for i in range(n):
        if valid[i]:
            # floor(log2(ratio)) from the exponent (exact, and no logarithm per point).
            band[i] = np.int64(math.frexp(radius[i] / r_min)[1] - 1)
            n_bands = max(n_bands, band[i] + 1)
    starts = np.zeros(n_bands + 1, np.int64)
    for i in range(n):
        if band[i] >= 0:
            starts[band[i] + 1] += 1
    for b in range(n_bands):
        starts[b + 1] += starts[b]
    fill = starts[:-1].copy()
    order = np.empty(starts[n_bands], np.int64)
    for i in range(n):
        if band[i] >= 0:
            order[fill[band[i]]] = i
            fill[band[i]] += 1
    return order, starts


@nb.njit(cache=True, nogil=True, inline="always")
def _count_within(
    points: NDArray[np.float64], x: float, y: float, z: float, r2: float, first: int, end: int
) -> int:
    """Points ``first`` … ``end - 1`` within √r2 of (x, y, z), measured as the cell search
    measures (reference minus query), so that both count the same pairs."""
    count = 0
    for j in range(first, end):
        ex = points[j, 0] - x
        ey = points[j, 1] - y
        ez = points[j, 2] - z
        count += ex * ex + ey * ey + ez * ez <= r2
    return count


@nb.njit(cache=True, nogil=True, inline="always")
def _scan_order_count(
    i: int, points: NDArray[np.float64], radius: NDArray[np.float64], stop_at: int, window: int
) -> int:
    """Neighbours of point ``i`` among the ``window`` points on either side of it in the
    array, itself included; the nearer half of the window first, the rest only if needed."""
    x, y, z = points[i, 0], points[i, 1], points[i, 2]
    r = radius[i]
    if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z) and r > 0):
        return 0
    r2 = r * r
    n = points.shape[0]
    half = window // 2
    lo, hi = max(0, i - half), min(n, i + half + 1)
    count = _count_within(points, x, y, z, r2, lo, hi)
    if count >= stop_at:
        return count
    count += _count_within(points, x, y, z, r2, max(0, i - window), lo)
    return count + _count_within(points, x, y, z, r2, hi, min(n, i + window + 1))


@nb.njit(cache=True, nogil=True)
def _scan_order(
    first: int,
    end: int,
    points: NDArray[np.float64],
    radius: NDArray[np.float64],
    stop_at: int,
    window: int,
    out: NDArray[np.int64],
) -> None:
    """Points ``first`` … ``end - 1`` with ``stop_at`` neighbours beside them get that count."""
    for i in range(first, end):
        if _scan_order_count(i, points, radius, stop_at, window) >= stop_at:
            out[i] = stop_at


@nb.njit(cache=True, nogil=True, parallel=True)
def _scan_order_parallel(
    chunks: NDArray[np.int64],
    points: NDArray[np.float64],
    radius: NDArray[np.float64],
    stop_at: int,
    window: int,
    out: NDArray[np.int64],
) -> None:
    for k in nb.prange(chunks.shape[0] - 1):
        _scan_order(chunks[k], chunks[k + 1], points, radius, stop_at, window, out)


@nb.njit(cache=True, nogil=True)
def _count_cells(
    c_first: int,
    c_end: int,
    query: NDArray[np.float64],
    radius: NDArray[np.float64],
    stop_at: int,
    grid: Grid,
    out: NDArray[np.int64],
) -> None:
    """Counts of the queries in cells ``c_first`` … ``c_end - 1``, written to ``out``."""
    table, ids, cell_key, ref_sorted, r_start, q_start, q_order, _ = grid
    field = np.int64((1 << BITS) - 1)
    n_off = NEIGHBOUR_OFFSETS.shape[0]
    rx, ry, rz = ref_sorted[0], ref_sorted[1], ref_sorted[2]
    lo = np.empty(n_off, np.int64)
    hi = np.empty(n_off, np.int64)
    for c in range(c_first, c_end):
        if q_start[c + 1] == q_start[c]:
            continue  # a cell of reference points only
        key = cell_key[c]
        cx, cy, cz = key >> 42, (key >> 21) & field, key & field
        # The reference ranges of the 27 cells around this one, looked up once for its queries.
        m = 0
        for k in range(n_off):
            nkey = (
                ((cx + NEIGHBOUR_OFFSETS[k, 0]) << 42)
                | ((cy + NEIGHBOUR_OFFSETS[k, 1]) << 21)
                | (cz + NEIGHBOUR_OFFSETS[k, 2])
            )
            nid = lookup(table, ids, nkey)
            if nid >= 0 and r_start[nid + 1] > r_start[nid]:
                lo[m] = r_start[nid]
                hi[m] = r_start[nid + 1]
                m += 1
        for t in range(q_start[c], q_start[c + 1]):
            i = q_order[t]
            x, y, z = query[i, 0], query[i, 1], query[i, 2]
            r2 = radius[i] * radius[i]
            count = 0
            for k in range(m):
                # Blocks of _BLOCK points without a branch inside (vectorised), the stop
                # tested between blocks: the count is capped below, so overshoot is harmless.
                j0 = lo[k]
                while j0 < hi[k] and count < stop_at:
                    j1 = min(j0 + _BLOCK, hi[k])
                    for j in range(j0, j1):
                        ex = rx[j] - x
                        ey = ry[j] - y
                        ez = rz[j] - z
                        count += ex * ex + ey * ey + ez * ez <= r2
                    j0 = j1
                if count >= stop_at:
                    break
            out[i] = min(count, stop_at)


@nb.njit(cache=True, nogil=True, parallel=True)
def _count_cells_parallel(
    chunks: NDArray[np.int64],
    query: NDArray[np.float64],
    radius: NDArray[np.float64],
    stop_at: int,
    grid: Grid,
    out: NDArray[np.int64],
) -> None:
    for k in nb.prange(chunks.shape[0] - 1):
        _count_cells(chunks[k], chunks[k + 1], query, radius, stop_at, grid, out)


def _count_band(
    query: NDArray[np.float64],
    radius: NDArray[np.float64],
    sel: NDArray[np.int64],
    ref: NDArray[np.float64],
    stop_at: int,
    out: NDArray[np.int64],
) -> None:
    """Counts of the queries ``sel`` (one radius band) on cells of their largest radius."""
    lo, hi, r_max = box_around(query, radius, sel)
    cell = r_max * CELL_SLACK
    if float(np.max((hi - lo) / cell)) + 3 >= MAX_CELLS_PER_AXIS:
        # Wider than 21 bits of cells (kilometres at lidar radii): the k-d tree has no limit.
        out[sel] = count_neighbours_reference(query[sel], ref, radius[sel], stop_at)
        return
    grid = build_grid(ref, query, sel, cell, lo, hi, query is ref)
    n_cells = grid[2].shape[0]
    threads = nb.get_num_threads()
    if threads > 1 and sel.shape[0] >= PARALLEL_MIN_QUERIES:
        # Chunks of cells holding equal numbers of queries, a few per thread for balance.
        q_start = grid[5]
        want = np.linspace(0, q_start[-1], 4 * threads + 1)
        chunks = np.unique(np.searchsorted(q_start, want).clip(0, n_cells))
        chunks[0], chunks[-1] = 0, n_cells
        _count_cells_parallel(chunks, query, radius, stop_at, grid, out)
    else:
        _count_cells(0, n_cells, query, radius, stop_at, grid, out)


def _as_inputs(
    query: NDArray[np.float64], ref: NDArray[np.float64], radius: float | NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    q = np.ascontiguousarray(query, dtype=np.float64).reshape(-1, 3)
    p = np.ascontiguousarray(ref, dtype=np.float64).reshape(-1, 3)
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=np.float64), q.shape[:1]))
    if r.size and not (r >= 0).all():
        raise ValueError("count_neighbours: radii must be non-negative numbers")
    return q, p, r


def count_neighbours(
    query: NDArray[np.float64],
    ref: NDArray[np.float64],
    radius: float | NDArray[np.float64],
    stop_at: int,
) -> NDArray[np.int64]:
    """For each query point, the number of ``ref`` points within its radius, capped at ``stop_at``.

    A query point that is itself in ``ref`` counts itself; distances equal to the radius
    count. ``radius`` is one value or one per query point; per-point radii are grouped in
    bands (each band's cell size is its largest radius, at most twice its smallest) so the
    27-cell search stays exact and small. Non-finite points have no neighbours.

    >>> pts = np.array([[0.0, 0, 0], [0.05, 0, 0], [1.0, 0, 0]])
    >>> count_neighbours(pts, pts, 0.1, stop_at=10).tolist()
    [2, 2, 1]
    """
    shared = query is ref
    q, ref, r = _as_inputs(query, ref, radius)
    if shared:
        ref = q  # one array, so that the cells hash it once
    out = np.zeros(q.shape[0], np.int64)
    if q.shape[0] == 0 or ref.shape[0] == 0 or stop_at <= 0:
        return out
    if shared:
        # A scan's points come in scan order: most of a point's neighbours lie beside it in
        # the array (the same scan line). Those found there, if enough, decide it without a
        # cell search; the count is a lower bound measured as the cell search measures it.
        # One window of ``stop_at`` on either side, read sequentially.
        threads = nb.get_num_threads()
        if threads > 1 and q.shape[0] >= PARALLEL_MIN_QUERIES:
            chunks = np.linspace(0, q.shape[0], 4 * threads + 1).astype(np.int64)
            _scan_order_parallel(chunks, q, r, stop_at, stop_at, out)
        else:
            _scan_order(0, q.shape[0], q, r, stop_at, stop_at, out)
    order, starts = _bands(q, r, out < stop_at)
    for b in range(starts.shape[0] - 1):
        if starts[b + 1] > starts[b]:
            _count_band(q, r, order[starts[b] : starts[b + 1]], ref, stop_at, out)
    if not r.all():
        # A zero radius holds only exact duplicates: no cell size fits it, the tree does.
        zero = np.flatnonzero(r == 0)
        out[zero] = count_neighbours_reference(q[zero], ref, r[zero], stop_at)
    return out


def count_neighbours_reference(
    query: NDArray[np.float64],
    ref: NDArray[np.float64],
    radius: float | NDArray[np.float64],
    stop_at: int,
) -> NDArray[np.int64]:
    """:func:`count_neighbours` by scipy's k-d tree: slow and plain, the one to compare with.

    >>> pts = np.array([[0.0, 0, 0], [0.05, 0, 0], [1.0, 0, 0]])
    >>> count_neighbours_reference(pts, pts, 0.1, stop_at=10).tolist()
    [2, 2, 1]
    """
    from scipy.spatial import cKDTree

    q, p, r = _as_inputs(query, ref, radius)
    out = np.zeros(q.shape[0], np.int64)
    if q.shape[0] == 0 or p.shape[0] == 0 or stop_at <= 0:
        return out
    q_ok = np.isfinite(q).all(axis=1)
    p = p[np.isfinite(p).all(axis=1)]
    if p.shape[0] == 0 or not q_ok.any():
        return out
    counts = cKDTree(p).query_ball_point(q[q_ok], r[q_ok], return_length=True)
    out[q_ok] = np.minimum(np.asarray(counts, dtype=np.int64), stop_at)
    return out
