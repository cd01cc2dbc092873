"""The pre-filter on scans whose answer is computed by geometry in the test (tests/analytic.py).

No simulator and no output of the filter is the truth here: each echo's label and, for a
phantom, the real surface it shows are known from the ray–plane construction of the scene.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from reflectfilter import Config, Label, Pose, PreFilter
from reflectfilter.labels import ObjectType

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import analytic

POSES = {
    "default": None,
    "lower, turned": analytic.yaw_pose((0.0, -0.5, 0.6), 30.0),
}
#: Seen from here 7 % of the mirror image lands on the floor inside the blind cone below the
#: sensor (more than 30° down), where the room has no point: point-to-point ICP with its
#: 0.5 m correspondence distance is dragged 0.28 m and 4.5° off and votes glass (with 0.1 or
#: 0.2 m it converges within 2 cm and votes mirror).
BLIND_CONE_POSE = analytic.yaw_pose((0.8, 0.3, 1.0), -20.0)
PAPER_RULE = Config().updated(behind={"per_point": False})


def _recall_precision(got: np.ndarray, want: np.ndarray) -> tuple[float, float]:
    hit = int((got & want).sum())
    return hit / max(int(want.sum()), 1), hit / max(int(got.sum()), 1)


def test_the_scenes_are_what_they_claim() -> None:
    """The construction itself: phantoms mirror their real surface, pane echoes are few."""
    m = analytic.mirror_scene()
    ph = m.label == Label.MIRRORED
    assert ph.sum() > 500
    # Reflected across the mirror plane, a phantom lands on its real hit point (mm rounding).
    back = m.rect.reflect(m.scan.xyz[ph])
    assert np.abs(back - m.true_xyz[ph]).max() < 2e-3
    side = (m.scan.xyz[ph] - m.rect.centre) @ m.rect.normal
    assert (
        np.sign(side) != np.sign((m.scan.viewpoint.translation - m.rect.centre) @ m.rect.normal)
    ).all()
    # The real hit points lie on the room's walls.
    on_wall = np.isclose(m.true_xyz[ph], analytic.ROOM_LO, atol=1e-6) | np.isclose(
        m.true_xyz[ph], analytic.ROOM_HI, atol=1e-6
    )
    assert on_wall.any(axis=1).all()
    # Every phantom is the second echo of a pulse whose first is on the mirror.
    assert (m.scan.echo[ph] == 2).all()
    assert (m.label[np.flatnonzero(ph) - 1] == Label.MIRROR_SURFACE).all()
    # Ranges are whole millimetres from the sensor.
    r = m.scan.ranges()
    assert np.abs(r * 1000 - np.round(r * 1000)).max() < 1e-6

    g = analytic.pane_scene()
    seen = (g.label == Label.GLASS_SURFACE).sum()
    through = (g.label == Label.BEHIND_GLASS).sum()
    assert 0.01 < seen / through < 0.05  # the pane is seen only near perpendicular incidence
    assert (g.scan.intensity[g.label == Label.GLASS_SURFACE] < 700).all()


@pytest.mark.parametrize("pose", POSES.values(), ids=POSES.keys())
def test_plane_mirror_and_the_room_it_reflects(pose: object) -> None:
    scene = analytic.mirror_scene(pose)  # type: ignore[arg-type]
    res = PreFilter().process(scene.scan)
    assert [o.type for o in res.objects] == [ObjectType.MIRROR]
    want = scene.label == Label.MIRRORED
    got = res.labels == Label.MIRRORED
    recall, precision = _recall_precision(got, want)
    assert recall >= 0.95 and precision >= 0.95, (recall, precision)
    # A correctly labelled phantom is moved back onto its real surface.
    hit = got & want
    err = np.linalg.norm(res.corrected[hit] - scene.true_xyz[hit], axis=1)
    assert np.median(err) < 0.03, np.median(err)
    assert np.percentile(err, 95) < 0.06
    # Every other point keeps its position exactly.
    np.testing.assert_array_equal(res.corrected[~got], scene.scan.xyz[~got])
    # The dust on the mirror is its surface; the room stays valid.
    dust = scene.label == Label.MIRROR_SURFACE
    assert np.mean(res.labels[dust] == Label.MIRROR_SURFACE) >= 0.95
    room = scene.label == Label.VALID
    assert np.mean(res.labels[room] == Label.VALID) >= 0.99
    # The rectangle found is the mirror's (60 × 80 cm) within a beam spacing or two.
    obj = res.objects[0]
    assert abs(max(obj.width, obj.height) - 0.8) < 0.08
    assert abs(min(obj.width, obj.height) - 0.6) < 0.08
    normal = obj.rectangle.plane.normal
    assert abs(abs(float(normal @ scene.rect.normal)) - 1.0) < 1e-3


def test_mirror_whose_image_falls_partly_where_the_sensor_never_looked() -> None:
    """The point-to-point ICP is dragged off here (see BLIND_CONE_POSE); the reflection
    geometry, which moves nothing, still sees the image land on the room."""
    scene = analytic.mirror_scene(BLIND_CONE_POSE)
    v = scene.true_xyz[scene.label == Label.MIRRORED] - BLIND_CONE_POSE.translation
    assert np.mean(v[:, 2] < -np.tan(np.deg2rad(30.0)) * np.hypot(v[:, 0], v[:, 1])) > 0.05
    res = PreFilter().process(scene.scan)
    assert [o.type for o in res.objects] == [ObjectType.MIRROR]


#: A corridor (metres) closed across by a clear pane at x = CORRIDOR_PANE_X that goes on
#: behind it, longer behind than in front (its end walls do not mirror onto each other).
CORRIDOR_LO, CORRIDOR_HI = np.array([-2.0, -1.2, 0.0]), np.array([12.0, 1.3, 2.5])
CORRIDOR_PANE_X = 4.0
CORRIDOR_POSES = {
    "on the axis": analytic.yaw_pose((1.5, 0.2, 0.9), 0.0),
    "near, turned": analytic.yaw_pose((2.0, -0.3, 1.1), 12.0),
    "far, low, turned": analytic.yaw_pose((0.5, 0.4, 0.7), -20.0),
}


def _corridor_hit(origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance along each ray to the corridor's face it meets and its Lambert factor."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dirs < 0, (CORRIDOR_LO - origin) / dirs, (CORRIDOR_HI - origin) / dirs)
    t = np.where(dirs == 0, np.inf, t)
    axis = np.argmin(t, axis=1)
    rows = np.arange(dirs.shape[0])
    face = 2 * axis + (dirs[rows, axis] > 0)
    return t[rows, axis], analytic.ROOM_RHO[face] * np.abs(dirs[rows, axis])


def corridor_scene(pose: Pose, seed: int = 0) -> analytic.AnalyticScan:
    """The clear pane across the corridor, built as ``analytic.pane_scene`` builds its pane:
    a weak echo of the pane within 4° of its normal, and every beam through it measures the
    corridor behind at (1 − R)² of its brightness."""
    rng = np.random.default_rng(seed)
    dirs_s, beam = analytic.grid((-180.0, 178.5), (-30.0, 90.0))
    dirs = dirs_s @ pose.rotation_matrix().T
    o = pose.translation
    pane = analytic.Rect(
        np.array([CORRIDOR_PANE_X, *(0.5 * (CORRIDOR_LO + CORRIDOR_HI))[1:]]),
        np.array([0.0, 1.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.5 * float(CORRIDOR_HI[1] - CORRIDOR_LO[1]),
        0.5 * float(CORRIDOR_HI[2] - CORRIDOR_LO[2]),
    )
    n = dirs.shape[0]
    wall_t, wall_f = _corridor_hit(o, dirs)
    tp, through = pane.hit(o, dirs)
    through &= tp < wall_t
    seen = through & (np.abs(dirs @ pane.normal) >= np.cos(np.deg2rad(4.0)))
    loss = np.where(through, (1.0 - analytic.PANE_R) ** 2, 1.0)
    bright = wall_f * analytic.curve(wall_t) * rng.normal(1.0, 0.03, n)
    zeros = np.zeros((n, 3))
    echoes = [
        (seen, tp, rng.uniform(150.0, 600.0, n), Label.GLASS_SURFACE, zeros),
        (~through, wall_t, bright, Label.VALID, zeros),
        (through, wall_t, loss * bright, Label.BEHIND_GLASS, zeros),
    ]
    return analytic._assemble(pose, dirs, beam, echoes, pane)


@pytest.mark.parametrize("pose", CORRIDOR_POSES.values(), ids=CORRIDOR_POSES.keys())
def test_clear_pane_across_a_corridor_keeps_the_corridor_behind(pose: Pose) -> None:
    """Behind a pane across a corridor every real point, reflected across the pane, lies on
    the corridor's walls, floor or ceiling in front of it (they run perpendicular to it), so
    that the reflection lands is no evidence of a phantom there: all of them are real."""
    scene = corridor_scene(pose)
    behind = scene.label == Label.BEHIND_GLASS
    assert behind.sum() > 2000
    # The construction: most real points behind mirror onto the corridor's faces in front.
    back = scene.rect.reflect(scene.scan.xyz[behind])
    on_face = np.isclose(back, CORRIDOR_LO, atol=2e-3) | np.isclose(back, CORRIDOR_HI, atol=2e-3)
    assert np.mean(on_face.any(axis=1) & (back[:, 0] > CORRIDOR_LO[0])) > 0.5
    res = PreFilter().process(scene.scan)
    assert res.objects and all(o.type is ObjectType.GLASS for o in res.objects)
    labels = res.labels
    assert np.isin(labels[behind], [Label.VALID, Label.BEHIND_GLASS]).mean() >= 0.99
    assert np.mean(labels[behind] == Label.MIRRORED) <= 0.01
    on = scene.label == Label.GLASS_SURFACE
    assert np.mean(labels[on] == Label.GLASS_SURFACE) >= 0.95
    assert np.mean(labels[scene.label == Label.VALID] == Label.VALID) >= 0.99
    # Only what is labelled a phantom moves.
    kept = labels != Label.MIRRORED
    np.testing.assert_array_equal(res.corrected[kept], scene.scan.xyz[kept])


def _check_pane(scene: analytic.AnalyticScan, labels: np.ndarray) -> None:
    """What a pane with a wall behind must give, whichever rule decides behind it."""
    on = scene.label == Label.GLASS_SURFACE
    assert np.mean(labels[on] == Label.GLASS_SURFACE) >= 0.95
    assert (labels == Label.GLASS_SURFACE).sum() <= on.sum() * 1.1
    behind = scene.label == Label.BEHIND_GLASS
    # Behind glass is real: kept (valid or behind glass), never a phantom.
    assert np.isin(labels[behind], [Label.VALID, Label.BEHIND_GLASS]).mean() >= 0.99
    assert np.mean(labels[behind] == Label.MIRRORED) <= 0.01
    # The pulses that met the pane: their transmitted echo is behind the detected glass.
    second = behind & (scene.scan.echo == 2)
    assert second.sum() == on.sum()
    assert np.mean(labels[second] == Label.BEHIND_GLASS) >= 0.95
    room = scene.label == Label.VALID
    assert np.mean(labels[room] == Label.VALID) >= 0.99
    assert not (labels == Label.MIRRORED).any()


def test_pane_with_a_wall_behind() -> None:
    scene = analytic.pane_scene()
    res = PreFilter().process(scene.scan)
    assert res.objects and all(o.type is ObjectType.GLASS for o in res.objects)
    _check_pane(scene, res.labels)
    # Nothing behind glass moves.
    np.testing.assert_array_equal(res.corrected, scene.scan.xyz)
    # The patch seen is the perpendicular lobe: about 2 · 1.5 m · tan 4° wide, on the pane.
    obj = res.objects[0]
    lobe = 2 * 1.5 * np.tan(np.deg2rad(4.0))
    assert max(obj.width, obj.height) < 2 * lobe
    corners = obj.rectangle.corners()
    assert np.abs((corners - scene.rect.centre) @ scene.rect.normal).max() < 0.02


def test_paper_rule_and_per_point_rule_on_the_same_pane() -> None:
    scene = analytic.pane_scene()
    per_point = PreFilter().process(scene.scan)
    paper = PreFilter(PAPER_RULE).process(scene.scan)
    for res in (per_point, paper):
        assert [o.type for o in res.objects] == [ObjectType.GLASS]
        _check_pane(scene, res.labels)
    # The paper's rule: every point behind a glass plane in its vision cone is behind glass;
    # the per-point decision finds no phantom there either, so the two agree.
    np.testing.assert_array_equal(per_point.labels, paper.labels)


def test_a_mullion_in_the_pane_stays_valid() -> None:
    """An opaque bar through a pane, in its plane, inside the pane's outline: each beam that
    meets it returns one echo and ends there, where the pane's pulses go on behind it. Its
    echoes are a real surface, not the pane (the raw brightness of the two overlaps: the
    pane's echoes here 150–600, the bar's about 0.6 · cos · I(d) ≈ 2500)."""
    scene = analytic.pane_scene(lobe_deg=90.0, mullion=0.1)
    bar = (scene.label == Label.VALID) & (
        np.abs(scene.rect.normal @ (scene.scan.xyz - scene.rect.centre).T) < 1e-3
    )
    assert bar.sum() > 100
    res = PreFilter().process(scene.scan)
    assert [o.type for o in res.objects] == [ObjectType.GLASS]
    # The detected pane spans the bar: its outline holds both halves of the pane.
    obj = res.objects[0]
    assert obj.width > 1.0
    labels = res.labels
    assert np.mean(labels[bar] == Label.VALID) >= 0.99
    on = scene.label == Label.GLASS_SURFACE
    assert np.mean(labels[on] == Label.GLASS_SURFACE) >= 0.95
    real = np.isin(scene.label, [Label.VALID, Label.BEHIND_GLASS])
    assert np.isin(labels[real], [Label.VALID, Label.BEHIND_GLASS]).mean() >= 0.99
    assert not (labels == Label.MIRRORED).any()


def _check_tinted_pane(
    scene: analytic.AnalyticScan, labels: np.ndarray, corrected: np.ndarray
) -> None:
    """What a pane that reflects and transmits must give: the real points behind it kept,
    its phantoms labelled mirrored and moved back to within 5 cm of their real surface."""
    want = scene.label == Label.MIRRORED
    behind = scene.label == Label.BEHIND_GLASS
    kept = np.isin(labels[behind], [Label.VALID, Label.BEHIND_GLASS]).mean()
    recall, precision = _recall_precision(labels == Label.MIRRORED, want)
    hit = (labels == Label.MIRRORED) & want
    err = np.linalg.norm(corrected[hit] - scene.true_xyz[hit], axis=1)
    assert kept >= 0.95 and recall >= 0.9 and precision >= 0.9, (kept, recall, precision)
    assert np.median(err) < 0.05


def _check_pane_found_as_glass(scene: analytic.AnalyticScan) -> None:
    """The pane found on its own plane (within 2 cm at its centre, 1° in its normal), one
    object, typed glass, and what it reflects and transmits as :func:`_check_tinted_pane`."""
    res = PreFilter().process(scene.scan)
    on_pane = [
        o
        for o in res.objects
        if abs(o.rectangle.plane.signed_distance(scene.rect.centre[None, :])[0]) < 0.02
    ]
    assert [o.type for o in on_pane] == [ObjectType.GLASS]
    assert abs(on_pane[0].rectangle.plane.normal @ scene.rect.normal) > np.cos(np.deg2rad(1.0))
    _check_tinted_pane(scene, res.labels, res.corrected)


def test_a_tinted_pane_seen_through_to_the_wall_behind_it_is_found() -> None:
    """A pane of normal reflectance R = 0.3: its phantoms return R² = 0.09 of their source
    (out and back by the pane). It echoes only within 4° of its normal (a spot about 0.2 m
    across, 129 echoes), so the wall 1 m behind it, the first echo of every other pulse
    through it, is the larger plane and is found first; the pane must still be found on its
    own plane (x = 1.5, the sensor's yaw −10° turning it in the sensor's frame), typed
    glass, its phantoms labelled mirrored and moved back to the room, the wall kept."""
    scene = analytic.pane_scene(reflectance=0.09)
    want = scene.label == Label.MIRRORED
    assert want.sum() > 1000
    _check_pane_found_as_glass(scene)


def test_a_tinted_window_without_an_echo_of_its_own_is_found_on_its_wall() -> None:
    """A window of R² = 0.09 set in a wall across the room at x = 1.5 that returns no echo
    of its own (seen 10° or more off its normal everywhere, no specular spot): no pulse
    marks its plane, so the only candidate is the room's far wall seen through it (x = 2.5,
    the nearest echo of every pulse through the window), with the phantoms behind it. The
    wall it is set in is one of the room's planes: on it, the window must be found, typed
    glass, its phantoms labelled mirrored and moved back to the room, the far wall kept."""
    scene = analytic.pane_scene(reflectance=0.09, lobe_deg=0.0, partition=True)
    assert not (scene.label == Label.GLASS_SURFACE).any()
    assert (scene.label == Label.MIRRORED).sum() > 1000
    _check_pane_found_as_glass(scene)


@pytest.mark.xfail(
    strict=True,
    reason="phantoms of 0.2 times their source are brighter than a pane of R <= 0.35 reflects "
    "(R² <= 0.12): on the floor, ceiling and side walls continued through the pane they are "
    "no evidence of an image, and the wall behind is not taken for one seen through the pane",
)
def test_tinted_pane_phantoms_are_told_from_the_wall_behind() -> None:
    """A pane whose phantoms return 20 % of their source (R ≈ 0.45 out and back: brighter
    than tinted glass): behind it lie the room's phantoms and the real wall."""
    scene = analytic.pane_scene(reflectance=0.2)
    want = scene.label == Label.MIRRORED
    assert want.sum() > 1000
    res = PreFilter().process(scene.scan)
    _check_tinted_pane(scene, res.labels, res.corrected)


