"""Planes, rectangles and the reflection across a plane."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.nearest import keep_nearest

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Plane:
    """The plane n·x + d = 0 with unit normal n."""

    normal: FloatArray
    d: float

    @classmethod
    def fit(cls, points: FloatArray) -> Plane:
        """Least-squares plane through points (smallest principal axis)."""
        centre = points.mean(axis=0)
        _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
        n = vt[-1]
        return cls(n, float(-n @ centre))

    def facing(self, origin: FloatArray) -> Plane:
        """The same plane with its normal towards ``origin`` (the sensor side is positive)."""
        return (
            self if self.signed_distance(origin[None, :])[0] >= 0 else Plane(-self.normal, -self.d)
        )

    def signed_distance(self, points: FloatArray) -> FloatArray:
        return points @ self.normal + self.d

    def behind(self, xyz: FloatArray, idx: NDArray[np.intp], depth: float) -> NDArray[np.intp]:
        """The indices among ``idx`` of the points ``xyz`` more than ``depth`` behind the plane.

        One pass over the indices, without gathering their coordinates first.

        >>> Plane(np.array([1.0, 0, 0]), 0.0).behind(np.array([[-1.0, 0, 0], [1, 0, 0]]),
        ...                                          np.arange(2), 0.5).tolist()
        [0]
        """
        out: NDArray[np.intp] = _behind(
            xyz, np.ascontiguousarray(idx, dtype=np.intp), self.normal, float(self.d), depth
        )
        return out

    def reflect(self, points: FloatArray) -> FloatArray:
        """Mirror points across the plane: p' = p − 2 (n·p + d) n.

        >>> Plane(np.array([1.0, 0, 0]), -1.0).reflect(np.array([[3.0, 2, 1]])).tolist()
        [[-1.0, 2.0, 1.0]]
        """
        return points - 2.0 * self.signed_distance(points)[:, None] * self.normal

    def reflection_matrix(self) -> FloatArray:
        """The 4×4 homogeneous reflection across the plane."""
        m = np.eye(4)
        m[:3, :3] -= 2.0 * np.outer(self.normal, self.normal)
        m[:3, 3] = -2.0 * self.d * self.normal
        return m

    @classmethod
    def from_reflection(cls, matrix: FloatArray) -> Plane:
        """The plane of the reflection nearest to a 4×4 transform (e.g. ICP ∘ reflection).

        The normal is the eigenvector of the symmetric part of the rotation block with the
        smallest eigenvalue (−1 for an exact reflection); the offset follows from the
        translation t = −2 d n.
        """
        r = matrix[:3, :3]
        w, v = np.linalg.eigh((r + r.T) / 2)
        n = v[:, int(np.argmin(w))]
        return cls(n, float(-(matrix[:3, 3] @ n) / 2))

    def angle_to(self, other: Plane) -> float:
        """Angle between the two planes' normals, degrees (orientation ignored)."""
        c = abs(float(self.normal @ other.normal))
        return float(np.degrees(np.arccos(min(1.0, c))))

    def transformed(self, rotation: FloatArray, translation: FloatArray) -> Plane:
        """The plane moved by the rigid motion x ↦ R x + t."""
        n = rotation @ self.normal
        return Plane(n, float(self.d - n @ translation))

    def project(self, points: FloatArray) -> FloatArray:
        """The feet of the perpendiculars from the points onto the plane."""
        foot: FloatArray = points - self.signed_distance(points)[:, None] * self.normal
        return foot

    def as_tuple(self) -> tuple[float, float, float, float]:
        a, b, c = (float(v) for v in self.normal)
        return (a, b, c, float(self.d))


@nb.njit(cache=True)
def _behind(
    xyz: FloatArray, idx: NDArray[np.intp], normal: FloatArray, d: float, depth: float
) -> NDArray[np.intp]:
    out = np.empty(idx.shape[0], np.intp)
    m = 0
    for t in range(idx.shape[0]):
        i = idx[t]
        if xyz[i, 0] * normal[0] + xyz[i, 1] * normal[1] + xyz[i, 2] * normal[2] + d < -depth:
            out[m] = i
            m += 1
    return out[:m]


