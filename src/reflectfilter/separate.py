"""separateObject (Algorithm 2): find objects one by one while affected points remain.

For each plane found among the surface candidates: the points on it and in its vision
cone, the type checks (analyzeObjectType), and, for a mirror, the extent grown over its
single-echo phantoms. Each object's affected points leave the affected set, so the loop
ends; points already claimed by an object are not claimed again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reflectfilter.behind import SightLines, decide_behind
from reflectfilter.checks import (
    IcpTarget,
    TypeChecks,
    intensity_variation,
    mean_intensity_factor,
    transformation_check,
    vote,
)
from reflectfilter.clean import in_vision_cone, on_surface
from reflectfilter.config import Config
from reflectfilter.geometry import FloatArray, Plane, Rectangle
from reflectfilter.labels import ObjectType
from reflectfilter.objects import PlaneCandidate, grow_extent, plane_crossings
from reflectfilter.pulses import pulse_ids
from reflectfilter.scan import ScanTuple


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
        pts = scan.xyz[pool]
        on = on_surface(rect, pts, cfg.clean)
        behind = in_vision_cone(rect, scan.origin, pts, cfg.clean)
        self.surface = pool[on & measured]
        self.behind = pool[behind]
        self.behind_measured = pool[behind & measured]
        self.others = pool[measured & ~on & ~behind]


def separate_objects(
    scan: ScanTuple,
    planes: list[PlaneCandidate],
    surface_xyz: FloatArray,
    kept: NDArray[np.bool_],
    relabel: NDArray[np.bool_],
    affected: NDArray[np.bool_],
    target: IcpTarget,
    cfg: Config,
) -> list[FoundObject]:
    """Algorithm 2 over the planes found among the surface candidates ``surface_xyz``.

    ``kept``: the points that passed the filters (they are measured and checked);
    ``relabel``: the points an object may claim (``kept`` plus outlier-dropped ones: a
    phantom is a phantom even when isolated); ``affected``: the far echoes of pulses with an
    echo discontinuity.
    """
    claimed = np.zeros(len(scan), np.bool_)
    affected = affected.copy()
    found: list[FoundObject] = []
    per_point = _PerPoint(scan, kept, target, cfg)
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
        if checks.type is ObjectType.MIRROR:
            seeds = surface_xyz[cand.inliers]
            rect = _grow_mirror(rect, scan, pool, seeds, checks, target, cfg)
            split = _Split(rect, scan, pool, measured, cfg)
        claimed[split.surface] = True
        claimed[split.behind] = True
        affected[split.behind] = False
        phantom = None
        if cfg.behind.per_point and checks.type is not ObjectType.UNRESOLVED:  # issue 4
            phantom = per_point.decide(rect, split.surface, split.behind, checks.type)
        found.append(FoundObject(checks.type, rect, checks, split.surface, split.behind, phantom))
    return found


def refine_mirror_plane(rect: Rectangle, checks: TypeChecks, cfg: Config) -> Plane:
    """The mirror plane measured by ICP ∘ reflection, if close to the fitted plane."""
    plane = rect.plane
    t = checks.transformation
    if not cfg.checks.refine_plane or not t.converged:
        return plane
    refined = Plane.from_reflection(t.matrix @ plane.reflection_matrix())
    refined = refined.facing(rect.centre + plane.normal)  # same side as the sensor
    offset = abs(float(refined.signed_distance(rect.centre[None, :])[0]))
    if (
        refined.angle_to(plane) <= cfg.checks.refine_max_angle_deg
        and offset <= cfg.checks.refine_max_offset
    ):
        return refined
    return plane


def _grow_mirror(
    rect: Rectangle,
    scan: ScanTuple,
    candidates: NDArray[np.intp],
    seeds: FloatArray,
    checks: TypeChecks,
    target: IcpTarget,
    cfg: Config,
) -> Rectangle:
    """A mirror's rectangle on its refined plane, grown over its single-echo phantoms.

    Most of a mirror's phantoms come without a surface echo in their pulse. A point deep
    behind the plane whose reflection lands on the room is such a phantom; its ray crosses
    the plane where the mirror is. Isolated (outlier-dropped) points count too: a phantom
    of a far, sparsely seen surface is isolated but still evidence.
    """
    plane = refine_mirror_plane(rect, checks, cfg)
    rect = Rectangle.from_points(plane, seeds, sampled=True)
    if not cfg.objects.grow:
        return rect
    pts = scan.xyz[candidates]
    deep = pts[plane.signed_distance(pts) < -cfg.objects.grow_depth]
    explained = target.nearest_distance(plane.reflect(deep)) <= cfg.checks.icp_inlier_distance
    crossings = plane_crossings(plane, scan.origin, deep[explained])
    return grow_extent(rect, seeds, crossings, scan.origin, cfg.objects, cfg.sensor)


class _PerPoint:
    """Issue 4: the per-point decision behind a plane (:mod:`reflectfilter.behind`).

    The scan's pulses and its returns by direction are built on first use, once per scan.
    """

    def __init__(
        self, scan: ScanTuple, kept: NDArray[np.bool_], target: IcpTarget, cfg: Config
    ) -> None:
        self.scan, self.kept, self.target, self.cfg = scan, kept, target, cfg
        self._pulse: NDArray[np.int64] | None = None
        self._sight: SightLines | None = None

    def decide(
        self,
        rect: Rectangle,
        surface: NDArray[np.intp],
        behind: NDArray[np.intp],
        kind: ObjectType,
    ) -> NDArray[np.bool_]:
        scan, cfg = self.scan, self.cfg
        if self._pulse is None or self._sight is None:
            self._pulse = pulse_ids(scan)
            k = self.kept
            self._sight = SightLines(scan.xyz[k], scan.intensity[k], scan.origin, cfg.sensor)
        decision = decide_behind(
            rect.plane,
            scan.origin,
            scan.xyz[behind],
            scan.intensity[behind],
            self._pulse[behind],
            self._pulse[surface],
            self.target,
            self._sight,
            cfg.behind,
            cfg.sensor,
            kind,
        )
        return decision.phantom
