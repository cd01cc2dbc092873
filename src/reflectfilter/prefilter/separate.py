"""separateObject (Algorithm 2): find objects one by one while affected points remain.

    while n_affected ≥ n_object:
        o ← identifyObjects(P5)                  (objects.identify_objects, once per scan)
        m_objectType ← analyzeObjectType(P5, o)  (checks.analyze_object_type)
        mask(P5)                                 (the object's points leave the pool)

identifyObjects finds every plane candidate of the scan at once, largest first; the loop
takes them in that order. For each: the points on it and in its vision cone among the
points not yet claimed, the type checks, for a growing type the plane measured and the
extent grown over its phantoms (:mod:`reflectfilter.prefilter.extent`), and the decision
behind the plane (:mod:`reflectfilter.prefilter.decision`). Each object's affected points
leave the affected set, so the loop ends, and points claimed by one object are not claimed
again; several objects per scan are found. Then, with ``objects.echoless_mirrors``, the
mirrors that gave no surface echo at all are looked for behind the room's walls
(:mod:`reflectfilter.prefilter.echoless_mirrors`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CleanConfig, Config
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.checks import TypeChecks, analyze_object_type
from reflectfilter.prefilter.decision import BehindRule, behind_rule
from reflectfilter.prefilter.echoless_mirrors import RoomContext, find_echoless_mirrors
from reflectfilter.prefilter.extent import refine_mirror_plane, refine_on_surfaces
from reflectfilter.prefilter.objects import Candidates, DetectedObject, Split, identify_objects
from reflectfilter.prefilter.room import IcpTarget, room_planes
from reflectfilter.prefilter.timing import Timer
from reflectfilter.prefilter.type_cues import registered_plane
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle
from reflectfilter.spatial.outline import even_sample


def separate_objects(cands: Candidates, cfg: Config, timer: Timer) -> list[DetectedObject]:
    """Algorithm 2 over the candidates of one scan; the objects found, numbered in order."""
    scan, surface = cands.scan, cands.surface
    xyz = scan.xyz
    with timer.stage("identify_objects"):
        rng = np.random.default_rng(cfg.seed)
        planes = identify_objects(
            xyz[surface], cands.ranges[surface], scan.origin, cfg.objects, cfg.sensor, rng
        )
    # The room: what the registration and the landing tests compare phantoms with.
    room = cands.measured & ~cands.affected
    room[surface] = False
    echoless = cfg.objects.echoless_mirrors
    if not planes:
        if not echoless:
            return []
        with timer.stage("echoless_mirrors"):
            context = RoomContext(cands, room, cfg)
            return find_echoless_mirrors(context, [], np.zeros(len(scan), np.bool_))
    with timer.stage("separate_objects"):
        target = IcpTarget(
            xyz, cfg.checks.icp_target_voxel, room, cfg.checks.icp_max_correspondence
        )
        rule = behind_rule(cands, target, cfg)
        claimed = np.zeros(len(scan), np.bool_)
        affected = cands.affected.copy()
        found: list[DetectedObject] = []
        taken: list[DetectedObject] = []  # glass objects a pane found before was seen through
        for cand in planes:
            # Algorithm 2 ends when fewer than n_object affected points remain; a pane in
            # front of a glass object found before may still claim that one's points.
            spent = int(affected.sum()) < cfg.objects.n_object
            if spent and not any(o.type is ObjectType.GLASS for o in found):
                break
            pool = np.flatnonzero(cands.claimable & ~claimed)
            split = Split(cand.rectangle, scan, pool, cands.measured[pool], cfg.clean)
            seen: list[DetectedObject] = []
            if spent or not affected[split.behind].any():
                seen = _behind_the_plane(cand.rectangle, cands, found, cfg)
                if not seen:
                    continue
            seeds = xyz[surface[cand.inliers]]
            obj = _take(cand.rectangle, seeds, seen, pool, cands, found, target, rule, cfg)
            if obj is None:
                continue
            taken.extend(seen)
            claimed[obj.surface] = True
            claimed[obj.behind] = True
            affected[obj.behind] = False
            found.append(obj)
        found.extend(_panes_on_room_planes(cands, found, taken, claimed, target, rule, cfg))
        found.extend(rule.further_panes(found, claimed))
    if echoless:
        with timer.stage("echoless_mirrors"):
            context = RoomContext(cands, room, cfg, (target, rule))
            found.extend(find_echoless_mirrors(context, found, claimed))
    return found


def _take(
    rect: Rectangle,
    seeds: FloatArray,
    seen: list[DetectedObject],
    pool: NDArray[np.intp],
    cands: Candidates,
    found: list[DetectedObject],
    target: IcpTarget,
    rule: BehindRule,
    cfg: Config,
) -> DetectedObject | None:
    """The object on a candidate plane among the points ``pool`` not yet claimed: its type
    checked, its extent grown, its points behind decided; None where it is a pane in front
    of the glass objects ``seen`` (:func:`_behind_the_plane`) that transmits to none."""
    scan = cands.scan
    xyz = scan.xyz
    if seen:
        pool = np.union1d(pool, np.concatenate([_points(o) for o in seen]))
        rect = _measured_by_image(rect, seeds, seen, xyz, target, cfg, rule)
    measured = cands.measured[pool]
    split = Split(rect, scan, pool, measured, cfg.clean)
    mirrors = [o.rectangle for o in found if o.type is ObjectType.MIRROR]
    checks = analyze_object_type(
        scan, rect, split.surface, split.behind_measured, target, cfg, mirrors
    )
    if rule.grows(checks.type):
        rect = _grow(rect, cands, pool, seeds, checks, target, cfg, rule)
        split = Split(rect, scan, pool, measured, cfg.clean)
    if seen:
        if not any(rule.transmits_to(rect, o) for o in seen):
            return None
        # A surface seen through it, real, with its phantoms behind: it transmits and
        # reflects, which a mirror does not (it transmits nothing), whatever the checks of
        # its few echoes and the image behind them voted.
        checks = replace(checks, type=ObjectType.GLASS)
    if checks.type is ObjectType.MIRROR and rule.on_a_wall(rect):
        split = Split(rect, scan, pool, measured, mirror_band(cfg.clean))
    obj_surface = rule.pane_surface(split.surface, split.behind, checks.type)
    d = rule.decide(rect, obj_surface, split.behind, checks.type)
    phantom, unresolved = (None, None) if d is None else (d.phantom, d.unresolved)
    return DetectedObject(
        len(found), checks.type, rect, checks, obj_surface, split.behind, phantom, unresolved
    )


def _panes_on_room_planes(
    cands: Candidates,
    found: list[DetectedObject],
    taken: list[DetectedObject],
    claimed: NDArray[np.bool_],
    target: IcpTarget,
    rule: BehindRule,
    cfg: Config,
) -> list[DetectedObject]:
    """Tinted panes with too few echoes of their own for a candidate, found on the planes of
    the room in front of the glass objects seen through them.

    A pane that reflects a fifth to a third sends its own echo back only at its specular
    spot, a few dozen centimetres at the foot of the sensor's perpendicular, and there only
    when that foot lies on the pane and in the sensor's view; seen obliquely everywhere it
    gives none (dev split, reflective glass: seeds 16, 25, 34 with 0–128 echoes of their
    panes). The wall seen through it is found all the same, typed glass, with the pane's
    phantoms behind it (:func:`_behind_the_plane`). The pane stands in a frame in its own
    plane (mullions, a sill, a bulkhead, the jambs), which the room's plane fit takes
    among the room's largest planes (:func:`walls.room_walls`; mostly a cut through the
    room, more seen through than solid, but a sill and a bulkhead can outweigh a low pane:
    the plane is not asked to be either). Each such plane that a glass object not yet taken
    by a pane lies behind is a candidate pane over the crossings of the rays to that
    object's points, on the plane moved to the glass (:func:`_glass_behind_its_frame`),
    tested as a spot candidate is (:func:`_take`): kept only where the object seen through
    it is a real surface with the pane's phantoms behind it. Fails where the frame is not
    among the room's largest planes (a pane floor to ceiling between thin mullions).
    """
    if not found or not (cfg.behind.per_point and cfg.behind.seen_through_share <= 1.0):
        return []
    scan = cands.scan
    xyz, origin = scan.xyz, scan.origin
    depth = cfg.clean.behind_distance
    out: list[DetectedObject] = []
    for wall in room_planes(scan, target, cfg):
        done = taken + out
        current = found + out
        rect = Rectangle(wall.plane, wall.outline.centre, wall.outline.axes, wall.outline.half)
        seen = [
            o for o in _behind_the_plane(rect, cands, current, cfg) if not any(o is t for t in done)
        ]
        if not seen:
            continue
        # The rays to its echoes and to the phantoms behind them all passed the pane.
        echoes = np.concatenate([wall.plane.behind(xyz, _points(o), depth) for o in seen])
        crossings = wall.plane.ray_crossings(origin, xyz[echoes])
        if crossings.shape[0] < cfg.objects.n_object:
            continue
        plane = _glass_behind_its_frame(wall.plane, xyz[echoes], target, cfg)
        if not _explains_more(plane, seen, xyz, rule):
            continue
        crossings = plane.ray_crossings(origin, xyz[echoes])
        # No extent test: what is seen through it passed identifyObjects' own, and the
        # rays to it cross a pane nearer the sensor over a smaller patch.
        start = Rectangle.from_points(plane, crossings, sampled=True)
        pool = np.flatnonzero(cands.claimable & ~claimed)
        obj = _take(start, crossings, seen, pool, cands, current, target, rule, cfg)
        if obj is None:
            continue
        claimed[obj.surface] = True
        claimed[obj.behind] = True
        out.append(obj)
        taken = taken + seen
    return out


#: At most this many phantoms of its own (landing across its plane only) an object seen
#: through a pane may show per phantom of the pane (landing across the pane's only): an
#: opaque wall makes none; a few landings by coincidence are allowed.
OWN_PHANTOMS = 0.1


def _explains_more(
    plane: Plane, seen: list[DetectedObject], xyz: FloatArray, rule: BehindRule
) -> bool:
    """Whether the points behind the objects ``seen`` are the images across ``plane`` rather
    than across their own planes.

    Phantoms are images across the plane that made them. Behind the wall seen through a
    tinted pane they land across the pane and none across the wall (it reflects nothing).
    Behind a pane found on its own echoes, some land across it only: it reflects, it is a
    pane itself, and a room plane before it (through furniture before a glass front) is not
    the pane it is seen through. Points that land across both (the floor continued through
    a vertical pane lands across any vertical plane) say nothing.
    """
    for o in seen:
        pts = xyz[o.behind[even_sample(xyz[o.behind], FRAME_POINTS)]]
        across = rule.explained(plane, pts)
        own = rule.explained(o.rectangle.plane, pts)
        if (own & ~across).sum() > OWN_PHANTOMS * (across & ~own).sum():
            return False
    return True


def _points(obj: DetectedObject) -> NDArray[np.intp]:
    out: NDArray[np.intp] = np.concatenate([obj.surface, obj.behind])
    return out


def _behind_the_plane(
    rect: Rectangle, cands: Candidates, found: list[DetectedObject], cfg: Config
) -> list[DetectedObject]:
    """The glass objects found before a candidate pane that may be surfaces seen through it:
    at least ``behind.seen_through_share`` of their echoes behind its plane.

    A pane that reflects and transmits splits a pulse: the transmitted part returns the
    surface behind the pane (the wall beyond a tinted partition), the reflected part a
    phantom farther on. The pane's own echo comes back only where the pane sends light
    straight back (its specular spot, a few dozen centimetres about the foot of the sensor's
    perpendicular), so the wall seen through it, with far more echoes, is the larger
    candidate: it is found first, typed glass (its phantoms, reflected across the wall,
    explain nothing), and claims every point behind the pane. The pane's own candidate
    then has nothing left behind it (nor, when the wall claimed most affected points, does
    Algorithm 2 go on to it). Such an object's points are offered to the pane again; it
    keeps them only if, on the plane its phantoms measure (:func:`_measured_by_image`) and
    grown over them, the object is a real surface seen through it with the pane's phantoms
    behind it (:meth:`BehindRule.transmits_to`), and :meth:`PerPointRule.merge_seen_through`
    then makes the two one. Only with the per-point rule, which merges. A pane with too few
    echoes of its own for a candidate (seen obliquely everywhere; dev split, reflective
    glass: seeds 16 and 25), or whose spot's plane is turned by more than the registration
    may correct (seed 34: 13°, the spot cut off by a sill), is looked for on the
    room's planes after (:func:`_panes_on_room_planes`). Fails where the phantoms image
    mostly what the sensor's own view missed (seed 46: the wall behind the sensor, of
    which it saw little; across the true plane a third of them are contradicted, a third
    undecided).
    """
    share = cfg.behind.seen_through_share
    if not (cfg.behind.per_point and share <= 1.0):
        return []
    xyz = cands.scan.xyz
    depth = cfg.clean.behind_distance
    return [
        o
        for o in found
        if o.type is ObjectType.GLASS
        and o.surface.size
        and rect.plane.behind(xyz, o.surface, depth).size >= share * o.surface.size
    ]


#: How far (m) a pane may lie behind or before the face of the frame it stands in: the
#: mullions, sill and bulkhead of a partition stand proud of its glass by a few centimetres.
FRAME_DEPTH = 0.08
#: Steps (m) of that search: the image moves by twice the step, a fraction of the room's
#: voxels (``checks.icp_target_voxel``, 5 cm).
FRAME_STEP = 0.01
#: Points behind the pane whose image places it (an even sample).
FRAME_POINTS = 500


def _glass_behind_its_frame(
    plane: Plane, behind: FloatArray, target: IcpTarget, cfg: Config
) -> Plane:
    """The frame's plane moved along its normal to where the glass in it lies: where the
    image of the points ``behind`` (across the plane) lies nearest the room.

    The room's plane fit places a partition's plane on the faces of its frame, a few
    centimetres proud of the glass, and the phantoms reflected across it land twice as far
    off their sources. Moving the plane along its normal moves their image along it by
    twice as much: the offset whose image lies nearest the room's points (the mean
    distance, each cut at the landing distance) is the pane's. Only along the normal, which
    the frame's plane, fitted over metres, fixes well; what the glass lets through (the
    floor, ceiling and walls continued through it) lands the same at every offset.
    """
    if behind.shape[0] == 0:
        return plane
    sample = behind[even_sample(behind, FRAME_POINTS)]
    cut = cfg.behind.land_distance
    offsets = np.arange(-FRAME_DEPTH, FRAME_DEPTH + 0.5 * FRAME_STEP, FRAME_STEP)
    d0 = plane.as_tuple()[3]
    scores = [
        float(
            np.minimum(
                target.nearest_distance(Plane(plane.normal, d0 + k).reflect(sample), cut), cut
            ).mean()
        )
        for k in offsets
    ]
    return Plane(plane.normal, d0 + float(offsets[int(np.argmin(scores))]))


def _measured_by_image(
    rect: Rectangle,
    seeds: FloatArray,
    seen: list[DetectedObject],
    xyz: FloatArray,
    target: IcpTarget,
    cfg: Config,
    rule: BehindRule,
) -> Rectangle:
    """The candidate pane on the plane its phantoms measure, through its own echoes' centre.

    A pane's own echoes are its specular spot, a few dozen centimetres across: 2 cm of
    range noise over 0.3 m turns the plane fitted to them by degrees (dev split: 7°, 13°),
    and its phantoms, metres behind it, reflected across a plane so turned land nowhere. The
    points behind the surfaces seen through it are those phantoms, an image of the room:
    their registration onto the room measures how the pane is turned
    (:func:`type_cues.registered_plane`, within ``checks.cue_plane_max_angle_deg``); where
    it passes the spot fixes far better. Kept only where more of those points, reflected
    across it, land on the room than across the fitted plane (``rule.explained``): a
    registration can settle on a wrong turn (dev split, seed 20: 7°, where the fit was right).
    """
    behind = xyz[np.concatenate([o.behind for o in seen])]
    plane = registered_plane(
        rect.plane, rect.centre, behind, target.register_on_surfaces, cfg.checks
    )
    if plane is None:
        return rect
    if np.count_nonzero(rule.explained(plane, behind)) <= np.count_nonzero(
        rule.explained(rect.plane, behind)
    ):
        return rect
    return Rectangle.from_points(plane, seeds, sampled=True)


def mirror_band(clean: CleanConfig) -> CleanConfig:
    """The bands of a mirror standing against a wall of the room, decided point by point:
    everything beyond its surface band is behind it. A phantom lies as far behind a mirror
    as what it images stands in front (a cabinet 10 cm before it); the margin
    ``behind_distance`` leaves is for the wall a leaning mirror stands against, which the
    room's walls tell there (``BehindRule.beside``). Behind glass it keeps the QT64's echoes
    of the pane, spread up to 9 cm behind its plane, and of a mirror on no wall the rule
    cannot tell the wall.

    >>> mirror_band(CleanConfig()).behind_distance == CleanConfig().plane_distance
    True
    """
    return clean.model_copy(update={"behind_distance": clean.plane_distance})


def _grow(
    rect: Rectangle,
    cands: Candidates,
    pool: NDArray[np.intp],
    seeds: FloatArray,
    checks: TypeChecks,
    target: IcpTarget,
    cfg: Config,
    rule: BehindRule,
) -> Rectangle:
    """An object's rectangle on its measured plane, grown over its single-echo phantoms.

    Most of a mirror's phantoms come without a surface echo in their pulse. A point deep
    behind the plane that the rule explains as a phantom is such a phantom; its ray crosses
    the plane where the mirror is. Isolated (outlier-dropped) points count too: a phantom
    of a far, sparsely seen surface is isolated but still evidence.
    """
    xyz, origin = cands.scan.xyz, cands.scan.origin
    depth = cfg.objects.grow_depth
    plane = refine_mirror_plane(rect, checks, cfg)
    if cfg.checks.refine_on_surfaces and checks.type is ObjectType.MIRROR:
        # A mirror only: through glass most of what lies behind is real, and a registration
        # of the few phantoms would tilt the pane's own plane away from its surface echoes.
        deep = xyz[plane.behind(xyz, pool, depth)]
        plane = refine_on_surfaces(plane, rect.centre, deep, target, cfg)
    rect = Rectangle.from_points(plane, seeds, sampled=True)
    if not cfg.objects.grow:
        return rect
    deep = xyz[plane.behind(xyz, pool, depth)]
    crossings = plane.ray_crossings(origin, deep)
    if checks.type is not ObjectType.MIRROR:
        return rule.grow(rect, seeds, crossings, lambda ask: rule.explained(plane, deep[ask]))
    # Beside a mirror leaning on its wall, the wall's foot and the floor before it lie behind
    # its plane, and their reflections land on themselves continued: no phantoms to follow.
    beside = rule.beside(rect, deep)
    return rule.grow(
        rect, seeds, crossings, lambda ask: rule.explained(plane, deep[ask]) & ~beside[ask]
    )
