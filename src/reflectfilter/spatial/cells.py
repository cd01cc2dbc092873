"""Cell grids on a compact hash (numba): the structure the neighbour searches share.

Every occupied cell gets a dense id from an open-addressing hash table, and a counting sort
puts the points of each cell next to each other, so no ``argsort`` and no binary search.
Cell coordinates, relative to the lowest cell of the box, are packed into one 63-bit key.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

BITS = 21  # cell coordinates, relative to the lowest cell, are packed in 21 bits each
MAX_CELLS_PER_AXIS = (1 << BITS) - 1
# Cells a hair larger than the radius: floor(x / cell) of two points exactly one radius apart
# then never differs by 2 through rounding, so the 27-cell search stays exact.
CELL_SLACK = 1.0 + 1e-9
# Own cell first (most neighbours are there), then the 26 around it.
NEIGHBOUR_OFFSETS = np.array(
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


@nb.njit(cache=True, nogil=True)
def hash_key(key: np.int64, mask: np.int64) -> np.int64:
    # Fibonacci hashing of the packed key; the high bits are the best mixed.
    h = np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)
    return np.int64(np.int64(h >> np.uint64(32)) & mask)


@nb.njit(cache=True, nogil=True)
def slot(table: NDArray[np.int64], key: np.int64) -> np.int64:
    """Where ``key`` is in the open-addressing table, or the free slot it would take."""
    mask = np.int64(table.shape[0] - 1)
    s = hash_key(key, mask)
    while table[s] != -1 and table[s] != key:
        s = (s + 1) & mask
    return s


@nb.njit(cache=True, nogil=True)
def lookup(table: NDArray[np.int64], ids: NDArray[np.int64], key: np.int64) -> np.int64:
    s = slot(table, key)
    return np.int64(ids[s]) if table[s] == key else np.int64(-1)


@nb.njit(cache=True, nogil=True)
def _cell_key(x: float, y: float, z: float, inv: float, base: NDArray[np.int64]) -> np.int64:
    """The packed key of the cell of (x, y, z), cells of 1 / ``inv`` from ``base``."""
    cx = np.int64(np.floor(x * inv)) - base[0]
    cy = np.int64(np.floor(y * inv)) - base[1]
    cz = np.int64(np.floor(z * inv)) - base[2]
    return np.int64((cx << 42) | (cy << 21) | cz)


@nb.njit(cache=True, nogil=True)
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


@nb.njit(cache=True, nogil=True)
def box_around(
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


#: A built cell grid: hash table, cell ids, cell keys, sorted reference coordinates (3, n),
#: reference start per cell, query start per cell, query order, reference index per sorted
#: point.
Grid = tuple[
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
]


@nb.njit(cache=True, nogil=True)
def build_grid(
    ref: NDArray[np.float64],
    query: NDArray[np.float64],
    sel: NDArray[np.int64],
    cell: float,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    shared: bool = False,
) -> Grid:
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
    n_points = m if shared else m + nq
    first = nq if shared else 0
    # Every point's key first, and the runs of equal keys among them (scan order is
    # coherent: runs of points share a cell), at least one per cell.
    point_key = np.empty(nq + m, np.int64)
    runs = 0
    last_key = np.int64(-1)
    for t in range(first, nq + m):
        p = query if t < nq else ref
        i = sel[t] if t < nq else inbox[t - nq]
        key = _cell_key(p[i, 0], p[i, 1], p[i, 2], inv, base)
        point_key[t] = key
        if key != last_key:
            runs += 1
            last_key = key
    # At most one cell per run and per cell of the box; a half-full table probes little,
    # and one no larger stays in cache for the lookups (a scanner's directions: a cell of
    # 1.5° holds dozens of returns, so a table sized by the points is mostly empty).
    size = 16
    while size < 2 * min(float(runs), span):
        size *= 2
    table = np.full(size, -1, np.int64)
    ids = np.empty(size, np.int64)
    cell_key = np.empty(max(1, min(n_points, size)), np.int64)
    n_cells = 0
    r_cell = np.empty(m, np.int64)
    q_cell = np.empty(nq, np.int64)
    last_key, last_id = np.int64(-1), np.int64(-1)
    for t in range(first, nq + m):
        key = point_key[t]
        if key != last_key:
            s = slot(table, key)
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
            q_cell[t] = lookup(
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
