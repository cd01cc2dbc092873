"""Where a node's filter runs: in the worker thread itself, or in a process of its own.

A node with several filter workers (:class:`~reflectfilter.node.worker.FilterWorker`) gives
each worker thread a *runner*, anything with ``process(scan) -> Result``:

- in ``thread`` mode the runner is a :class:`~reflectfilter.stream.StreamFilter`: the
  filter runs in the worker thread, its compiled kernels and numpy without the interpreter
  lock, the Python between them with it;
- in ``process`` mode it is a :class:`ProcessFilter`: one child process per worker, a
  fresh interpreter (``python -m reflectfilter.node.pool``: a fork of a process that runs
  rospy's threads could inherit their held locks, and multiprocessing's ``spawn`` would
  run the caller's main script again) that builds its
  :class:`~reflectfilter.prefilter.pipeline.PreFilter` once from the node's configuration.
  A scan's arrays go to it through a shared-memory block (a file in ``/dev/shm``, written
  once, read there without a copy, its name removed as soon as the child has it mapped, so
  that nothing is left behind whatever ends); the result (labels, corrected positions,
  objects) comes back pickled through a socket pair.

A child that raises sends the message back (the worker counts the scan as failed and goes
on); a child that died is started again for the next scan. A child ignores SIGINT (the
node's process group gets it when roslaunch or a terminal stops the node: the node stops
its children itself) and ends when told to or when its pipe to the node closes, so that it
never outlives the node.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import signal
import socket
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from reflectfilter.errors import ReflectFilterError
from reflectfilter.scan import ScanTuple

if TYPE_CHECKING:
    from reflectfilter.config import Config
    from reflectfilter.prefilter.pipeline import Result

__all__ = ["MODES", "Mode", "ProcessFilter", "numba_threads", "set_numba_threads", "warm_up_scan"]

Mode = Literal["process", "thread"]
MODES: tuple[Mode, ...] = ("process", "thread")

#: Seconds a child has to import, build its filter and run the warm-up scan.
START_S = 120.0
_ALIGN = 64


def numba_threads(workers: int) -> int:
    """Compiled-kernel threads per worker: the cores shared out, at least one each."""
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def set_numba_threads(threads: int) -> None:
    """The calling thread's compiled-kernel threads (numba's count is per thread), at most
    as many as numba started with."""
    import numba

    numba.set_num_threads(max(1, min(threads, int(numba.get_num_threads()))))


def warm_up_scan() -> ScanTuple:
    """A small made-up scan (a wall with echoes behind a pane) that runs every stage, so
    that the compiled kernels are loaded before the first real scan arrives."""
    az, el = np.meshgrid(np.linspace(-0.6, 0.6, 60), np.linspace(-0.4, 0.4, 40))
    dirs = np.column_stack(
        [
            np.cos(el.ravel()) * np.cos(az.ravel()),
            np.cos(el.ravel()) * np.sin(az.ravel()),
            np.sin(el.ravel()),
        ]
    )
    near, far = 2.0 / dirs[:, 0], 3.0 / dirs[:, 0]
    xyz = np.vstack([dirs * near[:, None], dirs * far[:, None]])
    n = dirs.shape[0]
    return ScanTuple.from_arrays(
        xyz,
        intensity=np.full(2 * n, 1000.0),
        echo=np.repeat([1, 2], n),
        beam=np.tile(np.arange(n), 2),
    )


@dataclass(frozen=True, slots=True)
class _Slot:
    """Where one array of a scan sits in the shared block."""

    key: str  # "xyz", "intensity", "echo", "beam" or "field:<name>"
    dtype: str
    shape: tuple[int, ...]
    offset: int


def _arrays(scan: ScanTuple) -> list[tuple[str, np.ndarray[Any, Any]]]:
    out: list[tuple[str, np.ndarray[Any, Any]]] = [
        ("xyz", scan.xyz),
        ("intensity", scan.intensity),
        ("echo", scan.echo),
    ]
    if scan.beam is not None:
        out.append(("beam", scan.beam))
    out += [(f"field:{k}", np.asarray(v)) for k, v in scan.fields.items()]
    return out


def _layout(arrays: list[tuple[str, np.ndarray[Any, Any]]]) -> tuple[list[_Slot], int]:
    slots, offset = [], 0
    for key, arr in arrays:
        slots.append(_Slot(key, arr.dtype.str, tuple(arr.shape), offset))
        offset += -(-arr.nbytes // _ALIGN) * _ALIGN
    return slots, offset


def _scan_of(buf: Any, slots: list[_Slot], viewpoint: Any, aliases: Any) -> ScanTuple:
    """The scan as views of the shared block (no copy)."""
    arr = {
        s.key: np.ndarray(s.shape, np.dtype(s.dtype), buffer=buf, offset=s.offset) for s in slots
    }
    fields = {k.removeprefix("field:"): v for k, v in arr.items() if k.startswith("field:")}
    return ScanTuple(
        arr["xyz"], arr["intensity"], arr["echo"], arr.get("beam"), fields, viewpoint, aliases
    )


def _child(conn: Connection) -> None:
    """A filter process: build the filter from the first message (config, threads), say
    ready, then filter the scans the node sends until told to end or the node is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        config, threads = conn.recv()
    except (EOFError, OSError):  # the node is gone
        return
    try:
        from reflectfilter.prefilter.pipeline import PreFilter

        set_numba_threads(threads)
        prefilter = PreFilter(config)
        prefilter.process(warm_up_scan())
        reply: tuple[str, Any] = ("ready", os.getpid())
    except Exception as exc:  # reported to the node, which names it
        reply = ("error", f"{type(exc).__name__}: {exc}")
    try:
        conn.send(reply)
    except OSError:
        return
    if reply[0] != "ready":
        return
    block: mmap.mmap | None = None
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the node is gone
            return
        if msg is None:
            return
        path, size, slots, viewpoint, aliases = msg
        if path is not None:  # a new block: the old one's views are gone with the last scan
            if block is not None:
                block.close()
            with open(path, "r+b") as f:
                block = mmap.mmap(f.fileno(), size)
        scan = None
        try:
            scan = _scan_of(block, slots, viewpoint, aliases)
            reply = ("ok", prefilter.process(scan))
        except Exception as exc:  # one bad scan must not end the worker
            reply = ("error", str(exc) or type(exc).__name__)
        del scan  # its views of the block go before the block may be replaced
        try:
            conn.send(reply)
        except OSError:
            return
        del reply


