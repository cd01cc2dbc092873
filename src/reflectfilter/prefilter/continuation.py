"""Beyond the paper: whether a point behind a pane lies on a surface of the room continued
through it.

The walls, floor and ceiling of a corridor perpendicular to a pane reflect onto themselves,
so every real point on them behind the pane lands on the room; a phantom of them would lie
exactly where the real surface does. :func:`continues_surface` tells such points, from the
room's surface fitted at the reflected point (:func:`surface_normals`) or the room going on
from it straight towards the plane; the decision behind the plane
(:mod:`reflectfilter.prefilter.behind`) then weighs only their brightness.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import BehindConfig
from reflectfilter.spatial.geometry import FloatArray, Plane
from reflectfilter.spatial.nearest import nearest_within
from reflectfilter.spatial.normals import local_planes


def surface_normals(
    q: FloatArray, radius: FloatArray, room: FloatArray, min_points: int
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The unit normal of the ``room`` surface at each point ``q``, fitted (least squares) to
    the room points within ``radius`` of it, and whether they span a plane (at least
    ``min_points``, not a line of samples)."""
    n = q.shape[0]
    if n == 0 or room.shape[0] == 0:
        return np.zeros((n, 3)), np.zeros(n, np.bool_)
    k = 4 * min_points
    dist = np.empty((n, k))
    idx = np.empty((n, k), np.int64)
    # The search's cells are as wide as its radius: the queries asked in bands of radii
    # within a factor of two, so that a few far points (wide tolerances) do not widen the
    # cells of all. The k nearest within a wider radius, cut to a point's own, are its own.
    band = np.floor(np.log2(radius / radius.min())).astype(np.int64)
    for b in np.unique(band):
        sel = np.flatnonzero(band == b)
        dist[sel], idx[sel] = nearest_within(q[sel], room, float(radius[sel].max()), k)
    normal, spread, count = local_planes(room, idx, dist <= radius[:, None])
    # A plane: the smallest spread well below the other two (not a line of samples).
    planar: NDArray[np.bool_] = (count >= min_points) & (spread[:, 0] < 0.2 * spread[:, 1])
    return normal, planar


def continues_surface(
    plane: Plane,
    xyz: FloatArray,
    q: FloatArray,
    tol: FloatArray,
    room: FloatArray,
    cfg: BehindConfig,
    normals: tuple[FloatArray, NDArray[np.bool_]] | None = None,
    nearest: Callable[[FloatArray, FloatArray], FloatArray] | None = None,
) -> NDArray[np.bool_]:
    """Whether each point ``xyz`` behind ``plane`` lies on the room's surface at its
    reflection ``q``, continued through the plane.

    The surface's normal ``m`` is fitted (least squares) to the ``room`` points within
    ``continue_tolerances`` × ``tol`` of ``q``. The point lies ``2 h |m · n|`` off that
    surface's plane, ``h`` its depth behind the pane and ``n`` the pane's normal: it continues
    the surface when that is within ``tol``, or ``m`` lies within ``continue_angle_deg`` of
    the pane's plane. False where fewer than ``continue_min_points`` points are near or they
    do not span a plane (a line of samples). ``normals``: :func:`surface_normals` at ``q``,
    if known. With ``nearest(points, upper)`` (the distance to the nearest room point) the
    room is also asked whether it goes on from ``q`` straight towards the plane: where at
    least half of ``continue_samples`` places evenly between them lie within ``tol`` of a room
    point, the point continues it too. That holds where no plane fits or the fit takes in
    another surface: an edge or corner of the room (a corridor's edges run through the pane
    as its walls do). Fails where the room is not sampled between ``q`` and the pane
    (hidden from the sensor, sampled sparser than ``tol``).

    >>> plane = Plane(np.array([-1.0, 0, 0]), 5.0)  # x = 5
    >>> g = np.arange(0.0, 1.0, 0.05)
    >>> side = np.array([[x, 1.0, z] for x in g + 2.5 for z in g])  # a wall y = 1
    >>> back = np.array([[4.0, y, z] for y in g for z in g])  # a wall x = 4
    >>> pts = np.array([[7.0, 1.0, 0.5], [6.0, 0.5, 0.5]])  # reflected: on y = 1, on x = 4
    >>> q = plane.reflect(pts)
    >>> continues_surface(plane, pts, q, np.full(2, 0.1), np.vstack([side, back]),
    ...                   BehindConfig()).tolist()
    [True, False]
    """
    if normals is None:
        normals = surface_normals(q, cfg.continue_tolerances * tol, room, cfg.continue_min_points)
    m, planar = normals
    depth = np.abs(plane.signed_distance(xyz))
    off = 2.0 * depth * np.abs(m @ plane.normal)
    slack = 2.0 * depth * np.sin(np.deg2rad(cfg.continue_angle_deg))
    out: NDArray[np.bool_] = planar & (off <= np.maximum(tol, slack))
    # The room asked only where the fitted surface does not already say so.
    ask = np.flatnonzero(~out)
    if nearest is not None and ask.size:
        k = cfg.continue_samples
        f = np.arange(1, k + 1) / (k + 1)
        h = plane.signed_distance(q[ask])  # in front of the plane: towards it is −normal
        x = q[ask, None, :] - (f[None, :] * h[:, None])[:, :, None] * plane.normal
        t = np.repeat(tol[ask], k)
        on_room = (nearest(x.reshape(-1, 3), t) <= t).reshape(-1, k)
        out[ask] = on_room.mean(axis=1) >= 0.5
    return out
