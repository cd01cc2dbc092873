"""Further panes' pre-screen and the per-scan sharing of the decision behind a plane, against
answers computed by hand or by brute force."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from reflectfilter.config import BehindConfig, CheckConfig, SensorProfile
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.behind import (
    REAL,
    BehindDecision,
    SightLines,
    decide_behind,
)
from reflectfilter.prefilter.continuation import continues_surface, surface_normals
from reflectfilter.prefilter.decision import (
    SCREEN_POINTS,
    _Screen,
    screen_sample,
    share_margin,
)
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.prefilter.type_cues import RoomSight, reflect_and_look
from reflectfilter.spatial.geometry import Plane

RNG = np.random.default_rng(7)


def test_share_margin_is_hoeffdings_bound() -> None:
    # sqrt(ln(1 / 1e-4) / (2 · 512)) = sqrt(9.2103 / 1024) = 0.09484
    assert share_margin(512) == pytest.approx(0.09484, abs=1e-5)
    # sqrt(ln(100) / 200) = sqrt(4.6052 / 200) = 0.15174
    assert share_margin(100, risk=0.01) == pytest.approx(0.15174, abs=1e-5)
    assert share_margin(0) == float("inf")


def test_share_margin_bounds_the_chance_of_a_low_sample() -> None:
    """Drawn without replacement from 2000 points, half of them phantoms, 100 at a time: a
    share below 0.5 − margin must come up in at most ``risk`` of the draws."""
    population = np.arange(2000) < 1000
    risk = 0.05
    low = 0
    draws = 4000
    for _ in range(draws):
        share = population[RNG.choice(2000, 100, replace=False)].mean()
        low += share < 0.5 - share_margin(100, risk)
    assert low / draws <= risk


def test_screen_sample_is_bounded_and_free_of_the_points_order() -> None:
    xyz = RNG.normal(size=(5000, 3)) * 3.0
    intensity = RNG.uniform(0, 100, 5000).astype(np.float32)
    pick = screen_sample(xyz, intensity, 512)
    assert pick.size == 512 and np.unique(pick).size == 512
    assert (np.diff(pick) > 0).all()
    order = RNG.permutation(5000)
    again = order[screen_sample(xyz[order], intensity[order], 512)]
    assert sorted(again.tolist()) == pick.tolist()
    # Fewer points than the sample: all of them.
    assert screen_sample(xyz[:100], intensity[:100], 512).tolist() == list(range(100))


def test_screen_sample_draws_evenly() -> None:
    """A quarter of the points on one side: about a quarter of the sample (the binomial
    standard error at 512 is 0.019; 0.06 is three of it)."""
    xyz = RNG.uniform(0.0, 4.0, size=(40000, 3))
    pick = screen_sample(xyz, np.ones(40000, np.float32), 512)
    assert abs(float(np.mean(xyz[pick, 0] < 1.0)) - 0.25) < 0.06
    # A regular grid (bits that differ little between points) too.
    g = np.arange(40) * 0.05
    grid = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T
    pick = screen_sample(grid, np.ones(len(grid), np.float32), 512)
    assert abs(float(np.mean(grid[pick, 2] < 0.5)) - 0.25) < 0.06


def _fake_rule(xyz: np.ndarray, phantom: np.ndarray, decided: np.ndarray) -> Any:
    """A rule whose decision of any points is the given truth per point (phantom or not,
    decided or not), as the real one decides each point on its own evidence."""

    def decision(rect: object, behind: np.ndarray, kind: ObjectType) -> BehindDecision:
        geometry = np.where(decided[behind], np.where(phantom[behind], 1, -1), 0).astype(np.int8)
        dec = geometry != 0
        share = float(np.mean(geometry[dec] > 0)) if dec.any() else 0.5
        z = np.zeros(behind.size)
        zi = np.zeros(behind.size, np.int8)
        return BehindDecision(geometry > 0, z, z, geometry, zi, zi, share)

    from reflectfilter.prefilter.decision import PerPointRule

    scan = SimpleNamespace(xyz=xyz, intensity=np.ones(len(xyz), np.float32))
    rule = SimpleNamespace(cands=SimpleNamespace(scan=scan), decision=decision)
    # The real rule's test of a surface seen through a pane, on this rule's decisions.
    rule.seen_through = lambda rect, obj: PerPointRule.seen_through(rule, rect, obj)  # type: ignore[arg-type]
    return rule


@pytest.mark.parametrize(
    ("share", "dropped"),
    [(0.0, True), (0.2, True), (0.3, True), (0.45, False), (0.5, False), (0.9, False)],
)
def test_screen_drops_only_candidates_clearly_below_one_half(share: float, dropped: bool) -> None:
    """4000 points behind, all decided, a given share of phantoms (which ones drawn at
    random): the margin at 512 decided points is 0.095, so 0.3 is dropped and 0.45 is not."""
    n = 4000
    xyz = RNG.normal(size=(n, 3))
    phantom = np.zeros(n, np.bool_)
    phantom[RNG.choice(n, int(share * n), replace=False)] = True
    screen = _Screen(_fake_rule(xyz, phantom, np.ones(n, np.bool_)), object(), np.arange(n))
    assert screen.real_as(ObjectType.GLASS) is dropped
    assert screen.real_as(ObjectType.MIRROR) is dropped


def test_screen_keeps_candidates_with_few_points_or_little_evidence() -> None:
    n = 4000
    xyz = RNG.normal(size=(n, 3))
    real = np.zeros(n, np.bool_)
    # No more points than the sample: decided in full, never screened.
    small = _Screen(_fake_rule(xyz, real, np.ones(n, np.bool_)), object(), np.arange(SCREEN_POINTS))
    assert not small.real_as(ObjectType.GLASS)
    # All real, but only ~1 % decided (5 of the sample): the margin (0.48) is too wide.
    decided = np.zeros(n, np.bool_)
    decided[RNG.choice(n, 40, replace=False)] = True
    sparse = _Screen(_fake_rule(xyz, real, decided), object(), np.arange(n))
    assert not sparse.real_as(ObjectType.GLASS)


def test_sight_lines_look_against_brute_force() -> None:
    """The returns in a direction, from the grid shared by every call: as the k nearest
    directions within the radius found by comparing every pair."""
    origin = np.array([0.5, -0.2, 0.1])
    xyz = origin + RNG.normal(size=(3000, 3)) * RNG.uniform(1.0, 8.0, size=(3000, 1))
    intensity = RNG.uniform(1, 50, 3000).astype(np.float32)
    sensor = SensorProfile()
    sight = SightLines(xyz, intensity, origin, sensor)
    queries = origin + RNG.normal(size=(200, 3)) * 4.0
    spacings, k = 40.0, 5
    radius = spacings * sensor.beam_step
    rays = xyz - origin
    dirs = rays / np.linalg.norm(rays, axis=1)[:, None]
    for _ in range(2):  # the second call reuses the grid
        rng, ranges, bright = sight.look(queries, spacings, k)
        for i, q in enumerate(queries):
            d = (q - origin) / np.linalg.norm(q - origin)
            chord = np.linalg.norm(dirs - d, axis=1)
            near = np.argsort(chord, kind="stable")[:k]
            near = near[chord[near] < radius]
            assert rng[i] == pytest.approx(np.linalg.norm(q - origin))
            want_r = np.linalg.norm(rays[near], axis=1)
            np.testing.assert_allclose(ranges[i, : near.size], want_r)
            np.testing.assert_allclose(bright[i, : near.size], intensity[near])
            assert np.isnan(ranges[i, near.size :]).all()


def test_behind_glass_the_intensity_cue_falls_on_the_landing_points() -> None:
    """Glass x = 5, a wall x = 2 (raw amplitude 100 at 2 m) in front: points at x = 8 land on
    it, those at z = 3 land nowhere. Of the landing ones, the one as bright as (1 − R)² of its
    source (range taken out) is real by its brightness, the one as dim as R² is not; the
    points that land nowhere carry no brightness cue, whatever their brightness."""
    plane = Plane(np.array([-1.0, 0.0, 0.0]), 5.0)
    g = np.arange(-1.0, 1.0 + 1e-9, 0.02)
    yy, zz = np.meshgrid(g, g)
    room = np.c_[np.full(yy.size, 2.0), yy.ravel(), zz.ravel()]
    room_i = np.full(len(room), 100.0, np.float32)
    sensor = SensorProfile()
    white_at_2 = 5270 / 4 + 2020
    white_at_8 = 5270 / 64 + 2020
    same = 100 / white_at_2 * white_at_8
    r = 0.3
    behind = np.array([[8.0, 0.0, 3.0], [8.0, 0.3, 0.0], [8.0, 0.0, 0.0], [8.0, 0.2, 3.0]])
    intensity = np.array([same, (1 - r) ** 2 * same, r**2 * same, same], np.float32)
    origin = np.zeros(3)
    d = decide_behind(
        plane,
        origin,
        behind,
        intensity,
        np.arange(4),
        IcpTarget(room, 0.01),
        SightLines(room, room_i, origin, sensor),
        BehindConfig(),
        sensor,
        ObjectType.GLASS,
        RoomSight.of(room, room_i, origin),
        CheckConfig(),
    )
    assert d.geometry.tolist()[1:3] == [1, 1]
    assert d.intensity.tolist() == [0, REAL, 0, 0]
    assert d.phantom.tolist()[1:3] == [False, True]


def test_distances_asked_already_are_not_asked_again() -> None:
    """Room points at x = 0 and x = 1 on the axis, a plane at x = 2: the points behind it at
    x = 3.7 and x = 4 reflect onto x = 0.3 and x = 0, 0.3 and 0 from the room. Given those
    distances, the reflection test asks the room nothing and decides as it does asking."""
    room = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    target = IcpTarget(room, 0.001)
    plane = Plane(np.array([-1.0, 0.0, 0.0]), 2.0)  # x = 2, facing the sensor at x < 2
    behind = np.array([[3.7, 0, 0], [4.0, 0, 0]])
    origin = np.array([-1.0, 0.0, 0.0])
    sight = RoomSight.of(room, np.ones(2, np.float32), origin)
    cfg, sensor = CheckConfig(), SensorProfile()
    asked = reflect_and_look(plane, behind, sight, target.nearest_distance, cfg, sensor)
    calls: list[int] = []

    def counted(points: np.ndarray, upper: Any = None) -> np.ndarray:
        calls.append(len(points))
        return target.nearest_distance(points, upper)

    known = np.array([0.3, 0.0])
    given = reflect_and_look(plane, behind, sight, counted, cfg, sensor, known)
    assert calls == []
    np.testing.assert_allclose(asked.q, [[0.3, 0, 0], [0.0, 0, 0]], atol=1e-12)
    assert asked.lands.tolist() == given.lands.tolist() == [False, True]
    assert asked.free.tolist() == given.free.tolist()
    assert asked.hidden.tolist() == given.hidden.tolist()


def test_continuing_surface_asks_the_room_only_where_the_fit_does_not_settle_it() -> None:
    """Glass x = 5; in front, a side wall y = 1.5 and a floor z = -1 (both perpendicular to
    it) and a wall x = 2 parallel to it. (7, 1.5, 0.2) continues the side wall (a plane fits
    at its reflection); (7, 1.5, -1) lies on the edge where no plane fits, but the room goes
    on from its reflection straight to the plane; (8, 0.1, 0.5) mirrors onto the parallel
    wall, 2 · 3 m off any continuation. The room is asked about the samples towards the
    plane of the last two only (4 each)."""
    plane = Plane(np.array([-1.0, 0.0, 0.0]), 5.0)
    g = np.arange(-1.0, 1.0 + 1e-9, 0.02)
    yy, zz = np.meshgrid(g, g)
    ahead = np.c_[np.full(yy.size, 2.0), yy.ravel(), zz.ravel()]
    xx, zz = np.meshgrid(np.arange(0.0, 4.9 + 1e-9, 0.02), g)
    side = np.c_[xx.ravel(), np.full(xx.size, 1.5), zz.ravel()]
    xx, yy = np.meshgrid(np.arange(0.0, 4.9, 0.02), np.arange(-1.0, 1.5 + 1e-9, 0.02))
    floor = np.c_[xx.ravel(), yy.ravel(), np.full(xx.size, -1.0)]
    room = np.vstack([ahead, side, floor])
    pts = np.array([[7.0, 1.5, 0.2], [7.0, 1.5, -1.0], [8.0, 0.1, 0.5]])
    target = IcpTarget(room, 0.01)
    asked: list[int] = []

    def nearest(points: np.ndarray, upper: np.ndarray) -> np.ndarray:
        asked.append(len(points))
        return target.nearest_distance(points, upper)

    cfg = BehindConfig()
    q = plane.reflect(pts)
    got = continues_surface(plane, pts, q, np.full(3, 0.1), room, cfg, nearest=nearest)
    assert got.tolist() == [True, True, False]
    assert asked == [2 * cfg.continue_samples]


def test_surface_normals_with_mixed_radii_against_brute_force() -> None:
    """A floor z = 0 and a wall x = 2; queries near and far with radii from 0.1 to 1.5 m
    (asked in bands): each normal as fitted to its own nearest room points within its own
    radius, found by comparing every pair."""
    g = np.arange(0.0, 4.0, 0.05)
    xx, yy = np.meshgrid(g, g)
    floor = np.c_[xx.ravel(), yy.ravel(), np.zeros(xx.size)]
    zz, yy = np.meshgrid(np.arange(0.05, 1.0, 0.05), g)
    wall = np.c_[np.full(zz.size, 2.0), yy.ravel(), zz.ravel()]
    room = np.vstack([floor, wall]) + RNG.normal(scale=0.003, size=(len(floor) + len(wall), 3))
    q = np.c_[RNG.uniform(0.2, 3.8, 60), RNG.uniform(0.2, 3.8, 60), np.zeros(60)]
    radius = np.geomspace(0.1, 1.5, 60)
    min_points = 6
    normal, planar = surface_normals(q, radius, room, min_points)
    for i in range(60):
        d = np.linalg.norm(room - q[i], axis=1)
        near = np.argsort(d, kind="stable")[: 4 * min_points]
        near = near[d[near] <= radius[i]]
        pts = room[near] - room[near].mean(axis=0)
        w, v = np.linalg.eigh(pts.T @ pts)
        assert planar[i] == (near.size >= min_points and w[0] < 0.2 * w[1])
        assert abs(normal[i] @ v[:, 0]) == pytest.approx(1.0, abs=1e-6)


def _object(k: int, x: float, half: tuple[float, float], surface: Any, behind: Any) -> Any:
    from reflectfilter.prefilter.objects import DetectedObject
    from reflectfilter.spatial.geometry import Rectangle

    plane = Plane(np.array([-1.0, 0.0, 0.0]), x)  # x = const, facing the sensor at 0
    axes = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    rect = Rectangle(plane, np.array([x, 0.0, 0.0]), axes, np.array(half))
    return DetectedObject(k, ObjectType.GLASS, rect, None, surface, behind)  # type: ignore[arg-type]


def test_a_wall_seen_through_a_tinted_pane_is_merged_into_the_pane() -> None:
    """The sensor at 0, a pane x = 5 (4 × 3 m), the wall beyond it at x = 9 found as an object
    of its own with the pane's phantoms 2 m behind it (x = 11: the wall at x = -1 reflected
    across x = 5). The wall's echoes at |y|, |z| <= 0.8 cross x = 5 at 5/9 of that, inside
    the pane: the wall is seen through the pane and its points are decided as the pane's."""
    from reflectfilter.config import Config
    from reflectfilter.prefilter.decision import PerPointRule

    g = np.arange(-0.8, 0.81, 0.2)
    yy, zz = (a.ravel() for a in np.meshgrid(g, g))
    wall = np.c_[np.full(yy.size, 9.0), yy, zz]
    phantoms = np.c_[np.full(yy.size, 11.0), yy, zz]
    desk = np.array([[7.0, 0.5, -0.5]])  # a real point behind the pane, the pane's own
    xyz = np.vstack([desk, wall, phantoms])
    n_wall = len(wall)
    wall_idx = 1 + np.arange(n_wall)
    phantom_idx = 1 + n_wall + np.arange(n_wall)
    truth = np.zeros(len(xyz), np.bool_)
    truth[phantom_idx] = True  # what the phantoms are, reflected across the pane
    rule = _fake_rule(xyz, truth, np.ones(len(xyz), np.bool_))
    rule.cands.scan.origin = np.zeros(3)
    rule.cfg = Config()
    pane = _object(0, 5.0, (2.0, 1.5), np.zeros(0, np.intp), np.array([0]))
    seen = _object(1, 9.0, (1.0, 1.0), wall_idx, phantom_idx)
    found = [seen, pane]
    PerPointRule.merge_seen_through(rule, found)
    assert len(found) == 1 and found[0].id == 0
    assert found[0].rectangle is pane.rectangle
    assert found[0].behind.tolist() == list(range(len(xyz)))
    assert found[0].phantom is not None
    assert found[0].phantom.tolist() == truth.tolist()


