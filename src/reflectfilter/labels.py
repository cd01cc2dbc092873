"""Per-point labels of the output (SPEC §2) and object types."""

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
