"""The geometry the two type tests of :mod:`type_cues` lean on, beyond the object's own fit:
the plane of the wall it stands against, as a hypothesis of its plane, and the incidence at
which a phantom's beam meets the surface it images."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CheckConfig
from reflectfilter.prefilter.walls import Wall, wall_against
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle, unit_rows


def wall_plane(
    rect: Rectangle, walls: Sequence[Wall], band: float, cfg: CheckConfig
) -> Plane | None:
    """The plane of the wall ``rect`` stands against (:func:`walls.wall_against`: a corner
    within ``band`` of it, none behind), through the object's centre, where it is turned
    from the fitted plane by ``cue_wall_min_angle_deg`` to ``cue_plane_max_angle_deg``;
    else None.

    A mirror hung on a wall, like a pane set in a wall or partition, lies parallel to it.
    The wall's plane is fitted on hundreds of the room's points over metres, its normal good
    to a fraction of a degree; a plane fitted to a small mirror's echoes over 0.3-0.5 m
    comes out degrees off (its frame's or its phantoms' echoes among them), and its image,
    turned by twice that, misses the room. Only the normal is taken: the echoes' centre
    places the surface (a frame holds a mirror a few centimetres before its wall). Below the
    least angle a turn moves the image less than the landing tolerance (0.5° turns a point
    5 m behind by 9 cm). Real points behind glass are no image: no plane makes them land, so
    the wall's cannot turn a pane into a mirror but where the pane's own fitted plane was
    off too. Fails for a mirror leaning a few degrees off its wall (its wall's plane then
    contradicts more, and the fitted plane is kept) and for one hung tilted on purpose.

    >>> wall = Wall(Plane(np.array([-1.0, 0, 0]), 3.0), np.zeros((0, 3)), np.zeros((0, 3)),
    ...             np.zeros((0, 3)), 0.05)  # x = 3, facing the sensor at the origin
    >>> t = np.deg2rad(3.0)  # a mirror on it, fitted 3 degrees off
    >>> n = np.array([-np.cos(t), np.sin(t), 0.0])
    >>> centre = np.array([2.98, 0.0, 1.0])
    >>> axes = np.array([[np.sin(t), np.cos(t), 0.0], [0.0, 0, 1]])
    >>> mirror = Rectangle(Plane(n, -float(n @ centre)), centre, axes, np.array([0.3, 0.3]))
    >>> p = wall_plane(mirror, [wall], 0.05, CheckConfig())
    >>> p.normal.round(6).tolist(), round(p.d, 6)  # the wall's normal, through the centre
    ([-1.0, 0.0, 0.0], 2.98)
    """
    wall = wall_against(rect, walls, band)
    if wall is None:
        return None
    normal = wall.plane.normal
    along = Plane(normal, -float(normal @ rect.centre)).facing(rect.centre + rect.plane.normal)
    angle = along.angle_to(rect.plane)
    if not cfg.cue_wall_min_angle_deg <= angle <= cfg.cue_plane_max_angle_deg:
        return None
    return along


#: The factor cos θ' / cos θ carrying each reflected point's source to the incidence of the
#: phantom's beam (:func:`at_phantom_incidence`), from the points and their landing tolerances.
Incidence = Callable[[FloatArray, FloatArray], FloatArray]

#: Beyond this incidence (75°) a normal fitted a degree or two off moves its cosine by more
#: than a tenth: the source is left as measured there.
GRAZING_COS = float(np.cos(np.deg2rad(75.0)))


def at_phantom_incidence(
    plane: Plane,
    origin: FloatArray,
    q: FloatArray,
    normal: FloatArray,
    planar: NDArray[np.bool_],
    uncarried: float = 1.0,
) -> FloatArray:
    """Per reflected point ``q`` (the source a phantom would image, its surface's unit
    ``normal`` where ``planar``), the factor cos θ' / cos θ by which its directly measured
    brightness becomes what a phantom of it returns over R².

    A calibrated reflectivity takes the range out but not the incidence: a diffuse surface
    returns ρ cos θ. The sensor sees the source from ``origin`` at θ; the beam a mirror
    reflects meets it from the sensor's mirror image o' (the origin reflected across the
    plane) at θ', and its phantom returns R² ρ cos θ'. So the phantom over the source
    carried to θ' is R² whatever the two incidences: a mirror's phantom seen via the mirror
    more obliquely than its source is seen directly is no dimmer for that. Behind glass the
    real point p at q's reflection returns (1 − R)² ρ_p cos θ_p, and where the room is
    symmetric about the pane θ_p is θ' at q: the ratio stays (1 − R)² ρ_p / ρ_q, unrelated to
    R², as uncorrected. ``uncarried`` (1: the source as measured) where the room gives no
    plane at ``q`` or either incidence is beyond 75° (:data:`GRAZING_COS`).

    >>> plane = Plane(np.array([-1.0, 0, 0]), 5.0)  # x = 5; the sensor's image at x = 10
    >>> q = np.array([[-1.0, 0.9, 0.0], [-1.0, 5.0, 0.0]])  # on a wall x = -1
    >>> n = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    >>> at_phantom_incidence(plane, np.zeros(3), q, n, np.array([True, True])).round(3).tolist()
    [1.341, 1.0]
    """
    image = plane.reflect(origin[None, :])[0]
    cos_direct = np.abs(np.sum(normal * unit_rows(q - origin), axis=1))
    cos_image = np.abs(np.sum(normal * unit_rows(q - image), axis=1))
    ok = planar & (np.minimum(cos_direct, cos_image) >= GRAZING_COS)
    out = np.full(q.shape[0], uncarried)
    out[ok] = cos_image[ok] / cos_direct[ok]
    return out
