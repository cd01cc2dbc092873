"""The decision behind a detected plane: which of the points behind it are phantoms.

Algorithm 2 asks one :class:`BehindRule` four things about each object it finds: whether the
object's extent grows over its phantoms, which points behind the plane explain it (and how
far the growth goes), which points on the plane are the pane, and, per point behind the
plane, phantom or real. Two rules answer, chosen by ``behind.per_point``:

- :class:`PaperRule`, the paper's (Sec. III): every point behind an object takes the
  object's type; a mirror grows over the phantoms whose reflection lands on the room;
- :class:`PerPointRule`: each point behind the plane is decided on its own evidence
  (:mod:`reflectfilter.prefilter.behind`), since real glass both transmits and reflects.
  A glass pane then grows over its phantoms too, bright single echoes on the plane are
  frames rather than pane, and further panes of one front are found beyond its pillars.

A new rule implements the same four questions and :meth:`BehindRule.further_panes`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.behind import (
    BehindDecision,
    SightLines,
    decide_from_evidence,
    point_evidence,
)
from reflectfilter.prefilter.checks import analyze_object_type
from reflectfilter.prefilter.evidence_cache import EvidenceCache, PointEvidence
from reflectfilter.prefilter.extent import (
    Keep,
    LazyKeep,
    grow_extent,
    grow_until_stable,
    joinable_near,
)
from reflectfilter.prefilter.glass_evidence import ground_of, lands_on_room
from reflectfilter.prefilter.objects import Candidates, DetectedObject, Split, cluster
from reflectfilter.prefilter.opaque import through_the_mirror
from reflectfilter.prefilter.pane_echoes import pane_echoes
from reflectfilter.prefilter.pulse_cues import alone_behind, last_after_nearer, nearer_echo
from reflectfilter.prefilter.room import IcpTarget, room_planes, room_sight
from reflectfilter.prefilter.walls import beside_on_its_wall, stands_against_a_wall
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle


class BehindRule(Protocol):
    """What Algorithm 2 asks about the points of one object; see the module text."""

    def grows(self, kind: ObjectType) -> bool:
        """Whether an object of this type grows over its phantoms."""
        ...

    def explained(self, plane: Plane, deep: FloatArray) -> NDArray[np.bool_]:
        """Which points deep behind the plane are phantoms the growth may follow."""
        ...

    def beside(self, rect: Rectangle, points: FloatArray) -> NDArray[np.bool_]:
        """Which points behind a mirror are the room seen beside it, no phantoms."""
        ...

    def on_a_wall(self, rect: Rectangle) -> bool:
        """Whether the rule tells the room beside a mirror on this rectangle: it stands
        against a wall of the room."""
        ...

    def grow(
        self, rect: Rectangle, seeds: FloatArray, crossings: FloatArray, keep: Keep | None = None
    ) -> Rectangle:
        """The rectangle grown from its ``seeds`` over the phantoms' ``crossings`` (those
        that ``keep`` keeps, if given: it is asked only about crossings near enough)."""
        ...

    def pane_surface(
        self, on_plane: NDArray[np.intp], behind: NDArray[np.intp], kind: ObjectType
    ) -> NDArray[np.intp]:
        """The points on the plane that are the object's surface."""
        ...

    def decide(
        self, rect: Rectangle, surface: NDArray[np.intp], behind: NDArray[np.intp], kind: ObjectType
    ) -> BehindDecision | None:
        """Per point behind the plane, a phantom or not, or unresolved; None: all take the
        object's type."""
        ...

    def transmits_to(self, rect: Rectangle, obj: DetectedObject) -> bool:
        """Whether the found object ``obj`` is a real surface seen through the pane ``rect``
        with its phantoms behind, which :meth:`further_panes` then merges into it."""
        ...

    def further_panes(
        self, found: list[DetectedObject], claimed: NDArray[np.bool_]
    ) -> list[DetectedObject]:
        """Objects on the planes of those found that the loop over candidates did not find
        (``claimed`` is updated with their points). A rule may also merge, in place, a found
        object that is a surface seen through another into that one
        (:meth:`PerPointRule.merge_seen_through`)."""
        ...


