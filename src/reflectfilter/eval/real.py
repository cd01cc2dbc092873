"""Evaluation on labelled real scans: the filter's labels against hand labels.

A *label mapping* turns the labels of a data set into the output's label space
(:class:`~reflectfilter.labels.Label`); labels it does not name are left out of every metric.
Each frame is filtered once; the figures are computed twice from that one result: with the
per-point decision behind each plane (the labels the filter gives), and with the paper's
per-object rule alone (every point behind a plane takes the object's type).

>>> truth_labels(np.array([1, 2, 5, 6, 0, 3, 4]), MAPPINGS["3dref"]).tolist()
[0, 2, 3, 4, 255, 255, 255]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rich.table import Table

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError, ScanFormatError
from reflectfilter.eval.metrics import IGNORE, PointReport, point_report
from reflectfilter.labels import BEHIND_LABEL, Label
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.scan import ScanTuple

#: Label mappings by name: data-set label → output label; others are ignored.
MAPPINGS: dict[str, dict[int, Label]] = {
    # 3DRef (STAR-Center/Reflection_detection): 1 ordinary surface, 2 glass surface,
    # 5 reflection (phantom behind the glass), 6 real object behind the glass; 0, 3, 4 rare
    # and unclear, left out.
    "3dref": {
        1: Label.VALID,
        2: Label.GLASS_SURFACE,
        5: Label.MIRRORED,
        6: Label.BEHIND_GLASS,
    },
}
#: The per-point field that holds the hand labels.
LABEL_FIELD = "label"
#: The two ways of labelling the points behind a plane that are compared.
RULES = ("per_point", "per_object")


def mapping_named(name: str) -> dict[int, Label]:
    try:
        return MAPPINGS[name]
    except KeyError:
        known = ", ".join(sorted(MAPPINGS))
        raise ConfigError(f"unknown label mapping '{name}' (known: {known})") from None


def truth_labels(labels: NDArray[Any], mapping: Mapping[int, Label]) -> NDArray[np.uint8]:
    """Hand labels in the output's label space; unmapped labels become ``IGNORE``."""
    raw = np.asarray(labels)
    if raw.size and not np.all(np.isfinite(raw.astype(np.float64))):
        raise ScanFormatError(f"field '{LABEL_FIELD}' holds values that are not finite")
    values = np.rint(raw.astype(np.float64)).astype(np.int64)
    out = np.full(values.shape, IGNORE, np.uint8)
    for src, dst in mapping.items():
        out[values == src] = dst
    return out


def scan_truth(scan: ScanTuple, mapping: Mapping[int, Label], source: str) -> NDArray[np.uint8]:
    """The truth of a labelled scan; a scan without the label field is an error."""
    if LABEL_FIELD not in scan.fields:
        raise ScanFormatError(f"{source}: no '{LABEL_FIELD}' field to evaluate against")
    return truth_labels(scan.fields[LABEL_FIELD], mapping)


def per_object_labels(result: Result) -> NDArray[np.uint8]:
    """The labels of the paper's per-object rule, from the same objects: every point behind
    a plane takes the object's type."""
    labels = result.labels.copy()
    for obj in result.objects:
        labels[obj.behind] = BEHIND_LABEL[obj.type]
    return labels


