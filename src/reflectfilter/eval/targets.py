"""The targets of the simulated evaluation, checked on every evaluated scan."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from reflectfilter.eval.simulated import ScanEvaluation


@dataclass(frozen=True, slots=True)
class Target:
    scene: str
    name: str
    goal: str
    measure: Callable[[ScanEvaluation], float]
    passes: Callable[[float], bool]


def _size_error(ev: ScanEvaluation, kind: str) -> float:
    """Worst relative error of the measured width and height of the true ``kind`` object."""
    worst = math.inf
    for m in ev.objects:
        if m.true_type == kind and m.found_size is not None:
            true = sorted(m.true_size, reverse=True)
            got = sorted(m.found_size, reverse=True)
            worst = min(worst, max(abs(g - t) / t for g, t in zip(got, true, strict=True)))
    return worst


def _types_right(ev: ScanEvaluation, kind: str, every: bool = False) -> float:
    """1 when the true objects of ``kind`` that were found have the right type (at least one
    found); with ``every``, each of them must be found."""
    ms = [m for m in ev.objects if m.true_type == kind]
    found = [m for m in ms if m.found_type is not None]
    if every:
        return float(bool(ms) and all(m.type_right for m in ms))
    return float(bool(found) and all(m.type_right for m in found))


TARGETS: list[Target] = [
    Target("paper-mirror", "type", "mirror", lambda e: _types_right(e, "mirror"), lambda v: v == 1),
    Target(
        "paper-mirror",
        "mirrored recall",
        ">= 0.95",
        lambda e: e.points.mirrored_recall,
        lambda v: v >= 0.95,
    ),
    Target(
        "paper-mirror",
        "mirrored precision",
        ">= 0.95",
        lambda e: e.points.mirrored_precision,
        lambda v: v >= 0.95,
    ),
    Target(
        "paper-mirror",
        "size error",
        "<= 10 %",
        lambda e: _size_error(e, "mirror"),
        lambda v: v <= 0.10,
    ),
    Target(
        "paper-mirror",
        "back-projection median",
        "<= 0.03 m",
        lambda e: e.points.backprojection_median_m,
        lambda v: v <= 0.03,
    ),
    Target("paper-glass", "type", "glass", lambda e: _types_right(e, "glass"), lambda v: v == 1),
    Target(
        "paper-glass",
        "behind glass kept",
        ">= 0.99",
        lambda e: e.points.behind_glass_kept,
        lambda v: v >= 0.99,
    ),
    Target(
        "paper-glass",
        "glass surface found",
        ">= 0.90",
        lambda e: e.points.glass_surface_found,
        lambda v: v >= 0.90,
    ),
    Target("clutter", "objects found", "0", lambda e: float(len(e.found)), lambda v: v == 0),
    Target(
        "clutter",
        "real points labelled 1/2/3/6",
        "<= 0.1 %",
        lambda e: e.points.real_false_alarm,
        lambda v: v <= 0.001,
    ),
    Target(
        "mirror-and-glass",
        "both types right",
        "mirror + glass",
        lambda e: float(_types_right(e, "mirror", True) and _types_right(e, "glass", True)),
        lambda v: v == 1,
    ),
]


#: The single-scan scenes that have targets, in the order `reflectfilter eval` runs them.
TARGET_SCENES = tuple(dict.fromkeys(t.scene for t in TARGETS))


def targets_for(scene: str) -> list[Target]:
    return [t for t in TARGETS if t.scene == scene]
