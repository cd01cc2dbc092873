"""The type decision on scans whose truth is computed from geometry, not by the pipeline.

Two scenes built here and in tests/analytic.py from ray–plane intersections: a mirror on the
wall of a box room (every point behind it is a phantom whose source is a wall of the room),
and a clear pane across a corridor whose walls, floor and ceiling continue behind it (every
point behind it is real; those on the continuing walls reflect onto the walls in front, by
symmetry, but the end wall reflects to a place in front of the pane where the sensor saw
through to the back wall).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from reflectfilter import Config, Label, Pose, PreFilter
from reflectfilter.config import CheckConfig, SensorProfile, VoteMode
from reflectfilter.labels import ObjectType, Vote
from reflectfilter.prefilter.checks import (
    BrightnessResult,
    CheckResult,
    GeometryResult,
    analyze_object_type,
    check_weights,
    mean_intensity_factor,
    reflection_checks,
    surface_echo_reading,
    vote,
)
from reflectfilter.prefilter.cue_geometry import wall_plane
from reflectfilter.prefilter.extent import refine_mirror_plane
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.prefilter.type_cues import (
    RoomSight,
    reflect_and_look,
    reflection_geometry,
    registered_plane,
)
from reflectfilter.prefilter.type_cues import tested_geometry as geometry_of
from reflectfilter.prefilter.walls import Wall, room_walls
from reflectfilter.spatial.geometry import Plane, Rectangle, unit_rows
from reflectfilter.spatial.outline import even_sample

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import analytic

F64 = analytic.F64

#: The corridor: x from the back wall to the end wall, 2 m wide, 2.4 m high.
CORRIDOR_LO, CORRIDOR_HI = np.array([-3.0, -1.0, 0.0]), np.array([7.0, 1.0, 2.4])
PANE_X = 2.5


def _box_hit(lo: F64, hi: F64, origin: F64, dirs: F64) -> tuple[F64, F64]:
    """Distance from ``origin`` inside the box to its faces along each ray, and the Lambert
    factor ρ·cos θ of the face met (ρ 0.6 on every face)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dirs < 0, (lo - origin) / dirs, (hi - origin) / dirs)
    t = np.where(dirs == 0, np.inf, t)
    axis = np.argmin(t, axis=1)
    rows = np.arange(dirs.shape[0])
    return t[rows, axis], 0.6 * np.abs(dirs[rows, axis])


def corridor_pane_scene(seed: int = 0, lobe_deg: float = 4.0) -> analytic.AnalyticScan:
    """A clear pane filling the corridor's section at x = PANE_X, the sensor 2.5 m before it.

    Beams through the pane go on to the corridor behind it and return (1 − R)² of their
    intensity (R = 0.077, the pane's two surfaces); the pane returns an echo of its own only
    within ``lobe_deg`` of its normal. Its reflection is too weak to be detected.
    """
    pose = analytic.yaw_pose((0.0, 0.2, 1.0), 8.0)
    rng = np.random.default_rng(seed)
    dirs_s, beam = analytic.grid((-180.0, 178.5), (-30.0, 90.0))
    dirs = dirs_s @ pose.rotation_matrix().T
    o = pose.translation
    pane = analytic.Rect(
        np.array([PANE_X, 0.0, 1.2]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), 1.0, 1.2
    )
    n = dirs.shape[0]
    wall_t, wall_f = _box_hit(CORRIDOR_LO, CORRIDOR_HI, o, dirs)
    tp, through = pane.hit(o, dirs)
    through &= tp < wall_t
    seen = through & (np.abs(dirs @ pane.normal) >= np.cos(np.deg2rad(lobe_deg)))
    loss = np.where(through, (1.0 - analytic.PANE_R) ** 2, 1.0)
    noise = rng.normal(1.0, 0.03, n)
    inten = loss * wall_f * analytic.curve(wall_t) * noise
    zeros = np.zeros((n, 3))
    echoes = [
        (seen, tp, rng.uniform(150.0, 600.0, n), Label.GLASS_SURFACE, zeros),
        (~through, wall_t, inten, Label.VALID, zeros),
        (through, wall_t, inten, Label.BEHIND_GLASS, zeros),
    ]
    return analytic._assemble(pose, dirs, beam, echoes, pane)


