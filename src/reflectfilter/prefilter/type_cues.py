"""Beyond the paper: two physical tests of an object's type from the points behind its plane.

Each point ``p`` measured behind the plane is reflected back across it, ``q``. Were ``p`` a
phantom, ``q`` would be the real surface it images, and the beam would have reached ``q`` from
the plane. What the scan shows about ``q`` is evidence:

- **reflection geometry** (:func:`reflection_geometry`): ``q`` *lands* on the room when a
  valid point lies near it. It is *contradicted* when the sensor looked in the direction of
  ``q`` and measured every return there farther than ``q`` (it saw through that place: no
  surface stood there), or every return nearer than ``q`` and no valid point near it, and the
  ray from the plane to ``q`` passes through a surface the sensor saw
  (:func:`crosses_seen_surface`). Behind a mirror every point is a phantom and no
  contradiction is possible but by the failure cases; behind glass the points are real
  surfaces beyond it, and only where the world is mirror-symmetric about the pane (the
  walls, floor and ceiling of a corridor perpendicular to it) do their reflections land. So
  the share contradicted is what only glass shows. Failure cases: a surface the direct beams
  miss (thinner than the beam spacing) or see only at grazing incidence looks free; a
  surface crossed where the sensor saw behind another is missed, and a place hidden from the
  sensor in directions where it saw nothing counts as crossed; a plane tilted by a degree
  moves ``q`` by 2 cm per metre behind it; a pane in a perfectly symmetric corridor shows no
  contradiction at all.
- **brightness** (:func:`reflection_brightness`): a phantom is its source seen via the
  reflector, out and back: R² of the source's brightness measured directly (ranges taken
  out: a calibrated reflectivity as it is, a raw amplitude by the sensor's curve a / d² + b).
  A mirror (R ≥ 0.8) gives R² ≥ 0.64, glass even when tinted or coated (R ≤ 0.35) R² ≤ 0.12;
  real surfaces behind glass carry their own reflectivity times (1 − R)², unrelated to the
  place they mirror onto. So among the points that land, the share at most as bright as a
  glass reflection can make them (``dim_ratio`` × the source) is what only glass shows.
  So is, where a room symmetric about a tinted pane makes its real points land, their
  median brightness below a mirror's least R²: they come back at (1 − R)² of their own.
  Both intensities follow the cosine of incidence, a raw amplitude as a reflectivity: the
  source is carried to the incidence of the phantom's beam. Failure cases: the return
  matched as the source is not the true one (another surface in that direction, a
  dual-return sensor's strongest/last choice); a dark real surface behind clear glass
  that mirrors onto a bright one looks dim; behind clear glass (R ≤ 0.1) a symmetric
  room's real points are as bright as a mirror's phantoms.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CheckConfig, SensorProfile
from reflectfilter.labels import Vote
from reflectfilter.prefilter.cue_geometry import Incidence, wall_plane
from reflectfilter.prefilter.walls import Wall, on_walls
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle
from reflectfilter.spatial.outline import even_sample
from reflectfilter.spatial.sight import DirectionGrid, unit_rays

#: The room's largest planes, asked for only when a reflected point needs them.
Walls = Callable[[], Sequence[Wall]]
#: A point-to-plane registration onto the room: ``(points, max_distance, iterations)`` → the
#: 4×4 T (room ← points), or None if it did not converge.
Register = Callable[[FloatArray, float, int], "FloatArray | None"]


@dataclass(frozen=True, slots=True)
class RoomSight:
    """The valid returns of a scan as the sensor saw them: unit directions from ``origin``,
    ranges and intensities."""

    origin: FloatArray
    directions: FloatArray
    ranges: FloatArray
    intensity: NDArray[np.float32]
    #: The directions on a grid per search radius, built on first use: every question of
    #: the scan (each reflected point, each sample of a ray) shares it.
    grids: dict[float, DirectionGrid] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def of(cls, xyz: FloatArray, intensity: NDArray[np.float32], origin: FloatArray) -> RoomSight:
        o = np.asarray(origin, np.float64)
        dirs, rng, kept = unit_rays(np.ascontiguousarray(xyz, np.float64), o)
        return cls(o, dirs, rng, np.asarray(intensity, np.float32)[kept])

    def grid(self, radius: float) -> DirectionGrid:
        """The directions on cells for searches within the angle ``radius``."""
        grid = self.grids.get(radius)
        if grid is None:
            grid = self.grids[radius] = DirectionGrid(self.directions, radius)
        return grid

    def _directions(self, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The points' ranges and unit directions from the sensor."""
        rays = points - self.origin
        rng = np.linalg.norm(rays, axis=1)
        return rng, rays / np.maximum(rng, 1e-12)[:, None]

    def summary(
        self, points: FloatArray, radius: float, k: int
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int64], FloatArray]:
        """Per point: its range; of the ``k`` returns nearest its direction within the angle
        ``radius`` (radians), the least and the greatest range (inf and -inf where none),
        the index of the one nearest in range to the point (-1 where none) and that
        difference (inf where none)."""
        rng, dirs = self._directions(points)
        # Chord of a small angle ≈ the angle.
        low, high, src, gap = self.grid(radius).summary(dirs, rng, self.ranges, k)
        return rng, low, high, src, gap

    def look_first(
        self, points: FloatArray, radius: float, k: int
    ) -> tuple[FloatArray, FloatArray]:
        """Per point: its range, and the least range of the ``k`` returns nearest its
        direction within the angle ``radius`` (radians; ``inf`` where none)."""
        rng, dirs = self._directions(points)
        _, first = self.grid(radius).look(dirs, self.ranges, k)
        return rng, first


