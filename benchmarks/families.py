"""``python -m benchmarks.families``: the pre-filter's time on every scene family, not one scene.

Per family, scenes are drawn from the split's seeds (as ``reflectfilter eval --family``) and
simulated (not timed). Each scan is filtered once untimed, so that numba's compiled kernels
and small_gicp are loaded, then ``--repeat`` times; its time is the median of those calls
of ``PreFilter.process``, in-process. Printed per family: the median, the 95th percentile
and the worst scan with its seed, its size, and the stage that dominates it. The 3DRef
frames (``--shared-data``) are timed the same way. With ``--batch N``, the command line as
a user runs it: ``reflectfilter filter`` on one scan (wall, the JIT cache warm) and on a
folder of N of the scans, taken across the families, with ``--jobs`` (2).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from reflectfilter import Config, PreFilter, ScanTuple
from reflectfilter.eval.families import family_list, split_seeds
from reflectfilter.io import read_scan, write_scan
from reflectfilter.profiles import apply_profile, profile_for_scan
from reflectfilter.sim.families import draw

#: The issue's targets for 130k-point scans and 3DRef frames, warm, in-process.
TARGET_P95_MS, TARGET_WORST_MS, TARGET_3DREF_MS = 50.0, 100.0, 40.0
#: ... and for the command line: one scan, wall; a folder of the families with --jobs 2.
TARGET_ONE_SCAN_S, TARGET_BATCH_PER_S = 1.5, 20.0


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


def run(
    families: list[str],
    seeds: list[int],
    repeat: int,
    shared: Path | None,
    keep: list[tuple[str, ScanTuple]] | None = None,
) -> dict[str, Any]:
    """Per family the warm times; ``keep``, if given, receives (sensor, scan) of every scan."""
    out: dict[str, Any] = {"families": [], "scans": []}
    for fam in families:
        rows = []
        for seed in seeds:
            fs = draw(fam, seed)
            scan = fs.simulate().scan
            if keep is not None:
                keep.append((fs.sensor_name, scan))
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


def mixed_folder(root: Path, scans: list[tuple[str, ScanTuple]], n: int) -> Path:
    """``n`` of the scans as binary PCD, taken in turn across the families (each family's
    scans are consecutive in ``scans``, so a stride walks across them)."""
    folder = root / "mix"
    folder.mkdir(parents=True, exist_ok=True)
    stride = max(1, len(scans) // n)
    picked = [scans[(i * stride) % len(scans)][1] for i in range(n)]
    for i, scan in enumerate(picked):
        write_scan(folder / f"scan{i:03d}.pcd", scan)
    return folder


def cli_figures(scans: list[tuple[str, ScanTuple]], n: int, jobs: int) -> dict[str, Any]:
    """``reflectfilter filter`` as a user runs it: on one scan (wall, with the JIT cache
    warm), and over a folder of ``n`` scans of all families with ``--jobs``."""
    from benchmarks.run import run_cli

    root = Path(tempfile.mkdtemp(prefix="rf-families-"))
    hokuyo = [s for name, s in scans if name == "hokuyo-utm30lx-ew"] or [scans[0][1]]
    folder = mixed_folder(root, scans, n)
    one = root / "one.pcd"
    write_scan(one, hokuyo[0])
    run_cli(["filter", str(one), "-o", str(root / "warm.pcd")])  # fills the JIT cache
    walls = [run_cli(["filter", str(one), "-o", str(root / f"one{i}.pcd")])[0] for i in range(3)]
    wall, mb = run_cli(["filter", str(folder), "-o", str(root / "out"), "--jobs", str(jobs)])
    return {
        "one_scan_wall_s": statistics.median(walls),
        "batch_scans": n,
        "batch_jobs": jobs,
        "batch_wall_s": wall,
        "batch_scans_per_s": n / wall,
        "batch_peak_rss_mb": mb,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.families", description=__doc__)
    p.add_argument("--family", default="all", help="a family's name or 'all'")
    p.add_argument("--scenes", type=int, default=20, help="scenes a family")
    p.add_argument("--split", default="test", help="'dev' or 'test' seeds")
    p.add_argument("--repeat", type=int, default=3, help="timed calls per scan")
    p.add_argument("--shared-data", type=Path, default=None, help="the shared data folder")
    p.add_argument("--json", type=Path, default=None, help="write every figure as JSON")
    p.add_argument(
        "--batch", type=int, default=0, help="also run the CLI on one scan and on N of the scans"
    )
    p.add_argument("--jobs", type=int, default=2, help="--jobs of that batch")
    a = p.parse_args(argv)
    keep: list[tuple[str, ScanTuple]] | None = [] if a.batch else None
    seeds = split_seeds(a.split, a.scenes)
    doc = run(family_list(a.family), seeds, a.repeat, a.shared_data, keep)
    console = Console(width=160)
    console.print(table(doc))
    if keep:
        cli = cli_figures(keep, a.batch, a.jobs)
        doc["cli"] = cli
        console.print(
            f"reflectfilter filter on one scan: {cli['one_scan_wall_s']:.2f} s wall "
            f"(target <= {TARGET_ONE_SCAN_S} s); a folder of {cli['batch_scans']} scans of "
            f"all families, --jobs {cli['batch_jobs']}: {cli['batch_scans_per_s']:.1f} scans/s "
            f"(target >= {TARGET_BATCH_PER_S:.0f}), peak {cli['batch_peak_rss_mb']:.0f} MB"
        )
    if a.json is not None:
        a.json.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