#: Points behind a candidate pane that its pre-screen decides at most (with 512 decided, a
#: share below 0.41 rejects it).
SCREEN_POINTS = 512
#: The chance a pane of phantom share one half or more is rejected by the pre-screen.
SCREEN_RISK = 1e-4


def share_margin(n: int, risk: float = SCREEN_RISK) -> float:
    """How far below the true share that of ``n`` points drawn without replacement lies with
    a chance of at most ``risk``: sqrt(ln(1/risk) / 2n) (Hoeffding's bound, which holds for
    drawing without replacement too). Infinite without points.

    >>> round(share_margin(512), 4), share_margin(0)
    (0.0948, inf)
    """
    if n <= 0:
        return float("inf")
    return float(np.sqrt(np.log(1.0 / risk) / (2.0 * n)))


def screen_sample(xyz: FloatArray, intensity: NDArray[np.float32], n: int) -> NDArray[np.intp]:
    """The indices (ascending) of up to ``n`` of the points, as good as drawn at random and
    the same whatever the points' order: those whose coordinates hash lowest (ties, the
    same coordinates, by intensity).

    >>> xyz = np.random.default_rng(0).normal(size=(100, 3))
    >>> i = np.ones(100, np.float32)
    >>> a = xyz[screen_sample(xyz, i, 10)]
    >>> b = xyz[::-1][screen_sample(xyz[::-1], i, 10)]
    >>> len(a), sorted(map(tuple, a)) == sorted(map(tuple, b))
    (10, True)
    """
    m = xyz.shape[0]
    if m <= n:
        return np.arange(m)
    bits = np.ascontiguousarray(xyz, np.float64).view(np.uint64)
    h = bits[:, 0] * np.uint64(0x9E3779B97F4A7C15)
    h ^= bits[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)
    h ^= bits[:, 2] * np.uint64(0x165667B19E3779F9)
    # SplitMix64's finaliser: every input bit reaches every output bit.
    h ^= h >> np.uint64(30)
    h *= np.uint64(0xBF58476D1CE4E5B9)
    h ^= h >> np.uint64(27)
    h *= np.uint64(0x94D049BB133111EB)
    h ^= h >> np.uint64(31)
    out: NDArray[np.intp] = np.sort(np.lexsort((intensity, h))[:n])
    return out


def behind_rule(cands: Candidates, target: IcpTarget, cfg: Config) -> BehindRule:
    """The rule the configuration chooses."""
    if cfg.behind.per_point:
        return PerPointRule(cands, target, cfg)
    return PaperRule(cands, target, cfg)


class PaperRule:
    """Every point behind an object takes its type; a mirror grows over the phantoms whose
    reflection lands within ``icp_inlier_distance`` of the room."""

    def __init__(self, cands: Candidates, target: IcpTarget, cfg: Config) -> None:
        self.cands, self.target, self.cfg = cands, target, cfg

    def grows(self, kind: ObjectType) -> bool:
        return kind is ObjectType.MIRROR

    def explained(self, plane: Plane, deep: FloatArray) -> NDArray[np.bool_]:
        inlier = self.cfg.checks.icp_inlier_distance
        near: NDArray[np.bool_] = (
            self.target.nearest_distance(plane.reflect(deep), inlier) <= inlier
        )
        return near

    def beside(self, rect: Rectangle, points: FloatArray) -> NDArray[np.bool_]:
        return np.zeros(points.shape[0], np.bool_)  # the paper's: every point takes the type

    def on_a_wall(self, rect: Rectangle) -> bool:
        return False

    def grow(
        self, rect: Rectangle, seeds: FloatArray, crossings: FloatArray, keep: Keep | None = None
    ) -> Rectangle:
        cfg = self.cfg
        near = joinable_near(rect, crossings, cfg.objects)
        if keep is not None:
            near = LazyKeep(crossings.shape[0], keep).among(near)
        origin = self.cands.scan.origin
        return grow_extent(rect, seeds, crossings, origin, cfg.objects, cfg.sensor, near)

    def pane_surface(
        self, on_plane: NDArray[np.intp], behind: NDArray[np.intp], kind: ObjectType
    ) -> NDArray[np.intp]:
        return on_plane

    def decide(
        self, rect: Rectangle, surface: NDArray[np.intp], behind: NDArray[np.intp], kind: ObjectType
    ) -> BehindDecision | None:
        return None

    def transmits_to(self, rect: Rectangle, obj: DetectedObject) -> bool:
        return False  # every point behind takes the type: nothing is merged

    def further_panes(
        self, found: list[DetectedObject], claimed: NDArray[np.bool_]
    ) -> list[DetectedObject]:
        return []


