"""A scan's returns by direction from the sensor, on a cell grid built once per scan (numba).

A scan's lines of sight are asked about many times (each reflected point, each sample of a
ray from a plane); a grid of the unit directions built once answers each question by its
27 cells, where a grid built per question passes over every return again.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.cells import (
    BITS,
    CELL_SLACK,
    NEIGHBOUR_OFFSETS,
    _cell_key,
    build_grid,
    lookup,
)
from reflectfilter.spatial.nearest import (
    _VISIT,
    PARALLEL_QUERIES,
    _earlier,
    cell_gaps,
    offset_gap2,
    sort_found,
    take_cell,
)

FloatArray = NDArray[np.float64]
#: A built direction grid: hash table, cell ids, sorted directions (3, n), start per cell,
#: direction index per sorted entry, and the lowest cell of its box.
DirectionCells = tuple[
    NDArray[np.int64],
    NDArray[np.int64],
    FloatArray,
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
]


@nb.njit(cache=True, nogil=True)
def unit_rays(
    xyz: FloatArray, origin: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Directions, ranges and indices of the points at a finite, non-zero distance from
    ``origin``; rounded as ``rays / np.linalg.norm(rays, axis=1)``."""
    n = xyz.shape[0]
    directions = np.empty((n, 3))
    ranges = np.empty(n)
    kept = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        x, y, z = xyz[i, 0] - origin[0], xyz[i, 1] - origin[1], xyz[i, 2] - origin[2]
        r = np.sqrt(x * x + y * y + z * z)
        if not (np.isfinite(r) and r > 0):
            continue
        ranges[m] = r
        kept[m] = i
        directions[m, 0], directions[m, 1], directions[m, 2] = x / r, y / r, z / r
        m += 1
    return directions[:m], ranges[:m], kept[:m]


@nb.njit(cache=True, nogil=True)
def _inside(x: float, y: float, z: float) -> bool:
    # A unit direction (or the zero vector); anything else is outside the grid's box.
    return abs(x) <= 1.5 and abs(y) <= 1.5 and abs(z) <= 1.5


#: The key step to each of the 27 cells about a query's: a sum, as no field of a query's
#: cell key is 0 or full (the grid's box leaves room about every unit direction).
_OFFSET_KEYS = (
    (NEIGHBOUR_OFFSETS[:, 0] << 42) + (NEIGHBOUR_OFFSETS[:, 1] << 21) + NEIGHBOUR_OFFSETS[:, 2]
)

#: The k best so far of one query: squared distances, cell ranks, direction indices.
#: Its buffers hold ``WITHIN`` × k: all within the radius where that many at most lie there.
WITHIN = 4
Best = tuple[FloatArray, NDArray[np.int64], NDArray[np.int64]]


@nb.njit(cache=True, nogil=True)
def _knn_one(
    x: float,
    y: float,
    z: float,
    grid: DirectionCells,
    r2: float,
    inv: float,
    visit: NDArray[np.int64],
    best: Best,
    gap: FloatArray,
) -> int:
    """The ``len(best[0])`` nearest directions closer than the radius to one query (none
    outside the grid's box), in the order and with the ties of
    :func:`reflectfilter.spatial.nearest.nearest_within`; how many were found."""
    if not _inside(x, y, z):
        return 0
    table, ids, ref_sorted, r_start, r_index, base = grid
    key = _cell_key(x, y, z, inv, base)
    cell_gaps(x, y, z, inv, gap)
    m = 0
    for u in range(27):
        o = visit[u]
        if offset_gap2(gap, o) > r2:
            continue  # every direction there is farther than the radius
        b = lookup(table, ids, key + _OFFSET_KEYS[o])
        if b >= 0:
            m = take_cell(x, y, z, r2, o, b, gap, ref_sorted, r_start, r_index, best, m)
    return m


