"""The evidence of each point behind a plane, kept per plane: a decision over more points on
the same plane, built from kept and new evidence, is the decision made afresh.

The scene (as in ``test_behind``): the sensor at the origin, a plane x = 5 facing it, walls
at x = 2 and x = -1 sampled on a grid. Behind the plane: points whose reflection lands on
the wall at x = 2 (phantoms), points whose reflection lies at x = 1, where the sensor saw
the wall at 2 beyond it (free: real), and points beside the walls' extent (no geometric
evidence), some sharing a pulse across the two sets asked, so that the pulse cue of the
larger set differs from the smaller's.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from reflectfilter.config import BehindConfig, CheckConfig, SensorProfile
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.behind import (
    BehindDecision,
    SightLines,
    decide_behind,
    decide_from_evidence,
    point_evidence,
)
from reflectfilter.prefilter.evidence_cache import EvidenceCache, PointEvidence
from reflectfilter.prefilter.glass_evidence import ground_of
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.prefilter.type_cues import RoomSight
from reflectfilter.spatial.geometry import Plane

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from analytic import wall_grid as _wall

PLANE = Plane(np.array([-1.0, 0.0, 0.0]), 5.0)  # x = 5
ORIGIN = np.zeros(3)
SENSOR = SensorProfile()
CFG = BehindConfig()


ROOM = np.vstack([_wall(2.0), _wall(-1.0)])
ROOM_I = np.full(len(ROOM), 100.0, np.float32)
TARGET = IcpTarget(ROOM, 0.01)
SIGHT = SightLines(ROOM, ROOM_I, ORIGIN, SENSOR)
ROOM_SIGHT = RoomSight.of(ROOM, ROOM_I, ORIGIN)

ys = np.linspace(-0.4, 0.4, 5)
# Reflected to x = 2 (on the wall), to x = 1 (seen free), and beyond the walls' extent.
LANDS = np.c_[np.full(5, 8.0), ys, np.zeros(5)]
FREE = np.c_[np.full(5, 9.0), ys, np.full(5, 0.2)]
BESIDE = np.c_[np.full(5, 8.0), np.full(5, 6.0), ys]
XYZ = np.vstack([LANDS, FREE, BESIDE])
INTENSITY = np.full(len(XYZ), 10.0, np.float32)
# Pulses: a landing point with an undecided one, a free one with an undecided one.
PULSE = np.arange(len(XYZ))
PULSE[10], PULSE[11] = PULSE[0], PULSE[5]
SMALL = np.array([0, 1, 2, 5, 6, 7, 12, 13])  # the pulse partners 10, 11 come later
LARGE = np.arange(len(XYZ))


def _fresh(idx: np.ndarray, kind: ObjectType, plane: Plane = PLANE) -> BehindDecision:
    glass = kind is ObjectType.GLASS
    return decide_behind(
        plane,
        ORIGIN,
        XYZ[idx],
        INTENSITY[idx],
        PULSE[idx],
        TARGET,
        SIGHT,
        CFG,
        SENSOR,
        kind,
        ROOM_SIGHT if glass else None,
        CheckConfig() if glass else None,
    )


class _Counted:
    """Point evidence computed on demand, remembering which points were asked."""

    def __init__(self, kind: ObjectType, plane: Plane = PLANE) -> None:
        self.kind, self.plane = kind, plane
        self.asked: list[list[int]] = []

    def __call__(self, idx: np.ndarray) -> PointEvidence:
        self.asked.append(idx.tolist())
        glass = self.kind is ObjectType.GLASS
        return point_evidence(
            self.plane,
            ORIGIN,
            XYZ[idx],
            INTENSITY[idx],
            TARGET,
            SIGHT,
            CFG,
            SENSOR,
            self.kind,
            glass,
            ROOM_SIGHT if glass else None,
            CheckConfig() if glass else None,
        )


def _same(a: BehindDecision, b: BehindDecision) -> None:
    for name in ("phantom", "score", "landing_distance", "geometry", "pulse", "intensity"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.transmitted, b.transmitted)
    assert a.phantom_share == b.phantom_share


@pytest.mark.parametrize("kind", [ObjectType.MIRROR, ObjectType.GLASS])
def test_a_larger_set_on_the_same_plane_decides_as_afresh(kind: ObjectType) -> None:
    cache, compute = EvidenceCache(), _Counted(kind)
    small = decide_from_evidence(
        cache.evidence(PLANE, kind, SMALL, compute), PULSE[SMALL], CFG, kind
    )
    _same(small, _fresh(SMALL, kind))
    # The geometry by hand: landing on the wall, seen free, no returns there.
    assert small.geometry.tolist() == [1, 1, 1, -1, -1, -1, 0, 0]
    large_ev = cache.evidence(PLANE, kind, LARGE, compute)
    large = decide_from_evidence(large_ev, PULSE[LARGE], CFG, kind)
    fresh = _fresh(LARGE, kind)
    _same(large, fresh)
    # Only the new points were asked; the pulse partners' cue is the larger set's.
    assert compute.asked == [SMALL.tolist(), sorted(set(LARGE.tolist()) - set(SMALL.tolist()))]
    assert fresh.pulse[10] == -1 and fresh.pulse[11] == 1
    assert fresh.pulse[0] == 0 and fresh.pulse[[10, 11]].tolist() != [0, 0]
    # Asked again, in another order and in part: the kept evidence, nothing computed.
    order = LARGE[::-1]
    again = decide_from_evidence(
        cache.evidence(PLANE, kind, order, compute), PULSE[order], CFG, kind
    )
    _same(again, _fresh(order, kind))
    assert len(compute.asked) == 2


def test_another_plane_or_type_computes_its_own_evidence() -> None:
    cache = EvidenceCache()
    mirror, glass = _Counted(ObjectType.MIRROR), _Counted(ObjectType.GLASS)
    cache.evidence(PLANE, ObjectType.MIRROR, SMALL, mirror)
    cache.evidence(PLANE, ObjectType.GLASS, SMALL, glass)
    assert glass.asked == [SMALL.tolist()]
    # A plane a hair off is another plane: nothing kept applies.
    off = Plane(PLANE.normal, PLANE.d + 1e-9)
    moved = _Counted(ObjectType.MIRROR, off)
    ev = cache.evidence(off, ObjectType.MIRROR, SMALL, moved)
    assert moved.asked == [SMALL.tolist()]
    np.testing.assert_array_equal(
        decide_from_evidence(ev, PULSE[SMALL], CFG, ObjectType.MIRROR).phantom,
        _fresh(SMALL, ObjectType.MIRROR, off).phantom,
    )


def test_only_the_latest_planes_are_kept() -> None:
    cache = EvidenceCache(planes=2)
    for k in range(3):
        cache.evidence(
            Plane(PLANE.normal, 5.0 + k),
            ObjectType.MIRROR,
            SMALL,
            _Counted(ObjectType.MIRROR, Plane(PLANE.normal, 5.0 + k)),
        )
    first = _Counted(ObjectType.MIRROR)
    cache.evidence(PLANE, ObjectType.MIRROR, SMALL, first)
    assert first.asked == [SMALL.tolist()]  # the oldest plane was let go


def test_the_grounds_cue_is_the_sets_though_its_inputs_are_kept() -> None:
    """The sensor 1 m above a floor z = -1 up to the pane; outside, the ground at the
    floor's height (12 points, reflected onto the floor: they land on a surface continued
    through the pane). The ground is told where most of the pulses onto the floor's
    continuation end there (:mod:`reflectfilter.prefilter.ground`): with only the last five
    ground points' pulses ending there, a set of those five is the ground, the set of all
    twelve is not. Kept per-point inputs must give each set its own answer."""
    g = np.arange(-1.0, 4.9 + 1e-9, 0.02)
    xx, yy = np.meshgrid(g, np.arange(-1.0, 1.0 + 1e-9, 0.02))
    floor = np.c_[xx.ravel(), yy.ravel(), np.full(xx.size, -1.0)]
    room = np.vstack([ROOM, floor])
    room_i = np.full(len(room), 100.0, np.float32)
    ground = np.array([[x, y, -1.0] for x in (6.0, 6.5, 7.0, 7.5) for y in (-0.4, 0.0, 0.4)])
    xyz = np.vstack([ground, np.array([[8.0, y, 0.0] for y in (-0.3, 0.0, 0.3)])])
    bright = np.r_[np.full(12, 85.0), np.full(3, 5.0)].astype(np.float32)
    last = np.r_[np.zeros(7, bool), np.ones(5, bool), np.zeros(3, bool)]
    sensor = SensorProfile(intensity_calibrated=True)
    cfg = CFG.model_copy(update={"glass_brighter_factor": 1.0})
    target, sight = IcpTarget(room, 0.01), SightLines(room, room_i, ORIGIN, sensor)
    room_sight, kind = RoomSight.of(room, room_i, ORIGIN), ObjectType.GLASS

    def fresh(idx: np.ndarray) -> BehindDecision:
        return decide_behind(
            PLANE,
            ORIGIN,
            xyz[idx],
            bright[idx],
            idx,
            target,
            sight,
            cfg,
            sensor,
            kind,
            room_sight,
            CheckConfig(),
            last=last[idx],
        )

    def compute(idx: np.ndarray) -> PointEvidence:
        return point_evidence(
            PLANE,
            ORIGIN,
            xyz[idx],
            bright[idx],
            target,
            sight,
            cfg,
            sensor,
            kind,
            True,
            room_sight,
            CheckConfig(),
        )

    cache = EvidenceCache()
    for idx in (np.r_[7:15], np.arange(15)):
        ev = cache.evidence(PLANE, kind, idx, compute)
        ground = ground_of(xyz[idx], ORIGIN, ev.lands, ev.floor, last[idx], cfg, sensor)
        kept = decide_from_evidence(ev, idx, cfg, kind, ground=ground)
        _same(kept, fresh(idx))
        np.testing.assert_array_equal(kept.ground, fresh(idx).ground)
    assert fresh(np.r_[7:15]).ground[:5].tolist() == [-1] * 5
    assert (fresh(np.arange(15)).ground == 0).all()


@pytest.mark.parametrize("kind", [ObjectType.MIRROR, ObjectType.GLASS])
def test_points_asked_out_of_order_or_twice(kind: ObjectType) -> None:
    cache, compute = EvidenceCache(), _Counted(kind)
    idx = np.array([13, 0, 13, 5, 2])
    ev = cache.evidence(PLANE, kind, idx, compute)
    _same(decide_from_evidence(ev, PULSE[idx], CFG, kind), _fresh(idx, kind))
    assert compute.asked == [[0, 2, 5, 13]]  # each point's evidence computed once
