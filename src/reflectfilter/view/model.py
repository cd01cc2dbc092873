"""What the 3D view shows, loaded from files into plain arrays; no browser, no viser.

A path is one of:

- a filtered scan (fields ``label`` and ``rx ry rz``), its objects JSON beside it
  (``<stem>.objects.json`` as a folder run of ``filter`` writes it, or ``<stem>.json``) or
  given explicitly;
- a post-filter output folder (``objects.json`` with its ``scans``, the re-labelled scans,
  and the fused map);
- a raw scan (no ``label``), filtered here with the library's defaults (or a config).

Each becomes one or more :class:`CloudView` (points split per label, the phantoms' real
places beside them, counts over all points, the sensor pose) with the objects drawn in it.
Clouds above :data:`MAX_DISPLAY_POINTS` are thinned by a fixed-seed subsample for display;
the counts stay those of the whole cloud.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.errors import ScanFormatError
from reflectfilter.labels import Label
from reflectfilter.scan import Pose, ScanTuple, rotation_to_quaternion

#: Points drawn per cloud at most; a browser stays fluid below this on a software renderer.
MAX_DISPLAY_POINTS = 1_000_000
#: Seed of the display subsample, so that one file always looks the same.
DECIMATION_SEED = 0
#: File name of the post-filter's fused objects.
POSTFILTER_OBJECTS = "objects.json"
_SCAN_SUFFIXES = (".pcd", ".ply", ".las", ".laz")


def label_colours() -> dict[Label, tuple[int, int, int]]:
    """RGB (0-255) per label: those of the label pictures the demo draws."""
    from reflectfilter.eval.plots import LABEL_COLOURS

    return {lab: _rgb(hex_) for lab, hex_ in LABEL_COLOURS.items()}


def _rgb(hex_: str) -> tuple[int, int, int]:
    h = hex_.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


@dataclass(frozen=True, slots=True)
class ViewObject:
    """One detected object: its rectangle and what the checks said."""

    id: int
    type: str
    corners: NDArray[np.float64]  #: (4, 3), in order around the rectangle
    width: float
    height: float
    #: check name → (value shown, vote)
    checks: Mapping[str, tuple[str, str]] = field(default_factory=dict)

    @property
    def centre(self) -> NDArray[np.float64]:
        out: NDArray[np.float64] = self.corners.mean(axis=0)
        return out

    def caption(self) -> str:
        return f"{self.id}: {self.type} {self.width:.2f} x {self.height:.2f} m"

    def details(self) -> str:
        """The checks' values and votes, one per line."""
        return "\n".join(f"{name}: {value} → {vote}" for name, (value, vote) in self.checks.items())


