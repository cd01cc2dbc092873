"""Planes, rectangles, the reflection across a plane, and the tests of a point against an
object: on its surface, or behind it in its vision cone (cleanScanTuple's two tests)."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CleanConfig
from reflectfilter.spatial.outline import FloatArray as FloatArray
from reflectfilter.spatial.outline import rectangle_in_plane


def unit_rows(v: FloatArray) -> FloatArray:
    """Each row of ``v`` scaled to unit length (a zero row stays zero).

    >>> unit_rows(np.array([[3.0, 0, 4], [0, 0, 0]])).tolist()
    [[0.6, 0.0, 0.8], [0.0, 0.0, 0.0]]
    """
    out: FloatArray = v / np.maximum(np.linalg.norm(v, axis=1), 1e-12)[:, None]
    return out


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

    def ray_crossings(self, origin: FloatArray, points: FloatArray) -> FloatArray:
        """Where the rays from ``origin`` to ``points`` cross the plane.

        >>> Plane(np.array([-1.0, 0, 0]), 2.0).ray_crossings(np.zeros(3), np.array([[4.0, 2, 0]]))
        array([[2., 1., 0.]])
        """
        s_origin = float(self.signed_distance(origin[None, :])[0])
        t = s_origin / (s_origin - self.signed_distance(points))
        crossing: FloatArray = origin + t[:, None] * (points - origin)
        return crossing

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


@nb.njit(cache=True, nogil=True)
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
        centre, axes, half = rectangle_in_plane(points, plane.normal, plane.d, sampled)
        return cls(plane, centre, axes, half)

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


@nb.njit(cache=True, nogil=True)
def _in_rectangle(
    x: float,
    y: float,
    z: float,
    centre: FloatArray,
    axes: FloatArray,
    half: FloatArray,
    margin: float,
) -> bool:
    """Whether a point on the plane lies in the rectangle widened by ``margin``."""
    px, py, pz = x - centre[0], y - centre[1], z - centre[2]
    u = px * axes[0, 0] + py * axes[0, 1] + pz * axes[0, 2]
    v = px * axes[1, 0] + py * axes[1, 1] + pz * axes[1, 2]
    return bool(abs(u) <= half[0] + margin and abs(v) <= half[1] + margin)


@nb.njit(cache=True, nogil=True)
def _on_and_behind(
    xyz: FloatArray,
    idx: NDArray[np.intp],
    normal: FloatArray,
    d: float,
    centre: FloatArray,
    axes: FloatArray,
    half: FloatArray,
    origin: FloatArray,
    plane_distance: float,
    behind_distance: float,
    margin: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    n0, n1, n2 = normal[0], normal[1], normal[2]
    o0, o1, o2 = origin[0], origin[1], origin[2]
    s_origin = o0 * n0 + o1 * n1 + o2 * n2 + d
    on = np.zeros(idx.shape[0], np.bool_)
    behind = np.zeros(idx.shape[0], np.bool_)
    for t in range(idx.shape[0]):
        i = idx[t]
        x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        sd = x * n0 + y * n1 + z * n2 + d
        if abs(sd) <= plane_distance:  # its foot on the plane
            on[t] = _in_rectangle(x - sd * n0, y - sd * n1, z - sd * n2, centre, axes, half, 0.0)
        elif sd < -behind_distance and s_origin > 0:  # where its ray crosses the plane
            f = s_origin / (s_origin - sd)
            behind[t] = _in_rectangle(
                o0 + f * (x - o0), o1 + f * (y - o1), o2 + f * (z - o2), centre, axes, half, margin
            )
    return on, behind


def on_and_behind(
    rect: Rectangle, origin: FloatArray, xyz: FloatArray, idx: NDArray[np.intp], cfg: CleanConfig
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """The two tests of cleanScanTuple for the points ``xyz[idx]``, in one pass.

    *On* the object: within ``plane_distance`` of its plane, the foot of the point inside
    the rectangle (no margin: the wall around a mirror stays valid). *Behind* it, in its
    vision cone: more than ``behind_distance`` beyond the plane, seen from ``origin``
    through the rectangle widened by ``vision_cone_margin``. Nothing is behind a plane
    that the sensor is not in front of.

    >>> plane = Plane(np.array([-1.0, 0, 0]), 2.0)  # x = 2, normal towards the sensor at 0
    >>> rect = Rectangle(plane, np.array([2.0, 0, 0]), np.array([[0, 1.0, 0], [0, 0, 1.0]]),
    ...                  np.array([0.5, 0.5]))
    >>> pts = np.array([[4.0, 0, 0], [4.0, 0.9, 0], [4.0, 1.5, 0], [2.01, 0.2, 0], [1.0, 0, 0]])
    >>> [m.tolist() for m in on_and_behind(rect, np.zeros(3), pts, np.arange(5), CleanConfig())]
    [[False, False, False, True, False], [True, True, False, False, False]]
    """
    p = rect.plane
    return _on_and_behind(
        np.ascontiguousarray(xyz, dtype=np.float64),
        np.ascontiguousarray(idx, dtype=np.intp),
        p.normal,
        float(p.d),
        rect.centre,
        rect.axes,
        rect.half,
        np.ascontiguousarray(origin, dtype=np.float64),
        cfg.plane_distance,
        cfg.behind_distance,
        cfg.vision_cone_margin,
    )
