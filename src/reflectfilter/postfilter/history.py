"""The Post-Filter: a history of pre-filtered scans with poses, decided again once passed.

Feed scans one at a time (:meth:`PostFilter.push`); each returns the scans that are final.
The objects the pre-filter finds are associated across scans into *tracks*. A track is fused
(:func:`~reflectfilter.postfilter.fusion.fuse`) once the sensor has passed it, as in the
paper's 2D predecessor: the sensor is behind its plane, farther than ``view_range`` from it,
or ``pass_distance`` farther than at its closest approach (and the newest scan did not see
it). A scan is given out, re-labelled against every fused object, once no open track
concerns it and the sensor has moved ``release_distance`` on; or when the history holds more
than ``max_history`` scans (then open tracks label it as fused so far, and keep its evidence
for their final fusion). :meth:`PostFilter.finish` fuses what is left, at the end of the
sequence.

With ``online=False`` nothing is decided before :meth:`PostFilter.finish`: every scan is held
and every track fused on all of them (the batch use of :func:`postfilter_sequence`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.errors import ScanDataError
from reflectfilter.labels import ObjectType
from reflectfilter.postfilter.detections import (
    Detection,
    ScanEntry,
    detections_of,
    group_plane,
    same_object,
    union_rectangle,
)
from reflectfilter.postfilter.evidence import Evidence, Explainer, scan_evidence
from reflectfilter.postfilter.fusion import FusedObject, fuse
from reflectfilter.postfilter.relabel import relabel, room_target
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.geometry import FloatArray, Rectangle


@dataclass(slots=True)
class FinalScan:
    """A scan of the history, re-labelled against the fused objects (points in world frame)."""

    index: int
    name: str
    scan: ScanTuple
    labels: NDArray[np.uint8]
    corrected: FloatArray
    prefilter: Result
    #: Per fused object id: points of this scan on its surface and behind it.
    counts: dict[int, tuple[int, int]] = field(default_factory=dict)

    def labelled_scan(self) -> ScanTuple:
        """The scan with ``label`` and ``rx ry rz``, as the pre-filter writes it."""
        r = Result(self.labels, self.corrected, [], {}, self.prefilter.config)
        return r.labelled_scan(self.scan)


def rectangle_distance(point: FloatArray, rect: Rectangle) -> float:
    """Distance from a point to the nearest point of a rectangle.

    >>> from reflectfilter.spatial.geometry import Plane
    >>> r = Rectangle(Plane(np.array([0.0, -1, 0]), 1.0), np.array([0.0, 1, 0]),
    ...               np.array([[1.0, 0, 0], [0, 0, 1.0]]), np.array([0.5, 0.5]))
    >>> round(rectangle_distance(np.array([1.5, -2.0, 0.0]), r), 6)
    3.162278
    """
    uv = (point - rect.centre) @ rect.axes.T
    nearest = rect.centre + np.clip(uv, -rect.half, rect.half) @ rect.axes
    return float(np.linalg.norm(point - nearest))


@dataclass(slots=True)
class _Track:
    """One candidate object: its detections over the scans, and its fused objects."""

    detections: list[Detection]
    estimate: Rectangle
    cached: list[Evidence] = field(default_factory=list)
    closest: float = np.inf
    finalised: bool = False
    objects: list[FusedObject] = field(default_factory=list)

    @property
    def last_seen(self) -> int:
        return max(d.scan for d in self.detections)


class PostFilter:
    """Online Post-Filter over a bounded history of scans (see the module doc)."""

    def __init__(
        self,
        config: Config | None = None,
        prefilter: PreFilter | None = None,
        *,
        online: bool = True,
    ) -> None:
        self.config = config or (prefilter.config if prefilter else Config())
        self.prefilter = prefilter or PreFilter(self.config)
        self.online = online
        self._entries: deque[ScanEntry] = deque()
        self._tracks: list[_Track] = []
        self._next_scan = 0
        self._next_id = 0
        self._finished = False
        self._room_cache: dict[int, tuple[int, IcpTarget]] = {}

    # -- state -------------------------------------------------------------------------------

    @property
    def objects(self) -> list[FusedObject]:
        """The fused objects of every finalised track, by id."""
        objs = [o for t in self._tracks if t.finalised for o in t.objects]
        return sorted(objs, key=lambda o: o.id)

    @property
    def held(self) -> int:
        """Number of scans in the history (not yet given out)."""
        return len(self._entries)

    # -- feeding -----------------------------------------------------------------------------

    def push(
        self, scan: ScanTuple, result: Result | None = None, name: str | None = None
    ) -> list[FinalScan]:
        """Add the next scan (points in the common frame, viewpoint = its pose); the scans now
        final come back, oldest first."""
        if self._finished:
            raise ScanDataError("post-filter: push after finish")
        index = self._next_scan
        self._next_scan += 1
        if result is None:
            result = self.prefilter.process(scan)
        elif result.labels.shape[0] != len(scan):
            raise ScanDataError(
                f"post-filter: result has {result.labels.shape[0]} labels, scan has {len(scan)}"
            )
        entry = ScanEntry(index, name or f"scan{index}", scan, result)
        self._entries.append(entry)
        for det in detections_of(entry):
            self._associate(det)
        if not self.online:
            return []
        self._trigger(entry)
        return self._release(entry.origin, final=False)

    def finish(self) -> list[FinalScan]:
        """End of the sequence: fuse every open track and give out every scan held."""
        self._finished = True
        for t in self._tracks:
            if not t.finalised:
                self._finalise(t)
        return self._release(None, final=True)

    # -- tracks ------------------------------------------------------------------------------

    def _estimate(self, dets: list[Detection], extra: list[Rectangle]) -> Rectangle:
        plane = group_plane(dets, self.config.objects.refine_distance)
        return union_rectangle(plane, [d.rectangle for d in dets] + extra)

    def _associate(self, det: Detection) -> None:
        pc = self.config.postfilter
        matches = [t for t in self._tracks if same_object(det.rectangle, t.estimate, pc)]
        if not matches:
            self._tracks.append(_Track([det], det.rectangle))
            return
        keep = matches[0]
        for other in matches[1:]:
            keep.detections.extend(other.detections)
            keep.cached.extend(other.cached)
            keep.closest = min(keep.closest, other.closest)
            self._tracks.remove(other)
        keep.detections.append(det)
        keep.finalised = False  # seen again: decided again when passed again
        keep.estimate = self._estimate(keep.detections, [o.rectangle for o in keep.objects])

    def _trigger(self, entry: ScanEntry) -> None:
        pc = self.config.postfilter
        origin = entry.origin
        for t in self._tracks:
            if t.finalised:
                continue
            d = rectangle_distance(origin, t.estimate)
            t.closest = min(t.closest, d)
            if t.last_seen == entry.index:
                continue  # in view right now
            s = float(t.estimate.plane.signed_distance(origin[None, :])[0])
            if (
                s <= self.config.clean.plane_distance
                or d > pc.view_range
                or d - t.closest > pc.pass_distance
            ):
                self._finalise(t)

    def _fused(self, t: _Track) -> list[FusedObject]:
        parts = fuse(t.detections, list(self._entries), Evidence.concat(t.cached), self.config)
        out = []
        for part in parts:
            out.append(replace(part, id=self._next_id))
            self._next_id += 1
        return out

    def _finalise(self, t: _Track) -> None:
        t.objects = self._fused(t)
        t.finalised = True

    def _concerns(self, t: _Track, e: ScanEntry) -> bool:
        """Whether the track's object may hold points of the scan."""
        if any(d.scan == e.index for d in t.detections):
            return True
        s = float(t.estimate.plane.signed_distance(e.origin[None, :])[0])
        near = rectangle_distance(e.origin, t.estimate) <= self.config.postfilter.view_range
        return s > self.config.clean.plane_distance and near

    def _keep_evidence(self, t: _Track, e: ScanEntry) -> None:
        """Before a scan leaves, store what it says about an open track's plane."""
        dets = t.detections
        plane = group_plane(dets, self.config.objects.refine_distance)
        roi = union_rectangle(plane, [d.rectangle for d in dets])
        explainer = None
        if sum(d.object.type is ObjectType.MIRROR for d in dets) * 2 > len(dets):
            explainer = Explainer.of(list(self._entries), plane, self.config)
        t.cached.append(scan_evidence(e, plane, roi, self.config, explainer))

    # -- giving scans out --------------------------------------------------------------------

    def _rooms(self, objects: list[FusedObject]) -> dict[int, IcpTarget] | None:
        """Per object, the room of all held scans for the per-point decision (cached until a
        newer scan arrives)."""
        if not self.config.behind.per_point:
            return None
        newest = self._entries[-1].index if self._entries else -1
        out = {}
        for o in objects:
            cached = self._room_cache.get(o.id)
            if cached is None or cached[0] != newest:
                cached = (newest, room_target(list(self._entries), o, self.config))
                self._room_cache[o.id] = cached
            out[o.id] = cached[1]
        return out

    def _release(self, origin: FloatArray | None, final: bool) -> list[FinalScan]:
        pc = self.config.postfilter
        out: list[FinalScan] = []
        while self._entries:
            e = self._entries[0]
            open_tracks = [t for t in self._tracks if not t.finalised and self._concerns(t, e)]
            over = len(self._entries) > pc.max_history
            if not final and not over:
                moved = (
                    origin is not None
                    and float(np.linalg.norm(origin - e.origin)) >= pc.release_distance
                )
                if open_tracks or not moved:
                    break
            provisional: list[FusedObject] = []
            for t in open_tracks:  # only when the history is over its bound
                provisional.extend(self._fused(t))
                self._keep_evidence(t, e)
            objects = [o for t in self._tracks if t.finalised for o in t.objects] + provisional
            labels, corrected, counts = relabel(e, objects, self.config, self._rooms(objects))
            out.append(FinalScan(e.index, e.name, e.scan, labels, corrected, e.result, counts))
            self._entries.popleft()
        return out


@dataclass(slots=True)
class PostFilterRun:
    """A whole sequence post-filtered: every scan re-labelled, and the fused objects."""

    scans: list[FinalScan]
    objects: list[FusedObject]
    config: Config


def postfilter_sequence(
    scans: Sequence[ScanTuple],
    config: Config | None = None,
    names: Sequence[str] | None = None,
    results: Sequence[Result] | None = None,
) -> PostFilterRun:
    """Pre-filter (unless ``results`` are given) and post-filter a whole sequence at once:
    every track is fused on every scan (the end-of-sequence trigger only)."""
    pf = PostFilter(config, online=False)
    for i, scan in enumerate(scans):
        pf.push(
            scan,
            None if results is None else results[i],
            None if names is None else names[i],
        )
    final = pf.finish()
    return PostFilterRun(sorted(final, key=lambda f: f.index), pf.objects, pf.config)
