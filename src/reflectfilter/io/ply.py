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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import OutputError, ScanFormatError
from reflectfilter.io.ascii import _ascii_rows, _parse_ascii
from reflectfilter.io.atomic import StrPath, atomic_write
from reflectfilter.io.columns import (
    _columns_for_write,
    _require_fields,
    _scan_from_columns,
    _viewpoint,
)
from reflectfilter.io.guard import check_exact_size, count_text_rows, read_regular, refuse_empty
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
    """Read the vertices of a PLY file into a scan; errors name the file.

    Every element the header declares must be in the body, and nothing more: binary data
    must end exactly where the last element does, ascii data hold one line per item.
    """
    where = os.fspath(path)
    raw = read_regular(path)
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
    n = vertex.count
    if head.format == "ascii":
        body = raw[head.offset :]
        try:
            text = body.decode("ascii")
        except UnicodeDecodeError:
            raise ScanFormatError(f"{where}: ascii data holds non-text bytes") from None
        _check_ascii_lines(where, head, body)
        dtype = np.dtype([(f"c{i}", endian + p.code) for i, p in enumerate(vertex.properties)])
        # One line per item in ascii PLY, so earlier elements are skipped by line count.
        skip = sum(e.count for e in head.elements[:index])
        records = _parse_ascii(where, text, dtype, names, head.lines + 1, skip, n)
        if len(records) != n:
            raise ScanFormatError(
                f"{where}: truncated ascii data (expected {n} vertices, found {len(records)})"
            )
    else:
        start = _vertex_offset(where, raw, head, index, endian)
        dtype = np.dtype([(f"c{i}", endian + p.code) for i, p in enumerate(vertex.properties)])
        records = np.frombuffer(raw, dtype, count=n, offset=start)
        _check_byte_order(where, head.format, records, names)
    columns: dict[str, NDArray[Any]] = {}
    for i, name in enumerate(names):
        col = records[f"c{i}"]
        columns[name] = np.array(col, dtype=col.dtype.newbyteorder("="))
    return _scan_from_columns(where, columns, pose)


def _check_ascii_lines(where: str, head: _Header, body: bytes) -> None:
    """One line per declared item of every element, before any of them is parsed."""
    expected = sum(e.count for e in head.elements)
    found = count_text_rows(body)
    if found == expected:
        return
    declared = ", ".join(f"{e.count} {e.name}" for e in head.elements)
    if found < expected:
        raise ScanFormatError(
            f"{where}: truncated ascii data (expected {expected} lines: {declared}; found {found})"
        )
    raise ScanFormatError(
        f"{where}: {found - expected} lines of trailing data after the declared elements "
        f"(expected {expected} lines: {declared}; found {found})"
    )


def _vertex_offset(where: str, raw: bytes, head: _Header, index: int, endian: str) -> int:
    """Byte offset of the vertices, after every element of the binary body has been found
    where the header says and the body has been checked to end with the last one."""
    pos, start = head.offset, head.offset
    for i, element in enumerate(head.elements):
        if i != index:
            pos = _skip_element(where, raw, pos, element, endian)
            continue
        start = pos
        expected = element.count * sum(int(p.code[1]) for p in element.properties)
        if expected > len(raw) - pos:
            raise ScanFormatError(
                f"{where}: truncated binary data (expected {expected} bytes, "
                f"found {len(raw) - pos})"
            )
        pos += expected
    check_exact_size(where, "binary data", pos - head.offset, len(raw) - head.offset)
    return start


def _skip_element(where: str, raw: bytes, start: int, element: _Element, endian: str) -> int:
    """Byte offset just past a binary element other than the vertices."""
    left = len(raw) - start
    scalar = sum(int(p.code[1]) for p in element.properties if not p.count_code)
    if element.is_scalar():
        end = start + element.count * scalar
    else:
        # Each item holds at least its scalars and its lists' lengths: a count that the
        # rest of the file cannot hold is refused before the items are walked.
        least = element.count * (scalar + sum(int(p.count_code[1]) for p in element.properties))
        if least > left:
            raise ScanFormatError(
                f"{where}: truncated binary data in element '{element.name}' ({element.count} "
                f"items need at least {least} bytes, found {left})"
            )
        props = element.properties
        end = int(
            _walk_items(
                np.frombuffer(raw, np.uint8),
                start,
                element.count,
                np.array([int(p.code[1]) for p in props], np.int64),
                np.array([int(p.count_code[1]) if p.count_code else 0 for p in props], np.int64),
                np.array([p.count_code.startswith("i") for p in props], np.bool_),
                endian == ">",
            )
        )
        if end == -2:
            raise ScanFormatError(f"{where}: negative list length in element '{element.name}'")
    if end < 0 or end > len(raw):
        raise ScanFormatError(
            f"{where}: truncated binary data in element '{element.name}' "
            f"({element.count} items, {left} bytes left)"
        )
    return end


