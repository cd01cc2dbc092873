"""Radius neighbour counting on a voxel hash (numba): the kernel of the outlier filters.

Exact counts, stopped as soon as a point has enough neighbours: a point only needs
to know whether it has ``n`` neighbours, not how many (NOTES §6: 26 ms for 120k points,
10× scipy's ``query_ball_point``). Radii may differ per point (range-adaptive outlier
test); points are then handled in radius bands, each with a hash of its own cell size.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

_OFFSET = 1 << 20  # cell coordinates are stored in 21 bits each


@nb.njit(cache=True)
def _cell_keys(cells: NDArray[np.int64]) -> NDArray[np.int64]:
    n = cells.shape[0]
    keys = np.empty(n, np.int64)
    for i in range(n):
        keys[i] = (
            ((cells[i, 0] + _OFFSET) << 42)
            | ((cells[i, 1] + _OFFSET) << 21)
            | (cells[i, 2] + _OFFSET)
        )
    return keys


@nb.njit(cache=True, parallel=True)
def _count_kernel(
    query: NDArray[np.float64],
    radius: NDArray[np.float64],
    ref_sorted: NDArray[np.float64],
    uniq_keys: NDArray[np.int64],
    starts: NDArray[np.int64],
    cell: float,
    stop_at: int,
) -> NDArray[np.int64]:
    n = query.shape[0]
    out = np.zeros(n, np.int64)
    for i in nb.prange(n):
        cx = np.int64(np.floor(query[i, 0] / cell))
        cy = np.int64(np.floor(query[i, 1] / cell))
        cz = np.int64(np.floor(query[i, 2] / cell))
        r2 = radius[i] * radius[i]
        count = 0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    key = (
                        ((cx + dx + _OFFSET) << 42)
                        | ((cy + dy + _OFFSET) << 21)
                        | (cz + dz + _OFFSET)
                    )
                    k = np.searchsorted(uniq_keys, key)
                    if k >= uniq_keys.shape[0] or uniq_keys[k] != key:
                        continue
                    for j in range(starts[k], starts[k + 1]):
                        ex = ref_sorted[j, 0] - query[i, 0]
                        ey = ref_sorted[j, 1] - query[i, 1]
                        ez = ref_sorted[j, 2] - query[i, 2]
                        if ex * ex + ey * ey + ez * ez <= r2:
                            count += 1
                            if count >= stop_at:
                                break
                    if count >= stop_at:
                        break
                if count >= stop_at:
                    break
            if count >= stop_at:
                break
        out[i] = count
    return out


def _count_fixed_cell(
    query: NDArray[np.float64], radius: NDArray[np.float64], ref: NDArray[np.float64], stop_at: int
) -> NDArray[np.int64]:
    cell = float(radius.max())
    cells = np.floor(ref / cell).astype(np.int64)
    keys = _cell_keys(cells)
    order = np.argsort(keys, kind="stable")
    keys = keys[order]
    uniq, first = np.unique(keys, return_index=True)
    starts = np.append(first, keys.shape[0]).astype(np.int64)
    return _count_kernel(
        query, radius, np.ascontiguousarray(ref[order]), uniq, starts, cell, stop_at
    )


def count_neighbours(
    query: NDArray[np.float64],
    ref: NDArray[np.float64],
    radius: float | NDArray[np.float64],
    stop_at: int,
) -> NDArray[np.int64]:
    """For each query point, the number of ``ref`` points within its radius, capped at ``stop_at``.

    A query point that is itself in ``ref`` counts itself. ``radius`` is one value or one per
    query point; per-point radii are grouped in bands (each band's cell size is its largest
    radius, at most twice its smallest) so the 27-cell search stays exact and small.

    >>> pts = np.array([[0.0, 0, 0], [0.05, 0, 0], [1.0, 0, 0]])
    >>> count_neighbours(pts, pts, 0.1, stop_at=10).tolist()
    [2, 2, 1]
    """
    q = np.ascontiguousarray(query, dtype=np.float64)
    ref = np.ascontiguousarray(ref, dtype=np.float64)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (q.shape[0],))
    out = np.zeros(q.shape[0], np.int64)
    if q.shape[0] == 0 or ref.shape[0] == 0 or stop_at <= 0:
        return out
    if float(np.ptp(r)) == 0.0:
        return _count_fixed_cell(q, np.ascontiguousarray(r), ref, stop_at)
    band = np.floor(np.log2(r / r.min())).astype(np.int64)
    for b in np.unique(band):
        sel = np.flatnonzero(band == b)
        rb = np.ascontiguousarray(r[sel])
        # Only reference points near this band's query points can be neighbours.
        lo = q[sel].min(axis=0) - rb.max()
        hi = q[sel].max(axis=0) + rb.max()
        near = np.all((ref >= lo) & (ref <= hi), axis=1)
        out[sel] = _count_fixed_cell(q[sel], rb, ref[near], stop_at)
    return out
