"""A tinted pane that reflects and transmits, by hand: the truth of each point behind it
from the geometry and the light's two paths.

The pane x = 5 (reflectance R = 0.3), the sensor at the origin in front of it. A corridor's
side wall y = 1.5 runs through the pane (in front, up to 0.1 m before it, and behind), and
the room's walls x = 2 (ahead, before the pane, up to y = 0.5) and x = -1 (behind the
sensor) are parallel to it. A spinning lidar reports a calibrated reflectivity ρ cos θ (the
range taken out, the incidence not), 100 for ρ = 1 at normal incidence.

Behind the pane lie, by construction:

- the real side wall continued behind the pane, seen through it: (1 − R)² ρ cos θ of its
  own, and in the same place (one echo) the phantom of the side wall in front, R² ρ cos θ
  at the same incidence; its mirror image lands on the side wall in front;
- a phantom of the side wall where the wall behind is missing (a dark recess): R² ρ cos θ;
- phantoms of the wall x = 2 (they land where no continuation can lie);
- real points whose mirror images lie in space the sensor saw through (seen free);
- a point whose mirror image lies where the sensor saw nothing: no evidence of its own.
"""

from __future__ import annotations

import numpy as np

from reflectfilter.config import BehindConfig, CheckConfig, SensorProfile
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.behind import BehindDecision, SightLines, decide_behind
from reflectfilter.prefilter.glass_evidence import brighter_than_its_wall
from reflectfilter.prefilter.pulse_cues import NONE, PHANTOM, REAL
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.prefilter.type_cues import RoomSight
from reflectfilter.spatial.geometry import Plane

PLANE = Plane(np.array([-1.0, 0.0, 0.0]), 5.0)  # x = 5, normal towards the sensor
ORIGIN = np.zeros(3)
R = 0.3
SPINNING = SensorProfile(intensity_calibrated=True)