def test_a_pane_seen_through_a_plane_with_the_room_behind_it_stays() -> None:
    """As above, but behind the second object lies what is real (a second pane with the
    room beyond), or its echoes are seen mostly beside the first (at y = 3.2 ... 4.8 they
    cross x = 5 at 5/9 of that, 1.8 ... 2.7: only the three columns up to y = 3.6 within the
    pane's half width of 2 m, a third): nothing is merged."""
    from reflectfilter.config import Config
    from reflectfilter.prefilter.decision import PerPointRule

    g = np.arange(-0.8, 0.81, 0.2)
    yy, zz = (a.ravel() for a in np.meshgrid(g, g))
    for shift, phantom in ((0.0, False), (4.0, True)):
        wall = np.c_[np.full(yy.size, 9.0), yy + shift, zz]
        beyond = np.c_[np.full(yy.size, 11.0), yy + shift, zz]
        xyz = np.vstack([wall, beyond])
        truth = np.zeros(len(xyz), np.bool_)
        truth[len(wall) :] = phantom
        rule = _fake_rule(xyz, truth, np.ones(len(xyz), np.bool_))
        rule.cands.scan.origin = np.zeros(3)
        rule.cfg = Config()
        pane = _object(0, 5.0, (2.0, 1.5), np.zeros(0, np.intp), np.zeros(0, np.intp))
        other = _object(1, 9.0, (1.0, 1.0), np.arange(len(wall)), len(wall) + np.arange(len(wall)))
        found = [pane, other]
        PerPointRule.merge_seen_through(rule, found)
        assert [o.id for o in found] == [0, 1]
        assert found[1] is other


