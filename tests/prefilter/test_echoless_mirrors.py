"""Mirrors without a surface echo, and an opening that is no mirror, on scans built by hand.

A clean mirror returns no echo of its own, so every beam that meets it comes back as one
echo: the phantom, the real hit point reflected across the mirror plane. A doorway in an
inner wall lets the sensor see real surfaces beyond the wall's plane. Every echo here comes
from ray–box and ray–plane intersections and the law of reflection (tests/analytic.py's
room, grid and intensity curve), so each point's truth is known without the filter.

Echoes of one beam: its footprint is five rays (the centre and four at half the beam
divergence around it); a footprint split at an edge returns the nearest and the farthest
surface as two echoes when they lie more than the sensor's echo separation apart (the
double echoes of furniture edges and door jambs), else one echo from the centre ray.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from reflectfilter import Config, Label, Pose, PreFilter
from reflectfilter.config import ObjectConfig
from reflectfilter.labels import ObjectType

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import analytic

F64 = NDArray[np.float64]
HALF_DIVERGENCE = np.deg2rad(0.125)  # half of a 0.25° beam
SEPARATION = 0.1  # echoes of one pulse closer than this merge
MIRROR_R = 0.9  # specular reflectance of the mirror
NO_HIT = 1e9


@dataclass(frozen=True)
class Room:
    """The analytic box room with solid boxes (cabinets) in it, an optional inner wall at
    ``x = wall_x`` with a rectangular doorway, and an optional mirror without dust."""

    boxes: tuple[tuple[F64, F64], ...]
    wall_x: float | None = None
    door: analytic.Rect | None = None
    mirror: analytic.Rect | None = None

    def first_hit(self, o: F64, d: F64, skip_mirror: bool = False) -> tuple[F64, F64, F64]:
        """Per ray: distance to the first surface, its Lambert factor ρ·cos θ, and whether
        that surface is the mirror (1.0) or not (0.0)."""
        t, lam = analytic.room_hit(o, d)
        mirror = np.zeros(t.shape[0])
        for lo, hi in self.boxes:
            tb, cos = _box_hit(o, d, lo, hi)
            nearer = tb < t
            t, lam = np.where(nearer, tb, t), np.where(nearer, 0.5 * cos, lam)
        if self.wall_x is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                tw = (self.wall_x - o[..., 0]) / d[:, 0]
            tw = np.where(np.isfinite(tw) & (tw > 1e-9), tw, NO_HIT)
            if self.door is not None:
                _, through = self.door.hit(o, d)
                tw = np.where(through, NO_HIT, tw)
            nearer = tw < t
            t, lam = np.where(nearer, tw, t), np.where(nearer, 0.6 * np.abs(d[:, 0]), lam)
        if self.mirror is not None and not skip_mirror:
            tm, on = self.mirror.hit(o, d)
            nearer = on & (tm < t)
            t, mirror = np.where(nearer, tm, t), np.where(nearer, 1.0, mirror)
        return t, lam, mirror


def _box_hit(o: F64, d: F64, lo: F64, hi: F64) -> tuple[F64, F64]:
    """Entry distance of each ray into the box (NO_HIT if it misses) and |cos| of the
    incidence on the entered face (the slab method)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (lo - o) / d, (hi - o) / d
    near, far = np.minimum(a, b), np.maximum(a, b)
    near = np.where(np.isnan(near), -np.inf, near)
    far = np.where(np.isnan(far), np.inf, far)
    t_in, t_out = near.max(axis=1), far.min(axis=1)
    hit = (t_in <= t_out) & (t_in > 1e-9)
    face = np.argmax(near, axis=1)
    cos = np.abs(d[np.arange(d.shape[0]), face])
    return np.where(hit, t_in, NO_HIT), cos


