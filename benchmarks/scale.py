"""``python -m benchmarks.scale``: `reflectfilter filter` on single scans of millions of points.

Each scan is simulated, not replicated: the rotating Hokuyo of the project's simulator with
a finer angular step and a slower turn (both by the same factor, the footprint shrunk with
the step, so neighbouring footprints still just touch), in a built-in scene with a mirror
and a glass pane (default ``mirror-and-glass``), so the scan has its objects and millions
of points on and behind them. The half turn is traced in azimuth sectors (same sensor,
consecutive start azimuths) to bound the simulator's own memory; the sectors' pulses are
numbered on, so the scan is one cloud as the device would give it.

Each scan is simulated and written to a temporary binary PCD by one process, then filtered
by ``reflectfilter filter`` in another: the wall time is that process's, end to end (start,
read, filter, write); its peak memory is the larger of the kernel's figure at its exit and
the objects JSON's ``memory_mb.process`` (the pre-filter resets the kernel's high-water
mark per stage, see :mod:`reflectfilter.prefilter.timing`). This process imports neither
numpy nor reflectfilter: a child's figure at exit starts from its parent's high-water mark
(fork and exec hand it on), so the parent must stay small. Before the first scan one small
scan is filtered untimed, so that numba's kernel cache is filled.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from reflectfilter.scan import ScanTuple
    from reflectfilter.sim import SensorModel

#: The issue's targets: points, wall seconds, peak GB.
TARGETS = {5_000_000: (20.0, 2.0), 10_000_000: (45.0, 4.0)}
#: Beams traced at once by the simulator (its arrays hold five sub-rays per beam).
SECTOR_BEAMS = 1_500_000


def dense_sensor(points: float, base: SensorModel, points_per_beam: float) -> SensorModel:
    """The default sensor with step and turn both finer by one factor, for about ``points``."""
    factor = math.sqrt(max(points / points_per_beam / base.n_beams, 1.0))
    return base.model_copy(
        update={
            "step_deg": base.step_deg / factor,
            "beam_divergence_deg": base.beam_divergence_deg / factor,
            "rotation_rpm": base.rotation_rpm / factor,
        }
    )


def dense_scan(points: float, scene_name: str, seed: int) -> ScanTuple:
    """A simulated scan of about ``points`` points of the scene (see the module text)."""
    import numpy as np

    from reflectfilter.scan import ScanTuple
    from reflectfilter.sim import SensorModel, load_scene, simulate

    scene = load_scene(scene_name)
    base = SensorModel()
    pilot = simulate(scene, base, seed=seed)
    sensor = dense_sensor(points, base, len(pilot.scan) / base.n_beams)
    sectors = max(1, math.ceil(sensor.n_beams / SECTOR_BEAMS))
    parts: list[ScanTuple] = []
    viewpoint = pilot.scan.viewpoint
    offset = 0
    for s in range(sectors):
        part = sensor.model_copy(
            update={
                "turn_fraction": sensor.turn_fraction / sectors,
                "start_azimuth_deg": sensor.start_azimuth_deg
                + 360.0 * sensor.turn_fraction * s / sectors,
            }
        )
        scan = simulate(scene, part, seed=seed * 1000 + s).scan
        assert scan.beam is not None  # the simulator numbers its pulses
        parts.append(ScanTuple(scan.xyz, scan.intensity, scan.echo, scan.beam + offset))
        offset += part.n_beams
    return ScanTuple(
        np.concatenate([p.xyz for p in parts]),
        np.concatenate([p.intensity for p in parts]),
        np.concatenate([p.echo for p in parts]),
        np.concatenate([p.beam for p in parts if p.beam is not None]),
        {},
        viewpoint,
    )


def make_scan(points: float, scene: str, seed: int, path: Path) -> int:
    """Simulate a scan of about ``points`` points into the PCD ``path``; its size."""
    from reflectfilter.io.pcd import write_pcd
    from reflectfilter.sim import SensorModel, load_scene, simulate

    if points <= 0:  # the warm-up scan: the default sensor
        scan = simulate(load_scene(scene), SensorModel(), seed=seed).scan
    else:
        scan = dense_scan(points, scene, seed)
    write_pcd(path, scan)
    return len(scan)


def _make_in_child(points: float, scene: str, seed: int, path: Path) -> int:
    cmd = [sys.executable, "-m", "benchmarks.scale", "--make", str(points), str(path)]
    cmd += ["--scene", scene, "--seed", str(seed)]
    done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return int(done.stdout.split()[-1])


def _pcd_points(path: Path) -> int:
    """The POINTS of a kept PCD's header."""
    with path.open("rb") as f:
        for line in f:
            if line.startswith(b"POINTS"):
                return int(line.split()[1])
    raise ValueError(f"{path}: no POINTS line")


