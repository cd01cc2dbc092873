"""The post-filter of a live node: pre-filtered scans fused as they come, final ones out.

Behind the filter thread, a second thread feeds every pre-filtered scan (in the fixed
frame, its pose as viewpoint) to the online :class:`~reflectfilter.postfilter.PostFilter`
and hands each scan it makes final to ``publish``: re-labelled against the fused objects,
back in the input frame, with the input's stamp and frame, as ``reflectfilter postfilter``
writes it. When no scan has come for ``end_after`` seconds (the driver stopped, the bag
ended) the sequence is over: the open objects are fused, the scans held given out, and the
next scan starts a new sequence. The final scans build the fused map (:class:`VoxelMap`).
The scans' poses come from /tf (:class:`TfPoses`). No ROS client is imported here.

>>> import numpy as np
>>> m = VoxelMap(0.5)
>>> m.add(ScanTuple.from_arrays([[0.1, 0, 0], [0.2, 0, 0], [1.0, 0, 0]]))
>>> m.add(ScanTuple.from_arrays([[0.3, 0.1, 0], [-0.1, 0, 0]]))
>>> m.scan().xyz[:, 0].tolist(), m.version
([0.1, 1.0, -0.1], 2)
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError, ScanDataError
from reflectfilter.io.mount import TfMount
from reflectfilter.node.convert import stamp_ns
from reflectfilter.node.queue import DropOldestQueue
from reflectfilter.node.worker import Filtered, Layout, Pending, to_input_frame
from reflectfilter.postfilter import FinalScan, PostFilter
from reflectfilter.postfilter.output import Phantoms, fused_map
from reflectfilter.prefilter.pipeline import Result
from reflectfilter.scan import Pose, ScanTuple

__all__ = ["FinalOut", "LivePostFilter", "TfPoses", "VoxelMap"]

_BITS = 21  # per axis of a voxel key: ±2^20 voxels
_NS = 1_000_000_000


def _voxel_keys(xyz: NDArray[np.float64], voxel: float) -> NDArray[np.int64]:
    cells = np.floor(xyz / voxel).astype(np.int64) + (1 << (_BITS - 1))
    cells = np.clip(cells, 0, (1 << _BITS) - 1)
    out: NDArray[np.int64] = (cells[:, 0] << (2 * _BITS)) | (cells[:, 1] << _BITS) | cells[:, 2]
    return out


class VoxelMap:
    """The fused map of the final scans: every point (``voxel`` 0, as the file-based
    map), or the first point that fell into each cube of ``voxel`` metres, so that a long
    run's map stays bounded by the space it covers."""

    def __init__(self, voxel: float = 0.0) -> None:
        if voxel < 0 or not np.isfinite(voxel):
            raise ConfigError(f"map voxel must be 0 or positive, got {voxel}")
        self.voxel = voxel
        self.version = 0  # scans added so far
        self.points = 0
        self._parts: list[ScanTuple] = []
        self._merged: ScanTuple | None = None
        self._keys = np.zeros(0, np.int64)  # sorted keys of the occupied voxels
        self._recent: list[NDArray[np.int64]] = []  # not merged into _keys yet
        self._lock = threading.Lock()

    def add(self, part: ScanTuple) -> None:
        with self._lock:
            if self.voxel > 0 and len(part):
                part = part.select(np.asarray(np.isfinite(part.xyz).all(axis=1), np.bool_))
                keys = _voxel_keys(part.xyz, self.voxel)
                _, first = np.unique(keys, return_index=True)
                first.sort()  # the first point of each voxel, in scan order
                keys = keys[first]
                new = ~self._occupied(keys)
                part = part.select(first[new])
                self._recent.append(keys[new])
                if sum(r.size for r in self._recent) > max(self._keys.size // 8, 100_000):
                    self._keys = np.sort(np.concatenate([self._keys, *self._recent]))
                    self._recent = []
            self._parts.append(part)
            self.points += len(part)
            self.version += 1
            self._merged = None

    def _occupied(self, keys: NDArray[np.int64]) -> NDArray[np.bool_]:
        hit = np.zeros(keys.size, np.bool_)
        if self._keys.size:
            at = np.minimum(np.searchsorted(self._keys, keys), self._keys.size - 1)
            hit = self._keys[at] == keys
        for r in self._recent:
            hit |= np.isin(keys, r)
        return hit

    def scan(self) -> ScanTuple:
        """The map as one cloud (fields ``label`` and ``scan`` from :func:`fused_map`)."""
        with self._lock:
            if self._merged is None:
                parts = [p for p in self._parts if len(p)]
                if not parts:
                    self._merged = ScanTuple.from_arrays(np.zeros((0, 3)))
                else:
                    names = [k for k in parts[0].fields if all(k in p.fields for p in parts)]
                    self._merged = ScanTuple(
                        np.vstack([p.xyz for p in parts]),
                        np.concatenate([p.intensity for p in parts]),
                        np.concatenate([p.echo for p in parts]),
                        None,
                        {k: np.concatenate([p.fields[k] for p in parts]) for k in names},
                        Pose(),
                    )
                self._parts = [self._merged]
            return self._merged


class TfPoses:
    """Scan poses in a fixed frame from the transforms of /tf and /tf_static (any client
    library's ``geometry_msgs/TransformStamped``), as the bag reader finds them."""

    def __init__(self, fixed_frame: str) -> None:
        self.fixed_frame = fixed_frame
        self.mount = TfMount(fixed_frame)
        self._lock = threading.Lock()

    def add(self, transforms: Sequence[Any], static: bool = False) -> None:
        with self._lock:
            for tr in transforms:
                tt, q = tr.transform.translation, tr.transform.rotation
                self.mount.add(
                    stamp_ns(tr.header),
                    str(tr.header.frame_id),
                    str(tr.child_frame_id),
                    (tt.x, tt.y, tt.z),
                    (q.w, q.x, q.y, q.z),
                    static=static,
                )
            if transforms:  # a minute of poses is plenty for the scans still queued
                self.mount.trim(stamp_ns(transforms[-1].header) - 60 * _NS)

    def pose(
        self, frame: str, stamp: int, wait: float = 0.0, stop: Callable[[], bool] | None = None
    ) -> Pose:
        """The pose of ``frame`` at ``stamp``, waiting up to ``wait`` s for its transforms."""
        deadline = time.monotonic() + wait
        times = np.array([stamp], np.int64)
        while True:
            with self._lock:
                m, ok = self.mount.poses(frame, times)
            if ok[0]:
                return Pose.from_matrix(m[0])
            if time.monotonic() >= deadline or (stop is not None and stop()):
                raise ScanDataError(
                    f"no tf from '{self.fixed_frame}' to '{frame}' at {stamp / _NS:.3f}"
                )
            time.sleep(0.005)


@dataclass(frozen=True, slots=True)
class FinalOut:
    """A scan the post-filter made final: re-labelled, in the input frame, with ``label``
    and ``rx ry rz``; the input's stamp, frame and layout."""

    pending: Pending
    labelled: ScanTuple
    layout: Layout


@dataclass(frozen=True, slots=True)
class _Held:
    """What a held scan needs to be given out (not its labelled scan: that goes now)."""

    pending: Pending
    layout: Layout
    scan: ScanTuple  # input frame
    pose: Pose | None


class LivePostFilter:
    """The post-filter thread (see the module doc). :meth:`submit` never blocks: when the
    post-filter falls ``queue_size`` scans behind, the oldest waiting scan is dropped (it
    is then not fused) and counted."""

    def __init__(
        self,
        config: Config,
        publish: Callable[[FinalOut], None],
        *,
        phantoms: Phantoms = Phantoms.RESTORE,
        voxel: float = 0.0,
        end_after: float = 2.0,
        queue_size: int = 10,
        on_error: Callable[[str], None] | None = None,
    ) -> None:
        if end_after <= 0:
            raise ConfigError(f"end_after must be positive, got {end_after}")
        self.config = config
        self.publish = publish
        self.phantoms = phantoms
        self.map = VoxelMap(voxel)
        self.end_after = end_after
        self.on_error = on_error
        self.queue: DropOldestQueue[Filtered] = DropOldestQueue(queue_size)
        self.sequences = 0
        self.final = 0
        self.errors = 0
        self.last_stamp_ns = 0  # of the newest scan in the map
        self._held: dict[int, _Held] = {}
        self._offset = 0  # scan numbers of the earlier sequences
        self._pushed = 0  # scans of this sequence: the post-filter's next index
        self._pf = PostFilter(config)
        self._thread = threading.Thread(target=self._run, name="postfilter", daemon=True)

    @property
    def held(self) -> int:
        return self._pf.held

    def values(self) -> list[tuple[str, str]]:
        """Its figures for ``/diagnostics``."""
        return [
            ("post-filter scans held", str(self.held)),
            ("post-filter scans final", str(self.final)),
            ("post-filter scans dropped", str(self.queue.drops)),
            ("post-filter failures", str(self.errors)),
            ("post-filter sequences ended", str(self.sequences)),
            ("map points", str(self.map.points)),
        ]

    def submit(self, done: Filtered) -> None:
        self.queue.put(done)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        self.queue.close()
        self._thread.join(timeout)

    def _run(self) -> None:
        while not self.queue.closed:
            done = self.queue.get(timeout=self.end_after)
            if done is None:
                if not self.queue.closed and self._pf.held:
                    self.end_sequence()
                continue
            self.push(done)

    def push(self, done: Filtered) -> list[FinalOut]:
        """Add one pre-filtered scan; the scans now final are published and returned."""
        scan = done.scan if done.scan is not None else done.labelled
        world = done.world if done.world is not None else scan
        index = self._pushed
        self._pushed += 1
        self._held[index] = _Held(done.pending, done.layout, scan, done.pose)
        try:
            final = self._pf.push(world, done.result, str(done.pending.stamp_ns))
        except Exception as exc:  # one bad scan must not end a live node
            self._held.pop(index, None)
            self._failed(exc)
            return []
        return self._give_out(final)

    def end_sequence(self) -> list[FinalOut]:
        """The input ended: fuse what is open, give out every scan held, start anew."""
        try:
            final = self._pf.finish()
        except Exception as exc:
            final = []
            self._failed(exc)
        out = self._give_out(final)
        self._offset += self._pushed
        self._pushed = 0
        self._held.clear()
        self._pf = PostFilter(self.config)
        self.sequences += 1
        return out

    def _failed(self, exc: Exception) -> None:
        self.errors += 1
        if self.on_error is not None:
            self.on_error(str(exc) or type(exc).__name__)

    def _give_out(self, final: list[FinalScan]) -> list[FinalOut]:
        out = []
        for f in final:
            held = self._held.pop(f.index, None)
            if held is None:
                continue
            corrected = f.corrected if held.pose is None else to_input_frame(f.corrected, held.pose)
            labelled = Result(f.labels, corrected, [], {}, self.config).labelled_scan(held.scan)
            item = FinalOut(held.pending, labelled, held.layout)
            self.map.add(fused_map([replace(f, index=self._offset + f.index)], self.phantoms))
            self.last_stamp_ns = max(self.last_stamp_ns, held.pending.stamp_ns)
            self.final += 1
            try:
                self.publish(item)
            except Exception as exc:
                self._failed(exc)
            out.append(item)
        return out
