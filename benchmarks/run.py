"""The measurements: in-process stage timings, the Open3D reference, cold start, batches.

Every figure is a median over repeated runs with its spread (quartiles, min, max); nothing
here prints. :func:`benchmark` runs what the options ask and returns one JSON-able dict.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import reflectfilter
from benchmarks.reference import open3d_primitives, unoptimised
from reflectfilter.config import Config
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.profiles import apply_profile, profile_for_scan
from reflectfilter.scan import ScanTuple

#: The speed targets (2-core machine, medians).
TARGET_WARM_MS = 50.0
TARGET_RATIO = 8.0
TARGET_COLD_S = 2.0
TARGET_COLD_MB = 400.0
TARGET_BATCH_PER_S = 15.0

SRC_DIR = Path(reflectfilter.__file__).resolve().parents[1]
REPO_DIR = Path(__file__).resolve().parents[1]


@dataclass
class Options:
    repeat: int = 30
    ref_repeat: int = 5
    warmup: int = 3
    threads: int | None = None
    open3d: bool = True
    real: bool = True
    check: bool = True
    cold_runs: int = 5
    batch_scans: int = 100
    batch_jobs: list[int] = field(default_factory=lambda: [1, 2])
    shared_data: Path | None = None


@dataclass
class BenchScan:
    name: str
    scan: ScanTuple
    config: Config


#: How far a corrected point may lie from the unoptimised path's: rounding, not a result.
CORRECTED_TOLERANCE_M = 1e-9


def stats(values: list[float]) -> dict[str, float]:
    """Median and spread of some timings.

    >>> stats([1.0, 2.0, 3.0, 4.0, 100.0])["median"]
    3.0
    """
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return {}
    p25, med, p75 = np.percentile(a, [25, 50, 75])
    return {
        "median": float(med),
        "p25": float(p25),
        "p75": float(p75),
        "min": float(a.min()),
        "max": float(a.max()),
        "n": int(a.size),
    }


def shared_data_dir(override: Path | None = None) -> Path:
    """Where the 3DRef frames live: ``../shared/data`` beside the repository, as for tests."""
    if override is not None:
        return override
    env = os.environ.get("REFLECTFILTER_SHARED_DATA")
    return Path(env) if env else REPO_DIR.parent / "shared" / "data"


def bench_scans(opts: Options, notes: list[str]) -> list[BenchScan]:
    """The standard simulated scan and, where the shared data is there, the 3DRef frames."""
    from reflectfilter.io import read_scan
    from reflectfilter.sim import load_scene, simulate

    scans = [
        BenchScan(
            "paper-mirror (sim, seed 0)",
            simulate(load_scene("paper-mirror"), seed=0).scan,
            Config(),
        )
    ]
    if not opts.real:
        return scans
    folder = shared_data_dir(opts.shared_data) / "3dref"
    frames = sorted(folder.glob("*.ply")) if folder.is_dir() else []
    if not frames:
        notes.append(f"shared data {folder} is absent: the 3DRef frames are skipped")
    for path in frames:
        scan = read_scan(path)
        name = profile_for_scan(scan)
        cfg = apply_profile(Config(), name) if name else Config()
        scans.append(BenchScan(f"3DRef {path.stem}", scan, cfg))
    return scans


def _timed_runs(
    pf: PreFilter, scan: ScanTuple, repeat: int, warmup: int
) -> tuple[dict[str, list[float]], list[float], Result]:
    for _ in range(warmup):
        pf.process(scan)
    stages: dict[str, list[float]] = {}
    wall: list[float] = []
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = pf.process(scan)
        wall.append((time.perf_counter() - t0) * 1e3)
        for k, v in result.timing_ms.items():
            stages.setdefault(k, []).append(v)
    assert result is not None
    return stages, wall, result


def _peak_traced_mb(fn: Callable[[], object]) -> float:
    """Peak memory allocated during one call (tracemalloc sees numpy's buffers too)."""
    tracemalloc.start()
    try:
        fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def _side(stages: dict[str, list[float]], wall: list[float]) -> dict[str, Any]:
    wall_stats = stats(wall)
    return {
        "stages": {k: stats(v) for k, v in stages.items()},
        "wall_ms": wall_stats,
        "scans_per_s": 1e3 / wall_stats["median"],
    }


def bench_in_process(bs: BenchScan, opts: Options) -> dict[str, Any]:
    """Ours, warm, in this process: per stage and whole call."""
    pf = PreFilter(bs.config)
    stages, wall, result = _timed_runs(pf, bs.scan, opts.repeat, opts.warmup)
    out = _side(stages, wall)
    out["peak_traced_mb"] = _peak_traced_mb(lambda: pf.process(bs.scan))
    out["objects"] = [o.type.value for o in result.objects]
    if opts.check:
        with unoptimised():
            plain = pf.process(bs.scan)
        moved = float(np.max(np.abs(plain.corrected - result.corrected), initial=0.0))
        out["corrected_max_difference_m"] = moved
        out["labels_equal_unoptimised"] = bool(
            np.array_equal(plain.labels, result.labels) and moved <= CORRECTED_TOLERANCE_M
        )
        out["n_labels_differing_unoptimised"] = int((plain.labels != result.labels).sum())
    return {"ours": out, "_labels": result.labels}


def bench_open3d(bs: BenchScan, opts: Options, ours_labels: np.ndarray) -> dict[str, Any]:
    """The same pipeline with Open3D's primitives, fewer repeats (it is slow)."""
    pf = PreFilter(bs.config)
    with open3d_primitives(bs.config.seed):
        stages, wall, result = _timed_runs(pf, bs.scan, opts.ref_repeat, 1)
    out = _side(stages, wall)
    out["objects"] = [o.type.value for o in result.objects]
    out["n_labels_differing_from_ours"] = int((result.labels != ours_labels).sum())
    return out


def ratios(ours: dict[str, Any], ref: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per stage and in total: ours / reference and its inverse (× faster)."""
    out: dict[str, dict[str, float]] = {}
    rows = [(k, ours["stages"][k], ref["stages"].get(k)) for k in ours["stages"]]
    rows.append(("wall", ours["wall_ms"], ref["wall_ms"]))
    for k, a, b in rows:
        if b and a and a["median"] > 0 and b["median"] > 0:
            out[k] = {
                "ours_over_ref": a["median"] / b["median"],
                "times_faster": b["median"] / a["median"],
            }
    return out


def _child_env() -> dict[str, str]:
    """The environment of child processes: the same reflectfilter as this one."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(SRC_DIR), env.get("PYTHONPATH", "")) if p)
    return env


#: Runs a command and reports its wall time and peak RSS. A child's peak RSS includes the
#: memory of the process that forked it (Linux keeps the high-water mark across exec), so
#: the bench, with Open3D loaded, must not fork the measured process itself: this small
#: launcher does, and its own few MB are below any figure it reports.
_LAUNCHER = """
import json, os, sys, time
t0 = time.perf_counter()
pid = os.fork()
if pid == 0:
    os.execv(sys.argv[1], sys.argv[1:])
_, status, usage = os.wait4(pid, 0)
print(json.dumps({"wall_s": time.perf_counter() - t0, "maxrss_kib": usage.ru_maxrss,
                  "code": os.waitstatus_to_exitcode(status)}))
"""


def run_cli(args: list[str]) -> tuple[float, float]:
    """One ``reflectfilter`` process: wall seconds and peak RSS in MB (the largest of the
    processes of its tree that it waited for)."""
    cmd = [sys.executable, "-m", "reflectfilter.cli", *args]
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.run(
            [sys.executable, "-S", "-c", _LAUNCHER, *cmd],
            env=_child_env(),
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            check=False,
        )
        report = json.loads(proc.stdout.strip().splitlines()[-1])
        if report["code"] != 0:
            err.seek(0)
            raise RuntimeError(f"{' '.join(cmd)} failed ({report['code']}): {err.read()}")
    return float(report["wall_s"]), report["maxrss_kib"] / 1024  # Linux: KiB


def write_batch_folder(root: Path, n: int, distinct: int = 10) -> Path:
    """``n`` paper-mirror scans as binary PCD: ``distinct`` seeds, repeated in turn."""
    from reflectfilter.io import write_scan
    from reflectfilter.sim import load_scene, simulate

    folder = root / f"scans{n}"
    folder.mkdir(parents=True, exist_ok=True)
    scene = load_scene("paper-mirror")
    sims = [simulate(scene, seed=s).scan for s in range(min(n, distinct))]
    for i in range(n):
        write_scan(folder / f"scan{i:03d}.pcd", sims[i % len(sims)])
    return folder


def bench_cold_start(scan_path: Path, opts: Options) -> dict[str, Any]:
    """``reflectfilter filter`` on one scan as a whole process, the JIT cache warm."""
    out_dir = Path(tempfile.mkdtemp(prefix="rf-cold-"))
    args = ["filter", str(scan_path), "-o", str(out_dir / "out.pcd")]
    run_cli(args)  # fills the numba cache if it is empty: the target is with the cache warm
    walls, rss = [], []
    for _ in range(opts.cold_runs):
        wall, mb = run_cli(args)
        walls.append(wall)
        rss.append(mb)
    # What part is the interpreter and the imports alone.
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", "import reflectfilter.cli, reflectfilter.prefilter.pipeline"],
        env=_child_env(),
        check=True,
    )
    imports = time.perf_counter() - t0
    return {
        "command": "reflectfilter " + " ".join(args),
        "wall_s": stats(walls),
        "peak_rss_mb": stats(rss),
        "imports_only_s": imports,
    }


def bench_batch(opts: Options, notes: list[str]) -> dict[str, Any]:
    """The CLI over a folder of scans, per ``--jobs``; and memory on a short folder."""
    root = Path(tempfile.mkdtemp(prefix="rf-batch-"))
    folder = write_batch_folder(root, opts.batch_scans)
    runs: list[dict[str, Any]] = []
    for jobs in opts.batch_jobs:
        out = root / f"out-j{jobs}"
        wall, mb = run_cli(["filter", str(folder), "-o", str(out), "--jobs", str(jobs)])
        threads = _threads_for(jobs)
        runs.append(
            {
                "jobs": jobs,
                "numba_threads_per_process": threads,
                "wall_s": wall,
                "scans_per_s": opts.batch_scans / wall,
                "peak_rss_mb": mb,
                "command": f"reflectfilter filter {folder} -o {out} --jobs {jobs}",
            }
        )
    best = max(runs, key=lambda r: r["scans_per_s"])
    # Constant memory: the same mode over a tenth of the scans peaks at the same RSS.
    small = write_batch_folder(root, max(2, opts.batch_scans // 10))
    _, small_mb = run_cli(
        ["filter", str(small), "-o", str(root / "out-small"), "--jobs", str(best["jobs"])]
    )
    return {
        "scans": opts.batch_scans,
        "distinct_scans": min(opts.batch_scans, 10),
        "runs": runs,
        "fastest_jobs": best["jobs"],
        "memory": {
            "peak_rss_mb_short_folder": small_mb,
            "short_folder_scans": max(2, opts.batch_scans // 10),
            "peak_rss_mb_full_folder": best["peak_rss_mb"],
        },
    }


def _threads_for(jobs: int) -> int:
    from reflectfilter.batch import worker_threads

    return worker_threads(jobs) if jobs > 1 else _numba_threads()


def _numba_threads() -> int:
    import numba

    return int(numba.get_num_threads())


def _open3d_available(notes: list[str]) -> bool:
    from benchmarks.reference import import_open3d
    from reflectfilter.errors import MissingExtraError

    try:
        import_open3d()
    except MissingExtraError as exc:
        notes.append(f"no Open3D reference: {exc}")
        return False
    return True


def targets(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """The speed targets against the measured figures."""
    rows: list[dict[str, Any]] = []
    first = doc["scans"][0] if doc["scans"] else None
    if first:
        warm = first["ours"]["wall_ms"]["median"]
        rows.append(
            _target(
                "warm, in-process, paper-mirror",
                f"<= {TARGET_WARM_MS:g} ms",
                warm,
                "ms",
                warm <= TARGET_WARM_MS,
            )
        )
        ratio = first.get("ratio", {}).get("wall")
        if ratio:
            x = ratio["times_faster"]
            rows.append(
                _target(
                    "vs Open3D-built reference",
                    f">= {TARGET_RATIO:g}x faster",
                    x,
                    "x",
                    x >= TARGET_RATIO,
                )
            )
    cold = doc.get("cold_start")
    if cold:
        w, m = cold["wall_s"]["median"], cold["peak_rss_mb"]["median"]
        rows.append(
            _target("cold start, wall", f"<= {TARGET_COLD_S:g} s", w, "s", w <= TARGET_COLD_S)
        )
        rows.append(
            _target(
                "cold start, peak RSS", f"<= {TARGET_COLD_MB:g} MB", m, "MB", m <= TARGET_COLD_MB
            )
        )
    batch = doc.get("batch")
    if batch:
        best = max(batch["runs"], key=lambda r: r["scans_per_s"])
        v = best["scans_per_s"]
        rows.append(
            _target(
                f"batch of {batch['scans']}, --jobs {best['jobs']}",
                f">= {TARGET_BATCH_PER_S:g} scans/s",
                v,
                "scans/s",
                v >= TARGET_BATCH_PER_S,
            )
        )
    return rows


def _target(name: str, want: str, value: float, unit: str, met: bool) -> dict[str, Any]:
    return {"target": name, "wanted": want, "value": value, "unit": unit, "met": met}


def machine() -> dict[str, Any]:
    import numba

    return {
        "cpus": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "numba_threads": _numba_threads(),
        "numba_threading_layer": _threading_layer(),
    }


def _threading_layer() -> str:
    import numba

    try:
        return str(numba.threading_layer())  # type: ignore[attr-defined]
    except ValueError:  # no parallel kernel has run yet
        return "not yet chosen"


def benchmark(opts: Options, progress: Callable[[str], None] = lambda _: None) -> dict[str, Any]:
    """Everything the options ask for, as one JSON-able document."""
    if opts.threads is not None:
        import numba

        numba.set_num_threads(opts.threads)
    notes: list[str] = []
    doc: dict[str, Any] = {"machine": machine(), "notes": notes, "scans": []}
    progress("preparing scans")
    scans = bench_scans(opts, notes)
    results = []
    for bs in scans:
        progress(f"ours: {bs.name}")
        r = bench_in_process(bs, opts)
        results.append((bs, r))
    doc["peak_rss_mb_after_ours"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    # Open3D only after ours: its import brings threads and libraries of its own.
    have_o3d = opts.open3d and _open3d_available(notes)
    for bs, r in results:
        entry: dict[str, Any] = {"name": bs.name, "points": len(bs.scan), "ours": r["ours"]}
        if have_o3d:
            progress(f"Open3D reference: {bs.name}")
            entry["reference"] = bench_open3d(bs, opts, r["_labels"])
            entry["ratio"] = ratios(entry["ours"], entry["reference"])
        doc["scans"].append(entry)
    if opts.cold_runs > 0 or opts.batch_scans > 0:
        from reflectfilter.io import write_scan

        tmp = Path(tempfile.mkdtemp(prefix="rf-bench-"))
        scan_path = tmp / "paper-mirror.pcd"
        write_scan(scan_path, scans[0].scan)
        if opts.cold_runs > 0:
            progress("cold start")
            doc["cold_start"] = bench_cold_start(scan_path, opts)
        if opts.batch_scans > 0:
            progress(f"batch of {opts.batch_scans} scans")
            doc["batch"] = bench_batch(opts, notes)
    doc["targets"] = targets(doc)
    doc["machine"]["load_average_end"] = list(os.getloadavg())
    return doc