@dataclass(frozen=True, slots=True)
class ReflectedPoints:
    """The points behind a plane reflected back across it, and what the room says of each."""

    q: FloatArray  #: the reflected points
    ranges: FloatArray  #: their range from the sensor
    tolerance: FloatArray  #: how near a room point must lie for a landing
    lands: NDArray[np.bool_]
    free: NDArray[np.bool_]  #: every return in its direction lies beyond it
    hidden: NDArray[np.bool_]  #: every return in its direction lies before it, no near miss
    source: NDArray[np.int64]  #: the return in its direction nearest in range (or -1)


def reflect_and_look(
    plane: Plane,
    behind: FloatArray,
    sight: RoomSight,
    nearest_distance: Callable[[FloatArray, FloatArray], FloatArray],
    cfg: CheckConfig,
    sensor: SensorProfile,
    landing: FloatArray | None = None,
    walls: Walls | None = None,
    mirrors: Sequence[Rectangle] = (),
) -> ReflectedPoints:
    """Reflect ``behind`` across ``plane`` and test each reflected point against the room.

    ``nearest_distance(points, upper)``: the distance to the nearest valid point, exact up to
    ``upper``. ``landing``: those distances of the reflected points, if the caller has asked
    them already, exact up to at least ``miss_factor`` × the landing tolerance. ``walls``:
    the room's largest planes (asked only if needed); a reflected point where the sensor
    did not look at all lands when it lies on one of them, inside its measured extent: a
    mirror's image fits the room it mirrors also where the sensor's view ends (a mirror high
    on a wall images the ceiling above a lidar whose rings end at ±52°, which it measured
    all around that place). ``mirrors``: mirrors found before; a reflected ray that meets
    one of them inside its rectangle is reflected again there, and its point is tested
    where that second reflection puts it (a mirror that images another images what that
    one images; the sensor's returns where it looked at the other are phantoms, no free
    space).
    """
    q = plane.reflect(behind)
    start: FloatArray | None = None  # each point's last leg starts on the plane
    if mirrors and landing is None:
        q, start = reflect_again(q, plane.ray_crossings(sight.origin, behind), mirrors)
    step = sensor.beam_step
    rng, nearest, farthest, src, gap = sight.summary(
        q, cfg.sight_spacings * step, cfg.sight_neighbours
    )
    tol = np.maximum(cfg.land_distance, cfg.land_spacings * rng * step)
    bound = cfg.miss_factor * tol
    if landing is None:
        landing = nearest_distance(q, bound)
    lands = landing <= tol
    seen = np.isfinite(nearest)
    if walls is not None:
        unseen = np.flatnonzero(~seen & ~lands)
        if unseen.size:
            lands[unseen] = on_walls(q[unseen], tol[unseen], walls())
    free = seen & (rng < nearest - tol)
    hidden = seen & (rng > farthest + bound) & ~(landing <= bound)
    # Hidden from the sensor is not yet hidden from the plane: the reflected ray may pass
    # beside the surface that hides the place from the sensor (a mirror sees behind furniture
    # that stands before the sensor). It counts when the ray from the plane crosses it.
    h = np.flatnonzero(hidden)
    if h.size:
        c = plane.ray_crossings(sight.origin, behind[h]) if start is None else start[h]
        hidden[h] = crosses_seen_surface(c, q[h], sight, cfg, sensor)
    source = np.where(gap <= tol, src, -1).astype(np.int64)
    return ReflectedPoints(q, rng, tol, lands, free, hidden, source)


