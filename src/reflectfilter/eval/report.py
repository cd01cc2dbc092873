"""Readable tables (rich) and JSON of evaluations."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

from rich.table import Table

from reflectfilter.eval.simulated import ScanEvaluation
from reflectfilter.eval.targets import targets_for


def fmt(value: float | None, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "none"
    return f"{value:.{digits}f}"


def point_table(evals: list[ScanEvaluation]) -> Table:
    """One row per scan: the headline point figures and the objects found."""
    table = Table(title="Simulated scans: point figures", title_justify="left")
    for col in (
        "scene",
        "seed",
        "points",
        "mirrored R",
        "mirrored P",
        "behind-glass kept",
        "glass surf. found",
        "mirror surf. found",
        "false alarm",
        "back-proj. med. m",
        "objects (type w x h)",
        "ms",
    ):
        table.add_column(
            col, justify="left" if col in ("scene", "objects (type w x h)") else "right"
        )
    for e in evals:
        p = e.points
        objs = ", ".join(f"{o['type']} {o['width']:.2f}x{o['height']:.2f}" for o in e.found)
        table.add_row(
            e.scene,
            str(e.seed),
            str(p.n_points),
            fmt(p.mirrored_recall),
            fmt(p.mirrored_precision),
            fmt(p.behind_glass_kept),
            fmt(p.glass_surface_found),
            fmt(p.mirror_surface_found),
            fmt(p.real_false_alarm, 4),
            fmt(p.backprojection_median_m),
            objs or "-",
            fmt(e.timing_ms.get("total"), 0),
        )
    return table


def target_rows(evals: list[ScanEvaluation]) -> list[dict[str, Any]]:
    """Each target of each evaluated scene: worst value over the seeds and pass/fail."""
    by_scene: dict[str, list[ScanEvaluation]] = defaultdict(list)
    for e in evals:
        by_scene[e.scene].append(e)
    rows: list[dict[str, Any]] = []
    for scene, group in by_scene.items():
        for t in targets_for(scene):
            values = [t.measure(e) for e in group]
            ok = [t.passes(v) for v in values]
            rows.append(
                {
                    "scene": scene,
                    "target": t.name,
                    "goal": t.goal,
                    "values": values,
                    "seeds_passed": sum(ok),
                    "seeds": len(ok),
                    "met": all(ok),
                }
            )
    return rows


def target_table(
    rows: Sequence[dict[str, Any]],
    key: str = "scene",
    title: str = "Targets (every seed must pass)",
) -> Table:
    """One row per target: what it is, the value for every seed, and whether all passed."""
    table = Table(title=title, title_justify="left")
    for col in (key, "target", "goal", "values per seed", "met"):
        table.add_column(col)
    for r in rows:
        passed = f"({r['seeds_passed']}/{len(r['values'])})"
        table.add_row(
            r[key],
            r["target"],
            r["goal"],
            " ".join(fmt(v) for v in r["values"]),
            f"yes {passed}" if r["met"] else f"NO {passed}",
        )
    return table