def _shm_dir() -> str | None:
    return "/dev/shm" if Path("/dev/shm").is_dir() else None


class ProcessFilter:
    """A child process that filters the scans given to :meth:`process`, one at a time."""

    def __init__(self, config: Config, threads: int = 1, name: str = "reflectfilter") -> None:
        self.config, self.threads, self.name = config, threads, name
        self._block: mmap.mmap | None = None
        self._block_path: str | None = None  # not yet known to the child, then removed
        self._proc: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None
        self._ready = False
        self.restarts = 0
        self._start()

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def _start(self) -> None:
        ours, theirs = socket.socketpair()
        # Blocking whatever socket.setdefaulttimeout says (rospy sets one): a timeout makes
        # the descriptors non-blocking, for the child too.
        ours.setblocking(True)
        theirs.setblocking(True)
        with theirs:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "reflectfilter.node.pool", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),),
            )
        self._conn, self._ready = Connection(ours.detach()), False
        self._conn.send((self.config, self.threads))
        if self._block is not None:  # a new child maps the block anew
            self._block.close()
            self._block = None

    def wait_ready(self, timeout: float = START_S) -> None:
        """Wait for the child to have built its filter and run the warm-up scan."""
        if self._ready:
            return
        conn = self._conn
        assert conn is not None
        try:
            if not conn.poll(timeout):
                raise ReflectFilterError(f"filter process {self.pid}: not ready in {timeout:g} s")
            kind, payload = conn.recv()
        except (EOFError, OSError):
            raise ReflectFilterError(self._ended()) from None
        if kind != "ready":
            raise ReflectFilterError(f"filter process {self.pid} failed to start: {payload}")
        self._ready = True

    def _ended(self) -> str:
        assert self._proc is not None
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._proc.wait(1.0)
        return f"filter process {self.pid} ended (exit code {self._proc.returncode})"

    def _room(self, size: int) -> tuple[mmap.mmap, str | None, int]:
        """The block, made (larger) when ``size`` bytes do not fit; its path when new."""
        block = self._block
        if block is None or len(block) < size:
            if block is not None:
                block.close()
            # Room for somewhat larger scans than this one, so that a block is made rarely.
            size = max(size + size // 4, 1 << 16)
            fd, path = tempfile.mkstemp(prefix="reflectfilter-", dir=_shm_dir())
            try:
                os.ftruncate(fd, size)
                block = self._block = mmap.mmap(fd, size)
            finally:
                os.close(fd)
            self._block_path = path
            return block, path, size
        return block, None, len(block)

    def process(self, scan: ScanTuple) -> Result:
        """The pre-filter's result for ``scan``, computed in the child."""
        if self._proc is None or self._proc.poll() is not None:
            self.restarts += 1
            self.close()
            self._start()
        self.wait_ready()
        arrays = _arrays(scan)
        slots, size = _layout(arrays)
        block, path, size = self._room(size)
        for (_, arr), slot in zip(arrays, slots, strict=True):
            view: np.ndarray[Any, Any] = np.ndarray(
                slot.shape, arr.dtype, buffer=block, offset=slot.offset
            )
            np.copyto(view, arr)
            del view
        conn = self._conn
        assert conn is not None
        try:
            conn.send((path, size, slots, scan.viewpoint, dict(scan.aliases)))
            kind, payload = conn.recv()
        except (EOFError, OSError):
            raise ReflectFilterError(self._ended()) from None
        finally:
            self._forget_path()
        if kind != "ok":
            raise ReflectFilterError(str(payload))
        result: Result = payload
        return result

    def _forget_path(self) -> None:
        """The child has mapped the block (or is gone): its name is no longer needed."""
        if self._block_path is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._block_path)
            self._block_path = None

    def close(self, timeout: float = 10.0) -> None:
        """Tell the child to end, wait for it (then end it by force), free the block."""
        proc, conn = self._proc, self._conn
        if conn is not None:
            with contextlib.suppress(OSError):  # the child is gone already
                conn.send(None)
        if proc is not None:
            for end in (None, proc.terminate, proc.kill):
                if end is not None:
                    end()
                try:
                    proc.wait(timeout)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if conn is not None:
            conn.close()
        self._proc = self._conn = None
        self._forget_path()
        if self._block is not None:
            self._block.close()
            self._block = None


if __name__ == "__main__":
    _child(Connection(int(sys.argv[1])))