def _footprint(d: F64) -> list[F64]:
    """The centre ray and four rays at half the beam divergence around it."""
    side = np.cross(d, [0.0, 0.0, 1.0])
    side /= np.maximum(np.linalg.norm(side, axis=1), 1e-12)[:, None]
    up = np.cross(side, d)
    rays = [d]
    for e in (side, -side, up, -up):
        r = d + HALF_DIVERGENCE * e
        rays.append(r / np.linalg.norm(r, axis=1)[:, None])
    return rays


def _trace(room: Room, o: F64, d: F64) -> tuple[F64, F64, F64, F64]:
    """Per ray: the measured range (the whole path), its intensity, whether it is a phantom
    (1.0) and the real surface point it shows."""
    t, lam, mirror = room.first_hit(o, d)
    hit = o + d * t[:, None]
    path, true_p = t.copy(), hit.copy()
    on = mirror > 0
    if on.any():
        n = room.mirror.normal  # type: ignore[union-attr]
        refl = d[on] - 2.0 * (d[on] @ n)[:, None] * n
        s, lam_r, _ = room.first_hit(hit[on], refl, skip_mirror=True)
        path[on] = t[on] + s
        lam[on] = MIRROR_R * lam_r
        true_p[on] = hit[on] + refl * s[:, None]
    return path, lam * analytic.curve(path), mirror, true_p


def scan_of(room: Room, pose: Pose, seed: int = 0) -> analytic.AnalyticScan:
    """The Hokuyo's half-turn grid in ``room`` from ``pose``, every echo by hand."""
    rng = np.random.default_rng(seed)
    dirs_s, beam = analytic.grid((-180.0, 178.5), (-30.0, 90.0))
    dirs = dirs_s @ pose.rotation_matrix().T
    o = pose.translation
    traced = [_trace(room, o, r) for r in _footprint(dirs)]
    ranges = np.stack([p for p, _, _, _ in traced])
    near, far = np.argmin(ranges, axis=0), np.argmax(ranges, axis=0)
    cols = np.arange(dirs.shape[0])
    split = ranges[far, cols] - ranges[near, cols] > SEPARATION
    echoes = []
    for which, has in ((np.where(split, near, 0), np.ones(cols.size, bool)), (far, split)):
        path = ranges[which, cols]
        inten = np.stack([i for _, i, _, _ in traced])[which, cols] * rng.normal(1, 0.03, cols.size)
        phantom = np.stack([m for _, _, m, _ in traced])[which, cols] > 0
        true_p = np.stack([p for _, _, _, p in traced])[which, cols]
        for lab, sel in ((Label.VALID, ~phantom), (Label.MIRRORED, phantom)):
            echoes.append((has & sel & (path < 30.0), path, inten, int(lab), true_p))
    rect = room.mirror if room.mirror is not None else room.door
    assert rect is not None
    return analytic._assemble(pose, dirs, beam, echoes, rect)


#: Two low cabinets along the side walls: their top edges split footprints into the double
#: echoes the paper's method starts from (no mirror surface gives any here).
CABINETS = (
    (np.array([-1.8, -2.0, 0.0]), np.array([0.4, -1.55, 0.9])),
    (np.array([-1.5, 1.5, 0.0]), np.array([0.8, 2.0, 0.75])),
)
#: A 0.6 × 0.8 m mirror 5 mm before the room's +x wall, its lower edge 0.8 m above the floor.
MIRROR = analytic.Rect(
    np.array([analytic.ROOM_HI[0] - 0.005, 0.2, 1.2]),
    np.array([0.0, 1.0, 0.0]),
    np.array([0.0, 0.0, 1.0]),
    0.3,
    0.4,
)
MIRROR_POSE = analytic.yaw_pose((-1.0, -0.3, 0.9), 10.0)


