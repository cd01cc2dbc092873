"""Evaluation on scene families: the distribution of every metric over many drawn scenes.

Seeds. Scene ``i`` of a split is drawn from seed ``SPLIT_BASE[split] + i``: the dev split from
0, 1, 2, ..., the test split from 1 000 000, 1 000 001, ... The two never meet (fewer than a
million scenes a family), so a threshold fitted on dev scenes says nothing false about the test
split.

Every figure comes from the simulator's truth alone: each point's true class and object, and
for a phantom the position of the surface it images. The filter is only run, never consulted.

Per family and metric the report gives the median over the scenes, the 10th percentile of the
bad tail (the value 90 % of the scenes reach: the 10th percentile of a figure where higher is
better, the 90th of one where lower is better), and the worst scene with its seed. A metric a
scene cannot measure (no phantom seen: no phantom recall) leaves that scene out of it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rich.table import Table

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError
from reflectfilter.eval.metrics import point_report
from reflectfilter.eval.report import fmt
from reflectfilter.eval.simulated import truth_labels
from reflectfilter.prefilter.pipeline import PreFilter
from reflectfilter.profiles import apply_profile
from reflectfilter.sim.families import FamilyScene, draw, family_names
from reflectfilter.sim.truth import GroundTruth, TruthClass

#: First seed of each split.
SPLIT_BASE = {"dev": 0, "test": 1_000_000}
#: A true object counts as observable (its type can be asked for) with this many points that
#: the sensor returned from it: echoes of its surface and phantoms it made. Points seen
#: through a pane are not evidence of it: clear glass hit obliquely returns no echo of its own
#: (its Fresnel reflection goes on specularly), and its real points behind are then simply
#: kept, which the kept figure scores. Nothing in the scan places such a pane.
MIN_OBJECT_POINTS = 50
#: The truth classes of the points an object's observability counts.
EVIDENCE = (TruthClass.ON_MIRROR, TruthClass.ON_GLASS, TruthClass.PHANTOM)


def split_seeds(split: str, n: int) -> list[int]:
    """The seeds of the first ``n`` scenes of ``split`` ("dev" or "test")."""
    if split not in SPLIT_BASE:
        raise ConfigError(f"--split: must be one of {', '.join(SPLIT_BASE)}, got '{split}'")
    if n < 1 or n >= 1_000_000:
        raise ConfigError(f"--scenes: must be between 1 and 999999, got {n}")
    return [SPLIT_BASE[split] + i for i in range(n)]


def family_list(name: str) -> list[str]:
    """``all`` or one family's name, checked."""
    names = family_names()
    if name == "all":
        return names
    if name not in names:
        raise ConfigError(f"--family: unknown family '{name}' (families: all, {', '.join(names)})")
    return [name]


@dataclass(frozen=True, slots=True)
class Metric:
    key: str
    label: str
    higher_is_better: bool
    #: A yes/no per scene: its figure is the share of scenes that say yes.
    share: bool = False
    short: str = ""


METRICS: tuple[Metric, ...] = (
    Metric("phantom_recall", "phantom recall", True, short="recall"),
    Metric("phantom_precision", "phantom precision", True, short="precision"),
    Metric("behind_glass_kept", "behind glass kept", True, short="kept"),
    Metric("surface_found", "surface found", True, short="surface"),
    Metric("objects_found", "true objects found", True, short="objects"),
    Metric("type_right", "type right (scenes)", True, share=True, short="type"),
    Metric("false_alarm", "real points labelled", False, short="false al."),
    Metric("backprojection_m", "back-projection median m", False, short="back-pr. m"),
    Metric("no_object", "no object found (scenes)", True, share=True, short="no object"),
    Metric("false_objects", "false objects", False, short="false obj."),
)
_METRIC = {m.key: m for m in METRICS}


@dataclass(frozen=True, slots=True)
class FamilyTarget:
    metric: str
    goal: str
    passes: Callable[[float], bool]


def _ge(x: float) -> Callable[[float], bool]:
    return lambda v: v >= x


def _le(x: float) -> Callable[[float], bool]:
    return lambda v: v <= x