@dataclass(frozen=True, slots=True)
class Figures:
    """The five target figures on labelled real frames (NaN where a class has no point)."""

    reflections_recall: float  #: label 5 (phantoms) labelled mirrored
    reflections_precision: float  #: of the points labelled mirrored, phantoms
    behind_kept: float  #: label 6 (real, behind glass) neither mirrored nor filtered
    glass_surface: float  #: label 2 labelled as a surface (mirror, glass or unresolved)
    ordinary_false_alarm: float  #: label 1 labelled 1, 2, 3 or 6
    n_reflections: int
    n_behind: int
    n_glass: int
    n_ordinary: int

    @property
    def first_two_mean(self) -> float:
        """Mean of the first two figures: (mean of recall and precision, behind kept)."""
        return (0.5 * (self.reflections_recall + self.reflections_precision) + self.behind_kept) / 2

    @classmethod
    def of(cls, report: PointReport) -> Figures:
        c = report.classes
        return cls(
            report.mirrored_recall,
            report.mirrored_precision,
            report.behind_glass_kept,  # neither mirrored nor filtered
            report.surface_found,
            report.real_false_alarm,
            c["mirrored"].support,
            c["behind_glass"].support,
            c["glass_surface"].support,
            c["valid"].support,
        )

    def as_dict(self) -> dict[str, float]:
        return {
            "reflections_recall": self.reflections_recall,
            "reflections_precision": self.reflections_precision,
            "behind_kept": self.behind_kept,
            "glass_surface": self.glass_surface,
            "ordinary_false_alarm": self.ordinary_false_alarm,
            "first_two_mean": self.first_two_mean,
            "n_reflections": self.n_reflections,
            "n_behind": self.n_behind,
            "n_glass": self.n_glass,
            "n_ordinary": self.n_ordinary,
        }


@dataclass(slots=True)
class FrameEvaluation:
    """One labelled frame, filtered once and scored under both rules."""

    name: str
    n_points: int
    profile: str
    figures: dict[str, Figures]
    objects: list[dict[str, Any]] = field(default_factory=list)
    timing_ms: float = 0.0
    truth: NDArray[np.uint8] = field(default_factory=lambda: np.zeros(0, np.uint8), repr=False)
    predicted: dict[str, NDArray[np.uint8]] = field(default_factory=dict, repr=False)

    def as_dict(self) -> dict[str, Any]:
        return {
            "frame": self.name,
            "n_points": self.n_points,
            "profile": self.profile,
            "timing_ms": round(self.timing_ms, 3),
            "objects": [
                {k: o[k] for k in ("id", "type", "width", "height", "n_surface", "n_behind")}
                for o in self.objects
            ],
            **{rule: f.as_dict() for rule, f in self.figures.items()},
        }


def evaluate_scan(
    scan: ScanTuple,
    cfg: Config,
    mapping: Mapping[int, Label],
    name: str,
    profile: str = "",
) -> FrameEvaluation:
    """Filter one labelled scan and score it under both rules."""
    truth = scan_truth(scan, mapping, name)
    result = PreFilter(cfg).process(scan)
    predicted = {"per_point": result.labels, "per_object": per_object_labels(result)}
    figures = {rule: Figures.of(point_report(truth, pred)) for rule, pred in predicted.items()}
    objects = [o.to_dict() for o in result.objects]
    return FrameEvaluation(
        name,
        len(scan),
        profile or cfg.sensor.name,
        figures,
        objects,
        result.timing_ms.get("total", 0.0),
        truth,
        predicted,
    )


def pooled(frames: Sequence[FrameEvaluation]) -> dict[str, Figures]:
    """The figures over all points of all frames (not a mean of the frames' figures)."""
    truth = np.concatenate([f.truth for f in frames]) if frames else np.zeros(0, np.uint8)
    out: dict[str, Figures] = {}
    for rule in RULES:
        pred = (
            np.concatenate([f.predicted[rule] for f in frames]) if frames else np.zeros(0, np.uint8)
        )
        out[rule] = Figures.of(point_report(truth, pred))
    return out


#: Per-class IoU on the 3DRef frames of the best learned segmenter of the 3DRef benchmark
#: (Zhao and Schwertfeger 2024, Table 5: Cylinder3D with the return number, on the Hesai
#: QT64, trained on 3DRef itself), and our targets: at or above it.
LEARNED_IOU = {"reflection": 0.865, "glass": 0.787, "behind glass": 0.789, "normal": 0.965}
IOU_TARGETS = {"reflection": 0.87, "glass": 0.79, "behind glass": 0.79, "normal": 0.97}
#: Each class: the true label, and the output labels that count as it.
IOU_CLASSES: dict[str, tuple[Label, tuple[Label, ...]]] = {
    "reflection": (Label.MIRRORED, (Label.MIRRORED,)),
    "glass": (Label.GLASS_SURFACE, (Label.GLASS_SURFACE,)),
    "behind glass": (Label.BEHIND_GLASS, (Label.BEHIND_GLASS,)),
    "normal": (Label.VALID, (Label.VALID, Label.FILTERED)),
}


