"""The per-point decision behind a plane on small synthetic scenes with known answers.

The scene: the sensor at the origin, a glass plane x = 5 facing it, and a room in front made
of walls sampled on a grid (a wall at x = 2 straight ahead and one at x = -1 behind the
sensor). A point behind the plane is a phantom when its reflection lands on a wall.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from reflectfilter.config import BehindConfig, CheckConfig, SensorProfile
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter import glass_evidence
from reflectfilter.prefilter.behind import (
    NONE,
    PHANTOM,
    REAL,
    BehindDecision,
    SightLines,
    decide_behind,
    landing_tolerance,
    pulse_evidence,
)
from reflectfilter.prefilter.continuation import continues_surface
from reflectfilter.prefilter.pulse_cues import (
    alone_behind,
    last_after_nearer,
    nearer_echo,
    transmitted_evidence,
)
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.prefilter.type_cues import RoomSight
from reflectfilter.prefilter.walls import Wall
from reflectfilter.spatial.geometry import Plane

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from analytic import wall_grid as _wall

PLANE = Plane(np.array([-1.0, 0.0, 0.0]), 5.0)  # x = 5, normal towards the sensor
ORIGIN = np.zeros(3)
SENSOR = SensorProfile()  # rotating Hokuyo: raw intensities
CALIBRATED = SensorProfile(intensity_calibrated=True)
CFG = BehindConfig()


ROOM = np.vstack([_wall(2.0), _wall(-1.0)])
ROOM_I = np.full(len(ROOM), 100.0, np.float32)


def _decide(
    behind: np.ndarray,
    intensity: np.ndarray | None = None,
    pulse: np.ndarray | None = None,
    sensor: SensorProfile = SENSOR,
    kind: ObjectType = ObjectType.GLASS,
    room: np.ndarray = ROOM,
    room_i: np.ndarray = ROOM_I,
    typed_test: bool = False,
    cfg: BehindConfig = CFG,
    walls: list[Wall] | None = None,
) -> BehindDecision:
    """``typed_test``: behind glass, the geometry of the type test (the valid returns by
    direction given)."""
    n = len(behind)
    return decide_behind(
        PLANE,
        ORIGIN,
        behind,
        np.full(n, 10.0, np.float32) if intensity is None else intensity.astype(np.float32),
        np.arange(n) if pulse is None else pulse,
        IcpTarget(room, 0.01),
        SightLines(room, room_i, ORIGIN, sensor),
        cfg,
        sensor,
        kind,
        RoomSight.of(room, room_i.astype(np.float32), ORIGIN) if typed_test else None,
        CheckConfig() if typed_test else None,
        walls=None if walls is None else (lambda: walls),
    )


def test_reflection_landing_on_the_room_is_a_phantom() -> None:
    # x = 8 reflects to x = 2 (the wall ahead); y, z inside the wall.
    d = _decide(np.array([[8.0, 0.1, 0.0], [8.0, -0.2, 0.1]]))
    assert d.geometry.tolist() == [PHANTOM, PHANTOM]
    assert d.phantom.all()
    assert (d.landing_distance < 0.02).all()


def test_reflection_in_seen_free_space_is_real() -> None:
    # x = 9.5 reflects to x = 0.5: in front of the wall at x = 2 in the same direction, where
    # the sensor's beams passed on their way to the wall (free space).
    d = _decide(np.array([[9.5, 0.05, 0.0]]))
    assert d.geometry.tolist() == [REAL]
    assert not d.phantom.any()


def test_reflection_hidden_far_behind_the_room_is_real() -> None:
    # x = 12 reflects to x = -2, 1 m behind the wall at x = -1 in its direction.
    d = _decide(np.array([[12.0, 0.0, 0.0]]))
    assert d.geometry.tolist() == [REAL]
    assert not d.phantom.any()


def test_near_miss_is_no_evidence() -> None:
    # x = 7.88 reflects to x = 2.12: 12 cm behind the wall ahead, beyond the landing tolerance
    # (0.1 m at this range) but within miss_factor of it: neither phantom nor real evidence.
    tol = float(landing_tolerance(np.array([2.12]), CFG, SENSOR)[0])
    assert tol < 0.12 < CFG.miss_factor * tol
    d = _decide(np.array([[7.88, 0.0, 0.0], [8.0, 0.3, 0.0]]))
    assert d.geometry.tolist() == [NONE, PHANTOM]


def test_unseen_points_follow_the_prior_of_the_decided_ones() -> None:
    # Reflected into a direction without any return (far up): no geometric evidence. Two of
    # the three decided points are phantoms -> prior > 0 -> the unseen point is a phantom.
    behind = np.array([[8.0, 0.0, 0.0], [8.0, 0.5, 0.5], [12.0, 0.0, 0.0], [8.0, 0.0, 9.0]])
    d = _decide(behind)
    assert d.geometry.tolist() == [PHANTOM, PHANTOM, REAL, NONE]
    assert d.phantom_share == pytest.approx(2 / 3)
    assert d.phantom.tolist() == [True, True, False, True]
    # Mostly real around it: the unseen point is real.
    behind = np.array([[12.0, 0.0, 0.0], [12.0, 0.3, 0.0], [8.0, 0.0, 0.0], [8.0, 0.0, 9.0]])
    assert _decide(behind).phantom.tolist() == [False, False, True, False]


def test_nothing_decided_falls_back_on_the_object_type() -> None:
    up = np.array([[8.0, 0.0, 9.0]])  # reflected where the sensor saw nothing
    assert _decide(up, kind=ObjectType.MIRROR).phantom.tolist() == [True]
    assert _decide(up, kind=ObjectType.GLASS).phantom.tolist() == [False]


def test_pulse_partner_decides_the_undecided_echo() -> None:
    # Behind a pane that lets most through (2 of the 3 decided points are real), an echo
    # without geometric evidence would be real; but the other echo of its pulse is real (the
    # transmitted part), so it is the reflected part: a phantom.
    behind = np.array([[12.0, 0.0, 0.0], [12.0, 0.3, 0.0], [8.0, 0.3, 0.0], [8.0, 0.0, 9.0]])
    paired = _decide(behind, pulse=np.array([7, 8, 9, 7]))
    assert paired.geometry.tolist() == [REAL, REAL, PHANTOM, NONE]
    assert paired.pulse[3] == PHANTOM
    assert paired.phantom.tolist() == [False, False, True, True]
    alone = _decide(behind, pulse=np.array([7, 8, 9, 10]))
    assert alone.phantom.tolist() == [False, False, True, False]


def test_two_echoes_behind_a_mirror_are_both_phantoms() -> None:
    # Behind a pane where everything decided is a phantom (a mirror), an echo whose partner
    # lands is no transmitted part: the partner's evidence weighs nothing, the prior decides.
    behind = np.array([[8.0, 0.0, 0.0], [8.0, 0.3, 0.0], [8.0, 0.0, 9.0]])
    d = _decide(behind, pulse=np.array([7, 8, 7]), kind=ObjectType.MIRROR)
    assert d.pulse[2] == REAL and d.phantom_share == 1.0
    assert d.phantom.tolist() == [True, True, True]


def test_pulse_evidence() -> None:
    geometry = np.array([1, 0, 1, -1, 1, 0], np.int8)
    assert pulse_evidence(np.array([4, 4, 7, 9, 9, 11]), geometry).tolist() == [0, -1, 0, -1, 1, 0]


def test_brighter_than_its_source_is_real_with_calibrated_intensities() -> None:
    # Both land on the wall (reflectivity 100 there); a phantom is 100 x R at most.
    behind = np.array([[8.0, 0.0, 0.0], [8.0, 0.3, 0.0], [12.0, 0.0, 0.0]])
    intensity = np.array([10.0, 250.0, 10.0])
    d = _decide(behind, intensity, sensor=CALIBRATED)
    assert d.intensity.tolist() == [0, REAL, 0]
    # Geometry (+2) and intensity (-2) cancel; the prior (2 of the 3 decided points are
    # phantoms) decides: still a phantom, but only just.
    assert d.score[1] < d.score[0]
    # Behind a mirror, raw amplitudes (Hokuyo) are not compared: the phantom and its source
    # are seen at other incidences, and a mirror returns its source nearly whole.
    assert _decide(behind, intensity, kind=ObjectType.MIRROR).intensity.tolist() == [0, 0, 0]


def test_behind_a_mirror_the_source_is_carried_to_the_phantoms_incidence() -> None:
    """A calibrated reflectivity is ρ cos θ. The wall x = -1 behind the sensor (reflectivity
    100) is seen at q = (-1, 0.9, 0) obliquely, cos θ = 1 / √1.81 = 0.743; the beam that
    makes the phantom at (11, 0.9, 0) comes from the sensor's image (10, 0, 0) and meets it
    at cos θ' = 11 / √121.81 = 0.997. So a mirror of R = 0.9 returns 0.81 × 100 × 1.341 =
    108.6 there: brighter than its source, and still a phantom; 250 is more than any
    phantom of it can be."""
    cos_direct, cos_image = 1 / np.sqrt(1.81), 11 / np.sqrt(121.81)
    phantom = 0.81 * 100.0 * cos_image / cos_direct
    assert phantom == pytest.approx(108.6, abs=0.05)
    behind = np.array([[11.0, 0.9, 0.0], [11.0, 0.9, 0.02]])
    d = _decide(behind, np.array([phantom, 250.0]), sensor=CALIBRATED, kind=ObjectType.MIRROR)
    assert d.geometry.tolist() == [PHANTOM, PHANTOM]
    assert d.intensity.tolist() == [0, REAL]
    # The wall x = 2 ahead at (2, 0.9, 0): cos θ = 2 / √4.81 = 0.912, cos θ' = 8 / √64.81 =
    # 0.994, so up to 109 × the source's 100.
    ahead = np.array([[8.0, 0.9, 0.0], [8.0, 0.9, 0.02]])
    d = _decide(ahead, np.array([105.0, 120.0]), sensor=CALIBRATED, kind=ObjectType.MIRROR)
    assert d.intensity.tolist() == [0, REAL]


def test_behind_a_mirror_a_source_seen_more_squarely_stays_the_bound() -> None:
    """A side wall y = 2 seen at q = (3, 2, 0): directly cos θ = 2 / √13 = 0.555, via the
    mirror x = 5 from the sensor's image (10, 0, 0) cos θ' = 2 / √53 = 0.275. Its phantom is
    dimmer than its source, but the bound stays the source (100): only brighter is real."""
    g = np.arange(-1.0, 4.0 + 1e-9, 0.02)
    xx, zz = np.meshgrid(g, np.arange(-1.0, 1.0 + 1e-9, 0.02))
    side = np.c_[xx.ravel(), np.full(xx.size, 2.0), zz.ravel()]
    room = np.vstack([ROOM, side])
    behind = np.array([[7.0, 2.0, 0.0], [7.0, 2.0, 0.02]])
    d = _decide(
        behind,
        np.array([90.0, 110.0]),
        sensor=CALIBRATED,
        kind=ObjectType.MIRROR,
        room=room,
        room_i=np.full(len(room), 100.0, np.float32),
    )
    assert d.geometry.tolist() == [PHANTOM, PHANTOM]
    assert d.intensity.tolist() == [0, REAL]


def test_behind_a_mirror_the_room_beside_it_is_real_though_it_lands() -> None:
    """Two points whose reflections land on the wall x = 2 (by hand: x = 8 reflects to 2);
    the second is inside the room, before the wall the mirror stands against (as the foot of
    the wall beside a leaning mirror is): no image, real."""
    behind = np.array([[8.0, 0.1, 0.0], [8.0, -0.2, 0.1]])
    beside = np.array([False, True])
    d = decide_behind(
        PLANE,
        ORIGIN,
        behind,
        np.full(2, 10.0, np.float32),
        np.arange(2),
        IcpTarget(ROOM, 0.01),
        SightLines(ROOM, ROOM_I, ORIGIN, SENSOR),
        CFG,
        SENSOR,
        ObjectType.MIRROR,
        beside=beside,
    )
    assert (d.landing_distance < 0.02).all()
    # It says nothing of the mirror's image (the prior is the first point's alone).
    assert d.geometry.tolist() == [PHANTOM, NONE] and d.phantom_share == 1.0
    assert d.phantom.tolist() == [True, False]


def test_behind_glass_a_landing_as_bright_as_its_source_is_real() -> None:
    """Raw amplitudes with the range taken out by the sensor's curve a / d² + b: the wall at
    x = 2 measures 100 at 2 m, i.e. 100 / (5270 / 4 + 2020) of a white target. A phantom via
    glass at the path length 8 m returns R² of that at most; a real wall behind the pane,
    (1 − R)² of its own."""
    behind = np.array([[8.0, 0.0, 0.0], [8.0, 0.3, 0.0]])
    white_at_2 = 5270 / 4 + 2020
    white_at_8 = 5270 / 64 + 2020
    same = 100 / white_at_2 * white_at_8  # as bright as the source, range taken out
    r = 0.3
    intensity = np.array([r**2 * same, (1 - r) ** 2 * same])
    d = _decide(behind, intensity)
    assert d.intensity.tolist() == [0, REAL]
    assert d.phantom.tolist() == [True, False]


def test_landing_tolerance_grows_with_range() -> None:
    tol = landing_tolerance(np.array([1.0, 10.0, 20.0]), CFG, SENSOR)
    step = np.deg2rad(SENSOR.line_step_deg)
    assert tol[0] == CFG.land_distance
    assert tol[1:] == pytest.approx([10 * step, 20 * step])


def test_lands_on_room() -> None:
    pts = np.array([[8.0, 0.0, 0.0], [12.0, 0.0, 0.0]])
    target = IcpTarget(ROOM, 0.01)
    assert glass_evidence.lands_on_room(PLANE, ORIGIN, pts, target, CFG, SENSOR).tolist() == [
        True,
        False,
    ]
    assert glass_evidence.lands_on_room(PLANE, ORIGIN, pts[:0], target, CFG, SENSOR).size == 0


def test_empty_behind_set() -> None:
    d = _decide(np.zeros((0, 3)))
    assert d.phantom.size == 0 and d.n_phantom == 0


def _side_wall(y: float, x: tuple[float, float], step: float = 0.02) -> np.ndarray:
    """A wall y = const from x[0] to x[1], z in [-1, 1]: perpendicular to the plane x = 5."""
    xx, zz = np.meshgrid(np.arange(x[0], x[1] + 1e-9, step), np.arange(-1.0, 1.0 + 1e-9, step))
    return np.c_[xx.ravel(), np.full(xx.size, y), zz.ravel()]


#: A corridor's side wall in front of the plane (y = 1.5, up to 0.1 m before it) and the
#: room's walls across it (x = 2 ahead, x = -1 behind the sensor).
CORRIDOR = np.vstack([ROOM, _side_wall(1.5, (0.0, 4.9))])
CORRIDOR_I = np.full(len(CORRIDOR), 100.0, np.float32)


def test_a_point_continuing_the_surface_it_mirrors_onto() -> None:
    # (7, 1.5, 0.2) lies on the side wall continued through the plane and mirrors onto it at
    # (3, 1.5, 0.2); (8, 0.1, 0) mirrors onto the wall x = 2, parallel to the plane: a real
    # surface there would lie 2 · 3 m off it.
    pts = np.array([[7.0, 1.5, 0.2], [8.0, 0.1, 0.0]])
    tol = np.full(2, 0.1)
    got = continues_surface(PLANE, pts, PLANE.reflect(pts), tol, CORRIDOR, CFG)
    assert got.tolist() == [True, False]
    # A surface tilted 20° from perpendicular to the plane: its mirror image is another
    # plane, 2 · 2 m · sin 20° = 1.4 m from the point 2 m behind the plane.
    a = np.deg2rad(20.0)
    tilted = _side_wall(0.0, (0.0, 4.0)) @ np.array(
        [[np.cos(a), np.sin(a), 0.0], [-np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]]
    )
    q = tilted[np.argmin(np.abs(tilted[:, 0] - 3.0) + np.abs(tilted[:, 2]))][None, :]
    assert not continues_surface(PLANE, PLANE.reflect(q), q, tol[:1], tilted, CFG)[0]
    # A single line of samples spans no plane: no normal, no continuation.
    line = np.c_[np.arange(0.0, 4.9, 0.02), np.full(245, 1.5), np.zeros(245)]
    assert not continues_surface(PLANE, pts[:1], PLANE.reflect(pts[:1]), tol[:1], line, CFG)[0]
    assert continues_surface(PLANE, pts[:0], pts[:0], tol[:0], CORRIDOR, CFG).size == 0
    # At the edge where the side wall meets a floor (z = -1), both perpendicular to the plane,
    # no plane fits; the room goes on from q straight to the plane, so the edge continues.
    xx, yy = np.meshgrid(np.arange(0.0, 4.9, 0.02), np.arange(-1.0, 1.5 + 1e-9, 0.02))
    floor = np.c_[xx.ravel(), yy.ravel(), np.full(xx.size, -1.0)]
    corner = np.vstack([CORRIDOR, floor])
    edge = np.array([[7.0, 1.5, -1.0]])
    q = PLANE.reflect(edge)
    near = IcpTarget(corner, 0.01).nearest_distance
    assert not continues_surface(PLANE, edge, q, tol[:1], corner, CFG)[0]
    assert continues_surface(PLANE, edge, q, tol[:1], corner, CFG, nearest=near)[0]
    # The wall parallel to the plane does not go on towards it.
    q = PLANE.reflect(pts[1:])
    assert not continues_surface(PLANE, pts[1:], q, tol[:1], corner, CFG, nearest=near)[0]


def test_behind_glass_a_landing_on_a_continuing_surface_counts_only_when_dim() -> None:
    """Behind glass across a corridor the real side wall behind it mirrors onto the side wall
    in front: it lands, and a phantom of that wall would lie in the same place. Only the
    brightness tells them: a reflection via glass returns at most R² ≤ 0.12 of its source, the
    wall seen through the pane (1 − R)² of its own. So the bright wall's landing is no
    evidence, the contradicted points make the prior and the wall stays real; a landing on
    the wall parallel to the plane, where no continuation can lie, still counts."""
    wall = np.array([[x, 1.5, z] for x in (6.0, 7.0, 8.0) for z in (-0.3, 0.0, 0.3)])
    seen_through = np.array([[9.5, 0.05, 0.0], [9.5, -0.1, 0.1]])  # reflected: seen free
    lands = np.array([[8.0, 0.1, 0.0]])  # reflected onto the wall x = 2
    behind = np.vstack([wall, seen_through, lands])
    # Raw amplitudes ρ · cos(incidence) · (a / d² + b). The walls in front measure 100; the
    # wall seen through clear glass (1 − R)² ≈ 0.85 of the same ρ at its own range and
    # incidence (on y = 1.5 the cosine is 1.5 / range); the phantom R² = 0.01 of its source.
    rng = np.linalg.norm(behind, axis=1)
    src = np.linalg.norm(PLANE.reflect(behind), axis=1)
    curve = lambda d: SENSOR.intensity_a / d**2 + SENSOR.intensity_b  # noqa: E731
    incidence = np.where(np.isclose(behind[:, 1], 1.5), src / rng, 1.0)
    same = 100.0 * curve(rng) / curve(src) * incidence
    intensity = same * np.r_[np.full(len(behind) - 1, 0.85), 0.01]
    # Brightness alone calls no landing real here (as the spinning lidar's profile sets it).
    cfg = CFG.model_copy(update={"glass_brighter_factor": 1.0})
    args = {"room": CORRIDOR, "room_i": CORRIDOR_I, "intensity": intensity, "cfg": cfg}
    # The old geometry: every point on the wall behind lands, the prior says phantom.
    old = _decide(behind, **args)  # type: ignore[arg-type]
    assert (old.geometry[: len(wall)] == PHANTOM).all()
    assert old.phantom[: len(wall)].all()
    d = _decide(behind, typed_test=True, **args)  # type: ignore[arg-type]
    assert d.geometry.tolist() == [NONE] * len(wall) + [REAL, REAL, PHANTOM]
    assert d.phantom_share == pytest.approx(1 / 3)
    assert d.phantom.tolist() == [False] * len(wall) + [False, False, True]
    # As dim as a reflection via glass makes it, a landing on the continuing wall is a
    # phantom on its own evidence; the prior stays that of the geometry alone. With no
    # source matched in its direction it is no evidence either way.
    dim = intensity * np.r_[np.full(len(wall), 0.05), np.ones(3)]
    d = _decide(behind, typed_test=True, **{**args, "intensity": dim})  # type: ignore[arg-type]
    assert (d.geometry[: len(wall)] == PHANTOM).all() and d.phantom[: len(wall)].all()
    assert d.phantom_share == pytest.approx(10 / 12)
    # A point without evidence (reflected where the sensor saw nothing) takes the prior: of
    # all landings (10 of 12 phantoms), or of the geometry alone (1 of 3), as configured.
    up = np.vstack([behind, [[8.0, 0.0, 9.0]]])
    up_args = {**args, "intensity": np.r_[dim, 10.0]}
    d = _decide(up, typed_test=True, **up_args)  # type: ignore[arg-type]
    assert d.geometry[-1] == NONE and d.phantom[-1]
    alone = cfg.model_copy(update={"prior_geometry_only": True})
    d = _decide(up, typed_test=True, **{**up_args, "cfg": alone})  # type: ignore[arg-type]
    assert d.geometry[-1] == NONE and not d.phantom[-1]
    far = CORRIDOR_I.copy()
    far[len(ROOM) :] = np.nan  # the side wall's returns carry no intensity
    d = _decide(behind, typed_test=True, **{**args, "room_i": far})  # type: ignore[arg-type]
    assert (d.geometry[: len(wall)] == NONE).all()
    # Without the continuation test the wall is a phantom again.
    off = cfg.model_copy(update={"continue_surfaces": False})
    d = _decide(behind, typed_test=True, **{**args, "cfg": off})  # type: ignore[arg-type]
    assert (d.geometry[: len(wall)] == PHANTOM).all() and d.phantom[: len(wall)].all()


def test_behind_glass_a_reflection_the_sensor_did_not_see_lands_on_the_walls_plane() -> None:
    """The wall x = -1 behind the sensor was measured only around a hole (|y|, |z| < 0.5,
    where furniture or the sensor's blind cone kept its beams off it): the reflection of
    (11, 0, 0) across the pane, (-1, 0, 0), lies in that hole, with no valid point near and
    no return in its direction, so the room's points give no evidence. The wall's plane,
    measured all around the place, does: it lands there, a phantom. A reflection beyond the
    wall's measured extent (-1, 0, 3) stays without evidence; and without the walls, so
    does the first."""
    g = np.arange(-1.0, 1.0 + 1e-9, 0.02)
    yy, zz = (a.ravel() for a in np.meshgrid(g, g))
    ring = np.c_[np.full(yy.size, -1.0), yy, zz][(np.abs(yy) >= 0.5) | (np.abs(zz) >= 0.5)]
    room = np.vstack([_wall(2.0), ring])
    room_i = np.full(len(room), 100.0, np.float32)
    walls = [Wall(Plane(np.array([1.0, 0.0, 0.0]), 1.0), ring, ring, ring, 0.05)]
    behind = np.array([[11.0, 0.0, 0.0], [11.0, 0.0, 3.0]])
    args = {"room": room, "room_i": room_i, "typed_test": True}
    d = _decide(behind, walls=walls, **args)  # type: ignore[arg-type]
    assert d.geometry.tolist() == [PHANTOM, NONE]
    assert _decide(behind, **args).geometry.tolist() == [NONE, NONE]  # type: ignore[arg-type]


def test_behind_glass_an_echo_known_by_its_pulse_alone_takes_the_prior_too() -> None:
    """Behind glass, the first point's reflection (2, 0, 9) lies where the sensor saw
    nothing (no geometric evidence); the other echo of its pulse is seen free (reflected to
    x = 0.5, before the wall at x = 2), so the pulse says it is the reflected part (+1).
    Of the five points decided by geometry one lands (reflected onto the wall x = 2) and
    four are seen free: the phantom share 0.2, its log-odds ln(0.25) = −1.39. The pulse's
    +1 and the prior: −0.39, real (on the pulse alone +1 would make it a phantom)."""
    behind = np.array(
        [
            [8.0, 0.0, 9.0],  # no geometric evidence
            [9.5, 0.05, 0.0],  # its pulse's other echo, seen free
            [9.5, -0.1, 0.1],
            [9.5, 0.2, -0.1],
            [9.5, -0.2, 0.2],
            [8.0, 0.1, 0.0],  # lands on the wall x = 2
        ]
    )
    pulse = np.array([0, 0, 1, 2, 3, 4])
    d = _decide(behind, pulse=pulse, typed_test=True)
    assert d.geometry.tolist() == [NONE, REAL, REAL, REAL, REAL, PHANTOM]
    assert d.pulse[0] == 1 and d.phantom_share == pytest.approx(0.2)
    assert d.score[0] == pytest.approx(1.0 + np.log(0.25))
    assert not d.phantom[0]


def test_behind_glass_the_type_tests_contradiction_decides() -> None:
    """Seen free and hidden behind a seen surface are real; behind a mirror the geometry
    stays that of the points' own sight lines."""
    behind = np.array([[9.5, 0.05, 0.0], [12.0, 0.0, 0.0], [8.0, 0.0, 0.0]])
    d = _decide(behind, typed_test=True)
    assert d.geometry.tolist() == [REAL, REAL, PHANTOM]
    m = _decide(behind, kind=ObjectType.MIRROR, typed_test=True)
    assert m.geometry.tolist() == _decide(behind, kind=ObjectType.MIRROR).geometry.tolist()


def _pulse_along(direction: np.ndarray, ranges: list[float]) -> np.ndarray:
    """The echoes of one pulse: points at these ranges along a direction from the sensor."""
    u = direction / np.linalg.norm(direction)
    return np.array([r * u for r in ranges])


def test_an_echo_alone_behind_a_pane_is_its_transmitted_part() -> None:
    # A tinted pane at x = 5 (R = 0.25: the reflected part returns R² = 0.06 of the pulse,
    # the transmitted part (1 − R)² = 0.56). Pulse 0 meets the pane (its echo at range 5),
    # goes on to a desk at range 7 (transmitted) and is reflected onto the wall at x = 2:
    # path 5 + 3 = 8, so a phantom at range 8 whose reflection lies on that wall. Pulse 1
    # has the pane's echo and one echo at range 8 only: behind the pane it is alone.
    u = np.array([1.0, 0.02, 0.0])
    xyz = np.vstack([_pulse_along(u, [5.0, 7.0, 8.0]), _pulse_along(u + [0, 0.05, 0], [5.0, 8.0])])
    pulse = np.array([0, 0, 0, 1, 1])
    behind = np.array([1, 2, 4])  # the desk, the phantom of pulse 0, the echo of pulse 1
    alone = alone_behind(PLANE, xyz, pulse, behind, 0.1)
    assert alone.tolist() == [False, False, True]
    # Both echoes at range 8 reflect onto the wall at x = 2 (by hand: 2·5 − 8·cos ≈ 2.0).
    q = PLANE.reflect(xyz[[2, 4]])
    assert np.allclose(q[:, 0], 2.0, atol=0.02)
    glass = decide_behind(
        PLANE,
        ORIGIN,
        xyz[behind],
        np.full(3, 10.0, np.float32),
        pulse[behind],
        IcpTarget(ROOM, 0.01),
        SightLines(ROOM, ROOM_I, ORIGIN, SENSOR),
        CFG,
        SENSOR,
        ObjectType.GLASS,
        alone=alone,
    )
    assert glass.geometry[1:].tolist() == [PHANTOM, PHANTOM]
    assert glass.transmitted.tolist() == [0, 0, REAL]
    # The phantom with the desk in its pulse stays a phantom; the lone echo, which lands as
    # well, is what the pane let through: real.
    assert glass.phantom[1:].tolist() == [True, False]


def test_alone_behind_a_mirror_is_no_evidence() -> None:
    # A mirror transmits nothing: its phantoms are alone behind it in their pulses.
    assert transmitted_evidence(ObjectType.MIRROR, np.array([True, True]), 2).tolist() == [0, 0]
    d = _decide(np.array([[8.0, 0.1, 0.0]]), kind=ObjectType.MIRROR)
    assert d.phantom.tolist() == [True]


def test_behind_glass_a_point_brighter_than_any_glass_reflection_is_real() -> None:
    # Two points at x = 8 that land on the wall at x = 2 (phantoms by geometry). Their range
    # is 8.0 and 8.006; a white target there returns 5270 / r² + 2020 ≈ 2102. The pane
    # reflects at most R² = 0.35² = 0.1225 of a white target's return: 0.2 of it cannot be a
    # phantom, 0.05 of it can. The wall is bright (0.9 of a white target at its range), so
    # neither is brighter than 0.35 of its source: only the bound tells the first.
    behind = np.array([[8.0, 0.1, 0.0], [8.0, -0.3, 0.1]])
    white = 5270.0 / np.sum(behind**2, axis=1) + 2020.0
    intensity = np.array([0.2, 0.05]) * white
    room_i = (0.9 * (5270.0 / np.sum(ROOM**2, axis=1) + 2020.0)).astype(np.float32)
    d = _decide(behind, intensity=intensity, room_i=room_i)
    assert d.geometry.tolist() == [PHANTOM, PHANTOM]
    assert d.intensity.tolist() == [REAL, 0]
    assert d.phantom.tolist() == [False, True]
    # A mirror reflects R² ≥ 0.64: as bright a point behind one stays a phantom; and a
    # calibrated reflectivity has no such bound.
    assert _decide(behind, intensity=intensity, room_i=room_i, kind=ObjectType.MIRROR).phantom.all()
    assert _decide(behind, intensity=intensity, room_i=room_i, sensor=CALIBRATED).phantom.all()


def _floor(z: float, x: tuple[float, float], step: float = 0.02) -> np.ndarray:
    """A level floor z = const from x[0] to x[1], y in [-1, 1]: perpendicular to x = 5."""
    xx, yy = np.meshgrid(np.arange(x[0], x[1] + 1e-9, step), np.arange(-1.0, 1.0 + 1e-9, step))
    return np.c_[xx.ravel(), yy.ravel(), np.full(xx.size, z)]


def test_behind_glass_the_ground_at_the_floors_height_is_real_where_its_pulses_end(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The sensor 1 m above a floor (z = -1) that runs up to the pane x = 5; outside, the
    ground goes on at the floor's height. A ground point (x, y, -1) behind the pane
    reflects to (10 - x, y, -1), on the floor: it lands and continues the floor, so where
    it lies says nothing, and it is as bright as 0.85 of its source, no reflection via
    glass (R² ≤ 0.12). Three points at (8, y, 0) reflect onto the wall x = 2 (dim
    phantoms), one at (9.5, 0.05, 0) into the free space before it: the prior, the
    phantom share 3 / 4, makes the ground phantoms. Each ground point's pulse met the pane
    first: an echo on x = 5 along the same ray, the ground point its last echo. Below the
    floor's level the world is solid: had no ground stood at the floor's height the
    transmitted part would have come back from farther. So the ground is real. Where most
    of its pulses go on farther (the ground lower, the points the floor's phantoms), or
    where the continued surface is a ceiling above the sensor (the sky beyond), it is not.
    The last point, (9.5, 0, -1), reflects to (0.5, 0, -1), where the sensor measured no
    floor (its blind cone below it): no landing, no evidence; it lies on the ground's plane,
    the last echo of its pulse: the same ground."""
    floor = _floor(-1.0, (-1.0, 4.9))
    blind = np.linalg.norm(floor[:, :2] - [0.5, 0.0], axis=1) < 0.4
    room = np.vstack([ROOM, floor[~blind]])
    room_i = np.full(len(room), 100.0, np.float32)
    ground = np.array([[x, y, -1.0] for x in (6.0, 6.5, 7.0, 7.5) for y in (-0.4, 0.0, 0.4)])
    phantoms = np.array([[8.0, y, 0.0] for y in (-0.3, 0.0, 0.3)])
    free = np.array([[9.5, 0.05, 0.0]])
    unseen = np.array([[9.5, 0.0, -1.0]])
    behind = np.vstack([ground, phantoms, free, unseen])
    n_g = len(ground)
    intensity = np.r_[np.full(n_g, 85.0), np.full(4, 5.0), 85.0]
    # The scan's echoes: the behind points, then each ground pulse's pane echo on x = 5.
    on_ground = np.r_[np.arange(n_g), len(behind) - 1]
    pane_echo = behind[on_ground] * (5.0 / behind[on_ground, :1])
    xyz = np.vstack([behind, pane_echo])
    pulse = np.r_[np.arange(len(behind)), on_ground]
    nearer = nearer_echo(xyz, ORIGIN, pulse)
    last = last_after_nearer(PLANE, xyz, nearer, np.arange(len(behind)), 0.1)
    assert last.tolist() == [True] * n_g + [False] * 4 + [True]
    # Brightness alone calls no landing real here (as the spinning lidar's profile sets it),
    # nor a continuing one (its own test, below).
    cfg = CFG.model_copy(update={"glass_brighter_factor": 1.0})
    monkeypatch.setattr(glass_evidence, "CONTINUE_BRIGHT_RATIO", 10.0)

    def decide(
        last: np.ndarray | None, pts: np.ndarray = behind, bright: np.ndarray = intensity
    ) -> BehindDecision:
        m = len(pts)
        return decide_behind(
            PLANE,
            ORIGIN,
            pts,
            bright.astype(np.float32),
            np.arange(m),
            IcpTarget(room, 0.01),
            SightLines(room, room_i, ORIGIN, CALIBRATED),
            cfg,
            CALIBRATED,
            ObjectType.GLASS,
            RoomSight.of(room, room_i, ORIGIN),
            CheckConfig(),
            last=last,
        )

    # Without the pulses: no evidence on the ground, the prior makes it phantoms.
    d = decide(None)
    assert d.geometry.tolist() == [NONE] * n_g + [PHANTOM] * 3 + [REAL, NONE]
    assert d.phantom_share == pytest.approx(0.75)
    assert d.phantom[:n_g].all() and d.phantom[-1]
    # Carried to its own incidence (cos θ_p / cos θ_q = |q| / |p| on a level floor) the
    # ground is 1.3-2.4 × its source, brighter than any phantom there (R² ≤ 0.12): the floor
    # continued, real by its brightness whatever its pulses. Unless half of the pane's
    # continuing landings are as dim as a reflection: then they are largely phantoms.
    monkeypatch.setattr(glass_evidence, "CONTINUE_BRIGHT_RATIO", 0.35)
    d = decide(None)
    assert (d.intensity[:n_g] == REAL).all() and not d.phantom[:n_g].any()
    half = intensity.copy()
    half[: n_g // 2] = 5.0
    d = decide(None, bright=half)
    assert (d.intensity[:n_g] == NONE).all() and d.phantom[:n_g].all()
    monkeypatch.setattr(glass_evidence, "CONTINUE_BRIGHT_RATIO", 10.0)
    d = decide(last)
    assert d.ground.tolist() == [REAL] * n_g + [NONE] * 4 + [REAL]
    assert d.phantom.tolist() == [False] * n_g + [True] * 3 + [False, False]
    assert d.phantom_share == pytest.approx(0.75)  # the ground is no geometric evidence
    # A ground darker than the floor: its echo as dim as a reflection via glass (0.05 of its
    # source), a phantom by its landing. Where the ground continues the floor the floor's
    # reflection and the ground are one echo, mostly the transmitted part: the ground.
    dark = intensity.copy()
    dark[0] = 5.0
    d = decide(last, bright=dark)
    assert d.geometry[0] == PHANTOM and d.phantom_share == pytest.approx(0.8)
    assert d.ground[0] == REAL and not d.phantom[0]
    # Most of the pulses onto the floor's continuation go on farther: no ground there.
    most_go_on = last.copy()
    most_go_on[: n_g // 2 + 1] = False
    d = decide(most_go_on)
    assert (d.ground == NONE).all() and d.phantom[:n_g].all() and d.phantom[-1]
    # A ceiling (z = +1) continued through the pane: the transmitted part may leave for the
    # sky, so its last echo says nothing.
    room = np.vstack([ROOM, _floor(1.0, (-1.0, 4.9))])
    room_i = np.full(len(room), 100.0, np.float32)
    up = behind * np.array([1.0, 1.0, -1.0])
    d = decide(last, up)
    assert (d.ground == NONE).all() and d.phantom[:n_g].all()
