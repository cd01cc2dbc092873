"""Columns shared by the scan file formats: the core fields picked out of a file's named
columns on reading, and the columns (names and dtypes) a writer puts in the file."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numba
import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import OutputError, ScanDataError, ScanFormatError
from reflectfilter.io.atomic import StrPath
from reflectfilter.scan import Pose, ScanTuple

#: DATA kind of an output file; PLY knows ``ascii`` and ``binary`` only.
DataKind = Literal["ascii", "binary", "binary_compressed"]
#: File field names that carry the echo number, in order of preference.
ECHO_NAMES = ("echo", "return_number", "return")

__all__ = ["ECHO_NAMES", "DataKind"]


def _read_bytes(path: StrPath) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError as exc:
        raise ScanFormatError(f"{os.fspath(path)}: cannot read ({exc.strerror or exc})") from None


def _integer_column(path: str, name: str, values: NDArray[Any], lo: int, hi: int) -> NDArray[Any]:
    """``values`` checked to be whole numbers in ``lo..hi`` (they may be stored as floats)."""
    if values.ndim != 1:
        raise ScanFormatError(f"{path}: field '{name}' must have COUNT 1")
    if values.dtype.kind == "f":
        with np.errstate(invalid="ignore"):
            # `< hi + 1` in float: float(2**63 - 1) rounds up to 2**63, which would overflow.
            ok = np.isfinite(values) & (values == np.round(values))
            ok &= (values >= float(lo)) & (values < float(hi) + 1.0)
    elif values.dtype.kind == "u":
        ok = (values >= np.uint64(max(lo, 0))) & (values <= np.uint64(max(hi, 0)))
    elif values.dtype.kind == "i":
        ok = (values >= max(lo, np.iinfo(values.dtype).min)) & (
            values <= min(hi, np.iinfo(values.dtype).max)
        )
    else:
        raise ScanFormatError(f"{path}: field '{name}' must be numeric")
    if not ok.all():
        bad = values[~ok][0]
        raise ScanFormatError(
            f"{path}: field '{name}' must hold whole numbers in {lo}..{hi}, found {bad}"
        )
    return values


def _require_fields(path: str, names: Sequence[str]) -> None:
    """Fail on a file that lacks a core field, before its data is read."""
    for name in ("x", "y", "z", "intensity"):
        if name not in names:
            raise ScanFormatError(f"{path}: missing field '{name}'")
    if not any(k in names for k in ECHO_NAMES):
        raise ScanFormatError(f"{path}: missing field 'echo' (nor 'return_number' or 'return')")


def _scan_from_columns(
    path: str, columns: Mapping[str, NDArray[Any]], viewpoint: Pose
) -> ScanTuple:
    """The scan of a file's named columns: core fields picked out, the rest carried along."""
    cols = dict(columns)
    _require_fields(path, list(cols))
    for name in ("x", "y", "z", "intensity"):
        if cols[name].ndim != 1:
            raise ScanFormatError(f"{path}: field '{name}' must have COUNT 1")
    xyz = np.column_stack([cols.pop(a).astype(np.float64) for a in "xyz"])
    with np.errstate(over="ignore"):
        intensity = cols.pop("intensity").astype(np.float32)
    echo_name = next(k for k in ECHO_NAMES if k in cols)
    echo = _integer_column(path, echo_name, cols.pop(echo_name), 1, 255).astype(np.uint8)
    beam = None
    if "beam" in cols:
        i64 = np.iinfo(np.int64)
        beam = _integer_column(path, "beam", cols.pop("beam"), i64.min, i64.max)
        beam = beam.astype(np.int64)
    aliases = {} if echo_name == "echo" else {"echo": echo_name}
    try:
        return ScanTuple(xyz, intensity, echo, beam, cols, viewpoint, aliases)
    except ScanDataError as exc:
        raise ScanFormatError(f"{path}: {exc}") from None


def _viewpoint(path: str, values: Sequence[float]) -> Pose:
    try:
        return Pose(np.asarray(values[:3]), np.asarray(values[3:]))
    except ScanDataError as exc:
        raise ScanFormatError(f"{path}: {exc}") from None


@numba.njit(cache=True, nogil=True)
def _exact_in_float32(values: NDArray[np.float64]) -> bool:
    # Stops at the first value float32 would change: at once for most float64 data.
    for v in values:  # noqa: SIM110 (numba compiles loops, not generators)
        if not (np.isnan(v) or np.float64(np.float32(v)) == v):
            return False
    return True


def _columns_for_write(path: str, scan: ScanTuple) -> list[tuple[str, NDArray[Any]]]:
    """The named columns a writer puts in the file, core fields first, in their file dtypes.

    x, y, z go out as float32 when that loses nothing, else float64; intensity float32,
    echo uint8, beam int32 when it fits, else int64. Core fields keep the names they came
    with (``scan.aliases``, e.g. PLY ``return`` for ``echo``).
    """
    xyz: NDArray[Any] = scan.xyz
    if _exact_in_float32(np.ascontiguousarray(scan.xyz, dtype=np.float64).reshape(-1)):
        xyz = scan.xyz.astype(np.float32)

    def name(core: str) -> str:
        return scan.aliases.get(core, core)

    cols: list[tuple[str, NDArray[Any]]] = [(name(a), xyz[:, i]) for i, a in enumerate("xyz")]
    cols.append((name("intensity"), scan.intensity.astype(np.float32)))
    cols.append((name("echo"), scan.echo.astype(np.uint8)))
    if scan.beam is not None:
        i32 = np.iinfo(np.int32)
        fits = len(scan.beam) == 0 or (scan.beam.min() >= i32.min and scan.beam.max() <= i32.max)
        cols.append((name("beam"), scan.beam.astype(np.int32 if fits else np.int64)))
    for key, values in scan.fields.items():
        arr = np.asarray(values)
        if arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        elif arr.dtype == np.float16:
            arr = arr.astype(np.float32)
        if arr.dtype.kind not in "fiu" or arr.dtype.itemsize > 8:
            raise OutputError(f"{path}: field '{key}' has unsupported dtype {arr.dtype}")
        if arr.ndim not in (1, 2) or (arr.ndim == 2 and arr.shape[1] == 0):
            raise OutputError(f"{path}: field '{key}' has unsupported shape {arr.shape}")
        cols.append((key, arr))
    seen: set[str] = set()
    for key, _ in cols:
        if not key or key.split() != [key]:
            raise OutputError(f"{path}: field name {key!r} is empty or has white space")
        if key in seen:
            raise OutputError(f"{path}: field '{key}' would be written twice")
        seen.add(key)
    return cols
