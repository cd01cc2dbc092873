"""Scan files: read and write PCD and PLY, and never leave a half-written output behind.

:func:`read_scan` and :func:`write_scan` pick the format by the file's suffix. Every writer
goes through :func:`atomic_write`, so an output either appears whole or not at all.

>>> import tempfile
>>> from pathlib import Path
>>> from reflectfilter.scan import ScanTuple
>>> scan = ScanTuple.from_arrays([[1.0, 2.0, 3.0]], intensity=[7], echo=[1], beam=[0])
>>> with tempfile.TemporaryDirectory() as folder:
...     write_scan(Path(folder) / "one.pcd", scan)
...     read_scan(Path(folder) / "one.pcd").xyz.tolist()
[[1.0, 2.0, 3.0]]
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
import warnings
from collections.abc import Iterator, Mapping, Sequence
from itertools import chain
from pathlib import Path
from typing import Any, Literal

import numba
import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import OutputError, ScanDataError, ScanFormatError
from reflectfilter.scan import Pose, ScanTuple

StrPath = str | os.PathLike[str]
#: DATA kind of an output file; PLY knows ``ascii`` and ``binary`` only.
DataKind = Literal["ascii", "binary", "binary_compressed"]
#: File field names that carry the echo number, in order of preference.
ECHO_NAMES = ("echo", "return_number", "return")

__all__ = [
    "ECHO_NAMES",
    "DataKind",
    "atomic_write",
    "durable_at_end",
    "iter_scans",
    "read_pcd",
    "read_ply",
    "read_scan",
    "write_pcd",
    "write_ply",
    "write_scan",
]


#: True while files are made durable at the end of a batch, not one by one (see
#: :func:`durable_at_end`); batch workers set it for their whole life.
_deferred_sync = False


@contextlib.contextmanager
def durable_at_end(paths: Sequence[StrPath]) -> Iterator[None]:
    """Within the block, :func:`atomic_write` starts writing each file to disk without waiting
    for it; when the block ends, ``paths`` (those that exist) and their folders are synced.

    Each output still appears whole or not at all (written, then renamed). A batch writes
    a few hundred MB: waiting for each file on its own kept the workers idle for 0.5 s of 5.5
    over 100 scans (measured), while the disk could write them behind the next scans'
    work. Until the block ends, a power cut (not a crash of the process) may lose the
    newest outputs.
    """
    global _deferred_sync
    outer = _deferred_sync
    _deferred_sync = True
    try:
        yield
    finally:
        _deferred_sync = outer
        if not outer:
            folders: set[str] = set()
            for p in paths:
                target = os.fspath(p)
                if os.path.exists(target):
                    try:
                        _fsync(Path(target))
                    except OSError as exc:
                        raise OutputError(
                            f"{target}: cannot sync ({exc.strerror or exc})"
                        ) from None
                    folders.add(os.path.dirname(os.path.abspath(target)))
            for folder in sorted(folders):
                _fsync_folder(folder)


@contextlib.contextmanager
def atomic_write(path: StrPath) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    The caller writes the whole file to the yielded path. When the block ends normally the
    temporary file is fsynced and renamed over ``path``; on any exception it is deleted and
    ``path`` is left as it was. ``OSError`` becomes :class:`OutputError` naming ``path``.
    """
    target = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(target))
    try:
        fd, tmp_name = tempfile.mkstemp(
            dir=folder, prefix=f".{os.path.basename(target)}.", suffix=".tmp"
        )
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
    tmp = Path(tmp_name)
    try:
        yield tmp
        if _deferred_sync:
            _start_writeback(tmp)
        else:
            _fsync(tmp)
        # mkstemp creates the file 0600; give the output the mode an ordinary open() would.
        os.chmod(tmp, _output_mode(target))
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError):
            raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
        raise
    if not _deferred_sync:
        _fsync_folder(folder)


def _start_writeback(path: Path) -> None:
    # Linux starts writing a file's dirty pages on this advice, without waiting for them.
    if hasattr(os, "posix_fadvise"):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
        finally:
            os.close(fd)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_folder(folder: str) -> None:
    # Makes the rename itself durable; not every platform can open a folder, so best effort.
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _output_mode(target: str) -> int:
    try:
        return os.stat(target).st_mode & 0o7777
    except OSError:
        # There is no call that reads the umask without setting it.
        mask = os.umask(0o022)
        os.umask(mask)
        return 0o666 & ~mask