def reflect_again(
    q: FloatArray, start: FloatArray, mirrors: Sequence[Rectangle]
) -> tuple[FloatArray, FloatArray]:
    """The reflected points ``q`` (reached from ``start``, on the first plane) where a second
    mirror puts them: a segment from ``start`` to ``q`` that crosses one of ``mirrors`` from
    its front, inside its rectangle, goes on from the crossing reflected across its plane.
    Returned with the start of each point's last leg. One more reflection only: a third
    carries R³ of the light and is rare.

    >>> m = Rectangle(Plane(np.array([0.0, -1, 0]), 3.0), np.array([0.0, 3, 1]),
    ...               np.array([[1.0, 0, 0], [0, 0, 1]]), np.array([1.0, 1.0]))  # y = 3
    >>> q, start = reflect_again(np.array([[0.0, 4, 1], [5.0, 4, 1]]),
    ...                          np.array([[0.0, 1, 1], [5.0, 1, 1]]), [m])
    >>> q.tolist(), start.tolist()  # the first crosses the mirror at y = 3, the second beside it
    ([[0.0, 2.0, 1.0], [5.0, 4.0, 1.0]], [[0.0, 3.0, 1.0], [5.0, 1.0, 1.0]])
    """
    q, start = q.copy(), start.copy()
    done = np.zeros(q.shape[0], np.bool_)
    for m in mirrors:  # a few found mirrors: all points at once on each
        d_start = m.plane.signed_distance(start)
        d_end = m.plane.signed_distance(q)
        cross = np.flatnonzero(~done & (d_start > 0) & (d_end < 0))
        if cross.size == 0:
            continue
        f = d_start[cross] / (d_start[cross] - d_end[cross])
        at = start[cross] + f[:, None] * (q[cross] - start[cross])
        inside = m.contains(m.plane.project(at))
        k = cross[inside]
        q[k] = m.plane.reflect(q[k])
        start[k] = at[inside]
        done[k] = True
    return q, start


def crosses_seen_surface(
    start: FloatArray, end: FloatArray, sight: RoomSight, cfg: CheckConfig, sensor: SensorProfile
) -> NDArray[np.bool_]:
    """Whether each segment from ``start`` (on the plane) to ``end`` passes through a surface
    the sensor saw, or cannot be shown to pass beside it.

    The segment is sampled at ``crossing_samples`` places and its end. Seen from the sensor,
    a sample lies *before* the first return in its direction (in the free space the sensor
    measured), on it or *behind* it; where the sensor saw nothing, it is unknown. The
    segment crosses a seen surface where one sample is before and the next just behind (or
    on it, then just behind): the surface lies between them. Where one sample is before and
    the next deep behind, the segment enters the shadow of something nearer the sensor: it
    may pass beside it (a mirror sees behind furniture that stands before the sensor), so
    without a crossing that is no evidence. A segment that goes behind only through unknown
    samples counts as crossing, as the sensor's own line of sight says. Fails where a surface
    is crossed between samples that both lie behind others (a wall behind a wall), or
    between two samples closer than the surface's thickness.
    """
    step = sensor.beam_step
    grid = sight.grid(cfg.sight_spacings * step)
    land = (cfg.land_distance, cfg.land_spacings, step)
    return grid.crossings(
        start, end, sight.origin, sight.ranges, cfg.crossing_samples, cfg.sight_neighbours, land
    )


