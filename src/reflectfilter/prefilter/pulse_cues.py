"""Beyond the paper: what a point's pulse and its brightness say behind a detected plane.

A pane splits a pulse into a reflected part (a phantom) and a transmitted part (a real
surface behind it); a mirror only reflects. The echoes of one pulse behind the plane and a
point's brightness against what a reflection can return are evidence of which part a point
is; :mod:`reflectfilter.prefilter.behind` weighs them with the geometry.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import BehindConfig, SensorProfile
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.continuation import surface_normals
from reflectfilter.spatial.geometry import FloatArray, Plane, unit_rows

#: Evidence values: for a phantom, none, for a real surface.
PHANTOM, NONE, REAL = 1, 0, -1


def range_free(intensity: NDArray[Any], ranges: FloatArray, sensor: SensorProfile) -> NDArray[Any]:
    """Intensities with their fall with range taken out: a calibrated reflectivity as it is, a
    raw amplitude divided by the sensor's curve a / d² + b at its range.

    >>> range_free(np.array([7290.0]), np.array([1.0]), SensorProfile()).round(3).tolist()
    [1.0]
    """
    if sensor.intensity_calibrated:
        return intensity
    d = np.maximum(ranges, 1e-3)
    out: NDArray[Any] = intensity / (sensor.intensity_a / (d * d) + sensor.intensity_b)
    return out


def pulse_evidence(pulse: NDArray[np.int64], geometry: NDArray[np.int8]) -> NDArray[np.int8]:
    """Per echo, what the geometry of the other echoes of its pulse behind the plane says.

    A pane splits a pulse into a transmitted and a reflected part. If another echo of the
    pulse is real (the transmitted part), this one is the reflected part: +1. If another is
    a phantom, this one may be the transmitted part (glass) or a phantom too (the reflected
    beam split at an edge, all a mirror gives): −1, weighed by how much the pane transmits.

    >>> pulse_evidence(np.array([4, 4, 7, 9, 9]), np.array([1, 0, 1, -1, 1], np.int8)).tolist()
    [0, -1, 0, -1, 1]
    """
    if pulse.size == 0:
        return np.zeros(0, np.int8)
    _, inverse = np.unique(pulse, return_inverse=True)
    inverse = inverse.reshape(-1)
    total = np.bincount(inverse, geometry.astype(np.float64))
    others = total[inverse] - geometry
    out: NDArray[np.int8] = (-np.sign(others)).astype(np.int8)
    return out


def brighter_than_glass_reflects(
    intensity: NDArray[np.float32],
    xyz: FloatArray,
    origin: FloatArray,
    kind: ObjectType,
    cfg: BehindConfig,
    sensor: SensorProfile,
) -> NDArray[np.bool_]:
    """Which points behind a glass plane are brighter than any reflection by glass can be,
    on a raw sensor whose white-target curve a / d² + b is known.

    A phantom via a pane of reflectance R returns R² of what its source would return from
    its place, out and back by the pane, and no diffuse source returns more than a white
    target at normal incidence at the same path length: with the range taken out by the
    curve, at most R². Even coated glass (R ≤ 0.35) keeps that at 0.12;
    ``glass_phantom_max`` adds the intensity noise. A real surface behind the pane keeps
    (1 − R)² of its own brightness. A calibrated reflectivity has no such bound here (its
    scale against a white target is the device's). Fails for a phantom of a retroreflector
    or of another pane's specular spot.

    >>> s = SensorProfile()
    >>> white_at_4 = s.intensity_a / 16 + s.intensity_b  # a white target 4 m away
    >>> i = np.array([0.1 * white_at_4, 0.2 * white_at_4], np.float32)
    >>> xyz = np.array([[4.0, 0, 0], [0, 4.0, 0]])
    >>> brighter_than_glass_reflects(i, xyz, np.zeros(3), ObjectType.GLASS, BehindConfig(), s)
    array([False,  True])
    """
    n = xyz.shape[0]
    if kind is not ObjectType.GLASS or sensor.intensity_calibrated or cfg.glass_phantom_max <= 0:
        return np.zeros(n, np.bool_)
    own = range_free(intensity, np.linalg.norm(xyz - origin, axis=1), sensor)
    out: NDArray[np.bool_] = np.nan_to_num(own, nan=0.0) > cfg.glass_phantom_max
    return out


def transmitted_evidence(
    kind: ObjectType, alone: NDArray[np.bool_] | None, n: int
) -> NDArray[np.int8]:
    """Per echo behind a plane, −1 where it is the only echo of its pulse behind a glass
    plane: the transmitted part.

    A pane of reflectance R sends (1 − R)² of a pulse on and R² back into the room, out and
    back; for any pane that lets most through (R ≤ 0.35: ≥ 3.4 times as much) the pulse whose
    reflected part returns a phantom also returns the surface behind the pane. A sensor that
    reports a pulse's nearest echoes (the pane's own, the transmitted and the reflected part)
    shows both, so an echo alone behind the plane is no reflected part. A mirror transmits
    nothing (its phantoms are alone): no evidence there. Fails where the transmitted beam
    meets a surface too dark to return an echo, or leaves the sensor's range.

    >>> a = np.array([True, False])
    >>> transmitted_evidence(ObjectType.GLASS, a, 2).tolist()
    [-1, 0]
    >>> transmitted_evidence(ObjectType.MIRROR, a, 2).tolist(), transmitted_evidence(
    ...     ObjectType.GLASS, None, 2).tolist()
    ([0, 0], [0, 0])
    """
    out = np.zeros(n, np.int8)
    if alone is not None and kind is ObjectType.GLASS:
        out[alone] = REAL
    return out


def alone_behind(
    plane: Plane, xyz: FloatArray, pulse: NDArray[np.int64], behind: NDArray[np.intp], depth: float
) -> NDArray[np.bool_]:
    """Per point of ``behind``, whether it is the only echo of its pulse (ids ``pulse``,
    one per point of ``xyz``) more than ``depth`` behind ``plane``. Every echo counts, also
    one the filters dropped: it was returned all the same.

    >>> plane = Plane(np.array([-1.0, 0, 0]), 2.0)  # x = 2
    >>> xyz = np.array([[1.0, 0, 0], [3.0, 0, 0], [3.0, 1, 0], [4.0, 1, 0]])
    >>> alone_behind(plane, xyz, np.array([0, 0, 1, 1]), np.array([1, 2, 3]), 0.1).tolist()
    [True, False, False]
    """
    deep = plane.behind(xyz, np.arange(xyz.shape[0]), depth)
    ids, count = np.unique(pulse[deep], return_counts=True)
    out: NDArray[np.bool_] = ~np.isin(pulse[behind], ids[count >= 2])
    return out


def nearer_echo(xyz: FloatArray, origin: FloatArray, pulse: NDArray[np.int64]) -> NDArray[np.intp]:
    """Per echo, the index of the next nearer echo of its pulse where it is its pulse's
    last (farthest) echo and the pulse has another; −1 elsewhere.

    >>> xyz = np.array([[3.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [5.0, 0, 0]])
    >>> nearer_echo(xyz, np.zeros(3), np.array([7, 7, 7, 9])).tolist()
    [2, -1, -1, -1]
    """
    n = xyz.shape[0]
    out = np.full(n, -1, np.intp)
    if n < 2:
        return out
    rng = np.linalg.norm(xyz - origin, axis=1)
    order = np.lexsort((rng, pulse))
    p = pulse[order]
    # In pulse and range order: the last of a run of one pulse is its farthest echo, the one
    # before it (same pulse) the next nearer.
    last = np.append(p[1:] != p[:-1], True)
    pair = np.flatnonzero(last[1:] & (p[1:] == p[:-1])) + 1
    out[order[pair]] = order[pair - 1]
    return out


def last_after_nearer(
    plane: Plane,
    xyz: FloatArray,
    nearer: NDArray[np.intp],
    behind: NDArray[np.intp],
    depth: float,
) -> NDArray[np.bool_]:
    """Per point of ``behind``, whether it is the last echo of a pulse whose next nearer
    echo (``nearer``, :func:`nearer_echo`) lies at most ``depth`` behind ``plane``: the pulse
    met the plane (that echo is the pane's, or in front of it), nothing came back from
    farther on, and the point is its only echo behind the plane (the echoes of one pulse lie
    on one ray, so a nearer one lies less deep). Every echo counts, also one the filters
    dropped: it was returned all the same.

    >>> plane = Plane(np.array([-1.0, 0, 0]), 2.0)  # x = 2
    >>> xyz = np.array([[2.0, 0, 0], [3.0, 0, 0], [3.0, 0, 0], [4.0, 0, 0], [5.0, 0, 0]])
    >>> nearer = nearer_echo(xyz, np.zeros(3), np.array([0, 0, 1, 1, 2]))
    >>> last_after_nearer(plane, xyz, nearer, np.array([1, 2, 3, 4]), 0.1).tolist()
    [True, False, False, False]
    """
    if behind.size == 0:
        return np.zeros(0, np.bool_)
    before = nearer[behind]
    has = before >= 0
    out = np.zeros(behind.size, np.bool_)
    out[has] = plane.signed_distance(xyz[before[has]]) >= -depth
    return out


def brighter_limit(kind: ObjectType, cfg: BehindConfig, sensor: SensorProfile) -> float | None:
    """How much brighter than its source (range taken out) a phantom behind a plane of this
    type can be; None where that is no evidence.

    Glass reflects little, so a landing point as bright as its source is real, whatever the
    sensor. A mirror returns its source nearly whole; then only a calibrated reflectivity
    is sharp enough to call a brighter point real (a raw amplitude varies with the
    incidence, which differs between the phantom's view and the direct one).
    """
    if kind is ObjectType.GLASS:
        return cfg.glass_brighter_factor
    if sensor.intensity_calibrated:
        return cfg.brighter_factor
    return None


def source_at_phantom_incidence(
    plane: Plane,
    origin: FloatArray,
    q: FloatArray,
    source: FloatArray,
    tol: FloatArray,
    room: FloatArray,
    cfg: BehindConfig,
) -> FloatArray:
    """How bright a phantom of the room at each reflected point ``q`` can be at most, from the
    brightness ``source`` the sensor measured there directly.

    A calibrated reflectivity takes the range out but not the incidence: a diffuse surface
    returns ρ cos θ. The direct beam meets the source at ``q`` from the sensor, the one
    reflected by the plane from the sensor's mirror image ``o'`` (the origin reflected across
    the plane), so a phantom returns R² ρ cos θ' (R ≤ 1) where the direct view returns
    ρ cos θ: seen squarely via the mirror and obliquely directly, a phantom is brighter than
    its source. Where the phantom's beam meets the source more obliquely, the source itself
    stays the bound: near grazing incidence a normal fitted a degree or two off (to the room
    points within ``continue_tolerances`` landing tolerances of ``q``,
    :func:`surface_normals`) moves cos θ' by tens of per cent, and the sensor's own noise
    and rounding of a faint return too. So does it where the room gives no normal at ``q``.

    >>> plane = Plane(np.array([-1.0, 0, 0]), 5.0)  # x = 5; the sensor's image at x = 10
    >>> g = np.arange(-1.0, 1.01, 0.05)
    >>> wall = np.array([[-1.0, y, z] for y in g for z in g])  # a wall x = -1 behind it
    >>> q = np.array([[-1.0, 0.9, 0.0]])  # seen at cos θ = 0.743 directly, 0.997 via the plane
    >>> out = source_at_phantom_incidence(plane, np.zeros(3), q, np.array([100.0]),
    ...                                   np.array([0.1]), wall, BehindConfig())
    >>> round(float(out[0]), 1)
    134.1
    """
    out = np.array(source, np.float64)
    if q.shape[0] == 0:
        return out
    normal, planar = surface_normals(
        q, cfg.continue_tolerances * tol, room, cfg.continue_min_points
    )
    image = plane.reflect(origin[None, :])[0]
    cos_direct = np.abs(np.sum(normal * unit_rows(q - origin), axis=1))
    cos_image = np.abs(np.sum(normal * unit_rows(q - image), axis=1))
    ok = planar & (cos_direct > 1e-3)
    out[ok] = source[ok] * np.maximum(cos_image[ok] / cos_direct[ok], 1.0)
    return out