def class_iou(truth: NDArray[np.uint8], predicted: NDArray[np.uint8]) -> dict[str, float]:
    """Intersection over union per class, over the points the mapping names.

    >>> t = np.array([3, 3, 0, 0, 255], np.uint8); p = np.array([3, 0, 0, 3, 3], np.uint8)
    >>> round(class_iou(t, p)["reflection"], 3), round(class_iou(t, p)["normal"], 3)
    (0.333, 0.333)
    """
    known = truth != IGNORE
    t, p = truth[known], predicted[known]
    out: dict[str, float] = {}
    for name, (true_label, as_labels) in IOU_CLASSES.items():
        is_t, is_p = t == true_label, np.isin(p, as_labels)
        union = int((is_t | is_p).sum())
        out[name] = int((is_t & is_p).sum()) / union if union else float("nan")
    return out


def iou_table(iou: Mapping[str, Mapping[str, float]]) -> Table:
    """Per class: ours under each rule, the learned model's, the target."""
    table = Table(
        title="IoU per class, all frames pooled, beside the learned model", title_justify="left"
    )
    for col in (
        "class",
        "per point",
        "per object (paper)",
        "learned (3DRef Table 5)",
        "target",
        "met",
    ):
        table.add_column(col, justify="left" if col == "class" else "right")
    for name in IOU_CLASSES:
        ours = iou["per_point"][name]
        met = "yes" if np.isfinite(ours) and ours >= IOU_TARGETS[name] else "NO"
        table.add_row(
            name,
            f"{ours:.3f}",
            f"{iou['per_object'][name]:.3f}",
            f"{LEARNED_IOU[name]:.3f}",
            f">= {IOU_TARGETS[name]:.2f}",
            met,
        )
    return table


@dataclass(frozen=True, slots=True)
class RealTarget:
    name: str
    goal: str
    figure: str  #: the attribute of :class:`Figures`
    at_least: float | None = None
    at_most: float | None = None

    def passes(self, value: float) -> bool:
        if not np.isfinite(value):
            return False
        if self.at_least is not None and value < self.at_least:
            return False
        return not (self.at_most is not None and value > self.at_most)


#: The targets on the 3DRef frames (defaults of the sensor profile, all frames pooled).
TARGETS: tuple[RealTarget, ...] = (
    RealTarget("reflections labelled mirrored: recall", ">= 0.85", "reflections_recall", 0.85),
    RealTarget(
        "reflections labelled mirrored: precision", ">= 0.85", "reflections_precision", 0.85
    ),
    RealTarget("real objects behind glass kept", ">= 0.75", "behind_kept", 0.75),
    RealTarget("glass surface labelled as a surface", ">= 0.70", "glass_surface", 0.70),
    RealTarget(
        "ordinary surfaces labelled 1/2/3/6", "<= 1 %", "ordinary_false_alarm", at_most=0.01
    ),
)


def target_rows(total: Mapping[str, Figures]) -> list[dict[str, Any]]:
    """Each target with its value under both rules; met means by the per-point decision
    (the filter's labels). The last row: the per-point decision beats the per-object rule
    on the mean of the first two figures."""
    rows: list[dict[str, Any]] = []
    for t in TARGETS:
        values = {rule: float(getattr(total[rule], t.figure)) for rule in RULES}
        rows.append(
            {
                "target": t.name,
                "goal": t.goal,
                **values,
                "met": t.passes(values["per_point"]),
            }
        )
    point, paper = total["per_point"].first_two_mean, total["per_object"].first_two_mean
    rows.append(
        {
            "target": "mean of the first two figures: per point beats per object",
            "goal": "> per object",
            "per_point": point,
            "per_object": paper,
            "met": bool(np.isfinite(point) and (not np.isfinite(paper) or point > paper)),
        }
    )
    return rows


