"""What every reader checks before it trusts a file: that it is a regular file, and that the
sizes its header declares add up to the bytes it holds.

A header is a claim about the body; nothing is allocated from a count before the count has
been checked against the file's size, so a lie costs a message, not the machine's memory.

>>> count_text_rows(b"1 2\\n\\n  \\n3 4\\n5 6"), count_text_rows(b"1 2\\n3 4\\n")
(3, 2)
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
from collections.abc import Iterator, Sized
from typing import BinaryIO

import numpy as np

from reflectfilter.errors import OutputError, ScanFormatError

__all__ = [
    "check_exact_size",
    "count_text_rows",
    "open_regular",
    "read_regular",
    "refuse_empty",
]

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


@contextlib.contextmanager
def open_regular(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """The file opened for reading, refused unless it is a regular file.

    Opened without blocking (a FIFO would otherwise wait for a writer), then checked on the
    open descriptor, so a name swapped between the check and the read changes nothing; a
    device such as /dev/zero would never end.
    """
    where = os.fspath(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(where, flags)
    except OSError as exc:
        raise ScanFormatError(f"{where}: cannot read ({exc.strerror or exc})") from None
    try:
        mode = os.fstat(fd).st_mode
    except OSError as exc:
        os.close(fd)
        raise ScanFormatError(f"{where}: cannot read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = next((name for test, name in _KINDS if test(mode)), "not a plain file")
        raise ScanFormatError(f"{where}: not a regular file ({kind}); only files are read")
    with os.fdopen(fd, "rb") as fh:
        yield fh


def read_regular(path: str | os.PathLike[str]) -> bytes:
    """The bytes of a regular file (see :func:`open_regular`)."""
    where = os.fspath(path)
    with open_regular(path) as fh:
        try:
            return fh.read()
        except OSError as exc:
            raise ScanFormatError(f"{where}: cannot read ({exc.strerror or exc})") from None


def check_exact_size(where: str, what: str, expected: int, found: int) -> None:
    """``found`` bytes of ``what`` must be the ``expected``: fewer is a truncated file, more
    is data the header does not account for (a count that is too small)."""
    if found < expected:
        raise ScanFormatError(
            f"{where}: truncated {what} (expected {expected} bytes, found {found})"
        )
    if found > expected:
        raise ScanFormatError(
            f"{where}: {found - expected} trailing bytes after the {what} "
            f"(expected {expected} bytes, found {found})"
        )


_CONTENT = np.ones(256, np.bool_)
_CONTENT[list(b" \t\n\r\v\f")] = False


_BLANK_LINE = re.compile(rb"\n[ \t\r\v\f]*\n")
_LEADING_BLANK = re.compile(rb"[ \t\r\v\f]*\n")


def count_text_rows(body: bytes) -> int:
    """Lines that hold anything but white space (blank lines are skipped by the parsers),
    counted without splitting the text."""
    if not _BLANK_LINE.search(body) and not _LEADING_BLANK.match(body):
        # No blank line: every newline ends a row (8 ms for 8 MB, the exact count 60 ms).
        tail = body[body.rfind(b"\n") + 1 :]
        return body.count(b"\n") + (1 if tail.strip() else 0)
    data = np.frombuffer(body, np.uint8)
    if data.size == 0:
        return 0
    filled = np.cumsum(_CONTENT[data], dtype=np.int64)
    ends = np.flatnonzero(data == 10)
    marks = np.concatenate([[0], filled[ends], filled[-1:]])
    return int(np.count_nonzero(np.diff(marks)))


def refuse_empty(where: str, scan: Sized) -> None:
    """Writers refuse a scan with no points, so that every file written reads back.

    An empty scan is an error at the filter; the readers refuse it with a line that names
    the file (the filter's own error cannot: it gets arrays), so they keep refusing it and
    the writers do not write what they would refuse."""
    if len(scan) == 0:
        raise OutputError(
            f"{where}: a scan with no points is not written (scans without points are "
            "refused when read)"
        )
