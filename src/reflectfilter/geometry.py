"""Planes, rectangles and the reflection across a plane."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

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
    from scipy.spatial import cKDTree

    n = uv.shape[0]
    if n < 2:
        return np.zeros(2)
    kk = min(k + 1, n)
    dist, idx = cKDTree(uv).query(uv, k=kk)
    offset = np.abs(uv[idx[:, 1:]] - uv[:, None, :])  # (n, kk-1, 2)
    out = np.zeros(2)
    for axis in range(2):
        along = offset[..., axis] >= offset[..., 1 - axis]
        d = np.where(along, dist[:, 1:], np.inf).min(axis=1)
        d = d[np.isfinite(d)]
        out[axis] = float(np.median(d)) if d.size else 0.0
    return out


def _min_area_axes(axes: FloatArray, uv: FloatArray) -> FloatArray:
    """In-plane axes of the minimum-area rectangle around 2D points (rotating calipers).

    ``axes`` are the starting (PCA) axes and ``uv`` the points in them; the result keeps the
    longer side first. Falls back to ``axes`` for degenerate point sets.
    """
    from scipy.spatial import ConvexHull, QhullError

    if uv.shape[0] < 3:
        return axes
    try:
        hull = uv[ConvexHull(uv).vertices]
    except QhullError:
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