def read_scan(path: StrPath) -> ScanTuple:
    """Read a scan file, choosing the reader by suffix (``.pcd`` or ``.ply``)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".pcd":
        return read_pcd(path)
    if suffix == ".ply":
        return read_ply(path)
    # --- issue 6: LAS/LAZ files and bags (optional extras `las`, `bags`) ---
    if suffix in (".las", ".laz"):
        from reflectfilter.io.las import read_las

        return read_las(path)
    if suffix in (".bag", ".db3", ".mcap") or (Path(path) / "metadata.yaml").is_file():
        return _first_bag_scan(path)
    # --- end issue 6 ---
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
    elif suffix in (".las", ".laz"):  # issue 6: LAS/LAZ (optional extra `las`)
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


# --- issue 6: bags and the scan source API ----------------------------------------------


def _first_bag_scan(path: StrPath) -> ScanTuple:
    """The first scan of a bag (topics guessed); :func:`iter_scans` streams them all."""
    for _, scan in iter_scans(path):
        return scan
    raise ScanFormatError(f"{os.fspath(path)}: the bag holds no scan")


def iter_scans(path: StrPath, **options: Any) -> Iterator[tuple[Any, ScanTuple]]:
    """``(key, scan)`` of every scan of a file, folder or bag: see
    :func:`reflectfilter.io.sources.iter_scans`."""
    from reflectfilter.io.sources import iter_scans as _iter

    return _iter(path, **options)


# --- end issue 6 ---


# --- shared by the format modules -------------------------------------------------------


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


@numba.njit(cache=True)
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


def _ascii_format(dtype: np.dtype[Any]) -> str:
    # 9 and 17 significant digits give every float32 and float64 back exactly.
    if dtype.kind == "f":
        return "%.9g" if dtype.itemsize <= 4 else "%.17g"
    return "%d"


def _ascii_rows(columns: Sequence[NDArray[Any]]) -> str:
    """Text rows, one per point, of (n,) or (n, k) columns, without a Python loop per point."""
    flat: list[NDArray[Any]] = []
    for col in columns:
        flat.extend([col] if col.ndim == 1 else [col[:, j] for j in range(col.shape[1])])
    n = len(flat[0]) if flat else 0
    if n == 0:
        return ""
    row = " ".join(_ascii_format(c.dtype) for c in flat) + "\n"
    values = tuple(chain.from_iterable(zip(*(c.tolist() for c in flat), strict=True)))
    return (row * n) % values


def _parse_ascii(
    path: str,
    text: str,
    dtype: np.dtype[Any],
    labels: Sequence[str],
    first_line: int,
    skip: int = 0,
    rows: int | None = None,
) -> NDArray[Any]:
    """Rows of whitespace-separated text as a structured array (``np.loadtxt``, vectorised).

    ``labels`` names every text column for messages; ``first_line`` is the file line number
    of ``text``'s first line; ``skip`` lines are skipped and at most ``rows`` rows read.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            return np.loadtxt(
                io.StringIO(text),
                dtype=dtype,
                comments=None,
                skiprows=skip,
                max_rows=rows,
                ndmin=1,
            )
    except ValueError as exc:
        # Only now, on the failure path, walk the lines to name the first bad one.
        _diagnose_ascii(path, text, dtype, labels, first_line, skip, rows)
        reason = str(exc).split(";")[0].splitlines()[0]
        raise ScanFormatError(f"{path}: bad ascii data ({reason})") from None


def _diagnose_ascii(
    path: str,
    text: str,
    dtype: np.dtype[Any],
    labels: Sequence[str],
    first_line: int,
    skip: int,
    rows: int | None,
) -> None:
    kinds: list[np.dtype[Any]] = []
    for field_name in dtype.names or ():
        sub = dtype.fields[field_name][0] if dtype.fields else dtype
        count = int(np.prod(sub.shape)) if sub.shape else 1
        kinds.extend([sub.base] * count)
    seen = 0
    for number, line in enumerate(text.splitlines()[skip:], start=first_line + skip):
        tokens = line.split()
        if not tokens:
            continue
        if rows is not None and seen >= rows:
            return
        seen += 1
        if len(tokens) != len(kinds):
            raise ScanFormatError(
                f"{path}: line {number}: expected {len(kinds)} values, found {len(tokens)}"
            )
        for token, kind, label in zip(tokens, kinds, labels, strict=True):
            if not _fits(token, kind):
                raise ScanFormatError(
                    f"{path}: line {number}: bad value {token[:40]!r} for field '{label}' "
                    f"({kind.name})"
                )


def _fits(token: str, kind: np.dtype[Any]) -> bool:
    try:
        if kind.kind == "f":
            float(token)
            return True
        value = int(token)
    except ValueError:
        return False
    info = np.iinfo(kind)
    return int(info.min) <= value <= int(info.max)


# The format modules import the helpers above from this package, so they come last.
from reflectfilter.io.pcd import read_pcd, write_pcd  # noqa: E402
from reflectfilter.io.ply import read_ply, write_ply  # noqa: E402
