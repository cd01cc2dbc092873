"""Evaluation of the Post-Filter on simulated trajectories and on real sequences.

Simulated: a trajectory is simulated seed by seed, every scan pre-filtered, the sequence
post-filtered; the figures are pooled over all scans of the history and set beside the
single scans' (the pre-filter alone). Glass: the share of each true pane's area that a fused
glass object covers within 5 cm of the pane's plane (sampled on a 1 cm grid). Mirror: every
phantom of every scan labelled mirrored.

Real (3DRef): the frames with their poses, single frames against the fused result, on the four
figures of the real-data issue (label 5 as mirrored, label 6 kept, label 2 as a surface, label 1
false alarms).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rich.table import Table

from reflectfilter.config import Config
from reflectfilter.errors import ScanDataError, ScanFormatError
from reflectfilter.eval.metrics import PointReport, point_report
from reflectfilter.eval.report import fmt, target_table
from reflectfilter.eval.simulated import truth_labels
from reflectfilter.postfilter import PostFilterRun, postfilter_sequence
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.scan import ScanTuple
from reflectfilter.sim.sensor import SensorModel
from reflectfilter.sim.trajectory import load_trajectory, simulate_trajectory
from reflectfilter.sim.truth import SimulatedScan, TrueObject
from reflectfilter.spatial.geometry import FloatArray, Rectangle

#: A fused pane counts where it lies within this distance of the true pane's plane.
COVER_OFFSET = 0.05
COVER_STEP = 0.01


def _object_summaries(run: PostFilterRun) -> list[dict[str, Any]]:
    """Type, size and the scans it was seen in, per fused object."""
    return [
        {
            "type": o.type.value,
            "width": o.rectangle.width,
            "height": o.rectangle.height,
            "seen_in": o.seen_in,
        }
        for o in run.objects
    ]


def true_samples(obj: TrueObject, step: float = COVER_STEP) -> FloatArray:
    """Points on a true object's rectangle, one per ``step`` × ``step`` cell (cell centres)."""
    c = obj.corners
    e1, e2 = c[1] - c[0], c[3] - c[0]
    n1 = max(1, round(float(np.linalg.norm(e1)) / step))
    n2 = max(1, round(float(np.linalg.norm(e2)) / step))
    a, b = np.meshgrid((np.arange(n1) + 0.5) / n1, (np.arange(n2) + 0.5) / n2, indexing="ij")
    out: FloatArray = c[0] + a.reshape(-1, 1) * e1 + b.reshape(-1, 1) * e2
    return out


def covered(samples: FloatArray, rects: Sequence[Rectangle], offset: float) -> NDArray[np.bool_]:
    """Samples inside any of the rectangles and within ``offset`` of its plane."""
    out = np.zeros(samples.shape[0], np.bool_)
    for r in rects:
        near = np.abs(r.plane.signed_distance(samples)) <= offset
        out |= near & r.contains(r.plane.project(samples))
    return out


def coverage(obj: TrueObject, rects: Sequence[Rectangle], offset: float = COVER_OFFSET) -> float:
    """Share of a true object's area covered by the rectangles (within ``offset`` of them)."""
    return float(covered(true_samples(obj), rects, offset).mean())


def area_precision(
    rects: Sequence[Rectangle], truths: Sequence[TrueObject], offset: float = COVER_OFFSET
) -> float:
    """Share of the rectangles' area that lies on a true object of the same kind (NaN if none)."""
    total, on = 0, 0
    for r in rects:
        fake = TrueObject(-1, "", "", r.corners(), r.width, r.height, np.zeros(4))
        s = true_samples(fake)
        hit = np.zeros(s.shape[0], np.bool_)
        for t in truths:
            n = t.plane[:3]
            near = np.abs(s @ n + t.plane[3]) <= offset
            c = t.corners
            e1, e2 = c[1] - c[0], c[3] - c[0]
            a = (s - c[0]) @ e1 / (e1 @ e1)
            b = (s - c[0]) @ e2 / (e2 @ e2)
            hit |= near & (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
        total += s.shape[0]
        on += int(hit.sum())
    return on / total if total else float("nan")


@dataclass(slots=True)
class TrajectoryEvaluation:
    """One simulated trajectory and seed: single scans and the post-filter, scored."""

    trajectory: str
    seed: int
    n_scans: int
    single: PointReport  #: the pre-filter's labels, pooled over all scans
    fused: PointReport  #: the post-filter's labels, pooled over all scans
    per_scan_recall: list[float]  #: post-filter mirrored recall in each scan
    coverage_single: dict[str, float]  #: per true glass pane: best one scan's glass objects
    coverage_fused: dict[str, float]  #: per true glass pane: the fused glass objects
    area_precision: float  #: share of the fused glass area that lies on a true pane
    objects: list[dict[str, Any]]
    timing_ms: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "trajectory": self.trajectory,
            "seed": self.seed,
            "n_scans": self.n_scans,
            "single": self.single.as_dict(),
            "fused": self.fused.as_dict(),
            "per_scan_recall": self.per_scan_recall,
            "coverage_single": self.coverage_single,
            "coverage_fused": self.coverage_fused,
            "area_precision": self.area_precision,
            "objects": self.objects,
            "timing_ms": self.timing_ms,
        }


