import numpy as np

from reflectfilter.config import CleanConfig
from reflectfilter.prefilter.clean import in_vision_cone, on_and_behind, on_surface
from reflectfilter.spatial.geometry import Plane, Rectangle


def _pane() -> Rectangle:
    # 1 x 0.5 m pane in the plane y = 3, facing the sensor at the origin.
    plane = Plane(np.array([0.0, -1.0, 0.0]), 3.0)
    return Rectangle(plane, np.array([0.0, 3.0, 1.0]), np.eye(3)[[0, 2]], np.array([0.5, 0.25]))


def test_vision_cone_inside_and_outside() -> None:
    rect = _pane()
    cfg = CleanConfig(plane_distance=0.05, vision_cone_margin=0.05)
    pts = np.array(
        [
            [0.0, 6.0, 2.0],  # behind, ray crosses the pane centre (z = 1 at y = 3)
            [1.0, 6.0, 2.0],  # behind, ray crosses at x = 0.5: on the edge, inside
            [1.2, 6.0, 2.0],  # crosses at x = 0.6: outside even with the margin
            [0.0, 2.0, 0.7],  # in front of the pane
            [0.0, 3.02, 1.0],  # on the plane, not behind
        ]
    )
    assert in_vision_cone(rect, np.zeros(3), pts, cfg).tolist() == [True, True, False, False, False]
    assert on_surface(rect, pts, cfg).tolist() == [False, False, False, False, True]


def test_margin_widens_the_cone() -> None:
    rect = _pane()
    pts = np.array([[1.08, 6.0, 2.0]])  # crosses at x = 0.54
    assert not in_vision_cone(rect, np.zeros(3), pts, CleanConfig(vision_cone_margin=0.0))[0]
    assert in_vision_cone(rect, np.zeros(3), pts, CleanConfig(vision_cone_margin=0.05))[0]


def test_on_and_behind_equals_the_two_tests_apart() -> None:
    rng = np.random.default_rng(11)
    plane = Plane(np.array([-0.6, 0.8, 0.0]), 2.0)
    rect = Rectangle.from_points(plane, plane.project(rng.uniform(-1, 1, (200, 3)) + [1, -1, 0]))
    pts = rng.uniform(-6, 6, (5000, 3))
    pts[:500] = plane.project(pts[:500]) + rng.normal(0, 0.03, (500, 1)) * plane.normal
    idx = rng.permutation(5000)[:3000]
    cfg = CleanConfig()
    on, behind = on_and_behind(rect, np.zeros(3), pts, idx, cfg)
    np.testing.assert_array_equal(on, on_surface(rect, pts[idx], cfg))
    np.testing.assert_array_equal(behind, in_vision_cone(rect, np.zeros(3), pts[idx], cfg))
    assert on.any() and behind.any()
    # A plane distance at or beyond the behind distance takes the two tests apart.
    wide = CleanConfig(plane_distance=0.2, behind_distance=0.1)
    on, behind = on_and_behind(rect, np.zeros(3), pts, idx, wide)
    np.testing.assert_array_equal(on, on_surface(rect, pts[idx], wide))
    np.testing.assert_array_equal(behind, in_vision_cone(rect, np.zeros(3), pts[idx], wide))