#: The targets on the test split: on the 10th percentile of the bad tail, or on the share of
#: scenes for a yes/no figure.
TARGETS: dict[str, list[FamilyTarget]] = {
    "mirrors": [
        FamilyTarget("phantom_recall", ">= 0.95", _ge(0.95)),
        FamilyTarget("phantom_precision", ">= 0.95", _ge(0.95)),
        FamilyTarget("type_right", ">= 98 % mirror", _ge(0.98)),
        FamilyTarget("backprojection_m", "<= 0.03", _le(0.03)),
    ],
    "clear-glass": [
        FamilyTarget("behind_glass_kept", ">= 0.98", _ge(0.98)),
        FamilyTarget("type_right", ">= 98 % glass", _ge(0.98)),
        FamilyTarget("false_alarm", "<= 0.005", _le(0.005)),
    ],
    "reflective-glass": [
        FamilyTarget("phantom_recall", ">= 0.90", _ge(0.90)),
        FamilyTarget("phantom_precision", ">= 0.90", _ge(0.90)),
        FamilyTarget("behind_glass_kept", ">= 0.90", _ge(0.90)),
    ],
    "glass-front": [
        FamilyTarget("phantom_recall", ">= 0.90", _ge(0.90)),
        FamilyTarget("phantom_precision", ">= 0.85", _ge(0.85)),
        FamilyTarget("behind_glass_kept", ">= 0.80", _ge(0.80)),
        FamilyTarget("type_right", ">= 98 % glass", _ge(0.98)),
    ],
    "no-reflector": [
        FamilyTarget("no_object", ">= 99 %", _ge(0.99)),
        FamilyTarget("false_alarm", "<= 0.001", _le(0.001)),
    ],
}


@dataclass(slots=True)
class SceneScore:
    """The figures of one drawn scene."""

    family: str
    seed: int
    sensor: str
    n_points: int
    metrics: dict[str, float]
    found: list[str] = field(default_factory=list)
    simulate_s: float = float("nan")
    filter_s: float = float("nan")

    def as_dict(self) -> dict[str, Any]:
        return {
            "family": self.family,
            "seed": self.seed,
            "sensor": self.sensor,
            "n_points": self.n_points,
            "metrics": self.metrics,
            "found": self.found,
            "simulate_s": self.simulate_s,
            "filter_s": self.filter_s,
        }


def observable_objects(truth: GroundTruth) -> list[int]:
    """Ids of the true objects with at least :data:`MIN_OBJECT_POINTS` points of their own
    surface or phantoms (:data:`EVIDENCE`)."""
    own = (truth.object_id >= 0) & np.isin(truth.cls, np.asarray(EVIDENCE, np.uint8))
    counts = np.bincount(truth.object_id[own], minlength=len(truth.objects))
    return [o.id for o in truth.objects if counts[o.id] >= MIN_OBJECT_POINTS]


def _inside(
    point: np.ndarray[Any, np.dtype[np.float64]],
    corners: np.ndarray[Any, np.dtype[np.float64]],
    margin: float,
) -> bool:
    """Whether ``point``, projected on the rectangle of ``corners``, falls within it grown by
    ``margin`` on every side."""
    u, v = corners[1] - corners[0], corners[3] - corners[0]
    lu, lv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if lu < 1e-9 or lv < 1e-9:
        return False
    rel = point - corners[0]
    a, b = float(rel @ u) / lu, float(rel @ v) / lv
    return -margin <= a <= lu + margin and -margin <= b <= lv + margin


def plane_matches(
    true_obj: dict[str, Any],
    found: dict[str, Any],
    max_angle_deg: float = 15.0,
    max_offset_m: float = 0.3,
) -> bool:
    """Whether a found object lies on a true object's plane and overlaps it: the planes within
    ``max_angle_deg``, the found centre within ``max_offset_m`` of the true plane, and either
    centre inside the other rectangle (grown by ``max_offset_m``). Several found pieces of one
    large pane all match it; one found object spanning several panes matches each."""
    tn = np.asarray(true_obj["plane"][:3], np.float64)
    fn = np.asarray(found["plane"][:3], np.float64)
    cos = abs(float(tn @ fn)) / max(float(np.linalg.norm(tn) * np.linalg.norm(fn)), 1e-12)
    if cos < np.cos(np.deg2rad(max_angle_deg)):
        return False
    tc = np.asarray(true_obj["corners"], np.float64)
    fc = np.asarray(found["corners"], np.float64)
    if abs(float(tn @ fc.mean(axis=0)) + float(true_obj["plane"][3])) > max_offset_m:
        return False
    return _inside(fc.mean(axis=0), tc, max_offset_m) or _inside(tc.mean(axis=0), fc, max_offset_m)