@nb.njit(cache=True, nogil=True, inline="always")
def _within(
    x: float,
    y: float,
    z: float,
    grid: DirectionCells,
    r2: float,
    inv: float,
    visit: NDArray[np.int64],
    best: Best,
    gap: FloatArray,
) -> int:
    """Every direction closer than the radius to one query where at most ``len(best[0])``
    do: put in ``best`` in the order found (not sorted); their number. Where more lie within,
    ``len(best[0]) + 1`` and :func:`_knn_one` has to choose.

    A scan's lines of sight mostly hold a few dozen returns within the radius at most: one
    pass that keeps every one found, sorted after, is then the whole search, and cells
    farther than the radius from the query are not looked up at all."""
    if not _inside(x, y, z):
        return 0
    table, ids, ref_sorted, r_start, r_index, base = grid
    best_d, best_r, best_i = best
    k = best_d.shape[0]
    key = _cell_key(x, y, z, inv, base)
    cell_gaps(x, y, z, inv, gap)
    rx, ry, rz = ref_sorted[0], ref_sorted[1], ref_sorted[2]
    m = 0
    for u in range(27):
        o = visit[u]
        if offset_gap2(gap, o) > r2:
            continue  # every direction there is farther than the radius
        b = lookup(table, ids, key + _OFFSET_KEYS[o])
        if b < 0:
            continue
        for j in range(r_start[b], r_start[b + 1]):
            ex = rx[j] - x
            ey = ry[j] - y
            ez = rz[j] - z
            d2 = ex * ex + ey * ey + ez * ez
            if d2 >= r2:
                continue
            if m == k:
                return int(k) + 1
            best_d[m], best_r[m], best_i[m] = d2, o, r_index[j]
            m += 1
    return m


@nb.njit(cache=True, nogil=True, inline="always")
def _nearest(
    x: float,
    y: float,
    z: float,
    grid: DirectionCells,
    r2: float,
    inv: float,
    visit: NDArray[np.int64],
    best: Best,
    gap: FloatArray,
    k: int,
) -> int:
    """The ``k`` nearest of one query as :func:`_knn_one` finds them, in the first ``k`` of
    ``best`` (which holds ``WITHIN`` × ``k``) in any order
    (:func:`reflectfilter.spatial.nearest.sort_found` puts the nearest first); their number.

    Where more than ``k`` but at most ``WITHIN`` × ``k`` lie within the radius (a Hokuyo's
    0.25° steps put ~20 within 1.5°), all of them are kept in one pass and sorted in the
    order of :func:`_knn_one`, whose first ``k`` are its answer: fewer moves than keeping
    the ``k`` nearest sorted at every find. Only more than that go to :func:`_knn_one`."""
    m = _within(x, y, z, grid, r2, inv, visit, best, gap)
    if m <= k:
        return m
    if m <= best[0].shape[0]:
        sort_found(best, m)
        return k
    first_k = (best[0][:k], best[1][:k], best[2][:k])
    return _knn_one(x, y, z, grid, r2, inv, visit, first_k, gap)


