"""Euclidean clusters on cells of the smallest tolerance (numba)."""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.cells import BITS, MAX_CELLS_PER_AXIS

#: Cells searched per axis and side before the k-d tree form is used instead (13³ cells).
_MAX_CLUSTER_REACH = 6


@nb.njit(cache=True, nogil=True)
def _find(parent: NDArray[np.int64], i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


def _shells(
    reach: NDArray[np.int64], cell: float, tol_max: float
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """Cell offsets within ``reach`` per axis that can hold a pair within ``tol_max``,
    nearest first; the closest possible distance of each; where each shell of one closest
    distance starts (the last entry: their number)."""
    axes = [np.arange(-r, r + 1) for r in reach.tolist()]
    d = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    g = np.maximum(np.abs(d) - 1, 0)
    gap = cell * np.sqrt((g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1] + g[:, 2] * g[:, 2]).astype(float))
    keep = (gap <= tol_max) & (d != 0).any(axis=1)
    d, gap = d[keep], gap[keep]
    order = np.argsort(gap, kind="stable")
    d, gap = d[order], gap[order]
    starts = np.flatnonzero(np.diff(gap, prepend=-1.0))
    shells = np.ascontiguousarray(d, np.int64)
    return shells, np.ascontiguousarray(gap), np.append(starts, d.shape[0]).astype(np.int64)


@nb.njit(cache=True, nogil=True)
def _components(
    points: NDArray[np.float64],
    tol: NDArray[np.float64],
    order: NDArray[np.int64],
    keys: NDArray[np.int64],
    starts: NDArray[np.int64],
    cell: float,
    lo: NDArray[np.float64],
    offset: int,
    shells: NDArray[np.int64],
    gaps: NDArray[np.float64],
    shell_starts: NDArray[np.int64],
    cell_tol: NDArray[np.float64],
) -> NDArray[np.int64]:
    """Component labels, numbered by each component's smallest point index; ``shells``:
    the cell offsets to search, ``gaps`` their closest possible distances; ``cell_tol``:
    the largest tolerance in each cell.

    Cell pairs are taken shell by shell, the nearest first over all cells: most pairs of a
    far shell are then already joined through nearer ones and cost one lookup each, instead
    of a search of all their point pairs that finds none (components do not depend on the
    order in which joins are found).
    """
    n = points.shape[0]
    parent = np.arange(n)
    n_cells = keys.shape[0]
    field = np.int64((1 << BITS) - 1)
    # The box of a cell, widened by a hair: a point's cell comes from a floor that rounds.
    margin = cell * 1e-6
    # All points of one cell are joined: the cell's diagonal is below the smallest tolerance.
    for c in range(n_cells):
        for t in range(starts[c] + 1, starts[c + 1]):
            parent[order[t]] = order[starts[c]]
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
                b = np.searchsorted(keys, kb)
                if b >= n_cells or keys[b] != kb:
                    continue
                # A pair joins within the smaller of its two tolerances: cells too far
                # apart for either cell's largest are never joined by any pair.
                if gaps[o] > cell_tol[b]:
                    continue
                ra = _find(parent, order[starts[a]])
                rb = _find(parent, order[starts[b]])
                if ra == rb:
                    continue
                # Cell b's box: a point of a farther from it than its own tolerance has no
                # partner there.
                x0 = lo[0] + (bx - offset) * cell - margin
                y0 = lo[1] + (by - offset) * cell - margin
                z0 = lo[2] + (bz - offset) * cell - margin
                x1, y1, z1 = x0 + cell + 2 * margin, y0 + cell + 2 * margin, z0 + cell + 2 * margin
                joined = False
                for s in range(starts[a], starts[a + 1]):
                    i = order[s]
                    px, py, pz = points[i, 0], points[i, 1], points[i, 2]
                    gx = max(x0 - px, 0.0, px - x1)
                    gy = max(y0 - py, 0.0, py - y1)
                    gz = max(z0 - pz, 0.0, pz - z1)
                    if gx * gx + gy * gy + gz * gz > tol[i] * tol[i]:
                        continue
                    for u in range(starts[b], starts[b + 1]):
                        j = order[u]
                        lo_, hi_ = (i, j) if i < j else (j, i)
                        # As numpy's norm of p[lo] - p[hi]: ((x² + y²) + z²), then sqrt.
                        ex = points[lo_, 0] - points[hi_, 0]
                        ey = points[lo_, 1] - points[hi_, 1]
                        ez = points[lo_, 2] - points[hi_, 2]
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
    tol_min, tol_max = float(t.min()), float(t.max())
    if not (np.isfinite(p).all() and np.isfinite(t).all()) or tol_min <= 0:
        return connected_within_reference(p, t)
    # A hair below min(tol) / √3: a cell's diagonal stays clearly below every tolerance.
    cell = tol_min / np.sqrt(3.0) * (1.0 - 1e-9)
    reach = int(np.floor(tol_max / cell)) + 1
    lo = p.min(axis=0)
    span = np.floor((p.max(axis=0) - lo) / cell) + 2 * reach + 2
    if reach > _MAX_CLUSTER_REACH:
        return _connected_in_bands(p, t)
    if float(span.max()) >= MAX_CELLS_PER_AXIS:
        return connected_within_reference(p, t)
    c = np.floor((p - lo) / cell).astype(np.int64) + reach + 1
    keys = (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]
    order = np.argsort(keys, kind="stable")
    uniq, first = np.unique(keys[order], return_index=True)
    starts = np.append(first, n).astype(np.int64)
    # No cell lies further apart along an axis than the cloud spans: a flat cloud in its
    # own plane's coordinates (a pane's hits) searches a square of cells, not a cube.
    per_axis = np.minimum(reach, c.max(axis=0) - c.min(axis=0)).astype(np.int64)
    cell_tol = np.maximum.reduceat(t[order], first).astype(np.float64)
    shells, gaps, shell_starts = _shells(per_axis, cell, tol_max)
    labels: NDArray[np.int64] = _components(
        p,
        t,
        order.astype(np.int64),
        uniq,
        starts,
        cell,
        lo,
        reach + 1,
        shells,
        gaps,
        shell_starts,
        cell_tol,
    )
    return labels


def _connected_in_bands(points: NDArray[np.float64], tol: NDArray[np.float64]) -> NDArray[np.int64]:
    """:func:`connected_within` where the tolerances differ too much for one cell size.

    A pair joins when ``d <= min(tol_i, tol_j)``. Band b holds the pairs whose smaller
    tolerance lies in [τ_b, 2 τ_b), τ_b = 2^b × the smallest: both points have a tolerance
    of at least τ_b, and the pair is within 2 τ_b. So the points with ``tol >= τ_b``, their
    tolerances capped at 2 τ_b, give every pair of band b and no false one, on cells sized
    for a ratio of 2. The bands' clusters are joined at the end.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = points.shape[0]
    t_min = float(tol.min())
    n_bands = int(np.floor(np.log2(float(tol.max()) / t_min))) + 1
    heads, members = [], []
    for b in range(n_bands):
        tau = t_min * 2.0**b
        sel = np.flatnonzero(tol >= tau)
        if sel.size < 2:
            continue
        labels = connected_within(points[sel], np.minimum(tol[sel], 2.0 * tau))
        _, first = np.unique(labels, return_index=True)
        heads.append(sel[first[labels]])
        members.append(sel)
    lo = np.concatenate(heads) if heads else np.zeros(0, np.int64)
    hi = np.concatenate(members) if members else np.zeros(0, np.int64)
    graph = coo_matrix((np.ones(lo.size), (lo, hi)), shape=(n, n))
    _, out = connected_components(graph, directed=False)
    result: NDArray[np.int64] = out.astype(np.int64)
    return result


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