def _pooled(
    sims: Sequence[SimulatedScan], labels: Sequence[NDArray[np.uint8]], corr: Sequence[FloatArray]
) -> PointReport:
    return point_report(
        np.concatenate([truth_labels(s.truth) for s in sims]),
        np.concatenate(list(labels)),
        np.concatenate(list(corr)),
        np.concatenate([s.truth.true_xyz for s in sims]),
    )


def score_run(
    name: str,
    seed: int,
    sims: Sequence[SimulatedScan],
    results: Sequence[Result],
    run: PostFilterRun,
    timing_ms: dict[str, float] | None = None,
) -> TrajectoryEvaluation:
    """Score single scans and the post-filter of one simulated sequence."""
    single = _pooled(sims, [r.labels for r in results], [r.corrected for r in results])
    fused = _pooled(sims, [f.labels for f in run.scans], [f.corrected for f in run.scans])
    per_scan = [
        point_report(truth_labels(s.truth), f.labels).mirrored_recall
        for s, f in zip(sims, run.scans, strict=True)
    ]
    glass_true = [o for o in sims[0].truth.objects if o.type == "glass"]
    fused_glass = [o.rectangle for o in run.objects if o.type.value == "glass"]
    cov_single = {
        t.name: max(
            (
                coverage(t, [o.rectangle for o in r.objects if o.type.value == "glass"])
                for r in results
            ),
            default=0.0,
        )
        for t in glass_true
    }
    cov_fused = {t.name: coverage(t, fused_glass) for t in glass_true}
    objs = _object_summaries(run)
    return TrajectoryEvaluation(
        name,
        seed,
        len(sims),
        single,
        fused,
        per_scan,
        cov_single,
        cov_fused,
        area_precision(fused_glass, glass_true),
        objs,
        timing_ms or {},
    )


def evaluate_trajectory(
    name: str, seed: int, config: Config | None = None, sensor: SensorModel | None = None
) -> TrajectoryEvaluation:
    """Simulate a trajectory with ``seed``, pre-filter and post-filter it, score both."""
    traj = load_trajectory(name)
    t0 = time.perf_counter()
    sims = simulate_trajectory(traj, sensor, seed)
    t1 = time.perf_counter()
    pf = PreFilter(config)
    results = [pf.process(s.scan) for s in sims]
    t2 = time.perf_counter()
    run = postfilter_sequence([s.scan for s in sims], pf.config, results=results)
    t3 = time.perf_counter()
    timing = {
        "simulate": (t1 - t0) * 1e3,
        "prefilter": (t2 - t1) * 1e3,
        "postfilter": (t3 - t2) * 1e3,
    }
    return score_run(traj.name, seed, sims, results, run, timing)


# --- targets ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TrajectoryTarget:
    trajectory: str
    name: str
    goal: str
    measure: Callable[[TrajectoryEvaluation], float]
    passes: Callable[[float], bool]


def _worst(values: dict[str, float]) -> float:
    return min(values.values()) if values else float("nan")


TRAJECTORY_TARGETS: list[TrajectoryTarget] = [
    TrajectoryTarget(
        "corridor-glass-doors",
        "fused glass area covers each door",
        ">= 0.80",
        lambda e: _worst(e.coverage_fused),
        lambda v: v >= 0.80,
    ),
    TrajectoryTarget(
        "mirror-pass",
        "mirrored recall, all scans",
        ">= 0.98",
        lambda e: e.fused.mirrored_recall,
        lambda v: v >= 0.98,
    ),
    TrajectoryTarget(
        "mirror-pass",
        "mirrored precision, all scans",
        ">= 0.95",
        lambda e: e.fused.mirrored_precision,
        lambda v: v >= 0.95,
    ),
]