def _truth_checks(
    scene: analytic.AnalyticScan, behind_label: int, brightness_raw: bool = False
) -> tuple[CheckResult, CheckResult]:
    """The two reflection tests on the true plane, the true points behind it and the true
    room: no detection involved."""
    plane = Plane(scene.rect.normal, -float(scene.rect.normal @ scene.rect.centre)).facing(
        scene.scan.origin
    )
    room = scene.label == Label.VALID
    target = IcpTarget(scene.scan.xyz, 0.05, room, 0.5)
    corners = scene.rect.corners()
    rect = Rectangle.from_points(plane, corners)
    behind = np.flatnonzero(scene.label == behind_label)
    cfg = Config().updated(checks={"brightness_raw": brightness_raw})
    return reflection_checks(scene.scan, rect, behind, target, cfg)


def test_corridor_scene_is_what_it_claims() -> None:
    """Behind the pane the walls continue (they mirror onto the walls in front) and the end
    wall mirrors to a place between the sensor and the back wall, which the sensor saw."""
    scene = corridor_pane_scene()
    behind = scene.scan.xyz[scene.label == Label.BEHIND_GLASS]
    assert behind.shape[0] > 2000
    assert (behind[:, 0] > PANE_X).all()
    mirrored = 2 * PANE_X - behind[:, 0]
    end_wall = np.isclose(behind[:, 0], CORRIDOR_HI[0], atol=0.01)
    assert end_wall.mean() > 0.05
    # In front of the back wall, where the sensor saw through to it.
    assert (mirrored[end_wall] > CORRIDOR_LO[0]).all()
    on_walls = ~end_wall
    assert (mirrored[on_walls] > CORRIDOR_LO[0]).all()  # inside the corridor


def test_reflection_tests_on_the_true_mirror() -> None:
    geo, bright = _truth_checks(analytic.mirror_scene(), Label.MIRRORED, brightness_raw=True)
    # Every reflected phantom is a wall point of the room: nothing contradicts it.
    assert geo.vote is Vote.MIRROR and geo.value is not None and geo.value < 0.05
    assert geo.lands > 0.8  # type: ignore[attr-defined]
    # A phantom of a mirror is as bright as its source (ranges taken out), not R² ≤ 0.12:
    # few are dim, and being bright is no vote (real points behind glass are bright too).
    assert bright.vote is Vote.ABSTAIN and bright.value is not None and bright.value < 0.2


def test_reflection_tests_on_the_true_corridor_pane() -> None:
    scene = corridor_pane_scene()
    geo, _ = _truth_checks(scene, Label.BEHIND_GLASS)
    behind = scene.scan.xyz[scene.label == Label.BEHIND_GLASS]
    end_share = np.isclose(behind[:, 0], CORRIDOR_HI[0], atol=0.01).mean()
    # The end wall's reflection lies where the sensor saw free space: contradicted, about
    # the end wall's share of the points behind.
    assert geo.vote is Vote.GLASS and geo.value is not None
    assert geo.value > 0.5 * end_share


def test_free_space_contradicts_a_reflection() -> None:
    """A point whose reflection lies where the sensor measured returns farther: seen free."""
    origin = np.zeros(3)
    plane = Plane(np.array([-1.0, 0.0, 0.0]), 2.0)  # x = 2, the sensor in front
    # The sensor saw a wall at x = -4 behind itself; a point at x = 5 reflects to x = -1.
    ys = np.linspace(-0.5, 0.5, 41)
    zs = np.linspace(-0.5, 0.5, 41)
    wall = np.array([[-4.0, y, z] for y in ys for z in zs])
    sight = RoomSight.of(wall, np.ones(len(wall), np.float32), origin)
    target = IcpTarget(wall, 0.02)
    behind = np.array([[5.0, 0.1, 0.0], [10.0, 0.1, 0.0]])  # reflected: x = -1 and x = -6
    cfg, sensor = CheckConfig(), SensorProfile()
    r = reflect_and_look(plane, behind, sight, target.nearest_distance, cfg, sensor)
    assert r.free.tolist() == [True, False]
    assert r.hidden.tolist() == [False, True]
    assert reflection_geometry(r).contradicted == 1.0


def test_the_mirror_on_a_wall_is_typed_mirror() -> None:
    scene = analytic.mirror_scene()
    res = PreFilter().process(scene.scan)
    assert [o.type for o in res.objects] == [ObjectType.MIRROR]
    assert res.objects[0].checks.reflection_geometry.vote is Vote.MIRROR
    # The registration has no say in the type (weight 0) but measures the mirror: the
    # phantoms, reflected across the fitted plane, snap onto the walls they image.
    t = res.objects[0].checks.transformation
    assert t.value is not None and t.converged and t.fitness > 0.8


