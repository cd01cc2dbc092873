"""The demo: the paper's two experiments simulated, filtered, and compared with its table."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from reflectfilter.config import Config
from reflectfilter.errors import OutputError
from reflectfilter.eval.report import fmt, point_table, target_rows, target_table
from reflectfilter.eval.simulated import ScanEvaluation, evaluate_result
from reflectfilter.io.outputs import write_outputs
from reflectfilter.prefilter.objects import DetectedObject
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.sim import SimulatedScan, load_scene, simulate

#: The paper's Experiment 1 (mirror) and 2 (glass doors), Sec. IV: its table.
PAPER = {
    "paper-mirror": {
        "real size [cm]": "60 x 40",
        "measured size [cm]": "58.4 x 31.6",
        "f_material": "1.78",
        "intensVariation": "38 %",
        "ICP (Φ,Θ,Ψ °; Δx,Δy,Δz m)": "(4.8, 0.4, -0.4; 0.01, 0.01, 0.10)",
        "type": "mirror",
    },
    "paper-glass": {
        "real size [cm]": "2 doors 88 x 198",
        "measured size [cm]": "24.2 x 20.9",
        "f_material": "0.00073",
        "intensVariation": "51 %",
        "ICP (Φ,Θ,Ψ °; Δx,Δy,Δz m)": "(-15.0, -13.7, 19.4; -0.86, 0.62, -0.07)",
        "type": "glass",
    },
}


@dataclass(slots=True)
class DemoRun:
    scene: str
    sim: SimulatedScan
    result: Result
    evaluation: ScanEvaluation


def _main_object(result: Result, kind: str) -> DetectedObject | None:
    same = [o for o in result.objects if o.type.value == kind]
    pool = same or result.objects
    return max(pool, key=lambda o: o.n_surface + o.n_behind) if pool else None


def ours_column(run: DemoRun) -> dict[str, str]:
    """Our figures in the rows of the paper's table."""
    kind = "mirror" if run.scene == "paper-mirror" else "glass"
    truth = [o for o in run.sim.truth.objects if o.type == kind]
    real = (
        " + ".join(f"{100 * o.width:.0f} x {100 * o.height:.0f}" for o in truth) if truth else "-"
    )
    obj = _main_object(run.result, kind)
    if obj is None:
        return {"real size [cm]": real, "type": "none found"} | {
            k: "-" for k in list(PAPER[run.scene])[1:-1]
        }
    c = obj.checks
    t = c.transformation
    icp = (
        f"({t.rotation_deg[0]:.1f}, {t.rotation_deg[1]:.1f}, {t.rotation_deg[2]:.1f}; "
        f"{t.translation_m[0]:.2f}, {t.translation_m[1]:.2f}, {t.translation_m[2]:.2f})"
        if t.value is not None
        else "abstained"
    )
    iv = c.intensity_variation.value
    return {
        "real size [cm]": real,
        "measured size [cm]": f"{100 * obj.width:.1f} x {100 * obj.height:.1f}",
        "f_material": f"{fmt(c.mean_intensity_factor.value, 3)} -> {c.mean_intensity_factor.vote}",
        "intensVariation": (f"{100 * iv:.0f} %" if iv is not None else "-")
        + f" -> {c.intensity_variation.vote}",
        "ICP (Φ,Θ,Ψ °; Δx,Δy,Δz m)": f"{icp} fit {t.fitness:.2f} -> {t.vote}",
        "type": obj.type.value,
    }


def paper_table(runs: list[DemoRun]) -> Table:
    table = Table(title="The paper's table (Sec. IV) beside ours", title_justify="left")
    table.add_column("row")
    for run in runs:
        table.add_column(f"{run.scene}: paper")
        table.add_column(f"{run.scene}: ours")
    ours = [ours_column(r) for r in runs]
    for row in PAPER["paper-mirror"]:
        cells: list[str] = [row]
        for run, col in zip(runs, ours, strict=True):
            cells += [PAPER[run.scene][row], col.get(row, "-")]
        table.add_row(*cells)
    return table


def run_demo(
    out: Path, seed: int = 0, config: Config | None = None, console: Console | None = None
) -> list[DemoRun]:
    """Simulate, filter, compare, and write pictures to ``out``."""
    from reflectfilter.eval.plots import intensity_plots, label_views

    console = console or Console()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create folder ({exc.strerror})") from None
    cfg = config or Config()
    runs: list[DemoRun] = []
    for scene in ("paper-mirror", "paper-glass"):
        t0 = time.perf_counter()
        sim = simulate(load_scene(scene), seed=seed)
        result = PreFilter(cfg).process(sim.scan)
        ev = evaluate_result(sim, result, scene, seed)
        runs.append(DemoRun(scene, sim, result, ev))
        console.print(
            f"{scene}: simulated {len(sim.scan)} points and filtered them in "
            f"{time.perf_counter() - t0:.1f} s ({result.timing_ms['total']:.0f} ms filter)"
        )
    console.print(paper_table(runs))
    evals = [r.evaluation for r in runs]
    console.print(point_table(evals))
    console.print(target_table(target_rows(evals)))
    pictures: list[Path] = []
    for run in runs:
        pictures += intensity_plots(run.sim.scan, run.result, out, run.scene)
        pictures.append(label_views(run.sim.scan, run.result, out, run.scene))
    console.print("pictures: " + ", ".join(str(p) for p in pictures))
    scans = []
    for run in runs:  # the filtered scans and their objects, for the 3D view
        scan = out / f"{run.scene}.out.pcd"
        labelled = run.result.labelled_scan(run.sim.scan)
        write_outputs(scan, scan.with_suffix(".json"), labelled, run.result.objects_json())
        scans.append(str(scan))
    console.print(
        f"in 3D (pip install 'reflectfilter[view]'): reflectfilter view {' '.join(scans)}",
        soft_wrap=True,
        markup=False,
    )
    return runs


def summary(runs: list[DemoRun]) -> dict[str, Any]:
    return {r.scene: r.evaluation.as_dict() for r in runs}
