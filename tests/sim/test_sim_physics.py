"""Physics of the simulated scans: mirrors, glass, edges, echo order, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from reflectfilter.sim import Scene, SensorModel, SimulatedScan, TruthClass, load_scene, simulate
from reflectfilter.sim.raycast import fresnel_pane

#: A quarter of the default resolution each way: fast, same physics.
SMALL = SensorModel(step_deg=0.5, lines_per_second=20)


@pytest.fixture(scope="module")
def sims() -> dict[str, SimulatedScan]:
    names = ("paper-mirror", "paper-glass", "clutter", "mirror-and-glass")
    return {n: simulate(load_scene(n), SMALL, seed=0) for n in names}


def test_phantom_is_the_true_hit_reflected_across_the_mirror(
    sims: dict[str, SimulatedScan],
) -> None:
    for name in ("paper-mirror", "mirror-and-glass"):
        sim = sims[name]
        t = sim.truth
        (mirror,) = [o for o in t.objects if o.type == "mirror"]
        ph = (t.cls == TruthClass.PHANTOM) & (t.object_id == mirror.id)
        assert ph.sum() > 20, name
        n, d = mirror.plane[:3], mirror.plane[3]
        p = sim.scan.xyz[ph]
        back = p - 2.0 * (p @ n + d)[:, None] * n
        err = np.linalg.norm(back - t.true_xyz[ph], axis=1)
        # Range noise (3σ = 30 mm) and the footprint's offset from the beam axis.
        assert err.max() < 0.06, name
        # ... while the phantom itself is far from where the light hit, behind the mirror.
        assert np.median(np.linalg.norm(p - t.true_xyz[ph], axis=1)) > 1.0
        assert (p @ n + d < 0).all()
        # Every phantom pulse went through the mirror: it lies farther along its beam than
        # the beam's crossing of the mirror plane, and the echoes before it in its pulse lie
        # in front of the plane or are phantoms of the same pulse.
        o = sim.scan.viewpoint.translation
        ray = (p - o) / np.linalg.norm(p - o, axis=1)[:, None]
        crossing = -(o @ n + d) / (ray @ n)
        assert (crossing > 0).all() and (np.linalg.norm(p - o, axis=1) > crossing).all()
        idx = np.flatnonzero(ph)
        later = idx[sim.scan.echo[idx] > 1]
        prev = later - 1
        assert (sim.scan.beam[prev] == sim.scan.beam[later]).all()
        before = sim.scan.xyz[prev] @ n + d
        assert ((before > -0.06) | (t.cls[prev] == TruthClass.PHANTOM)).all()


def test_mirror_surface_is_seen_and_its_specular_spot_saturates(
    sims: dict[str, SimulatedScan],
) -> None:
    sim = sims["paper-mirror"]
    on = sim.truth.cls == TruthClass.ON_MIRROR
    assert on.sum() > 50
    inten = sim.scan.intensity[on]
    # Dust: weak, near the detection threshold; the spot at perpendicular incidence: saturated.
    assert np.median(inten) < 400
    assert inten.max() == 65535.0


def _glass_wall_scene() -> Scene:
    return Scene.from_dict(
        {
            "name": "pane",
            "sensor": {"position": [0.0, 0.0, 1.0]},
            "materials": {
                "wall": {"type": "diffuse", "reflectivity": 0.6},
                "glass": {"type": "glass"},
            },
            "objects": [
                {
                    "type": "rectangle",
                    "center": [2.0, 0.0, 1.0],
                    "size": [3.0, 2.0],
                    "normal": [-1, 0, 0],
                    "material": "glass",
                },
                {
                    "type": "rectangle",
                    "center": [5.0, 0.0, 1.0],
                    "size": [20.0, 20.0],
                    "normal": [-1, 0, 0],
                    "material": "wall",
                },
            ],
        },
        "pane",
    )


def test_glass_surface_echo_only_near_perpendicular_incidence() -> None:
    sim = simulate(_glass_wall_scene(), SMALL, seed=0)
    t = sim.truth
    d = sim.scan.directions()
    incidence = np.degrees(np.arccos(np.clip(d[:, 0], -1, 1)))
    on = t.cls == TruthClass.ON_GLASS
    behind = t.cls == TruthClass.BEHIND_GLASS
    assert on.sum() >= 5
    assert incidence[on].max() < 5.0  # the specular lobe is a few degrees narrow
    assert sim.scan.intensity[on].max() > 3 * sim.scan.intensity[behind].max()  # strong centre
    # Beyond the lobe the pane gives no echo of its own, yet light goes through it.
    oblique = behind & (incidence > 6.0)
    assert oblique.sum() > 100
    assert not np.isin(sim.scan.beam[on], sim.scan.beam[oblique]).any()
    # Pulses with a glass echo see the wall behind it as their second echo.
    for b in sim.scan.beam[on]:
        cls = t.cls[sim.scan.beam == b]
        assert cls.tolist() == [TruthClass.ON_GLASS, TruthClass.BEHIND_GLASS]


def test_behind_glass_echo_present(sims: dict[str, SimulatedScan]) -> None:
    sim = sims["paper-glass"]
    t = sim.truth
    doors = [o for o in t.objects if o.type == "glass"]
    assert [(o.width, o.height) for o in doors] == [pytest.approx((0.88, 1.98))] * 2
    for o in doors:
        behind = (t.cls == TruthClass.BEHIND_GLASS) & (t.object_id == o.id)
        assert behind.sum() > 200
        n, d = o.plane[:3], o.plane[3]
        # The plane's normal faces the scanner: what is seen through the pane lies beyond it.
        assert (t.true_xyz[behind] @ n + d < 0).all()
        assert np.median(sim.scan.intensity[behind]) > SMALL.detection_threshold
    on = t.cls == TruthClass.ON_GLASS
    assert 3 <= on.sum() < 200  # a small spot of two large doors


def test_fresnel_pane_reflectance() -> None:
    r = fresnel_pane(np.cos(np.radians([0.0, 30.0, 60.0, 80.0, 89.9])), np.full(5, 1.5))
    assert r[0] == pytest.approx(0.0769, abs=2e-4)  # 2R/(1+R), R = 0.04 per surface
    assert r[1] < 0.085 and r[2] < 0.2  # rises only near grazing
    assert np.all(np.diff(r) > 0) and r[-1] > 0.9


def test_edge_double_echoes_in_clutter(sims: dict[str, SimulatedScan]) -> None:
    sim = sims["clutter"]
    t = sim.truth
    assert t.objects == []
    cls = t.cls
    assert set(np.unique(cls).tolist()) == {TruthClass.REAL, TruthClass.EDGE}
    edge = np.flatnonzero(cls == TruthClass.EDGE)
    assert edge.size > 30
    assert (sim.scan.echo[edge] >= 2).all()
    # Its pulse's first echo is an ordinary surface nearer by more than the echo separation.
    first = edge - (sim.scan.echo[edge].astype(int) - 1)
    assert (sim.scan.beam[first] == sim.scan.beam[edge]).all()
    assert (cls[first] == TruthClass.REAL).all()
    r = sim.scan.ranges()
    assert (r[edge] - r[first] > SMALL.echo_separation - 0.05).all()


def test_echoes_ordered_by_range_with_shared_beam_ids(sims: dict[str, SimulatedScan]) -> None:
    for name, sim in sims.items():
        beam, echo, r = sim.scan.beam, sim.scan.echo, sim.scan.ranges()
        assert beam is not None
        assert np.all(np.diff(beam) >= 0), name
        same = beam[1:] == beam[:-1]
        assert np.all(echo[1:][same] == echo[:-1][same] + 1), name
        assert np.all(echo[1:][~same] == 1) and echo[0] == 1, name
        assert np.all(r[1:][same] > r[:-1][same]), name
        assert echo.max() <= 3
        # beam = line * steps + step, and every echo lies on its beam's direction.
        direction = SMALL.beam_frames()[0] @ sim.scan.viewpoint.rotation_matrix().T
        cos = np.einsum("ij,ij->i", sim.scan.directions(), direction[beam])
        assert cos.min() > 1 - 1e-9, name
        assert beam.max() < SMALL.n_beams


def test_deterministic_by_seed() -> None:
    scene = load_scene("mirror-and-glass")
    a, b = simulate(scene, SMALL, seed=5), simulate(scene, SMALL, seed=5)
    c = simulate(scene, SMALL, seed=6)
    assert np.array_equal(a.scan.xyz, b.scan.xyz)
    assert np.array_equal(a.scan.intensity, b.scan.intensity)
    assert np.array_equal(a.truth.cls, b.truth.cls)
    assert not np.array_equal(a.scan.xyz, c.scan.xyz) or len(a.scan) != len(c.scan)


def test_pose_places_the_scanner(sims: dict[str, SimulatedScan]) -> None:
    from reflectfilter.scan import Pose

    scene = load_scene("paper-mirror")
    vp = sims["paper-mirror"].scan.viewpoint
    assert np.array_equal(vp.matrix(), scene.sensor_pose.matrix())
    yaw = np.radians(90.0)
    pose = Pose(np.array([1.5, 1.0, 1.2]), np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]))
    sim = simulate(scene, SMALL, pose=pose, seed=0)
    assert sim.scan.viewpoint is pose
    r = sim.scan.ranges()
    assert r.min() >= SMALL.min_range and r.max() <= SMALL.max_range
    inside = (sim.truth.cls == TruthClass.REAL) | (sim.truth.cls == TruthClass.EDGE)
    p = sim.truth.true_xyz[inside]
    # Noise-free points on the beam axis: inside the room up to the footprint's radius.
    tol = np.radians(0.5 * SMALL.beam_divergence_deg) * 7.0  # 7 m: the room diagonal
    assert (p >= -tol).all() and (p <= np.array([5.0, 4.0, 2.6]) + tol).all()


def test_default_sensor_point_count_on_paper_mirror() -> None:
    sim = simulate(load_scene("paper-mirror"), seed=0)
    assert 115_000 <= len(sim.scan) <= 130_000
    counts = sim.truth.counts()
    assert counts["ON_MIRROR"] > 100 and counts["PHANTOM"] > 100
