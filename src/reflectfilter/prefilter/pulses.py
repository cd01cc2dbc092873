"""Grouping the echoes of one emitted pulse.

With a beam id, the echoes of one pulse share it. Without one (dual-return sensors that
publish every return as its own point), echoes are paired by direction from the sensor:
the first return of the same ring nearest in azimuth, within half the azimuth step read off
the data; with no ring, the nearest direction within half the angular resolution.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.cells import CELL_SLACK, NEIGHBOUR_OFFSETS
from reflectfilter.spatial.nearest import nearest_within_reference


@nb.njit(cache=True, nogil=True)
def _scatter_by_ring(
    by_azimuth: NDArray[np.int64], ring: NDArray[np.int64], n_rings: int, m: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The first ``m`` of ``by_azimuth`` (the finite azimuths, sorted) by ring (0 …
    ``n_rings - 1``), in azimuth order within each: ``order[starts[r]:starts[r + 1]]``."""
    starts = np.zeros(n_rings + 1, np.int64)
    for t in range(m):
        starts[ring[by_azimuth[t]] + 1] += 1
    for r in range(n_rings):
        starts[r + 1] += starts[r]
    fill = starts[:-1].copy()
    order = np.empty(m, np.int64)
    for t in range(m):
        i = by_azimuth[t]
        order[fill[ring[i]]] = i
        fill[ring[i]] += 1
    return order, starts