class PerPointRule:
    """Each point behind a plane decided on its own evidence; see the module text.

    The scan's returns by direction are gathered on the first decision, once per scan; each
    point's own evidence behind a plane is kept for the next decision on that plane
    (:class:`~reflectfilter.prefilter.evidence_cache.EvidenceCache`).
    """

    def __init__(self, cands: Candidates, target: IcpTarget, cfg: Config) -> None:
        self.cands, self.target, self.cfg = cands, target, cfg
        self._sight: SightLines | None = None
        self._nearer: NDArray[np.intp] | None = None
        self._evidence = EvidenceCache()

    def grows(self, kind: ObjectType) -> bool:
        # Real glass reflects: its phantoms mark where it is, as a mirror's do.
        return kind is not ObjectType.UNRESOLVED

    def explained(self, plane: Plane, deep: FloatArray) -> NDArray[np.bool_]:
        """Landing judged at the room's beam spacing (:func:`glass_evidence.lands_on_room`)."""
        cfg = self.cfg
        return lands_on_room(
            plane, self.cands.scan.origin, deep, self.target, cfg.behind, cfg.sensor
        )

    def grow(
        self, rect: Rectangle, seeds: FloatArray, crossings: FloatArray, keep: Keep | None = None
    ) -> Rectangle:
        return grow_until_stable(rect, seeds, crossings, self.cands.scan.origin, self.cfg, keep)

    def pane_surface(
        self, on_plane: NDArray[np.intp], behind: NDArray[np.intp], kind: ObjectType
    ) -> NDArray[np.intp]:
        """The points on the plane that are the pane, not an opaque part of the front
        (:func:`reflectfilter.prefilter.pane_echoes.pane_echoes`)."""
        if kind is ObjectType.UNRESOLVED:
            return on_plane
        return pane_echoes(on_plane, behind, self.cands, self.cfg)

    def decide(
        self, rect: Rectangle, surface: NDArray[np.intp], behind: NDArray[np.intp], kind: ObjectType
    ) -> BehindDecision | None:
        if kind is ObjectType.UNRESOLVED:
            return None
        return self.decision(rect, behind, kind)

    def decision(
        self, rect: Rectangle, behind: NDArray[np.intp], kind: ObjectType
    ) -> BehindDecision:
        """The evidence and the decision for the points ``behind`` the rectangle's plane."""
        scan, cfg = self.cands.scan, self.cfg
        if self._sight is None:
            self._sight = SightLines(
                scan.xyz, scan.intensity, scan.origin, cfg.sensor, select=self.cands.measured
            )
        alone = beside = through = None
        if kind is ObjectType.MIRROR:
            beside = self.beside(rect, scan.xyz[behind])
            margin = cfg.clean.vision_cone_margin
            step = cfg.sensor.beam_step
            through = through_the_mirror(rect, scan.xyz[behind], scan.origin, step, margin)
        if kind is ObjectType.GLASS and cfg.sensor.max_echoes >= cfg.behind.alone_min_echoes:
            # The sensor reports a pulse's nearest echoes: the pane's own, the transmitted
            # and the reflected part all fit (see ``behind.transmitted_evidence``).
            depth = cfg.clean.behind_distance
            alone = alone_behind(rect.plane, scan.xyz, self.cands.pulse, behind, depth)
        last = ground = None
        if kind is ObjectType.GLASS:
            if self._nearer is None:
                self._nearer = nearer_echo(scan.xyz, scan.origin, self.cands.pulse)
            depth = cfg.clean.behind_distance
            last = last_after_nearer(rect.plane, scan.xyz, self._nearer, behind, depth)
        sight, room = self._sight, room_sight(scan, self.target)

        def evidence(idx: NDArray[np.intp]) -> PointEvidence:
            return point_evidence(
                rect.plane,
                scan.origin,
                scan.xyz[idx],
                scan.intensity[idx],
                self.target,
                sight,
                cfg.behind,
                cfg.sensor,
                kind,
                kind is ObjectType.GLASS,  # the type test's geometry: the room's sight given
                room,
                cfg.checks,
                lambda: room_planes(scan, self.target, cfg),
            )

        # Each point's own evidence on this plane is asked once (see ``evidence_cache``).
        ev = self._evidence.evidence(rect.plane, kind, behind, evidence)
        if kind is ObjectType.GLASS:
            xyz = scan.xyz[behind]
            ground = ground_of(xyz, room.origin, ev.lands, ev.floor, last, cfg.behind, cfg.sensor)
        pulse = self.cands.pulse[behind]
        return decide_from_evidence(ev, pulse, cfg.behind, kind, alone, beside, ground, through)

    def beside(self, rect: Rectangle, points: FloatArray) -> NDArray[np.bool_]:
        """Which points behind a mirror are the room seen beside it
        (:func:`walls.beside_on_its_wall`)."""
        cfg, scan = self.cfg, self.cands.scan
        walls = room_planes(scan, self.target, cfg)
        return beside_on_its_wall(rect, points, walls, cfg.clean.plane_distance, scan.origin)

    def on_a_wall(self, rect: Rectangle) -> bool:
        walls = room_planes(self.cands.scan, self.target, self.cfg)
        return stands_against_a_wall(rect, walls, self.cfg.clean.plane_distance)

    def further_panes(
        self, found: list[DetectedObject], claimed: NDArray[np.bool_]
    ) -> list[DetectedObject]:
        """Further panes on the plane of a found object: a glass front of several panes.

        Between the panes of one front stand pillars and frames, wider than the growth
        bridges (3DRef: 0.7–2 m), and the phantoms of a pane may mirror a part of the room
        the sensor did not see (3DRef: 60 % of those beside the first pane), so they cannot
        be explained. So here every point deep behind the plane counts: its ray passed the
        plane there. The crossings outside the found rectangles, within ``grow_limit`` of
        one, are clustered on the plane as the growth does; a cluster of at least
        ``n_object`` with at least ``checks.min_points`` echoes of its own on the plane (the
        nearer echo of a pulse with an echo deep behind: an opening in a wall has none) is a
        pane, with its own checks and per-point decision.
        """
        cfg, cands = self.cfg, self.cands
        self.merge_seen_through(found)
        if not cfg.behind.coplanar_panes:
            return []
        scan, origin = cands.scan, cands.scan.origin
        out: list[DetectedObject] = []
        queue = list(found)
        wide = cfg.objects.model_copy(update={"cluster_spacings": cfg.objects.grow_spacings})
        while queue and len(found) + len(out) < cfg.objects.max_objects:
            parent = queue.pop(0)
            if parent.type is ObjectType.UNRESOLVED:
                continue
            plane = parent.rectangle.plane
            pool = np.flatnonzero(cands.claimable & ~claimed)
            deep = plane.behind(scan.xyz, pool, cfg.objects.grow_depth)
            crossings = plane.ray_crossings(origin, scan.xyz[deep])
            near = parent.rectangle.contains(crossings, cfg.objects.grow_limit)
            if int(near.sum()) < cfg.objects.n_object:
                continue
            joinable = crossings[near]
            labels = cluster(joinable, np.linalg.norm(joinable - origin, axis=1), wide, cfg.sensor)
            sizes = np.bincount(labels)
            for c in np.argsort(-sizes, kind="stable"):
                if sizes[c] < cfg.objects.n_object:
                    break
                seeds = joinable[labels == c]
                rect = Rectangle.from_points(plane, seeds, sampled=True)
                if min(rect.width, rect.height) < cfg.objects.min_extent:
                    continue
                rect = grow_until_stable(rect, seeds, crossings, origin, cfg)
                split = Split(rect, scan, pool, cands.measured[pool], cfg.clean)
                pulse = cands.pulse
                own = split.surface[np.isin(pulse[split.surface], pulse[deep])]
                if own.size < cfg.checks.min_points:
                    continue
                screen = _Screen(self, rect, split.behind)
                # The cheaper sample first: a mirror's decision has no type test to run.
                if screen.real_as(ObjectType.MIRROR) and screen.real_as(ObjectType.GLASS):
                    continue
                mirrors = [o.rectangle for o in (*found, *out) if o.type is ObjectType.MIRROR]
                checks = analyze_object_type(
                    scan, rect, split.surface, split.behind_measured, self.target, cfg, mirrors
                )
                if checks.type is ObjectType.UNRESOLVED or screen.real_as(checks.type):
                    continue
                surface = self.pane_surface(split.surface, split.behind, checks.type)
                decision = self.decision(rect, split.behind, checks.type)
                if decision.phantom_share < 0.5:
                    # Most of what can be decided behind it is real: no reflective pane but
                    # glass that only lets the room beyond through (or an opening), whose
                    # continuing walls and floor reflect onto the room's own by symmetry
                    # (the simulated `paper-glass` doors: 20 % of the stairwell "lands").
                    # Not a pane of a front.
                    continue
                claimed[surface] = True
                claimed[split.behind] = True
                pane = DetectedObject(
                    len(found) + len(out),
                    checks.type,
                    rect,
                    checks,
                    surface,
                    split.behind,
                    decision.phantom,
                    decision.unresolved,
                )
                out.append(pane)
                queue.extend([pane, parent])  # the parent's plane may hold more panes
                break
        return out

    def merge_seen_through(self, found: list[DetectedObject]) -> None:
        """Merge, in place, each glass object whose own echoes were seen through the pane of
        another into that pane's object; the objects are numbered again in order.

        A pane that reflects and transmits splits a pulse into a transmitted part, which
        returns the surface behind the pane (the back wall of the room beyond a tinted
        partition), and a reflected part, which returns a phantom farther on. A sensor
        that reports the nearer echo as the surface then shows that wall as a plane with
        echoes behind it: the phantoms, which do not lie behind the wall but behind the
        pane, and reflected across the wall explain nothing (it is typed glass). When at
        least ``behind.seen_through_share`` of such an object's echoes lie behind a glass
        object's plane, their rays crossing it inside its rectangle, and more than half of
        the points decided behind it are phantoms when reflected across that plane, the
        object is a surface seen through that pane: its echoes and the points behind it
        are decided as the pane's (a surface seen through it stays a real point, a phantom
        is reflected across the pane). Fails where the nearer pane was not found, and for a
        second pane seen through the first whose own phantoms outnumber what it lets
        through (they are then decided as the first's).
        """
        if self.cfg.behind.seen_through_share > 1.0:
            return
        merged = True
        while merged:
            merged = False
            glass = [o for o in found if o.type is ObjectType.GLASS]
            for a in glass:
                for b in glass:
                    if a is b or a.surface.size == 0:
                        continue
                    if not self.seen_through(b.rectangle, a):
                        continue
                    points = np.unique(np.concatenate([b.behind, a.surface, a.behind]))
                    decision = self.decision(b.rectangle, points, ObjectType.GLASS)
                    found[found.index(b)] = replace(
                        b, behind=points, phantom=decision.phantom, unresolved=decision.unresolved
                    )
                    found.remove(a)
                    merged = True
                    break
                if merged:
                    break
        for k, obj in enumerate(found):
            if obj.id != k:
                found[k] = replace(obj, id=k)

    def seen_through(self, rect: Rectangle, obj: DetectedObject) -> bool:
        """Whether the glass object ``obj`` is a surface seen through the pane ``rect``
        (:meth:`merge_seen_through`): ``behind.seen_through_share`` of its echoes behind the
        pane's plane, their rays crossing it inside, and mostly phantoms behind it."""
        cfg = self.cfg
        share = cfg.behind.seen_through_share
        if share > 1.0 or obj.surface.size == 0 or obj.behind.size == 0:
            return False
        xyz, origin = self.cands.scan.xyz, self.cands.scan.origin
        plane = rect.plane
        behind = plane.behind(xyz, obj.surface, cfg.clean.behind_distance)
        inside = rect.contains(plane.ray_crossings(origin, xyz[behind]))
        if inside.sum() < share * obj.surface.size:
            return False
        # What lies behind it must be the pane's reflection (not so a second pane seen
        # through a false plane before it, with the room beyond both behind it, nor a
        # surface seen through the pane taken for one: its phantoms land nowhere).
        return self.decision(rect, obj.behind, ObjectType.GLASS).phantom_share > 0.5

    def transmits_to(self, rect: Rectangle, obj: DetectedObject) -> bool:
        """Whether ``obj`` is a real surface seen through the pane ``rect``, so that the
        pane transmits: seen through it (:meth:`seen_through`), and at most half of its own
        echoes decided phantoms when reflected across the pane's plane. The surface a pane
        lets through is real, no image (the wall beyond a partition); an object made of a
        mirror's phantoms (a wall seen in it, its pulses split at an edge) is the image,
        and reflected across the mirror it lands on the room."""
        if not self.seen_through(rect, obj):
            return False
        return self.decision(rect, obj.surface, ObjectType.GLASS).phantom_share <= 0.5


