"""The largest planes of a room: its walls, floor and ceiling, fitted on the room's points.

A room is bounded by a few large planes. They are fitted by RANSAC on the room's valid
points (the voxel centroids the registration uses), each sample triple drawn within one cell
so that it lies on one surface; a plane of which more is seen through than is solid is a cut
through the room, not a wall that bounds it (:meth:`Wall.opaque`). Their measured extent
(the rectangle of the room's points on each) is where the room's surface is known to be,
also where the sensor did not look: the search for mirrors without a surface echo looks
through them (:mod:`reflectfilter.prefilter.echoless_mirrors`), and the reflection geometry
test lands a mirror's image on them where the sensor never looked
(:mod:`reflectfilter.prefilter.type_cues`).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle
from reflectfilter.spatial.outline import even_sample

#: A box room has six faces; two more planes cover an inner wall or the largest furniture.
MAX_WALLS = 8
#: Room points the RANSAC scores (every k-th voxel centroid): a wall of a few square metres
#: still holds hundreds of them, and the scores of every hypothesis stay one small matrix.
SAMPLE_POINTS = 2000
#: Plane hypotheses drawn once; the walls are taken from them largest first. The end wall
#: of a long room seen from its other end holds 2 % of the sample (3 × 2.5 m at 6 m) and
#: about half the triples drawn on it give its plane: 128 draws missed it in 9 of 40 such
#: rooms (with it a mirror without an echo on it), 512 in none; the scores stay a
#: 2000 × 512 matrix.
HYPOTHESES = 512
#: Sample triples are drawn within one cell of this edge (m): three points so close mostly
#: lie on one surface (but at the room's edges), and far enough apart that range noise of a
#: few centimetres tilts their normal by a few degrees only (the refit on the inliers then
#: places the wall).
TRIPLE_CELL = 1.0
#: A triple spanning less than this area (m²) gives no normal worth scoring.
MIN_TRIPLE_AREA = 0.01
#: A plane holding fewer sample points is a piece of furniture or a sliver of wall, too
#: small to hold a mirror with its wall all around it.
MIN_WALL_SAMPLES = 30
#: Cells (m) in which a wall's solid and open area are counted: about the spacing of the
#: room sample on a wall a few metres away, so that a solid wall fills its cells.
AREA_CELL = 0.2


class Wall:
    """A plane of the room, facing the sensor, and the sample points on it; its measured
    extent (the rectangle of those points) is computed when first asked for."""

    def __init__(
        self, plane: Plane, on: FloatArray, sample: FloatArray, room: FloatArray, band: float
    ) -> None:
        self.plane = plane
        self.on = on  #: the sample points on the plane
        self.sample = sample  #: the room sample it was fitted in
        self.room = room  #: every room point, for the extent
        self.band = band  #: how near the plane a point is on it

    @functools.cached_property
    def outline(self) -> Rectangle:
        """The rectangle of its sample points: where its plane is a measured wall."""
        return Rectangle.from_points(self.plane, self.on, sampled=True)

    @functools.cached_property
    def extent(self) -> Rectangle:
        """The outline's rectangle bounding every room point on the plane: the sample's
        ends lie up to a sample spacing short of the wall's."""
        out = self.outline
        on = self.room[np.abs(self.plane.signed_distance(self.room)) <= self.band]
        uv = (on - out.centre) @ out.axes.T
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        return Rectangle(
            self.plane, out.centre + ((lo + hi) / 2) @ out.axes, out.axes, (hi - lo) / 2
        )

    def opaque(self, depth: float, origin: FloatArray) -> bool:
        """Whether the wall bounds the room: less of its plane is seen through than is
        solid. Counted in cells of :data:`AREA_CELL` on the plane: those the rays to the
        room sample more than ``depth`` behind it cross, anywhere, against those its own
        points hold.

        A wall of the room hides what lies beyond it but where it is open (a doorway and a
        mirror are small parts of a wall). A plane through which more is seen than lies on
        it is no wall but a cut through the room (the strips where it crosses the room's
        own surfaces, furniture fronts that happen to line up); and a room is often nearly
        symmetric about such a cut, so that what lies beyond it reflects onto the room.
        """
        behind = self.sample[self.plane.signed_distance(self.sample) < -depth]
        if behind.shape[0] == 0:
            return True
        crossings = self.plane.ray_crossings(origin, behind)
        return _cells(self.outline, crossings) <= _cells(self.outline, self.on)


