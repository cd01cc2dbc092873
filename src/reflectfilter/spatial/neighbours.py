"""Radius neighbour counting on a compact cell hash (numba): the kernel of the outlier filters.

Exact counts, stopped as soon as a point has enough neighbours: a point only needs to know
whether it has ``n`` neighbours, not how many (NOTES §6). How it stays fast:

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

import numba as nb
import numpy as np
from numpy.typing import NDArray

_BITS = 21  # cell coordinates, relative to the lowest cell, are packed in 21 bits each
_MAX_CELLS_PER_AXIS = (1 << _BITS) - 1
# Cells a hair larger than the radius: floor(x / cell) of two points exactly one radius apart
# then never differs by 2 through rounding, so the 27-cell search stays exact.
_CELL_SLACK = 1.0 + 1e-9
_BLOCK = 16
#: Fewer queries than this are counted on one thread: waking the others costs more.
PARALLEL_MIN_QUERIES = 30_000
# Own cell first (most neighbours are there), then the 26 around it.
_OFFSETS = np.array(
    [(0, 0, 0)]
    + [
        (dx, dy, dz)
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dz in (-1, 0, 1)
        if (dx, dy, dz) != (0, 0, 0)
    ],
    dtype=np.int64,
)


@nb.njit(cache=True)
def _hash(key: np.int64, mask: np.int64) -> np.int64:
    # Fibonacci hashing of the packed key; the high bits are the best mixed.
    h = np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)
    return np.int64(np.int64(h >> np.uint64(32)) & mask)


@nb.njit(cache=True)
def _slot(table: NDArray[np.int64], key: np.int64) -> np.int64:
    """Where ``key`` is in the open-addressing table, or the free slot it would take."""
    mask = np.int64(table.shape[0] - 1)
    s = _hash(key, mask)
    while table[s] != -1 and table[s] != key:
        s = (s + 1) & mask
    return s


@nb.njit(cache=True)
def _lookup(table: NDArray[np.int64], ids: NDArray[np.int64], key: np.int64) -> np.int64:
    s = _slot(table, key)
    return np.int64(ids[s]) if table[s] == key else np.int64(-1)


@nb.njit(cache=True)
def _cell_key(x: float, y: float, z: float, inv: float, base: NDArray[np.int64]) -> np.int64:
    """The packed key of the cell of (x, y, z), cells of 1 / ``inv`` from ``base``."""
    cx = np.int64(np.floor(x * inv)) - base[0]
    cy = np.int64(np.floor(y * inv)) - base[1]
    cz = np.int64(np.floor(z * inv)) - base[2]
    return np.int64((cx << 42) | (cy << 21) | cz)


@nb.njit(cache=True)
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
            band[i] = np.int64(np.floor(np.log2(radius[i] / r_min)))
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


@nb.njit(cache=True)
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


@nb.njit(cache=True)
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


@nb.njit(cache=True)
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


@nb.njit(cache=True, parallel=True)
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


@nb.njit(cache=True)
def _in_box(
    points: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> NDArray[np.int64]:
    out = np.empty(points.shape[0], np.int64)
    m = 0
    for i in range(points.shape[0]):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        if lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2]:
            out[m] = i
            m += 1
    return out[:m]


@nb.njit(cache=True)
def _box(
    query: NDArray[np.float64], radius: NDArray[np.float64], sel: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """The box around the selected queries widened by their largest radius, and that radius."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    r_max = 0.0
    for i in sel:
        r_max = max(r_max, radius[i])
        for a in range(3):
            lo[a] = min(lo[a], query[i, a])
            hi[a] = max(hi[a], query[i, a])
    return lo - r_max, hi + r_max, r_max


