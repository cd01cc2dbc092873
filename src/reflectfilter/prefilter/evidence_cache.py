"""Beyond the paper: each point's own evidence behind a plane, kept for the next decision on
that plane.

The decision behind a plane (:func:`reflectfilter.prefilter.behind.decide_behind`) weighs,
per point, what its reflection across the plane meets (the room, free space), its
brightness against its source's, and what the other points decided with it say (the pulse
partners among them, the prior from their share of phantoms). The first part depends on the
plane, the object's type, the point and the scan only: :class:`PointEvidence`. One plane is
asked several times over growing sets (a pane's sample before its full decision; a pane's
points behind it, then those of a surface seen through it as well), so the evidence of the
points decided before is kept per plane and only the new points' is computed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.labels import ObjectType
from reflectfilter.spatial.geometry import FloatArray, Plane


@dataclass(frozen=True, slots=True)
class PointEvidence:
    """The evidence each point behind a plane has on its own: a function of the plane, the
    object's type, the point and the scan only (not of the other points decided with it)."""

    landing: FloatArray  #: from the reflected point to the nearest valid point
    lands: NDArray[np.bool_]  #: the reflected point lands on the room
    geometry: NDArray[np.int8]  #: as the decision's, before the room seen beside a mirror
    by_brightness: NDArray[np.bool_]  #: a landing that counts by its brightness only
    intensity: NDArray[np.int8]  #: −1 brighter than its reflection can be
    too_bright: NDArray[np.bool_]  #: brighter than glass reflects
    glass_test: bool  #: the geometry behind glass is the type test's
    #: Behind glass, each point's inputs to the ground's cue, which depends on the set
    #: (:func:`~reflectfilter.prefilter.glass_evidence.ground_of`): a landing on a surface
    #: continued through the pane, as dim as a reflection there, that surface's normal and
    #: whether it is planar, and contradicted.
    continues: NDArray[np.bool_]
    dim: NDArray[np.bool_]
    normal: FloatArray
    planar: NDArray[np.bool_]
    contradicted: NDArray[np.bool_]
    #: Behind glass: a landing on a surface continued through the pane, brighter than a
    #: phantom there can be (the continuation's brightness); counted where the pane's
    #: continuing landings are not largely dim (:func:`~reflectfilter.prefilter.behind.
    #: decide_from_evidence`).
    bright: NDArray[np.bool_]
    #: Behind a mirror: real by its reflected place hidden from the sensor, not seen free (a
    #: mirror sees behind what stands before the sensor, and images what another mirror does)
    hidden: NDArray[np.bool_]

    @property
    def floor(
        self,
    ) -> tuple[
        NDArray[np.bool_], NDArray[np.bool_], FloatArray, NDArray[np.bool_], NDArray[np.bool_]
    ]:
        """The ground's inputs as :func:`~reflectfilter.prefilter.glass_evidence.ground_of`
        takes them."""
        return self.continues, self.dim, self.normal, self.planar, self.contradicted

    def take(self, idx: NDArray[np.intp]) -> PointEvidence:
        """The evidence of the points ``idx`` (new arrays)."""
        rows: dict[str, Any] = {k: getattr(self, k)[idx] for k in _PER_POINT}
        return replace(self, **rows)

    def join(self, other: PointEvidence) -> PointEvidence:
        """This evidence followed by ``other``'s."""
        both: dict[str, Any] = {
            k: np.concatenate([getattr(self, k), getattr(other, k)]) for k in _PER_POINT
        }
        return replace(self, **both)


#: The fields of :class:`PointEvidence` with one row per point.
_PER_POINT = tuple(f.name for f in fields(PointEvidence) if f.name != "glass_test")

#: Planes whose evidence is kept: the repeated questions about one plane follow each other
#: closely (a pane's screen, checks and decision; a merge right after its test).
KEPT_PLANES = 8


class EvidenceCache:
    """Per plane (its exact parameters) and type, the :class:`PointEvidence` of the scan's
    points decided behind it so far, by point index; the latest ``planes`` planes kept."""

    def __init__(self, planes: int = KEPT_PLANES) -> None:
        self.planes = planes
        self._known: dict[tuple[bytes, float, ObjectType], tuple[NDArray[np.intp], PointEvidence]]
        self._known = {}

    def evidence(
        self,
        plane: Plane,
        kind: ObjectType,
        idx: NDArray[np.intp],
        compute: Callable[[NDArray[np.intp]], PointEvidence],
    ) -> PointEvidence:
        """The evidence of the points ``idx`` behind ``plane`` for an object of type ``kind``;
        ``compute(indices)`` gives it for points not asked before on this plane."""
        idx = np.asarray(idx, np.intp)
        key = (np.asarray(plane.normal, np.float64).tobytes(), float(plane.d), kind)
        entry = self._known.pop(key, None)
        if entry is None:
            new = _ascending(idx)
            known, ev = new, compute(new)
        else:
            known, ev = entry
            pos = np.minimum(np.searchsorted(known, idx), max(known.size - 1, 0))
            have = known[pos] == idx if known.size else np.zeros(idx.size, np.bool_)
            new = _ascending(idx[~have])
            if new.size:
                both = np.concatenate([known, new])
                order = np.argsort(both, kind="stable")
                known, ev = both[order], ev.join(compute(new)).take(order)
        self._known[key] = (known, ev)  # the latest last
        while len(self._known) > self.planes:
            del self._known[next(iter(self._known))]
        return ev.take(np.searchsorted(known, idx))


def _ascending(idx: NDArray[np.intp]) -> NDArray[np.intp]:
    """The indices sorted, each once; as they are when they already are (the common case:
    a set of points behind a plane is asked in ascending order), without sorting again."""
    if idx.size < 2 or bool(np.all(idx[1:] > idx[:-1])):
        return idx
    out: NDArray[np.intp] = np.unique(idx)
    return out
