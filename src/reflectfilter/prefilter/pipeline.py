"""The 3D-Reflection-Pre-Filter (Algorithm 1), built from its stages.

>>> import numpy as np
>>> scan = ScanTuple.from_arrays(np.random.default_rng(0).random((500, 3)) + 1.0,
...                              intensity=np.ones(500), echo=np.ones(500), beam=np.arange(500))
>>> result = PreFilter().process(scan)
>>> result.objects
[]
"""

from __future__ import annotations

import functools
from contextlib import AbstractContextManager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

from reflectfilter.config import Config
from reflectfilter.errors import ScanDataError
from reflectfilter.labels import Label
from reflectfilter.prefilter.clean import clean_scan_tuple
from reflectfilter.prefilter.objects import Candidates, DetectedObject
from reflectfilter.prefilter.outlier import outlier
from reflectfilter.prefilter.pulses import pulse_ids
from reflectfilter.prefilter.range_filter import outside_box, scan_ranges
from reflectfilter.prefilter.reflections import identify_reflections
from reflectfilter.prefilter.separate import separate_objects
from reflectfilter.prefilter.timing import Timer
from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.geometry import FloatArray

#: Output fields the filter adds; input fields of these names are kept as ``<name>_input``.
OUTPUT_FIELDS = ("label", "rx", "ry", "rz")
#: Beyond this distance from the origin (metres) float32 rounds a coordinate by more than half
#: a millimetre, the range resolution of the scanners (integer millimetres): corrected points
#: there are written as float64 (a scan in UTM coordinates would move by up to 0.25 m).
FLOAT32_REACH = 8192.0


def _needs_float64(points: FloatArray) -> bool:
    """Whether float32 would round some finite coordinate by more than half a millimetre.

    >>> _needs_float64(np.array([[100.0, 5.0, 1.0]])), _needs_float64(np.array([[5e5, 0, 0]]))
    (False, True)
    """
    finite = points[np.isfinite(points)]
    return bool(finite.size and float(np.abs(finite).max()) >= FLOAT32_REACH)


@dataclass(slots=True)
class Result:
    """Per-point labels and corrected positions aligned with the input, objects and timings."""

    labels: NDArray[np.uint8]
    corrected: FloatArray
    objects: list[DetectedObject]
    timing_ms: dict[str, float] = field(default_factory=dict)
    config: Config = field(default_factory=Config)
    #: Peak resident memory per stage (MB), and ``process``: the process's peak up to the end
    #: of the last stage (:class:`reflectfilter.prefilter.timing.Timer`); empty where unknown.
    memory_mb: dict[str, float] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        """Number of points per label name."""
        hist = np.bincount(self.labels, minlength=len(Label))
        return {lab.name.lower(): int(hist[lab]) for lab in Label}

    def labelled_scan(self, scan: ScanTuple) -> ScanTuple:
        """The input scan with ``label`` and ``rx ry rz`` added: the output scan."""
        fields = {(f"{k}_input" if k in OUTPUT_FIELDS else k): v for k, v in scan.fields.items()}
        fields["label"] = self.labels
        dtype = np.float64 if _needs_float64(self.corrected) else np.float32
        for axis, name in enumerate(("rx", "ry", "rz")):
            fields[name] = self.corrected[:, axis].astype(dtype)
        return ScanTuple(
            scan.xyz, scan.intensity, scan.echo, scan.beam, fields, scan.viewpoint, scan.aliases
        )

    def objects_json(self) -> dict[str, Any]:
        return {
            # Corners, planes and registrations are all in the frame of the input points.
            "frame": "points",
            "objects": [o.to_dict() for o in self.objects],
            "timing_ms": {k: round(v, 3) for k, v in self.timing_ms.items()},
            "memory_mb": {k: round(v, 1) for k, v in self.memory_mb.items()},
            "config": self.config.model_dump(mode="json"),
        }


@functools.cache
def _blas_controller() -> ThreadpoolController:
    return ThreadpoolController()  # inspecting the loaded libraries costs ms: once


def _one_blas_thread() -> AbstractContextManager[object]:
    limit: AbstractContextManager[object] = _blas_controller().limit(limits=1, user_api="blas")
    return limit