@dataclass(frozen=True, slots=True)
class CloudView:
    """One cloud as displayed: per label, the positions measured and the corrected ones."""

    name: str
    #: label → (m, 3) float32 positions as measured (after any display subsample)
    points: Mapping[Label, NDArray[np.float32]]
    #: label → (m, 3) float32 ``rx ry rz`` (the real place of a phantom; else the same)
    corrected: Mapping[Label, NDArray[np.float32]]
    #: label → number of points in the whole cloud
    counts: Mapping[Label, int]
    n_total: int
    n_shown: int
    #: sensor pose in the frame of the points; ``None`` for a fused map (many poses)
    pose: Pose | None
    objects: Sequence[ViewObject]

    @property
    def decimated(self) -> bool:
        return self.n_shown < self.n_total

    def inner_box(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The 5th and 95th percentile of the shown points per axis (outliers aside)."""
        shown = [p for p in self.points.values() if len(p)]
        if not shown:
            c = self.centre()
            return c - 1.0, c + 1.0
        allp = np.concatenate(shown)
        lo, hi = np.percentile(allp, [5.0, 95.0], axis=0)
        return lo.astype(np.float64), hi.astype(np.float64)

    def centre(self) -> NDArray[np.float64]:
        """Centre of the bounding box of the shown points (the sensor's place when empty)."""
        shown = [p for p in self.points.values() if len(p)]
        if not shown:
            return np.zeros(3) if self.pose is None else self.pose.translation.copy()
        allp = np.concatenate(shown)
        out: NDArray[np.float64] = (allp.min(axis=0).astype(np.float64) + allp.max(axis=0)) / 2
        return out


@dataclass(frozen=True, slots=True)
class ViewModel:
    """Everything the page shows: clouds (a slider picks one when there are several)."""

    title: str
    clouds: Sequence[CloudView]
    notes: Sequence[str] = ()

    def camera_target(self, index: int = 0) -> NDArray[np.float64]:
        """The centre of the cloud's objects (mean of their corners), else the cloud's centre."""
        cloud = self.clouds[index]
        if cloud.objects:
            out: NDArray[np.float64] = np.concatenate([o.corners for o in cloud.objects]).mean(0)
            return out
        return cloud.centre()

    def camera_position(self, index: int = 0) -> NDArray[np.float64]:
        """A place to look at the target from: behind the sensor and above it, as if looking
        over its shoulder, kept inside the cloud's central box (a room scan is closed: from
        outside, its walls and ceiling hide everything)."""
        cloud = self.clouds[index]
        target = self.camera_target(index)
        eye = cloud.pose.translation if cloud.pose is not None else cloud.centre()
        away = np.array([eye[0] - target[0], eye[1] - target[1], 0.0])
        dist = float(np.linalg.norm(away))
        away = away / dist if dist > 0.1 else np.array([-1.0, -1.0, 0.0]) / np.sqrt(2.0)
        side = np.array([-away[1], away[0], 0.0])  # a little aside: the sensor not in the way
        pos = eye + 1.5 * away + 0.8 * side + np.array([0.0, 0.0, 1.2])
        lo, hi = cloud.inner_box()
        out: NDArray[np.float64] = np.clip(pos, lo, np.maximum(lo, hi))
        return out


# --- building a cloud --------------------------------------------------------------------------


def display_subsample(n: int, limit: int = MAX_DISPLAY_POINTS) -> NDArray[np.intp] | None:
    """Indices (sorted) of ``limit`` of ``n`` points picked with a fixed seed; ``None`` when all
    ``n`` fit. A random pick, not a stride: a stride aliases with the scan's line pattern."""
    if n <= limit:
        return None
    rng = np.random.default_rng(DECIMATION_SEED)
    return np.sort(rng.choice(n, size=limit, replace=False))


def cloud_view(
    name: str,
    xyz: NDArray[Any],
    labels: NDArray[Any],
    corrected: NDArray[Any] | None,
    pose: Pose | None,
    objects: Sequence[ViewObject],
    limit: int = MAX_DISPLAY_POINTS,
) -> CloudView:
    """Split a labelled cloud per label, thinned to ``limit`` points for display."""
    labels = np.asarray(labels)
    hist = np.bincount(labels.astype(np.intp), minlength=len(Label))
    counts = {lab: int(hist[lab]) for lab in Label}
    pick = display_subsample(len(labels), limit)
    if pick is not None:
        xyz, labels = xyz[pick], labels[pick]
        corrected = None if corrected is None else corrected[pick]
    pos = np.asarray(xyz, dtype=np.float32)
    cor = pos if corrected is None else np.asarray(corrected, dtype=np.float32)
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(len(Label) + 1))
    points, moved = {}, {}
    for lab in Label:
        idx = order[bounds[lab] : bounds[lab + 1]]
        points[lab], moved[lab] = pos[idx], cor[idx]
    return CloudView(name, points, moved, counts, int(hist.sum()), len(labels), pose, objects)


def _labels_of(path: Path, scan: ScanTuple) -> NDArray[np.uint8]:
    raw = np.asarray(scan.fields["label"])
    if raw.size and (raw.min() < 0 or raw.max() >= len(Label)):
        raise ScanFormatError(
            f"{path}: field 'label' holds {int(raw.max())}, "
            f"not one of the labels 0..{len(Label) - 1}"
        )
    return raw.astype(np.uint8)


def _is_filtered(scan: ScanTuple) -> bool:
    return all(k in scan.fields for k in ("label", "rx", "ry", "rz"))


def _corrected(scan: ScanTuple) -> NDArray[np.float64]:
    return np.stack([np.asarray(scan.fields[k], np.float64) for k in ("rx", "ry", "rz")], axis=1)


# --- objects JSON ------------------------------------------------------------------------------


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float | int):
        return f"{value:.{digits}g}"
    return str(value)


