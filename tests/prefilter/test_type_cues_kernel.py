"""The crossing test's kernel against its plain numpy form, on a scene with occluders."""

from __future__ import annotations

import numpy as np

from reflectfilter.config import CheckConfig, SensorProfile
from reflectfilter.prefilter.type_cues import (
    RoomSight,
    crosses_seen_surface,
    crosses_seen_surface_reference,
)


def _room(rng: np.random.Generator) -> np.ndarray:
    """Returns of a box room 12 × 8 × 3 m around the origin, with two posts in it."""
    n = 60_000
    d = rng.normal(size=(n, 3))
    d[:, 2] *= 0.3
    d /= np.linalg.norm(d, axis=1)[:, None]
    half = np.array([6.0, 4.0, 1.5])
    t = np.min(half / np.maximum(np.abs(d), 1e-12), axis=1)
    pts = d * t[:, None]
    for cx, cy in ((2.0, 1.0), (-1.5, -2.0)):  # posts of radius 0.3 m, full height
        oc = np.array([cx, cy])
        b = d[:, :2] @ oc
        c = oc @ oc - 0.09
        disc = b * b - (d[:, :2] ** 2).sum(axis=1) * c
        hit = (disc > 0) & (b > 0)
        tp = (b - np.sqrt(np.where(hit, disc, 0))) / (d[:, :2] ** 2).sum(axis=1)
        closer = hit & (tp < t)
        t = np.where(closer, tp, t)
        pts = np.where(closer[:, None], d * t[:, None], pts)
    return pts


def test_kernel_decides_every_segment_as_the_numpy_form() -> None:
    rng = np.random.default_rng(11)
    pts = _room(rng)
    sight = RoomSight.of(pts, np.ones(len(pts), np.float32), np.zeros(3))
    cfg = CheckConfig()
    sensor = SensorProfile(line_step_deg=0.5, angular_step_deg=0.5)
    start = rng.uniform([-5.5, -3.5, -1.2], [5.5, 3.5, 1.2], (4000, 3))
    end = rng.uniform([-8.0, -6.0, -2.0], [8.0, 6.0, 2.0], (4000, 3))
    got = crosses_seen_surface(start, end, sight, cfg, sensor)
    want = crosses_seen_surface_reference(start, end, sight, cfg, sensor)
    assert np.array_equal(got, want)
    assert 0.05 < got.mean() < 0.95  # both answers occur
    for samples in (1, 2, 5):
        c = cfg.model_copy(update={"crossing_samples": samples})
        assert np.array_equal(
            crosses_seen_surface(start[:500], end[:500], sight, c, sensor),
            crosses_seen_surface_reference(start[:500], end[:500], sight, c, sensor),
        )


def test_a_room_without_returns_shows_nothing_in_any_direction() -> None:
    from reflectfilter.prefilter.type_cues import RoomSight

    room = RoomSight.of(np.zeros((0, 3)), np.zeros(0, np.float32), np.zeros(3))
    points = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    rng, low, high, src, gap = room.summary(points, 0.01, 3)
    assert rng.tolist() == [1.0, 2.0]
    assert (src == -1).all()  # no return
    assert np.isinf(low).all() and np.isinf(high).all() and np.isinf(gap).all()
    rng, first = room.look_first(points, 0.01, 3)
    assert rng.tolist() == [1.0, 2.0] and np.isinf(first).all()
