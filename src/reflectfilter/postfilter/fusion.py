"""Fusion: the detections of one candidate object in many scans become one object each.

The plane is refitted on the surface points of all views; the type is the sum over the
scans of each scan's weighted vote (a check counts with its margin from its threshold, as
the pre-filter's weighted vote does), so a scan whose checks sit on their thresholds hardly
counts against scans that are sure; the extent is grown on the plane from the evidence of
every scan in front of it (:mod:`reflectfilter.postfilter.evidence`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CheckConfig, Config, VoteMode
from reflectfilter.labels import ObjectType, Vote
from reflectfilter.postfilter.detections import (
    Detection,
    ScanEntry,
    group_plane,
    union_rectangle,
)
from reflectfilter.postfilter.evidence import (
    CellCounts,
    Evidence,
    Explainer,
    PlaneGrid,
    grow_region,
    scan_evidence,
)
from reflectfilter.prefilter.checks import (
    CHECK_NAMES,
    TypeChecks,
    check_weights,
    type_of_score,
    vote_score,
)
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle

#: Share of a view's cells (in grown regions) that makes it a view of a region.
SHARED_VIEW = 0.25


def detection_score(checks: TypeChecks, cfg: CheckConfig) -> float:
    """One scan's vote for an object: > 0 mirror, < 0 glass (the pre-filter's vote)."""
    return vote_score(checks.results(), cfg.vote, check_weights(cfg))


def type_score(detections: list[Detection], cfg: CheckConfig) -> float:
    """The evidence of all scans: the sum over scans of each scan's vote.

    Two detections of one scan (a pane the pre-filter cut in two) are one scan's word: their
    votes are averaged before the sum.
    """
    per_scan: dict[int, list[float]] = {}
    for d in detections:
        per_scan.setdefault(d.scan, []).append(detection_score(d.object.checks, cfg))
    return float(sum(np.mean(v) for v in per_scan.values()))


@dataclass(frozen=True, slots=True)
class FusedObject:
    """One mirror or pane, fused from the detections of several scans."""

    id: int
    type: ObjectType
    rectangle: Rectangle
    detections: tuple[Detection, ...]
    score: float  #: summed vote of all scans: > 0 mirror, < 0 glass
    #: The grown region on the plane (cells of ``grid``); None: the whole rectangle.
    grid: PlaneGrid | None = None
    region: NDArray[np.bool_] | None = None

    @property
    def grown_area(self) -> float:
        """Area (m²) of the grown region (at most the rectangle's)."""
        if self.grid is None or self.region is None:
            return self.rectangle.width * self.rectangle.height
        return float(self.region.sum()) * self.grid.cell**2

    def in_region(self, points: FloatArray) -> NDArray[np.bool_]:
        """Whether points on the plane fall in a cell of the grown region (the rectangle
        also spans the cells between its region and its edges: a frame, a wall corner)."""
        if self.grid is None or self.region is None:
            return np.ones(points.shape[0], np.bool_)
        idx = self.grid.index(points)
        flat = self.region.reshape(-1)
        out: NDArray[np.bool_] = (idx >= 0) & flat[np.maximum(idx, 0)]
        return out

    @property
    def plane(self) -> Plane:
        return self.rectangle.plane

    @property
    def seen_in(self) -> list[int]:
        """Indices of the scans whose pre-filter found this object."""
        return sorted({d.scan for d in self.detections})

    @property
    def observations(self) -> int:
        return len(self.seen_in)

    def checks_dict(self, cfg: CheckConfig) -> dict[str, Any]:
        """The three checks over all views: the median value and the summed vote of each."""
        out: dict[str, Any] = {}
        for k, (name, weight) in enumerate(zip(CHECK_NAMES, check_weights(cfg), strict=True)):
            results = [d.object.checks.results()[k] for d in self.detections]
            values = [r.value for r in results if r.value is not None]
            score = vote_score(results, VoteMode.WEIGHTED)
            entry: dict[str, Any] = {
                "value": float(np.median(values)) if values else None,
                "vote": type_of_score(score).value if score else Vote.ABSTAIN.value,
                "score": round(float(score) * weight, 6),
            }
            if name == "transformation":
                # The registration of the view that the room explained best.
                best = max(self.detections, key=lambda d: d.object.checks.transformation.fitness)
                t = best.object.checks.transformation
                entry["rotation_deg"] = list(t.rotation_deg)
                entry["translation_m"] = list(t.translation_m)
                entry["fitness"] = t.fitness
                if entry["vote"] == ObjectType.UNRESOLVED.value:
                    entry["vote"] = Vote.ABSTAIN.value
            out[name] = entry
        return out


def fuse(
    detections: list[Detection],
    entries: list[ScanEntry],
    cached: Evidence,
    cfg: Config,
) -> list[FusedObject]:
    """Fuse the detections of one candidate object over the scans of the history.

    ``entries``: the scans still held; ``cached``: the evidence of scans already given out.
    Returns the fused objects (id -1, numbered by the caller); objects seen in fewer than
    ``min_observations`` scans are left out.
    """
    pc = cfg.postfilter
    score = type_score(detections, cfg.checks)
    kind = type_of_score(score)
    plane = group_plane(detections, cfg.objects.refine_distance, kind is ObjectType.MIRROR)
    rects = [d.rectangle for d in detections]
    if not pc.grow:
        if len({d.scan for d in detections}) < pc.min_observations:
            return []
        pts = np.vstack([d.surface for d in detections] + [r.corners() for r in rects])
        return [FusedObject(-1, kind, Rectangle.from_points(plane, pts), tuple(detections), score)]
    roi = union_rectangle(plane, rects)
    grid = PlaneGrid.around(roi, plane, pc.grow_limit, pc.cell)
    explainer = Explainer.of(entries, plane, cfg) if kind is ObjectType.MIRROR else None
    ev = Evidence.concat([cached] + [scan_evidence(e, plane, roi, cfg, explainer) for e in entries])
    counts = CellCounts.of(grid, ev)
    seeds = np.zeros(grid.shape, np.bool_)
    covers = [grid.cover(r) for r in rects]
    for c in covers:
        seeds |= c
    labels, n = grow_region(counts, seeds, pc.blocked_fraction)
    members: dict[int, list[Detection]] = {}
    for d, c in zip(detections, covers, strict=True):
        hits = np.bincount(labels[c], minlength=n + 1)[1:]
        # A view whose rectangle spans two panes (grown across a mullion by its pre-filter)
        # saw both: it counts for every region holding a quarter of its cells in regions.
        for k in np.flatnonzero((hits > 0) & (hits >= SHARED_VIEW * hits.sum())).tolist():
            members.setdefault(k + 1, []).append(d)
    out: list[FusedObject] = []
    for region in sorted(members):
        dets = members[region]
        if len({d.scan for d in dets}) < pc.min_observations:
            continue
        cells = labels == region
        # The group's plane, fitted on every view's surface points: a pane's own few spots lie
        # in one strip at the sensor's height and leave its tilt about that strip loose.
        rect = Rectangle.from_points(plane, grid.centres(cells), sampled=True)
        s = type_score(dets, cfg.checks)
        out.append(FusedObject(-1, type_of_score(s), rect, tuple(dets), s, grid, cells))
    return out