def _numbers(values: Sequence[Any], decimals: int) -> str:
    """Comma-separated, fixed decimals; ``-`` for a value the JSON left out (not finite)."""
    return ", ".join("-" if v is None else f"{float(v):.{decimals}f}" for v in values)


def objects_from_json(path: Path, doc: Any) -> list[ViewObject]:
    """The objects of an objects JSON document (as `filter --objects` writes it); errors name
    ``path``."""
    try:
        out = []
        for o in doc["objects"]:
            corners = np.asarray(o["corners"], dtype=np.float64)
            if corners.shape != (4, 3) or not np.isfinite(corners).all():
                raise ValueError("corners are not 4 finite xyz")
            c = o.get("checks", {})
            checks: dict[str, tuple[str, str]] = {}
            if "mean_intensity_factor" in c:
                f = c["mean_intensity_factor"]
                checks["mean intensity factor"] = (_fmt(f.get("value")), str(f.get("vote")))
            if "transformation" in c:
                t = c["transformation"]
                rot, tra = t.get("rotation_deg") or [], t.get("translation_m") or []
                shown = "-"
                if rot or tra:
                    shown = f"({_numbers(rot, 1)}°; {_numbers(tra, 2)} m)"
                if t.get("fitness") is not None:
                    shown += f", fitness {_fmt(t['fitness'], 2)}"
                checks["ICP"] = (shown, str(t.get("vote")))
            if "intensity_variation" in c:
                v = c["intensity_variation"]
                value = v.get("value")
                shown = "-" if value is None else f"{100 * float(value):.0f} %"
                checks["intensity variation"] = (shown, str(v.get("vote")))
            out.append(
                ViewObject(
                    int(o["id"]),
                    str(o["type"]),
                    corners,
                    float(o["width"]),
                    float(o["height"]),
                    checks,
                )
            )
        return out
    except (KeyError, TypeError, ValueError) as exc:
        raise ScanFormatError(
            f"{path}: not an objects JSON ({type(exc).__name__}: {exc})"
        ) from None


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScanFormatError(f"{path}: cannot read ({exc.strerror})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ScanFormatError(f"{path}: not JSON ({exc})") from None


def objects_beside(scan_path: Path) -> Path | None:
    """The objects JSON of a filtered scan: ``<stem>.objects.json`` (folder runs of ``filter``)
    or ``<stem>.json`` (``filter IN -o X.pcd --objects X.json``)."""
    for candidate in (
        scan_path.with_name(f"{scan_path.stem}.objects.json"),
        scan_path.with_suffix(".json"),
    ):
        if candidate.is_file():
            return candidate
    return None


# --- loading paths -----------------------------------------------------------------------------


def load_view(
    paths: Sequence[Path],
    objects: Path | None = None,
    config: Config | None = None,
    limit: int = MAX_DISPLAY_POINTS,
) -> ViewModel:
    """The view of ``paths``: scans, or one post-filter output folder."""
    if not paths:
        raise ScanFormatError("view: no path given")
    if objects is not None and (len(paths) != 1 or paths[0].is_dir()):
        raise ScanFormatError(f"{objects}: --objects goes with one scan file")
    if len(paths) == 1 and (paths[0] / POSTFILTER_OBJECTS).is_file():
        return load_postfilter_folder(paths[0], limit)
    files: list[Path] = []
    for p in paths:
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix.lower() in _SCAN_SUFFIXES)
            if not found:
                raise ScanFormatError(f"{p}: folder holds no scans and no {POSTFILTER_OBJECTS}")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise ScanFormatError(f"{p}: no such file or folder")
    notes: list[str] = []
    clouds = [_load_scan(f, objects, config, limit, notes) for f in files]
    title = files[0].name if len(files) == 1 else f"{len(files)} scans"
    return ViewModel(title, clouds, tuple(notes))