def _by_ring(
    azimuth: NDArray[np.float64], ring: NDArray[np.int64], n_rings: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The points of finite azimuth by ring (0 … ``n_rings - 1``), each ring's sorted by
    azimuth: ``order[starts[r]:starts[r + 1]]`` is ring r. One sort of all the azimuths,
    then a counting sort by ring that keeps their order."""
    finite = np.flatnonzero(np.isfinite(azimuth))
    by_azimuth = finite[np.argsort(azimuth[finite])].astype(np.int64)
    return _scatter_by_ring(by_azimuth, ring, n_rings, by_azimuth.shape[0])


@nb.njit(cache=True, nogil=True)
def _ring_gaps(
    azimuth: NDArray[np.float64], order: NDArray[np.int64], starts: NDArray[np.int64]
) -> NDArray[np.float64]:
    """The gaps above 1e-6 between neighbouring azimuths of each ring."""
    gaps = np.empty(max(order.shape[0] - 1, 0))
    m = 0
    for r in range(starts.shape[0] - 1):
        for s in range(starts[r] + 1, starts[r + 1]):
            g = azimuth[order[s]] - azimuth[order[s - 1]]
            if g > 1e-6:
                gaps[m] = g
                m += 1
    return gaps[:m]


def _ring_numbers(ring: NDArray[np.int64]) -> tuple[NDArray[np.int64], int]:
    """Rings numbered 0 … n - 1 in their order (of their values where these are sparse)."""
    if ring.size == 0:
        return ring, 0
    lo, hi = int(ring.min()), int(ring.max())
    if hi - lo <= 4 * ring.size:
        return ring - lo, hi - lo + 1
    values, number = np.unique(ring, return_inverse=True)
    return number.astype(np.int64).reshape(-1), int(values.size)


def azimuth_step(azimuth: NDArray[np.float64], ring: NDArray[np.int64]) -> float:
    """The sensor's azimuth resolution (radians), read off the data.

    The typical gap between neighbouring azimuths of one ring: the median of the positive
    gaps, taken on first returns so that second returns of the same pulse do not halve it.

    >>> az = np.deg2rad(np.arange(0, 360, 0.6))
    >>> round(float(np.rad2deg(azimuth_step(az, np.zeros(az.size, np.int64)))), 6)
    0.6
    """
    number, n_rings = _ring_numbers(np.asarray(ring, np.int64))
    az = np.ascontiguousarray(azimuth, np.float64)
    return _median_gap(az, *_by_ring(az, number, n_rings))


def _median_gap(
    azimuth: NDArray[np.float64], order: NDArray[np.int64], starts: NDArray[np.int64]
) -> float:
    gaps = _ring_gaps(azimuth, order, starts)
    return float(2 * np.pi) if gaps.size == 0 else float(np.median(gaps))


def azimuth_step_reference(azimuth: NDArray[np.float64], ring: NDArray[np.int64]) -> float:
    """:func:`azimuth_step` by numpy's lexsort."""
    order = np.lexsort((azimuth, ring))
    a, r = azimuth[order], ring[order]
    gaps = np.diff(a)
    gaps = gaps[(np.diff(r) == 0) & (gaps > 1e-6)]
    if gaps.size == 0:
        return float(2 * np.pi)
    return float(np.median(gaps))


def pulse_ids(scan: ScanTuple) -> NDArray[np.int64]:
    """An id per point, equal for the echoes of one pulse."""
    if scan.beam is not None:
        return scan.beam
    n = len(scan)
    if n == 0:
        return np.zeros(0, np.int64)
    local = scan.local_xyz()
    azimuth = np.arctan2(local[:, 1], local[:, 0])
    if "ring" in scan.fields:
        ring = np.asarray(scan.fields["ring"]).astype(np.int64).reshape(-1)
        first = scan.echo == scan.echo.min()
        return _pair_in_rings(azimuth, ring, first)
    return _pair_by_direction(scan)


#: The rank of each cell offset (dx, dy, dz) + 1, as 9 (dx + 1) + 3 (dy + 1) + dz + 1, in
#: the order of the cell search of :func:`reflectfilter.spatial.nearest.nearest_within`.
_RANK = np.zeros(27, np.int64)
_RANK[(NEIGHBOUR_OFFSETS + 1) @ np.array([9, 3, 1])] = np.arange(27)


@nb.njit(cache=True, nogil=True)
def _candidate(
    coords: NDArray[np.float64], q: int, h: int, j: int, inv: float, best: NDArray[np.float64]
) -> None:
    """Head ``h`` (number ``j`` among the heads) as the nearest to return ``q`` so far, if it
    is, in ``best`` = (squared distance, cell rank, number): the distance and the order of
    equally near ones as the cell search measures them (reference less query)."""
    ex = coords[h, 0] - coords[q, 0]
    ey = coords[h, 1] - coords[q, 1]
    ez = coords[h, 2] - coords[q, 2]
    d2 = ex * ex + ey * ey + ez * ez
    if not d2 < 0.25:
        return
    t = np.int64(0)
    for a in range(3):
        t = 3 * t + np.int64(np.floor(coords[h, a] * inv)) - np.int64(np.floor(coords[q, a] * inv))
    rank = _RANK[t + 13]
    if d2 < best[0] or (d2 == best[0] and (rank < best[1] or (rank == best[1] and j < best[2]))):
        best[0], best[1], best[2] = d2, rank, j


@nb.njit(cache=True, nogil=True)
def _nearest_heads(
    coords: NDArray[np.float64],
    heads: NDArray[np.int64],
    later: NDArray[np.int64],
    ring: NDArray[np.int64],
    order: NDArray[np.int64],
    starts: NDArray[np.int64],
    azimuth: NDArray[np.float64],
    window: float,
    ids: NDArray[np.int64],
) -> None:
    """Each later return joins the first return of its ring nearest to it on the rings'
    circles (``coords``), closer than 0.5: as ``nearest_within(coords[later],
    coords[heads], 0.5, 1)`` finds it (distances, ties by the cell search's order), the
    candidates read off the ring's heads sorted by azimuth (``order``, ``starts``): those
    within ``window`` of the later return's azimuth either way round the circle."""
    inv = 1.0 / (0.5 * CELL_SLACK)
    sorted_az = azimuth[heads[order]]
    best = np.empty(3)
    for t in range(later.shape[0]):
        q = later[t]
        if not (np.isfinite(coords[q, 0]) and np.isfinite(coords[q, 1])):
            continue
        lo, size = starts[ring[q]], starts[ring[q] + 1] - starts[ring[q]]
        at = np.searchsorted(sorted_az[lo : lo + size], azimuth[q])
        best[0], best[1], best[2] = np.inf, 0.0, -1.0
        seen = 0
        for side in (1, -1):  # up from the azimuth, then down, round the circle
            u = at if side == 1 else at - 1
            while seen < size:
                s = lo + u % size
                diff = abs(sorted_az[s] - azimuth[q])
                if min(diff, 2 * np.pi - diff) > window:
                    break
                _candidate(coords, q, heads[order[s]], order[s], inv, best)
                seen += 1
                u += side
        if best[2] >= 0:
            ids[q] = heads[np.int64(best[2])]


def _ring_circles(
    azimuth: NDArray[np.float64], ring: NDArray[np.int64], step: float
) -> NDArray[np.float64]:
    # Each ring on its own circle of one unit per azimuth step (so the seam at ±180° is no
    # edge), the circles far enough apart that no search crosses between rings.
    radius = 1.0 / step
    coords: NDArray[np.float64] = np.c_[
        (ring - ring.min()) * 4.0 * radius, radius * np.cos(azimuth), radius * np.sin(azimuth)
    ]
    return coords


def _pair_in_rings(
    azimuth: NDArray[np.float64], ring: NDArray[np.int64], first: NDArray[np.bool_]
) -> NDArray[np.int64]:
    """Each first return is a pulse; a later return joins the first return of its ring
    nearest in azimuth, within half the azimuth step (read off the first returns).

    Nearest rather than a fixed grid of bins: a lidar's channels fire at azimuth offsets of
    their own that drift along a turn (3DRef QT64: the fractional part of azimuth / step
    wanders over 0.6 of a step within one ring while consecutive firings stay 0.98–1.01
    steps apart), so any fixed bin edge falls among some ring's azimuths. A grid of bins
    put two first returns into one pulse 13–70 times per frame; the nearest never does.
    The heads sorted by ring and azimuth give both the step and each return's candidates.
    """
    ids = np.arange(azimuth.shape[0], dtype=np.int64)
    heads, later = np.flatnonzero(first), np.flatnonzero(~first)
    number, n_rings = _ring_numbers(ring)
    az = np.ascontiguousarray(azimuth, np.float64)
    order, starts = _by_ring(az[heads], number[heads], n_rings)
    step = _median_gap(az[heads], order, starts)
    if heads.size == 0 or later.size == 0:
        return ids
    coords = _ring_circles(az, ring, step)
    # A chord of 0.5 on a circle of radius 1 / step spans an angle of 2 asin(step / 4) <
    # 0.53 step: a window of one step holds every candidate.
    _nearest_heads(coords, heads, later, number, order, starts, az, step, ids)
    return ids


def pair_in_rings_reference(
    azimuth: NDArray[np.float64], ring: NDArray[np.int64], first: NDArray[np.bool_]
) -> NDArray[np.int64]:
    """:func:`_pair_in_rings` by a k-d tree over the rings' circles."""
    ids = np.arange(azimuth.shape[0], dtype=np.int64)
    step = azimuth_step_reference(azimuth[first], ring[first])
    heads, later = np.flatnonzero(first), np.flatnonzero(~first)
    if heads.size == 0 or later.size == 0:
        return ids
    coords = _ring_circles(azimuth, ring, step)
    dist, nearest = nearest_within_reference(coords[later], coords[heads], 0.5, 1)
    ok = np.isfinite(dist[:, 0])
    ids[later[ok]] = heads[nearest[ok, 0]]
    return ids


def _pair_by_direction(scan: ScanTuple) -> NDArray[np.int64]:
    """Later echoes join the nearest first echo within half the angular resolution."""
    from scipy.spatial import cKDTree

    dirs = scan.directions()
    ids = np.arange(len(scan), dtype=np.int64)
    first = np.flatnonzero(scan.echo == 1)
    later = np.flatnonzero(scan.echo > 1)
    if first.size == 0 or later.size == 0:
        return ids
    tree = cKDTree(dirs[first])
    # Half the typical spacing between first-echo directions (chord ≈ angle for small angles).
    spacing, _ = tree.query(dirs[first], k=2)
    half = 0.5 * float(np.median(spacing[:, 1]))
    dist, nearest = tree.query(dirs[later], k=1, distance_upper_bound=half)
    ok = np.isfinite(dist)
    ids[later[ok]] = first[nearest[ok]]
    return ids
