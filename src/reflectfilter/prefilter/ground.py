"""Beyond the paper: the ground outside a glass front, seen through it at the floor's height.

Outside a glass front the ground at the floor's height continues the floor through the pane,
so it lands on the room (its reflection lies on the floor), and at a brightness between R²
and (1 − R)² of its source (a dark ground beside a bright floor) brightness cannot tell it
either (:mod:`reflectfilter.prefilter.behind`). Its pulses can: below the floor's level the
world is solid, so a pulse that met the pane and went on down past the floor's continuation
with no ground there would have come back from farther (lower ground) as its last echo.

The ground continues the floor behind a pane where at least :data:`LAST_SHARE` of the
points that continue a level surface below the sensor (:data:`FLOOR_DEG`), no dimmer
than a reflection, are the last echo of a pulse whose nearer echo lies on or before the
plane (:func:`~reflectfilter.prefilter.pulse_cues.last_after_nearer`; 3DRef, ground below
the floor's level: 8-28 %, the floor's phantoms; the simulated fronts: 93-100 %). There
every such last echo on the floor's continuation is the ground, real, a dim one too: the
floor's reflection and the ground coincide in one echo, mostly the transmitted part
((1 − R)² ≥ 3.4 R² for R ≤ 0.35); and so is a last echo on the plane of those points whose
reflection falls where the sensor saw no floor (its blind cone, behind furniture: no
landing, no evidence). Not used for a ceiling or wall continued through the pane: its
transmitted part may leave for the sky. Fails where the ground outside is too dark to
return an echo and the floor's phantoms there are the last echoes of their pulses, and
takes the floor's phantom for the ground where the ground is more than 3.4 times darker.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import BehindConfig
from reflectfilter.prefilter.pulse_cues import REAL
from reflectfilter.spatial.geometry import FloatArray

#: A level surface: its fitted normal within this many degrees of the sensor's vertical. The
#: sensor's own tilt (3DRef's floor lies 8° off its vertical) and a normal fitted to samples
#: at grazing incidence; a ramp steeper is no floor, a wall lies 90° off.
FLOOR_DEG = 20.0
#: The ground continues the floor where at least this share of the points that continue the
#: floor (no dimmer than a reflection) are last echoes after a nearer one: where it does,
#: every pulse onto it ends there (the dev split of the glass fronts: 93-100 % of such
#: points); where it lies lower the pulses go on to it (3DRef: 8-28 %, the floor's
#: phantoms). One half: most of them.
LAST_SHARE = 0.5


def on_the_floor(
    normals: tuple[FloatArray, NDArray[np.bool_]],
    xyz: FloatArray,
    origin: FloatArray,
) -> NDArray[np.bool_]:
    """Which points continue a level surface below the sensor (its fitted normal within
    :data:`FLOOR_DEG` of the sensor's vertical): the floor going on through the pane.

    >>> n = (np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), np.ones(3, bool))
    >>> xyz = np.array([[6.0, 0.0, -1.0], [6.0, 0.0, 1.0], [6.0, 0.0, -1.0]])
    >>> on_the_floor(n, xyz, np.zeros(3)).tolist()
    [True, False, False]
    """
    m, planar = normals
    level = np.abs(m[:, 2]) >= np.cos(np.deg2rad(FLOOR_DEG))
    out: NDArray[np.bool_] = planar & level & (xyz[:, 2] < origin[2])
    return out


def ground_evidence(
    xyz: FloatArray,
    origin: FloatArray,
    on: NDArray[np.intp],
    same: NDArray[np.bool_],
    dim: NDArray[np.bool_],
    normals: tuple[FloatArray, NDArray[np.bool_]],
    lands: NDArray[np.bool_],
    last: NDArray[np.bool_],
    tolerance: FloatArray,
    cfg: BehindConfig,
) -> NDArray[np.int8]:
    """Per point ``xyz`` behind a glass plane, −1 where it is the ground (see the module
    text), 0 elsewhere.

    ``on``: the points that land, with per landing whether it continues the room's surface
    (``same``), is as dim as a reflection (``dim``) and the surface's fitted ``normals``;
    ``lands`` and ``last`` (:func:`~reflectfilter.prefilter.pulse_cues.last_after_nearer`)
    per point; ``tolerance``: how near a point must lie to the ground's plane, per point.
    """
    out = np.zeros(xyz.shape[0], np.int8)
    if on.size == 0:
        return out
    level = same & on_the_floor(normals, xyz[on], origin)
    floor = on[level & ~dim]
    # The ground continues the floor where the pulses that meet the floor's continuation
    # mostly end there; where it lies lower, they go on to it.
    if floor.size == 0 or np.mean(last[floor]) < LAST_SHARE:
        return out
    # There the floor's reflection and the ground coincide in one echo, the transmitted part
    # (1 − R)² ≥ 3.4 × the reflected R² (R ≤ 0.35): the ground also where that echo is dim
    # (a ground darker than the floor).
    seen = on[level & last[on]]
    out[seen] = REAL
    # The same ground where its reflection falls where the sensor saw no floor (its blind
    # cone, behind furniture): on the ground's plane, the last echo.
    if seen.size >= cfg.continue_min_points:
        c = xyz[seen].mean(axis=0)
        normal = np.linalg.svd(xyz[seen] - c, full_matrices=False)[2][2]
        rest = np.flatnonzero(~lands & last)
        off = np.abs((xyz[rest] - c) @ normal)
        out[rest[off <= tolerance[rest]]] = REAL
    return out
