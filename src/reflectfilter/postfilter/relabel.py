"""Re-labelling a scan of the history against the fused objects.

The pre-filter's object labels of the scan are undone first (its objects are replaced by the
fused ones, and an object the fusion dropped leaves its points valid); then each fused object
claims, nearest first, the points on its plane inside its rectangle (surface) and the points
behind its plane inside this scan's own vision cone of it. Behind the plane a point is a
phantom (``mirrored``, ``rx ry rz`` reflected back across the fused plane) or a real surface
seen through (``behind_glass``):

- where this scan's pre-filter already decided the point, point by point, behind an
  object of the same type that is part of the fused one, its decision stands: it was made on
  the scan's own geometry, which pose errors cannot spoil; the fusion widens an object and
  settles its type, it does not overrule a scan on its own points;
- elsewhere, behind a mirror: with ``behind.per_point``, decided point by point by
  :func:`reflectfilter.prefilter.behind.decide_behind` on the fused plane, "lands on the
  room" asking the valid points of *every* scan of the history; without, all phantoms (the paper);
- where this scan's pre-filter decided the point behind an object of the other type that is
  part of a fused pane (a reflective pane one scan typed mirror), it is decided again, point
  by point, as the pre-filter decides behind glass: its phantoms stay phantoms, its real
  points become real;
- elsewhere, behind glass: real (the paper). The landing test cannot tell a real floor,
  ceiling or side wall behind a vertical pane from its reflection (both lie where the other
  would), and behind glass such surfaces are real far more often than not. Measured on the
  simulated corridor, deciding point by point over the whole fused cone kept 83 % of the
  points behind the doors, the object's type 99 %.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.labels import BEHIND_LABEL, SURFACE_LABEL, Label, ObjectType
from reflectfilter.postfilter.detections import ScanEntry
from reflectfilter.postfilter.fusion import FusedObject
from reflectfilter.prefilter.behind import SightLines, decide_behind
from reflectfilter.prefilter.pane_echoes import as_dim_as_pane
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.prefilter.type_cues import RoomSight
from reflectfilter.spatial.geometry import FloatArray, on_and_behind

#: Labels that an object gives; undone before the fused objects label the scan again.
OBJECT_LABELS = np.array(
    sorted({int(v) for v in (*SURFACE_LABEL.values(), *BEHIND_LABEL.values())}), np.uint8
)


def room_target(entries: Sequence[ScanEntry], obj: FusedObject, cfg: Config) -> IcpTarget:
    """The room in front of a fused object: the valid points of all scans on its front side."""
    parts = []
    plane = obj.plane
    for e in entries:
        pts = e.scan.xyz[e.result.labels == Label.VALID]
        parts.append(pts[plane.signed_distance(pts) > cfg.clean.plane_distance])
    pts = np.vstack(parts) if parts else np.zeros((0, 3))
    return IcpTarget(pts, cfg.checks.icp_target_voxel, reach=cfg.checks.icp_max_correspondence)


def _own_room(xyz: FloatArray, before: NDArray[np.uint8], cfg: Config) -> IcpTarget:
    """The scan's own valid points as the room."""
    return IcpTarget(
        xyz[before == Label.VALID],
        cfg.checks.icp_target_voxel,
        reach=cfg.checks.icp_max_correspondence,
    )