def _fmt(value: float, digits: int = 3) -> str:
    return "-" if not np.isfinite(value) else f"{value:.{digits}f}"


def frame_table(frames: Sequence[FrameEvaluation], total: Mapping[str, Figures]) -> Table:
    """Per frame and in total: the four figures under both rules."""
    table = Table(title="Labelled real scans: per point | per object (paper)", title_justify="left")
    table.add_column("frame")
    table.add_column("points", justify="right")
    table.add_column("objects (type w x h)")
    for col in ("refl. R", "refl. P", "behind kept", "glass surf.", "ordinary 1/2/3/6"):
        table.add_column(col, justify="right")

    def cells(figs: Mapping[str, Figures]) -> list[str]:
        out = []
        for attr in (
            "reflections_recall",
            "reflections_precision",
            "behind_kept",
            "glass_surface",
            "ordinary_false_alarm",
        ):
            digits = 4 if attr == "ordinary_false_alarm" else 3
            a, b = (float(getattr(figs[r], attr)) for r in RULES)
            out.append(f"{_fmt(a, digits)} | {_fmt(b, digits)}")
        return out

    for f in frames:
        objs = ", ".join(f"{o['type']} {o['width']:.2f}x{o['height']:.2f}" for o in f.objects)
        table.add_row(f.name, str(f.n_points), objs or "-", *cells(f.figures))
    n = sum(f.n_points for f in frames)
    table.add_row("total", str(n), "", *cells(total))
    return table


def target_table(rows: Sequence[Mapping[str, Any]]) -> Table:
    table = Table(title="Targets on the labelled frames (all pooled)", title_justify="left")
    for col in ("target", "goal", "per point", "per object (paper)", "met"):
        table.add_column(col)
    for r in rows:
        table.add_row(
            str(r["target"]),
            str(r["goal"]),
            _fmt(float(r["per_point"]), 4),
            _fmt(float(r["per_object"]), 4),
            "yes" if r["met"] else "NO",
        )
    return table


def evaluate_and_print(
    inputs: list[Path],
    mapping: str,
    config: Path | None,
    profile: str | None,
    json_out: Path | None,
) -> None:
    """``reflectfilter eval SCANS --mapping NAME``: evaluate labelled real scans per frame
    and pooled, under both rules, print the tables and write ``json_out``."""
    from rich.console import Console

    from reflectfilter.io import read_scan
    from reflectfilter.io.outputs import write_json
    from reflectfilter.io.sources import expand_inputs
    from reflectfilter.profiles import load_config, profile_for_scan

    labels = mapping_named(mapping)
    frames: list[FrameEvaluation] = []
    for path in expand_inputs(inputs):
        scan = read_scan(path)
        name = profile or profile_for_scan(scan)
        cfg = load_config(config, name)
        frames.append(evaluate_scan(scan, cfg, labels, path.name, name or cfg.sensor.name))
    total = pooled(frames)
    rows = target_rows(total)
    console = Console(width=200)
    truth = np.concatenate([f.truth for f in frames])
    iou = {
        rule: class_iou(truth, np.concatenate([f.predicted[rule] for f in frames]))
        for rule in RULES
    }
    console.print(frame_table(frames, total))
    console.print(target_table(rows))
    console.print(iou_table(iou))
    if json_out is not None:
        doc = {
            "mapping": mapping,
            "frames": [f.as_dict() for f in frames],
            "total": {rule: figs.as_dict() for rule, figs in total.items()},
            "targets": rows,
            "iou": iou,
            "learned_iou": LEARNED_IOU,
        }
        write_json(json_out, doc)