def test_the_hand_built_scans_are_what_they_claim() -> None:
    """No echo on the mirror; every phantom mirrors its real surface; edges split pulses."""
    s = scan_of(Room(CABINETS, mirror=MIRROR), MIRROR_POSE)
    ph = s.label == Label.MIRRORED
    assert ph.sum() > 300
    on_plane = np.abs((s.scan.xyz - MIRROR.centre) @ MIRROR.normal) < 0.02
    # A footprint (under 1 cm here) split at the mirror's border returns the wall behind.
    inside = (np.abs((s.scan.xyz - MIRROR.centre) @ MIRROR.u) < 0.3 - 0.01) & (
        np.abs((s.scan.xyz - MIRROR.centre) @ MIRROR.v) < 0.4 - 0.01
    )
    assert not (on_plane & inside).any()  # the mirror itself returns nothing
    back = MIRROR.reflect(s.scan.xyz[ph])
    off = np.linalg.norm(back - s.true_xyz[ph], axis=1)
    # Millimetre ranges; a range measured by an off-centre footprint ray is reported along
    # the beam's centre: off by half the divergence times the path (under 3 cm at 10 m).
    assert np.median(off) < 0.002 and off.max() < 0.03
    assert (s.scan.echo >= 2).sum() >= 60  # pulses split at the cabinets' edges


def test_a_mirror_without_a_surface_echo_is_found_behind_its_wall() -> None:
    scene = scan_of(Room(CABINETS, mirror=MIRROR), MIRROR_POSE)
    res = PreFilter().process(scene.scan)
    assert [o.type for o in res.objects] == [ObjectType.MIRROR]
    obj = res.objects[0]
    plane = obj.rectangle.plane
    assert abs(float(plane.normal @ MIRROR.normal)) > np.cos(np.deg2rad(1.0))
    assert abs(float(plane.signed_distance(MIRROR.centre[None, :])[0])) < 0.02
    # The rectangle: where the phantoms' rays cross the wall, within a beam spacing (3.5 m
    # away, 1.5° between lines: 9 cm) of the true mirror.
    assert np.linalg.norm(obj.rectangle.centre - MIRROR.centre) < 0.1
    assert sorted([obj.width, obj.height]) == pytest.approx([0.6, 0.8], abs=0.12)
    want = scene.label == Label.MIRRORED
    got = res.labels == Label.MIRRORED
    hit = got & want
    assert hit.sum() / want.sum() >= 0.9
    assert hit.sum() / got.sum() >= 0.97
    err = np.linalg.norm(res.corrected[hit] - scene.true_xyz[hit], axis=1)
    assert np.median(err) < 0.03
    # The room itself stays valid.
    real = scene.label == Label.VALID
    assert (res.labels[real] == Label.MIRRORED).mean() < 0.002


def test_a_scan_with_no_pulse_of_several_echoes_is_searched_too() -> None:
    """The first echo of each pulse only, as a single-return sensor reports it: Algorithm
    1's line 7 alone would end the scan there, yet the mirror, which gives no echo of its
    own, is still there to be found."""
    full = scan_of(Room(CABINETS, mirror=MIRROR), MIRROR_POSE)
    first = np.flatnonzero(full.scan.echo == 1)
    scan = full.scan.select(first)
    want = full.label[first] == Label.MIRRORED
    assert want.sum() > 300
    res = PreFilter().process(scan)
    assert [o.type for o in res.objects] == [ObjectType.MIRROR]
    hit = (res.labels == Label.MIRRORED) & want
    assert hit.sum() / want.sum() >= 0.9
    assert hit.sum() / (res.labels == Label.MIRRORED).sum() >= 0.97


def test_without_the_switch_the_paper_method_finds_nothing() -> None:
    """The paper's method needs the surface's echoes: none, no object (what the module adds)."""
    scene = scan_of(Room(CABINETS, mirror=MIRROR), MIRROR_POSE)
    cfg = Config().updated(objects={"echoless_mirrors": False})
    assert PreFilter(cfg).process(scene.scan).objects == []
    assert ObjectConfig().echoless_mirrors


#: A doorway 0.9 × 2.0 m from the floor in an inner wall across the room.
DOOR_POSE = analytic.yaw_pose((-1.2, -0.4, 1.0), 5.0)


