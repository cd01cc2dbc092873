"""``python -m benchmarks`` / ``reflectfilter bench``: run, print tables, write JSON."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from benchmarks.run import Options, benchmark


def parse(argv: list[str] | None) -> tuple[Options, str | None]:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Per-stage timings of reflectfilter beside an Open3D-built reference, "
        "cold start of the CLI and batches of scans; medians and spread.",
    )
    p.add_argument("--repeat", type=int, default=30, help="timed runs per scan (ours)")
    p.add_argument("--ref-repeat", type=int, default=5, help="timed runs per scan (Open3D)")
    p.add_argument("--warmup", type=int, default=3, help="untimed runs first")
    p.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    p.add_argument("--no-open3d", action="store_true", help="skip the Open3D reference")
    p.add_argument("--no-real", action="store_true", help="skip the 3DRef frames")
    p.add_argument("--no-check", action="store_true", help="skip the unoptimised-path check")
    p.add_argument("--cold-runs", type=int, default=5, help="cold-start processes (0: skip)")
    p.add_argument("--batch-scans", type=int, default=100, help="folder size (0: skip)")
    p.add_argument(
        "--batch-jobs", default="1,2", help="comma-separated --jobs values for the batch"
    )
    p.add_argument("--shared-data", type=Path, default=None, help="the shared data folder")
    p.add_argument(
        "--json", nargs="?", const="-", default=None, metavar="PATH", help="write JSON (- = stdout)"
    )
    a = p.parse_args(argv)
    try:
        jobs = [int(j) for j in a.batch_jobs.split(",") if j.strip()]
    except ValueError:
        p.error(f"--batch-jobs: expected comma-separated integers, got {a.batch_jobs!r}")
    if min(a.repeat, a.ref_repeat) < 1 or not jobs or min(jobs) < 1:
        p.error("--repeat, --ref-repeat and --batch-jobs need values >= 1")
    opts = Options(
        repeat=a.repeat,
        ref_repeat=a.ref_repeat,
        warmup=a.warmup,
        threads=a.threads,
        open3d=not a.no_open3d,
        real=not a.no_real,
        check=not a.no_check,
        cold_runs=a.cold_runs,
        batch_scans=a.batch_scans,
        batch_jobs=jobs,
        shared_data=a.shared_data,
    )
    return opts, a.json


def _ms(s: dict[str, float] | None) -> str:
    return f"{s['median']:.1f}" if s else "—"


def _spread(s: dict[str, float] | None) -> str:
    return f"{s['p25']:.1f}-{s['p75']:.1f} ({s['min']:.1f}-{s['max']:.1f})" if s else "—"


def print_report(doc: dict[str, Any], console: Any) -> None:
    from rich.table import Table

    m = doc["machine"]
    console.print(
        f"[bold]reflectfilter bench[/]: {m['cpus']} cores, numba {m['numba']} "
        f"({m['numba_threads']} threads, {m['numba_threading_layer']}), numpy {m['numpy']}, "
        f"load average {m['load_average'][0]:.2f} at start, "
        f"{m.get('load_average_end', [0])[0]:.2f} at end"
    )
    for note in doc["notes"]:
        console.print(f"note: {note}")
    for s in doc["scans"]:
        ours, ref, ratio = s["ours"], s.get("reference"), s.get("ratio", {})
        t = Table(title=f"{s['name']}: {s['points']} points; objects {ours['objects']}")
        for col in ("stage", "ours ms (median)", "ours spread: IQR (min-max)"):
            t.add_column(col, justify="right" if "ms" in col else "left")
        if ref:
            t.add_column("Open3D ms (median)", justify="right")
            t.add_column("ours / Open3D", justify="right")
            t.add_column("x faster", justify="right")
        names = list(ours["stages"]) + [
            k for k in (ref or {}).get("stages", {}) if k not in ours["stages"]
        ]
        for k in [*names, "wall"]:
            a = ours["wall_ms"] if k == "wall" else ours["stages"].get(k)
            row = [k if k != "wall" else "wall (whole call)", _ms(a), _spread(a)]
            if ref:
                b = ref["wall_ms"] if k == "wall" else ref["stages"].get(k)
                r = ratio.get(k)
                row += [
                    _ms(b),
                    f"{r['ours_over_ref']:.3f}" if r else "—",
                    f"{r['times_faster']:.1f}" if r else "—",
                ]
            t.add_row(*row)
        console.print(t)
        line = (
            f"  {ours['scans_per_s']:.1f} scans/s in process; peak allocation per scan "
            f"{ours['peak_traced_mb']:.0f} MB (tracemalloc)"
        )
        if "labels_equal_unoptimised" in ours:
            moved = f"{ours['corrected_max_difference_m']:.0e} m"
            line += (
                f"; labels equal to the unoptimised path, corrected points within {moved}"
                if ours["labels_equal_unoptimised"]
                else f"; DIFFER from the unoptimised path: "
                f"{ours['n_labels_differing_unoptimised']} labels, corrected points {moved}"
            )
        if ref:
            line += f"; Open3D path: {ref['n_labels_differing_from_ours']} labels differ"
        console.print(line)
    cold = doc.get("cold_start")
    if cold:
        console.print(
            f"cold start ({cold['command']}): wall {cold['wall_s']['median']:.2f} s "
            f"(min {cold['wall_s']['min']:.2f}, max {cold['wall_s']['max']:.2f}, "
            f"n={cold['wall_s']['n']}), peak RSS {cold['peak_rss_mb']['median']:.0f} MB; "
            f"interpreter + imports alone {cold['imports_only_s']:.2f} s"
        )
    batch = doc.get("batch")
    if batch:
        t = Table(
            title=f"batch: {batch['scans']} scans ({batch['distinct_scans']} distinct) "
            "through `reflectfilter filter FOLDER -o OUT --jobs N`"
        )
        for col in ("--jobs", "numba threads/process", "wall s", "scans/s", "peak RSS MB"):
            t.add_column(col, justify="right")
        for r in batch["runs"]:
            t.add_row(
                str(r["jobs"]),
                str(r["numba_threads_per_process"]),
                f"{r['wall_s']:.2f}",
                f"{r['scans_per_s']:.1f}",
                f"{r['peak_rss_mb']:.0f}",
            )
        console.print(t)
        mem = batch["memory"]
        console.print(
            f"  fastest: --jobs {batch['fastest_jobs']}; memory: peak RSS "
            f"{mem['peak_rss_mb_full_folder']:.0f} MB over {batch['scans']} scans, "
            f"{mem['peak_rss_mb_short_folder']:.0f} MB over {mem['short_folder_scans']} "
            "(largest single process)"
        )
    if doc["targets"]:
        t = Table(title="targets")
        for col in ("target", "wanted", "measured", "met"):
            t.add_column(col)
        for r in doc["targets"]:
            t.add_row(
                r["target"],
                r["wanted"],
                f"{r['value']:.2f} {r['unit']}",
                "yes" if r["met"] else "NO",
            )
        console.print(t)


def main(argv: list[str] | None = None) -> int:
    from rich.console import Console

    opts, json_out = parse(argv)
    err = Console(stderr=True)
    out = Console(width=200) if json_out != "-" else err
    doc = benchmark(opts, progress=lambda msg: err.log(msg))
    print_report(doc, out)
    if json_out == "-":
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    elif json_out:
        Path(json_out).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return 0