def run_filter(scan_path: Path, work: Path) -> dict[str, Any]:
    """``reflectfilter filter`` on one file in a process of its own: wall, peak, stages."""
    out, objects = work / "out.pcd", work / "objects.json"
    cmd = [sys.executable, "-m", "reflectfilter.cli", "filter", str(scan_path), "-o", str(out)]
    cmd += ["--objects", str(objects)]
    log_out, log_err = work / "stdout.txt", work / "stderr.txt"
    with log_out.open("wb") as fo, log_err.open("wb") as fe:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=fo, stderr=fe)
        _, status, usage = os.wait4(proc.pid, 0)  # the rusage of this child alone
        wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    proc.returncode = code
    if code != 0:
        raise RuntimeError(f"filter failed ({code}): {log_err.read_text().strip()}")
    doc = json.loads(objects.read_text(encoding="utf-8"))
    memory = doc.get("memory_mb", {})
    exit_peak = usage.ru_maxrss / 1024.0  # kB on Linux
    out.unlink()
    return {
        "wall_s": wall,
        "peak_rss_mb": max(exit_peak, float(memory.get("process", 0.0))),
        "peak_rss_mb_at_exit": exit_peak,
        "objects": [o["type"] for o in doc["objects"]],
        "n_behind": sum(int(o["n_behind"]) for o in doc["objects"]),
        "stages_ms": {k: v for k, v in doc["timing_ms"].items()},
        "stages_mb": {k: v for k, v in memory.items()},
        "summary": log_out.read_text().strip(),
    }


def bench(points: list[float], scene: str, seed: int, keep: Path | None) -> dict[str, Any]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="rf-scale-") as tmp:
        work = Path(tmp)
        warm = work / "warm.pcd"
        _make_in_child(0, scene, seed, warm)
        run_filter(warm, work)
        for n in points:
            t0 = time.perf_counter()
            path = (keep or work) / f"{scene}-{n:.0f}-{seed}.pcd"
            size = _pcd_points(path) if path.exists() else _make_in_child(n, scene, seed, path)
            sim_s = time.perf_counter() - t0
            print(f"{size} points simulated and written in {sim_s:.0f} s", file=sys.stderr)
            row = {"points": size, "scene": scene, **run_filter(path, work)}
            target = TARGETS.get(round(n))
            if target:
                row["target"] = {"wall_s": target[0], "peak_gb": target[1]}
                row["met"] = row["wall_s"] <= target[0] and row["peak_rss_mb"] <= target[1] * 1024
            rows.append(row)
            print_row(row)
            if keep is None:
                path.unlink()
    return {"scene": scene, "seed": seed, "cpus": os.cpu_count(), "scans": rows}


def print_row(row: dict[str, Any]) -> None:
    line = (
        f"{row['points']:>10,} points: wall {row['wall_s']:.1f} s, peak RSS "
        f"{row['peak_rss_mb']:.0f} MB; objects {', '.join(row['objects']) or 'none'}, "
        f"{row['n_behind']:,} points behind them"
    )
    if "target" in row:
        t = row["target"]
        line += f"; target <= {t['wall_s']:.0f} s, <= {t['peak_gb']:.0f} GB: "
        line += "met" if row["met"] else "NOT met"
    print(line)
    print(f"    {'stage':<22} {'ms':>10} {'peak MB':>9}")
    names = list(row["stages_ms"]) + [k for k in row["stages_mb"] if k not in row["stages_ms"]]
    for k in names:
        ms, mb = row["stages_ms"].get(k), row["stages_mb"].get(k)
        ms_s = f"{ms:10.0f}" if ms is not None else f"{'':>10}"
        mb_s = f"{mb:9.0f}" if mb is not None else f"{'—':>9}"
        print(f"    {k:<22} {ms_s} {mb_s}")
    sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.scale", description=__doc__)
    p.add_argument("--points", type=float, nargs="+", default=[2e6, 5e6, 1e7])
    p.add_argument("--scene", default="mirror-and-glass", help="a built-in scene's name")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--keep", type=Path, default=None, help="keep the scans in this folder (and reuse them)"
    )
    p.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    p.add_argument("--make", nargs=2, metavar=("POINTS", "PCD"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.make:  # the child that simulates one scan
        print(make_scan(float(a.make[0]), a.scene, a.seed, Path(a.make[1])))
        return 0
    if a.keep:
        a.keep.mkdir(parents=True, exist_ok=True)
    doc = bench(a.points, a.scene, a.seed, a.keep)
    if a.json:
        a.json.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return 0 if all(r.get("met", True) for r in doc["scans"]) else 1


if __name__ == "__main__":
    sys.exit(main())