def _grid(fixed: int, value: float, a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
    """A wall sampled every 2 cm with coordinate ``fixed`` at ``value``."""
    u, v = np.meshgrid(np.arange(a[0], a[1] + 1e-9, 0.02), np.arange(b[0], b[1] + 1e-9, 0.02))
    cols = [u.ravel(), v.ravel()]
    cols.insert(fixed, np.full(u.size, value))
    return np.stack(cols, axis=1)


SIDE = _grid(1, 1.5, (0.0, 4.9), (-1.0, 1.0))  # y = 1.5, in front of the pane
#: The wall ahead ends at y = 0.5, so it hides no part of the side wall from the sensor.
AHEAD = _grid(0, 2.0, (-1.0, 0.5), (-1.0, 1.0))
ROOM = np.vstack([AHEAD, _grid(0, -1.0, (-1.0, 1.0), (-1.0, 1.0)), SIDE])


def _lambert(points: np.ndarray, normal_axis: int) -> np.ndarray:
    """ρ cos θ × 100 for ρ = 1, seen from the origin, of a surface normal to an axis."""
    return 100.0 * np.abs(points[:, normal_axis]) / np.linalg.norm(points, axis=1)


ROOM_I = np.r_[np.full(len(ROOM) - len(SIDE), 60.0), _lambert(SIDE, 1)].astype(np.float32)

#: The side wall behind the pane, seen through it (with its phantom in the same place).
CONTINUED = np.array([[x, 1.5, z] for x in (6.5, 7.0, 7.5, 8.0) for z in (-0.3, 0.0, 0.3)])
#: A phantom of the side wall where no wall stands behind the pane.
RECESS = np.array([[7.2, 1.5, 0.6], [7.8, 1.5, 0.6]])
#: Phantoms of the wall x = 2 (reflected onto it).
LANDING = np.array([[8.0, 0.1, 0.0], [8.0, -0.2, 0.1], [8.0, 0.3, -0.2]])
#: Real points behind whose mirror images lie before the wall x = 2: seen free.
SEEN_FREE = np.array([[9.5, 0.05, 0.0], [9.5, -0.1, 0.1]])
#: Reflected far above, where the sensor has no return.
UNSEEN = np.array([[8.0, 0.0, 9.0]])

BEHIND = np.vstack([CONTINUED, RECESS, LANDING, SEEN_FREE, UNSEEN])
#: By construction; the unseen point's (last) is not known from what the sensor saw.
TRUE_PHANTOM = np.r_[np.zeros(len(CONTINUED)), np.ones(len(RECESS) + len(LANDING)), 0, 0, 0]
INTENSITY = np.r_[
    ((1 - R) ** 2 + R**2) * _lambert(CONTINUED, 1),
    R**2 * _lambert(RECESS, 1),
    R**2 * 60.0 * np.ones(len(LANDING)),
    np.full(len(SEEN_FREE) + len(UNSEEN), 30.0),
].astype(np.float32)


def _decide(behind: np.ndarray, intensity: np.ndarray, cfg: BehindConfig) -> BehindDecision:
    n = len(behind)
    return decide_behind(
        PLANE,
        ORIGIN,
        behind,
        intensity,
        np.arange(n),
        IcpTarget(ROOM, 0.01),
        SightLines(ROOM, ROOM_I, ORIGIN, SPINNING),
        cfg,
        SPINNING,
        ObjectType.GLASS,
        RoomSight.of(ROOM, ROOM_I, ORIGIN),
        CheckConfig(),
    )


def test_the_wall_seen_through_a_tinted_pane_is_real_by_its_brightness_at_its_incidence() -> None:
    """The continued wall lands on the side wall in front (its mirror image), where its
    phantom would lie too. Against the source as measured it is dim (seen more obliquely
    from farther: 0.58 × cos θ_p / cos θ_q, 0.18–0.33 of it, below the 0.35 of a landing
    too bright for a reflection); carried to the point's own incidence it is 0.58 of
    its source, where a phantom there is R² = 0.09: real. The recess's phantoms are 0.09 of
    theirs: dim, phantoms. Each decided on its own evidence."""
    d = _decide(BEHIND, INTENSITY, BehindConfig())
    n_c = len(CONTINUED)
    assert (d.geometry[:n_c] == NONE).all()  # a landing that continues: no geometric evidence
    assert (d.intensity[:n_c] == REAL).all()
    assert (d.geometry[n_c : n_c + len(RECESS) + len(LANDING)] == PHANTOM).all()
    assert (d.geometry[-3:-1] == REAL).all()
    # Every point with evidence of its own as the light's paths make it (the last has none).
    assert d.phantom[:-1].tolist() == TRUE_PHANTOM[:-1].astype(bool).tolist()
    assert not d.phantom[:n_c].any() and d.phantom[n_c : n_c + 5].all()


def test_a_point_without_evidence_behind_a_pane_of_mixed_share_is_unresolved() -> None:
    """Of the points decided by geometry, 5 of 7 are phantoms (the recess and the wall
    x = 2 against the two seen free): a share of 0.71, within neither 0.2 (``guess_share``)
    of 0 nor of 1.
    The point reflected where the sensor saw nothing has no evidence of its own: unresolved,
    neither phantom nor real; the prior decided it a phantom before (``guess_share`` 0.5).
    Behind a pane that nearly only reflects (no point seen free: share 1) it takes the
    prior."""
    cfg = BehindConfig(guess_share=0.2)
    d = _decide(BEHIND, INTENSITY, cfg)
    assert abs(d.phantom_share - 5 / 7) < 1e-9
    assert d.unresolved.tolist() == [False] * (len(BEHIND) - 1) + [True]
    assert not d.phantom[-1]
    old = _decide(BEHIND, INTENSITY, BehindConfig(guess_share=0.5))
    assert not old.unresolved.any() and old.phantom[-1]
    mostly = np.r_[: len(BEHIND) - 3, len(BEHIND) - 1]  # without the two seen free
    d = _decide(BEHIND[mostly], INTENSITY[mostly], cfg)
    assert d.phantom_share == 1.0
    assert not d.unresolved.any() and d.phantom[-1]


def test_a_continued_wall_whose_image_the_sensor_did_not_see_is_told_by_the_walls_brightness() -> (
    None
):
    """The side wall in front measured only up to x = 2.5 (a cabinet hid the rest from the
    sensor): the point (7.2, 1.5, 0) behind the pane images (2.8, 1.5, 0), where the sensor
    has no return. The wall's nearest return on its plane, 0.3 m off at (2.5, 1.5, 0),
    carried to the point's own incidence, is the bound: the continuation seen through the
    pane ((1 − R)² + R² = 0.58 of it) is brighter than 0.35 of it, a phantom of the wall
    (R² = 0.09) is not. Without a return on the wall within a metre: no evidence."""
    seen = SIDE[SIDE[:, 0] <= 2.5]
    sight = RoomSight.of(seen, _lambert(seen, 1).astype(np.float32), ORIGIN)
    pts = np.array([[7.2, 1.5, 0.0], [7.2, 1.5, 0.0], [9.0, 1.5, 0.0]])
    q = PLANE.reflect(pts)
    lit = _lambert(pts, 1)
    intensity = (np.array([(1 - R) ** 2 + R**2, R**2, 1.0]) * lit).astype(np.float32)
    normal = np.tile([0.0, 1.0, 0.0], (3, 1))
    tol = np.full(3, 0.1)
    got = brighter_than_its_wall(pts, q, normal, intensity, sight, SPINNING, tol)
    # The last images (1, 1.5, 0), seen: its nearest return lies on it, and it is as bright.
    assert got.tolist() == [True, False, True]
    far = np.array([[5.5, 1.5, 0.0]])  # images (4.5, 1.5, 0): 2 m from the wall's returns
    assert not brighter_than_its_wall(
        far, PLANE.reflect(far), normal[:1], intensity[:1], sight, SPINNING, tol[:1]
    )[0]
    raw = SensorProfile()
    assert not brighter_than_its_wall(pts, q, normal, intensity, sight, raw, tol).any()
