"""cleanScanTuple (Algorithm 1, line 10): points on and behind a detected object.

A point is *on* the object when it lies within ``plane_distance`` of its plane inside the
rectangle. A point is *behind* it when it lies more than ``behind_distance`` beyond the
plane and the ray from the sensor to it passes through the widened rectangle: the vision
cone of the object.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CleanConfig
from reflectfilter.labels import Label, ObjectType
from reflectfilter.spatial.geometry import FloatArray, Rectangle

if TYPE_CHECKING:
    from reflectfilter.prefilter.separate import FoundObject

SURFACE_LABEL = {
    ObjectType.MIRROR: Label.MIRROR_SURFACE,
    ObjectType.GLASS: Label.GLASS_SURFACE,
    ObjectType.UNRESOLVED: Label.UNRESOLVED,
}
BEHIND_LABEL = {
    ObjectType.MIRROR: Label.MIRRORED,
    ObjectType.GLASS: Label.BEHIND_GLASS,
    ObjectType.UNRESOLVED: Label.UNRESOLVED,
}


def on_surface(rect: Rectangle, points: FloatArray, cfg: CleanConfig) -> NDArray[np.bool_]:
    """Points on the object's plane inside its rectangle."""
    sd = rect.plane.signed_distance(points)
    near = np.flatnonzero(np.abs(sd) <= cfg.plane_distance)
    # Projected as Plane.project, but only the few points near the plane (speed).
    projected = points[near] - sd[near, None] * rect.plane.normal
    out = np.zeros(points.shape[0], np.bool_)
    # No margin here: the margin widens the cone only, so the wall around a mirror stays valid.
    out[near] = rect.contains(projected)
    return out


def in_vision_cone(
    rect: Rectangle, origin: FloatArray, points: FloatArray, cfg: CleanConfig
) -> NDArray[np.bool_]:
    """Points behind the plane whose ray from ``origin`` crosses the widened rectangle.

    >>> from reflectfilter.spatial.geometry import Plane
    >>> plane = Plane(np.array([-1.0, 0, 0]), 2.0)  # x = 2, normal towards the sensor at 0
    >>> rect = Rectangle(plane, np.array([2.0, 0, 0]), np.array([[0, 1.0, 0], [0, 0, 1.0]]),
    ...                  np.array([0.5, 0.5]))
    >>> pts = np.array([[4.0, 0, 0], [4.0, 0.9, 0], [4.0, 1.5, 0], [1.0, 0, 0]])
    >>> in_vision_cone(rect, np.zeros(3), pts, CleanConfig()).tolist()
    [True, True, False, False]
    """
    s_origin = float(rect.plane.signed_distance(origin[None, :])[0])
    sd = rect.plane.signed_distance(points)
    behind = sd < -cfg.behind_distance
    out = np.zeros(points.shape[0], np.bool_)
    idx = np.flatnonzero(behind)
    if idx.size == 0 or s_origin <= 0:
        return out
    t = s_origin / (s_origin - sd[idx])
    crossing = origin + t[:, None] * (points[idx] - origin)
    out[idx] = rect.contains(crossing, cfg.vision_cone_margin)
    return out


@nb.njit(cache=True)
def _in_rectangle(
    x: float,
    y: float,
    z: float,
    centre: FloatArray,
    axes: FloatArray,
    half: FloatArray,
    margin: float,
) -> bool:
    """Whether a point on the plane lies in the rectangle widened by ``margin``."""
    px, py, pz = x - centre[0], y - centre[1], z - centre[2]
    u = px * axes[0, 0] + py * axes[0, 1] + pz * axes[0, 2]
    v = px * axes[1, 0] + py * axes[1, 1] + pz * axes[1, 2]
    return bool(abs(u) <= half[0] + margin and abs(v) <= half[1] + margin)


@nb.njit(cache=True)
def _on_and_behind(
    xyz: FloatArray,
    idx: NDArray[np.intp],
    normal: FloatArray,
    d: float,
    centre: FloatArray,
    axes: FloatArray,
    half: FloatArray,
    origin: FloatArray,
    plane_distance: float,
    behind_distance: float,
    margin: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    n0, n1, n2 = normal[0], normal[1], normal[2]
    o0, o1, o2 = origin[0], origin[1], origin[2]
    s_origin = o0 * n0 + o1 * n1 + o2 * n2 + d
    on = np.zeros(idx.shape[0], np.bool_)
    behind = np.zeros(idx.shape[0], np.bool_)
    for t in range(idx.shape[0]):
        i = idx[t]
        x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        sd = x * n0 + y * n1 + z * n2 + d
        if abs(sd) <= plane_distance:  # its foot on the plane
            on[t] = _in_rectangle(x - sd * n0, y - sd * n1, z - sd * n2, centre, axes, half, 0.0)
        elif sd < -behind_distance and s_origin > 0:  # where its ray crosses the plane
            f = s_origin / (s_origin - sd)
            behind[t] = _in_rectangle(
                o0 + f * (x - o0), o1 + f * (y - o1), o2 + f * (z - o2), centre, axes, half, margin
            )
    return on, behind


def on_and_behind(
    rect: Rectangle, origin: FloatArray, xyz: FloatArray, idx: NDArray[np.intp], cfg: CleanConfig
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """:func:`on_surface` and :func:`in_vision_cone` of the points ``xyz[idx]`` in one pass.

    >>> from reflectfilter.spatial.geometry import Plane
    >>> plane = Plane(np.array([-1.0, 0, 0]), 2.0)
    >>> rect = Rectangle(plane, np.array([2.0, 0, 0]), np.array([[0, 1.0, 0], [0, 0, 1.0]]),
    ...                  np.array([0.5, 0.5]))
    >>> pts = np.array([[4.0, 0, 0], [2.01, 0.2, 0], [2.0, 0.7, 0], [1.0, 0, 0]])
    >>> [m.tolist() for m in on_and_behind(rect, np.zeros(3), pts, np.arange(4), CleanConfig())]
    [[False, True, False, False], [True, False, False, False]]
    """
    if cfg.plane_distance >= cfg.behind_distance:
        # A point could then be both on the plane and behind it: the two tests apart.
        pts = xyz[idx]
        return on_surface(rect, pts, cfg), in_vision_cone(rect, origin, pts, cfg)
    p = rect.plane
    return _on_and_behind(
        xyz,
        np.ascontiguousarray(idx, dtype=np.intp),
        p.normal,
        float(p.d),
        rect.centre,
        rect.axes,
        rect.half,
        origin,
        cfg.plane_distance,
        cfg.behind_distance,
        cfg.vision_cone_margin,
    )


def clean_scan_tuple(
    labels: NDArray[np.uint8], corrected: FloatArray, xyz: FloatArray, objects: list[FoundObject]
) -> None:
    """Label the points of each object (in place); mirrored points move back across the mirror.

    With a per-point decision (issue 4, ``obj.phantom``) the points behind the plane are
    mirrored or behind glass each on its own; without, all take the object's type.
    """
    for obj in objects:
        labels[obj.surface] = SURFACE_LABEL[obj.type]
        if obj.phantom is not None:
            mirrored = obj.behind[obj.phantom]
            labels[obj.behind] = Label.BEHIND_GLASS
            labels[mirrored] = Label.MIRRORED
            corrected[mirrored] = obj.rectangle.plane.reflect(xyz[mirrored])
            continue
        labels[obj.behind] = BEHIND_LABEL[obj.type]
        if obj.type is ObjectType.MIRROR:
            corrected[obj.behind] = obj.rectangle.plane.reflect(xyz[obj.behind])
