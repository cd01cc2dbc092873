"""Scene families and the spinning lidar: determinism, and truth checked against geometry
computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from reflectfilter.errors import SceneError
from reflectfilter.sim import Scene, SensorModel, TruthClass, simulate
from reflectfilter.sim.families import draw, family_names
from reflectfilter.sim.raycast import schlick
from reflectfilter.sim.spinning import SpinningLidar, simulate_spinning


@pytest.mark.parametrize("family", family_names())
def test_same_seed_same_scene_other_seed_other_scene(family: str) -> None:
    a, b, c = draw(family, 11), draw(family, 11), draw(family, 12)
    assert a.scene.n_primitives == b.scene.n_primitives
    assert np.array_equal(a.scene.center, b.scene.center)
    assert a.scene.materials == b.scene.materials
    assert np.array_equal(a.pose.translation, b.pose.translation)
    assert type(a.sensor) is type(b.sensor)
    differs = (
        a.scene.n_primitives != c.scene.n_primitives
        or not np.array_equal(a.scene.center, c.scene.center)
        or not np.array_equal(a.pose.translation, c.pose.translation)
    )
    assert differs


def test_a_glass_front_too_low_for_a_transom_is_drawn_without_one() -> None:
    """Seed 66 draws a front whose glass ends below 2.5 m: no transom fits above a door's
    height and below its top (drawing it failed)."""
    fs = draw("glass-front", 66)
    front = next(o for o in fs.scene.objects if o.name == "front")
    assert front.corners[:, 2].max() < 2.5
    assert not any(n.startswith("transom") for n in fs.scene.rect_names)


def test_unknown_family_names_the_known_ones() -> None:
    with pytest.raises(SceneError, match="mirrors"):
        draw("kitchen", 0)


def test_poses_are_off_the_room_axes() -> None:
    yaws = []
    for seed in range(20):
        w, _, _, z = draw("mirrors", seed).pose.rotation
        yaws.append(np.degrees(2 * np.arctan2(z, w)) % 90.0)
    # Not all (nor most) at a multiple of 90°.
    assert sum(min(y, 90.0 - y) > 2.0 for y in yaws) >= 15


def test_family_materials_vary_and_glass_reflects_and_transmits() -> None:
    refl = []
    for seed in range(10):
        fs = draw("reflective-glass", seed)
        (glass,) = [m for m in fs.scene.materials if m.type == "glass"]
        assert glass.reflectance is not None and 0.15 <= glass.reflectance <= 0.35
        refl += [m.reflectivity for m in fs.scene.materials if m.type == "diffuse"]
    assert min(refl) < 0.2 and max(refl) > 0.8
    for seed in range(5):
        fs = draw("clear-glass", seed)
        r0 = [m.reflectance for m in fs.scene.materials if m.type == "glass"]
        assert r0 and all(r is not None and 0.04 <= r <= 0.08 for r in r0)


def test_schlick() -> None:
    r = schlick(np.cos(np.radians([0.0, 60.0, 90.0])), np.full(3, 0.2))
    assert r[0] == pytest.approx(0.2)
    assert r[1] == pytest.approx(0.2 + 0.8 * 0.5**5)
    assert r[2] == pytest.approx(1.0)


R0, RHO_FRONT, RHO_BACK = 0.3, 0.9, 0.5


def _coated_pane() -> Scene:
    """A coated pane (R0 0.3) at x = 2 facing the sensor at the origin, a wall behind it at
    x = 5 and one behind the sensor at x = -3, both parallel to the pane."""
    return Scene.from_dict(
        {
            "name": "coated-pane",
            "sensor": {"position": [0.0, 0.0, 0.0]},
            "materials": {
                "front": {"type": "diffuse", "reflectivity": RHO_FRONT},
                "back": {"type": "diffuse", "reflectivity": RHO_BACK},
                "glass": {"type": "glass", "reflectance": R0},
            },
            "objects": [
                {"type": "rectangle", "center": [2.0, 0.0, 0.0], "size": [3.0, 3.0],
                 "normal": [-1, 0, 0], "material": "glass"},
                {"type": "rectangle", "center": [5.0, 0.0, 0.0], "size": [30.0, 30.0],
                 "normal": [-1, 0, 0], "material": "back"},
                {"type": "rectangle", "center": [-3.0, 0.0, 0.0], "size": [30.0, 30.0],
                 "normal": [1, 0, 0], "material": "front"},
            ],
        }
    )  # fmt: skip


#: Exact signals: one ray per pulse, no intensity noise.
EXACT_LIDAR = SpinningLidar(footprint_ring=0, intensity_noise=0.0)


def _oblique(scan_xyz: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Beams that meet the pane between 8° and 30° off its normal (outside its specular spot)."""
    d = scan_xyz - origin
    d = d / np.linalg.norm(d, axis=1)[:, None]
    inc = np.degrees(np.arccos(np.abs(d[:, 0])))
    return (d[:, 0] > 0) & (inc > 8.0) & (inc < 30.0)


