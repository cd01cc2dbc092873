"""Evaluation on simulated scans: the filter's labels against the simulator's truth."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.eval.metrics import ObjectMatch, PointReport, match_objects, point_report
from reflectfilter.labels import Label
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.sim import GroundTruth, SimulatedScan, TruthClass, load_scene, simulate

#: The label the filter should give each truth class.
EXPECTED_LABEL = {
    TruthClass.REAL: Label.VALID,
    TruthClass.ON_MIRROR: Label.MIRROR_SURFACE,
    TruthClass.ON_GLASS: Label.GLASS_SURFACE,
    TruthClass.PHANTOM: Label.MIRRORED,
    TruthClass.BEHIND_GLASS: Label.BEHIND_GLASS,
    TruthClass.EDGE: Label.VALID,  # a real surface: an edge's second echo is no reflection
}


def truth_labels(truth: GroundTruth) -> NDArray[np.uint8]:
    """The truth in the output's label space."""
    lut = np.zeros(max(TruthClass) + 1, np.uint8)
    for cls, lab in EXPECTED_LABEL.items():
        lut[cls] = lab
    out: NDArray[np.uint8] = lut[truth.cls]
    return out


@dataclass(slots=True)
class ScanEvaluation:
    """One simulated scan, filtered and scored."""

    scene: str
    seed: int
    points: PointReport
    objects: list[ObjectMatch]
    false_objects: int
    found: list[dict[str, Any]]
    timing_ms: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "scene": self.scene,
            "seed": self.seed,
            "points": self.points.as_dict(),
            "objects": [
                {
                    "true_type": m.true_type,
                    "true_size": m.true_size,
                    "found_type": m.found_type,
                    "found_size": m.found_size,
                    "plane_angle_deg": m.plane_angle_deg,
                    "plane_offset_m": m.plane_offset_m,
                }
                for m in self.objects
            ],
            "false_objects": self.false_objects,
            "found": self.found,
            "timing_ms": self.timing_ms,
        }


def evaluate_result(sim: SimulatedScan, result: Result, scene: str, seed: int) -> ScanEvaluation:
    """Score a filter result against the simulated truth."""
    truth = truth_labels(sim.truth)
    report = point_report(truth, result.labels, result.corrected, sim.truth.true_xyz)
    found = [o.to_dict() for o in result.objects]
    matches, false_objects = match_objects([o.to_dict() for o in sim.truth.objects], found)
    return ScanEvaluation(scene, seed, report, matches, false_objects, found, result.timing_ms)


def evaluate_scene(scene: str, seed: int, config: Config | None = None) -> ScanEvaluation:
    """Simulate ``scene`` with ``seed``, filter it and score the result."""
    sim = simulate(load_scene(scene), seed=seed)
    result = PreFilter(config).process(sim.scan)
    return evaluate_result(sim, result, scene, seed)
