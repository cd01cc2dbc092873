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
from reflectfilter.io.columns import DataKind
from reflectfilter.io.formats import write_scan
from reflectfilter.io.markers import object_text
from reflectfilter.scan import ScanTuple

if TYPE_CHECKING:
    from reflectfilter.prefilter.objects import DetectedObject

__all__ = [
    "Target",
    "check_outputs",
    "make_folder",
    "plan",
    "summary_line",
    "write_json",
    "write_outputs",
]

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
    """(input, output scan, objects JSON) per scan; with many, the output folder is made.

    Refused before anything is read or made: an output that is one of the inputs, and two
    outputs that are one file (``-o`` equal to ``--objects``). So an output folder equal to
    the input folder is refused (every scan would replace itself); one inside it is not, as
    a folder's scans are the files directly in it.
    """
    targets: list[Target]
    if many:
        targets = [(f, output / f.name, output / f"{f.stem}.objects.json") for f in files]
    else:
        targets = [(files[0], output, objects)]
    check_outputs(files, [p for t in targets for p in t[1:] if p is not None])
    if many:
        make_folder(output, "with many inputs the output must be a folder")
    return targets


def _identity(path: Path) -> tuple[object, ...]:
    """What makes two names one file: the device and inode of an existing file (hard and
    symbolic links too), else the resolved path."""
    try:
        st = path.stat()
    except OSError:
        return ("path", str(path.resolve()))
    return ("inode", st.st_dev, st.st_ino)


def check_outputs(inputs: Iterable[Path], outputs: Iterable[Path]) -> None:
    """Refuse an output that would replace an input, and two outputs that are one file."""
    ins = {_identity(p): p for p in inputs}
    seen: dict[tuple[object, ...], Path] = {}
    for out in outputs:
        key = _identity(out)
        if key in ins:
            raise OutputError(f"{out}: the output would overwrite the input {ins[key]}")
        if key in seen:
            raise OutputError(f"{out}: two outputs would be this one file ({seen[key]} too)")
        seen[key] = out


def _json_text(doc: dict[str, Any]) -> str:
    return json.dumps(doc, indent=2, default=float)


def write_json(path: Path, doc: dict[str, Any]) -> None:
    """A JSON document (numpy numbers as floats), written whole or not at all."""
    with atomic_write(path) as tmp:
        tmp.write_text(_json_text(doc), encoding="utf-8")


def write_outputs(
    out_path: Path,
    json_path: Path | None,
    labelled: ScanTuple,
    doc: dict[str, Any],
    pcd_data: DataKind = "binary",
) -> None:
    """Write the scan and its JSON; both or neither (atomic renames). A PCD scan is written
    with ``pcd_data`` as its DATA kind; other formats keep their default encoding."""
    data: DataKind = pcd_data if out_path.suffix.lower() == ".pcd" else "binary"
    if json_path is None:
        write_scan(out_path, labelled, data=data)
        return
    with atomic_write(json_path) as tmp_json:
        tmp_json.write_text(_json_text(doc), encoding="utf-8")
        write_scan(out_path, labelled, data=data)


def summary_line(name: str, n: int, objects: Iterable[DetectedObject], ms: float) -> str:
    """``name: n points, k objects (type w x h m, ...), t ms``: what a command prints per scan."""
    found = [object_text(o) for o in objects]
    objs = ", ".join(found)
    return (
        f"{name}: {n} points, {len(found)} objects"
        + (f" ({objs})" if objs else "")
        + (f", {ms:.0f} ms")
    )
