"""The 3D-Reflection-Pre-Filter (Algorithm 1), built from its stages.

>>> import numpy as np
>>> scan = ScanTuple.from_arrays(np.random.default_rng(0).random((500, 3)) + 1.0,
...                              intensity=np.ones(500), echo=np.ones(500), beam=np.arange(500))
>>> result = PreFilter().process(scan)
>>> result.objects
[]
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.errors import ScanDataError
from reflectfilter.labels import Label, ObjectType
from reflectfilter.prefilter.checks import IcpTarget, TypeChecks
from reflectfilter.prefilter.clean import clean_scan_tuple
from reflectfilter.prefilter.objects import identify_objects
from reflectfilter.prefilter.outlier import outlier
from reflectfilter.prefilter.pulses import pulse_ids
from reflectfilter.prefilter.range_filter import outside_box, scan_ranges
from reflectfilter.prefilter.reflections import identify_reflections
from reflectfilter.prefilter.separate import FoundObject, separate_objects
from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.geometry import FloatArray, Rectangle

#: Output fields the filter adds; input fields of these names are kept as ``<name>_input``.
OUTPUT_FIELDS = ("label", "rx", "ry", "rz")


@dataclass(frozen=True, slots=True)
class DetectedObject:
    """A mirror or glass pane found in one scan."""

    id: int
    type: ObjectType
    rectangle: Rectangle
    n_surface: int
    n_behind: int
    checks: TypeChecks
    #: Indices of the scan's points on the object and behind it in its vision cone.
    surface: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp), repr=False)
    behind: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp), repr=False)

    @property
    def width(self) -> float:
        return self.rectangle.width

    @property
    def height(self) -> float:
        return self.rectangle.height

    def to_dict(self) -> dict[str, Any]:
        c = self.checks
        return {
            "id": self.id,
            "type": self.type.value,
            "corners": self.rectangle.corners().round(6).tolist(),
            "width": round(self.width, 6),
            "height": round(self.height, 6),
            "plane": [round(v, 9) for v in self.rectangle.plane.as_tuple()],
            "n_surface": self.n_surface,
            "n_behind": self.n_behind,
            "checks": {
                "mean_intensity_factor": {
                    "value": c.mean_intensity_factor.value,
                    "vote": c.mean_intensity_factor.vote.value,
                },
                "transformation": {
                    "rotation_deg": list(c.transformation.rotation_deg),
                    "translation_m": list(c.transformation.translation_m),
                    "fitness": c.transformation.fitness,
                    "converged": c.transformation.converged,
                    "vote": c.transformation.vote.value,
                },
                "intensity_variation": {
                    "value": c.intensity_variation.value,
                    "vote": c.intensity_variation.vote.value,
                },
            },
        }


@dataclass(slots=True)
class Result:
    """Per-point labels and corrected positions aligned with the input, objects and timings."""

    labels: NDArray[np.uint8]
    corrected: FloatArray
    objects: list[DetectedObject]
    timing_ms: dict[str, float] = field(default_factory=dict)
    config: Config = field(default_factory=Config)

    def counts(self) -> dict[str, int]:
        """Number of points per label name."""
        hist = np.bincount(self.labels, minlength=len(Label))
        return {lab.name.lower(): int(hist[lab]) for lab in Label}

    def labelled_scan(self, scan: ScanTuple) -> ScanTuple:
        """The input scan with ``label`` and ``rx ry rz`` added (SPEC §2)."""
        fields = {(f"{k}_input" if k in OUTPUT_FIELDS else k): v for k, v in scan.fields.items()}
        fields["label"] = self.labels
        for axis, name in enumerate(("rx", "ry", "rz")):
            fields[name] = self.corrected[:, axis].astype(np.float32)
        return ScanTuple(
            scan.xyz, scan.intensity, scan.echo, scan.beam, fields, scan.viewpoint, scan.aliases
        )

    def objects_json(self) -> dict[str, Any]:
        return {
            "objects": [o.to_dict() for o in self.objects],
            "timing_ms": {k: round(v, 3) for k, v in self.timing_ms.items()},
            "config": self.config.model_dump(mode="json"),
        }


class _Timer:
    def __init__(self) -> None:
        self.ms: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        yield
        self.ms[name] = self.ms.get(name, 0.0) + (time.perf_counter() - t0) * 1e3


class PreFilter:
    """The pre-filter; one instance can process many scans with the same configuration."""

    def __init__(self, config: Config | None = None) -> None:
        self.config = config or Config()

    def process(self, scan: ScanTuple) -> Result:
        """Label every point of ``scan`` and find its mirrors and glass panes.

        The work is done in the sensor frame, so that a scan gives the same labels in any
        frame (voxel grids and hashes are not rotation invariant); corrected positions and
        objects come back in the frame of the points. ICP matrices stay in the sensor frame.
        """
        if len(scan) == 0:
            raise ScanDataError("scan has no points")
        if scan.viewpoint.is_identity():
            return self._process(scan)
        # Corrected points start as the input's own; only the moved ones come back.
        result = self._process(scan.in_sensor_frame(), scan.xyz)
        rot, trans = scan.viewpoint.rotation_matrix(), scan.viewpoint.translation
        corrected = result.corrected
        moved = result.labels == Label.MIRRORED
        corrected[moved] = corrected[moved] @ rot.T + trans
        objects = [
            replace(o, rectangle=o.rectangle.transformed(rot, trans)) for o in result.objects
        ]
        return Result(result.labels, corrected, objects, result.timing_ms, result.config)

    def _process(self, scan: ScanTuple, unmoved: FloatArray | None = None) -> Result:
        """The pipeline in the frame of ``scan``; corrected points are a copy of ``unmoved``
        (default: the scan's points) with the mirrored ones moved back, in this frame."""
        cfg = self.config
        timer = _Timer()
        n = len(scan)
        xyz, origin = scan.xyz, scan.origin
        labels = np.full(n, Label.FILTERED, np.uint8)
        corrected = (xyz if unmoved is None else unmoved).copy()

        with timer.stage("distance_threshold"):
            ranges, in_range = scan_ranges(scan, cfg.range_filter)  # inf where not finite
        with timer.stage("box"):
            in_range &= outside_box(xyz, scan.viewpoint, cfg.box_filter)
            candidates = np.flatnonzero(in_range)
        with timer.stage("outlier"):
            everything = candidates.size == n  # no copy of the points then
            keep = outlier(
                xyz if everything else xyz[candidates],
                ranges if everything else ranges[candidates],
                cfg.outlier,
                cfg.sensor,
            )
            kept = candidates[keep]
            labels[kept] = Label.VALID
        with timer.stage("identify_reflections"):
            pulse = pulse_ids(scan)
            refl = identify_reflections(pulse[kept], ranges[kept], cfg.reflections)

        found: list[FoundObject] = []
        if refl.n_affected >= cfg.objects.n_object:
            with timer.stage("surface_outlier"):
                surface = kept[refl.surface]
                ok = outlier(xyz[surface], ranges[surface], cfg.surface_outlier, cfg.sensor)
                surface = surface[ok]
            with timer.stage("identify_objects"):
                rng = np.random.default_rng(cfg.seed)
                planes = identify_objects(
                    xyz[surface], ranges[surface], origin, cfg.objects, cfg.sensor, rng
                )
            if planes:
                with timer.stage("separate_objects"):
                    kept_mask = labels == Label.VALID
                    affected = np.zeros(n, np.bool_)
                    affected[kept[refl.affected]] = True
                    target_mask = kept_mask & ~affected
                    target_mask[surface] = False
                    target = IcpTarget(xyz, cfg.checks.icp_target_voxel, target_mask)
                    relabel = np.zeros(n, np.bool_)
                    relabel[candidates] = True
                    found = separate_objects(
                        scan,
                        planes,
                        xyz[surface],
                        kept_mask,
                        relabel,
                        affected,
                        target,
                        cfg,
                        pulse,
                    )
                with timer.stage("clean_scan_tuple"):
                    clean_scan_tuple(labels, corrected, xyz, found)
        objects = [
            DetectedObject(
                i,
                f.type,
                f.rectangle,
                int(f.surface.size),
                int(f.behind.size),
                f.checks,
                f.surface,
                f.behind,
            )
            for i, f in enumerate(found)
        ]
        timer.ms["total"] = sum(timer.ms.values())
        return Result(labels, corrected, objects, timer.ms, cfg)
