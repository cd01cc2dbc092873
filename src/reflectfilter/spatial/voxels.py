"""Voxel-grid downsampling (numba): one centroid per occupied voxel, in one pass.

The ICP target is the scan's valid points thinned to one point per voxel. A hash of the
voxel keys replaces the sort a voxel grid is usually built with (small_gicp,
Open3D): one pass over the points, O(n), no ``argsort``. Voxels are ``floor(x / size)`` and
keys hold 21 bits per axis as small_gicp's do, so the same points fall into the same voxels;
points beyond ±2^20 voxels of the origin are left out, as there.

>>> pts = np.array([[0.01, 0, 0], [0.03, 0, 0], [0.2, 0, 0], [np.nan, 0, 0]])
>>> voxel_centroids(pts, 0.05).tolist()
[[0.02, 0.0, 0.0], [0.2, 0.0, 0.0]]
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.cells import slot

_BITS = 21
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1


@nb.njit(cache=True, nogil=True)
def _centroids(
    points: NDArray[np.float64], inv: float, select: NDArray[np.bool_]
) -> NDArray[np.float64]:
    n = points.shape[0]
    size = 16
    while size < 2 * n:
        size *= 2
    table = np.full(size, -1, np.int64)
    ids = np.empty(size, np.int32)
    voxel = np.full(n, -1, np.int32)  # the voxel of each point; sums come in a second pass
    n_voxels = 0
    last_key, last_id = np.int64(-1), np.int32(-1)
    for i in range(n):
        if not select[i]:
            continue
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            continue
        cx = np.int64(np.floor(x * inv)) + _OFFSET
        cy = np.int64(np.floor(y * inv)) + _OFFSET
        cz = np.int64(np.floor(z * inv)) + _OFFSET
        if not (0 <= cx <= _MASK and 0 <= cy <= _MASK and 0 <= cz <= _MASK):
            continue
        key = cx | (cy << 21) | (cz << 42)
        if key != last_key:  # scan order is coherent: runs of points share a voxel
            s = slot(table, key)
            if table[s] == -1:
                table[s] = key
                ids[s] = n_voxels
                n_voxels += 1
            last_key, last_id = key, ids[s]
        voxel[i] = last_id
    # Sums over the voxels only (not one slot per point): they stay in cache.
    sums = np.zeros((n_voxels, 4))
    for i in range(n):
        v = voxel[i]
        if v >= 0:
            sums[v, 0] += points[i, 0]
            sums[v, 1] += points[i, 1]
            sums[v, 2] += points[i, 2]
            sums[v, 3] += 1.0
    out = np.empty((n_voxels, 3))
    for v in range(n_voxels):
        out[v, 0] = sums[v, 0] / sums[v, 3]
        out[v, 1] = sums[v, 1] / sums[v, 3]
        out[v, 2] = sums[v, 2] / sums[v, 3]
    return out


def voxel_centroids(
    points: NDArray[np.float64], size: float, select: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """The centroid of the points in each occupied voxel of edge ``size``, shape ``(m, 3)``.

    Voxels come in the order their first point comes; non-finite points are left out, and
    so are those not in the mask ``select`` if one is given (the same as passing
    ``points[select]``, without the copy).
    """
    if not size > 0:
        raise ValueError("voxel_centroids: the voxel size must be positive")
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    mask = np.ones(p.shape[0], np.bool_) if select is None else np.asarray(select, np.bool_)
    out: NDArray[np.float64] = _centroids(p, 1.0 / size, mask)
    return out