def relabel(
    entry: ScanEntry,
    objects: Sequence[FusedObject],
    cfg: Config,
    rooms: dict[int, IcpTarget] | None = None,
) -> tuple[NDArray[np.uint8], FloatArray, dict[int, tuple[int, int]]]:
    """Labels and corrected positions of one scan, and per object id (n_surface, n_behind).

    ``rooms``: per object id, the room its per-point decision lands reflected points on
    (:func:`room_target`); without one, this scan's own valid points.
    """
    xyz = entry.scan.xyz
    before = entry.result.labels
    labels = before.copy()
    corrected = entry.result.corrected.copy()
    undo = np.isin(labels, OBJECT_LABELS)
    labels[undo] = Label.VALID
    corrected[undo] = xyz[undo]
    measured = before != Label.FILTERED
    pool = entry.pool(cfg)
    claimed = np.zeros(len(xyz), np.bool_)
    origin = entry.origin
    counts: dict[int, tuple[int, int]] = {}
    # Built once per scan, on first use, and shared by its objects.
    sight: SightLines | None = None
    own_room: IcpTarget | None = None
    valid_sight: RoomSight | None = None

    def distance(o: FusedObject) -> float:
        return float(np.linalg.norm(o.rectangle.centre - origin))

    def lines() -> SightLines:
        nonlocal sight
        if sight is None:
            sight = SightLines(xyz[measured], entry.scan.intensity[measured], origin, cfg.sensor)
        return sight

    def room_of(obj: FusedObject) -> IcpTarget:
        nonlocal own_room
        room = (rooms or {}).get(obj.id)
        if room is None:
            if own_room is None:
                own_room = _own_room(xyz, before, cfg)
            room = own_room
        return room

    def valid_returns() -> RoomSight:
        nonlocal valid_sight
        if valid_sight is None:
            valid = before == Label.VALID
            valid_sight = RoomSight.of(xyz[valid], entry.scan.intensity[valid], origin)
        return valid_sight

    def decided_behind(
        obj: FusedObject, kind: ObjectType, behind: NDArray[np.intp]
    ) -> NDArray[np.bool_]:
        """Which of ``behind`` this scan's pre-filter decided one by one behind its own parts
        of ``obj`` typed ``kind``."""
        mask = np.zeros(behind.size, np.bool_)
        for d in obj.detections:
            if d.scan == entry.index and d.object.type is kind:
                mask |= on_and_behind(d.rectangle, origin, xyz, behind, cfg.clean)[1]
        out: NDArray[np.bool_] = mask & np.isin(
            before[behind], (Label.MIRRORED, Label.BEHIND_GLASS)
        )
        return out

    for obj in sorted(objects, key=distance):
        rect = obj.rectangle
        if float(rect.plane.signed_distance(origin[None, :])[0]) <= cfg.clean.plane_distance:
            continue  # this scan sees the object's back, or sees it edge-on: not its front
        idx = np.flatnonzero(pool & ~claimed)
        on, in_cone = on_and_behind(rect, origin, xyz, idx, cfg.clean)
        on &= measured[idx]
        on[on] = obj.in_region(rect.plane.project(xyz[idx[on]]))
        behind = idx[in_cone]
        surface = idx[on]
        if cfg.sensor.intensity_calibrated:
            # A bright single echo on the plane is a frame or mullion, not the pane.
            split = np.isin(entry.pulse()[surface], entry.pulse()[behind])
            inten = entry.scan.intensity
            dim = as_dim_as_pane(inten[surface[~split]], inten[surface[split]], cfg)
            if dim is not None:
                split[~split] = dim
            surface = surface[split]
        elif cfg.sensor.max_echoes >= 2:
            # A raw amplitude cannot tell a frame; its pulse can: a pane passes the pulse
            # on, a frame ends it (as the pre-filter decides, prefilter.pane_echoes).
            surface = surface[np.isin(entry.pulse()[surface], entry.pulse()[behind])]
        labels[surface] = SURFACE_LABEL[obj.type]
        labels[behind] = BEHIND_LABEL[obj.type]
        # The points this scan's pre-filter decided one by one behind its own part of obj.
        own = np.zeros(behind.size, np.bool_)
        if cfg.behind.per_point and obj.type is not ObjectType.UNRESOLVED:
            own = decided_behind(obj, obj.type, behind)
            labels[behind[own]] = before[behind[own]]
        if cfg.behind.per_point and obj.type is ObjectType.GLASS:
            other = decided_behind(obj, ObjectType.MIRROR, behind) & ~own
            if other.any():
                again = behind[other]
                decision = decide_behind(
                    rect.plane,
                    origin,
                    xyz[again],
                    entry.scan.intensity[again],
                    entry.pulse()[again],
                    room_of(obj),
                    lines(),
                    cfg.behind,
                    cfg.sensor,
                    obj.type,
                    valid_returns(),
                    cfg.checks,
                )
                labels[again[decision.phantom]] = Label.MIRRORED
                own |= other
        rest = behind[~own]
        if obj.type is ObjectType.MIRROR and cfg.behind.per_point and rest.size:
            pulse = entry.pulse()
            decision = decide_behind(
                plane=rect.plane,
                origin=origin,
                xyz=xyz[behind],
                intensity=entry.scan.intensity[behind],
                pulse=pulse[behind],
                target=room_of(obj),
                sight=lines(),
                cfg=cfg.behind,
                sensor=cfg.sensor,
                kind=obj.type,
            )
            real = behind[~own & ~decision.phantom]
            labels[real] = Label.BEHIND_GLASS
        mirrored = behind[labels[behind] == Label.MIRRORED]
        corrected[mirrored] = rect.plane.reflect(xyz[mirrored])
        claimed[surface] = True
        claimed[behind] = True
        counts[obj.id] = (int(surface.size), int(behind.size))
    return labels, corrected, counts