def test_a_pane_transmits_to_a_real_surface_seen_through_it_not_to_an_image() -> None:
    """The pane x = 5 (4 × 3 m) and an object at x = 9 behind it with points 2 m behind that
    object which are the pane's phantoms. If the object's own echoes are real (the wall the
    pane lets through), the pane transmits to it; if they are phantoms too (the image of a
    wall in a mirror, found as an object of its own), it is an image and nothing transmits."""
    from reflectfilter.config import Config
    from reflectfilter.prefilter.decision import PerPointRule

    g = np.arange(-0.8, 0.81, 0.2)
    yy, zz = (a.ravel() for a in np.meshgrid(g, g))
    wall = np.c_[np.full(yy.size, 9.0), yy, zz]
    phantoms = np.c_[np.full(yy.size, 11.0), yy, zz]
    xyz = np.vstack([wall, phantoms])
    wall_idx, phantom_idx = np.arange(yy.size), yy.size + np.arange(yy.size)
    pane = _object(0, 5.0, (2.0, 1.5), np.zeros(0, np.intp), np.zeros(0, np.intp))
    seen = _object(1, 9.0, (1.0, 1.0), wall_idx, phantom_idx)
    for wall_is_image, transmits in ((False, True), (True, False)):
        truth = np.zeros(len(xyz), np.bool_)
        truth[phantom_idx] = True
        truth[wall_idx] = wall_is_image
        rule = _fake_rule(xyz, truth, np.ones(len(xyz), np.bool_))
        rule.cands.scan.origin = np.zeros(3)
        rule.cfg = Config()
        assert PerPointRule.seen_through(rule, pane.rectangle, seen)
        assert PerPointRule.transmits_to(rule, pane.rectangle, seen) is transmits