def score_scene(
    truth: GroundTruth,
    labels: np.ndarray[Any, np.dtype[np.uint8]],
    corrected: np.ndarray[Any, np.dtype[np.float64]],
    found: list[dict[str, Any]],
) -> dict[str, float]:
    """Every metric of one scene from its truth and the filter's output."""
    rep = point_report(truth_labels(truth), labels, corrected, truth.true_xyz)
    seen = set(observable_objects(truth))
    true_objs = [o.to_dict() for o in truth.objects if o.id in seen]
    every = [o.to_dict() for o in truth.objects]
    hits = [[f for f in found if plane_matches(t, f)] for t in true_objs]
    # The type asked of a scene: every found object on an observable true object has that
    # object's type, and at least one was found.
    typed = [str(f["type"]) == t["type"] for t, fs in zip(true_objs, hits, strict=True) for f in fs]
    type_right = float(bool(typed) and all(typed)) if true_objs else math.nan
    false_objects = sum(not any(plane_matches(t, f) for t in every) for f in found)
    return {
        "phantom_recall": rep.mirrored_recall,
        "phantom_precision": rep.mirrored_precision,
        "behind_glass_kept": rep.behind_glass_kept,
        "surface_found": rep.surface_found,
        "objects_found": sum(bool(h) for h in hits) / len(true_objs) if true_objs else math.nan,
        "type_right": type_right,
        "false_alarm": rep.real_false_alarm,
        "backprojection_m": rep.backprojection_median_m,
        "no_object": float(not found),
        "false_objects": float(false_objects),
    }


def evaluate_family_scene(fs: FamilyScene, config: Config | None = None) -> SceneScore:
    """Simulate one drawn scene, filter it with the default pipeline (the sensor's profile
    applied) and score it."""
    t0 = time.perf_counter()
    sim = fs.simulate()
    t1 = time.perf_counter()
    cfg = config or Config()
    if fs.sensor_name != "hokuyo-utm30lx-ew":
        cfg = apply_profile(cfg, fs.sensor_name)
    result = PreFilter(cfg).process(sim.scan)
    t2 = time.perf_counter()
    found = [o.to_dict() for o in result.objects]
    metrics = score_scene(sim.truth, result.labels, result.corrected, found)
    return SceneScore(
        fs.family,
        fs.seed,
        fs.sensor_name,
        len(sim.scan),
        metrics,
        [str(o["type"]) for o in found],
        t1 - t0,
        t2 - t1,
    )


def evaluate_families(
    families: Sequence[str],
    seeds: Sequence[int],
    config: Config | None = None,
    progress: Callable[[SceneScore], None] | None = None,
) -> list[SceneScore]:
    """Every seed of every family, scored."""
    out = []
    for fam in families:
        for seed in seeds:
            score = evaluate_family_scene(draw(fam, seed), config)
            out.append(score)
            if progress is not None:
                progress(score)
    return out


def distribution(scores: Sequence[SceneScore], key: str) -> dict[str, Any]:
    """Median, bad-tail 10th percentile and worst scene of one metric over the scenes."""
    m = _METRIC[key]
    pairs = [(s.metrics[key], s.seed) for s in scores if not math.isnan(s.metrics[key])]
    nan = float("nan")
    if not pairs:
        return {"n": 0, "median": nan, "p10": nan, "worst": nan, "worst_seed": None}
    vals = np.array([v for v, _ in pairs])
    sign = 1.0 if m.higher_is_better else -1.0
    worst_i = int(np.argmin(sign * vals))
    out: dict[str, Any] = {
        "n": len(pairs),
        "median": float(np.median(vals)),
        "p10": float(np.percentile(vals, 10.0 if m.higher_is_better else 90.0)),
        "worst": float(vals[worst_i]),
        "worst_seed": int(pairs[worst_i][1]),
    }
    if m.share:
        out["share"] = float(vals.mean())
    return out