@dataclass(frozen=True, slots=True)
class Rectangle:
    """A rectangle in a plane: centre, two in-plane unit axes and half extents."""

    plane: Plane
    centre: FloatArray
    axes: FloatArray  #: (2, 3): major then minor in-plane axis
    half: FloatArray  #: (2,): half width along axes[0], half height along axes[1]

    @classmethod
    def from_points(cls, plane: Plane, points: FloatArray, sampled: bool = False) -> Rectangle:
        """Oriented bounding rectangle of the points in the plane.

        The paper takes the principal axes (PCA); PCA tilts when the points cover the
        rectangle unevenly (a mirror's phantoms are dense where it reflects walls and sparse
        where it reflects the floor), so the axes here are those of the minimum-area
        rectangle around the points, which a rectangular object's hits fit exactly.

        With ``sampled``, the points are beam hits on a surface that goes on past them: the
        extent is widened by half the typical sample spacing along each axis at each side,
        the expected distance from the outermost hit to the true edge.
        """
        on = plane.project(points)
        mean = on.mean(axis=0)
        cov = np.cov((on - mean).T) if on.shape[0] > 1 else np.eye(3)
        w, v = np.linalg.eigh(cov)
        major = v[:, int(np.argmax(w))]
        major = major - (major @ plane.normal) * plane.normal
        major /= np.linalg.norm(major)
        minor = np.cross(plane.normal, major)
        axes = _min_area_axes(np.stack([major, minor]), (on - mean) @ np.stack([major, minor]).T)
        uv = (on - mean) @ axes.T
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        if sampled:
            pad = 0.5 * sample_spacing(uv)
            lo, hi = lo - pad, hi + pad
        centre = mean + ((lo + hi) / 2) @ axes
        return cls(plane, centre, axes, (hi - lo) / 2)

    def transformed(self, rotation: FloatArray, translation: FloatArray) -> Rectangle:
        """The rectangle moved by the rigid motion x ↦ R x + t."""
        return Rectangle(
            self.plane.transformed(rotation, translation),
            rotation @ self.centre + translation,
            self.axes @ rotation.T,
            self.half,
        )

    @property
    def width(self) -> float:
        return float(2 * self.half[0])

    @property
    def height(self) -> float:
        return float(2 * self.half[1])

    def corners(self) -> FloatArray:
        """The four corners, in order around the rectangle."""
        signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
        return self.centre + (signs * self.half) @ self.axes

    def contains(self, points_in_plane: FloatArray, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether points (lying in the plane) fall inside the rectangle widened by ``margin``."""
        uv = (points_in_plane - self.centre) @ self.axes.T
        inside: NDArray[np.bool_] = np.all(np.abs(uv) <= self.half + margin, axis=1)
        return inside


def sample_spacing(uv: FloatArray, k: int = 8) -> FloatArray:
    """Typical spacing of 2D samples along each axis.

    For each point, the nearest of its ``k`` neighbours whose offset lies within 45° of the
    axis; the median over the points. A scanner samples unevenly (fine along a scan line,
    coarse between lines), so each axis gets its own spacing.

    >>> g = np.stack(np.meshgrid(np.arange(10) * 0.05, np.arange(20) * 0.01), -1).reshape(-1, 2)
    >>> sample_spacing(g).round(3).tolist()
    [0.05, 0.01]
    """
    n = uv.shape[0]
    if n < 2:
        return np.zeros(2)
    p = np.ascontiguousarray(uv, dtype=np.float64)
    if not np.isfinite(p).all():
        nearest = nearest_along_reference(p, min(k, n - 1))
    else:
        nearest = _nearest_along(p, min(k, n - 1))
    out = np.zeros(2)
    for axis in range(2):
        d = nearest[:, axis]
        d = d[np.isfinite(d)]
        out[axis] = float(np.median(d)) if d.size else 0.0
    return out


def nearest_along_reference(uv: FloatArray, k: int) -> FloatArray:
    """Per point and axis, the distance to the nearest of its ``k`` nearest neighbours whose
    offset lies within 45° of the axis (inf if none), from scipy's k-d tree."""
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(uv).query(uv, k=k + 1)
    offset = np.abs(uv[idx[:, 1:]] - uv[:, None, :])  # (n, k, 2)
    out = np.empty((uv.shape[0], 2))
    for axis in range(2):
        along = offset[..., axis] >= offset[..., 1 - axis]
        out[:, axis] = np.where(along, dist[:, 1:], np.inf).min(axis=1)
    return out


@nb.njit(cache=True)
def _nearest_along(uv: FloatArray, k: int) -> FloatArray:
    """:func:`nearest_along_reference` on a grid of about two points a cell: the rings of
    cells around a point are searched until no nearer neighbour can lie further out."""
    n = uv.shape[0]
    lx, ly, hx, hy = uv[0, 0], uv[0, 1], uv[0, 0], uv[0, 1]
    for i in range(n):
        lx, hx = min(lx, uv[i, 0]), max(hx, uv[i, 0])
        ly, hy = min(ly, uv[i, 1]), max(hy, uv[i, 1])
    extent = max(hx - lx, hy - ly, 1e-12)
    cell = max(np.sqrt(max((hx - lx) * (hy - ly), extent * extent / n) * 2.0 / n), 1e-12)
    nx = min(int((hx - lx) / cell) + 1, 4 * n)
    ny = min(int((hy - ly) / cell) + 1, 4 * n)
    cell = max((hx - lx) / nx, (hy - ly) / ny, 1e-12) * (1.0 + 1e-9)
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    start = np.zeros(nx * ny + 1, np.int64)
    for i in range(n):
        cx[i] = min(int((uv[i, 0] - lx) / cell), nx - 1)
        cy[i] = min(int((uv[i, 1] - ly) / cell), ny - 1)
        start[cy[i] * nx + cx[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        c = cy[i] * nx + cx[i]
        order[fill[c]] = i
        fill[c] += 1
    out = np.full((n, 2), np.inf)
    best_d = np.empty(k)
    best_j = np.empty(k, np.int64)
    for i in range(n):
        m = 0
        x, y = uv[i, 0], uv[i, 1]
        ring = 0
        while True:
            for gy in range(cy[i] - ring, cy[i] + ring + 1):
                if gy < 0 or gy >= ny:
                    continue
                edge = gy == cy[i] - ring or gy == cy[i] + ring
                step = 1 if edge else 2 * ring
                gx = cx[i] - ring
                while gx <= cx[i] + ring:
                    if 0 <= gx < nx:
                        c = gy * nx + gx
                        for t in range(start[c], start[c + 1]):
                            j = order[t]
                            if j == i:
                                continue
                            ex = uv[j, 0] - x
                            ey = uv[j, 1] - y
                            m = keep_nearest(best_d, best_j, m, ex * ex + ey * ey, j)
                    gx += step
            # Every point not yet seen lies at least ``ring`` cells away.
            reach = ring * cell
            if m == k and best_d[k - 1] <= reach * reach:
                break
            if ring > nx and ring > ny:
                break
            ring += 1
        for s in range(m):
            j = best_j[s]
            ax = abs(uv[j, 0] - x)
            ay = abs(uv[j, 1] - y)
            d = np.sqrt(best_d[s])
            if ax >= ay and d < out[i, 0]:
                out[i, 0] = d
            if ay >= ax and d < out[i, 1]:
                out[i, 1] = d
    return out


def convex_hull_2d(uv: FloatArray) -> FloatArray:
    """The corners of the convex hull of 2D points, counter-clockwise, without the points
    along its edges (Andrew's monotone chain).

    >>> convex_hull_2d(np.array([[0.0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.5, 0]])).tolist()
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    """
    p = np.ascontiguousarray(uv, dtype=np.float64)
    order = np.lexsort((p[:, 1], p[:, 0]))
    out: FloatArray = p[_monotone_chain(p, order)]
    return out


@nb.njit(cache=True)
def _monotone_chain(p: FloatArray, order: NDArray[np.intp]) -> NDArray[np.intp]:
    n = order.shape[0]
    hull = np.empty(2 * n, np.intp)
    k = 0
    for half in range(2):  # the lower chain left to right, then the upper one back
        start = k
        for t in range(n):
            i = order[t] if half == 0 else order[n - 1 - t]
            while k >= start + 2:
                a, b = hull[k - 2], hull[k - 1]
                cross = (p[b, 0] - p[a, 0]) * (p[i, 1] - p[a, 1]) - (p[b, 1] - p[a, 1]) * (
                    p[i, 0] - p[a, 0]
                )
                if cross > 0:
                    break
                k -= 1
            hull[k] = i
            k += 1
        k -= 1  # the last point of a chain is the first of the next
    return hull[: max(k, 1)]


def _min_area_axes(axes: FloatArray, uv: FloatArray) -> FloatArray:
    """In-plane axes of the minimum-area rectangle around 2D points (rotating calipers).

    ``axes`` are the starting (PCA) axes and ``uv`` the points in them; the result keeps the
    longer side first. Falls back to ``axes`` for degenerate point sets.
    """
    if uv.shape[0] < 3:
        return axes
    hull = convex_hull_2d(uv)
    if hull.shape[0] < 3:  # all on a line
        return axes
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    c, s = np.cos(angles), np.sin(angles)
    # Hull points in each candidate frame: (angles, points, 2).
    u = hull[None, :, 0] * c[:, None] + hull[None, :, 1] * s[:, None]
    v = -hull[None, :, 0] * s[:, None] + hull[None, :, 1] * c[:, None]
    width, height = np.ptp(u, axis=1), np.ptp(v, axis=1)
    best = int(np.argmin(width * height))
    a = np.array([c[best], s[best]]) @ axes
    b = np.array([-s[best], c[best]]) @ axes
    return np.stack([a, b]) if width[best] >= height[best] else np.stack([b, a])