def _cells(rect: Rectangle, points: FloatArray) -> int:
    """The number of :data:`AREA_CELL` cells of the rectangle's plane that hold points."""
    if points.shape[0] == 0:
        return 0
    uv = np.floor((points - rect.centre) @ rect.axes.T / AREA_CELL).astype(np.int64)
    return int(np.unique((uv[:, 0] << 32) + uv[:, 1]).size)


def room_walls(
    points: FloatArray, origin: FloatArray, cfg: Config, rng: np.random.Generator
) -> list[Wall]:
    """The largest planes of the room ``points``, largest first, each facing ``origin``.

    A point within ``clean.plane_distance`` of a plane is on it; each point belongs to one
    plane at most.
    """
    n = points.shape[0]
    if n < MIN_WALL_SAMPLES:
        return []
    sample = np.ascontiguousarray(points[even_sample(points, SAMPLE_POINTS)])
    band = cfg.clean.plane_distance
    close = _hypotheses(sample, rng, band)
    if close is None:
        return []
    free = np.ones(sample.shape[0], np.bool_)
    score = _column_counts(close, np.flatnonzero(free))
    walls: list[Wall] = []
    while len(walls) < MAX_WALLS:
        best = int(np.argmax(score))
        if score[best] < MIN_WALL_SAMPLES:
            break
        plane = Plane.fit(sample[free & close[:, best]]).facing(origin)
        on = free & (np.abs(plane.signed_distance(sample)) <= band)
        free &= ~on
        score -= _column_counts(close, np.flatnonzero(on))  # a point belongs to one wall
        score[best] = 0
        if int(on.sum()) >= MIN_WALL_SAMPLES:
            walls.append(Wall(plane, sample[on], sample, points, band))
    return walls


def _hypotheses(
    sample: FloatArray, rng: np.random.Generator, band: float
) -> NDArray[np.bool_] | None:
    """Per sample point and plane hypothesis, whether the point lies within ``band`` of it.

    Each hypothesis is the plane of three sample points of one :data:`TRIPLE_CELL` cell,
    the first drawn over all points (so a plane is drawn as often as it holds points).
    """
    m = sample.shape[0]
    cell = np.floor((sample - sample.min(axis=0)) / TRIPLE_CELL).astype(np.int64)
    key = (cell[:, 0] << 42) | (cell[:, 1] << 21) | cell[:, 2]
    order = np.argsort(key, kind="stable")
    _, starts, counts = np.unique(key[order], return_index=True, return_counts=True)
    cell_of = np.empty(m, np.int64)
    cell_of[order] = np.repeat(np.arange(starts.size), counts)
    first = rng.integers(0, m, HYPOTHESES)
    c = cell_of[first]
    second = order[starts[c] + rng.integers(0, counts[c])]
    third = order[starts[c] + rng.integers(0, counts[c])]
    a = sample[first]
    normals = np.cross(sample[second] - a, sample[third] - a)
    length = np.linalg.norm(normals, axis=1)
    good = length >= 2.0 * MIN_TRIPLE_AREA
    if not good.any():
        return None
    normals = normals[good] / length[good, None]
    offsets = -np.einsum("ij,ij->i", normals, a[good])
    out: NDArray[np.bool_] = _within(sample, np.ascontiguousarray(normals), offsets, band)
    return out


