"""cleanScanTuple (Algorithm 1, line 10): the points of each detected object get its labels.

Which points are on an object and behind it was measured when the object was found
(:func:`reflectfilter.spatial.geometry.on_and_behind`); here they are only labelled, and the
phantoms moved back across their mirror to where the real surface is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reflectfilter.labels import BEHIND_LABEL, SURFACE_LABEL, Label, ObjectType
from reflectfilter.prefilter.objects import DetectedObject
from reflectfilter.spatial.geometry import FloatArray


def clean_scan_tuple(
    labels: NDArray[np.uint8],
    corrected: FloatArray,
    xyz: FloatArray,
    objects: list[DetectedObject],
) -> None:
    """Label the points of each object (in place); mirrored points move back across the mirror.

    With a decision per point behind the plane (``obj.phantom``) each point there is mirrored
    or behind glass on its own, or unresolved where its evidence cannot decide it (then never
    a phantom); without, all take the object's type.
    """
    for obj in objects:
        labels[obj.surface] = SURFACE_LABEL[obj.type]
        if obj.phantom is not None:
            mirrored = obj.behind[obj.phantom]
            labels[obj.behind] = Label.BEHIND_GLASS
            if obj.unresolved is not None:
                labels[obj.behind[obj.unresolved]] = Label.UNRESOLVED
            labels[mirrored] = Label.MIRRORED
            corrected[mirrored] = obj.rectangle.plane.reflect(xyz[mirrored])
            continue
        labels[obj.behind] = BEHIND_LABEL[obj.type]
        if obj.type is ObjectType.MIRROR:
            corrected[obj.behind] = obj.rectangle.plane.reflect(xyz[obj.behind])
