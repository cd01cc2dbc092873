"""cleanScanTuple: the labels and corrected points of an object's points."""

import numpy as np

from reflectfilter.labels import Label, ObjectType
from reflectfilter.prefilter.clean import clean_scan_tuple
from reflectfilter.prefilter.objects import DetectedObject
from reflectfilter.spatial.geometry import Plane, Rectangle

PLANE = Plane(np.array([-1.0, 0, 0]), 5.0)  # x = 5, the sensor at the origin in front


def test_clean_scan_tuple_labels_per_point() -> None:
    xyz = np.array([[5.0, 0.0, 0.0], [8.0, 0.0, 0.0], [12.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    rect = Rectangle(PLANE, np.array([5.0, 0, 0]), np.eye(3)[[1, 2]], np.array([1.0, 1.0]))
    obj = DetectedObject(
        0,
        ObjectType.GLASS,
        rect,
        None,  # type: ignore[arg-type]  # the checks are not read when labelling
        np.array([0]),
        np.array([1, 2]),
        np.array([True, False]),
    )
    labels = np.zeros(4, np.uint8)
    corrected = xyz.copy()
    clean_scan_tuple(labels, corrected, xyz, [obj])
    assert labels.tolist() == [Label.GLASS_SURFACE, Label.MIRRORED, Label.BEHIND_GLASS, 0]
    assert corrected[1].tolist() == [2.0, 0.0, 0.0]  # reflected back onto the wall
    assert corrected[2].tolist() == xyz[2].tolist()
    # Without the per-point mask: the paper's rule, every point behind takes the type.
    paper = DetectedObject(0, ObjectType.GLASS, rect, None, np.array([0]), np.array([1, 2]))  # type: ignore[arg-type]
    labels[:] = 0
    clean_scan_tuple(labels, xyz.copy(), xyz, [paper])
    assert labels.tolist() == [Label.GLASS_SURFACE, Label.BEHIND_GLASS, Label.BEHIND_GLASS, 0]