def crosses_seen_surface_reference(
    start: FloatArray, end: FloatArray, sight: RoomSight, cfg: CheckConfig, sensor: SensorProfile
) -> NDArray[np.bool_]:
    """:func:`crosses_seen_surface` in numpy, every sample of every segment at once."""
    n, k = start.shape[0], cfg.crossing_samples
    f = np.arange(1, k + 2) / (k + 1)  # the interior samples and the end itself
    x = start[:, None, :] + f[None, :, None] * (end - start)[:, None, :]
    step = sensor.beam_step
    rng, first = sight.look_first(x.reshape(-1, 3), cfg.sight_spacings * step, cfg.sight_neighbours)
    tol = np.maximum(cfg.land_distance, cfg.land_spacings * rng * step)
    depth = (rng - first).reshape(n, k + 1)  # −inf where nothing was seen
    tol2 = tol.reshape(n, k + 1)
    before = np.isfinite(depth) & (depth < -tol2)
    on = np.abs(depth) <= tol2
    # Just behind: the segment passed the surface since the last sample, so the sample lies
    # at most about a step behind it along the sensor's ray (twice, for a ray that meets
    # the surface obliquely); deep behind, the surface hiding it stands elsewhere.
    seg_step = np.linalg.norm(end - start, axis=1)[:, None] / (k + 1)
    just = (depth > tol2) & (depth <= 2.0 * seg_step + tol2)
    # Before, then just behind; or before, on the surface, then just behind.
    crossing = (before[:, :-1] & just[:, 1:]).any(axis=1)
    crossing |= (before[:, :-2] & on[:, 1:-1] & just[:, 2:]).any(axis=1)
    # Before, then deep behind: the ray enters the shadow of something nearer the sensor.
    shadow = (before[:, :-1] & (depth[:, 1:] > 2.0 * seg_step + tol2[:, 1:])).any(axis=1)
    out: NDArray[np.bool_] = crossing | ~shadow
    return out


@dataclass(frozen=True, slots=True)
class GeometryFigures:
    n: int  #: reflected points tested
    lands: float  #: share that lands on the room
    contradicted: float  #: share, among those landing or contradicted, that is contradicted
    decided: int  #: points landing or contradicted
    #: The plane the reflected points measured (:func:`registered_plane`), where the test
    #: ran on it and it contradicted less than the fitted one, decided on it.
    plane: Plane | None = None


def reflection_geometry(r: ReflectedPoints) -> GeometryFigures:
    """The shares of :class:`ReflectedPoints` that land and that are contradicted (seen free
    beats a landing: a valid point may lie beside the place the sensor saw through)."""
    contra = r.free | (r.hidden & ~r.lands)
    decided = contra | r.lands
    n_dec = int(decided.sum())
    n = int(r.q.shape[0])
    return GeometryFigures(
        n,
        float(r.lands.mean()) if n else 0.0,
        float(contra.sum() / n_dec) if n_dec else 0.0,
        n_dec,
    )


def registered_plane(
    plane: Plane, centre: FloatArray, behind: FloatArray, register: Register, c: CheckConfig
) -> Plane | None:
    """The mirror plane that the points behind ``plane`` measure, or None.

    Their reflections are registered onto the room's surfaces point-to-plane
    (``register(points, max_distance, iterations)``: T, or None if it did not converge), and the
    normal of the reflection nearest to T ∘ (reflection across ``plane``) is taken, the
    plane through ``centre`` (the echoes' centre): a registration that slides along a wall
    changes nothing that is tested after, as only a turn of the plane is kept. Kept within
    ``cue_plane_max_angle_deg`` of ``plane``, the error of a plane fitted to a small
    mirror's echoes. A mirror's image, reflected across the measured plane, lands on the
    room; the real points behind glass are no image of anything, and a plane turned by a
    few degrees cannot make the far ones land where the sensor saw free space. Fails where
    the room is too bare to hold the registration (a single wall), for a small pane whose
    few real points behind it lie near it (a turn moves them little), and for a tinted
    pane, whose phantoms are an image too.
    """
    if behind.shape[0] < c.icp_min_points:
        return None
    behind = behind[even_sample(behind, c.icp_max_points)]  # whatever the points' order
    image = plane.reflect(behind)
    # Near correspondences first (the inlier distance's reach, as the plane refinement
    # of a mirror), then the registration's own: either may fail to settle on a room's
    # corner, where the other does.
    for reach in (2 * c.icp_inlier_distance, c.icp_max_correspondence):
        t = register(image, reach, c.plane_icp_iterations)
        if t is None:
            continue
        # Only the normal is taken: the echoes fix where the plane passes (their centre,
        # to a fraction of their noise) far better than how it is turned, and an offset
        # would let the image of a tinted pane's phantoms slide onto the room.
        normal = Plane.from_reflection(t @ plane.reflection_matrix()).normal
        measured = Plane(normal, -float(normal @ centre)).facing(centre + plane.normal)
        if measured.angle_to(plane) <= c.cue_plane_max_angle_deg:
            return measured
    return None


