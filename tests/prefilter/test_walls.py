"""The room's largest planes and what a mirror on one of them implies, by hand-made geometry."""

from __future__ import annotations

import numpy as np

from reflectfilter.config import CleanConfig, Config
from reflectfilter.prefilter.separate import mirror_band
from reflectfilter.prefilter.walls import (
    Wall,
    _column_counts,
    _within,
    on_walls,
    room_walls,
    stands_against_a_wall,
)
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


def _box_room_sample(rng: np.random.Generator, origin: np.ndarray, size: np.ndarray) -> np.ndarray:
    """What a sensor at ``origin`` samples of a box room ``[0, size]``: rays in directions
    uniform on the sphere to the face they meet, on a 5 cm voxel grid (as the room's
    registration target is). Faces far away hold few samples: they are seen under a small
    solid angle."""
    d = rng.normal(size=(40000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d < 0, -origin / d, (size - origin) / d)
    t = np.where(d == 0, np.inf, t).min(axis=1)
    cells = np.unique(np.floor((origin + t[:, None] * d) / 0.05).astype(np.int64), axis=0)
    out: np.ndarray = (cells + 0.5) * 0.05
    return out


def test_the_far_end_wall_of_a_long_room_is_among_its_walls() -> None:
    """A 7 × 3 × 2.5 m room seen from 6.2 m along it: the end wall x = 0 holds about 2 % of
    the sample (3 × 2.5 m at 6 m), and must be found as a wall whatever the draw."""
    size, origin = np.array([7.0, 3.0, 2.5]), np.array([6.2, 1.5, 0.6])
    for seed in range(20):
        points = _box_room_sample(np.random.default_rng(seed), origin, size)
        walls = room_walls(points, origin, Config(), np.random.default_rng(seed))
        end = [w for w in walls if abs(w.plane.normal[0]) > 0.99 and abs(w.on[:, 0].mean()) < 0.1]
        assert len(end) == 1, seed


def test_a_pane_standing_on_the_floor_does_not_stand_against_it() -> None:
    """A vertical 1 × 1 m rectangle whose lower edge is on the floor z = 0 touches the
    floor's plane, 90° from its own: no wall it stands against (it would make everything
    beyond it that no wall bounds "inside the room")."""
    floor_points = np.array([[x, y, 0.0] for x in G + 2.0 for y in G])
    floor = Wall(
        Plane(np.array([0.0, 0.0, 1.0]), 0.0), floor_points, floor_points, floor_points, 0.05
    )
    on_floor = Rectangle(
        Plane(np.array([-1.0, 0.0, 0.0]), 2.0), np.array([2.0, 0.0, 0.5]), AXES, np.full(2, 0.5)
    )
    assert not stands_against_a_wall(on_floor, [floor], 0.05)


def test_the_hypotheses_table_and_its_counts_are_numpys() -> None:
    """The compiled point × plane table and its column counts against numpy's distance
    matrix, on planes through the points (many exactly at the band's edge are not: the
    points are drawn off it)."""
    rng = np.random.default_rng(5)
    sample = rng.uniform(-3, 3, (700, 3))
    normals = rng.normal(size=(64, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    offsets = -np.einsum("ij,ij->i", normals, sample[:64])
    close = _within(sample, normals, offsets, 0.05)
    np.testing.assert_array_equal(close, np.abs(sample @ normals.T + offsets) <= 0.05)
    rows = np.flatnonzero(rng.random(700) < 0.3)
    np.testing.assert_array_equal(_column_counts(close, rows), close[rows].sum(axis=0))
    assert (close[np.arange(64), np.arange(64)]).all()  # each plane holds its own point
