"""Local planes fitted to neighbourhoods of points: their normals and spreads (numba).

Each neighbourhood is given as the indices of its points (a k-nearest search's rows, with a
mask of those within the radius). The fit is least squares: the centroid, the scatter
matrix about it, and its eigen-decomposition. A 3 × 3 symmetric matrix is decomposed in
closed form (the trigonometric solution of its characteristic cubic) rather than by LAPACK
per point: tens of thousands of neighbourhoods a scan, and a call per matrix costs far more
than the few dozen flops of the closed form.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@nb.njit(cache=True, nogil=True)
def _sym3_eigenvalues(a: FloatArray) -> tuple[float, float, float]:
    """The eigenvalues of the symmetric 3 × 3 ``a``, ascending (Smith 1961)."""
    p1 = a[0, 1] ** 2 + a[0, 2] ** 2 + a[1, 2] ** 2
    q = (a[0, 0] + a[1, 1] + a[2, 2]) / 3.0
    if p1 == 0.0:  # diagonal
        e = np.sort(np.array([a[0, 0], a[1, 1], a[2, 2]]))
        return e[0], e[1], e[2]
    p2 = (a[0, 0] - q) ** 2 + (a[1, 1] - q) ** 2 + (a[2, 2] - q) ** 2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    b00, b11, b22 = (a[0, 0] - q) / p, (a[1, 1] - q) / p, (a[2, 2] - q) / p
    b01, b02, b12 = a[0, 1] / p, a[0, 2] / p, a[1, 2] / p
    det = (
        b00 * (b11 * b22 - b12 * b12)
        - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02)
    )
    r = min(max(det / 2.0, -1.0), 1.0)
    phi = np.arccos(r) / 3.0
    hi = q + 2.0 * p * np.cos(phi)
    lo = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    return lo, 3.0 * q - hi - lo, hi


@nb.njit(cache=True, nogil=True)
def _cross_into(
    u0: float, u1: float, u2: float, v0: float, v1: float, v2: float, out: FloatArray, best: float
) -> float:
    """``out`` = u × v if it is longer than ``best`` (a squared norm); the longer one's."""
    x, y, z = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
    n2 = x * x + y * y + z * z
    if n2 > best:
        out[0], out[1], out[2] = x, y, z
        return float(n2)
    return best


@nb.njit(cache=True, nogil=True)
def _null_vector(a: FloatArray, lam: float, out: FloatArray) -> None:
    """A unit vector ``out`` with (a − λ I) out ≈ 0: the longest cross product of two rows
    of a − λ I (they span the plane orthogonal to it when λ is a simple eigenvalue)."""
    a00, a11, a22 = a[0, 0] - lam, a[1, 1] - lam, a[2, 2] - lam
    a01, a02, a12 = a[0, 1], a[0, 2], a[1, 2]
    best = _cross_into(a00, a01, a02, a01, a11, a12, out, 0.0)
    best = _cross_into(a00, a01, a02, a02, a12, a22, out, best)
    best = _cross_into(a01, a11, a12, a02, a12, a22, out, best)
    if best > 0.0:
        out /= np.sqrt(best)
    else:  # λ of multiplicity 3 (all directions alike): any unit vector
        out[0], out[1], out[2] = 0.0, 0.0, 1.0


@nb.njit(cache=True, nogil=True)
def local_planes(
    points: FloatArray, idx: NDArray[np.int64], near: NDArray[np.bool_]
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Per row of ``idx`` (the points of a neighbourhood, those with ``near`` counting): the
    unit normal of the least-squares plane, the scatter's eigenvalues ascending, and the
    number of points. Fewer than 3 points give a zero normal and zero spreads."""
    n, k = idx.shape
    normal = np.zeros((n, 3))
    spread = np.zeros((n, 3))
    count = np.zeros(n, np.int64)
    a = np.empty((3, 3))
    v = np.empty(3)
    for i in range(n):
        m = 0
        cx = cy = cz = 0.0
        for j in range(k):
            if near[i, j]:
                p = idx[i, j]
                cx += points[p, 0]
                cy += points[p, 1]
                cz += points[p, 2]
                m += 1
        count[i] = m
        if m < 3:
            continue
        cx, cy, cz = cx / m, cy / m, cz / m
        a[:] = 0.0
        for j in range(k):
            if near[i, j]:
                p = idx[i, j]
                dx, dy, dz = points[p, 0] - cx, points[p, 1] - cy, points[p, 2] - cz
                a[0, 0] += dx * dx
                a[0, 1] += dx * dy
                a[0, 2] += dx * dz
                a[1, 1] += dy * dy
                a[1, 2] += dy * dz
                a[2, 2] += dz * dz
        a[1, 0], a[2, 0], a[2, 1] = a[0, 1], a[0, 2], a[1, 2]
        e0, e1, e2 = _sym3_eigenvalues(a)
        spread[i, 0], spread[i, 1], spread[i, 2] = max(e0, 0.0), max(e1, 0.0), e2
        _null_vector(a, e0, v)
        normal[i, 0], normal[i, 1], normal[i, 2] = v[0], v[1], v[2]
    return normal, spread, count