class _Screen:
    """Whether the points behind a candidate pane are so clearly real that it cannot be a
    pane of a front, told from a sample before its type checks and its full decision.

    A candidate is no pane when fewer than half of the points decided behind it are
    phantoms (see :meth:`PerPointRule.further_panes`). Each point's evidence is its own
    (where its reflection lands, what the sensor saw in its direction, its brightness), so
    the share over :func:`screen_sample`'s points estimates the share over all. Per type
    (asked before the type is known, and after), the candidate is dropped when the share of
    the sample lies below one half by more than :func:`share_margin`: a pane of share one
    half or more is dropped with a chance below ``SCREEN_RISK``. A candidate with no more
    points behind it than the sample is never dropped here (its full decision is cheap).
    """

    def __init__(self, rule: PerPointRule, rect: Rectangle, behind: NDArray[np.intp]) -> None:
        self.rule, self.rect = rule, rect
        self.sample: NDArray[np.intp] | None = None
        if behind.size > SCREEN_POINTS:
            scan = rule.cands.scan
            pick = screen_sample(scan.xyz[behind], scan.intensity[behind], SCREEN_POINTS)
            self.sample = behind[pick]
        self._real: dict[ObjectType, bool] = {}

    def real_as(self, kind: ObjectType) -> bool:
        """Whether the sample says: no pane, were the candidate of this type."""
        if self.sample is None:
            return False
        if kind not in self._real:
            d = self.rule.decision(self.rect, self.sample, kind)
            n_decided = int(np.count_nonzero(d.geometry))
            self._real[kind] = d.phantom_share < 0.5 - share_margin(n_decided)
        return self._real[kind]