def _walk_items_kernel(
    buf: NDArray[np.uint8],
    start: int,
    count: int,
    sizes: NDArray[np.int64],
    count_sizes: NDArray[np.int64],
    signed: NDArray[np.bool_],
    big: bool,
) -> int:
    """End of ``count`` items of properties ``sizes`` (a list's entry size where
    ``count_sizes`` > 0: its length prefix), or -1 past the end, -2 a negative length."""
    pos, n = start, buf.shape[0]
    for _ in range(count):
        for j in range(sizes.shape[0]):
            cs = count_sizes[j]
            if cs == 0:
                pos += sizes[j]
                continue
            if pos + cs > n:
                return -1
            length = 0
            for b in range(cs):
                length = (length << 8) | int(buf[pos + (b if big else cs - 1 - b)])
            if signed[j] and length >= 1 << (8 * cs - 1):
                return -2
            pos += cs + length * sizes[j]
        if pos > n:
            return -1
    return pos


_walk_items: Callable[..., int] = numba.njit(cache=True, nogil=True)(_walk_items_kernel)

#: Byte order leaves the size alone, so it is judged from the coordinates. A coordinate is
#: plausible when it is 0, or finite with 1e-20 <= |v| <= 1e12 (m, or any unit a scan is
#: kept in). A float read in the wrong byte order takes its exponent from the low bits of
#: the mantissa, which are noise in a measured value: most coordinates become implausible,
#: while swapped back every one is plausible. A file is refused when fewer than half of its
#: coordinates are plausible as declared and at least 99 % in the other byte order. Data
#: that is implausible both ways (noise, NaN for missing returns) is no evidence either way,
#: and fewer than 100 points are too few to judge.
_PLAUSIBLE = (1e-20, 1e12)
_JUDGED_POINTS = 100
_SAMPLE = 4096


def _check_byte_order(where: str, fmt: str, records: NDArray[Any], names: list[str]) -> None:
    if len(records) < _JUDGED_POINTS:
        return
    step = max(1, len(records) // _SAMPLE)  # a spread sample judges as well as the whole
    cols = [records[f"c{names.index(a)}"][::step] for a in "xyz"]
    if any(c.dtype.kind != "f" for c in cols):
        return  # integer coordinates are plausible in either order
    declared = _plausible_share(cols)
    if declared >= 0.5:
        return
    swapped = _plausible_share([c.view(c.dtype.newbyteorder()) for c in cols])
    if swapped >= 0.99:
        other = "binary_big_endian" if fmt == "binary_little_endian" else "binary_little_endian"
        raise ScanFormatError(
            f"{where}: the data is not {fmt}: {100 * declared:.0f} % of the coordinates are "
            f"plausible as declared, {100 * swapped:.0f} % as {other}"
        )


def _plausible_share(cols: list[NDArray[Any]]) -> float:
    lo, hi = _PLAUSIBLE
    total = 0
    with np.errstate(invalid="ignore", over="ignore"):
        for c in cols:
            a = np.abs(c.astype(np.float64))
            total += int(np.count_nonzero((a == 0) | ((a >= lo) & (a <= hi))))
    return total / max(1, sum(len(c) for c in cols))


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
            if _TYPES[words[2]][0] == "f":
                raise ScanFormatError(
                    f"{where}: header line {number}: a list length cannot be '{words[2]}'"
                )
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
    an (n, k) field becomes k properties ``name_0 ... name_{k-1}``. A scan with no points is
    refused (:func:`reflectfilter.io.guard.refuse_empty`).
    """
    where = os.fspath(path)
    refuse_empty(where, scan)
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
