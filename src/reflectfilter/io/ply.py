"""PLY files: the ``vertex`` element of ascii, binary_little_endian and binary_big_endian files.

Scalar vertex properties of every PLY type (``char uchar short ushort int uint float double``
and the ``int8 ... float64`` names) become fields; other elements (faces, ...) are skipped.
The echo number may be called ``echo``, ``return_number`` or ``return`` (3DRef frames); the
name is kept in :attr:`ScanTuple.aliases` for writing back. PLY has no sensor pose: a
``comment VIEWPOINT tx ty tz qw qx qy qz`` line carries it (identity when absent).
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import OutputError, ScanFormatError
from reflectfilter.io.ascii import _ascii_rows, _parse_ascii
from reflectfilter.io.atomic import StrPath, atomic_write
from reflectfilter.io.columns import (
    _columns_for_write,
    _read_bytes,
    _require_fields,
    _scan_from_columns,
    _viewpoint,
)
from reflectfilter.scan import ScanTuple

__all__ = ["read_ply", "write_ply"]

_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
#: Names used when writing: the original PLY 1.0 ones, which every reader knows.
_WRITE_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort"}
_WRITE_NAMES |= {"i4": "int", "u4": "uint", "f4": "float", "f8": "double"}
_FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}


@dataclass
class _Property:
    name: str
    code: str  # numpy type code, e.g. "f4"
    count_code: str = ""  # for list properties: the type code of the length prefix


@dataclass
class _Element:
    name: str
    count: int
    properties: list[_Property] = field(default_factory=list)

    def is_scalar(self) -> bool:
        return all(not p.count_code for p in self.properties)


@dataclass
class _Header:
    format: str = ""
    elements: list[_Element] = field(default_factory=list)
    viewpoint: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    offset: int = 0
    lines: int = 0


def read_ply(path: StrPath) -> ScanTuple:
    """Read the vertices of a PLY file into a scan; errors name the file."""
    where = os.fspath(path)
    raw = _read_bytes(path)
    head = _parse_header(where, raw)
    pose = _viewpoint(where, head.viewpoint)
    index = next((i for i, e in enumerate(head.elements) if e.name == "vertex"), None)
    if index is None:
        raise ScanFormatError(f"{where}: has no vertex element")
    vertex = head.elements[index]
    if not vertex.is_scalar():
        raise ScanFormatError(f"{where}: list properties in the vertex element are not supported")
    if vertex.count == 0:
        raise ScanFormatError(f"{where}: has no points")
    names = [p.name for p in vertex.properties]
    duplicate = next((n for n in names if names.count(n) > 1), None)
    if duplicate is not None:
        raise ScanFormatError(f"{where}: vertex property '{duplicate}' appears twice")
    _require_fields(where, names)
    endian = _FORMATS[head.format] or "<"
    dtype = np.dtype([(f"c{i}", endian + p.code) for i, p in enumerate(vertex.properties)])
    n = vertex.count
    if head.format == "ascii":
        try:
            text = raw[head.offset :].decode("ascii")
        except UnicodeDecodeError:
            raise ScanFormatError(f"{where}: ascii data holds non-text bytes") from None
        # One line per item in ascii PLY, so earlier elements are skipped by line count.
        skip = sum(e.count for e in head.elements[:index])
        records = _parse_ascii(where, text, dtype, names, head.lines + 1, skip, n)
        if len(records) != n:
            raise ScanFormatError(
                f"{where}: truncated ascii data (expected {n} vertices, found {len(records)})"
            )
    else:
        start = head.offset
        for element in head.elements[:index]:
            start = _skip_element(where, raw, start, element, endian)
        expected, found = n * dtype.itemsize, len(raw) - start
        if found < expected:
            raise ScanFormatError(
                f"{where}: truncated binary data (expected {expected} bytes, found {found})"
            )
        records = np.frombuffer(raw, dtype, count=n, offset=start)
    columns: dict[str, NDArray[Any]] = {}
    for i, name in enumerate(names):
        col = records[f"c{i}"]
        columns[name] = np.array(col, dtype=col.dtype.newbyteorder("="))
    return _scan_from_columns(where, columns, pose)


def _skip_element(where: str, raw: bytes, start: int, element: _Element, endian: str) -> int:
    """Byte offset just past a binary element that comes before the vertices."""
    if element.is_scalar():
        end = start + element.count * sum(int(p.code[1]) for p in element.properties)
    else:
        # Items of list elements differ in length: walk them (rare; faces follow vertices).
        end = start
        try:
            for _ in range(element.count):
                for prop in element.properties:
                    if prop.count_code:
                        length = np.frombuffer(raw, endian + prop.count_code, 1, end)[0]
                        end += int(prop.count_code[1]) + int(length) * int(prop.code[1])
                    else:
                        end += int(prop.code[1])
        except ValueError:
            end = len(raw) + 1
    if end > len(raw):
        raise ScanFormatError(f"{where}: truncated binary data in element '{element.name}'")
    return end


def _parse_header(where: str, raw: bytes) -> _Header:
    head = _Header()
    pos, number = 0, 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise ScanFormatError(f"{where}: not a PLY file (no end_header line)")
        number += 1
        try:
            line = raw[pos:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise ScanFormatError(
                f"{where}: not a PLY file (header line {number} is not text)"
            ) from None
        pos = end + 1
        if number == 1:
            if line != "ply":
                raise ScanFormatError(f"{where}: not a PLY file (first line is not 'ply')")
            continue
        if line == "end_header":
            break
        words = line.split()
        if not words:
            continue
        _header_line(where, head, number, line, words)
    if not head.format:
        raise ScanFormatError(f"{where}: header has no format line")
    head.offset, head.lines = pos, number
    return head


def _header_line(where: str, head: _Header, number: int, line: str, words: list[str]) -> None:
    def bad() -> ScanFormatError:
        return ScanFormatError(f"{where}: malformed header line {number}: {line[:60]!r}")

    key = words[0]
    if key in ("comment", "obj_info"):
        if len(words) == 9 and words[1] == "VIEWPOINT":
            # A comment that does not parse is someone else's, not ours: ignore it.
            with contextlib.suppress(ValueError):
                head.viewpoint = [float(w) for w in words[2:]]
    elif key == "format":
        if len(words) != 3 or words[1] not in _FORMATS or head.format:
            raise bad()
        head.format = words[1]
    elif key == "element":
        if len(words) != 3 or not words[2].isdigit():
            raise bad()
        head.elements.append(_Element(words[1], int(words[2])))
    elif key == "property":
        if not head.elements:
            raise bad()
        if len(words) == 3 and words[1] in _TYPES:
            prop = _Property(words[2], _TYPES[words[1]])
        elif len(words) == 5 and words[1] == "list" and {words[2], words[3]} <= _TYPES.keys():
            prop = _Property(words[4], _TYPES[words[3]], _TYPES[words[2]])
        else:
            unknown = next((w for w in words[1:-1] if w != "list" and w not in _TYPES), None)
            if unknown is not None:
                raise ScanFormatError(
                    f"{where}: header line {number}: unknown property type '{unknown}'"
                )
            raise bad()
        head.elements[-1].properties.append(prop)
    else:
        raise bad()


def write_ply(path: StrPath, scan: ScanTuple, binary: bool = True) -> None:
    """Write a scan as a PLY vertex element, binary little endian or ascii.

    Values come back exactly from :func:`read_ply`. PLY has no 64-bit integers: such a
    field is written as ``int``/``uint`` when it fits, else as ``double`` when that is exact;
    an (n, k) field becomes k properties ``name_0 ... name_{k-1}``.
    """
    where = os.fspath(path)
    props: list[tuple[str, NDArray[Any]]] = []
    for name, col in _columns_for_write(where, scan):
        parts = (
            [(name, col)]
            if col.ndim == 1
            else [(f"{name}_{j}", col[:, j]) for j in range(col.shape[1])]
        )
        props.extend((key, _ply_column(where, key, values)) for key, values in parts)
    if len({k for k, _ in props}) != len(props):
        raise OutputError(f"{where}: expanded field names clash")
    pose = scan.viewpoint
    lines = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0"]
    lines.append("comment written by reflectfilter")
    if not (np.all(pose.translation == 0.0) and np.all(pose.rotation == [1.0, 0.0, 0.0, 0.0])):
        values = " ".join(repr(float(v)) for v in (*pose.translation, *pose.rotation))
        lines.append(f"comment VIEWPOINT {values}")
    lines.append(f"element vertex {len(scan)}")
    lines.extend(f"property {_WRITE_NAMES[col.dtype.str[1:]]} {key}" for key, col in props)
    lines.append("end_header")
    header = ("\n".join(lines) + "\n").encode("ascii")
    if binary:
        record = np.dtype(
            [(f"c{i}", col.dtype.newbyteorder("<")) for i, (_, col) in enumerate(props)]
        )
        out = np.empty(len(scan), record)
        for i, (_, col) in enumerate(props):
            out[f"c{i}"] = col
        body = out.tobytes()
    else:
        body = _ascii_rows([col for _, col in props]).encode("ascii")
    with atomic_write(path) as tmp, open(tmp, "wb") as fh:
        fh.write(header)
        fh.write(body)


def _ply_column(where: str, name: str, col: NDArray[Any]) -> NDArray[Any]:
    """``col`` in a PLY type that holds its values exactly."""
    if col.dtype.itemsize < 8 or col.dtype.kind == "f":
        return col
    if len(col) == 0:
        return col.astype(np.int32)
    lo, hi = int(col.min()), int(col.max())
    for target in (np.int32, np.uint32):
        info = np.iinfo(target)
        if info.min <= lo and hi <= info.max:
            return col.astype(target)
    if lo >= -(2**53) and hi <= 2**53:  # every integer up to 2**53 is a double
        return col.astype(np.float64)
    raise OutputError(f"{where}: field '{name}' holds integers PLY cannot store exactly")
