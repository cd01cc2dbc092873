"""The found objects as rectangle markers (outline and fill), without ROS: the plain arrays
:mod:`reflectfilter.io.bag` (or a user's own node) wraps into visualization_msgs/Marker."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from reflectfilter.labels import ObjectType

if TYPE_CHECKING:
    from reflectfilter.prefilter.objects import DetectedObject

__all__ = ["MARKER_COLORS", "RectangleMarker", "object_markers", "object_text"]

#: RGBA per object type: mirrors blue, glass cyan, undecided orange.
MARKER_COLORS: Mapping[str, tuple[float, float, float, float]] = {
    ObjectType.MIRROR.value: (0.1, 0.3, 1.0, 1.0),
    ObjectType.GLASS.value: (0.0, 0.9, 0.9, 1.0),
    ObjectType.UNRESOLVED.value: (1.0, 0.6, 0.0, 1.0),
}


@dataclass(frozen=True, slots=True)
class RectangleMarker:
    """One found object as a closed outline (LINE_STRIP) and a translucent fill
    (TRIANGLE_LIST)."""

    id: int
    type: str
    corners: NDArray[np.float64]  # (4, 3)
    color: tuple[float, float, float, float]
    text: str

    def outline(self) -> NDArray[np.float64]:
        out: NDArray[np.float64] = np.vstack([self.corners, self.corners[:1]])
        return out

    def triangles(self) -> NDArray[np.float64]:
        c = self.corners
        out: NDArray[np.float64] = np.vstack([c[0], c[1], c[2], c[0], c[2], c[3]])
        return out


def object_text(obj: DetectedObject) -> str:
    """``type w x h m``, the sizes of the objects JSON (to the micrometre) to the centimetre."""
    return f"{obj.type.value} {round(obj.width, 6):.2f} x {round(obj.height, 6):.2f} m"


def object_markers(objects: Iterable[DetectedObject]) -> list[RectangleMarker]:
    """Markers of the objects of a :class:`reflectfilter.prefilter.pipeline.Result`.

    Corners and sizes are taken to the micrometre, as the objects JSON gives them, so that
    a bag's markers and the JSON of the same scan agree to the last digit.
    """
    out: list[RectangleMarker] = []
    for obj in objects:
        kind = obj.type.value
        corners = obj.rectangle.corners().round(6).astype(np.float64).reshape(4, 3)
        color = MARKER_COLORS.get(kind, (1, 1, 1, 1))
        out.append(RectangleMarker(obj.id, kind, corners, color, object_text(obj)))
    return out