class _LandsOnWall:
    """A rule whose landing test is geometry by hand: a point lands when its reflection
    across the plane lies on the room's wall x = -1 (|y|, |z| <= 1)."""

    @staticmethod
    def explained(plane: Plane, pts: np.ndarray) -> np.ndarray:
        q = plane.reflect(pts)
        on: np.ndarray = (np.abs(q[:, 0] + 1.0) < 0.05) & (np.abs(q[:, 1:]) <= 1.0).all(axis=1)
        return on


def test_a_room_plane_is_the_pane_only_where_the_points_behind_are_its_images() -> None:
    """The room's wall at x = -1. Seen through a tinted pane x = 5, the wall beyond at x = 9
    has the pane's phantoms behind it at x = 11 (reflected across x = 5 they fall on the
    wall; across x = 9, at x = 7, on nothing): the room plane x = 5 is the pane. A pane found
    on its own echoes at x = 9 has its own phantoms at x = 19 (across x = 9: the wall);
    a room plane 0.8 m before it, x = 8.2, puts them at x = -2.6: not the pane."""
    from reflectfilter.prefilter.separate import _explains_more

    g = np.arange(-0.8, 0.81, 0.2)
    yy, zz = (a.ravel() for a in np.meshgrid(g, g))
    rule: Any = _LandsOnWall()
    for x_behind, x_room, expected in ((11.0, 5.0, True), (19.0, 8.2, False)):
        behind = np.c_[np.full(yy.size, x_behind), yy, zz]
        wall = np.c_[np.full(yy.size, 9.0), yy, zz]
        xyz = np.vstack([wall, behind])
        seen = _object(1, 9.0, (1.0, 1.0), np.arange(yy.size), yy.size + np.arange(yy.size))
        room_plane = Plane(np.array([-1.0, 0.0, 0.0]), x_room)
        assert _explains_more(room_plane, [seen], xyz, rule) is expected
