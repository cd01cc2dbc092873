"""separateObject (Algorithm 2): find objects one by one while affected points remain.

For each plane found among the surface candidates: the points on it and in its vision
cone, the type checks (analyzeObjectType), and, for a mirror, the extent grown over its
single-echo phantoms. Each object's affected points leave the affected set, so the loop
ends; points already claimed by an object are not claimed again.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.behind import BehindDecision, SightLines, decide_behind, lands_on_room
from reflectfilter.prefilter.checks import (
    IcpTarget,
    TypeChecks,
    intensity_variation,
    mean_intensity_factor,
    transformation_check,
    vote,
)
from reflectfilter.prefilter.clean import on_and_behind
from reflectfilter.prefilter.objects import (
    PlaneCandidate,
    cluster,
    grow_extent,
    joinable_near,
    plane_crossings,
)
from reflectfilter.prefilter.pulses import pulse_ids
from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle


@dataclass(frozen=True, slots=True)
class FoundObject:
    """An object and the points it explains (indices into the scan)."""

    type: ObjectType
    rectangle: Rectangle
    checks: TypeChecks
    surface: NDArray[np.intp]  #: points on the object's plane inside its rectangle
    behind: NDArray[np.intp]  #: points behind the plane inside its vision cone
    #: Issue 4, per point behind the plane: a phantom (True) or a real surface seen through
    #: (False); None: the paper's rule, every point behind takes the object's type.
    phantom: NDArray[np.bool_] | None = None


def analyze_object_type(
    scan: ScanTuple,
    rect: Rectangle,
    on_idx: NDArray[np.intp],
    behind_idx: NDArray[np.intp],
    target: IcpTarget,
    cfg: Config,
) -> TypeChecks:
    """Algorithm 3: the three checks and their vote."""
    c = cfg.checks
    mif = mean_intensity_factor(scan.intensity[on_idx], scan.intensity[behind_idx], c)
    trans = transformation_check(rect.plane, scan.xyz[behind_idx], target, c)
    var = intensity_variation(scan.intensity[behind_idx], c)
    weights = (1.0, c.icp_weight, 1.0)
    return TypeChecks(mif, trans, var, vote([mif, trans, var], c.vote, weights))


class _Split:
    """The points on and behind a rectangle among the points not yet claimed."""

    def __init__(
        self,
        rect: Rectangle,
        scan: ScanTuple,
        pool: NDArray[np.intp],
        measured: NDArray[np.bool_],
        cfg: Config,
    ) -> None:
        on, behind = on_and_behind(rect, scan.origin, scan.xyz, pool, cfg.clean)
        self.surface = pool[on & measured]
        self.behind = pool[behind]
        self.behind_measured = pool[behind & measured]


def separate_objects(
    scan: ScanTuple,
    planes: list[PlaneCandidate],
    surface_xyz: FloatArray,
    kept: NDArray[np.bool_],
    relabel: NDArray[np.bool_],
    affected: NDArray[np.bool_],
    target: IcpTarget,
    cfg: Config,
    pulse: NDArray[np.int64] | None = None,
) -> list[FoundObject]:
    """Algorithm 2 over the planes found among the surface candidates ``surface_xyz``.

    ``pulse``: the pulse id of every point, if the caller has it (else derived when needed).

    ``kept``: the points that passed the filters (they are measured and checked);
    ``relabel``: the points an object may claim (``kept`` plus outlier-dropped ones: a
    phantom is a phantom even when isolated); ``affected``: the far echoes of pulses with an
    echo discontinuity.
    """
    claimed = np.zeros(len(scan), np.bool_)
    affected = affected.copy()
    found: list[FoundObject] = []
    per_point = _PerPoint(scan, kept, target, cfg, pulse)
    for cand in planes:
        if int(affected.sum()) < cfg.objects.n_object:
            break
        pool = np.flatnonzero(relabel & ~claimed)
        measured = kept[pool]
        rect = cand.rectangle
        split = _Split(rect, scan, pool, measured, cfg)
        if not affected[split.behind].any():
            continue
        checks = analyze_object_type(scan, rect, split.surface, split.behind_measured, target, cfg)
        # Issue 4: with the per-point decision a glass pane grows over its phantoms too (real
        # glass reflects), landing judged at the room's beam spacing (behind.lands_on_room).
        explain = per_point.explain if cfg.behind.per_point else None
        if checks.type is ObjectType.MIRROR or (explain and checks.type is ObjectType.GLASS):
            seeds = surface_xyz[cand.inliers]
            rect = _grow_mirror(rect, scan, pool, seeds, checks, target, cfg, explain)
            split = _Split(rect, scan, pool, measured, cfg)
        surface, phantom = split.surface, None
        if cfg.behind.per_point and checks.type is not ObjectType.UNRESOLVED:  # issue 4
            surface = per_point.pane_surface(surface, split.behind)
            phantom = per_point.decide(rect, surface, split.behind, checks.type)
        claimed[surface] = True
        claimed[split.behind] = True
        affected[split.behind] = False
        found.append(FoundObject(checks.type, rect, checks, surface, split.behind, phantom))
    if cfg.behind.per_point and cfg.behind.coplanar_panes:  # issue 4
        found.extend(_coplanar_panes(scan, found, relabel, kept, claimed, target, per_point, cfg))
    return found


def refine_mirror_plane(rect: Rectangle, checks: TypeChecks, cfg: Config) -> Plane:
    """The mirror plane measured by ICP ∘ reflection, if close to the fitted plane."""
    plane = rect.plane
    t = checks.transformation
    if not cfg.checks.refine_plane or not t.converged:
        return plane
    return _measured_plane(plane, t.matrix, rect.centre, cfg)


def _measured_plane(plane: Plane, t: FloatArray, centre: FloatArray, cfg: Config) -> Plane:
    """The plane of the reflection T ∘ (reflection across ``plane``), facing the same side,
    if it lies within the refinement limits of ``plane`` at ``centre``; else ``plane``."""
    refined = Plane.from_reflection(t @ plane.reflection_matrix()).facing(centre + plane.normal)
    offset = abs(float(refined.signed_distance(centre[None, :])[0]))
    c = cfg.checks
    if refined.angle_to(plane) <= c.refine_max_angle_deg and offset <= c.refine_max_offset:
        return refined
    return plane


def refine_on_surfaces(
    plane: Plane, centre: FloatArray, deep: FloatArray, target: IcpTarget, cfg: Config
) -> Plane:
    """The mirror plane measured again by registering its explained phantoms point-to-plane.

    The phantoms ``deep`` behind the plane (more than ``objects.grow_depth``) whose
    reflection lands on the room are registered onto the room's surfaces; T ∘ reflection is
    the reflection across the measured plane. Kept only when it stays within the refinement
    limits of the plane it started from.
    """
    c = cfg.checks
    image = plane.reflect(deep)
    image = image[target.nearest_distance(image) <= c.icp_inlier_distance]
    if image.shape[0] < c.icp_min_points:
        return plane
    t = target.register_on_surfaces(image, 2 * c.icp_inlier_distance, c.icp_max_iterations)
    return plane if t is None else _measured_plane(plane, t, centre, cfg)


def _grow_mirror(
    rect: Rectangle,
    scan: ScanTuple,
    candidates: NDArray[np.intp],
    seeds: FloatArray,
    checks: TypeChecks,
    target: IcpTarget,
    cfg: Config,
    explain: _Explain | None = None,
) -> Rectangle:
    """A mirror's rectangle on its refined plane, grown over its single-echo phantoms.

    Most of a mirror's phantoms come without a surface echo in their pulse. A point deep
    behind the plane whose reflection lands on the room is such a phantom; its ray crosses
    the plane where the mirror is. Isolated (outlier-dropped) points count too: a phantom
    of a far, sparsely seen surface is isolated but still evidence. ``explain`` (issue 4)
    says which deep points land; by default, within ``icp_inlier_distance``.
    """
    depth = cfg.objects.grow_depth
    plane = refine_mirror_plane(rect, checks, cfg)
    if cfg.checks.refine_on_surfaces and checks.type is ObjectType.MIRROR:
        # A mirror only: through glass most of what lies behind is real, and a registration
        # of the few phantoms would tilt the pane's own plane away from its surface echoes.
        deep = scan.xyz[plane.behind(scan.xyz, candidates, depth)]
        plane = refine_on_surfaces(plane, rect.centre, deep, target, cfg)
    rect = Rectangle.from_points(plane, seeds, sampled=True)
    if not cfg.objects.grow:
        return rect
    deep = scan.xyz[plane.behind(scan.xyz, candidates, depth)]
    if explain is None:
        explained = target.nearest_distance(plane.reflect(deep)) <= cfg.checks.icp_inlier_distance
        crossings = plane_crossings(plane, scan.origin, deep[explained])
        return grow_extent(rect, seeds, crossings, scan.origin, cfg.objects, cfg.sensor)
    crossings = plane_crossings(plane, scan.origin, deep[explain(plane, deep)])
    return _grow_until_stable(rect, seeds, crossings, scan.origin, cfg)


# --- issue 4: per-point decision, panes of one front --------------------------------------

_Explain = Callable[[Plane, FloatArray], NDArray[np.bool_]]


def _grow_until_stable(
    rect: Rectangle, seeds: FloatArray, crossings: FloatArray, origin: FloatArray, cfg: Config
) -> Rectangle:
    """``grow_extent`` repeated from its own result until the rectangle stops growing.

    One pass reaches ``grow_limit`` beyond the rectangle; a pane wider than that (the 3DRef
    glass front: 8.6 m where the glass's own echoes cover 3.4 m) needs several.
    """
    previous: NDArray[np.bool_] | None = None
    for _ in range(cfg.behind.grow_passes):
        near = joinable_near(rect, crossings, cfg.objects)
        if previous is not None and np.array_equal(near, previous):
            # The same points as the pass that made ``rect``: it would make ``rect`` again.
            return rect
        previous = near
        grown = grow_extent(rect, seeds, crossings, origin, cfg.objects, cfg.sensor, near)
        if grown.width * grown.height <= rect.width * rect.height * (1 + 1e-6):
            return grown
        rect = grown
    return rect


def _coplanar_panes(
    scan: ScanTuple,
    found: list[FoundObject],
    relabel: NDArray[np.bool_],
    kept: NDArray[np.bool_],
    claimed: NDArray[np.bool_],
    target: IcpTarget,
    per_point: _PerPoint,
    cfg: Config,
) -> list[FoundObject]:
    """Further panes on the plane of a found object: a glass front of several panes.

    Between the panes of one front stand pillars and frames, wider than the growth bridges
    (3DRef: 0.7–2 m), and the phantoms of a pane may mirror a part of the room the sensor
    did not see (3DRef: 60 % of those beside the first pane), so they cannot be explained.
    So here every point deep behind the plane counts: its ray passed the plane there. The
    crossings outside the found rectangles, within ``grow_limit`` of one, are clustered on
    the plane as the growth does; a cluster of at least ``n_object`` with at least
    ``checks.min_points`` echoes of its own on the plane (the nearer echo of a pulse with an
    echo deep behind: an opening in a wall has none) is a pane, with its own checks and
    per-point decision.
    """
    out: list[FoundObject] = []
    queue = list(found)
    wide = cfg.objects.model_copy(update={"cluster_spacings": cfg.objects.grow_spacings})
    while queue and len(found) + len(out) < cfg.objects.max_objects:
        parent = queue.pop(0)
        if parent.type is ObjectType.UNRESOLVED:
            continue
        plane = parent.rectangle.plane
        pool = np.flatnonzero(relabel & ~claimed)
        deep = plane.behind(scan.xyz, pool, cfg.objects.grow_depth)
        crossings = plane_crossings(plane, scan.origin, scan.xyz[deep])
        near = parent.rectangle.contains(crossings, cfg.objects.grow_limit)
        if int(near.sum()) < cfg.objects.n_object:
            continue
        joinable = crossings[near]
        labels = cluster(joinable, np.linalg.norm(joinable - scan.origin, axis=1), wide, cfg.sensor)
        sizes = np.bincount(labels)
        for c in np.argsort(-sizes, kind="stable"):
            if sizes[c] < cfg.objects.n_object:
                break
            seeds = joinable[labels == c]
            rect = Rectangle.from_points(plane, seeds, sampled=True)
            if min(rect.width, rect.height) < cfg.objects.min_extent:
                continue
            rect = _grow_until_stable(rect, seeds, crossings, scan.origin, cfg)
            split = _Split(rect, scan, pool, kept[pool], cfg)
            own = per_point.pane_echoes(split.surface, deep)
            if own.size < cfg.checks.min_points:
                continue
            checks = analyze_object_type(
                scan, rect, split.surface, split.behind_measured, target, cfg
            )
            if checks.type is ObjectType.UNRESOLVED:
                continue
            surface = per_point.pane_surface(split.surface, split.behind)
            decision = per_point.decision(rect, surface, split.behind, checks.type)
            if decision.prior < 0.5:
                # Most of what can be decided behind it is real: no reflective pane but glass
                # that only lets the room beyond through (or an opening), whose continuing
                # walls and floor reflect onto the room's own by symmetry (the simulated
                # `paper-glass` doors: 20 % of the stairwell "lands"). Not a pane of a front.
                continue
            claimed[surface] = True
            claimed[split.behind] = True
            pane = FoundObject(checks.type, rect, checks, surface, split.behind, decision.phantom)
            out.append(pane)
            queue.extend([pane, parent])  # the parent's plane may hold more panes
            break
    return out


class _PerPoint:
    """Issue 4: the per-point decision behind a plane (:mod:`reflectfilter.prefilter.behind`).

    The scan's pulses and its returns by direction are built on first use, once per scan.
    """

    def __init__(
        self,
        scan: ScanTuple,
        kept: NDArray[np.bool_],
        target: IcpTarget,
        cfg: Config,
        pulse: NDArray[np.int64] | None = None,
    ) -> None:
        self.scan, self.kept, self.target, self.cfg = scan, kept, target, cfg
        self._pulse: NDArray[np.int64] | None = pulse
        self._sight: SightLines | None = None

    def _pulses(self) -> NDArray[np.int64]:
        if self._pulse is None:
            self._pulse = pulse_ids(self.scan)
        return self._pulse

    def decide(
        self,
        rect: Rectangle,
        surface: NDArray[np.intp],
        behind: NDArray[np.intp],
        kind: ObjectType,
    ) -> NDArray[np.bool_]:
        return self.decision(rect, surface, behind, kind).phantom

    def decision(
        self,
        rect: Rectangle,
        surface: NDArray[np.intp],
        behind: NDArray[np.intp],
        kind: ObjectType,
    ) -> BehindDecision:
        scan, cfg = self.scan, self.cfg
        pulse = self._pulses()
        if self._sight is None:
            self._sight = SightLines(
                scan.xyz, scan.intensity, scan.origin, cfg.sensor, select=self.kept
            )
        return decide_behind(
            rect.plane,
            scan.origin,
            scan.xyz[behind],
            scan.intensity[behind],
            pulse[behind],
            self.target,
            self._sight,
            cfg.behind,
            cfg.sensor,
            kind,
        )

    def pane_surface(
        self, on_plane: NDArray[np.intp], behind: NDArray[np.intp]
    ) -> NDArray[np.intp]:
        """The points on the plane that are the pane, not an opaque part of the front.

        With calibrated intensities, a single echo on the plane brighter than
        ``opaque_factor`` × the median of the pane's own echoes (those with an echo behind
        the plane in their pulse) is a frame, mullion or pillar: glass returns a few per
        cent, a diffuse surface tens of per cent (3DRef: the glass's echoes a median 25,
        the frames and walls on the plane 170–230). It stays valid.
        """
        cfg = self.cfg
        if not cfg.sensor.intensity_calibrated or cfg.behind.opaque_factor <= 0:
            return on_plane
        own = np.isin(self._pulses()[on_plane], self._pulses()[behind])
        if int(own.sum()) < cfg.checks.min_points:
            return on_plane
        intensity = self.scan.intensity[on_plane]
        limit = cfg.behind.opaque_factor * float(np.median(intensity[own]))
        out: NDArray[np.intp] = on_plane[own | (intensity <= limit)]
        return out

    def pane_echoes(self, on_plane: NDArray[np.intp], deep: NDArray[np.intp]) -> NDArray[np.intp]:
        """The points on the plane whose pulse has an echo among ``deep``."""
        pulse = self._pulses()
        out: NDArray[np.intp] = on_plane[np.isin(pulse[on_plane], pulse[deep])]
        return out

    def explain(self, plane: Plane, xyz: FloatArray) -> NDArray[np.bool_]:
        """Which points, reflected across the plane, land on the room."""
        cfg = self.cfg
        return lands_on_room(plane, self.scan.origin, xyz, self.target, cfg.behind, cfg.sensor)