@nb.njit(cache=True, nogil=True)
def _within(
    sample: FloatArray, normals: FloatArray, offsets: FloatArray, band: float
) -> NDArray[np.bool_]:
    """Per point and plane, |n·p + d| ≤ band: the (points × planes) table in one pass,
    without numpy's distance matrix and its temporaries."""
    out = np.empty((sample.shape[0], normals.shape[0]), np.bool_)
    for i in range(sample.shape[0]):
        x, y, z = sample[i, 0], sample[i, 1], sample[i, 2]
        for h in range(normals.shape[0]):
            d = x * normals[h, 0] + y * normals[h, 1] + z * normals[h, 2] + offsets[h]
            out[i, h] = abs(d) <= band
    return out


@nb.njit(cache=True, nogil=True)
def _column_counts(close: NDArray[np.bool_], rows: NDArray[np.intp]) -> NDArray[np.int64]:
    """Per plane, how many of the points ``rows`` lie on it."""
    out = np.zeros(close.shape[1], np.int64)
    for i in rows:
        for h in range(close.shape[1]):
            out[h] += close[i, h]
    return out


def on_walls(points: FloatArray, tol: FloatArray, walls: Sequence[Wall]) -> NDArray[np.bool_]:
    """Whether each point lies within ``tol`` (one per point) of a wall's plane, inside the
    wall's measured extent: where the room's surface is, seen or not.

    >>> g = np.arange(0.0, 4.01, 0.1)
    >>> ring = np.array([[x, y, 3.0] for x in g for y in g if max(abs(x - 2), abs(y - 2)) > 1])
    >>> ceiling = Wall(Plane(np.array([0.0, 0, -1]), 3.0), ring, ring, ring, 0.05)
    >>> pts = np.array([[2.0, 2.0, 3.02], [2.0, 2.0, 2.5], [5.0, 2.0, 3.0]])
    >>> on_walls(pts, np.full(3, 0.1), [ceiling]).tolist()  # the middle was never measured
    [True, False, False]
    """
    out = np.zeros(points.shape[0], np.bool_)
    for wall in walls:  # a few planes: the points are tested at once on each
        near = np.flatnonzero(~out & (np.abs(wall.plane.signed_distance(points)) <= tol))
        if near.size:
            out[near] = wall.extent.contains(wall.plane.project(points[near]))
    return out