def test_the_corridor_pane_is_typed_glass() -> None:
    scene = corridor_pane_scene()
    res = PreFilter().process(scene.scan)
    assert res.objects
    assert all(o.type is ObjectType.GLASS for o in res.objects), [o.type for o in res.objects]
    assert all(o.checks.reflection_geometry.vote is Vote.GLASS for o in res.objects)
    # Of glass, with a weight of 0, the registration is not run (it would measure nothing:
    # what lies behind is real). Under the paper's rule it votes, so it runs.
    assert all(o.checks.transformation.value is None for o in res.objects)
    assert all(o.checks.transformation.vote is Vote.ABSTAIN for o in res.objects)
    paper = PreFilter(Config().updated(checks={"vote": "majority"})).process(scene.scan)
    assert paper.objects
    assert all(o.checks.transformation.value is not None for o in paper.objects)


def test_the_paper_rule_counts_its_three_checks_only() -> None:
    """``checks.vote: majority`` is the paper's vote: the two reflection tests do not count."""
    m, g = CheckResult(1.0, Vote.MIRROR, 1.0), CheckResult(1.0, Vote.GLASS, 1.0)
    paper = CheckConfig(vote=VoteMode.MAJORITY)
    assert check_weights(paper) == (1.0, 1.0, 1.0, 0.0, 0.0)
    assert vote([g, m, g, m, m], VoteMode.MAJORITY, check_weights(paper)) is ObjectType.GLASS
    # The weighted vote counts them, with their weights.
    ours = CheckConfig()
    assert vote([g, m, g, m, m], VoteMode.WEIGHTED, check_weights(ours)) is ObjectType.MIRROR


def test_the_mirror_seen_from_a_pose_off_the_room_axes() -> None:
    pose = Pose(np.array([-0.5, -0.6, 1.1]), np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)]))
    scene = analytic.mirror_scene(pose)
    res = PreFilter().process(scene.scan)
    assert [o.type for o in res.objects] == [ObjectType.MIRROR]


def _wall(x: float, y: tuple[float, float], z: tuple[float, float], step: float) -> F64:
    ys, zs = np.arange(y[0], y[1], step), np.arange(z[0], z[1], step)
    out: F64 = np.array([[x, a, b] for a in ys for b in zs])
    return out


def test_hidden_counts_only_where_the_ray_from_the_plane_crosses_a_seen_surface() -> None:
    """A place hidden from the sensor by a box right before it is no contradiction (the
    mirror sees past the box); one beyond a wall that the ray from the plane must cross is."""
    origin = np.zeros(3)
    cfg, sensor = CheckConfig(), SensorProfile()
    # A small box face 0.5 m before the sensor towards -x, and a wall at x = -6.
    box = _wall(-0.5, (0.1, 0.2), (-0.05, 0.05), 0.005)
    far = _wall(-6.0, (-3.0, 3.0), (-1.0, 1.0), 0.05)
    room = np.vstack([box, far])
    sight = RoomSight.of(room, np.ones(len(room), np.float32), origin)
    target = IcpTarget(room, 0.02)
    plane = Plane(np.array([0.0, -1.0, 0.0]), 3.0)  # a mirror at y = 3, the sensor before it
    # The places the phantoms would image: beyond the wall (the ray from the mirror to it
    # crosses the wall at y ≈ 0), and before the wall, where only the box hides it from the
    # sensor (the ray from the mirror passes the box by 3 m).
    sources = np.array([[-8.0, -2.0, 0.0], [-5.5, 1.5, 0.0]])
    r = reflect_and_look(plane, plane.reflect(sources), sight, target.nearest_distance, cfg, sensor)
    assert r.hidden.tolist() == [True, False]
    assert not r.lands.any() and not r.free.any()


def _tilted_mirror(deg: float) -> tuple[analytic.AnalyticScan, Plane, Plane, IcpTarget]:
    """The mirror scene, its true plane, that plane turned by ``deg`` about the mirror's
    horizontal axis (as a plane fitted to a small mirror's few echoes comes out), and the
    room as the target."""
    scene = analytic.mirror_scene()
    r = scene.rect
    true = Plane(r.normal, -float(r.normal @ r.centre)).facing(scene.scan.origin)
    a = np.deg2rad(deg)
    n = np.cos(a) * r.normal + np.sin(a) * r.v
    tilted = Plane(n, -float(n @ r.centre)).facing(scene.scan.origin)
    room = scene.label == Label.VALID
    return scene, true, tilted, IcpTarget(scene.scan.xyz, 0.05, room, 0.5)