def test_paper_rule_on_the_mirror() -> None:
    """Behind a pure mirror every point is a phantom: the paper's rule is right there too."""
    scene = analytic.mirror_scene()
    res = PreFilter(PAPER_RULE).process(scene.scan)
    recall, precision = _recall_precision(
        res.labels == Label.MIRRORED, scene.label == Label.MIRRORED
    )
    assert recall >= 0.95 and precision >= 0.95, (recall, precision)


def test_a_mirror_leaning_on_its_wall_leaves_the_wall_beside_it_valid() -> None:
    """A 0.6 × 1 m mirror leaning on the +x wall, its foot on the floor 0.2 m off the wall
    (tilted back by asin 0.2 = 11.5°). Beside it, its plane continued passes up to 0.2 m
    before the wall's foot and the floor there, which lie behind the plane and reflect onto
    themselves continued; no phantom lies there (what stands before the mirror's foot is the
    floor, whose image falls below it). Every phantom is found, no real point is labelled
    mirrored, and the mirror keeps its size."""
    t = np.arcsin(0.2)
    v = np.array([np.sin(t), 0.0, np.cos(t)])  # up the mirror, towards the wall
    n = np.array([-np.cos(t), 0.0, np.sin(t)])  # its face, towards the room and up
    foot = np.array([analytic.ROOM_HI[0] - 0.2, 0.1, 0.0])
    mirror = analytic.Rect(foot + 0.5 * v + 0.003 * n, np.array([0.0, 1.0, 0.0]), v, 0.3, 0.5)
    scene = analytic.mirror_scene(mirror=mirror)
    res = PreFilter().process(scene.scan)
    assert [o.type for o in res.objects] == [ObjectType.MIRROR]
    rect = res.objects[0].rectangle
    assert sorted([rect.width, rect.height]) == pytest.approx([0.6, 1.0], abs=0.1)
    recall, precision = _recall_precision(
        res.labels == Label.MIRRORED, scene.label == Label.MIRRORED
    )
    assert recall > 0.99 and precision == 1.0