def trajectory_target_rows(evals: Sequence[TrajectoryEvaluation]) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for t in TRAJECTORY_TARGETS:
        group = [e for e in evals if e.trajectory == t.trajectory]
        if not group:
            continue
        values = [t.measure(e) for e in group]
        ok = [t.passes(v) for v in values]
        rows.append(
            {
                "trajectory": t.trajectory,
                "target": t.name,
                "goal": t.goal,
                "seeds": [e.seed for e in group],
                "values": values,
                "met": all(ok),
                "seeds_passed": sum(ok),
            }
        )
    return rows


def trajectory_table(evals: Sequence[TrajectoryEvaluation]) -> Table:
    """One row per trajectory and seed: single scans (pre-filter) → fused (post-filter)."""
    table = Table(
        title="Post-filter on simulated trajectories: single scans → fused", title_justify="left"
    )
    for col in (
        "trajectory",
        "seed",
        "scans",
        "door area covered",
        "fused area on glass",
        "mirrored R",
        "mirrored P",
        "min R per scan",
        "behind-glass kept",
        "false alarm",
        "back-proj. m",
        "fused objects",
        "post ms",
    ):
        table.add_column(col, justify="left" if col in ("trajectory", "fused objects") else "right")
    for e in evals:
        s, f = e.single, e.fused
        cov = " / ".join(
            f"{fmt(e.coverage_single[k])} → {fmt(e.coverage_fused[k])}" for k in e.coverage_fused
        )
        objs = ", ".join(
            f"{o['type']} {o['width']:.2f}x{o['height']:.2f} ({len(o['seen_in'])})"
            for o in e.objects
        )
        rec = [r for r in e.per_scan_recall if not np.isnan(r)]
        table.add_row(
            e.trajectory,
            str(e.seed),
            str(e.n_scans),
            cov or "-",
            fmt(e.area_precision),
            f"{fmt(s.mirrored_recall)} → {fmt(f.mirrored_recall)}",
            f"{fmt(s.mirrored_precision)} → {fmt(f.mirrored_precision)}",
            fmt(min(rec)) if rec else "-",
            f"{fmt(s.behind_glass_kept)} → {fmt(f.behind_glass_kept)}",
            f"{fmt(s.real_false_alarm, 4)} → {fmt(f.real_false_alarm, 4)}",
            f"{fmt(s.backprojection_median_m)} → {fmt(f.backprojection_median_m)}",
            objs or "-",
            fmt(e.timing_ms.get("postfilter"), 0),
        )
    return table


def trajectory_target_table(rows: Sequence[dict[str, Any]]) -> Table:
    return target_table(rows, "trajectory", "Post-filter targets (every seed must pass)")


# --- real sequences --------------------------------------------------------------------------

#: The four figures of the real-data issue (label 5 as recall and precision), as
#: :class:`reflectfilter.eval.real.Figures` names them, with the names printed.
REAL_FIGURES = {
    "reflections_recall": "label 5 mirrored R",
    "reflections_precision": "label 5 mirrored P",
    "behind_kept": "label 6 kept",
    "glass_surface": "label 2 surface",
    "ordinary_false_alarm": "label 1 false alarm",
}


def real_figures(truth: NDArray[np.uint8], pred: NDArray[np.uint8]) -> dict[str, float]:
    """The figures of :mod:`reflectfilter.eval.real` (the real-data issue's own)."""
    from reflectfilter.eval.real import Figures

    f = Figures.of(point_report(truth, pred)).as_dict()
    return {k: float(f[k]) for k in REAL_FIGURES}


def builtin_or_all(names: Sequence[str]) -> list[str]:
    """The trajectories named, or every built-in one for none or ``all``."""
    from reflectfilter.sim.trajectory import builtin_trajectories

    if not names or list(names) == ["all"]:
        return builtin_trajectories()
    return list(names)


@dataclass(slots=True)
class RealEvaluation:
    """A labelled real sequence with poses: each frame alone and the fused result."""

    names: list[str]
    single: list[dict[str, float]]
    fused: list[dict[str, float]]
    single_total: dict[str, float]
    fused_total: dict[str, float]
    objects: list[dict[str, Any]]

    def as_dict(self) -> dict[str, Any]:
        return {
            "frames": self.names,
            "single": self.single,
            "fused": self.fused,
            "single_total": self.single_total,
            "fused_total": self.fused_total,
            "objects": self.objects,
        }

    def no_worse(self, tolerance: float = 0.005) -> dict[str, bool]:
        """Per figure: the fused total is at least as good as the single frames' total."""
        out = {}
        for k in REAL_FIGURES:
            s, f = self.single_total[k], self.fused_total[k]
            if np.isnan(s):
                out[k] = True
            elif k == "ordinary_false_alarm":
                out[k] = bool(f <= s + tolerance)
            else:
                out[k] = bool(f >= s - tolerance)
        return out


