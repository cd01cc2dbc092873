"""The on-surface and vision-cone tests of cleanScanTuple, against geometry done by hand."""

import numpy as np
import pytest
from pydantic import ValidationError

from reflectfilter.config import CleanConfig
from reflectfilter.spatial.geometry import Plane, Rectangle, on_and_behind


def _pane() -> Rectangle:
    # 1 x 0.5 m pane in the plane y = 3, facing the sensor at the origin.
    plane = Plane(np.array([0.0, -1.0, 0.0]), 3.0)
    return Rectangle(plane, np.array([0.0, 3.0, 1.0]), np.eye(3)[[0, 2]], np.array([0.5, 0.25]))


def test_vision_cone_inside_and_outside() -> None:
    cfg = CleanConfig(plane_distance=0.05, vision_cone_margin=0.05)
    pts = np.array(
        [
            [0.0, 6.0, 2.0],  # behind, ray crosses the pane centre (z = 1 at y = 3)
            [1.0, 6.0, 2.0],  # behind, ray crosses at x = 0.5: on the edge, inside
            [1.2, 6.0, 2.0],  # crosses at x = 0.6: outside even with the margin
            [0.0, 2.0, 0.7],  # in front of the pane
            [0.0, 3.02, 1.0],  # on the plane, not behind
            [0.0, 3.08, 1.0],  # 8 cm behind: neither on it nor beyond behind_distance
        ]
    )
    on, behind = on_and_behind(_pane(), np.zeros(3), pts, np.arange(len(pts)), cfg)
    assert behind.tolist() == [True, True, False, False, False, False]
    assert on.tolist() == [False, False, False, False, True, False]


def test_margin_widens_the_cone_not_the_surface() -> None:
    rect = _pane()
    pts = np.array([[1.08, 6.0, 2.0], [0.52, 3.0, 1.0]])  # crosses at x = 0.54; on at 0.52
    idx = np.arange(2)
    on, behind = on_and_behind(rect, np.zeros(3), pts, idx, CleanConfig(vision_cone_margin=0.0))
    assert behind.tolist() == [False, False] and on.tolist() == [False, False]
    on, behind = on_and_behind(rect, np.zeros(3), pts, idx, CleanConfig(vision_cone_margin=0.05))
    assert behind.tolist() == [True, False] and on.tolist() == [False, False]


def test_nothing_is_behind_a_plane_seen_from_behind() -> None:
    pts = np.array([[0.0, 1.0, 1.0], [0.0, 6.0, 2.0]])
    _, behind = on_and_behind(_pane(), np.array([0.0, 8.0, 2.0]), pts, np.arange(2), CleanConfig())
    assert not behind.any()


def test_random_points_against_the_plane_equations() -> None:
    """Each point by the definitions: distance to the plane, the foot or the ray's crossing
    expressed in the rectangle's axes."""
    rng = np.random.default_rng(11)
    n = np.array([-0.6, 0.8, 0.0])
    plane = Plane(n, 2.0)
    axes = np.array([[0.8, 0.6, 0.0], [0.0, 0.0, 1.0]])
    centre = -2.0 * n + 0.3 * axes[0]  # on the plane
    rect = Rectangle(plane, centre, axes, np.array([0.7, 0.4]))
    pts = rng.uniform(-6, 6, (5000, 3))
    pts[:500] = centre + rng.uniform(-1, 1, (500, 2)) @ axes + rng.normal(0, 0.03, (500, 1)) * n
    idx = rng.permutation(5000)[:3000]
    cfg = CleanConfig()
    origin = np.array([0.5, 0.2, 0.1])
    on, behind = on_and_behind(rect, origin, pts, idx, cfg)
    for k, i in enumerate(idx):
        p = pts[i]
        sd = p @ n + 2.0
        foot = p - sd * n
        uv = (foot - centre) @ axes.T
        assert on[k] == (abs(sd) <= cfg.plane_distance and bool(np.all(np.abs(uv) <= rect.half)))
        s0 = origin @ n + 2.0
        if sd < -cfg.behind_distance and s0 > 0:
            cross = origin + s0 / (s0 - sd) * (p - origin)
            uv = (cross - centre) @ axes.T
            want = bool(np.all(np.abs(uv) <= rect.half + cfg.vision_cone_margin))
        else:
            want = False
        assert behind[k] == want
    assert on.any() and behind.any()


def test_plane_band_must_lie_inside_the_behind_distance() -> None:
    with pytest.raises(ValidationError, match="plane_distance must be below behind_distance"):
        CleanConfig(plane_distance=0.2, behind_distance=0.1)
