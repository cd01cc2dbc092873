"""Outputs that appear whole or not at all, and are made durable on disk.

Every writer of the package goes through :func:`atomic_write`: the file is written beside
its target, synced and renamed over it, so a crash leaves either the old file or the new.
:func:`durable_at_end` lets a batch sync its outputs once at the end instead of one by one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from reflectfilter.errors import OutputError

StrPath = str | os.PathLike[str]

__all__ = ["StrPath", "atomic_write", "defer_sync", "durable_at_end"]


#: True while files are made durable at the end of a batch, not one by one (see
#: :func:`durable_at_end`); batch workers set it for their whole life (:func:`defer_sync`).
_deferred_sync = False


def defer_sync() -> None:
    """From now on, in this process, :func:`atomic_write` leaves syncing to whoever made
    the batch: a worker whose outputs the process that hands out the scans syncs at the end."""
    global _deferred_sync
    _deferred_sync = True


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


def _sync(path: str | Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync(path: Path) -> None:
    _sync(path)


def _fsync_folder(folder: str) -> None:
    # Makes the rename itself durable; not every platform can open a folder, so best effort.
    with contextlib.suppress(OSError):
        _sync(folder)


def _output_mode(target: str) -> int:
    try:
        return os.stat(target).st_mode & 0o7777
    except OSError:
        # There is no call that reads the umask without setting it.
        mask = os.umask(0o022)
        os.umask(mask)
        return 0o666 & ~mask
