"""Scan files by suffix: the one list of single-scan formats, and the reader or writer each
suffix takes."""

from __future__ import annotations

import os
from pathlib import Path

from reflectfilter.errors import OutputError, ScanFormatError
from reflectfilter.io.atomic import StrPath
from reflectfilter.io.columns import DataKind
from reflectfilter.io.pcd import read_pcd, write_pcd
from reflectfilter.io.ply import read_ply, write_ply
from reflectfilter.scan import ScanTuple

__all__ = ["SCAN_SUFFIXES", "folder_scans", "read_scan", "write_scan"]

#: Single-scan file formats; a folder is searched for these.
SCAN_SUFFIXES = (".pcd", ".ply", ".las", ".laz")


def folder_scans(folder: Path) -> list[Path]:
    """The scan files of a folder, sorted by name (none: an empty list)."""
    return sorted(f for f in folder.iterdir() if f.suffix.lower() in SCAN_SUFFIXES)


def read_scan(path: StrPath) -> ScanTuple:
    """Read a scan file, choosing the reader by suffix (``.pcd`` or ``.ply``)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".pcd":
        return read_pcd(path)
    if suffix == ".ply":
        return read_ply(path)
    # LAS/LAZ files and bags need the optional extras `las` and `bags`.
    if suffix in (".las", ".laz"):
        from reflectfilter.io.las import read_las

        return read_las(path)
    if suffix in (".bag", ".db3", ".mcap") or (Path(path) / "metadata.yaml").is_file():
        return _first_bag_scan(path)
    raise ScanFormatError(
        f"{os.fspath(path)}: unknown scan format '{suffix}' "
        "(expected .pcd, .ply, .las, .laz or a bag)"
    )


def write_scan(path: StrPath, scan: ScanTuple, *, data: DataKind = "binary") -> None:
    """Write a scan, choosing the writer by suffix (``.pcd`` or ``.ply``).

    ``data`` is the PCD DATA kind; for PLY ``ascii`` or ``binary`` (little endian).
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".pcd":
        write_pcd(path, scan, data)
    elif suffix in (".las", ".laz"):  # the optional extra `las`
        from reflectfilter.io.las import write_las

        write_las(path, scan)
    elif suffix == ".ply":
        if data not in ("ascii", "binary"):
            raise OutputError(f"{os.fspath(path)}: PLY has no DATA kind '{data}'")
        write_ply(path, scan, binary=data == "binary")
    else:
        raise OutputError(
            f"{os.fspath(path)}: unknown scan format '{suffix}' (expected .pcd, .ply, .las or .laz)"
        )


def _first_bag_scan(path: StrPath) -> ScanTuple:
    """The first scan of a bag (topics guessed); :func:`reflectfilter.io.iter_scans` streams
    them all."""
    from reflectfilter.io.bag.read import iter_bag_scans

    if not Path(path).exists():
        raise ScanFormatError(f"{os.fspath(path)}: no such file or folder")
    for _, scan in iter_bag_scans(path):
        return scan
    raise ScanFormatError(f"{os.fspath(path)}: the bag holds no scan")
