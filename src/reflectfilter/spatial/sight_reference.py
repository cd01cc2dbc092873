"""The numpy references of :mod:`reflectfilter.spatial.sight`: the same answers by scipy's
k-d tree and numpy, for the tests and the benchmark's unoptimised path."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.nearest import nearest_within_reference

FloatArray = NDArray[np.float64]


def unit_rays_reference(
    xyz: FloatArray, origin: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """:func:`~reflectfilter.spatial.sight.unit_rays` in numpy."""
    rays = np.asarray(xyz, np.float64) - origin
    rng = np.linalg.norm(rays, axis=1)
    ok = np.isfinite(rng) & (rng > 0)
    return rays[ok] / rng[ok, None], rng[ok], np.flatnonzero(ok).astype(np.int64)


class DirectionGridReference:
    """:class:`~reflectfilter.spatial.sight.DirectionGrid` by scipy's k-d tree
    (:func:`~reflectfilter.spatial.nearest.nearest_within_reference`)."""

    def __init__(self, directions: FloatArray, radius: float) -> None:
        self.directions = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
        self.radius = float(radius)

    def look(
        self, query: FloatArray, ranges: FloatArray, k: int
    ) -> tuple[NDArray[np.int64], FloatArray]:
        _, index = nearest_within_reference(query, self.directions, self.radius, k)
        n = self.directions.shape[0]
        found = index < n
        first = np.where(found, np.asarray(ranges)[np.minimum(index, max(n - 1, 0))], np.inf)
        low: FloatArray = first.min(axis=1) if k else np.full(index.shape[0], np.inf)
        return index, low

    def summary(
        self, query: FloatArray, query_ranges: FloatArray, ranges: FloatArray, k: int
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray]:
        index, _ = self.look(query, ranges, k)
        n = self.directions.shape[0]
        found = index < n
        nbr = np.where(found, np.asarray(ranges)[np.minimum(index, max(n - 1, 0))], np.nan)
        low = np.where(found, nbr, np.inf).min(axis=1)
        high = np.where(found, nbr, -np.inf).max(axis=1)
        gap = np.abs(np.where(found, nbr, np.inf) - np.asarray(query_ranges)[:, None])
        best = np.argmin(gap, axis=1)
        rows = np.arange(index.shape[0])
        src = np.where(found.any(axis=1), index[rows, best], -1).astype(np.int64)
        return low, high, src, gap[rows, best]
