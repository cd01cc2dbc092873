"""Grouping the echoes of one emitted pulse (SPEC §1).

With a beam id, the echoes of one pulse share it. Without one (dual-return sensors that
publish every return as its own point), echoes are paired by direction from the sensor:
same ring and azimuth bin, where the bin width is read off the data; with no ring, the
nearest direction within half the angular resolution.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from reflectfilter.scan import ScanTuple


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
        nbins = int(np.ceil(2 * np.pi / step)) + 1
        bins = np.floor((azimuth + np.pi) / step + 0.5).astype(np.int64) % nbins
        ids: NDArray[np.int64] = (ring - ring.min()) * nbins + bins
        return ids
    return _pair_by_direction(scan)


def _pair_by_direction(scan: ScanTuple) -> NDArray[np.int64]:
    """Later echoes join the nearest first echo within half the angular resolution."""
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
