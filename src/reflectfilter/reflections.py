"""identifyReflections (Algorithm 1, line 6): echo discontinuities within one pulse.

A pulse whose echoes lie further apart than ``echo_distance`` passed through or bounced
off something: its nearest echo is a surface candidate ("errorSurface"), the echoes
beyond it are affected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import ReflectionConfig


@dataclass(frozen=True, slots=True)
class Reflections:
    """Masks over the points given to :func:`identify_reflections`."""

    surface: NDArray[np.bool_]  #: nearest echo of a pulse with an echo discontinuity
    affected: NDArray[np.bool_]  #: farther echoes of such a pulse

    @property
    def n_affected(self) -> int:
        return int(self.affected.sum())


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
