"""The room's largest planes and what a mirror on one of them implies, by hand-made geometry."""

from __future__ import annotations

import numpy as np

from reflectfilter.config import CleanConfig
from reflectfilter.prefilter.separate import mirror_band
from reflectfilter.prefilter.walls import Wall, on_walls, stands_against_a_wall
from reflectfilter.spatial.geometry import Plane, Rectangle, on_and_behind

#: A wall x = 3 facing the sensor at the origin, sampled on a 0.1 m grid over y, z in [-2, 2].
G = np.arange(-2.0, 2.01, 0.1)
WALL_POINTS = np.array([[3.0, y, z] for y in G for z in G])
WALL = Wall(Plane(np.array([-1.0, 0.0, 0.0]), 3.0), WALL_POINTS, WALL_POINTS, WALL_POINTS, 0.05)
AXES = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def _mirror(x: float) -> Rectangle:
    """A 1 × 1 m mirror on the plane x = ``x``, facing the sensor."""
    return Rectangle(
        Plane(np.array([-1.0, 0.0, 0.0]), x), np.array([x, 0.0, 0.0]), AXES, np.full(2, 0.5)
    )


def test_a_mirror_hung_on_the_wall_stands_against_it_one_before_it_does_not() -> None:
    assert stands_against_a_wall(_mirror(2.995), [WALL], 0.05)  # 5 mm proud of the wall
    assert not stands_against_a_wall(_mirror(2.0), [WALL], 0.05)  # free-standing, 1 m before
    assert not stands_against_a_wall(_mirror(3.2), [WALL], 0.05)  # behind the wall


def test_points_on_the_walls_plane_inside_its_extent() -> None:
    pts = np.array([[3.02, 0.0, 0.0], [3.2, 0.0, 0.0], [3.0, 2.5, 0.0]])
    assert on_walls(pts, np.full(3, 0.05), [WALL]).tolist() == [True, False, False]


def test_behind_a_mirror_everything_beyond_its_surface_band_is_behind() -> None:
    """A cabinet 8 cm before a mirror on x = 3 is imaged 8 cm behind it: beyond the surface
    band (5 cm), within the margin the glass keeps (10 cm)."""
    rect = _mirror(3.0)
    pts = np.array([[3.08, 0.1, 0.0], [3.2, 0.1, 0.0], [3.03, 0.1, 0.0]])
    on, behind = on_and_behind(rect, np.zeros(3), pts, np.arange(3), CleanConfig())
    assert on.tolist() == [False, False, True] and behind.tolist() == [False, True, False]
    on, behind = on_and_behind(rect, np.zeros(3), pts, np.arange(3), mirror_band(CleanConfig()))
    assert on.tolist() == [False, False, True] and behind.tolist() == [True, True, False]