@nb.njit(cache=True)
def _build(
    ref: NDArray[np.float64],
    query: NDArray[np.float64],
    sel: NDArray[np.int64],
    cell: float,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    shared: bool = False,
) -> tuple[
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
]:
    """Cells of ``ref`` and of the queries ``sel``: hash table, per-cell ranges, sorted points.

    ``ref`` points outside the box [lo, hi] cannot be neighbours of any query and are left
    out, and so are non-finite ones. The queries ``sel`` are finite and inside the box.
    ``shared``: the queries are points of ``ref`` (``query is ref``), hashed once.
    """
    nq = sel.shape[0]
    inv = 1.0 / cell  # a product rounds like the quotient; the cell slack covers either
    base = np.empty(3, np.int64)
    span = 1.0
    for a in range(3):
        base[a] = np.int64(np.floor(lo[a] * inv)) - 1
        span *= np.floor(hi[a] * inv) - base[a] + 2
    # The reference points in the box first: a few queries on many points (a line of sight,
    # the last undecided points of a scan) then touch only those afterwards.
    inbox = _in_box(ref, lo, hi)  # NaN fails every comparison, so it is left out too
    m = inbox.shape[0]
    # At most one cell per point and per cell of the box; a half-full table probes little.
    n_points = m if shared else m + nq
    size = 16
    while size < 2 * min(float(n_points), span):
        size *= 2
    table = np.full(size, -1, np.int64)
    ids = np.empty(size, np.int64)
    cell_key = np.empty(max(1, min(n_points, size)), np.int64)
    n_cells = 0
    r_cell = np.empty(m, np.int64)
    q_cell = np.empty(nq, np.int64)
    last_key, last_id = np.int64(-1), np.int64(-1)
    for t in range(nq if shared else 0, nq + m):
        p = query if t < nq else ref
        i = sel[t] if t < nq else inbox[t - nq]
        key = _cell_key(p[i, 0], p[i, 1], p[i, 2], inv, base)
        if key != last_key:  # scan order is coherent: runs of points share a cell
            s = _slot(table, key)
            if table[s] == -1:
                table[s] = key
                ids[s] = n_cells
                cell_key[n_cells] = key
                n_cells += 1
            last_key, last_id = key, ids[s]
        if t < nq:
            q_cell[t] = last_id
        else:
            r_cell[t - nq] = last_id
    if shared:  # each query is a reference point in the box: its cell is in the table
        for t in range(nq):
            i = sel[t]
            q_cell[t] = _lookup(
                table, ids, _cell_key(query[i, 0], query[i, 1], query[i, 2], inv, base)
            )
    # Counting sort of both point sets by cell id.
    r_start = np.zeros(n_cells + 1, np.int64)
    q_start = np.zeros(n_cells + 1, np.int64)
    for k in range(m):
        r_start[r_cell[k] + 1] += 1
    for t in range(nq):
        q_start[q_cell[t] + 1] += 1
    for c in range(n_cells):
        r_start[c + 1] += r_start[c]
        q_start[c + 1] += q_start[c]
    r_fill = r_start[:-1].copy()
    # One row per axis (structure of arrays): the distance loop then runs in SIMD lanes.
    ref_sorted = np.empty((3, r_start[n_cells]), np.float64)
    r_index = np.empty(r_start[n_cells], np.int64)
    for k in range(m):
        c, i = r_cell[k], inbox[k]
        j = r_fill[c]
        ref_sorted[0, j], ref_sorted[1, j], ref_sorted[2, j] = ref[i, 0], ref[i, 1], ref[i, 2]
        r_index[j] = i
        r_fill[c] = j + 1
    q_fill = q_start[:-1].copy()
    q_order = np.empty(nq, np.int64)
    for t in range(nq):
        c = q_cell[t]
        q_order[q_fill[c]] = sel[t]
        q_fill[c] += 1
    keys = cell_key[:n_cells].copy()
    return table, ids, keys, ref_sorted, r_start, q_start, q_order, r_index


#: A built cell grid: hash table, cell ids, cell keys, sorted reference coordinates (3, n),
#: reference start per cell, query start per cell, query order, reference index per sorted
#: point.
_Grid = tuple[
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
]


@nb.njit(cache=True)
def _count_cells(
    c_first: int,
    c_end: int,
    query: NDArray[np.float64],
    radius: NDArray[np.float64],
    stop_at: int,
    grid: _Grid,
    out: NDArray[np.int64],
) -> None:
    """Counts of the queries in cells ``c_first`` … ``c_end - 1``, written to ``out``."""
    table, ids, cell_key, ref_sorted, r_start, q_start, q_order, _ = grid
    field = np.int64((1 << _BITS) - 1)
    n_off = _OFFSETS.shape[0]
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
                ((cx + _OFFSETS[k, 0]) << 42)
                | ((cy + _OFFSETS[k, 1]) << 21)
                | (cz + _OFFSETS[k, 2])
            )
            nid = _lookup(table, ids, nkey)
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


