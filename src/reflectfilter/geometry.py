"""Planes, rectangles and the reflection across a plane."""

from __future__ import annotations

from dataclasses import dataclass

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

    def as_tuple(self) -> tuple[float, float, float, float]:
        a, b, c = (float(v) for v in self.normal)
        return (a, b, c, float(self.d))


@dataclass(frozen=True, slots=True)
class Rectangle:
    """A rectangle in a plane: centre, two in-plane unit axes and half extents."""

    plane: Plane
    centre: FloatArray
    axes: FloatArray  #: (2, 3): major then minor in-plane axis
    half: FloatArray  #: (2,): half width along axes[0], half height along axes[1]

    @classmethod
    def from_points(cls, plane: Plane, points: FloatArray) -> Rectangle:
        """Oriented bounding rectangle from the principal axes of the points in the plane."""
        on = points - plane.signed_distance(points)[:, None] * plane.normal
        mean = on.mean(axis=0)
        cov = np.cov((on - mean).T) if on.shape[0] > 1 else np.eye(3)
        w, v = np.linalg.eigh(cov)
        major = v[:, int(np.argmax(w))]
        major = major - (major @ plane.normal) * plane.normal
        major /= np.linalg.norm(major)
        minor = np.cross(plane.normal, major)
        axes = np.stack([major, minor])
        uv = (on - mean) @ axes.T
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        centre = mean + ((lo + hi) / 2) @ axes
        return cls(plane, centre, axes, (hi - lo) / 2)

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
