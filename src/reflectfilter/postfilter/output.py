"""What a post-filtered sequence gives out: the fused objects (JSON) and the cleaned map.

The objects follow the pre-filter's objects JSON
(``id type corners width height plane n_surface n_behind checks``)
and add the scans each was seen in. The map is one cloud of every scan's points in the common
frame: phantoms moved back to where the real surface is (or removed), glass surfaces kept as
the obstacles they are, points behind glass kept, filtered and undecided points left out.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any

import numpy as np

from reflectfilter.labels import Label
from reflectfilter.postfilter.history import FinalScan, PostFilterRun
from reflectfilter.scan import Pose, ScanTuple

#: Labels of the points that go into the map as measured.
MAP_LABELS = (Label.VALID, Label.MIRROR_SURFACE, Label.GLASS_SURFACE, Label.BEHIND_GLASS)


class Phantoms(StrEnum):
    """What the map does with mirrored points."""

    RESTORE = "restore"  #: moved back across the mirror to ``rx ry rz``
    REMOVE = "remove"


def objects_json(run: PostFilterRun, timing_ms: dict[str, float] | None = None) -> dict[str, Any]:
    """The fused objects in the pre-filter's layout plus the scans each was seen in."""
    names = [f.name for f in run.scans]
    by_index = {f.index: f.name for f in run.scans}
    objects = []
    for o in run.objects:
        n_surface = sum(f.counts.get(o.id, (0, 0))[0] for f in run.scans)
        n_behind = sum(f.counts.get(o.id, (0, 0))[1] for f in run.scans)
        r = o.rectangle
        objects.append(
            {
                "id": o.id,
                "type": o.type.value,
                "corners": r.corners().round(6).tolist(),
                "width": round(r.width, 6),
                "height": round(r.height, 6),
                "plane": [round(v, 9) for v in r.plane.as_tuple()],
                "n_surface": n_surface,
                "n_behind": n_behind,
                "checks": o.checks_dict(run.config.checks),
                "seen_in": o.seen_in,
                "seen_in_names": [by_index.get(i, str(i)) for i in o.seen_in],
                "observations": o.observations,
                "type_score": round(o.score, 6),
                "grown_area_m2": round(o.grown_area, 6),
                "detections": [
                    {
                        "scan": d.scan,
                        "name": d.name,
                        "id": d.object.id,
                        "type": d.object.type.value,
                        "width": round(d.object.width, 6),
                        "height": round(d.object.height, 6),
                    }
                    for d in o.detections
                ],
            }
        )
    return {
        "objects": objects,
        "scans": names,
        "timing_ms": {k: round(v, 3) for k, v in (timing_ms or {}).items()},
        "config": run.config.model_dump(mode="json"),
    }


def fused_map(scans: list[FinalScan], phantoms: Phantoms = Phantoms.RESTORE) -> ScanTuple:
    """One cloud of all scans (common frame): fields ``label`` and ``scan`` (its index)."""
    xyz, inten, echo, label, index = [], [], [], [], []
    for f in scans:
        keep = np.isin(f.labels, MAP_LABELS)
        mirrored = f.labels == Label.MIRRORED
        if phantoms is Phantoms.RESTORE:
            keep |= mirrored
        pos = np.where(mirrored[:, None], f.corrected, f.scan.xyz)
        xyz.append(pos[keep])
        inten.append(f.scan.intensity[keep])
        echo.append(f.scan.echo[keep])
        label.append(f.labels[keep])
        index.append(np.full(int(keep.sum()), f.index, np.uint32))
    if not scans:
        return ScanTuple.from_arrays(np.zeros((0, 3)))
    return ScanTuple.from_arrays(
        np.vstack(xyz),
        np.concatenate(inten),
        np.concatenate(echo),
        None,
        {"label": np.concatenate(label), "scan": np.concatenate(index)},
        Pose(),
    )