@nb.njit(cache=True, parallel=True)
def _count_cells_parallel(
    chunks: NDArray[np.int64],
    query: NDArray[np.float64],
    radius: NDArray[np.float64],
    stop_at: int,
    grid: _Grid,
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
    lo, hi, r_max = _box(query, radius, sel)
    cell = r_max * _CELL_SLACK
    if float(np.max((hi - lo) / cell)) + 3 >= _MAX_CELLS_PER_AXIS:
        # Wider than 21 bits of cells (kilometres at lidar radii): the k-d tree has no limit.
        out[sel] = count_neighbours_reference(query[sel], ref, radius[sel], stop_at)
        return
    grid = _build(ref, query, sel, cell, lo, hi, query is ref)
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


def in_box(
    points: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> NDArray[np.int64]:
    """Indices of the points inside the box [lo, hi] (bounds included), in one pass.

    >>> in_box(np.array([[0.0, 0, 0], [2.0, 0, 0]]), np.full(3, -1.0), np.ones(3)).tolist()
    [0]
    """
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    lo_, hi_ = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    out: NDArray[np.int64] = _in_box(p, lo_, hi_)
    return out


# --- k nearest within a radius --------------------------------------------------------------


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def _nearest_cells(
    query: NDArray[np.float64],
    radius: float,
    grid: _Grid,
    dist: NDArray[np.float64],
    index: NDArray[np.int64],
    missing: int,
) -> None:
    """The ``k`` nearest references closer than ``radius`` to each query, nearest first."""
    table, ids, cell_key, ref_sorted, r_start, q_start, q_order, r_index = grid
    field = np.int64((1 << _BITS) - 1)
    k = dist.shape[1]
    r2 = radius * radius
    rx, ry, rz = ref_sorted[0], ref_sorted[1], ref_sorted[2]
    best_d = np.empty(k, np.float64)
    best_i = np.empty(k, np.int64)
    for c in range(cell_key.shape[0]):
        if q_start[c + 1] == q_start[c]:
            continue
        key = cell_key[c]
        cx, cy, cz = key >> 42, (key >> 21) & field, key & field
        for t in range(q_start[c], q_start[c + 1]):
            i = q_order[t]
            x, y, z = query[i, 0], query[i, 1], query[i, 2]
            m = 0
            for o in range(_OFFSETS.shape[0]):
                nkey = (
                    ((cx + _OFFSETS[o, 0]) << 42)
                    | ((cy + _OFFSETS[o, 1]) << 21)
                    | (cz + _OFFSETS[o, 2])
                )
                nid = _lookup(table, ids, nkey)
                if nid < 0:
                    continue
                for j in range(r_start[nid], r_start[nid + 1]):
                    ex = rx[j] - x
                    ey = ry[j] - y
                    ez = rz[j] - z
                    d2 = ex * ex + ey * ey + ez * ez
                    if d2 < r2:
                        m = keep_nearest(best_d, best_i, m, d2, r_index[j])
            for s in range(k):
                if s < m:
                    dist[i, s] = np.sqrt(best_d[s])
                    index[i, s] = best_i[s]
                else:
                    dist[i, s] = np.inf
                    index[i, s] = missing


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
    dist = np.full((n, k), np.inf)
    index = np.full((n, k), p.shape[0], np.int64)
    sel = np.flatnonzero(np.isfinite(q).all(axis=1))
    if sel.size == 0 or p.shape[0] == 0:
        return dist, index
    r = np.full(n, float(radius))
    lo, hi, _ = _box(q, r, sel)
    cell = radius * _CELL_SLACK
    if float(np.max((hi - lo) / cell)) + 3 >= _MAX_CELLS_PER_AXIS:
        return nearest_within_reference(q, p, radius, k)
    grid = _build(p, q, sel, cell, lo, hi)
    _nearest_cells(q, float(radius), grid, dist, index, p.shape[0])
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


# --- Euclidean clusters --------------------------------------------------------------------

#: Cells searched per axis and side before the k-d tree form is used instead (13³ cells).
_MAX_CLUSTER_REACH = 6


@nb.njit(cache=True)
def _find(parent: NDArray[np.int64], i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@nb.njit(cache=True)
def _components(
    points: NDArray[np.float64],
    tol: NDArray[np.float64],
    order: NDArray[np.int64],
    keys: NDArray[np.int64],
    starts: NDArray[np.int64],
    cell: float,
    reach: int,
    tol_max: float,
) -> NDArray[np.int64]:
    """Component labels, numbered by each component's smallest point index."""
    n = points.shape[0]
    parent = np.arange(n)
    n_cells = keys.shape[0]
    field = np.int64((1 << _BITS) - 1)
    # All points of one cell are joined: the cell's diagonal is below the smallest tolerance.
    for c in range(n_cells):
        for t in range(starts[c] + 1, starts[c + 1]):
            parent[order[t]] = order[starts[c]]
    for a in range(n_cells):
        ka = keys[a]
        ax, ay, az = ka >> 42, (ka >> 21) & field, ka & field
        for dx in range(-reach, reach + 1):
            for dy in range(-reach, reach + 1):
                for dz in range(-reach, reach + 1):
                    # Closest possible distance between the two cells, in cells.
                    gx = max(abs(dx) - 1, 0)
                    gy = max(abs(dy) - 1, 0)
                    gz = max(abs(dz) - 1, 0)
                    if cell * np.sqrt(gx * gx + gy * gy + gz * gz) > tol_max:
                        continue
                    kb = ((ax + dx) << 42) | ((ay + dy) << 21) | (az + dz)
                    if kb <= ka:
                        continue  # each pair of cells once (and not a cell with itself)
                    b = np.searchsorted(keys, kb)
                    if b >= n_cells or keys[b] != kb:
                        continue
                    ra = _find(parent, order[starts[a]])
                    rb = _find(parent, order[starts[b]])
                    if ra == rb:
                        continue
                    joined = False
                    for s in range(starts[a], starts[a + 1]):
                        i = order[s]
                        for u in range(starts[b], starts[b + 1]):
                            j = order[u]
                            lo, hi = (i, j) if i < j else (j, i)
                            # As numpy's norm of p[lo] - p[hi]: ((x² + y²) + z²), then sqrt.
                            ex = points[lo, 0] - points[hi, 0]
                            ey = points[lo, 1] - points[hi, 1]
                            ez = points[lo, 2] - points[hi, 2]
                            d = np.sqrt(ex * ex + ey * ey + ez * ez)
                            if d <= min(tol[i], tol[j]):
                                parent[ra] = rb
                                joined = True
                                break
                        if joined:
                            break
    labels = np.full(n, -1, np.int64)
    root_label = np.full(n, -1, np.int64)
    n_labels = 0
    for i in range(n):  # first seen = smallest index: the numbering of scipy's components
        r = _find(parent, i)
        if root_label[r] < 0:
            root_label[r] = n_labels
            n_labels += 1
        labels[i] = root_label[r]
    return labels


def connected_within(points: NDArray[np.float64], tol: NDArray[np.float64]) -> NDArray[np.int64]:
    """Euclidean clusters: points i, j join when ``|p_i − p_j| <= min(tol_i, tol_j)``.

    Labels are numbered by each cluster's smallest point index, as scipy's
    ``connected_components`` numbers them. On cells of ``min(tol) / √3`` every cell is one
    cluster at once, and two neighbouring cells need one joining pair, found or ruled out,
    instead of all pairs; where the tolerances differ too much for that (more than
    :data:`_MAX_CLUSTER_REACH` cells), :func:`connected_within_reference` answers.

    >>> connected_within(np.array([[0.0, 0, 0], [5.0, 0, 0], [0.1, 0, 0]]), np.full(3, 0.2))
    array([0, 1, 0])
    """
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    t = np.ascontiguousarray(np.broadcast_to(np.asarray(tol, dtype=np.float64), p.shape[:1]))
    n = p.shape[0]
    if n == 0:
        return np.zeros(0, np.int64)
    tol_min, tol_max = float(t.min()), float(t.max())
    if not (np.isfinite(p).all() and np.isfinite(t).all()) or tol_min <= 0:
        return connected_within_reference(p, t)
    # A hair below min(tol) / √3: a cell's diagonal stays clearly below every tolerance.
    cell = tol_min / np.sqrt(3.0) * (1.0 - 1e-9)
    reach = int(np.floor(tol_max / cell)) + 1
    lo = p.min(axis=0)
    span = np.floor((p.max(axis=0) - lo) / cell) + 2 * reach + 2
    if reach > _MAX_CLUSTER_REACH or float(span.max()) >= _MAX_CELLS_PER_AXIS:
        return connected_within_reference(p, t)
    c = np.floor((p - lo) / cell).astype(np.int64) + reach + 1
    keys = (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]
    order = np.argsort(keys, kind="stable")
    uniq, first = np.unique(keys[order], return_index=True)
    starts = np.append(first, n).astype(np.int64)
    labels: NDArray[np.int64] = _components(
        p, t, order.astype(np.int64), uniq, starts, cell, reach, tol_max
    )
    return labels


def connected_within_reference(
    points: NDArray[np.float64], tol: NDArray[np.float64]
) -> NDArray[np.int64]:
    """:func:`connected_within` from all pairs (scipy's k-d tree and connected components).

    >>> connected_within_reference(np.array([[0.0, 0, 0], [5.0, 0, 0], [0.1, 0, 0]]),
    ...                            np.full(3, 0.2))
    array([0, 1, 0])
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = points.shape[0]
    if n == 0:
        return np.zeros(0, np.int64)
    pairs = cKDTree(points).query_pairs(float(tol.max()), output_type="ndarray")
    if pairs.size:
        dist = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
        pairs = pairs[dist <= np.minimum(tol[pairs[:, 0]], tol[pairs[:, 1]])]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    out: NDArray[np.int64] = labels.astype(np.int64)
    return out
