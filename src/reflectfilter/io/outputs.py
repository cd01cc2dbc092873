"""Where a command's outputs go and how they are written: the output of every input scan,
the output folder, the scan and its objects JSON together, and the summary line of a scan.

>>> from pathlib import Path
>>> plan([Path("in/a.pcd")], Path("out.pcd"), None, many=False)
[(PosixPath('in/a.pcd'), PosixPath('out.pcd'), None)]
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reflectfilter.errors import OutputError
from reflectfilter.io.atomic import atomic_write
from reflectfilter.io.formats import write_scan
from reflectfilter.io.markers import object_text
from reflectfilter.scan import ScanTuple

if TYPE_CHECKING:
    from reflectfilter.pipeline import DetectedObject

__all__ = ["Target", "make_folder", "plan", "summary_line", "write_json", "write_outputs"]

#: (input scan, output scan, objects JSON or None)
Target = tuple[Path, Path, Path | None]


def make_folder(folder: Path, not_a_file: str) -> None:
    """Make the output folder (and its parents); ``not_a_file`` says why a file there is
    refused."""
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{folder}: {not_a_file}")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot create folder ({exc.strerror})") from None


def plan(files: list[Path], output: Path, objects: Path | None, many: bool) -> list[Target]:
    """(input, output scan, objects JSON) per scan; with many, the output folder is made."""
    if not many:
        return [(files[0], output, objects)]
    make_folder(output, "with many inputs the output must be a folder")
    return [(f, output / f.name, output / f"{f.stem}.objects.json") for f in files]


def _json_text(doc: dict[str, Any]) -> str:
    return json.dumps(doc, indent=2, default=float)


def write_json(path: Path, doc: dict[str, Any]) -> None:
    """A JSON document (numpy numbers as floats), written whole or not at all."""
    with atomic_write(path) as tmp:
        tmp.write_text(_json_text(doc), encoding="utf-8")


def write_outputs(
    out_path: Path, json_path: Path | None, labelled: ScanTuple, doc: dict[str, Any]
) -> None:
    """Write the scan and its JSON; both or neither (atomic renames)."""
    if json_path is None:
        write_scan(out_path, labelled)
        return
    with atomic_write(json_path) as tmp_json:
        tmp_json.write_text(_json_text(doc), encoding="utf-8")
        write_scan(out_path, labelled)


def summary_line(name: str, n: int, objects: Iterable[DetectedObject], ms: float) -> str:
    """``name: n points, k objects (type w x h m, ...), t ms``: what a command prints per scan."""
    found = [object_text(o) for o in objects]
    objs = ", ".join(found)
    return (
        f"{name}: {n} points, {len(found)} objects"
        + (f" ({objs})" if objs else "")
        + (f", {ms:.0f} ms")
    )
