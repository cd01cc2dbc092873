"""``python -m benchmarks.families``: the pre-filter's time on every scene family, not one scene.

Per family, scenes are drawn from the split's seeds (as ``reflectfilter eval --family``) and
simulated (not timed). Each scan is filtered once untimed, so that numba's compiled kernels
and small_gicp are loaded, then ``--repeat`` times; its time is the median of those calls
of ``PreFilter.process``, in-process. Printed per family: the median, the 95th percentile
and the worst scan with its seed, its size, and the stage that dominates it. The 3DRef
frames (``--shared-data``) are timed the same way.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from reflectfilter import Config, PreFilter, ScanTuple
from reflectfilter.eval.families import family_list, split_seeds
from reflectfilter.profiles import apply_profile, profile_for_scan
from reflectfilter.sim.families import draw

#: The issue's targets for 130k-point scans and 3DRef frames, warm, in-process.
TARGET_P95_MS, TARGET_WORST_MS, TARGET_3DREF_MS = 50.0, 100.0, 40.0


def time_scan(scan: ScanTuple, cfg: Config, repeat: int) -> tuple[float, dict[str, float]]:
    """The median wall time of ``repeat`` warm calls (ms) and the stage timings of the
    call nearest to it."""
    pre = PreFilter(cfg)
    pre.process(scan)  # warm: kernels compiled or loaded, caches filled
    runs: list[tuple[float, dict[str, float]]] = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = pre.process(scan)
        runs.append(((time.perf_counter() - t0) * 1e3, dict(result.timing_ms)))
    runs.sort(key=lambda r: r[0])
    return runs[len(runs) // 2]


def _dominant(stages: dict[str, float]) -> str:
    own = {k: v for k, v in stages.items() if k != "total"}
    if not own:
        return "-"
    name = max(own, key=lambda k: own[k])
    return f"{name} {own[name]:.0f} ms"


def _row(name: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    ms = np.array([r["ms"] for r in rows])
    worst = rows[int(np.argmax(ms))]
    return {
        "family": name,
        "scans": len(rows),
        "points": int(statistics.median(r["points"] for r in rows)),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "worst_ms": float(ms.max()),
        "worst_seed": worst["seed"],
        "worst_points": worst["points"],
        "worst_stage": _dominant(worst["stages"]),
    }


def run(families: list[str], seeds: list[int], repeat: int, shared: Path | None) -> dict[str, Any]:
    out: dict[str, Any] = {"families": [], "scans": []}
    for fam in families:
        rows = []
        for seed in seeds:
            fs = draw(fam, seed)
            scan = fs.simulate().scan
            cfg = Config()
            if fs.sensor_name != "hokuyo-utm30lx-ew":
                cfg = apply_profile(cfg, fs.sensor_name)
            ms, stages = time_scan(scan, cfg, repeat)
            rows.append(
                {
                    "seed": seed,
                    "sensor": fs.sensor_name,
                    "points": len(scan),
                    "ms": ms,
                    "stages": stages,
                }
            )
        out["families"].append(_row(fam, rows))
        out["scans"].extend({"family": fam, **r} for r in rows)
    frames = sorted((shared / "3dref").glob("*.ply")) if shared is not None else []
    if frames:
        from reflectfilter.io import read_scan

        rows = []
        for i, path in enumerate(frames):
            scan = read_scan(path)
            profile = profile_for_scan(scan)
            cfg = apply_profile(Config(), profile) if profile else Config()
            ms, stages = time_scan(scan, cfg, repeat)
            rows.append(
                {"seed": i, "sensor": "3dref", "points": len(scan), "ms": ms, "stages": stages}
            )
        out["families"].append(_row("3DRef frames", rows))
        out["scans"].extend({"family": "3DRef frames", **r} for r in rows)
    return out


def table(doc: dict[str, Any]) -> Table:
    t = Table(
        title="Warm time per scan, in-process (median of the repeats per scan)",
        title_justify="left",
    )
    for col in (
        "family",
        "scans",
        "points",
        "median",
        "p95",
        "worst (seed)",
        "worst stage",
        "target",
    ):
        t.add_column(col, justify="left" if col in ("family", "worst stage") else "right")
    for r in doc["families"]:
        real = r["family"] == "3DRef frames"
        target = (
            f"<= {TARGET_3DREF_MS:.0f} ms"
            if real
            else (f"p95 <= {TARGET_P95_MS:.0f}, worst <= {TARGET_WORST_MS:.0f} ms")
        )
        t.add_row(
            r["family"],
            str(r["scans"]),
            str(r["points"]),
            f"{r['median_ms']:.0f} ms",
            f"{r['p95_ms']:.0f} ms",
            f"{r['worst_ms']:.0f} ms ({r['worst_seed']})",
            r["worst_stage"],
            target,
        )
    return t


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.families", description=__doc__)
    p.add_argument("--family", default="all", help="a family's name or 'all'")
    p.add_argument("--scenes", type=int, default=20, help="scenes a family")
    p.add_argument("--split", default="test", help="'dev' or 'test' seeds")
    p.add_argument("--repeat", type=int, default=3, help="timed calls per scan")
    p.add_argument("--shared-data", type=Path, default=None, help="the shared data folder")
    p.add_argument("--json", type=Path, default=None, help="write every figure as JSON")
    a = p.parse_args(argv)
    doc = run(family_list(a.family), split_seeds(a.split, a.scenes), a.repeat, a.shared_data)
    Console(width=160).print(table(doc))
    if a.json is not None:
        a.json.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