class PreFilter:
    """The pre-filter; one instance can process many scans with the same configuration."""

    def __init__(self, config: Config | None = None) -> None:
        self.config = config or Config()

    def process(self, scan: ScanTuple) -> Result:
        """Label every point of ``scan`` and find its mirrors and glass panes.

        The work is done in the sensor frame, so that a scan gives the same labels in any
        frame (voxel grids and hashes are not rotation invariant); corrected positions and
        objects (rectangles and registrations) come back in the frame of the points.
        """
        if len(scan) == 0:
            raise ScanDataError("scan has no points")
        # Every product here is of n × 3 points with 3 × k: BLAS threads gain nothing on
        # them and, beside numba's threads (or a second worker), spin for the cores; on a
        # loaded machine a (n × 3) @ (3 × 3) then took 10-50 ms instead of 0.5.
        with _one_blas_thread():
            return self._process_in_frame(scan)

    def _process_in_frame(self, scan: ScanTuple) -> Result:
        if scan.viewpoint.is_identity():
            return self._process(scan)
        # Corrected points start as the input's own; only the moved ones come back.
        result = self._process(scan.in_sensor_frame(), scan.xyz)
        rot, trans = scan.viewpoint.rotation_matrix(), scan.viewpoint.translation
        corrected = result.corrected
        moved = result.labels == Label.MIRRORED
        corrected[moved] = corrected[moved] @ rot.T + trans
        objects = [
            replace(
                o,
                rectangle=o.rectangle.transformed(rot, trans),
                checks=o.checks.transformed(rot, trans),
            )
            for o in result.objects
        ]
        return Result(
            result.labels, corrected, objects, result.timing_ms, result.config, result.memory_mb
        )

    def _process(self, scan: ScanTuple, unmoved: FloatArray | None = None) -> Result:
        """Algorithm 1 in the frame of ``scan``; corrected points are a copy of ``unmoved``
        (default: the scan's points) with the mirrored ones moved back, in this frame."""
        cfg = self.config
        timer = Timer()
        n = len(scan)
        xyz = scan.xyz
        labels = np.full(n, Label.FILTERED, np.uint8)
        corrected = (xyz if unmoved is None else unmoved).copy()

        with timer.stage("distance_threshold"):  # line 3
            ranges, in_range = scan_ranges(scan, cfg.range_filter)  # inf where not finite
        with timer.stage("box"):  # line 4
            in_range &= outside_box(xyz, scan.viewpoint, cfg.box_filter)
            in_range_idx = np.flatnonzero(in_range)
        with timer.stage("outlier"):  # line 5
            everything = in_range_idx.size == n  # no copy of the points then
            keep = outlier(
                xyz if everything else xyz[in_range_idx],
                ranges if everything else ranges[in_range_idx],
                cfg.outlier,
                cfg.sensor,
            )
            inliers = in_range_idx[keep]
            labels[inliers] = Label.VALID
        with timer.stage("identify_reflections"):  # line 6
            pulse = pulse_ids(scan)
            refl = identify_reflections(pulse[inliers], ranges[inliers], cfg.reflections)

        objects: list[DetectedObject] = []
        # Line 7 ends a scan with too few pulses of several echoes; a mirror without a
        # surface echo gives none (its phantoms come alone), so the search for those runs
        # on every scan.
        if refl.n_affected >= cfg.objects.n_object or cfg.objects.echoless_mirrors:
            with timer.stage("surface_outlier"):  # line 8
                surface = inliers[refl.surface]
                ok = outlier(xyz[surface], ranges[surface], cfg.surface_outlier, cfg.sensor)
                surface = surface[ok]
            affected = np.zeros(n, np.bool_)
            affected[inliers[refl.affected]] = True
            cands = Candidates(
                scan, ranges, pulse, labels == Label.VALID, in_range, affected, surface
            )
            objects = separate_objects(cands, cfg, timer)  # line 9
            if objects:
                with timer.stage("clean_scan_tuple"):  # line 10
                    clean_scan_tuple(labels, corrected, xyz, objects)
        timer.ms["total"] = sum(timer.ms.values())
        return Result(labels, corrected, objects, timer.ms, cfg, timer.memory_mb)