def evaluate_real_sequence(
    paths: Sequence[Any],
    pose_file: Any,
    cfg_for: Callable[[ScanTuple], Config] | None = None,
    mapping: str = "3dref",
) -> RealEvaluation:
    """Single frames against the post-filter on labelled frames with a pose file (3DRef).

    The frames are read in their sensor frame, moved into the map by their poses, pre-filtered
    one by one (the single-frame figures) and post-filtered together. The configuration is
    ``cfg_for(first frame)``; by default the sensor profile the frame's layout implies.
    """
    from reflectfilter.eval.real import mapping_named, scan_truth
    from reflectfilter.io import read_scan
    from reflectfilter.postfilter.poses import PoseTable
    from reflectfilter.profiles import apply_profile, profile_for_scan

    labels = mapping_named(mapping)
    table = PoseTable.read(pose_file)
    scans, names, truths = [], [], []
    for p in paths:
        path = Path(p)
        scan = read_scan(path)
        truths.append(scan_truth(scan, labels, str(path)))
        scans.append(scan.transformed(table.lookup(path.stem)))
        names.append(path.stem)
    if not scans:
        raise ScanFormatError("no labelled scans to evaluate")
    if cfg_for is None:
        profile = profile_for_scan(scans[0])
        config = apply_profile(Config(), profile) if profile else Config()
    else:
        config = cfg_for(scans[0])
    pre = PreFilter(config)
    results = [pre.process(s) for s in scans]
    run = postfilter_sequence(scans, config, names, results)
    single = [real_figures(t, r.labels) for t, r in zip(truths, results, strict=True)]
    fused = [real_figures(t, f.labels) for t, f in zip(truths, run.scans, strict=True)]
    all_t = np.concatenate(truths)
    single_total = real_figures(all_t, np.concatenate([r.labels for r in results]))
    fused_total = real_figures(all_t, np.concatenate([f.labels for f in run.scans]))
    objs = _object_summaries(run)
    return RealEvaluation(names, single, fused, single_total, fused_total, objs)


def real_table(ev: RealEvaluation) -> Table:
    table = Table(
        title="Post-filter on the real frames with their poses: single → fused",
        title_justify="left",
    )
    table.add_column("frame")
    for title in REAL_FIGURES.values():
        table.add_column(title, justify="right")
    rows = [
        *zip(ev.names, ev.single, ev.fused, strict=True),
        ("total", ev.single_total, ev.fused_total),
    ]
    for name, s, f in rows:
        table.add_row(name, *(f"{fmt(s[k])} → {fmt(f[k])}" for k in REAL_FIGURES))
    ok = ev.no_worse()
    table.add_row("no worse", *("yes" if ok[k] else "NO" for k in REAL_FIGURES))
    return table


def run_postfilter_eval(
    trajectories: Sequence[str],
    seeds: Sequence[int],
    cfg: Config,
    sequence: Sequence[Path],
    poses: Path | None,
    cfg_for: Callable[[ScanTuple], Config],
    mapping: str,
    json_out: Path | None,
    console: Any,
) -> None:
    """``reflectfilter eval --trajectory ... / --sequence ... --poses ...``: print the figures
    of the post-filter beside the single scans' and its targets.

    ``cfg``: the configuration of the simulated trajectories; ``cfg_for``: that of a real
    sequence, from its first scan (the sensor profile its layout implies, the user's YAML on
    top); ``mapping``: the label mapping of the real scans.
    """
    doc: dict[str, Any] = {}
    if trajectories:
        evals = [
            evaluate_trajectory(n, s, cfg) for n in builtin_or_all(trajectories) for s in seeds
        ]
        rows = trajectory_target_rows(evals)
        console.print(trajectory_table(evals))
        console.print(trajectory_target_table(rows))
        doc["trajectories"] = [e.as_dict() for e in evals]
        doc["targets"] = rows
    if sequence:
        if poses is None:
            raise ScanDataError("--sequence needs --poses (the sensor pose of each scan)")
        real = evaluate_real_sequence(sequence, poses, cfg_for, mapping)
        console.print(real_table(real))
        doc["sequence"] = real.as_dict()
        doc["sequence_no_worse"] = real.no_worse()
    if json_out is not None:
        from reflectfilter.io import atomic_write

        with atomic_write(json_out) as tmp:
            tmp.write_text(json.dumps(doc, indent=2, default=float), encoding="utf-8")
