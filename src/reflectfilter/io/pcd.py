"""PCD v0.7 files (the canonical scan format): DATA ascii, binary and binary_compressed.

Field types F4 F8 I1 I2 I4 I8 U1 U2 U4 U8; a field with COUNT k > 1 becomes an (n, k)
array. ``VIEWPOINT tx ty tz qw qx qy qz`` is the sensor pose. binary_compressed is LZF
over the column-major data (all values of the first field, then the second, ...), after
two uint32: compressed size and uncompressed size.

>>> data = bytes(range(20)) * 50
>>> packed = lzf_compress(data)
>>> len(packed) < len(data), lzf_decompress(packed, len(data)) == data
(True, True)
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, BinaryIO

import numba
import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import OutputError, ScanFormatError
from reflectfilter.io.ascii import _ascii_rows, _diagnose_ascii, _parse_ascii
from reflectfilter.io.atomic import StrPath, atomic_write
from reflectfilter.io.columns import (
    DataKind,
    _columns_for_write,
    _require_fields,
    _scan_from_columns,
    _viewpoint,
)
from reflectfilter.io.guard import check_exact_size, count_text_rows, read_regular, refuse_empty
from reflectfilter.scan import ScanTuple

__all__ = ["lzf_compress", "lzf_decompress", "read_pcd", "write_pcd"]

_SIZES = {"F": (4, 8), "I": (1, 2, 4, 8), "U": (1, 2, 4, 8)}
_KINDS = {"F": "f", "I": "i", "U": "u"}
_DATA_KINDS = ("ascii", "binary", "binary_compressed")
#: numpy's limit on the length of a field; PCL's widest descriptors have a few hundred.
_MAX_COUNT = 2**31 - 1
#: Header keywords; COLUMNS is the v0.5 name of FIELDS.
_KEYS = frozenset(
    {
        "VERSION",
        "FIELDS",
        "COLUMNS",
        "SIZE",
        "TYPE",
        "COUNT",
        "WIDTH",
        "HEIGHT",
        "VIEWPOINT",
        "POINTS",
        "DATA",
    }
)


@dataclass
class _Header:
    names: list[str] = field(default_factory=list)
    sizes: list[int] = field(default_factory=list)
    types: list[str] = field(default_factory=list)
    counts: list[int] = field(default_factory=list)
    points: int = 0
    viewpoint: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    data: str = ""
    #: byte offset of the data and file line number of its first line
    offset: int = 0
    first_line: int = 0

    def dtype(self) -> np.dtype[Any]:
        """Packed little-endian record of one point; columns are named c0, c1, ... because
        file names may repeat (PCL's ``_`` padding) or be anything."""
        parts: list[Any] = []
        for i, (t, s, c) in enumerate(zip(self.types, self.sizes, self.counts, strict=True)):
            code = f"<{_KINDS[t]}{s}"
            parts.append((f"c{i}", code) if c == 1 else (f"c{i}", code, (c,)))
        return np.dtype(parts)

    def labels(self) -> list[str]:
        out: list[str] = []
        for name, c in zip(self.names, self.counts, strict=True):
            out.extend([name] if c == 1 else [f"{name}[{j}]" for j in range(c)])
        return out


def read_pcd(path: StrPath) -> ScanTuple:
    """Read a PCD file (any DATA kind) into a scan; errors name the file.

    Every size the header declares is checked against the file before anything is
    allocated from it: the data must hold exactly POINTS records (no byte short, none left
    over), ascii exactly POINTS rows (the rows are counted as they are parsed: nothing is
    allocated from POINTS).
    """
    where = os.fspath(path)
    raw = read_regular(path)
    head = _parse_header(where, raw)
    pose = _viewpoint(where, head.viewpoint)
    _require_fields(where, head.names)
    if head.points == 0:
        raise ScanFormatError(f"{where}: has no points")
    n = head.points
    # Python integers: a COUNT of 2**31 is a large number here, not an error of numpy's.
    itemsize = sum(s * c for s, c in zip(head.sizes, head.counts, strict=True))
    if head.data == "ascii":
        body = raw[head.offset :]
        try:
            text = body.decode("ascii")
        except UnicodeDecodeError:
            raise ScanFormatError(f"{where}: ascii data holds non-text bytes") from None
        values = sum(head.counts)
        # A row of k values is at least k one-character values and k - 1 separators: the
        # widest row the data could hold bounds the record numpy is asked to make.
        if 2 * values - 1 > len(body):
            raise ScanFormatError(
                f"{where}: a row of {values} values needs at least {2 * values - 1} bytes, "
                f"the data has {len(body)}"
            )
        dtype = _dtype(where, head)
        if 2 * values * n - 1 > len(body):
            # Only on this failure path: name a bad line or the row count, if either is it.
            _diagnose_ascii(where, text, dtype, head.labels(), head.first_line, 0, None)
            rows = count_text_rows(body)
            if rows != n:
                raise ScanFormatError(f"{where}: expected {n} points, found {rows} rows")
            raise ScanFormatError(
                f"{where}: {n} rows of {values} values need at least {2 * values * n - 1} "
                f"bytes, the data has {len(body)}"
            )
        records = _parse_ascii(where, text, dtype, head.labels(), head.first_line)
        if len(records) != n:
            raise ScanFormatError(f"{where}: expected {n} points, found {len(records)} rows")
        columns = [records[f"c{i}"] for i in range(len(head.names))]
    elif head.data == "binary":
        found = len(raw) - head.offset
        check_exact_size(where, "binary data", n * itemsize, found)
        dtype = _dtype(where, head)
        records = np.frombuffer(raw, dtype, count=n, offset=head.offset)
        columns = [records[f"c{i}"] for i in range(len(head.names))]
    else:
        columns = _read_compressed(where, raw, head, n * itemsize)
    named: dict[str, NDArray[Any]] = {}
    for name, col in zip(head.names, columns, strict=True):
        if name != "_":  # PCL's padding fields carry no data
            named[name] = np.array(col, dtype=col.dtype.newbyteorder("="))
    return _scan_from_columns(where, named, pose)


def _dtype(where: str, head: _Header) -> np.dtype[Any]:
    try:
        return head.dtype()
    except (ValueError, OverflowError):  # sizes are checked first; this is the last guard
        raise ScanFormatError(f"{where}: fields of {head.counts} values cannot be read") from None


#: An LZF stream decodes to at most 88 times its size: a 3-byte back reference copies at
#: most 264 bytes, a literal run of k bytes costs k + 1.
_LZF_MAX_RATIO = 88


def _read_compressed(where: str, raw: bytes, head: _Header, expected: int) -> list[NDArray[Any]]:
    start = head.offset + 8
    if len(raw) < start:
        raise ScanFormatError(f"{where}: truncated binary_compressed data (no size header)")
    packed_size, size = struct.unpack_from("<II", raw, head.offset)
    check_exact_size(where, "binary_compressed data", packed_size, len(raw) - start)
    n = head.points
    if size != expected:
        raise ScanFormatError(
            f"{where}: uncompressed size {size} does not match {n} points of {expected // n} bytes"
        )
    if size > _LZF_MAX_RATIO * packed_size:
        raise ScanFormatError(
            f"{where}: {packed_size} bytes of LZF data cannot decode to the {size} bytes "
            f"the header says (at most {_LZF_MAX_RATIO} times as many)"
        )
    try:
        data = lzf_decompress(raw[start : start + packed_size], size)
    except ScanFormatError as exc:
        raise ScanFormatError(f"{where}: {exc}") from None
    columns: list[NDArray[Any]] = []
    pos = 0
    for t, s, c in zip(head.types, head.sizes, head.counts, strict=True):
        col = np.frombuffer(data, f"<{_KINDS[t]}{s}", count=n * c, offset=pos)
        columns.append(col if c == 1 else col.reshape(n, c))
        pos += n * c * s
    return columns


def _parse_header(where: str, raw: bytes) -> _Header:
    head = _Header()
    seen: dict[str, list[str]] = {}
    pos, number = 0, 0
    while head.data == "":
        end = raw.find(b"\n", pos)
        if end < 0:
            end = len(raw)
        if pos >= len(raw):
            raise ScanFormatError(f"{where}: not a PCD file (header has no DATA line)")
        number += 1
        try:
            line = raw[pos:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise ScanFormatError(
                f"{where}: not a PCD file (header line {number} is not text)"
            ) from None
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        key = key.upper()
        if key not in _KEYS or key in seen or not values:
            raise ScanFormatError(f"{where}: malformed header line {number}: {line[:60]!r}")
        seen[key] = values
        if key == "DATA":
            head.data = values[0].lower()
    head.offset = min(pos, len(raw))
    head.first_line = number + 1
    _check_header(where, head, seen)
    return head


def _check_header(where: str, head: _Header, seen: dict[str, list[str]]) -> None:
    def ints(key: str, count: int | None = None) -> list[int]:
        values = seen[key]
        try:
            out = [int(v) for v in values]
        except ValueError:
            raise ScanFormatError(f"{where}: malformed {key} line: {' '.join(values)}") from None
        if any(v < 0 for v in out) or (count is not None and len(out) != count):
            raise ScanFormatError(f"{where}: malformed {key} line: {' '.join(values)}")
        return out

    if head.data not in _DATA_KINDS:
        raise ScanFormatError(
            f"{where}: unknown DATA kind '{head.data}' (expected ascii, binary or "
            "binary_compressed)"
        )
    names = seen.get("FIELDS", seen.get("COLUMNS"))
    for key in ("SIZE", "TYPE", "WIDTH"):
        if key not in seen:
            raise ScanFormatError(f"{where}: header has no {key} line")
    if names is None:
        raise ScanFormatError(f"{where}: header has no FIELDS line")
    duplicate = next((n for n in names if n != "_" and names.count(n) > 1), None)
    if duplicate is not None:
        raise ScanFormatError(f"{where}: field '{duplicate}' appears twice in FIELDS")
    head.names = names
    k = len(names)
    head.sizes = ints("SIZE", k)
    head.types = [t.upper() for t in seen["TYPE"]]
    if len(head.types) != k:
        raise ScanFormatError(f"{where}: TYPE has {len(head.types)} entries for {k} fields")
    head.counts = ints("COUNT", k) if "COUNT" in seen else [1] * k
    for name, t, s, c in zip(names, head.types, head.sizes, head.counts, strict=True):
        if t not in _SIZES:
            raise ScanFormatError(f"{where}: field '{name}' has unknown TYPE '{t}'")
        if s not in _SIZES[t]:
            raise ScanFormatError(f"{where}: field '{name}': TYPE {t} cannot have SIZE {s}")
        if not 1 <= c <= _MAX_COUNT:
            raise ScanFormatError(
                f"{where}: field '{name}' has COUNT {c} (expected 1 to {_MAX_COUNT})"
            )
    (width,) = ints("WIDTH", 1)
    (height,) = ints("HEIGHT", 1) if "HEIGHT" in seen else (1,)
    head.points = ints("POINTS", 1)[0] if "POINTS" in seen else width * height
    if head.points != width * height:
        raise ScanFormatError(
            f"{where}: POINTS {head.points} does not match WIDTH*HEIGHT {width * height}"
        )
    if "VIEWPOINT" in seen:
        try:
            head.viewpoint = [float(v) for v in seen["VIEWPOINT"]]
        except ValueError:
            head.viewpoint = []
        if len(head.viewpoint) != 7:
            raise ScanFormatError(
                f"{where}: malformed VIEWPOINT line (needs tx ty tz qw qx qy qz): "
                f"{' '.join(seen['VIEWPOINT'])[:60]}"
            )


def write_pcd(path: StrPath, scan: ScanTuple, data: DataKind = "binary") -> None:
    """Write a scan as PCD v0.7; ``data`` is ``ascii``, ``binary`` or ``binary_compressed``.

    Values come back exactly from :func:`read_pcd` (see ``_columns_for_write`` for the
    field types). A scan with no points is refused
    (:func:`reflectfilter.io.guard.refuse_empty`).
    """
    where = os.fspath(path)
    if data not in _DATA_KINDS:
        raise OutputError(f"{where}: unknown PCD DATA kind '{data}'")
    refuse_empty(where, scan)
    cols = _columns_for_write(where, scan)
    n = len(scan)
    types, sizes, counts = [], [], []
    for name, col in cols:
        kind = {"f": "F", "i": "I", "u": "U"}[col.dtype.kind]
        if col.dtype.itemsize not in _SIZES[kind]:
            raise OutputError(f"{where}: field '{name}' has unsupported dtype {col.dtype}")
        types.append(kind)
        sizes.append(str(col.dtype.itemsize))
        counts.append(str(1 if col.ndim == 1 else col.shape[1]))
    pose = scan.viewpoint
    viewpoint = " ".join(repr(float(v)) for v in (*pose.translation, *pose.rotation))
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\n"
        f"FIELDS {' '.join(name for name, _ in cols)}\n"
        f"SIZE {' '.join(sizes)}\n"
        f"TYPE {' '.join(types)}\n"
        f"COUNT {' '.join(counts)}\n"
        f"WIDTH {n}\nHEIGHT 1\n"
        f"VIEWPOINT {viewpoint}\n"
        f"POINTS {n}\n"
        f"DATA {data}\n"
    ).encode("ascii")
    body: bytes | memoryview | None = None
    if data == "ascii":
        body = _ascii_rows([col for _, col in cols]).encode("ascii")
    elif data == "binary":
        pass  # written in blocks of records below
    else:
        plain = b"".join(
            np.ascontiguousarray(col, dtype=col.dtype.newbyteorder("<")).tobytes()
            for _, col in cols
        )
        packed = lzf_compress(plain)
        body = struct.pack("<II", len(packed), len(plain)) + packed
    with atomic_write(path) as tmp, open(tmp, "wb") as fh:
        fh.write(header)
        if body is not None:
            fh.write(body)
        else:
            _write_records(fh, [col for _, col in cols], n)


#: Records of a binary body gathered at once: a block stays in the caches while its columns
#: are interleaved, and a scan of millions of points needs no second copy of itself.
_RECORD_BLOCK = 1 << 18


def _write_records(fh: BinaryIO, cols: list[NDArray[Any]], n: int) -> None:
    """The columns as little-endian records (one per point, fields in order), in blocks."""
    record = np.dtype([_le_field(f"c{i}", col) for i, col in enumerate(cols)])
    block = np.empty(min(n, _RECORD_BLOCK), record)
    for start in range(0, n, _RECORD_BLOCK):
        stop = min(n, start + _RECORD_BLOCK)
        out = block[: stop - start]
        for i, col in enumerate(cols):
            out[f"c{i}"] = col[start:stop]
        fh.write(out.view(np.uint8).data)  # written as it lies in memory, not copied first


def _le_field(name: str, col: NDArray[Any]) -> tuple[Any, ...]:
    code = col.dtype.newbyteorder("<").str
    return (name, code) if col.ndim == 1 else (name, code, (col.shape[1],))


# --- LZF (liblzf's format, as PCL uses it) ------------------------------------------------
# A control byte c < 32 starts a run of c + 1 literal bytes. Otherwise the top three bits
# are a length L (7: one more length byte follows, added on) and the low five bits the high
# part of an offset whose low byte follows; L + 2 bytes are copied from offset + 1 bytes
# back in the output, byte by byte, so a copy may overlap what it writes.

_MAX_LITERAL = 32
_MAX_OFFSET = 1 << 13
_MAX_MATCH = 7 + 255 + 2
_HASH_BITS = 14


def _lzf_decompress_kernel(src: NDArray[np.uint8], out: NDArray[np.uint8]) -> int:
    """Decode ``src`` into ``out``; bytes written, or -1 input overrun, -2 output overrun,
    -3 back reference before the start. Every index is checked: numba does not."""
    ip, op = 0, 0
    n, m = src.shape[0], out.shape[0]
    while ip < n:
        ctrl = int(src[ip])
        ip += 1
        if ctrl < 32:
            length = ctrl + 1
            if ip + length > n:
                return -1
            if op + length > m:
                return -2
            out[op : op + length] = src[ip : ip + length]
            ip += length
            op += length
            continue
        length = ctrl >> 5
        if length == 7:
            if ip >= n:
                return -1
            length += int(src[ip])
            ip += 1
        if ip >= n:
            return -1
        ref = op - ((ctrl & 0x1F) << 8) - int(src[ip]) - 1
        ip += 1
        length += 2
        if ref < 0:
            return -3
        if op + length > m:
            return -2
        for k in range(length):
            out[op + k] = out[ref + k]
        op += length
    return op


def _lzf_compress_kernel(src: NDArray[np.uint8], out: NDArray[np.uint8]) -> int:
    """Encode ``src`` into ``out`` (at least ``len + len // 32 + 2`` bytes: only literal runs
    grow, by one byte per 32); returns the bytes written."""
    n = src.shape[0]
    table = np.full(1 << _HASH_BITS, -1, np.int64)
    op, ip, lit = 0, 0, 0  # lit: start of the pending literal run
    while ip + 2 < n:
        key = (int(src[ip]) << 16) | (int(src[ip + 1]) << 8) | int(src[ip + 2])
        h = ((key * 2654435761) >> 16) & ((1 << _HASH_BITS) - 1)
        ref = table[h]
        table[h] = ip
        off = ip - ref - 1
        if (
            ref < 0
            or off >= _MAX_OFFSET
            or src[ref] != src[ip]
            or src[ref + 1] != src[ip + 1]
            or src[ref + 2] != src[ip + 2]
        ):
            ip += 1
            continue
        length = 3
        limit = min(n - ip, _MAX_MATCH)
        while length < limit and src[ref + length] == src[ip + length]:
            length += 1
        while lit < ip:  # flush the literal run before the match, 32 bytes at most a chunk
            run = min(ip - lit, _MAX_LITERAL)
            out[op] = run - 1
            out[op + 1 : op + 1 + run] = src[lit : lit + run]
            op += run + 1
            lit += run
        code = length - 2
        if code < 7:
            out[op] = (code << 5) | (off >> 8)
            op += 1
        else:
            out[op] = (7 << 5) | (off >> 8)
            out[op + 1] = code - 7
            op += 2
        out[op] = off & 0xFF
        op += 1
        # Index the positions inside the match too: later repeats find nearer references.
        for j in range(ip + 1, min(ip + length, n - 2)):
            k2 = (int(src[j]) << 16) | (int(src[j + 1]) << 8) | int(src[j + 2])
            table[((k2 * 2654435761) >> 16) & ((1 << _HASH_BITS) - 1)] = j
        ip += length
        lit = ip
    while lit < n:
        run = min(n - lit, _MAX_LITERAL)
        out[op] = run - 1
        out[op + 1 : op + 1 + run] = src[lit : lit + run]
        op += run + 1
        lit += run
    return op


# Compiled on first use and cached on disk; a 130k-point scan is ~3 MB, too much for Python.
_decompress_jit: Callable[..., int] = numba.njit(cache=True, nogil=True)(_lzf_decompress_kernel)
_compress_jit: Callable[..., int] = numba.njit(cache=True, nogil=True)(_lzf_compress_kernel)
_LZF_ERRORS = {
    -1: "corrupted LZF data (stream ends inside a run)",
    -2: "corrupted LZF data (decodes to more bytes than the header says)",
    -3: "corrupted LZF data (back reference before the start)",
}


def lzf_decompress(data: bytes, size: int) -> bytes:
    """Decode an LZF stream that must give exactly ``size`` bytes (ScanFormatError if not)."""
    out = np.empty(size, np.uint8)
    if size == 0 and not data:
        return b""
    written = int(_decompress_jit(np.frombuffer(data, np.uint8), out))
    if written < 0:
        raise ScanFormatError(_LZF_ERRORS[written])
    if written != size:
        raise ScanFormatError(
            f"corrupted LZF data (decodes to {written} bytes, header says {size})"
        )
    return out.tobytes()


def lzf_compress(data: bytes) -> bytes:
    """Encode bytes as an LZF stream (liblzf's format, readable by PCL)."""
    if not data:
        return b""
    src = np.frombuffer(data, np.uint8)
    out = np.empty(len(src) + len(src) // _MAX_LITERAL + 2, np.uint8)
    written = int(_compress_jit(src, out))
    return out[:written].tobytes()
