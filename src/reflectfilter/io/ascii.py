"""Text rows of numbers: written with one format string, parsed with ``np.loadtxt``, and
on a parse failure the first bad line named (the ascii DATA of PCD and PLY)."""

from __future__ import annotations

import io
import warnings
from collections.abc import Sequence
from itertools import chain
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import ScanFormatError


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