def test_the_reflected_points_measure_a_tilted_mirror_plane() -> None:
    """Reflected across a plane 6° off, the phantoms are turned by 12° about the mirror:
    at 1 m or more behind it, 0.2 m or more off the walls they image. Registered onto the
    room's walls, they measure the true plane."""
    scene, true, tilted, target = _tilted_mirror(6.0)
    behind = scene.scan.xyz[scene.label == Label.MIRRORED]
    depth = -true.signed_distance(behind)
    assert np.median(depth) > 1.0  # far enough for the tilt to show
    c = CheckConfig()
    measured = registered_plane(tilted, scene.rect.centre, behind, target.register_on_surfaces, c)
    assert measured is not None
    assert measured.angle_to(true) < 0.5
    # Beyond the limit of a fitted plane's error it is not taken.
    narrow = c.model_copy(update={"cue_plane_max_angle_deg": 4.0})
    assert (
        registered_plane(tilted, scene.rect.centre, behind, target.register_on_surfaces, narrow)
        is None
    )


def test_the_geometry_test_of_a_tilted_mirror_plane_votes_mirror() -> None:
    """On the plane 6° off, over a fifth of the reflected points land where the sensor saw free
    space or behind a wall: glass. On the plane they measure, none."""
    scene, _, tilted, target = _tilted_mirror(6.0)
    corners = scene.rect.corners()
    rect = Rectangle.from_points(tilted, corners)
    behind = np.flatnonzero(scene.label == Label.MIRRORED)
    off = Config().updated(checks={"cue_registered_plane": False, "cue_wall_plane": False})
    geo_fitted, _ = reflection_checks(scene.scan, rect, behind, target, off)
    registered = Config().updated(checks={"cue_wall_plane": False})
    geo, _ = reflection_checks(scene.scan, rect, behind, target, registered)
    assert geo_fitted.vote is Vote.GLASS and geo_fitted.value is not None and geo_fitted.value > 0.2
    assert geo.vote is Vote.MIRROR and geo.value is not None and geo.value < 0.05


def test_the_surface_echo_reading_of_the_intensity_factor() -> None:
    """Hand-computed: a mirror's dust echoes at 20 and its phantoms at 80 give f = 4 (a
    mirror, the opposite of Eq. 2's reading); a pane's specular echo at 400 and what it
    transmits at 40 give f = 0.1 (glass); a calibrated sensor keeps Eq. 2's reading."""
    c = CheckConfig()
    raw, calibrated = SensorProfile(), SensorProfile(intensity_calibrated=True)
    dust = mean_intensity_factor(np.full(20, 20.0, np.float32), np.full(20, 80.0, np.float32), c)
    assert dust.value == 4.0 and dust.vote is Vote.GLASS  # Eq. 2: glass above 0.55
    mirror = surface_echo_reading(dust, c, raw)
    assert mirror.vote is Vote.MIRROR and np.isclose(mirror.margin, np.log(4.0))
    spec = mean_intensity_factor(np.full(20, 400.0, np.float32), np.full(20, 40.0, np.float32), c)
    pane = surface_echo_reading(spec, c, raw)
    assert pane.vote is Vote.GLASS and np.isclose(pane.margin, np.log(10.0))
    assert surface_echo_reading(dust, c, calibrated) == dust
    # The paper's majority vote reads Eq. 2 on every sensor.
    scene = analytic.mirror_scene()
    paper = Config().updated(checks={"vote": "majority"})
    res = PreFilter(paper).process(scene.scan)
    assert res.objects and res.objects[0].checks.mean_intensity_factor.vote is Vote.GLASS


