"""The work behind ``reflectfilter postfilter`` and ``reflectfilter eval --trajectory``.

The CLI module only declares the options; reading, running and writing live here.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reflectfilter.config import Config
from reflectfilter.errors import OutputError, ScanDataError, ScanFormatError
from reflectfilter.io.columns import DataKind
from reflectfilter.postfilter.history import PostFilterRun, postfilter_sequence
from reflectfilter.postfilter.output import Phantoms, fused_map, objects_json
from reflectfilter.postfilter.poses import PoseTable
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.scan import Pose, ScanTuple
from reflectfilter.spatial.geometry import FloatArray

#: Suffixes a re-labelled scan keeps; anything else is written as PCD.
_WRITABLE = (".pcd", ".ply")


@dataclass(frozen=True, slots=True)
class InputScan:
    """A scan as read (its own frame), its pose into the common frame, and a name."""

    name: str
    suffix: str
    scan: ScanTuple
    pose: Pose  #: input frame → common frame (identity when the points are already there)

    def world(self) -> ScanTuple:
        return self.scan if self.pose.is_identity() else self.scan.transformed(self.pose)

    def to_input_frame(self, points: FloatArray) -> FloatArray:
        if self.pose.is_identity():
            return points
        out: FloatArray = (points - self.pose.translation) @ self.pose.rotation_matrix()
        return out


def read_inputs(
    paths: Sequence[Path],
    poses: Path | None,
    topics: Sequence[str] = (),
    frame: str | None = None,
) -> list[InputScan]:
    """Scan files (with VIEWPOINT, or a pose file by timestamp), or the scans of a bag."""
    from reflectfilter.io import read_scan

    table = PoseTable.read(poses) if poses is not None else None
    out: list[InputScan] = []
    for p in paths:
        if _is_bag(p):
            out.extend(_bag_inputs(p, table, topics, frame))
            continue
        scan = read_scan(p)
        pose = table.lookup(p.stem) if table is not None else Pose()
        out.append(InputScan(p.stem, p.suffix.lower(), scan, pose))
    names = [s.name for s in out]
    if len(set(names)) != len(names):
        raise ScanDataError("post-filter: two input scans have the same name; outputs would clash")
    return out


def _is_bag(path: Path) -> bool:
    try:
        from reflectfilter.io.bag import is_bag
    except ImportError:  # the bag reader is optional
        return False
    return bool(is_bag(path))


def _bag_inputs(
    path: Path, table: PoseTable | None, topics: Sequence[str], frame: str | None
) -> list[InputScan]:
    """The scans of a bag: in its fixed frame with their tf poses as viewpoints, or posed by
    the pose file at their stamps."""
    from reflectfilter.io.bag import iter_bag_scans

    out = []
    for k, (key, scan) in enumerate(iter_bag_scans(path, topics=topics, fixed_frame=frame)):
        stamp = float(getattr(key, "stamp_ns", 0)) * 1e-9
        pose = table.pose_at(stamp) if table is not None else Pose()
        out.append(InputScan(f"{path.stem}_{k:05d}", ".pcd", scan, pose))
    if not out:
        raise ScanFormatError(f"{path}: the bag holds no scan")
    return out


def run_postfilter(
    inputs: Sequence[InputScan],
    output: Path,
    cfg_for: Callable[[ScanTuple], Config],
    phantoms: Phantoms,
    map_name: str,
    echo: Callable[[str], None],
    warn: Callable[[str], None],
    *,
    pcd_data: DataKind = "binary",
) -> PostFilterRun:
    """Pre- and post-filter ``inputs``; write the re-labelled scans, objects.json and the map
    (its PCD files with ``pcd_data`` as their DATA kind)."""
    if not inputs:
        raise ScanDataError("post-filter: no scans")
    if len(inputs) > 1 and all(s.world().viewpoint.is_identity() for s in inputs):
        warn(
            "reflectfilter: warning: no scan has a pose (VIEWPOINT or --poses); "
            "they are fused as if all were taken from one place"
        )
    cfg = cfg_for(inputs[0].scan)
    worlds = [s.world() for s in inputs]
    t0 = time.perf_counter()
    pre = PreFilter(cfg)
    results = [pre.process(w) for w in worlds]
    t1 = time.perf_counter()
    run = postfilter_sequence(worlds, cfg, [s.name for s in inputs], results)
    t2 = time.perf_counter()
    timing = {"prefilter": (t1 - t0) * 1e3, "postfilter": (t2 - t1) * 1e3}
    # Everything is computed before the first file is written: a bad input leaves nothing.
    _write(inputs, run, output, phantoms, map_name, timing, pcd_data)
    for s, f in zip(inputs, run.scans, strict=True):
        before = int(np.count_nonzero(f.labels != f.prefilter.labels))
        echo(f"{s.name}: {len(s.scan)} points, {before} labels changed by the post-filter")
    for o in run.objects:
        echo(
            f"object {o.id}: {o.type.value} {o.rectangle.width:.2f} x {o.rectangle.height:.2f} m, "
            f"seen in {o.observations} scans"
        )
    echo(f"{output}: {len(run.scans)} scans, objects.json, {map_name}")
    return run


def _write(
    inputs: Sequence[InputScan],
    run: PostFilterRun,
    output: Path,
    phantoms: Phantoms,
    map_name: str,
    timing: dict[str, float],
    pcd_data: DataKind,
) -> None:
    from reflectfilter.io import atomic_write, write_scan
    from reflectfilter.io.outputs import make_folder

    make_folder(output, "the post-filter writes a folder; this is a file")
    names = {f"{s.name}{s.suffix if s.suffix in _WRITABLE else '.pcd'}" for s in inputs}
    if map_name in names or map_name == "objects.json":
        raise OutputError(f"{output / map_name}: the map would overwrite a scan or objects.json")
    for s, f in zip(inputs, run.scans, strict=True):
        corrected = s.to_input_frame(f.corrected)
        r = Result(f.labels, corrected, [], {}, run.config)
        suffix = s.suffix if s.suffix in _WRITABLE else ".pcd"
        write_scan(
            output / f"{s.name}{suffix}", r.labelled_scan(s.scan), data=_data(suffix, pcd_data)
        )
    map_data = _data(Path(map_name).suffix.lower(), pcd_data)
    write_scan(output / map_name, fused_map(run.scans, phantoms), data=map_data)
    with atomic_write(output / "objects.json") as tmp:
        tmp.write_text(json.dumps(objects_json(run, timing), indent=2), encoding="utf-8")


def _data(suffix: str, pcd_data: DataKind) -> DataKind:
    """The DATA kind of one output: ``pcd_data`` for PCD, the default for other formats."""
    return pcd_data if suffix == ".pcd" else "binary"