def tested_geometry(
    rect: Rectangle,
    behind: FloatArray,
    sight: RoomSight,
    nearest_distance: Callable[[FloatArray, FloatArray], FloatArray],
    register: Register,
    cfg: CheckConfig,
    sensor: SensorProfile,
    walls: Walls | None = None,
    mirrors: Sequence[Rectangle] = (),
    wall_band: float | None = None,
) -> tuple[ReflectedPoints, GeometryFigures]:
    """:func:`reflection_geometry` on the fitted plane, or on the plane the reflected points
    measure (:func:`registered_plane`) where that contradicts less and the fitted one leaves
    the test undecided or voting glass with at most ``cue_plane_contradicted`` contradicted,
    on an object no wider than ``cue_plane_max_extent`` on its smaller side: a small
    mirror's few echoes tilt the fitted plane by degrees, and its image then misses the
    room. ``mirrors``: the mirrors found before (:func:`reflect_and_look`).

    Before that, where the fitted plane leaves the test undecided or voting glass, on the
    plane of the wall the object stands against (:func:`cue_geometry.wall_plane`;
    ``wall_band``: how near its plane a corner must lie, None: not tried), kept on the same
    terms.

    ``walls``: the room's largest planes, asked only where the sensor saw too little of the
    image to decide the test (fewer than ``cue_min_points`` points landing or contradicted):
    then the reflected points where it did not look at all land on those planes
    (:func:`reflect_and_look`). Only then: a surface that continues through glass lands on
    them as well as a mirror's image of it (the ceiling beyond a partition is at the
    ceiling's height, as the ceiling's image in a wall mirror), and where the sensor saw
    enough of the image, what it saw decides."""
    r = reflect_and_look(rect.plane, behind, sight, nearest_distance, cfg, sensor, mirrors=mirrors)
    g = reflection_geometry(r)
    enough = g.decided >= cfg.cue_min_points
    walls_unseen = walls  # the room's planes also where the sensor did not look: see above
    if not enough and walls is not None:
        r = reflect_and_look(
            rect.plane, behind, sight, nearest_distance, cfg, sensor, walls=walls, mirrors=mirrors
        )
        g = reflection_geometry(r)
        enough = g.decided >= cfg.cue_min_points
    else:
        walls_unseen = None
    if (
        wall_band is not None
        and walls is not None
        and cfg.cue_wall_plane
        and not (enough and g.contradicted <= cfg.contradicted_threshold)
    ):
        along = wall_plane(rect, walls(), wall_band, cfg)
        if along is not None:
            r2 = reflect_and_look(
                along,
                behind,
                sight,
                nearest_distance,
                cfg,
                sensor,
                walls=walls_unseen,
                mirrors=mirrors,
            )
            g2 = reflection_geometry(r2)
            if g2.decided >= cfg.cue_min_points and (
                not enough or g2.contradicted < g.contradicted
            ):
                # The wall is measured over metres, the object's echoes over decimetres:
                # where its image fits the room better on the wall's plane, that is the plane.
                r, g, enough = r2, replace(g2, plane=along), True
                if g.contradicted <= cfg.contradicted_threshold:
                    return r, g
    walls = walls_unseen
    if (
        not cfg.cue_registered_plane
        or min(rect.width, rect.height) > cfg.cue_plane_max_extent
        or (
            enough and not cfg.contradicted_threshold < g.contradicted <= cfg.cue_plane_contradicted
        )
    ):
        return r, g
    plane = registered_plane(rect.plane, rect.centre, behind, register, cfg)
    if plane is None:
        return r, g
    r2 = reflect_and_look(
        plane, behind, sight, nearest_distance, cfg, sensor, walls=walls, mirrors=mirrors
    )
    g2 = reflection_geometry(r2)
    if g2.decided >= cfg.cue_min_points and (not enough or g2.contradicted < g.contradicted):
        # Measured, where the image on it contradicts less than on a decided fitted plane;
        # where the fitted plane left the test undecided, it only decides the type.
        return r2, replace(g2, plane=plane if enough else None)
    return r, g