@pytest.mark.parametrize(
    "wall_x",
    [
        # Midway: the room beyond is the mirror image of the room before it, so everything
        # seen through the doorway reflects onto the room and nothing contradicts it.
        0.5 * (analytic.ROOM_LO[0] + analytic.ROOM_HI[0]),
        # Off the middle: the far room's end wall reflects into the free space before it.
        1.0,
    ],
    ids=["symmetric", "asymmetric"],
)
def test_a_doorway_is_not_taken_for_a_mirror(wall_x: float) -> None:
    door = analytic.Rect(
        np.array([wall_x, 0.3, 1.0]),
        np.array([0.0, 1.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.45,
        1.0,
    )
    scene = scan_of(Room((CABINETS[0],), wall_x=wall_x, door=door), DOOR_POSE)
    beyond = scene.scan.xyz[:, 0] > wall_x + 0.1
    assert beyond.sum() > 1000  # the sensor sees through the doorway
    assert (scene.scan.echo >= 2).sum() >= 50  # the jambs split pulses
    res = PreFilter().process(scene.scan)
    assert res.objects == []
    assert not (res.labels == Label.MIRRORED).any()


#: A 0.8 × 1.0 m mirror standing on the floor and leaning on the room's +x wall: its foot
#: 0.1 m out from the wall, its top edge on it, so its plane is the wall's turned back by
#: arcsin(0.1 / 1.0) = 5.7° about that edge (its normal towards the room and up).
LEAN_TILT = float(np.arcsin(0.1 / 1.0))
LEAN_V = np.array([np.sin(LEAN_TILT), 0.0, np.cos(LEAN_TILT)])  # foot to top, on its plane
LEANING = analytic.Rect(
    np.array([analytic.ROOM_HI[0] - 0.1, 0.2, 0.0]) + 0.5 * LEAN_V,
    np.array([0.0, -1.0, 0.0]),
    LEAN_V,
    0.4,
    0.5,
)
#: 4 m from it, where the image of no edge of the room splits a footprint over the mirror:
#: from other places the five-ray footprints here split up to a fifth of its pulses (the
#: ceiling and the floor imaged at grazing incidence), which the transmission test reads as
#: a pane's.
LEAN_POSE = analytic.yaw_pose((-1.5, 0.5, 1.0), 10.0)


def test_a_leaning_mirror_without_a_surface_echo_is_found_on_its_own_plane() -> None:
    """Its region seen through the wall reaches the floor, as a doorway's does, and its
    image is the room reflected across its own plane, not the wall's: found all the same,
    on the tilted plane."""
    scene = scan_of(Room(CABINETS, mirror=LEANING), LEAN_POSE)
    want = scene.label == Label.MIRRORED
    assert want.sum() > 300
    assert LEANING.normal[0] < 0 and LEANING.normal[2] > 0  # facing the room, tilted up
    assert abs(LEANING.corners()[:, 2].min()) < 1e-9  # the foot on the floor
    assert LEANING.corners()[:, 0].max() == pytest.approx(analytic.ROOM_HI[0])  # top on wall
    res = PreFilter().process(scene.scan)
    assert [o.type for o in res.objects] == [ObjectType.MIRROR]
    plane = res.objects[0].rectangle.plane
    # The tilt searched in steps of 1°: within 1.5° of the true plane, 5.7° off the wall.
    assert abs(float(plane.normal @ LEANING.normal)) > np.cos(np.deg2rad(1.5))
    assert abs(float(plane.signed_distance(LEANING.centre[None, :])[0])) < 0.05
    got = res.labels == Label.MIRRORED
    hit = got & want
    assert hit.sum() / want.sum() >= 0.8
    assert hit.sum() / got.sum() >= 0.97
    err = np.linalg.norm(res.corrected[hit] - scene.true_xyz[hit], axis=1)
    assert np.median(err) < 0.05
    real = scene.label == Label.VALID
    assert (res.labels[real] == Label.MIRRORED).mean() < 0.002