def test_coated_pane_phantom_and_transmitted_return_of_one_pulse() -> None:
    sim = simulate_spinning(_coated_pane(), EXACT_LIDAR, seed=0)
    scan, t = sim.scan, sim.truth
    assert scan.beam is None and {"ring", "azimuth"} <= set(scan.fields)
    sel = _oblique(scan.xyz, scan.origin)
    key = scan.fields["ring"].astype(np.int64) * 10000 + np.round(scan.fields["azimuth"] * 10)
    ph = np.flatnonzero(sel & (t.cls == TruthClass.PHANTOM))
    bg = np.flatnonzero(sel & (t.cls == TruthClass.BEHIND_GLASS))
    assert ph.size > 50 and bg.size > 50
    # The transmitted return lies on the wall behind the pane (truth exactly, the measurement
    # within the range noise).
    assert np.allclose(t.true_xyz[bg, 0], 5.0, atol=1e-6)
    assert np.abs(scan.xyz[bg, 0] - 5.0).max() < 0.05
    # The phantom's true position is the wall behind the sensor, which is the measured point
    # reflected across the pane's plane x = 2.
    assert np.allclose(t.true_xyz[ph, 0], -3.0, atol=1e-6)
    mirrored = scan.xyz[ph].copy()
    mirrored[:, 0] = 4.0 - mirrored[:, 0]
    assert np.linalg.norm(mirrored - t.true_xyz[ph], axis=1).max() < 0.05
    # One pulse gives both: the strongest (transmitted) first, the phantom last and farther.
    pairs = np.intersect1d(key[ph], key[bg])
    assert pairs.size > 50
    i_ph = ph[np.argsort(key[ph])][np.searchsorted(np.sort(key[ph]), pairs)]
    i_bg = bg[np.argsort(key[bg])][np.searchsorted(np.sort(key[bg]), pairs)]
    assert (scan.echo[i_bg] == 1).all() and (scan.echo[i_ph] == 2).all()
    # Calibrated intensities: two-way shares R(θ)² of the wall behind the sensor and (1 − R(θ))²
    # of the wall behind the pane; both walls parallel to the pane, so the same cos θ.
    d = scan.xyz[i_bg] - scan.origin
    cos = np.abs(d[:, 0]) / np.linalg.norm(d, axis=1)
    r = R0 + (1 - R0) * (1 - cos) ** 5
    want_ph = EXACT_LIDAR.reflectivity_scale * r**2 * RHO_FRONT * cos
    want_bg = EXACT_LIDAR.reflectivity_scale * (1 - r) ** 2 * RHO_BACK * cos
    assert np.abs(scan.intensity[i_ph] - want_ph).max() <= 0.5 + 1e-6
    assert np.abs(scan.intensity[i_bg] - want_bg).max() <= 0.5 + 1e-6
    ratio = scan.intensity[i_ph] / scan.intensity[i_bg]
    assert np.median(ratio) == pytest.approx(
        np.median(r**2 * RHO_FRONT / ((1 - r) ** 2 * RHO_BACK)), rel=0.03
    )


def test_coated_pane_raw_intensities_of_the_rotating_scanner() -> None:
    sensor = SensorModel(step_deg=0.5, lines_per_second=20, footprint_ring=0, intensity_noise=0.0)
    sim = simulate(_coated_pane(), sensor, seed=0)
    scan, t = sim.scan, sim.truth
    sel = _oblique(scan.xyz, scan.origin)
    ph = sel & (t.cls == TruthClass.PHANTOM)
    bg = sel & (t.cls == TruthClass.BEHIND_GLASS)
    assert ph.sum() > 50 and bg.sum() > 50
    for mask, path_x, rho, share in ((ph, 7.0, RHO_FRONT, "r"), (bg, 5.0, RHO_BACK, "t")):
        d = t.true_xyz[mask] - scan.origin if share == "t" else scan.xyz[mask] - scan.origin
        n = np.linalg.norm(d, axis=1)
        cos = np.abs(d[:, 0]) / n
        r = R0 + (1 - R0) * (1 - cos) ** 5
        path = path_x / cos  # the whole path: x advances 7 (2 out, 5 back) or 5
        energy = r**2 if share == "r" else (1 - r) ** 2
        want = energy * rho * cos * (5270.0 / path**2 + 2020.0)
        assert np.abs(scan.intensity[mask] - want).max() <= 0.5 + 1e-3 * want.max()


