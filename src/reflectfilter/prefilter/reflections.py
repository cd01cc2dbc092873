"""identifyReflections (Algorithm 1, line 6): echo discontinuities within one pulse.

A pulse whose echoes lie further apart than ``echo_distance`` passed through or bounced
off something: its nearest echo is a surface candidate ("errorSurface"), the echoes
beyond it are affected.

Pulse ids are grouped without sorting when they are dense integers (beam ids, ring ×
azimuth bin): two O(n) passes over per-pulse slots; :func:`identify_reflections_reference`
is the sort-based form the tests and the benchmark compare with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import ReflectionConfig

#: Per-pulse slots are used while the id span is at most this many times the point count.
_DENSE_SPAN = 4


@dataclass(frozen=True, slots=True)
class Reflections:
    """Masks over the points given to :func:`identify_reflections`."""

    surface: NDArray[np.bool_]  #: nearest echo of a pulse with an echo discontinuity
    affected: NDArray[np.bool_]  #: farther echoes of such a pulse

    @property
    def n_affected(self) -> int:
        return int(self.affected.sum())


@nb.njit(cache=True, nogil=True)
def _nearer(a: float, b: float) -> bool:
    # NaN ranges sort last, as in the sort-based form.
    return a < b or (np.isnan(b) and not np.isnan(a))


@nb.njit(cache=True, nogil=True)
def _mark(
    slot: NDArray[np.int64], ranges: NDArray[np.float64], n_slots: int, echo_distance: float
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Surface and affected masks, with ``slot`` a pulse number in 0 … n_slots - 1."""
    n = slot.shape[0]
    nearest = np.full(n_slots, -1, np.int64)  # index of each pulse's nearest echo
    for i in range(n):  # in index order, strictly nearer: the first of equal ranges wins
        s = slot[i]
        if nearest[s] < 0 or _nearer(ranges[i], ranges[nearest[s]]):
            nearest[s] = i
    surface = np.zeros(n, np.bool_)
    affected = np.zeros(n, np.bool_)
    for i in range(n):
        k = nearest[slot[i]]
        if ranges[i] - ranges[k] > echo_distance:
            affected[i] = True
            surface[k] = True
    return surface, affected


def identify_reflections(
    pulse: NDArray[np.int64], ranges: NDArray[np.float64], cfg: ReflectionConfig
) -> Reflections:
    """Mark surface candidates and affected echoes per pulse.

    >>> r = identify_reflections(np.array([7, 7, 8, 9, 9]), np.array([2.0, 3.5, 4.0, 1.0, 1.02]),
    ...                          ReflectionConfig())
    >>> r.surface.tolist(), r.affected.tolist()
    ([True, False, False, False, False], [False, True, False, False, False])
    """
    n = pulse.shape[0]
    if n == 0:
        return Reflections(np.zeros(0, np.bool_), np.zeros(0, np.bool_))
    p = np.asarray(pulse, dtype=np.int64)
    d = np.ascontiguousarray(ranges, dtype=np.float64)
    lo, hi = int(p.min()), int(p.max())
    if hi - lo < _DENSE_SPAN * n:
        slot, n_slots = p - lo, hi - lo + 1
    else:  # sparse ids (hashes, timestamps): number the pulses first
        uniq, inverse = np.unique(p, return_inverse=True)
        slot, n_slots = inverse.reshape(-1).astype(np.int64), int(uniq.size)
    surface, affected = _mark(np.ascontiguousarray(slot), d, n_slots, cfg.echo_distance)
    return Reflections(surface, affected)


def identify_reflections_reference(
    pulse: NDArray[np.int64], ranges: NDArray[np.float64], cfg: ReflectionConfig
) -> Reflections:
    """:func:`identify_reflections` by a lexicographic sort: the plain form to compare with.

    >>> r = identify_reflections_reference(np.array([7, 7, 8]), np.array([2.0, 3.5, 4.0]),
    ...                                    ReflectionConfig())
    >>> r.surface.tolist(), r.affected.tolist()
    ([True, False, False], [False, True, False])
    """
    n = pulse.shape[0]
    surface = np.zeros(n, np.bool_)
    affected = np.zeros(n, np.bool_)
    if n == 0:
        return Reflections(surface, affected)
    order = np.lexsort((ranges, pulse))
    p, d = pulse[order], ranges[order]
    start = np.flatnonzero(np.r_[True, p[1:] != p[:-1]])
    group = np.cumsum(np.r_[True, p[1:] != p[:-1]]) - 1
    nearest = d[start][group]
    far = d - nearest > cfg.echo_distance
    has_far = np.zeros(start.size, np.bool_)
    np.logical_or.at(has_far, group, far)
    surface[order[start[has_far]]] = True
    affected[order[far]] = True
    return Reflections(surface, affected)
