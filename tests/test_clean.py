import numpy as np

from reflectfilter.clean import in_vision_cone, on_surface
from reflectfilter.config import CleanConfig
from reflectfilter.geometry import Plane, Rectangle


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