def test_mirror_family_phantoms_are_their_hit_reflected_across_the_mirror() -> None:
    checked = 0
    for seed in range(6):
        fs = draw("mirrors", seed)
        sim = fs.simulate()
        t = sim.truth
        for obj in t.objects:
            ph = (t.cls == TruthClass.PHANTOM) & (t.object_id == obj.id)
            if ph.sum() < 20:
                continue
            n, d = obj.plane[:3], obj.plane[3]
            p = sim.scan.xyz[ph]
            assert (p @ n + d < 0).all()  # behind the mirror
            back = p - 2.0 * (p @ n + d)[:, None] * n
            err = np.linalg.norm(back - t.true_xyz[ph], axis=1)
            # Range noise (3σ 3 cm) and the footprint's offset from the beam axis.
            assert np.median(err) < 0.03
            assert err.max() < 0.15
            checked += 1
    assert checked >= 2


def test_spinning_lidar_frame_structure() -> None:
    fs = draw("glass-front", 3)
    lidar = SpinningLidar(intensity_noise=0.0)
    sim = simulate_spinning(fs.scene, lidar, fs.pose, seed=1)
    scan = sim.scan
    ring = scan.fields["ring"].astype(np.int64)
    az = scan.fields["azimuth"]
    assert scan.beam is None
    assert set(np.unique(ring).tolist()) <= set(range(64)) and len(np.unique(ring)) >= 60
    steps = az / 0.6
    assert np.abs(steps - np.round(steps)).max() < 1e-3  # every 0.6°
    assert 25_000 < len(scan) < 50_000  # ~34k points a frame, as the QT64's
    assert set(np.unique(scan.echo).tolist()) <= {1, 2}
    key = ring * 1000 + np.round(az / 0.6).astype(np.int64)
    order = np.lexsort((scan.echo, key))
    k, e = key[order], scan.echo[order]
    _, counts = np.unique(k, return_counts=True)
    assert counts.max() == 2
    two = np.flatnonzero(k[1:] == k[:-1])
    assert (e[two] == 1).all() and (e[two + 1] == 2).all()
    r = scan.ranges()[order]
    assert (r[two + 1] > r[two]).all()  # the last is the farther
    assert scan.intensity.max() <= 255.0
    # The dusty front returns its own echo over a wide range of incidence angles.
    on = sim.truth.cls == TruthClass.ON_GLASS
    assert on.sum() > 100
    (front,) = sim.truth.objects
    dirs = scan.directions()[on]
    inc = np.degrees(np.arccos(np.abs(dirs @ front.plane[:3])))
    assert np.percentile(inc, 90) > 20.0


def test_rotating_scanner_scan_size_in_a_family_scene() -> None:
    for seed in range(10):
        fs = draw("no-reflector", seed)
        if isinstance(fs.sensor, SensorModel):
            sim = fs.simulate()
            assert 100_000 < len(sim.scan) < 140_000  # ≈ 115k beams a half turn, some echoes
            assert sim.scan.beam is not None
            return
    pytest.fail("no Hokuyo scene among the first 10 seeds")


def test_spinning_lidar_reports_the_second_strongest_when_the_last_is_strongest() -> None:
    """A mirror at x = 2 before the sensor, a wall behind the sensor at x = -3: at oblique
    incidence the faint dust echo of the mirror comes first, the bright phantom of the wall
    (the strongest, and the last) second."""
    scene = Scene.from_dict(
        {
            "name": "mirror",
            "sensor": {"position": [0.0, 0.0, 0.0]},
            "materials": {
                "wall": {"type": "diffuse", "reflectivity": 0.8},
                "mirror": {"type": "mirror", "dust": 0.05},
            },
            "objects": [
                {"type": "rectangle", "center": [2.0, 0.0, 0.0], "size": [3.0, 3.0],
                 "normal": [-1, 0, 0], "material": "mirror"},
                {"type": "rectangle", "center": [-3.0, 0.0, 0.0], "size": [30.0, 30.0],
                 "normal": [1, 0, 0], "material": "wall"},
            ],
        }
    )  # fmt: skip
    sim = simulate_spinning(scene, EXACT_LIDAR, seed=0)
    scan, t = sim.scan, sim.truth
    sel = _oblique(scan.xyz, scan.origin)
    on = sel & (t.cls == TruthClass.ON_MIRROR)
    ph = sel & (t.cls == TruthClass.PHANTOM)
    assert on.sum() > 50 and ph.sum() > 50
    assert (scan.echo[on] == 1).all() and (scan.echo[ph] == 2).all()
    assert scan.intensity[on].max() < scan.intensity[ph].min()
    # The dust echo: 400 × 0.05 cos θ, the phantom 400 × 0.9² × 0.8 cos θ (clipped at 255).
    d = scan.xyz[on] - scan.origin
    cos = np.abs(d[:, 0]) / np.linalg.norm(d, axis=1)
    assert np.abs(scan.intensity[on] - 400 * 0.05 * cos).max() <= 0.5 + 1e-6
