"""Beyond the paper: behind an opaque reflector, where a real point can lie.

A mirror is opaque: behind its plane, inside its vision cone, a real surface is measured only
by a ray that passed beside the mirror. The rectangle found for it spans its echoes and its
phantoms' crossings widened by half a beam spacing (the expected distance from the outermost
hit to the edge, :meth:`~reflectfilter.spatial.geometry.Rectangle.from_points`), so the true
edge lies within half a spacing of the found one, plus the range noise the vision cone's
margin covers (``clean.vision_cone_margin``). A ray that crosses the plane deeper inside met
the mirror: behind it lies a phantom, or the object is no mirror (an opening or a pane typed
wrong; :func:`~reflectfilter.prefilter.behind.decide_from_evidence` leaves that to the
plane's share of phantoms). Fails for a mirror whose rectangle grew past its edge by more
than that (a frame or the wall's echoes taken in): a real point beside it there loses its
evidence.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.geometry import FloatArray, Rectangle


def through_the_mirror(
    rect: Rectangle, points: FloatArray, origin: FloatArray, beam_step: float, margin: float
) -> NDArray[np.bool_]:
    """Which rays from ``origin`` to ``points`` (behind the plane) cross ``rect`` farther
    inside each edge than half a beam spacing (``beam_step`` radians) at the crossing's range
    plus ``margin``: rays that cannot have passed beside the mirror.

    >>> from reflectfilter.spatial.geometry import Plane
    >>> m = Rectangle(Plane(np.array([-1.0, 0, 0]), 2.0), np.array([2.0, 0, 0]),
    ...               np.array([[0.0, 1, 0], [0, 0, 1]]), np.array([0.5, 0.5]))  # x = 2
    >>> pts = np.array([[4.0, 0.0, 0.0], [4.0, 0.96, 0.0]])  # crossing at y = 0 and y = 0.48
    >>> through_the_mirror(m, pts, np.zeros(3), 0.01, 0.02).tolist()
    [True, False]
    """
    if points.shape[0] == 0:
        return np.zeros(0, np.bool_)
    crossing = rect.plane.ray_crossings(origin, points)
    band = 0.5 * beam_step * np.linalg.norm(crossing - origin, axis=1) + margin
    depth = rect.half[None, :] - np.abs((crossing - rect.centre) @ rect.axes.T)
    out: NDArray[np.bool_] = np.all(depth > band[:, None], axis=1)
    return out
