"""Scan sources: every supported format as one stream of scans.

:func:`iter_scans` yields ``(key, scan)`` pairs from a PCD, PLY, LAS/LAZ file, a folder of
them, or a ROS 1/ROS 2 bag (streamed: one message in memory at a time);
:func:`expand_inputs` turns the files and folders a user names into the scan files they
hold. To filter the scans one at a time, see :class:`reflectfilter.stream.StreamFilter`.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from reflectfilter.errors import ScanFormatError
from reflectfilter.io.formats import SCAN_SUFFIXES, folder_scans, read_scan
from reflectfilter.io.keys import ScanKey
from reflectfilter.scan import ScanTuple

__all__ = ["expand_inputs", "iter_scans"]


def iter_scans(path: str | os.PathLike[str], **options: Any) -> Iterator[tuple[ScanKey, ScanTuple]]:
    """The scans of ``path``, one at a time, with a key naming each.

    Files: ``.pcd``, ``.ply``, ``.las``, ``.laz`` (one scan each; ``viewpoint=Pose`` sets a
    LAS sensor pose). A folder: its scan files sorted by name, or, holding metadata.yaml,
    a ROS 2 bag. Bags (``.bag``, ROS 2 folders, ``.db3``, ``.mcap``) take the options of
    :class:`reflectfilter.io.bag.BagScans`: ``topics``, ``joint``, ``fixed_frame``,
    ``geometry``, ``turn_deg``.
    """
    from reflectfilter.io.bag.info import is_bag

    p = Path(path)
    if is_bag(p):
        from reflectfilter.io.bag.read import iter_bag_scans

        if not p.exists():
            raise ScanFormatError(f"{p}: no such file or folder")
        yield from iter_bag_scans(p, **options)
        return
    if p.is_dir():
        files = folder_scans(p)
        if not files:
            raise ScanFormatError(f"{p}: folder holds no scans ({', '.join(SCAN_SUFFIXES)})")
        for i, f in enumerate(files):
            yield ScanKey(str(f), i), _read_file(f, options)
        return
    if not p.exists():
        raise ScanFormatError(f"{p}: no such file or folder")
    yield ScanKey(str(p)), _read_file(p, options)


def _read_file(path: Path, options: dict[str, Any]) -> ScanTuple:
    if path.suffix.lower() in (".las", ".laz"):
        from reflectfilter.io.las import read_las

        return read_las(path, **options)
    if options:
        raise ScanFormatError(f"{path}: options {sorted(options)} apply to bags and LAS only")
    return read_scan(path)


def expand_inputs(inputs: list[Path]) -> list[Path]:
    """Files as given; folders expand to the scans they hold, sorted by name."""
    out: list[Path] = []
    for p in inputs:
        if p.is_dir() and not (p / "metadata.yaml").is_file():  # a ROS 2 bag is a folder
            found = folder_scans(p)
            if not found:
                raise ScanFormatError(f"{p}: folder holds no .pcd, .ply, .las or .laz scans")
            out.extend(found)
        elif p.exists():
            out.append(p)
        else:
            raise ScanFormatError(f"{p}: no such file or folder")
    return out
