"""Ground truth of a simulated scan, aligned point by point with its :class:`ScanTuple`.

``save_truth(prefix, sim)`` writes ``<prefix>.truth.npz`` (per-point arrays) and
``<prefix>.truth.json`` (objects, scene, seed, sensor); :func:`load_truth` reads them back.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import ScanFormatError
from reflectfilter.io import atomic_write
from reflectfilter.scan import ScanTuple

FloatArray = NDArray[np.float64]
TRUTH_FORMAT = "reflectfilter-sim-truth/1"


class TruthClass(IntEnum):
    """What produced a simulated point (stored as uint8)."""

    REAL = 0  #: an ordinary surface hit on a direct path
    ON_MIRROR = 1  #: the echo of a mirror's own surface (dust, or the specular spot)
    ON_GLASS = 2  #: the echo of a glass pane's surface (near perpendicular incidence)
    PHANTOM = 3  #: light reflected by a mirror (or glass): measured where nothing is
    BEHIND_GLASS = 4  #: a real surface measured through glass
    EDGE = 5  #: a further echo of an ordinary surface: the beam footprint split at an edge


@dataclass(frozen=True, slots=True)
class TrueObject:
    """A mirror or glass pane of the scene, in the SPEC's object layout."""

    id: int
    type: str  # "mirror" | "glass"
    name: str
    corners: FloatArray  # (4, 3), counter-clockwise seen from the front (the normal's side)
    width: float
    height: float
    plane: FloatArray  # (a, b, c, d): unit normal (a, b, c), a·x + b·y + c·z + d = 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "type": self.type,
            "name": self.name,
            "corners": self.corners.tolist(),
            "width": self.width,
            "height": self.height,
            "plane": self.plane.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrueObject:
        corners = np.asarray(d["corners"], dtype=np.float64)
        plane = np.asarray(d["plane"], dtype=np.float64)
        if corners.shape != (4, 3) or plane.shape != (4,):
            raise ValueError("object needs 4 corners of 3 values and 4 plane values")
        return cls(
            int(d["id"]),
            str(d["type"]),
            str(d.get("name", "")),
            corners,
            float(d["width"]),
            float(d["height"]),
            plane,
        )


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """Per point: class, true position (for a phantom: where the light really hit) and the id of
    the mirror or glass object involved (-1 for none); plus the scene's true objects."""

    cls: NDArray[np.uint8]
    true_xyz: FloatArray
    object_id: NDArray[np.int32]
    objects: list[TrueObject] = field(default_factory=list)
    scene: str = ""
    seed: int | None = None
    sensor: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        n = self.cls.shape[0]
        if self.true_xyz.shape != (n, 3) or self.object_id.shape != (n,):
            raise ValueError(
                f"truth arrays disagree: cls {self.cls.shape}, true_xyz {self.true_xyz.shape}, "
                f"object_id {self.object_id.shape}"
            )

    def __len__(self) -> int:
        return int(self.cls.shape[0])

    def counts(self) -> dict[str, int]:
        """Points per truth class, by class name."""
        c = np.bincount(self.cls, minlength=len(TruthClass))
        return {k.name: int(c[k]) for k in TruthClass}


@dataclass(frozen=True, slots=True)
class SimulatedScan:
    """A simulated scan and its ground truth, aligned point by point."""

    scan: ScanTuple
    truth: GroundTruth


def _truth_paths(path: str | os.PathLike[str]) -> tuple[Path, Path]:
    p = str(path)
    for suffix in (".truth.npz", ".truth.json"):
        if p.endswith(suffix):
            p = p[: -len(suffix)]
    return Path(p + ".truth.npz"), Path(p + ".truth.json")


def save_truth(path_prefix: str | os.PathLike[str], sim: SimulatedScan) -> tuple[Path, Path]:
    """Write ``<prefix>.truth.npz`` and ``<prefix>.truth.json``; returns both paths.

    Both files appear whole or neither does (:class:`OutputError` naming the file).
    """
    npz, js = _truth_paths(path_prefix)
    t = sim.truth
    meta = {
        "format": TRUTH_FORMAT,
        "scene": t.scene,
        "seed": t.seed,
        "n_points": len(t),
        "classes": {k.name: int(k) for k in TruthClass},
        "counts": t.counts(),
        "sensor": t.sensor,
        "objects": [o.to_dict() for o in t.objects],
    }
    with atomic_write(npz) as tmp, open(tmp, "wb") as fh:
        # A file object: given a name, numpy would append ".npz" to the temporary one.
        np.savez_compressed(fh, cls=t.cls, true_xyz=t.true_xyz, object_id=t.object_id)
    try:
        with atomic_write(js) as tmp:
            tmp.write_text(json.dumps(meta, indent=1))
    except BaseException:
        npz.unlink(missing_ok=True)
        raise
    return npz, js


def load_truth(path: str | os.PathLike[str]) -> GroundTruth:
    """Read the ground truth written by :func:`save_truth` (give the prefix or either file)."""
    npz, js = _truth_paths(path)
    try:
        meta = json.loads(js.read_text())
        with np.load(npz) as z:
            cls = np.asarray(z["cls"], dtype=np.uint8)
            true_xyz = np.asarray(z["true_xyz"], dtype=np.float64)
            object_id = np.asarray(z["object_id"], dtype=np.int32)
    except FileNotFoundError as exc:
        raise ScanFormatError(f"{exc.filename}: ground truth file not found") from None
    except (OSError, ValueError, KeyError) as exc:
        raise ScanFormatError(f"{npz} / {js}: not a readable ground truth: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != TRUTH_FORMAT:
        raise ScanFormatError(f"{js}: not a reflectfilter ground truth ('format' is missing)")
    try:
        objects = [TrueObject.from_dict(o) for o in meta.get("objects", [])]
        return GroundTruth(
            cls,
            true_xyz,
            object_id,
            objects,
            str(meta.get("scene", "")),
            meta.get("seed"),
            meta.get("sensor"),
        )
    except (ValueError, KeyError, TypeError) as exc:
        raise ScanFormatError(f"{js}: bad ground truth: {exc}") from None
