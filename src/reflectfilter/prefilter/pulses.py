"""Grouping the echoes of one emitted pulse.

With a beam id, the echoes of one pulse share it. Without one (dual-return sensors that
publish every return as its own point), echoes are paired by direction from the sensor:
the first return of the same ring nearest in azimuth, within half the azimuth step read off
the data; with no ring, the nearest direction within half the angular resolution.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.nearest import nearest_within


def azimuth_step(azimuth: NDArray[np.float64], ring: NDArray[np.int64]) -> float:
    """The sensor's azimuth resolution (radians), read off the data.

    The typical gap between neighbouring azimuths of one ring: the median of the positive
    gaps, taken on first returns so that second returns of the same pulse do not halve it.

    >>> az = np.deg2rad(np.arange(0, 360, 0.6))
    >>> round(float(np.rad2deg(azimuth_step(az, np.zeros(az.size, np.int64)))), 6)
    0.6
    """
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
        step = azimuth_step(azimuth[first], ring[first])
        return _pair_in_rings(azimuth, ring, first, step)
    return _pair_by_direction(scan)


def _pair_in_rings(
    azimuth: NDArray[np.float64], ring: NDArray[np.int64], first: NDArray[np.bool_], step: float
) -> NDArray[np.int64]:
    """Each first return is a pulse; a later return joins the first return of its ring
    nearest in azimuth, within half the azimuth step.

    Nearest rather than a fixed grid of bins: a lidar's channels fire at azimuth offsets of
    their own that drift along a turn (3DRef QT64: the fractional part of azimuth / step
    wanders over 0.6 of a step within one ring while consecutive firings stay 0.98–1.01
    steps apart), so any fixed bin edge falls among some ring's azimuths. A grid of bins
    put two first returns into one pulse 13–70 times per frame; the nearest never does.
    """
    ids = np.arange(azimuth.shape[0], dtype=np.int64)
    heads, later = np.flatnonzero(first), np.flatnonzero(~first)
    if heads.size == 0 or later.size == 0:
        return ids
    # Each ring on its own circle of one unit per azimuth step (so the seam at ±180° is no
    # edge), the circles far enough apart that no search crosses between rings.
    radius = 1.0 / step
    coords = np.c_[
        (ring - ring.min()) * 4.0 * radius, radius * np.cos(azimuth), radius * np.sin(azimuth)
    ]
    dist, nearest = nearest_within(coords[later], coords[heads], 0.5, 1)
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