def _load_scan(
    path: Path, objects: Path | None, config: Config | None, limit: int, notes: list[str]
) -> CloudView:
    from reflectfilter.io import read_scan

    scan = read_scan(path)
    if _is_filtered(scan):
        json_path = objects or objects_beside(path)
        objs = [] if json_path is None else objects_from_json(json_path, _read_json(json_path))
        if json_path is None:
            notes.append(f"{path.name}: no objects JSON beside it; no rectangles drawn")
        return cloud_view(
            path.name,
            scan.xyz,
            _labels_of(path, scan),
            _corrected(scan),
            scan.viewpoint,
            objs,
            limit,
        )
    from reflectfilter.prefilter.pipeline import PreFilter
    from reflectfilter.profiles import apply_profile, profile_for_scan

    if objects is not None:
        raise ScanFormatError(f"{path}: a raw scan (no 'label'); --objects needs a filtered one")
    if config is None:
        name = profile_for_scan(scan)
        config = apply_profile(Config(), name) if name else Config()
    result = PreFilter(config).process(scan)
    objs = objects_from_json(path, result.objects_json())
    notes.append(f"{path.name}: raw scan, filtered now ({result.timing_ms['total']:.0f} ms)")
    return cloud_view(
        path.name, scan.xyz, result.labels, result.corrected, scan.viewpoint, objs, limit
    )


def load_postfilter_folder(folder: Path, limit: int = MAX_DISPLAY_POINTS) -> ViewModel:
    """A ``postfilter -o OUT`` folder: each re-labelled scan, then the fused map, with the
    fused objects in all of them."""
    from reflectfilter.io import read_scan

    json_path = folder / POSTFILTER_OBJECTS
    doc = _read_json(json_path)
    objs = objects_from_json(json_path, doc)
    names = doc.get("scans") if isinstance(doc, dict) else None
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ScanFormatError(f"{json_path}: has no 'scans' list (not a post-filter output)")
    scan_files = []
    for n in names:
        hits = [folder / f"{n}{s}" for s in _SCAN_SUFFIXES if (folder / f"{n}{s}").is_file()]
        if not hits:
            raise ScanFormatError(f"{folder / n}.pcd: scan named in {json_path} is missing")
        scan_files.append(hits[0])
    maps = sorted(
        f for f in folder.iterdir() if f.suffix.lower() in _SCAN_SUFFIXES and f not in scan_files
    )
    fused = read_scan(maps[0]) if maps else None
    if fused is not None and "label" not in fused.fields:
        raise ScanFormatError(f"{maps[0]}: the fused map has no 'label' field")
    clouds: list[CloudView] = []
    for k, path in enumerate(scan_files):
        scan = read_scan(path)
        if not _is_filtered(scan):
            raise ScanFormatError(f"{path}: no 'label' and 'rx ry rz' (not a post-filter output)")
        labels = _labels_of(path, scan)
        xyz, corrected, pose = scan.xyz, _corrected(scan), scan.viewpoint
        to_map = None if fused is None else _pose_from_map(scan.xyz, labels, fused, k)
        if to_map is not None:  # written in its own frame (a pose file): move it into the map's
            r = to_map.rotation_matrix()
            xyz = xyz @ r.T + to_map.translation
            corrected = corrected @ r.T + to_map.translation
            pose = to_map.compose(pose)
        clouds.append(cloud_view(path.name, xyz, labels, corrected, pose, objs, limit))
    if fused is not None:
        mlabels = _labels_of(maps[0], fused)
        clouds.append(cloud_view(maps[0].name, fused.xyz, mlabels, None, None, objs, limit))
    title = f"{folder.name}: {len(scan_files)} scans" + (", fused map" if fused is not None else "")
    return ViewModel(title, clouds)


def _pose_from_map(
    xyz: NDArray[np.float64], labels: NDArray[np.uint8], fused: ScanTuple, index: int
) -> Pose | None:
    """The rigid motion from a scan's file frame into the map's frame, or ``None`` when the
    scan already lies in it.

    The map holds the scan's points of the map labels in their order (only phantoms moved),
    so those pairs give the motion exactly (Kabsch); ``None`` too when they do not pair up.
    """
    from reflectfilter.postfilter.output import MAP_LABELS

    if "scan" not in fused.fields:
        return None
    kept = np.isin(labels, MAP_LABELS)
    mine = (np.asarray(fused.fields["scan"]) == index) & np.isin(fused.fields["label"], MAP_LABELS)
    if int(kept.sum()) != int(mine.sum()) or kept.sum() < 3:
        return None
    a, b = xyz[kept], fused.xyz[mine]
    if np.allclose(a, b, atol=1e-3):
        return None
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    moved = (a - ca) @ rot.T + cb
    if not np.allclose(moved, b, atol=1e-2):  # not the same points: leave the frame alone
        return None
    return Pose(cb - rot @ ca, rotation_to_quaternion(rot))