def summary(scores: Sequence[SceneScore]) -> dict[str, Any]:
    """Per family: every metric's distribution and the targets, met or not."""
    doc: dict[str, Any] = {}
    for fam in dict.fromkeys(s.family for s in scores):
        group = [s for s in scores if s.family == fam]
        dists = {m.key: distribution(group, m.key) for m in METRICS}
        targets = []
        for t in TARGETS.get(fam, []):
            d = dists[t.metric]
            value = d.get("share", d["p10"]) if _METRIC[t.metric].share else d["p10"]
            met = bool(d["n"]) and not math.isnan(value) and t.passes(value)
            targets.append({"metric": t.metric, "goal": t.goal, "value": value, "met": met})
        doc[fam] = {
            "scenes": len(group),
            "sensors": {
                name: sum(s.sensor == name for s in group)
                for name in sorted({s.sensor for s in group})
            },
            "seconds_per_scene": float(np.median([s.simulate_s + s.filter_s for s in group])),
            "simulate_seconds": float(np.median([s.simulate_s for s in group])),
            "metrics": dists,
            "targets": targets,
            "by_sensor": {
                name: {
                    m.key: distribution([s for s in group if s.sensor == name], m.key)
                    for m in METRICS
                }
                for name in sorted({s.sensor for s in group})
            },
        }
    return doc


def sensor_table(doc: dict[str, Any]) -> Table:
    """Per family and sensor: the median (or the share of scenes) of every metric."""
    table = Table(title="By sensor: medians (shares of scenes)", title_justify="left")
    table.add_column("family")
    table.add_column("sensor")
    table.add_column("n", justify="right")
    for m in METRICS:
        table.add_column(m.short, justify="right")
    for fam, fdoc in doc.items():
        for name, dists in fdoc["by_sensor"].items():
            cells = []
            for m in METRICS:
                d = dists[m.key]
                cells.append(
                    fmt(
                        d.get("share") if m.share else d["median"],
                        4 if m.key == "false_alarm" else 3,
                    )
                )
            table.add_row(fam, name, str(fdoc["sensors"][name]), *cells)
    return table


def family_table(doc: dict[str, Any], title: str) -> Table:
    """family | metric | target | median | p10 | worst (seed) | scenes | met."""
    table = Table(title=title, title_justify="left")
    for col in ("family", "metric", "target", "median", "p10", "worst (seed)", "n", "met"):
        table.add_column(col, justify="left" if col in ("family", "metric", "target") else "right")
    for fam, fdoc in doc.items():
        goals = {t["metric"]: t for t in fdoc["targets"]}
        first = True
        for m in METRICS:
            d = fdoc["metrics"][m.key]
            t = goals.get(m.key)
            digits = 4 if m.key == "false_alarm" else 3
            if m.share:
                median = f"{fmt(d.get('share'))} of scenes" if d["n"] else "-"
                p10 = "-"
            else:
                median, p10 = fmt(d["median"], digits), fmt(d["p10"], digits)
            worst = (
                "-" if d["worst_seed"] is None else f"{fmt(d['worst'], digits)} ({d['worst_seed']})"
            )
            table.add_row(
                fam if first else "",
                m.label,
                t["goal"] if t else "",
                median,
                p10,
                worst,
                str(d["n"]),
                ("yes" if t["met"] else "NO") if t else "",
            )
            first = False
        table.add_section()
    return table


def run_family_eval(
    family: str,
    n_scenes: int,
    split: str,
    config: Config,
    json_out: Any,
    console: Any,
) -> dict[str, Any]:
    """What ``reflectfilter eval --family`` does: evaluate, print the table, write the JSON."""
    import json

    from reflectfilter.io import atomic_write

    families = family_list(family)
    seeds = split_seeds(split, n_scenes)
    scores = evaluate_families(families, seeds, config)
    doc = summary(scores)
    title = f"Scene families, {split} split (seeds {seeds[0]}..{seeds[-1]}), {n_scenes} scenes each"
    console.print(family_table(doc, title))
    console.print(sensor_table(doc))
    for fam, fdoc in doc.items():
        sensors = ", ".join(f"{k} {v}" for k, v in fdoc["sensors"].items())
        console.print(
            f"{fam}: {sensors}; {fdoc['seconds_per_scene']:.2f} s a scene (median; "
            f"simulation {fdoc['simulate_seconds']:.2f} s)"
        )
    full = {
        "split": split,
        "seeds": [seeds[0], seeds[-1]],
        "families": doc,
        "scenes": [s.as_dict() for s in scores],
    }
    if json_out is not None:
        with atomic_write(json_out) as tmp:
            tmp.write_text(json.dumps(full, indent=1, default=float), encoding="utf-8")
    return full
