"""distanceThresFilter and boxFilter (Algorithm 1, lines 3–4).

Each is one pass over the points (numba): the range of a point and its test, and the
point in the sensor frame and its test, without temporary arrays. NaN and inf ranges fail
the distance threshold; a non-finite point is never inside the box.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import BoxFilterConfig, RangeFilterConfig
from reflectfilter.scan import Pose, ScanTuple


@nb.njit(cache=True, nogil=True)
def _threshold_finite(
    xyz: NDArray[np.float64], origin: NDArray[np.float64], d_min: float, d_max: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    n = xyz.shape[0]
    ranges = np.empty(n)
    keep = np.empty(n, np.bool_)
    for i in range(n):
        if not (np.isfinite(xyz[i, 0]) and np.isfinite(xyz[i, 1]) and np.isfinite(xyz[i, 2])):
            ranges[i] = np.inf
        else:  # as ScanTuple.ranges
            x, y, z = xyz[i, 0] - origin[0], xyz[i, 1] - origin[1], xyz[i, 2] - origin[2]
            ranges[i] = np.sqrt((x * x + y * y) + z * z)
        keep[i] = d_min <= ranges[i] <= d_max
    return ranges, keep


def scan_ranges(
    scan: ScanTuple, cfg: RangeFilterConfig
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Range of each point (inf where a coordinate is not finite) and
    whether it lies in [d_min, d_max].

    The ranges are :meth:`ScanTuple.ranges` to the last bit; ranges, finiteness test and
    threshold are one pass over the points instead of four temporary arrays.

    >>> scan = ScanTuple.from_arrays(np.array([[3.0, 4, 0], [0.1, 0, 0], [np.nan, 0, 0]]))
    >>> r, keep = scan_ranges(scan, RangeFilterConfig())
    >>> r.tolist(), keep.tolist()
    ([5.0, 0.1, inf], [True, False, False])
    """
    xyz = np.ascontiguousarray(scan.xyz, dtype=np.float64)
    ranges, keep = _threshold_finite(xyz, scan.origin, cfg.d_min, cfg.d_max)
    return ranges, keep


@nb.njit(cache=True, nogil=True)
def _outside(
    xyz: NDArray[np.float64],
    origin: NDArray[np.float64],
    rotation: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    identity: bool,
) -> NDArray[np.bool_]:
    n = xyz.shape[0]
    keep = np.ones(n, np.bool_)
    for i in range(n):
        d0, d1, d2 = xyz[i, 0] - origin[0], xyz[i, 1] - origin[1], xyz[i, 2] - origin[2]
        if identity:
            u, v, w = d0, d1, d2
        else:  # the sensor frame: (p - origin) @ R, as ScanTuple.local_xyz
            u = d0 * rotation[0, 0] + d1 * rotation[1, 0] + d2 * rotation[2, 0]
            v = d0 * rotation[0, 1] + d1 * rotation[1, 1] + d2 * rotation[2, 1]
            w = d0 * rotation[0, 2] + d1 * rotation[1, 2] + d2 * rotation[2, 2]
        # NaN compares false: a non-finite point is never inside.
        if lo[0] <= u <= hi[0] and lo[1] <= v <= hi[1] and lo[2] <= w <= hi[2]:
            keep[i] = False
    return keep


def outside_box(
    xyz: NDArray[np.float64], viewpoint: Pose, cfg: BoxFilterConfig
) -> NDArray[np.bool_]:
    """:func:`box` of the points in the sensor frame of ``viewpoint``, in one pass.

    Non-finite points are outside the box (the distance threshold drops them).

    >>> outside_box(np.array([[0.05, 0, 0], [1.0, 0, 0]]), Pose(), BoxFilterConfig()).tolist()
    [False, True]
    """
    if not cfg.enabled:
        return np.ones(xyz.shape[0], dtype=np.bool_)
    keep: NDArray[np.bool_] = _outside(
        np.ascontiguousarray(xyz, dtype=np.float64),
        viewpoint.translation,
        np.ascontiguousarray(viewpoint.rotation_matrix()),
        np.asarray(cfg.min_xyz, dtype=np.float64),
        np.asarray(cfg.max_xyz, dtype=np.float64),
        not viewpoint.rotates(),
    )
    return keep