def wall_normals(
    points: FloatArray, tol: FloatArray, walls: Sequence[Wall]
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Per point, the unit normal of the first wall it lies on (:func:`on_walls`: within
    ``tol`` of its plane, inside its measured extent), and whether it lies on one.

    >>> g = np.arange(0.0, 2.01, 0.1)
    >>> w = np.array([[3.0, y, z] for y in g for z in g])
    >>> wall = Wall(Plane(np.array([-1.0, 0, 0]), 3.0), w, w, w, 0.05)
    >>> m, on = wall_normals(np.array([[3.02, 1, 1], [2.5, 1, 1]]), np.full(2, 0.1), [wall])
    >>> on.tolist(), m[0].tolist()
    ([True, False], [-1.0, 0.0, 0.0])
    """
    out = np.zeros(points.shape[0], np.bool_)
    normal = np.zeros((points.shape[0], 3))
    for wall in walls:  # a few planes: the points are tested at once on each
        near = np.flatnonzero(~out & (np.abs(wall.plane.signed_distance(points)) <= tol))
        if near.size:
            hit = near[wall.extent.contains(wall.plane.project(points[near]))]
            out[hit] = True
            normal[hit] = wall.plane.normal
    return normal, out


#: A mirror leaning on a wall is tilted from it by asin(foot gap / height), at most 30° (the
#: gap half its height); a plane turned further from it is no wall it stands against (the
#: floor a pane stands on is 90° off).
MAX_LEAN_DEG = 45.0


def wall_against(rect: Rectangle, walls: Sequence[Wall], band: float) -> Wall | None:
    """The wall of ``walls`` the rectangle stands against: turned from it by at most
    :data:`MAX_LEAN_DEG`, touching its plane (a corner within ``band`` of it) with no corner
    behind it (a mirror hung on the wall or leaning on it); None if there is none."""
    corners = rect.corners()
    cos_lean = np.cos(np.deg2rad(MAX_LEAN_DEG))
    for wall in walls:
        d = wall.plane.signed_distance(corners)
        if float(wall.plane.normal @ rect.plane.normal) >= cos_lean and -band <= d.min() <= band:
            return wall
    return None


def stands_against_a_wall(rect: Rectangle, walls: Sequence[Wall], band: float) -> bool:
    """Whether the rectangle stands against one of the ``walls`` (:func:`wall_against`)."""
    return wall_against(rect, walls, band) is not None


def beside_on_its_wall(
    rect: Rectangle, points: FloatArray, walls: Sequence[Wall], band: float, origin: FloatArray
) -> NDArray[np.bool_]:
    """Which ``points`` behind a mirror's plane are the room seen beside it: on the sensor's
    side (within ``band``) of the wall the mirror stands against and of every other wall.

    A mirror stands against a wall of the room when its rectangle touches that wall's plane
    (:func:`wall_against`). Its phantoms then lie
    beyond that wall, or beyond the floor: a phantom is as far behind the mirror as what it
    images is in front, and before a mirror leaning on a wall (tilted back by its foot's
    gap) stands only the floor, whose image falls below the floor. So a point behind the
    mirror's plane but inside the room is a real surface: the foot of the wall and the
    floor between a leaning mirror's plane, continued beside it, and the wall. Walls a
    sensor sees through more than they are solid (:meth:`Wall.opaque`) bound nothing and
    are not asked. None of a mirror on no wall (free-standing, on furniture): its images
    lie inside the room.

    >>> up, along = np.array([0.0, 0, 1]), np.array([0, 1.0, 0])
    >>> wall = Plane(np.array([-1.0, 0, 0]), 3.0)  # x = 3, the sensor at the origin
    >>> floor = Plane(np.array([0.0, 0, 1]), 0.0)  # z = 0
    >>> g = np.arange(-2.0, 2.01, 0.1)
    >>> w = np.array([[3.0, y, z] for y in g for z in g + 2.0])
    >>> f = np.array([[x, y, 0.0] for x in g + 1.0 for y in g])
    >>> walls = [Wall(wall, w, w, w, 0.05), Wall(floor, f, f, f, 0.05)]
    >>> t = 0.2  # a 1 m mirror leaning back on it, its top on the wall, its foot 0.2 m off
    >>> n, v = np.array([-np.cos(t), 0, np.sin(t)]), np.array([np.sin(t), 0, np.cos(t)])
    >>> top = np.array([3.0, 0.0, 1.0])
    >>> lean = Plane(n, -float(n @ top))
    >>> mirror = Rectangle(lean, top - 0.5 * v, np.array([along, v]), np.array([0.5, 0.5]))
    >>> # Beside it on the wall's foot, on the floor before the wall, beyond the wall, below
    >>> # the floor: all behind its plane.
    >>> pts = np.array([[2.95, 1.0, 0.05], [2.9, 1.0, 0.0], [3.5, 0.0, 0.5], [2.95, 0.0, -0.1]])
    >>> bool((lean.signed_distance(pts) < -0.1).all())
    True
    >>> beside_on_its_wall(mirror, pts, walls, 0.05, np.zeros(3)).tolist()
    [True, True, False, False]
    """
    out = np.zeros(points.shape[0], np.bool_)
    against = wall_against(rect, walls, band) if points.shape[0] else None
    if against is None:
        return out
    out[:] = against.plane.signed_distance(points) >= -band
    for wall in walls:
        if wall is not against and wall.opaque(band, origin):
            out &= wall.plane.signed_distance(points) >= -band
    return out
