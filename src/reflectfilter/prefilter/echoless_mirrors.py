"""Beyond the paper: mirrors whose own surface gives no echo, found by what is seen through them.

The paper (Sec. III) finds a reflector by its surface: the pulses with several echoes mark
it, and identifyObjects fits planes to those. A clean mirror scatters almost nothing back:
a scanner whose raw intensity falls with range (the rotating Hokuyo) gets no echo of a
mirror's dust a few metres away, and its phantoms come as single echoes. They are there all
the same, behind the wall the mirror hangs on. So a reflector is also looked for in the walls:

1. **walls**: the largest planes of the room, fitted by RANSAC on the room's valid points
   (the voxel centroids the registration uses), each sample triple drawn within one cell so
   that it lies on one surface; a plane of which more is seen through than is solid is a
   cut through the room, not a wall that bounds it (:meth:`Wall.opaque`);
2. **a region seen through**: the rays to the points more than ``objects.grow_depth``
   behind a wall cross its plane; those crossings inside the wall's measured extent,
   clustered as a mirror's growth joins its phantoms (``objects.grow_spacings`` beam
   spacings), are places where the sensor saw through the wall;
3. **enclosed by its wall**: a hung mirror has its wall all around it; a doorway reaches
   down to the floor, where the wall's own points end too (a passage at a corner reaches
   the wall's end, the gap under a table is no wall at all). So the region, widened by a
   margin, must lie inside the wall's measured extent. Without this test a doorway into a
   room symmetric about the wall (floor, ceiling and side walls always are) could not be
   told from a mirror;
4. **nothing transmitted**: a pane reflects and transmits, so its pulses return two echoes
   behind its plane (the phantom and the real surface); a mirror's only where the image of
   an edge splits a footprint (:func:`transmits`);
5. **a reflection**: the points behind the region, reflected across the wall's plane, land
   on the room, and the sensor's lines of sight do not contradict them: the reflection
   geometry cue of the type checks (:mod:`reflectfilter.prefilter.type_cues`) must vote
   mirror and the type checks as a whole too. Real surfaces beyond an opening reflect into
   the free space the sensor saw through, or behind a surface it saw.

A mirror standing on the floor and leaning on the wall (its top edge on it, its foot out
from it) has its region cut by the floor, as a doorway has, and images the room across its
own plane, not the wall's. Such regions are tested first (the image of the floor it stands
on continues below the floor's plane, and that part, seen through the floor, is no mirror
on the floor), each region reaching the floor taken with every crossing above it (the
image of the floor just before the mirror lies between it and the wall, so its lower part
may be a region apart): enclosed by the wall at both sides and above, down to the floor,
and with the wall's plane turned about the region's top edge by the tilt whose reflection
lands the most on the room, at least :data:`MIN_LEAN` (an opening into a room symmetric
about the wall images best across the wall itself); then tests 4–5 as for a hung mirror.

The object is a mirror whose surface has no echo: its rectangle spans, on the wall's plane,
the crossings of the rays to the points behind it whose reflection lands on the room (the
behind rule's explanation); its points behind are decided as any mirror's.

Failure cases: a mirror hung on its wall that reaches within the margin of the floor, the
ceiling or the end of its wall is taken for an opening, and so is a leaning one at a
wall's end; a mirror tilted from its wall other than about a line along the floor (turned
sideways) images the room off both planes tried, so its phantoms do not land; a leaning
mirror whose image is mostly what the sensor did not see, or another mirror, is voted
glass by the reflection geometry; a wall not among the largest planes (short, or seen at
grazing incidence) is not searched; an opening that is
enclosed by its wall (a window, a serving hatch) into a room mirror-symmetric to this one
about the wall is taken for a mirror.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.labels import ObjectType, Vote
from reflectfilter.prefilter.checks import (
    GeometryResult,
    analyze_object_type,
    reflection_checks,
)
from reflectfilter.prefilter.decision import BehindRule, behind_rule
from reflectfilter.prefilter.objects import Candidates, DetectedObject, Split, cluster
from reflectfilter.prefilter.room import IcpTarget, room_planes
from reflectfilter.prefilter.walls import MIN_WALL_SAMPLES, Wall, on_walls, room_walls
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle
from reflectfilter.spatial.outline import even_sample
from reflectfilter.spatial.voxels import voxel_centroids

#: A region must lie this far (m), or one beam spacing at its range if more, inside its
#: wall's measured extent: a doorway's region reaches down to the floor line (the rays to
#: the floor just behind the wall cross its plane a few centimetres above it, ``grow_depth``
#: × the sensor's height / range) and the wall's own points end there too, within a beam
#: spacing; a hung mirror has its wall all around it.
ENCLOSED_BY = 0.15
#: The wall around a region (m) its plane is fitted again on: wide enough for hundreds of
#: the room's points at any range, narrow enough that the wall is flat there.
WALL_AROUND = 1.0
#: A mirror's frame, if any, lies within this distance (m) of the region seen through it.
FRAME_WIDTH = 0.1
#: Points behind a wall taken into a region's tests (every k-th beyond): its shape and its
#: evidence, not every point, bound the time on a wall the sensor sees much through.
MAX_REGION_POINTS = 4000
#: Regions tested per wall, largest first: beyond the largest few, a wall full of holes is
#: no wall with a mirror but a screen or a grille.
MAX_REGIONS = 3
#: Share of the points behind a region whose pulse has a second echo behind it, above which
#: the region transmits: a mirror's images of edges split a few per cent of its pulses (the
#: echoless mirrors of the dev split: 0–2 %), a pane's reflected and transmitted parts split
#: every pulse whose two echoes lie apart.
MAX_SPLIT_SHARE = 0.1
#: Share of the points behind the region whose reflection must land on the room: a mirror
#: images the room the sensor sees, so most of its phantoms land (those that do not image
#: what the sensor's own view missed); through an opening, only what is mirror-symmetric.
MIN_LANDING_SHARE = 0.5
#: A plane of the room within this angle (°) of perpendicular to a wall is the floor (or
#: the ceiling) it meets: a room's floor meets its walls at right angles, to the degrees of
#: a RANSAC fit on centroids a few centimetres apart.
FLOOR_ANGLE = 10.0
#: Tilts (°) of a leaning mirror tried: a mirror standing on the floor with its top edge on
#: the wall leans back by arcsin(foot's distance from the wall / its height), a few degrees
#: to a few tens (beyond 45° it lies rather than leans); steps of 1° move its image 5 m
#: behind by 9 cm, within the landing tolerance (``checks.icp_inlier_distance``).
MAX_LEAN = 45.0
LEAN_STEP = 1.0
#: A leaning mirror's best tilt must be at least this (°) to be told from its wall's plane:
#: an opening into a room symmetric about the wall images best across the wall itself, and
#: within a step of it the image lies within the landing tolerance of the wall's.
MIN_LEAN = 2.0 * LEAN_STEP
#: Points behind a region its tilt is searched on: the landing share of an even sample.
LEAN_POINTS = 1000


class RoomContext:
    """What the search asks of the room of one scan: its voxel centroids (the walls' sample),
    the registration target and the behind rule. Given by Algorithm 2 when it built them,
    else built on first use: most scans without an object have no region worth a test."""

    def __init__(
        self,
        cands: Candidates,
        room: NDArray[np.bool_],
        cfg: Config,
        built: tuple[IcpTarget, BehindRule] | None = None,
    ) -> None:
        """``room``: the mask of the room's valid points over the scan."""
        self.cands, self.room, self.cfg = cands, room, cfg
        self._built = built

    @functools.cached_property
    def points(self) -> FloatArray:
        if self._built is not None:
            return self._built[0].points
        return voxel_centroids(self.cands.scan.xyz, self.cfg.checks.icp_target_voxel, self.room)

    def walls(self) -> list[Wall]:
        """The room's largest planes (:func:`walls.room_walls`), the type checks' own where
        Algorithm 2 built the target (the same points, origin and seed)."""
        if self._built is not None:
            return room_planes(self.cands.scan, self._built[0], self.cfg)
        origin = self.cands.scan.origin
        return room_walls(self.points, origin, self.cfg, np.random.default_rng(self.cfg.seed))

    def built(self) -> tuple[IcpTarget, BehindRule]:
        if self._built is None:
            c = self.cfg.checks
            target = IcpTarget(
                self.cands.scan.xyz, c.icp_target_voxel, self.room, c.icp_max_correspondence
            )
            self._built = (target, behind_rule(self.cands, target, self.cfg))
        return self._built


def find_echoless_mirrors(
    context: RoomContext, found: list[DetectedObject], claimed: NDArray[np.bool_]
) -> list[DetectedObject]:
    """The mirrors without surface echoes behind the room's walls, after the objects ``found``
    (numbered on from them; ``claimed`` is updated with their points)."""
    cands, cfg = context.cands, context.cfg
    xyz, origin = cands.scan.xyz, cands.scan.origin
    obj = cfg.objects
    walls = context.walls()
    out: list[DetectedObject] = []
    pool = np.flatnonzero(cands.claimable & ~claimed)
    # Mirrors leaning on a wall first: the image of the floor a leaning mirror stands on
    # continues below the floor's plane, and that part of it, seen through the floor, would
    # else be taken for a mirror of its own on the floor, found first (the largest plane).
    for leaning, wall in [(True, w) for w in walls] + [(False, w) for w in walls]:
        while len(found) + len(out) < obj.max_objects:
            deep = wall.plane.behind(xyz, pool, obj.grow_depth)
            if deep.size < obj.n_object or not wall.opaque(obj.grow_depth, origin):
                break
            crossings = wall.plane.ray_crossings(origin, xyz[deep])
            inside = wall.outline.contains(crossings)
            if int(inside.sum()) < obj.n_object:
                break
            mirrors = [o.rectangle for o in (*found, *out) if o.type is ObjectType.MIRROR]
            mirror = _mirror_on(
                context, wall, deep[inside], crossings[inside], pool, mirrors, walls, leaning
            )
            if mirror is None:
                break
            claimed[mirror.surface] = True
            claimed[mirror.behind] = True
            pool = np.flatnonzero(cands.claimable & ~claimed)
            out.append(replace(mirror, id=len(found) + len(out)))
    return out


def _mirror_on(
    context: RoomContext,
    wall: Wall,
    deep: NDArray[np.intp],
    crossings: FloatArray,
    pool: NDArray[np.intp],
    mirrors: list[Rectangle],
    walls: list[Wall],
    leaning: bool,
) -> DetectedObject | None:
    """The largest region of ``crossings`` on ``wall`` that is a mirror (module text, 2–5);
    ``mirrors``: those found before, which may reflect its image once more."""
    cands, cfg = context.cands, context.cfg
    scan, obj = cands.scan, cfg.objects
    origin = scan.origin
    if deep.size > MAX_REGION_POINTS:
        # An even sample: a region's extent and its evidence need its shape, not every
        # point (taken in the order of the crossings' coordinates, whatever the scan's).
        keep = np.sort(even_sample(crossings, MAX_REGION_POINTS))
        deep, crossings = deep[keep], crossings[keep]
    wide = obj.model_copy(update={"cluster_spacings": obj.grow_spacings})
    ranges = np.linalg.norm(crossings - origin, axis=1)
    labels = cluster(crossings, ranges, wide, cfg.sensor)
    sizes = np.bincount(labels)
    for c in np.argsort(-sizes, kind="stable")[:MAX_REGIONS]:
        if sizes[c] < obj.n_object:
            break
        members = labels == c
        region = Rectangle.from_points(wall.plane, crossings[members], sampled=True)
        if min(region.width, region.height) < obj.min_extent:
            continue
        margin = max(ENCLOSED_BY, float(np.median(ranges[members])) * cfg.sensor.beam_step)
        needed = max(obj.n_object, MIN_LANDING_SHARE * sizes[c])
        behind = scan.xyz[deep[members]]
        if leaning:
            # Standing on the floor, leaning on the wall: the floor cuts its region below,
            # and its image is the room reflected across its own plane.
            floor = _floor_of(wall, crossings[members], walls, margin)
            if floor is None:
                continue
            # The whole mirror above its foot: the image of the floor just before it lies
            # between its plane and the wall, so no ray there crosses the wall's plane
            # deep enough, and what is seen through its upper part may be a region apart.
            along = _lean_axes(wall.plane, floor.plane)[0]
            s = crossings @ along
            s_foot = s[members]
            members = (s >= s_foot.min() - margin) & (s <= s_foot.max() + margin)
            needed = max(obj.n_object, MIN_LANDING_SHARE * int(members.sum()))
            behind = scan.xyz[deep[members]]
            if not _enclosed_above(wall, floor, crossings[members], margin):
                continue
            target, rule = context.built()
            local = _leaning_plane(
                wall.plane,
                floor,
                crossings[members],
                behind,
                rule,
                walls,
                cfg.checks.icp_inlier_distance,
            )
            if local is None:
                continue
        else:
            if not enclosed(region, wall.extent, margin):
                continue
            target, rule = context.built()
            local = _wall_around(wall.plane, region, target.points, cfg)
        # The mirror spans the crossings of the phantoms the behind rule explains.
        explained = rule.explained(local, behind)
        if int(explained.sum()) < needed:
            continue
        crossed = local.ray_crossings(origin, behind[explained])
        rect = Rectangle.from_points(local, crossed, sampled=True)
        if min(rect.width, rect.height) < obj.min_extent:
            continue
        split = Split(rect, scan, pool, cands.measured[pool], cfg.clean)
        if transmits(cands.pulse[split.behind]):
            continue
        # The reflection geometry first: it decides most regions, without a registration.
        geo, _ = reflection_checks(scan, rect, split.behind_measured, target, cfg, mirrors)
        if not (
            isinstance(geo, GeometryResult)
            and geo.vote is Vote.MIRROR
            and geo.lands >= MIN_LANDING_SHARE
        ):
            continue
        checks = analyze_object_type(
            scan, rect, split.surface, split.behind_measured, target, cfg, mirrors
        )
        if checks.type is not ObjectType.MIRROR:
            continue
        d = rule.decide(rect, split.surface, split.behind, ObjectType.MIRROR)
        phantom, unresolved = (None, None) if d is None else (d.phantom, d.unresolved)
        return DetectedObject(
            0, ObjectType.MIRROR, rect, checks, split.surface, split.behind, phantom, unresolved
        )
    return None


def _floor_of(wall: Wall, crossings: FloatArray, walls: list[Wall], margin: float) -> Wall | None:
    """The plane of the room perpendicular to ``wall`` (:data:`FLOOR_ANGLE`) whose nearest
    crossing lies within ``margin`` of it, on either side: the floor a mirror standing on it
    cuts the region's enclosure at (the rays through its foot may cross the wall's plane
    just below the floor's line). The nearest such plane; None if none. A plane the region
    reaches deeper across is no floor under it but one through the room (a cabinet's side).
    """
    best, near = None, margin
    for other in walls:
        if abs(float(other.plane.normal @ wall.plane.normal)) > np.sin(np.deg2rad(FLOOR_ANGLE)):
            continue
        reach = abs(float(other.plane.signed_distance(crossings).min()))
        if reach <= near:
            best, near = other, reach
    return best


def _lean_axes(wall: Plane, floor: Plane) -> tuple[FloatArray, FloatArray]:
    """On ``wall``: the direction along the floor, and the one away from it (up)."""
    up = floor.normal - float(floor.normal @ wall.normal) * wall.normal
    up = up / np.linalg.norm(up)
    return np.cross(wall.normal, up), up


def _enclosed_above(wall: Wall, floor: Wall, crossings: FloatArray, margin: float) -> bool:
    """Whether the region of ``crossings``, widened by ``margin`` along the floor and above
    it, lies inside the wall's measured extent down to ``margin`` above the floor: the wall
    around a mirror standing on the floor, but under it, where the floor cuts it."""
    along, up = _lean_axes(wall.plane, floor.plane)
    height = floor.plane.signed_distance(crossings) / float(floor.plane.normal @ up)
    s = crossings @ along
    low = int(np.argmin(height))
    corner = crossings[low] - s[low] * along - height[low] * up  # s = 0 at the floor
    ring_s = np.array([s.min() - margin, s.max() + margin, s.min() - margin, s.max() + margin])
    ring_h = np.array([margin, margin, height.max() + margin, height.max() + margin])
    ring = corner + ring_s[:, None] * along + ring_h[:, None] * up
    return bool(wall.extent.contains(ring).all())


def _leaning_plane(
    wall: Plane,
    floor: Wall,
    crossings: FloatArray,
    behind: FloatArray,
    rule: BehindRule,
    walls: list[Wall],
    tolerance: float,
) -> Plane | None:
    """The plane of a mirror standing on ``floor`` and leaning on ``wall``, or None.

    Its top edge rests on the wall (where the region seen through it ends above, as the
    rays there cross the mirror and the wall at once) and its foot stands out from the
    wall: its plane is the wall's turned about that edge, away from the floor. Its image
    is the room reflected across its own plane, not the wall's: the tilt taken is the one
    whose reflection lands most points ``behind`` on the room (:meth:`BehindRule.explained`)
    or on one of its ``walls`` within ``tolerance`` (:func:`walls.on_walls`), kept if at
    least :data:`MIN_LEAN` and if the wall's own plane lands less than
    :data:`MIN_LANDING_SHARE` on the room the sensor saw (there the region is a hung mirror
    or an opening).
    """
    _, up = _lean_axes(wall, floor.plane)
    top = crossings[int(np.argmax(crossings @ up))]
    sample = behind[even_sample(behind, LEAN_POINTS)]
    # Across the wall's own plane a leaning mirror's image misses the room (turned by
    # twice its tilt, it lies decimetres off a few metres behind); an opening into a room
    # symmetric about the wall lands there, and nearly as well turned by a few degrees.
    if rule.explained(wall, sample).mean() >= MIN_LANDING_SHARE:
        return None
    tilts = np.deg2rad(np.arange(0.0, MAX_LEAN + 0.5 * LEAN_STEP, LEAN_STEP))
    normals = [np.cos(tilt) * wall.normal + np.sin(tilt) * up for tilt in tilts]
    planes = [Plane(normal, -float(normal @ top)) for normal in normals]
    # Also where the image lies on the room's planes where the sensor did not look: a
    # mirror tilted back images the foot of the wall behind the sensor, which it never saw
    # (a Hokuyo sees 30° down at most), and a tilt too far moves that image onto what it
    # saw. Each image point on its own: the images across every tilt asked at once.
    images = np.concatenate([plane.reflect(sample) for plane in planes])
    tol = np.full(images.shape[0], tolerance)
    on_room = on_walls(images, tol, walls).reshape(tilts.size, sample.shape[0])
    landed = np.empty(tilts.size)
    for k, plane in enumerate(planes):  # a few tens of planes, each over the whole sample
        landed[k] = (rule.explained(plane, sample) | on_room[k]).mean()
    best = int(np.argmax(landed))
    if np.rad2deg(tilts[best]) < MIN_LEAN or landed[best] < MIN_LANDING_SHARE:
        return None
    return planes[best]


def _wall_around(plane: Plane, region: Rectangle, room: FloatArray, cfg: Config) -> Plane:
    """The wall's plane fitted again on the room's points on it around ``region``.

    A mirror hangs flat on its wall, and the wall right around it places it better than a
    plane over the whole room (a wall is not flat over metres). Refitted on the points
    within ``objects.refine_distance`` of the first fit, as identifyObjects places its
    planes: a door leaf a few centimetres proud of the wall then drops out. A frame
    around the mirror, as proud, is left out with the ring of ``FRAME_WIDTH`` around it.
    """
    near = np.flatnonzero(np.abs(plane.signed_distance(room)) <= cfg.clean.plane_distance)
    foot = plane.project(room[near])
    near = near[region.contains(foot, WALL_AROUND) & ~region.contains(foot, FRAME_WIDTH)]
    if near.size < MIN_WALL_SAMPLES:
        return plane
    points = room[near]
    local = Plane.fit(points)
    close = np.abs(local.signed_distance(points)) <= cfg.objects.refine_distance
    if int(close.sum()) >= MIN_WALL_SAMPLES:
        local = Plane.fit(points[close])
    return local.facing(region.centre + plane.normal)


def transmits(pulse: NDArray[np.int64]) -> bool:
    """Whether more than :data:`MAX_SPLIT_SHARE` of the points behind a region (their pulse
    ids ``pulse``) share their pulse with another point behind it.

    A mirror transmits nothing: a pulse through it returns one echo behind it, or two where
    the image of an edge splits its footprint. A pane both reflects and transmits, so one
    pulse returns two echoes behind its plane, the phantom and the real surface beyond.

    >>> transmits(np.array([1, 2, 3, 4, 5, 6])), transmits(np.array([1, 1, 2, 2, 3, 4]))
    (False, True)
    """
    if pulse.size == 0:
        return False
    ids, counts = np.unique(pulse, return_counts=True)
    return float(np.isin(pulse, ids[counts >= 2]).mean()) > MAX_SPLIT_SHARE


def enclosed(region: Rectangle, extent: Rectangle, margin: float) -> bool:
    """Whether ``region``, widened by ``margin``, lies inside the wall's measured ``extent``
    (both on the wall's plane): a region seen through the wall with the wall all around it.

    >>> up, along = np.array([0.0, 0, 1]), np.array([0, 1.0, 0])
    >>> plane, axes = Plane(np.array([-1.0, 0, 0]), 3.0), np.array([along, up])  # x = 3
    >>> wall = Rectangle(plane, np.array([3.0, 0, 1.25]), axes, np.array([2.0, 1.25]))
    >>> door = Rectangle(plane, np.array([3.0, 0, 1.02]), axes, np.array([0.45, 1.0]))
    >>> hung = Rectangle(plane, np.array([3.0, 0, 1.2]), axes, np.array([0.4, 0.5]))
    >>> enclosed(door, wall, 0.15), enclosed(hung, wall, 0.15)
    (False, True)
    """
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    ring = region.centre + (signs * (region.half + margin)) @ region.axes
    return bool(extent.contains(ring).all())