@nb.njit(cache=True, nogil=True, parallel=True)
def _look(
    query: FloatArray,
    ranges: FloatArray,
    grid: DirectionCells,
    r2: float,
    inv: float,
    visit: NDArray[np.int64],
    index: NDArray[np.int64],
    first: FloatArray,
    parallel: bool,
) -> None:
    """Per query the indices of the ``index.shape[1]`` nearest directions (``len(ranges)``
    where fewer) and the least range among them (``inf`` where none)."""
    n, k = index.shape
    missing = ranges.shape[0]
    chunks = 64 if parallel else 1
    for c in nb.prange(chunks):
        cap = WITHIN * k
        best = (np.empty(cap, np.float64), np.empty(cap, np.int64), np.empty(cap, np.int64))
        gap = np.empty((3, 3))
        best_i = best[2]
        for i in range(c * n // chunks, (c + 1) * n // chunks):
            m = _nearest(query[i, 0], query[i, 1], query[i, 2], grid, r2, inv, visit, best, gap, k)
            sort_found(best, m)
            low = np.inf
            for s in range(k):
                if s < m:
                    index[i, s] = best_i[s]
                    low = min(low, ranges[best_i[s]])
                else:
                    index[i, s] = missing
            first[i] = low


@nb.njit(cache=True, nogil=True, parallel=True)
def _summary(
    query: FloatArray,
    query_ranges: FloatArray,
    ranges: FloatArray,
    grid: DirectionCells,
    r2: float,
    inv: float,
    visit: NDArray[np.int64],
    k: int,
    out: FloatArray,
    source: NDArray[np.int64],
    parallel: bool,
) -> None:
    """Per query, of the ``k`` nearest directions within the radius: the least and the
    greatest range, and the one whose range is nearest the query's (the first of the
    nearest-first order among equally near ranges) with that gap: ``out`` columns
    (least, greatest, gap), ``source`` its index; (inf, -inf, inf) and -1 where none."""
    n = query.shape[0]
    chunks = 64 if parallel else 1
    for c in nb.prange(chunks):
        cap = WITHIN * k
        best = (np.empty(cap, np.float64), np.empty(cap, np.int64), np.empty(cap, np.int64))
        gap_buffer = np.empty((3, 3))
        best_d, best_r, best_i = best
        for i in range(c * n // chunks, (c + 1) * n // chunks):
            m = _nearest(
                query[i, 0],
                query[i, 1],
                query[i, 2],
                grid,
                r2,
                inv,
                visit,
                best,
                gap_buffer,
                k,
            )
            low, high, gap, src, at = np.inf, -np.inf, np.inf, np.int64(-1), 0
            for s in range(m):
                r = ranges[best_i[s]]
                low = min(low, r)
                high = max(high, r)
                g = abs(r - query_ranges[i])
                if g < gap or (
                    g == gap
                    and src >= 0
                    and _earlier(
                        best_d[s], best_r[s], best_i[s], best_d[at], best_r[at], best_i[at]
                    )
                ):
                    gap, src, at = g, best_i[s], s
            out[i, 0], out[i, 1], out[i, 2] = low, high, gap
            source[i] = src


class DirectionGrid:
    """Unit directions on cells a hair wider than ``radius``: the ``k`` nearest within it,
    as :func:`reflectfilter.spatial.nearest.nearest_within` finds them (same order, same
    ties), with each query's cells found by hashing instead of a grid built per call.

    >>> dirs = np.array([[1.0, 0, 0], [0.0, 1, 0], [0.999, 0.0447, 0]])
    >>> g = DirectionGrid(dirs / np.linalg.norm(dirs, axis=1)[:, None], 0.1)
    >>> idx, first = g.look(np.array([[1.0, 0, 0]]), np.array([5.0, 6, 4]), 3)
    >>> idx.tolist(), first.tolist()
    ([[0, 2, 3]], [4.0])
    """

    def __init__(self, directions: FloatArray, radius: float) -> None:
        if not radius > 0:
            raise ValueError("DirectionGrid: the radius must be positive")
        p = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
        self.n = int(p.shape[0])
        self.radius = float(radius)
        cell = self.radius * CELL_SLACK
        # The box of every unit direction, with room for the 27 cells about any of them.
        lo, hi = np.full(3, -1.5 - 2 * cell), np.full(3, 1.5 + 2 * cell)
        self.inv = 1.0 / cell  # as build_grid computes it
        if float(np.max((hi - lo) * self.inv)) + 3 >= (1 << BITS) - 1:
            raise ValueError("DirectionGrid: the radius is too small for the cell keys")
        base = (np.floor(lo * self.inv) - 1).astype(np.int64)
        none = np.zeros(0, np.int64)
        table, ids, _, ref_sorted, r_start, _, _, r_index = build_grid(p, p, none, cell, lo, hi)
        self._grid = (table, ids, ref_sorted, r_start, r_index, base)

    def look(
        self, query: FloatArray, ranges: FloatArray, k: int
    ) -> tuple[NDArray[np.int64], FloatArray]:
        """Per query direction: the indices ``(n, k)`` of up to ``k`` directions closer than
        the radius, nearest first (``n`` of the grid where fewer), and the least of their
        ``ranges`` (one per direction of the grid; ``inf`` where none)."""
        q = np.ascontiguousarray(query, dtype=np.float64).reshape(-1, 3)
        rng = np.ascontiguousarray(ranges, dtype=np.float64)
        if k < 1 or rng.shape[0] != self.n:
            raise ValueError("DirectionGrid.look: k must be at least 1, one range a direction")
        index = np.empty((q.shape[0], k), np.int64)
        first = np.empty(q.shape[0])
        _look(
            q,
            rng,
            self._grid,
            self.radius**2,
            self.inv,
            _VISIT,
            index,
            first,
            q.shape[0] >= PARALLEL_QUERIES,
        )
        return index, first

    def summary(
        self, query: FloatArray, query_ranges: FloatArray, ranges: FloatArray, k: int
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray]:
        """Per query direction, of the returns :meth:`look` finds: the least and the greatest
        of their ``ranges`` (inf and -inf where none), the index of the one whose range is
        nearest to ``query_ranges`` (-1 where none) and that difference (inf where none).
        What :meth:`look` gives, reduced in one pass instead of an ``(n, k)`` table.

        >>> dirs = np.array([[1.0, 0, 0], [0.0, 1, 0], [0.999, 0.0447, 0]])
        >>> g = DirectionGrid(dirs / np.linalg.norm(dirs, axis=1)[:, None], 0.1)
        >>> low, high, src, gap = g.summary(np.array([[1.0, 0, 0]]), np.array([4.8]),
        ...                                 np.array([5.0, 6, 4]), 3)
        >>> low.tolist(), high.tolist(), src.tolist(), gap.round(3).tolist()
        ([4.0], [5.0], [0], [0.2])
        """
        q = np.ascontiguousarray(query, dtype=np.float64).reshape(-1, 3)
        qr = np.ascontiguousarray(query_ranges, dtype=np.float64)
        rng = np.ascontiguousarray(ranges, dtype=np.float64)
        if k < 1 or rng.shape[0] != self.n or qr.shape[0] != q.shape[0]:
            raise ValueError("DirectionGrid.summary: k must be at least 1, one range each")
        out = np.empty((q.shape[0], 3))
        source = np.empty(q.shape[0], np.int64)
        _summary(
            q,
            qr,
            rng,
            self._grid,
            self.radius**2,
            self.inv,
            _VISIT,
            k,
            out,
            source,
            q.shape[0] >= PARALLEL_QUERIES,
        )
        return out[:, 0], out[:, 1], source, out[:, 2]

    def crossings(
        self,
        start: FloatArray,
        end: FloatArray,
        origin: FloatArray,
        ranges: FloatArray,
        samples: int,
        k: int,
        land: tuple[float, float, float],
    ) -> NDArray[np.bool_]:
        """Whether each segment from ``start`` to ``end`` crosses a surface seen from
        ``origin`` (returns at ``ranges`` in the grid's directions), or cannot be shown to
        pass beside it, by ``samples`` places along it and its end: as
        :func:`reflectfilter.prefilter.type_cues.crosses_seen_surface_reference` decides it,
        where the rule is described. ``land``: the landing tolerance max(a, b · range · c)."""
        s = np.ascontiguousarray(start, dtype=np.float64).reshape(-1, 3)
        e = np.ascontiguousarray(end, dtype=np.float64).reshape(-1, 3)
        rng = np.ascontiguousarray(ranges, dtype=np.float64)
        if k < 1 or samples < 1 or rng.shape[0] != self.n or e.shape != s.shape:
            raise ValueError("DirectionGrid.crossings: bad sample count, k or array shapes")
        out = np.empty(s.shape[0], np.bool_)
        fractions = np.arange(1, samples + 2) / (samples + 1)
        _crossings(
            s,
            e,
            np.ascontiguousarray(origin, dtype=np.float64),
            fractions,
            rng,
            self._grid,
            self.radius**2,
            self.inv,
            _VISIT,
            k,
            (float(land[0]), float(land[1]), float(land[2])),
            out,
            s.shape[0] * (samples + 1) >= PARALLEL_QUERIES,
        )
        return out


@nb.njit(cache=True, nogil=True, inline="always")
def _sample_depth(
    start: FloatArray,
    end: FloatArray,
    origin: FloatArray,
    i: int,
    f: float,
    ranges: FloatArray,
    grid: DirectionCells,
    r2: float,
    inv: float,
    visit: NDArray[np.int64],
    best: Best,
    gap: FloatArray,
    k: int,
    land_distance: float,
    land_spacings: float,
    step: float,
) -> tuple[float, float]:
    """The sample at ``f`` along segment ``i``: its range less the least range of the
    returns in its direction (``-inf`` where none), and its landing tolerance (rounded as
    the numpy form computes them)."""
    rx = (start[i, 0] + f * (end[i, 0] - start[i, 0])) - origin[0]
    ry = (start[i, 1] + f * (end[i, 1] - start[i, 1])) - origin[1]
    rz = (start[i, 2] + f * (end[i, 2] - start[i, 2])) - origin[2]
    rng = np.sqrt(rx * rx + ry * ry + rz * rz)
    scale = max(rng, 1e-12)
    m = _nearest(rx / scale, ry / scale, rz / scale, grid, r2, inv, visit, best, gap, k)
    first = np.inf
    for s in range(m):
        first = min(first, ranges[best[2][s]])
    return rng - first, max(land_distance, land_spacings * rng * step)


@nb.njit(cache=True, nogil=True, parallel=True)
def _crossings(
    start: FloatArray,
    end: FloatArray,
    origin: FloatArray,
    fractions: FloatArray,
    ranges: FloatArray,
    grid: DirectionCells,
    r2: float,
    inv: float,
    visit: NDArray[np.int64],
    k: int,
    land: tuple[float, float, float],
    out: NDArray[np.bool_],
    parallel: bool,
) -> None:
    """:meth:`DirectionGrid.crossings`, segment by segment from its end back to its start,
    stopping at the first crossing (they lie near the end: the surface hiding the end)."""
    n, ns = start.shape[0], fractions.shape[0]
    chunks = 64 if parallel else 1
    for c in nb.prange(chunks):
        cap = WITHIN * k
        best = (np.empty(cap, np.float64), np.empty(cap, np.int64), np.empty(cap, np.int64))
        gap = np.empty((3, 3))
        for i in range(c * n // chunks, (c + 1) * n // chunks):
            dx, dy, dz = end[i, 0] - start[i, 0], end[i, 1] - start[i, 1], end[i, 2] - start[i, 2]
            seg = np.sqrt(dx * dx + dy * dy + dz * dz) / ns
            # The states of the two samples after the current one: before the first
            # return, on it, just behind it, deep behind it.
            on1 = just1 = deep1 = False
            just2 = False
            crossing = shadow = False
            for j in range(ns - 1, -1, -1):
                depth, tol = _sample_depth(
                    start, end, origin, i, fractions[j], ranges, grid, r2, inv, visit, best,
                    gap, k, land[0], land[1], land[2],
                )  # fmt: skip
                before = np.isfinite(depth) and depth < -tol
                on = abs(depth) <= tol
                just = depth > tol and depth <= 2.0 * seg + tol
                deep = depth > 2.0 * seg + tol
                if j < ns - 1 and before and (just1 or (j < ns - 2 and on1 and just2)):
                    crossing = True
                    break
                if j < ns - 1 and before and deep1:
                    shadow = True
                just2 = just1
                on1, just1, deep1 = on, just, deep
            out[i] = crossing or not shadow
