"""Beyond the paper: the geometric evidence for each point behind a pane.

Each point is reflected across the pane's plane and what the room shows there is read
(:func:`~reflectfilter.prefilter.type_cues.reflect_and_look`): a landing is evidence of a
phantom, a place seen free or a reflected ray through a seen surface evidence of a real
point. On a surface of the room continued through the pane
(:mod:`reflectfilter.prefilter.continuation`) a landing counts only by its brightness;
where the room's points give no evidence, the room's walls are asked; and the ground seen
through the pane at the floor's height is told by its pulses
(:mod:`reflectfilter.prefilter.ground`). The decision (:mod:`reflectfilter.prefilter.behind`)
weighs it with the other cues.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import BehindConfig, CheckConfig, SensorProfile
from reflectfilter.prefilter.continuation import continues_surface, surface_normals
from reflectfilter.prefilter.ground import ground_evidence
from reflectfilter.prefilter.pulse_cues import NONE, PHANTOM, REAL, range_free
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.prefilter.type_cues import RoomSight, Walls, reflect_and_look
from reflectfilter.prefilter.walls import wall_normals
from reflectfilter.spatial.geometry import FloatArray, Plane, unit_rows
from reflectfilter.spatial.nearest import nearest_within

#: On a surface continued through a pane, carried to the point's own incidence, a point
#: brighter than this times its source is the continuation: a phantom there returns R² ≤ 0.12
#: of it (R ≤ 0.35; × 3 for the noise and a normal fitted a few degrees off), the
#: continuation (1 − R)² ≥ 0.42 of its own. Between it and ``continue_dim_ratio``: no evidence.
CONTINUE_BRIGHT_RATIO = 0.35


#: A wall's (floor's, ceiling's) material is taken as one over this distance: a place of it the
#: sensor did not see is as bright as the wall's nearest return within it.
WALL_SOURCE_RADIUS = 1.0


def carried_to(
    brightness: FloatArray,
    normal: FloatArray,
    point: FloatArray,
    source: FloatArray,
    origin: FloatArray,
) -> FloatArray:
    """A surface's ``brightness`` measured at ``source``, carried to the incidence the sensor
    at ``origin`` sees its continuation at ``point`` with (both on planes of unit ``normal``):
    × cos θ_point / cos θ_source, a diffuse surface returning ρ cos θ.

    >>> n = np.array([[1.0, 0.0, 0.0]])
    >>> carried_to(np.array([10.0]), n, np.array([[2.0, 2.0, 0.0]]), np.array([[2.0, 0.0, 0.0]]),
    ...            np.zeros(3)).round(3).tolist()
    [7.071]
    """
    cos_point = np.abs(np.sum(normal * unit_rows(point - origin), axis=1))
    cos_source = np.abs(np.sum(normal * unit_rows(source - origin), axis=1))
    out: FloatArray = brightness * cos_point / np.maximum(cos_source, 1e-3)
    return out


def brighter_than_its_wall(
    xyz: FloatArray,
    q: FloatArray,
    normal: FloatArray,
    intensity: NDArray[np.float32],
    room: RoomSight,
    sensor: SensorProfile,
    tol: FloatArray,
) -> NDArray[np.bool_]:
    """Which points ``xyz`` behind glass, continuing a wall of the room (``normal``) whose
    reflected place ``q`` the sensor did not see, are brighter than a phantom of that wall.

    A phantom at the point returns R² ≤ 0.12 of the wall's brightness at the point's own
    incidence (the reflected beam meets the wall at ``q`` as the direct one would meet it at
    the point); the continuation seen through the pane (1 − R)² ≥ 0.42 of its own. The
    wall's brightness is its nearest return to ``q`` on its plane (within ``tol`` of it),
    within ``WALL_SOURCE_RADIUS``, carried to the point's incidence (a calibrated
    reflectivity ρ cos θ). Brighter than ``CONTINUE_BRIGHT_RATIO`` × that: real. Calibrated
    reflectivities only (a raw amplitude has its own bound, ``glass_phantom_max``). Fails
    where the wall changes its material (a darker floor covering) within the radius, for a
    dark object on the continuation, and where the nearest return is a saturated one.
    """
    n = xyz.shape[0]
    out = np.zeros(n, np.bool_)
    if n == 0 or not sensor.intensity_calibrated or room.ranges.size == 0:
        return out
    pts = room.origin + room.directions * room.ranges[:, None]
    k = 8
    _, idx = nearest_within(q, pts, WALL_SOURCE_RADIUS, k)
    found = idx < pts.shape[0]
    cand = pts[np.minimum(idx, pts.shape[0] - 1)]
    off = np.abs(np.einsum("nkj,nj->nk", cand - q[:, None, :], normal))
    on = found & (off <= tol[:, None])
    has = on.any(axis=1)
    j = idx[np.arange(n), np.argmax(on, axis=1)][has]
    carried = carried_to(room.intensity[j], normal[has], xyz[has], pts[j], room.origin)
    out[has] = np.nan_to_num(intensity[has]) > CONTINUE_BRIGHT_RATIO * carried
    return out


def landing_tolerance(ranges: FloatArray, cfg: BehindConfig, sensor: SensorProfile) -> FloatArray:
    """How near a valid point must lie to a reflected point at these ranges for it to land.

    The room is sampled one beam spacing apart at the reflected point's range, so its
    nearest sample can be that far away (3DRef, reflected across the fitted glass plane: the
    phantoms land a median 0.14 m from a valid point, at 5–10 m, where the QT64's beams lie
    0.15–0.3 m apart).
    """
    out: FloatArray = np.maximum(cfg.land_distance, cfg.land_spacings * ranges * sensor.beam_step)
    return out


def lands_on_room(
    plane: Plane,
    origin: FloatArray,
    xyz: FloatArray,
    target: IcpTarget,
    cfg: BehindConfig,
    sensor: SensorProfile,
) -> NDArray[np.bool_]:
    """Whether each point, reflected across the plane, lands on a valid point."""
    if xyz.shape[0] == 0 or target.n_points == 0:
        return np.zeros(xyz.shape[0], np.bool_)
    q = plane.reflect(xyz)
    tol = landing_tolerance(np.linalg.norm(q - origin, axis=1), cfg, sensor)
    out: NDArray[np.bool_] = target.nearest_distance(q, tol) <= tol
    return out


#: Per point behind glass, what the ground's cue reads of it: whether it lands on a surface
#: continued through the pane, is as dim as a reflection there, the fitted normal of that
#: surface and whether it is planar, and whether the point is contradicted.
FloorInputs = tuple[
    NDArray[np.bool_], NDArray[np.bool_], FloatArray, NDArray[np.bool_], NDArray[np.bool_]
]


def ground_of(
    xyz: FloatArray,
    origin: FloatArray,
    lands: NDArray[np.bool_],
    floor: FloorInputs,
    last: NDArray[np.bool_] | None,
    cfg: BehindConfig,
    sensor: SensorProfile,
) -> NDArray[np.int8]:
    """The ground's transmission (:func:`~reflectfilter.prefilter.ground.ground_evidence`)
    over the points ``xyz`` behind glass, from each point's own ``floor`` inputs
    (:func:`glass_point_geometry`): unlike those, it depends on the set (the share of last
    echoes among the points continuing the floor, the ground's plane fitted to them)."""
    ground = np.zeros(xyz.shape[0], np.int8)
    if cfg.continue_surfaces and last is not None:
        continues, dim, normal, planar, contradicted = floor
        on = np.flatnonzero(lands)
        tolerance = landing_tolerance(np.linalg.norm(xyz - origin, axis=1), cfg, sensor)
        ground = ground_evidence(
            xyz,
            origin,
            on,
            continues[on],
            dim[on],
            (normal[on], planar[on]),
            lands,
            last,
            tolerance,
            cfg,
        )
        ground[contradicted] = NONE
    return ground


def glass_point_geometry(
    plane: Plane,
    xyz: FloatArray,
    intensity: NDArray[np.float32],
    target: IcpTarget,
    room: RoomSight,
    cfg: BehindConfig,
    checks: CheckConfig,
    sensor: SensorProfile,
    landing: FloatArray | None = None,
    walls: Walls | None = None,
) -> tuple[NDArray[np.int8], NDArray[np.bool_], NDArray[np.bool_], FloorInputs, NDArray[np.bool_]]:
    """The geometric evidence behind glass (see :mod:`reflectfilter.prefilter.behind`) but
    the ground's cue, which depends on the set: per point, its geometric evidence, whether
    it lands, whether its landing counts by its brightness only (on a continuing surface),
    its inputs to the ground's cue (:func:`ground_of`), and whether it is a continuing
    surface too bright for a phantom there (evidence of a real point by its brightness).
    ``landing``: the reflected points' distances to the room, if asked already (as
    :func:`~reflectfilter.prefilter.type_cues.reflect_and_look` takes them). ``walls``: the
    room's largest planes, asked where the room's points give no evidence."""
    r = reflect_and_look(plane, xyz, room, target.nearest_distance, checks, sensor, landing)
    n = xyz.shape[0]
    transmits = np.zeros(n, np.bool_)
    geometry = np.zeros(n, np.int8)
    geometry[r.lands] = PHANTOM
    if walls is not None:
        # Neither landing nor contradicted: the sensor's view of the reflected place was
        # blocked (a desk before the wall behind it) or missing. A pane's mirror image sees
        # the wall from elsewhere, and the wall's plane is known beyond its samples; a
        # point continuing that wall through the pane lies 2 h |m · n| off it, within the
        # tolerance or at a normal within ``continue_angle_deg`` of the pane's plane, as
        # :func:`continues_surface` tells it: no evidence there.
        loose = np.flatnonzero(~r.lands & ~r.free & ~r.hidden)
        if loose.size:
            m, on_wall = wall_normals(r.q[loose], r.tolerance[loose], walls())
            depth = np.abs(plane.signed_distance(xyz[loose]))
            off = 2.0 * depth * np.abs(m @ plane.normal)
            slack = 2.0 * depth * np.sin(np.deg2rad(cfg.continue_angle_deg))
            away = off > np.maximum(r.tolerance[loose], slack)
            geometry[loose[on_wall & away]] = PHANTOM
            # Continuing the wall, its source unseen: the wall's nearest return is asked.
            cont = np.flatnonzero(on_wall & ~away)
            transmits[loose[cont]] = brighter_than_its_wall(
                xyz[loose[cont]],
                r.q[loose[cont]],
                m[cont],
                intensity[loose[cont]],
                room,
                sensor,
                r.tolerance[loose[cont]],
            )
    by_brightness = np.zeros(xyz.shape[0], np.bool_)
    continues, dim_on, planar = np.zeros(n, np.bool_), np.zeros(n, np.bool_), np.zeros(n, np.bool_)
    normal = np.zeros((n, 3))
    if cfg.continue_surfaces:
        on = np.flatnonzero(r.lands)
        tol = r.tolerance[on]
        normals = surface_normals(
            r.q[on], cfg.continue_tolerances * tol, target.points, cfg.continue_min_points
        )
        same = continues_surface(
            plane, xyz[on], r.q[on], tol, target.points, cfg, normals, target.nearest_distance
        )
        # On a continuing surface a phantom lies where the real continuation would: only its
        # brightness tells them, R² of its source at most (ranges taken out) against the
        # continuation's (1 − R)² of its own. A landing that dim stays evidence of a phantom;
        # a brighter one is none (the intensity cue calls it real if bright enough).
        src = r.source[on]
        own = range_free(intensity[on], np.linalg.norm(xyz[on] - room.origin, axis=1), sensor)
        theirs = range_free(room.intensity[np.maximum(src, 0)], room.ranges[src], sensor)
        known = (src >= 0) & np.isfinite(theirs) & np.isfinite(own)
        # A raw amplitude and a calibrated reflectivity (which takes out the range only)
        # both follow the cosine of incidence. The reflected beam meets a continuing surface
        # at ``q`` as the direct one meets it at the point (its mirror image), not as the
        # sensor sees ``q``: the source's brightness is carried over to the point's
        # incidence (a calibrated one only where a plane fits at ``q``: its normal).
        carry = normals[1] | (not sensor.intensity_calibrated)
        carried = theirs.copy()
        carried[carry] = carried_to(
            theirs[carry], normals[0][carry], xyz[on[carry]], r.q[on[carry]], room.origin
        )
        # A calibrated reflectivity's dim test stays on the source as measured, the looser
        # bound where the point lies farther and grazier than its source (a floor): carried,
        # a third of the 3DRef floor's phantoms lost their evidence and the prior they make.
        dim = own <= cfg.continue_dim_ratio * (theirs if sensor.intensity_calibrated else carried)
        geometry[on[same & ~(known & dim)]] = NONE
        by_brightness[on[same & known & dim]] = True
        # The continuation keeps (1 − R)² ≥ 0.42 of its own brightness, a phantom there R²
        # ≤ 0.12 of its source's at the same incidence: brighter than
        # ``continue_bright_ratio`` × that it is the real surface continued. Between the two
        # bounds: no evidence. Fails for a dark real surface behind that continues a bright
        # one (taken for a phantom above), where the matched source is another return in
        # that direction, and where the surface is tilted off the fitted normal. A calibrated
        # reflectivity only: on a raw amplitude the bound of any glass reflection of a white
        # target does it (``glass_phantom_max``), and this ratio cost 4 Hokuyo partitions of
        # the dev split 1-6 % of their phantoms and kept none more.
        bright = sensor.intensity_calibrated & (own > CONTINUE_BRIGHT_RATIO * carried)
        transmits[on[same & known & carry & bright]] = True
        continues[on], dim_on[on], normal[on], planar[on] = same, known & dim, *normals
    # A contradiction beats a landing, as in the type test.
    contradicted = r.free | (r.hidden & ~r.lands)
    geometry[contradicted] = REAL
    floor = (continues, dim_on, normal, planar, contradicted)
    return geometry, r.lands, by_brightness & ~contradicted, floor, transmits & ~contradicted