def _ceiling_mirror() -> tuple[analytic.AnalyticScan, Rectangle, IcpTarget]:
    """A 0.8 × 0.4 m mirror high on the +x wall (z 1.6–2.0 m, the ceiling at 2.4 m), the
    sensor 1.6 m before it at 0.6 m, its lines ending at ±52° as a QT64's rings do: the
    reflected beams climb at 29–41° back over the sensor onto the ceiling above it."""
    mirror = analytic.Rect(
        np.array([analytic.ROOM_HI[0] - 0.01, 0.0, 1.8]),
        np.array([0.0, 1.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.4,
        0.2,
    )
    pose = analytic.yaw_pose((0.9, 0.0, 0.6), 0.0)
    scene = analytic.mirror_scene(pose, mirror=mirror, el_deg=(-52.0, 52.0))
    plane = Plane(mirror.normal, -float(mirror.normal @ mirror.centre)).facing(pose.translation)
    corners = mirror.centre + np.array(
        [s * 0.4 * mirror.u + t * 0.2 * mirror.v for s, t in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    )
    target = IcpTarget(scene.scan.xyz, 0.05, scene.label == Label.VALID, 0.5)
    return scene, Rectangle.from_points(plane, corners), target


def test_a_mirror_imaging_the_ceiling_the_sensor_never_saw_fits_the_rooms_planes() -> None:
    scene, rect, target = _ceiling_mirror()
    o = scene.scan.origin
    sources = scene.true_xyz[scene.label == Label.MIRRORED]
    v = sources - o
    elevation = np.degrees(np.arctan2(v[:, 2], np.linalg.norm(v[:, :2], axis=1)))
    # Truth by geometry: every phantom images the ceiling, above the sensor's view.
    assert sources.shape[0] > 500
    assert np.allclose(sources[:, 2], analytic.ROOM_HI[2]) and (elevation > 52.5).all()
    behind = scene.scan.xyz[scene.label == Label.MIRRORED]
    sight = RoomSight.of(target.points, np.ones(target.points.shape[0], np.float32), o)
    cfg, sensor = CheckConfig(), SensorProfile()
    args = (rect, behind, sight, target.nearest_distance, target.register_on_surfaces, cfg, sensor)
    # Nothing the sensor saw lands or contradicts: the test cannot decide.
    _, g = geometry_of(*args)
    assert g.decided < cfg.cue_min_points
    # The ceiling, measured all around the place it images, holds the image.
    walls = room_walls(target.points, o, Config(), np.random.default_rng(0))
    ceiling = [w for w in walls if abs(w.plane.normal[2]) > 0.99 and w.on[:, 2].mean() > 2.0]
    assert len(ceiling) == 1
    _, g = geometry_of(*args, lambda: walls)
    assert g.decided == behind.shape[0] and g.contradicted == 0.0 and g.lands == 1.0
    # And so in the checks, which fit the planes themselves.
    geo, _ = reflection_checks(
        scene.scan, rect, np.flatnonzero(scene.label == Label.MIRRORED), target, Config()
    )
    assert geo.vote is Vote.MIRROR and geo.value == 0.0


def test_the_rooms_planes_are_not_asked_where_the_sensor_saw_the_image() -> None:
    """A mirror whose image the sensor saw is tested on what it saw: a surface continuing
    through glass lands on the room's planes as well as a mirror's image of it."""
    scene = analytic.mirror_scene()
    room = scene.label == Label.VALID
    target = IcpTarget(scene.scan.xyz, 0.05, room, 0.5)
    r = scene.rect
    plane = Plane(r.normal, -float(r.normal @ r.centre)).facing(scene.scan.origin)
    corners = r.corners()
    rect = Rectangle.from_points(plane, corners)
    behind = scene.scan.xyz[scene.label == Label.MIRRORED]
    sight = RoomSight.of(
        target.points, np.ones(target.points.shape[0], np.float32), scene.scan.origin
    )

    def never() -> list[Wall]:
        raise AssertionError("the room's planes were asked")

    _, g = geometry_of(
        rect,
        behind,
        sight,
        target.nearest_distance,
        target.register_on_surfaces,
        CheckConfig(),
        SensorProfile(),
        never,
    )
    assert g.decided >= CheckConfig().cue_min_points and g.contradicted < 0.05


def test_a_mirror_imaging_another_mirror_is_tested_where_the_second_reflection_puts_it() -> None:
    """The sensor at the origin, a mirror A on x = 2 and a mirror B on the wall y = 2
    (x in [-1, 1], z in [-0.5, 0.5]); the room's wall x = -4 behind the sensor. A beam to
    (2, 1, 0) on A goes on to (0, 2, 0) on B and from there to (-4, 0, 0) on the wall: a
    path of 4 √5, so the phantom lies at (8, 4, 0). Reflected across A alone it is
    (-4, 4, 0), behind the wall y = 2 the sensor saw: contradicted. Reflected across B as
    well, it is the wall point it images."""
    origin = np.zeros(3)
    a = Plane(np.array([-1.0, 0.0, 0.0]), 2.0)
    b = Rectangle(
        Plane(np.array([0.0, -1.0, 0.0]), 2.0),
        np.array([0.0, 2.0, 0.0]),
        np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
        np.array([1.0, 0.5]),
    )
    back = _wall(-4.0, (-3.0, 3.0), (-1.0, 1.0), 0.05)
    g = np.arange(-4.0, 4.0, 0.05)
    side = np.array([[x, 2.0, z] for x in g for z in np.arange(-1.0, 1.0, 0.05)])
    side = side[~((np.abs(side[:, 0]) <= 1.0) & (np.abs(side[:, 2]) <= 0.5))]  # B's place
    room = np.vstack([back, side])
    # Sources on the wall x = -4 near (-4, 0, 0); each one's phantom: A(B(source)).
    ys, zs = np.meshgrid(np.linspace(-0.3, 0.3, 7), np.linspace(-0.2, 0.2, 5))
    sources = np.c_[np.full(ys.size, -4.0), ys.ravel(), zs.ravel()]
    behind = a.reflect(b.plane.reflect(sources))
    assert np.allclose(behind[(ys.ravel() == 0) & (zs.ravel() == 0)], [[8.0, 4.0, 0.0]])
    sight = RoomSight.of(room, np.ones(len(room), np.float32), origin)
    target = IcpTarget(room, 0.02)
    cfg, sensor = CheckConfig(), SensorProfile()
    once = reflect_and_look(a, behind, sight, target.nearest_distance, cfg, sensor)
    assert not once.lands.any() and once.hidden.all()
    twice = reflect_and_look(a, behind, sight, target.nearest_distance, cfg, sensor, mirrors=[b])
    assert np.allclose(twice.q, sources)
    assert twice.lands.all() and not (twice.free | twice.hidden).any()


def test_the_plane_the_image_measures_becomes_the_mirrors_plane() -> None:
    """On the plane 6° off, over a fifth of the reflected points are contradicted (a decided
    glass vote); on the plane the points measure, none: that plane is the mirror's, within
    half a degree of the true one, and the extent starts from it."""
    scene, true, tilted, target = _tilted_mirror(6.0)
    corners = scene.rect.corners()
    rect = Rectangle.from_points(tilted, corners)
    behind = np.flatnonzero(scene.label == Label.MIRRORED)
    cfg = Config().updated(checks={"cue_wall_plane": False})  # the registration's plane only
    checks = analyze_object_type(scene.scan, rect, np.zeros(0, np.intp), behind, target, cfg)
    geo = checks.reflection_geometry
    assert isinstance(geo, GeometryResult) and geo.plane is not None
    assert geo.plane.angle_to(true) < 0.5
    assert checks.type is ObjectType.MIRROR
    assert refine_mirror_plane(rect, checks, cfg) is geo.plane


def test_a_mirror_fitted_off_its_wall_is_tested_on_the_walls_plane() -> None:
    """The mirror hangs 1 cm before the room's +x wall (x = 2.5), its plane fitted 4° off.
    Without a second plane the image, turned by 8°, is contradicted (glass); the wall, fitted
    on the room, gives the plane x = 2.49 through the mirror's centre, on which its image is
    the room: mirror, and that plane is the mirror's."""
    scene, true, tilted, target = _tilted_mirror(4.0)
    rect = Rectangle.from_points(tilted, scene.rect.corners())
    behind = np.flatnonzero(scene.label == Label.MIRRORED)
    fitted_only = Config().updated(checks={"cue_registered_plane": False, "cue_wall_plane": False})
    geo_fitted, _ = reflection_checks(scene.scan, rect, behind, target, fitted_only)
    assert geo_fitted.vote is Vote.GLASS
    wall_only = Config().updated(checks={"cue_registered_plane": False})
    checks = analyze_object_type(scene.scan, rect, np.zeros(0, np.intp), behind, target, wall_only)
    geo = checks.reflection_geometry
    assert isinstance(geo, GeometryResult) and geo.plane is not None
    assert geo.vote is Vote.MIRROR and geo.value is not None and geo.value < 0.05
    assert geo.plane.angle_to(true) < 0.5
    assert abs(float(geo.plane.signed_distance(scene.rect.centre[None, :])[0])) < 1e-9
    assert checks.type is ObjectType.MIRROR
    # Beyond a fitted plane's error (more than 8° off) the wall is no hypothesis of it.
    _, _, steep, _ = _tilted_mirror(10.0)
    steep_rect = Rectangle.from_points(steep, scene.rect.corners())
    walls = [Wall(true, scene.scan.xyz[:0], scene.scan.xyz[:0], scene.scan.xyz[:0], 0.05)]
    assert wall_plane(rect, walls, 0.05, CheckConfig()) is not None
    assert wall_plane(steep_rect, walls, 0.05, CheckConfig()) is None


def test_the_partitions_plane_leaves_a_corridor_pane_glass() -> None:
    """The corridor's pane fills a partition at x = 2.5; its plane fitted 2° off. On the
    partition's plane the real points behind are no image: the end wall (x = 7) reflects
    to x = -2, where the sensor saw through to the back wall (x = -3). Glass on both planes,
    contradicted at least half the end wall's share (by geometry, as on the true plane)."""
    scene = corridor_pane_scene()
    r = scene.rect
    a = np.deg2rad(2.0)
    n = np.cos(a) * r.normal + np.sin(a) * r.v
    tilted = Plane(n, -float(n @ r.centre)).facing(scene.scan.origin)
    rect = Rectangle.from_points(tilted, r.corners())
    partition = Plane(r.normal, -float(r.normal @ r.centre)).facing(scene.scan.origin)
    grid = np.array(
        [[PANE_X, y, z] for y in np.linspace(-1, 1, 21) for z in np.linspace(0, 2.4, 25)]
    )
    wall = Wall(partition, grid, grid, grid, 0.05)
    room = scene.label == Label.VALID
    target = IcpTarget(scene.scan.xyz, 0.05, room, 0.5)
    behind = scene.scan.xyz[scene.label == Label.BEHIND_GLASS]
    end_share = np.isclose(behind[:, 0], CORRIDOR_HI[0], atol=0.01).mean()
    sight = RoomSight.of(
        scene.scan.xyz[room], np.ones(int(room.sum()), np.float32), scene.scan.origin
    )
    cfg = CheckConfig(cue_registered_plane=False)
    along = wall_plane(rect, [wall], 0.05, cfg)  # the partition's plane is tried
    assert along is not None and along.angle_to(partition) < 1e-6
    args = (rect, behind, sight, target.nearest_distance, target.register_on_surfaces, cfg)
    _, g_fitted = geometry_of(*args, SensorProfile())
    _, g = geometry_of(*args, SensorProfile(), lambda: [wall], (), 0.05)
    assert g_fitted.contradicted > cfg.contradicted_threshold
    assert g.contradicted > cfg.contradicted_threshold
    assert g.contradicted > 0.5 * end_share


#: A box room halved by a divider at x = 0: each half the other's mirror image.
HALL_LO, HALL_HI = np.array([-3.0, -1.0, 0.0]), np.array([3.0, 1.0, 2.4])


def halved_hall_scene(mirror: bool, r: float) -> analytic.AnalyticScan:
    """The box halved at x = 0 by a divider filling its section, the sensor in the front
    half: a mirror of reflectance ``r`` (``mirror``) or a tinted pane of reflectance ``r``.

    Through the pane a beam meets the back half, which returns (1 − r)² of its brightness;
    off the mirror it meets the front half, and the phantom, at the whole path length,
    returns r² of what that surface sends back along the reflected beam. The hall being
    symmetric about the divider, both put their points behind it at the same places, and
    all of them reflect onto the front half: only the brightness tells them.
    """
    pose = analytic.yaw_pose((-1.6, 0.2, 1.0), 8.0)
    rng = np.random.default_rng(0)
    dirs_s, beam = analytic.grid((-180.0, 178.5), (-30.0, 90.0))
    dirs = dirs_s @ pose.rotation_matrix().T
    o = pose.translation
    divider = analytic.Rect(
        np.array([0.0, 0.0, 1.2]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), 1.0, 1.2
    )
    n = dirs.shape[0]
    wall_t, wall_f = _box_hit(HALL_LO, HALL_HI, o, dirs)
    tp, on = divider.hit(o, dirs)
    on &= tp < wall_t
    zeros = np.zeros((n, 3))
    direct = (~on, wall_t, wall_f * analytic.curve(wall_t) * _noise(rng, n), Label.VALID, zeros)
    # The divider's own echo, weak (dust, or a pane near normal incidence).
    own_label = Label.MIRROR_SURFACE if mirror else Label.GLASS_SURFACE
    own = (on, tp, rng.uniform(150.0, 450.0, n), own_label, zeros)
    if mirror:
        hit = o + dirs * np.where(on, tp, 0.0)[:, None]
        refl = dirs - 2.0 * (dirs @ divider.normal)[:, None] * divider.normal
        s, f = np.zeros(n), np.zeros(n)
        s[on], f[on] = _box_hit(HALL_LO, HALL_HI, hit[on], refl[on])
        path = tp + s
        i_behind = r**2 * f * analytic.curve(path) * _noise(rng, n)
        behind = (on, path, i_behind, Label.MIRRORED, hit + refl * s[:, None])
    else:
        i_behind = (1.0 - r) ** 2 * wall_f * analytic.curve(wall_t) * _noise(rng, n)
        behind = (on, wall_t, i_behind, Label.BEHIND_GLASS, zeros)
    return analytic._assemble(pose, dirs, beam, [direct, own, behind], divider)


def _noise(rng: np.random.Generator, n: int) -> F64:
    out: F64 = rng.normal(1.0, 0.03, n)
    return out


def test_a_tinted_pane_halving_a_symmetric_hall_is_told_by_its_transmission() -> None:
    """Behind a tinted pane (R = 0.3) halving the hall the real back half lands on the front
    half, as a mirror's image of it would: the geometry cannot tell them. Its brightness
    against the front half's, carried to the incidence of a phantom's beam, is (1 − R)²
    = 0.49 by the geometry and the materials (every face alike), below a mirror's least
    R² (0.64): glass, and the landings are no evidence of an image."""
    scene = halved_hall_scene(mirror=False, r=0.3)
    geo, bright = _truth_checks(scene, Label.BEHIND_GLASS, brightness_raw=True)
    assert isinstance(bright, BrightnessResult) and bright.median_ratio is not None
    assert abs(bright.median_ratio - 0.49) < 0.05
    assert bright.vote is Vote.GLASS
    # Margin from a mirror's least R² (0.64) to the dimmest tinted pane's (1 − 0.35)².
    assert abs(bright.margin - (0.64 - 0.49) / (0.64 - 0.4225)) < 0.25
    assert geo.vote is Vote.ABSTAIN  # the image it found is no mirror's
    # Landing nearly all: the geometry alone would have voted mirror.
    assert isinstance(geo, GeometryResult) and geo.lands > 0.8


def test_a_mirror_halving_the_same_hall_keeps_its_image() -> None:
    """A mirror (R = 0.85) in the same place puts its phantoms where the pane's real points
    were, at R² = 0.72 of their sources: brighter than any tinted pane lets through, no
    vote from the brightness, and the geometry's mirror vote stands."""
    scene = halved_hall_scene(mirror=True, r=0.85)
    geo, bright = _truth_checks(scene, Label.MIRRORED, brightness_raw=True)
    assert isinstance(bright, BrightnessResult) and bright.median_ratio is not None
    assert abs(bright.median_ratio - 0.85**2) < 0.05
    assert bright.vote is Vote.ABSTAIN
    assert geo.vote is Vote.MIRROR


def test_a_raw_brightness_compares_only_sources_carried_to_the_phantoms_incidence() -> None:
    """On a raw sensor a source seen, directly or from the sensor's mirror image, at more
    than 75° off its face's normal cannot be carried to the phantom's incidence: it is left
    out of the comparison. Which sources those are follows from the hall's faces (axis
    normals) and the two viewpoints."""
    scene = halved_hall_scene(mirror=True, r=0.85)
    _, bright = _truth_checks(scene, Label.MIRRORED, brightness_raw=True)
    assert isinstance(bright, BrightnessResult)
    behind = np.flatnonzero(scene.label == Label.MIRRORED)
    xyz = scene.scan.xyz
    tested = np.sort(behind[even_sample(xyz[behind], CheckConfig().cue_max_points)])
    q = xyz[tested] * np.array([-1.0, 1.0, 1.0])  # reflected across x = 0
    # The face each reflected point lies on: the nearest of the six, its normal an axis.
    gaps = np.stack([np.abs(q - HALL_LO), np.abs(q - HALL_HI)], axis=1).min(axis=1)
    normal = np.eye(3)[np.argmin(gaps, axis=1)]
    o = scene.scan.origin
    image = o * np.array([-1.0, 1.0, 1.0])
    cos_d = np.abs(np.sum(normal * unit_rows(q - o), axis=1))
    cos_i = np.abs(np.sum(normal * unit_rows(q - image), axis=1))
    carried = np.minimum(cos_d, cos_i) >= np.cos(np.deg2rad(75.0))
    grazing = int((~carried).sum())
    assert grazing > 100  # the hall has grazing sources to leave out
    assert bright.n <= carried.sum()
    # Not carried at all (no incidence asked), every landing source is compared: the ones
    # left out are about the grazing ones (and a few at the hall's edges, where no plane fits).
    cfg = Config().updated(checks={"brightness_raw": True, "brightness_incidence": False})
    plane = Plane(np.array([-1.0, 0.0, 0.0]), 0.0)
    rect = Rectangle.from_points(plane, scene.rect.corners())
    target = IcpTarget(xyz, 0.05, scene.label == Label.VALID, 0.5)
    _, every = reflection_checks(scene.scan, rect, behind, target, cfg)
    assert isinstance(every, BrightnessResult)
    assert 0.5 * grazing <= every.n - bright.n <= 2.0 * grazing