def echo_vote(f: float, cfg: CheckConfig) -> tuple[Vote, float]:
    """The vote and margin of a raw sensor's mean intensity factor ``f`` read by what the
    object's own echo is.

    A pane's echo is specular, as strong as any of the scan, and what it transmits returns
    (1 − R)² of a normal surface: f ≪ 1 (dev split, raw sensor: every pane 0.03–0.31). A
    mirror's echo is the dust on it, faint, and its phantoms carry R² ≥ 0.64 of a normal
    surface: f ≫ 1 (most mirrors 2–7). So f above ``echo_factor_threshold`` (1) votes
    mirror, the opposite of Eq. 2's reading (the paper's own mirror: 1.78). Fails for a
    mirror seen at its specular spot, a dusty pane, and a calibrated reflectivity (a glass
    echo spread over a wide lobe; dev split: panes 0.7–8.8, mirrors 0.4–5.8): there Eq. 2's
    reading is kept, which votes glass on nearly every object, a prior its weight sets.
    """
    thr = cfg.echo_factor_threshold
    margin = float(abs(np.log(max(f, 1e-12) / thr)))
    return (Vote.MIRROR if f > thr else Vote.GLASS), margin


def range_free(
    intensity: NDArray[np.floating], ranges: FloatArray, sensor: SensorProfile
) -> FloatArray:
    """Intensities with their fall with range taken out (a calibrated reflectivity as it is,
    a raw amplitude divided by the sensor's curve a / d² + b at its range)."""
    i = np.asarray(intensity, np.float64)
    if sensor.intensity_calibrated:
        return i
    d = np.maximum(ranges, 1e-3)
    out: FloatArray = i / (sensor.intensity_a / (d * d) + sensor.intensity_b)
    return out


@dataclass(frozen=True, slots=True)
class BrightnessFigures:
    n: int  #: landing points with a source
    median_ratio: float  #: median brightness over the source's, ranges taken out
    dim: float  #: share at most ``dim_ratio`` × the source


def reflection_brightness(
    r: ReflectedPoints,
    own: NDArray[np.float32],
    own_ranges: FloatArray,
    sight: RoomSight,
    cfg: CheckConfig,
    sensor: SensorProfile,
    incidence: Incidence | None = None,
) -> BrightnessFigures:
    """How bright the landing points are against the returns they would mirror;
    ``incidence``: the factor carrying each source to the phantom's incidence
    (:func:`cue_geometry.at_phantom_incidence`), where given."""
    use = r.lands & ~r.free & (r.source >= 0)
    if not use.any():
        return BrightnessFigures(0, float("nan"), float("nan"))
    src = r.source[use]
    mine = range_free(own[use], own_ranges[use], sensor)
    theirs = range_free(sight.intensity[src], sight.ranges[src], sensor)
    if incidence is not None:
        theirs = theirs * incidence(r.q[use], r.tolerance[use])
    ok = np.isfinite(mine) & np.isfinite(theirs) & (theirs > 0) & (mine >= 0)
    if not ok.any():
        return BrightnessFigures(0, float("nan"), float("nan"))
    ratio = mine[ok] / theirs[ok]
    return BrightnessFigures(
        int(ok.sum()), float(np.median(ratio)), float(np.mean(ratio <= cfg.dim_ratio))
    )
