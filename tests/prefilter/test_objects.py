import numpy as np

from reflectfilter.config import ObjectConfig, SensorProfile
from reflectfilter.prefilter.extent import joinable_near
from reflectfilter.prefilter.objects import cluster, identify_objects, ransac_plane
from reflectfilter.spatial.geometry import Plane, Rectangle


def _pane(rng: np.random.Generator, n: int = 600) -> np.ndarray:
    # 0.6 x 0.4 m pane in the plane y = 2 (tilted slightly), with 5 mm noise.
    u, v = rng.uniform(-0.3, 0.3, n), rng.uniform(-0.2, 0.2, n)
    return np.c_[u, 2.0 + 0.05 * v + rng.normal(0, 0.005, n), 0.5 + v]


def test_ransac_finds_the_plane_among_outliers() -> None:
    rng = np.random.default_rng(0)
    pts = np.vstack([_pane(rng), rng.uniform(-2, 2, (200, 3))])
    fit = ransac_plane(pts, 0.02, 200, np.random.default_rng(1))
    assert fit is not None
    plane, inliers = fit
    assert inliers[:600].mean() > 0.98 and inliers[600:].mean() < 0.1
    assert abs(abs(plane.normal @ np.array([0, 1, -0.05]) / np.hypot(1, 0.05)) - 1) < 1e-3


def test_identify_objects_known_size_and_rejects_a_line() -> None:
    rng = np.random.default_rng(2)
    pane = _pane(rng)
    edge = np.c_[rng.uniform(-1, 1, 300), np.full(300, 3.0), np.full(300, 0.2)]  # a table edge
    pts = np.vstack([pane, edge])
    ranges = np.linalg.norm(pts, axis=1)
    cfg, sensor = ObjectConfig(), SensorProfile()
    found = identify_objects(pts, ranges, np.zeros(3), cfg, sensor, np.random.default_rng(0))
    assert len(found) == 1
    rect = found[0].rectangle
    assert abs(rect.width - 0.6) < 0.03 and abs(rect.height - 0.4 * np.hypot(1, 0.05)) < 0.03
    assert rect.plane.signed_distance(np.zeros((1, 3)))[0] > 0  # normal faces the sensor
    assert set(found[0].inliers.tolist()) <= set(range(600))


def test_deterministic_by_seed() -> None:
    rng = np.random.default_rng(3)
    pts = np.vstack([_pane(rng), rng.uniform(-1, 1, (100, 3)) + [0, 2, 0]])
    ranges = np.linalg.norm(pts, axis=1)
    runs = [
        identify_objects(
            pts, ranges, np.zeros(3), ObjectConfig(), SensorProfile(), np.random.default_rng(7)
        )[0].inliers.tolist()
        for _ in range(2)
    ]
    assert runs[0] == runs[1]


def test_cluster_tolerance_follows_range() -> None:
    # Two scan lines 1.5° apart at 4 m (10.5 cm): one cluster, though 10 cm > 5 cm tolerance.
    line = np.linspace(-0.5, 0.5, 50)
    pts = np.vstack(
        [
            np.c_[line, np.full(50, 4.0), np.zeros(50)],
            np.c_[line, np.full(50, 4.0), np.full(50, 0.105)],
        ]
    )
    labels = cluster(pts, np.linalg.norm(pts, axis=1), ObjectConfig(), SensorProfile())
    assert len(set(labels.tolist())) == 1


def test_joinable_near_is_what_grow_extent_considers() -> None:
    plane = Plane(np.array([-1.0, 0, 0]), 2.0)  # x = 2
    rect = Rectangle(
        plane, np.array([2.0, 0, 0]), np.array([[0, 1.0, 0], [0, 0, 1.0]]), np.array([0.5, 0.5])
    )
    pts = np.array([[2.0, 0.9, 0.0], [2.3, 2.4, 0.0], [2.0, 3.0, 0.0]])  # 0.4, 1.9, 2.5 m out
    assert joinable_near(rect, pts, ObjectConfig()).tolist() == [True, True, False]
