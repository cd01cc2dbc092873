"""Behind an opaque mirror: a place hidden from the sensor is evidence of a real point only
for a ray that could have passed beside the mirror.

The scene, by hand: the sensor at the origin, a mirror 2 × 1 m on the plane x = 2 facing it,
a wall at x = -1 behind the sensor (seen directly, its phantoms behind the mirror land on it)
and two small boards at 0.8 m off to the sides. The point (3, -1.2, 0) behind the mirror is
reached by a ray that crosses the mirror 0.2 m inside its edge: the mirror sent it to
(1, -1.2, 0), which the sensor cannot see past its board but the mirror can (the board stands
before the sensor, not in the reflected ray's way): a phantom. The point (3, 1.47, 0) is
reached by a ray crossing 2 cm inside the edge, within half a beam spacing of it: it may have
passed beside the mirror, and its reflected place, hidden too, keeps it real.
"""

from __future__ import annotations

import numpy as np

from reflectfilter.config import BehindConfig, SensorProfile
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.behind import SightLines, decide_from_evidence, point_evidence
from reflectfilter.prefilter.evidence_cache import PointEvidence
from reflectfilter.prefilter.opaque import through_the_mirror
from reflectfilter.prefilter.pulse_cues import REAL
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.spatial.geometry import Plane, Rectangle

ORIGIN = np.zeros(3)
SENSOR = SensorProfile()  # rotating Hokuyo: 1.5° between lines
MIRROR = Rectangle(
    Plane(np.array([-1.0, 0.0, 0.0]), 2.0),  # x = 2, normal towards the sensor
    np.array([2.0, 0.0, 0.0]),
    np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    np.array([1.0, 0.5]),
)


def _board(angle_deg: float, rng: float = 0.8, half: float = 0.1) -> np.ndarray:
    """A small board facing the sensor at ``rng`` in the horizontal direction ``angle_deg``."""
    a = np.deg2rad(angle_deg)
    centre = rng * np.array([np.cos(a), np.sin(a), 0.0])
    side = np.array([-np.sin(a), np.cos(a), 0.0])
    s = np.arange(-half, half + 1e-9, 0.02)
    return np.array([centre + u * side + [0.0, 0.0, v] for u in s for v in s])


WALL = np.array([[-1.0, y, z] for y in np.arange(-1.0, 1.0, 0.04) for z in (-0.04, 0.0, 0.04)])
ROOM = np.vstack([WALL, _board(-50.2), _board(55.8)])
#: Behind the mirror: four phantoms of the wall (they land on it), the phantom whose source
#: only the mirror sees, and the real point seen beside the mirror's edge.
BEHIND = np.array(
    [[5.0, -0.4, 0.0], [5.0, -0.2, 0.0], [5.0, 0.2, 0.0], [5.0, 0.4, 0.0], [3.0, -1.2, 0.0]]
    + [[3.0, 1.47, 0.0]]
)
PHANTOM = [True, True, True, True, True, False]


def _evidence() -> PointEvidence:
    sight = SightLines(ROOM, np.ones(len(ROOM), np.float32), ORIGIN, SENSOR)
    target = IcpTarget(ROOM, 0.01)
    intensity = np.ones(len(BEHIND), np.float32)
    args = (target, sight, BehindConfig(), SENSOR, ObjectType.MIRROR, False)
    return point_evidence(MIRROR.plane, ORIGIN, BEHIND, intensity, *args)


def test_rays_through_the_mirror_by_hand() -> None:
    # Crossings at y = -0.8 (0.2 m inside) and y = 0.98 (0.02 m inside, within half a
    # spacing at 2.2 m, 2.9 cm, plus the 2 cm margin); the wall's phantoms cross near the centre.
    through = through_the_mirror(MIRROR, BEHIND, ORIGIN, SENSOR.beam_step, 0.02)
    assert through.tolist() == [True, True, True, True, True, False]


def test_hidden_place_is_no_evidence_through_an_opaque_mirror() -> None:
    ev = _evidence()
    # Both reflected places are hidden from the sensor by their boards: real by the sensor's
    # sight alone.
    assert ev.hidden[4:].tolist() == [True, True]
    assert (ev.geometry[4:] == REAL).all()
    pulse = np.arange(len(BEHIND))
    cfg = BehindConfig()
    # Without the mirror's opacity the phantom whose source the sensor cannot see is taken
    # for real.
    before = decide_from_evidence(ev, pulse, cfg, ObjectType.MIRROR)
    assert before.phantom.tolist() == [True, True, True, True, False, False]
    through = through_the_mirror(MIRROR, BEHIND, ORIGIN, SENSOR.beam_step, 0.02)
    after = decide_from_evidence(ev, pulse, cfg, ObjectType.MIRROR, through=through)
    assert after.phantom.tolist() == PHANTOM


def test_an_opening_typed_mirror_keeps_its_hidden_points() -> None:
    # No point behind it is an image of the room (none lands): an opening, whose real points
    # behind reflect to places the sensor cannot see. Their hidden places no longer decide
    # them one by one, but the plane's share of phantoms among them is nil: real.
    ev = _evidence().take(np.array([4, 5]))
    through = through_the_mirror(MIRROR, BEHIND[4:], ORIGIN, SENSOR.beam_step, 0.02)
    d = decide_from_evidence(ev, np.arange(2), BehindConfig(), ObjectType.MIRROR, through=through)
    assert d.phantom.tolist() == [False, False]
