"""Euclidean clusters on cells of the smallest tolerance (numba)."""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.cells import BITS, MAX_CELLS_PER_AXIS, lookup, slot

#: Cells searched per axis and side before the k-d tree form is used instead (13³ cells).
_MAX_CLUSTER_REACH = 6


@nb.njit(cache=True, nogil=True)
def _find(parent: NDArray[np.int64], i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@nb.njit(cache=True, nogil=True)
def _numbered(parent: NDArray[np.int64]) -> NDArray[np.int64]:
    """Component labels of a union-find forest, numbered by each component's smallest
    point index (first seen = smallest index: the numbering of scipy's components)."""
    n = parent.shape[0]
    labels = np.full(n, -1, np.int64)
    root_label = np.full(n, -1, np.int64)
    n_labels = 0
    for i in range(n):
        r = _find(parent, i)
        if root_label[r] < 0:
            root_label[r] = n_labels
            n_labels += 1
        labels[i] = root_label[r]
    return labels


@nb.njit(cache=True, nogil=True)
def _extent(
    p: NDArray[np.float64], t: NDArray[np.float64]
) -> tuple[bool, float, float, NDArray[np.float64], NDArray[np.float64]]:
    """Whether every point and tolerance is finite; the least and greatest tolerance; the
    points' box."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    t_min, t_max, finite = np.inf, -np.inf, True
    for i in range(p.shape[0]):
        finite = finite and np.isfinite(t[i])
        t_min, t_max = min(t_min, t[i]), max(t_max, t[i])
        for a in range(3):
            finite = finite and np.isfinite(p[i, a])
            lo[a], hi[a] = min(lo[a], p[i, a]), max(hi[a], p[i, a])
    return finite, t_min, t_max, lo, hi


@nb.njit(cache=True, nogil=True)
def _shells(
    reach: NDArray[np.int64], cell: float, tol_max: float
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """Cell offsets within ``reach`` per axis that can hold a pair within ``tol_max``,
    nearest first; the closest possible distance of each; where each shell of one closest
    distance starts (the last entry: their number). The distance grows with the integer
    sum of squared cell gaps, so the shells are sorted by that (counting sort)."""
    r0, r1, r2 = reach[0], reach[1], reach[2]
    total = (2 * r0 + 1) * (2 * r1 + 1) * (2 * r2 + 1)
    d = np.empty((total, 3), np.int64)
    g2 = np.empty(total, np.int64)
    m = 0
    for dx in range(-r0, r0 + 1):
        for dy in range(-r1, r1 + 1):
            for dz in range(-r2, r2 + 1):
                gx, gy, gz = max(abs(dx) - 1, 0), max(abs(dy) - 1, 0), max(abs(dz) - 1, 0)
                s = gx * gx + gy * gy + gz * gz
                if (dx == 0 and dy == 0 and dz == 0) or cell * np.sqrt(float(s)) > tol_max:
                    continue
                d[m, 0], d[m, 1], d[m, 2], g2[m] = dx, dy, dz, s
                m += 1
    top = 0
    for o in range(m):
        top = max(top, g2[o])
    count = np.zeros(top + 2, np.int64)
    for o in range(m):
        count[g2[o] + 1] += 1
    for v in range(top + 1):
        count[v + 1] += count[v]
    first = count[:-1].copy()
    shells = np.empty((m, 3), np.int64)
    gaps = np.empty(m)
    for o in range(m):
        j = first[g2[o]]
        first[g2[o]] += 1
        shells[j] = d[o]
        gaps[j] = cell * np.sqrt(float(g2[o]))
    n_shells = 0
    for v in range(top + 1):
        n_shells += count[v + 1] > count[v]
    shell_starts = np.empty(n_shells + 1, np.int64)
    n_shells = 0
    for v in range(top + 1):
        if count[v + 1] > count[v]:
            shell_starts[n_shells] = count[v]
            n_shells += 1
    shell_starts[n_shells] = m
    return shells, gaps, shell_starts


@nb.njit(cache=True, nogil=True)
def _cells(
    p: NDArray[np.float64],
    t: NDArray[np.float64],
    cell: float,
    lo: NDArray[np.float64],
    reach: int,
) -> tuple[
    NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]
]:
    """The points by cell: their order, the sorted cell keys, each cell's start in that
    order (the last entry: the number of points), each cell's largest tolerance, and the
    cells' extent per axis (at most ``reach``)."""
    n = p.shape[0]
    keys = np.empty(n, np.int64)
    c_min = np.full(3, np.iinfo(np.int64).max)
    c_max = np.full(3, np.iinfo(np.int64).min)
    for i in range(n):
        key = np.int64(0)
        for a in range(3):
            ca = np.int64(np.floor((p[i, a] - lo[a]) / cell)) + reach + 1
            c_min[a], c_max[a] = min(c_min[a], ca), max(c_max[a], ca)
            key = (key << 21) | ca
        keys[i] = key
    order = np.argsort(keys, kind="mergesort")
    n_cells = 0
    for s in range(n):
        n_cells += s == 0 or keys[order[s]] != keys[order[s - 1]]
    uniq = np.empty(n_cells, np.int64)
    starts = np.empty(n_cells + 1, np.int64)
    cell_tol = np.empty(n_cells)
    c = -1
    for s in range(n):
        i = order[s]
        if s == 0 or keys[i] != keys[order[s - 1]]:
            c += 1
            uniq[c], starts[c], cell_tol[c] = keys[i], s, t[i]
        cell_tol[c] = max(cell_tol[c], t[i])
    starts[n_cells] = n
    per_axis = np.minimum(reach, c_max - c_min)
    return order, uniq, starts, cell_tol, per_axis


@nb.njit(cache=True, nogil=True)
def _join_cells(
    points: NDArray[np.float64],
    tol: NDArray[np.float64],
    order: NDArray[np.int64],
    starts: NDArray[np.int64],
    parent: NDArray[np.int64],
    a: int,
    b: int,
    box: NDArray[np.float64],
) -> None:
    """Join cells ``a`` and ``b`` if a pair of their points lies within both tolerances;
    ``box``: cell b's box (lowest corner, highest corner), widened by a hair."""
    ra = _find(parent, order[starts[a]])
    rb = _find(parent, order[starts[b]])
    if ra == rb:
        return
    for s in range(starts[a], starts[a + 1]):
        i = order[s]
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        # A point of a farther from b's box than its own tolerance has no partner there.
        gx = max(box[0] - px, 0.0, px - box[3])
        gy = max(box[1] - py, 0.0, py - box[4])
        gz = max(box[2] - pz, 0.0, pz - box[5])
        if gx * gx + gy * gy + gz * gz > tol[i] * tol[i]:
            continue
        for u in range(starts[b], starts[b + 1]):
            j = order[u]
            lo_, hi_ = (i, j) if i < j else (j, i)
            # As numpy's norm of p[lo] - p[hi]: ((x² + y²) + z²), then sqrt.
            ex = points[lo_, 0] - points[hi_, 0]
            ey = points[lo_, 1] - points[hi_, 1]
            ez = points[lo_, 2] - points[hi_, 2]
            if np.sqrt(ex * ex + ey * ey + ez * ez) <= min(tol[i], tol[j]):
                parent[ra] = rb
                return


@nb.njit(cache=True, nogil=True)
def _join_close_cells(
    points: NDArray[np.float64],
    tol: NDArray[np.float64],
    order: NDArray[np.int64],
    keys: NDArray[np.int64],
    starts: NDArray[np.int64],
    parent: NDArray[np.int64],
    cell_tol: NDArray[np.float64],
    grid: tuple[float, NDArray[np.float64], int, int],
) -> None:
    """Every pair of occupied cells close enough to hold a joining pair, joined where one
    does: for few cells, fewer pairs than the offsets each cell would look up. The touching
    pairs first, then the farther ones, most of them joined by then (one lookup each). Keys
    sort by their x field first: cells b > a farther than ``reach`` along x end a search.
    ``grid``: the cell size, the lowest corner, the border in cells and the reach."""
    cell, lo, offset, reach = grid
    field = np.int64((1 << BITS) - 1)
    margin = cell * 1e-6
    box = np.empty(6)
    n = keys.shape[0]
    xyz = np.empty((n, 3), np.int64)
    for a in range(n):
        xyz[a, 0], xyz[a, 1], xyz[a, 2] = keys[a] >> 42, (keys[a] >> 21) & field, keys[a] & field
    for touching in (True, False):
        for a in range(n):
            for b in range(a + 1, n):
                dx = xyz[b, 0] - xyz[a, 0]
                if dx > reach or cell * (dx - 1) > cell_tol[a]:
                    break  # too far along x for the largest tolerance of a
                dy, dz = abs(xyz[b, 1] - xyz[a, 1]), abs(xyz[b, 2] - xyz[a, 2])
                if (dx <= 1 and dy <= 1 and dz <= 1) != touching:
                    continue
                gx, gy, gz = max(dx - 1, 0), max(dy - 1, 0), max(dz - 1, 0)
                gap = cell * np.sqrt(float(gx * gx + gy * gy + gz * gz))
                if gap <= cell_tol[a] and gap <= cell_tol[b]:
                    _box_of(xyz[b, 0], xyz[b, 1], xyz[b, 2], lo, offset, cell, margin, box)
                    _join_cells(points, tol, order, starts, parent, a, int(b), box)


@nb.njit(cache=True, nogil=True)
def _components(
    points: NDArray[np.float64],
    tol: NDArray[np.float64],
    cell: float,
    lo: NDArray[np.float64],
    reach: int,
    tol_max: float,
) -> NDArray[np.int64]:
    """Component labels, numbered by each component's smallest point index, on cells of
    ``cell`` from ``lo`` (a border of ``reach + 1`` cells: no key field reaches 0).

    Cell pairs are taken shell by shell, the nearest first over all cells: most pairs of a
    far shell are then already joined through nearer ones and cost one lookup each, instead
    of a search of all their point pairs that finds none (components do not depend on the
    order in which joins are found). Where the cells are fewer than twice the offsets
    searched about each, :func:`_join_close_cells` takes the pairs of cells instead.
    """
    n = points.shape[0]
    order, keys, starts, cell_tol, per_axis = _cells(points, tol, cell, lo, reach)
    shells, gaps, shell_starts = _shells(per_axis, cell, tol_max)
    parent = np.arange(n)
    n_cells = keys.shape[0]
    field = np.int64((1 << BITS) - 1)
    offset = reach + 1
    # The box of a cell, widened by a hair: a point's cell comes from a floor that rounds.
    margin = cell * 1e-6
    box = np.empty(6)
    # All points of one cell are joined: the cell's diagonal is below the smallest tolerance.
    for c in range(n_cells):
        for t in range(starts[c] + 1, starts[c + 1]):
            parent[order[t]] = order[starts[c]]
    if n_cells < 2 * shells.shape[0]:
        grid = (cell, lo, offset, reach)
        _join_close_cells(points, tol, order, keys, starts, parent, cell_tol, grid)
        return _numbered(parent)
    # The cells by key on a hash table (sparse: most keys looked up hold no cell).
    size = 16
    while size < 4 * n_cells:
        size *= 2
    table = np.full(size, -1, np.int64)
    ids = np.empty(size, np.int64)
    for c in range(n_cells):
        s = slot(table, keys[c])
        table[s], ids[s] = keys[c], c
    for sh in range(shell_starts.shape[0] - 1):
        for a in range(n_cells):
            ka = keys[a]
            ax, ay, az = ka >> 42, (ka >> 21) & field, ka & field
            for o in range(shell_starts[sh], shell_starts[sh + 1]):
                if gaps[o] > cell_tol[a]:
                    continue
                bx, by, bz = ax + shells[o, 0], ay + shells[o, 1], az + shells[o, 2]
                kb = (bx << 42) | (by << 21) | bz
                if kb <= ka:
                    continue  # each pair of cells once (and not a cell with itself)
                b = lookup(table, ids, kb)
                if b < 0:
                    continue
                # A pair joins within the smaller of its two tolerances: cells too far
                # apart for either cell's largest are never joined by any pair.
                if gaps[o] > cell_tol[b]:
                    continue
                _box_of(bx, by, bz, lo, offset, cell, margin, box)
                _join_cells(points, tol, order, starts, parent, a, int(b), box)
    return _numbered(parent)


@nb.njit(cache=True, nogil=True)
def _box_of(
    bx: int,
    by: int,
    bz: int,
    lo: NDArray[np.float64],
    offset: int,
    cell: float,
    margin: float,
    box: NDArray[np.float64],
) -> None:
    box[0] = lo[0] + (bx - offset) * cell - margin
    box[1] = lo[1] + (by - offset) * cell - margin
    box[2] = lo[2] + (bz - offset) * cell - margin
    for a in range(3):
        box[3 + a] = box[a] + cell + 2 * margin


def connected_within(points: NDArray[np.float64], tol: NDArray[np.float64]) -> NDArray[np.int64]:
    """Euclidean clusters: points i, j join when ``|p_i − p_j| <= min(tol_i, tol_j)``.

    Labels are numbered by each cluster's smallest point index, as scipy's
    ``connected_components`` numbers them. On cells of ``min(tol) / √3`` every cell is one
    cluster at once, and two neighbouring cells need one joining pair, found or ruled out,
    instead of all pairs; where the tolerances differ too much for that (more than
    :data:`_MAX_CLUSTER_REACH` cells), they are taken in bands of a ratio of 2 each
    (:func:`_connected_in_bands`); a cloud wider than the cells can number (kilometres),
    :func:`connected_within_reference` answers.

    >>> connected_within(np.array([[0.0, 0, 0], [5.0, 0, 0], [0.1, 0, 0]]), np.full(3, 0.2))
    array([0, 1, 0])
    """
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    t = np.ascontiguousarray(np.broadcast_to(np.asarray(tol, dtype=np.float64), p.shape[:1]))
    n = p.shape[0]
    if n == 0:
        return np.zeros(0, np.int64)
    finite, tol_min, tol_max, lo, hi = _extent(p, t)
    if not finite or tol_min <= 0:
        return connected_within_reference(p, t)
    # A hair below min(tol) / √3: a cell's diagonal stays clearly below every tolerance.
    cell = tol_min / np.sqrt(3.0) * (1.0 - 1e-9)
    reach = int(np.floor(tol_max / cell)) + 1
    span = np.floor((hi - lo) / cell) + 2 * reach + 2
    if reach > _MAX_CLUSTER_REACH:
        return _connected_in_bands(p, t)
    if float(span.max()) >= MAX_CELLS_PER_AXIS:
        return connected_within_reference(p, t)
    labels: NDArray[np.int64] = _components(p, t, cell, lo, reach, tol_max)
    return labels


def _connected_in_bands(points: NDArray[np.float64], tol: NDArray[np.float64]) -> NDArray[np.int64]:
    """:func:`connected_within` where the tolerances differ too much for one cell size.

    A pair joins when ``d <= min(tol_i, tol_j)``. Band b holds the pairs whose smaller
    tolerance lies in [τ_b, 2 τ_b), τ_b = 2^b × the smallest: both points have a tolerance
    of at least τ_b, and the pair is within 2 τ_b. So the points with ``tol >= τ_b``, their
    tolerances capped at 2 τ_b, give every pair of band b and no false one, on cells sized
    for a ratio of 2. The bands' clusters are joined at the end.
    """
    n = points.shape[0]
    t_min = float(tol.min())
    n_bands = int(np.floor(np.log2(float(tol.max()) / t_min))) + 1
    parent = np.arange(n)
    for b in range(n_bands):
        tau = t_min * 2.0**b
        sel = np.flatnonzero(tol >= tau)
        if sel.size < 2:
            continue
        labels = connected_within(points[sel], np.minimum(tol[sel], 2.0 * tau))
        _, first = np.unique(labels, return_index=True)
        _union(parent, sel[first[labels]], sel)
    return _numbered(parent)


@nb.njit(cache=True, nogil=True)
def _union(parent: NDArray[np.int64], a: NDArray[np.int64], b: NDArray[np.int64]) -> None:
    """Join the components of ``a[i]`` and ``b[i]`` for every i."""
    for i in range(a.shape[0]):
        ra, rb = _find(parent, a[i]), _find(parent, b[i])
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)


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
