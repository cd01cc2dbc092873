"""Per-point labels of the output, object types, and the labels an object gives its points."""

from __future__ import annotations

from enum import IntEnum, StrEnum


class Label(IntEnum):
    """Label of one point, written as the ``label`` field (uint8)."""

    VALID = 0  #: a trusted measurement of a real surface
    MIRROR_SURFACE = 1  #: on the plane of a detected specular reflective object
    GLASS_SURFACE = 2  #: on the plane of a detected transparent object
    MIRRORED = 3  #: a phantom behind a mirror; the real surface is at ``rx ry rz``
    BEHIND_GLASS = 4  #: a real surface measured through glass (kept in the map)
    FILTERED = 5  #: removed by the range, box or outlier filters
    UNRESOLVED = 6  #: on or behind a plane whose type the checks could not decide


class ObjectType(StrEnum):
    """Type of a detected planar object, and the vote of one check."""

    MIRROR = "mirror"
    GLASS = "glass"
    UNRESOLVED = "unresolved"


class Vote(StrEnum):
    """What one type check says about an object."""

    MIRROR = "mirror"
    GLASS = "glass"
    ABSTAIN = "abstain"


#: The label of the points on an object's plane inside its rectangle, by the object's type.
SURFACE_LABEL = {
    ObjectType.MIRROR: Label.MIRROR_SURFACE,
    ObjectType.GLASS: Label.GLASS_SURFACE,
    ObjectType.UNRESOLVED: Label.UNRESOLVED,
}
#: The label of the points behind an object in its vision cone, by the object's type (the
#: paper's rule; a decision per point picks mirrored or behind_glass for each).
BEHIND_LABEL = {
    ObjectType.MIRROR: Label.MIRRORED,
    ObjectType.GLASS: Label.BEHIND_GLASS,
    ObjectType.UNRESOLVED: Label.UNRESOLVED,
}
