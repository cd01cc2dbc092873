"""cleanScanTuple (Algorithm 1, line 10): points on and behind a detected object.

A point is *on* the object when it lies within ``plane_distance`` of its plane inside the
rectangle. A point is *behind* it when it lies more than ``behind_distance`` beyond the
plane and the ray from the sensor to it passes through the widened rectangle: the vision
cone of the object.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CleanConfig
from reflectfilter.geometry import FloatArray, Rectangle
from reflectfilter.labels import Label, ObjectType

if TYPE_CHECKING:
    from reflectfilter.separate import FoundObject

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

    >>> from reflectfilter.geometry import Plane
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
