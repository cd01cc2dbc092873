"""The scans of the history and the objects the pre-filter found in them, and their association.

Two detections of different scans are one candidate object when they lie on the same plane
(within an angle and an offset) and their rectangles overlap or come within a gap of each
other. The association is deliberately generous: a glass pane is seen in separate spots of
perpendicular incidence, one per pose, far apart on the same pane; the grid growth of
:mod:`reflectfilter.postfilter.evidence` decides where one pane ends and the next begins.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config, PostFilterConfig
from reflectfilter.labels import SURFACE_LABEL, Label, ObjectType
from reflectfilter.prefilter.objects import DetectedObject
from reflectfilter.prefilter.pipeline import Result
from reflectfilter.prefilter.pulses import pulse_ids
from reflectfilter.prefilter.range_filter import outside_box, scan_ranges
from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle, on_and_behind

#: Labels the pre-filter gives the points on an object's plane.
SURFACE_LABELS = np.array(sorted({int(v) for v in SURFACE_LABEL.values()}), np.uint8)


@dataclass(slots=True)
class ScanEntry:
    """One scan of the history (points in the common, world frame) and its pre-filter result."""

    index: int
    name: str
    scan: ScanTuple
    result: Result
    _pulse: NDArray[np.int64] | None = field(default=None, repr=False)
    _pool: NDArray[np.bool_] | None = field(default=None, repr=False)

    @property
    def origin(self) -> FloatArray:
        return self.scan.origin

    def pulse(self) -> NDArray[np.int64]:
        """Pulse id per point (echoes of one pulse share it), computed once."""
        if self._pulse is None:
            self._pulse = pulse_ids(self.scan)
        return self._pulse

    def pool(self, cfg: Config) -> NDArray[np.bool_]:
        """The points an object may claim: inside the range and outside the box filter.

        As in the pre-filter, points the outlier filter dropped are claimable too: an
        isolated phantom is still a phantom.
        """
        if self._pool is None:
            _, in_range = scan_ranges(self.scan, cfg.range_filter)
            self._pool = in_range & outside_box(self.scan.xyz, self.scan.viewpoint, cfg.box_filter)
        return self._pool


@dataclass(frozen=True, slots=True)
class Detection:
    """An object one scan's pre-filter found, with what the fusion needs from that scan.

    Self-contained, so it outlives its scan in a bounded history.
    """

    scan: int  #: index of the scan in the sequence
    name: str  #: the scan's name (file stem)
    object: DetectedObject
    origin: FloatArray  #: the sensor position of that scan
    surface: FloatArray  #: (k, 3) the points the pre-filter put on the object's plane

    @property
    def rectangle(self) -> Rectangle:
        return self.object.rectangle

    @property
    def plane(self) -> Plane:
        return self.object.rectangle.plane


def detections_of(entry: ScanEntry) -> list[Detection]:
    """The pre-filter's objects of one scan as detections.

    A detection's surface is every echo the pre-filter left on the object's plane inside
    its rectangle: the pane's own and those of its frame, mullions or the wall around a
    mirror (labelled valid), which lie in the same plane and measure it where the pane's own
    are a few spots.
    """
    out: list[Detection] = []
    labels = entry.result.labels
    on_labels = np.isin(labels, SURFACE_LABELS) | (labels == Label.VALID)
    for obj in entry.result.objects:
        idx = np.flatnonzero(on_labels)
        # Same test as the pre-filter's: the points it gave this object.
        on, _ = on_and_behind(
            obj.rectangle, entry.origin, entry.scan.xyz, idx, entry.result.config.clean
        )
        mine = entry.scan.xyz[idx[on]]
        out.append(Detection(entry.index, entry.name, obj, entry.origin.copy(), mine))
    return out


def rectangle_gap(a: Rectangle, b: Rectangle) -> float:
    """Distance between two rectangles measured in ``a``'s plane (0 when they overlap).

    ``b``'s corners are projected into ``a``'s axes; the gap is that of the two boxes there.

    >>> plane = Plane(np.array([0.0, -1, 0]), 1.0)
    >>> axes = np.array([[1.0, 0, 0], [0, 0, 1.0]])
    >>> r1 = Rectangle(plane, np.array([0.0, 1, 0]), axes, np.array([0.5, 0.5]))
    >>> r2 = Rectangle(plane, np.array([2.0, 1, 0]), axes, np.array([0.5, 0.5]))
    >>> rectangle_gap(r1, r2)
    1.0
    """
    uv = (a.plane.project(b.corners()) - a.centre) @ a.axes.T
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    gap = np.maximum(0.0, np.maximum(lo - a.half, -a.half - hi))
    return float(np.hypot(gap[0], gap[1]))


def same_object(a: Rectangle, b: Rectangle, cfg: PostFilterConfig) -> bool:
    """Whether two rectangles are views of one object (plane and extent tolerances).

    Normals face the sensor that saw each, so a pane seen from its two sides gives two
    candidates: each is fused from the scans on its own side.
    """
    if float(a.plane.normal @ b.plane.normal) <= 0.0:
        return False
    if a.plane.angle_to(b.plane) > cfg.associate_angle_deg:
        return False
    offset = max(
        abs(float(a.plane.signed_distance(b.centre[None, :])[0])),
        abs(float(b.plane.signed_distance(a.centre[None, :])[0])),
    )
    if offset > cfg.associate_offset:
        return False
    return min(rectangle_gap(a, b), rectangle_gap(b, a)) <= cfg.associate_gap


def group_detections(rects: list[Rectangle], cfg: PostFilterConfig) -> list[list[int]]:
    """Groups of indices into ``rects`` (transitive closure of :func:`same_object`)."""
    parent = list(range(len(rects)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(len(rects)):
        for j in range(i + 1, len(rects)):
            if same_object(rects[i], rects[j], cfg):
                parent[root(j)] = root(i)
    groups: dict[int, list[int]] = {}
    for i in range(len(rects)):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def fit_plane(points: FloatArray, refine: float, facing: FloatArray) -> Plane | None:
    """Least-squares plane of many views' surface points, refitted on those within ``refine``.

    ``None`` for fewer than 3 points or points on a line.
    """
    if points.shape[0] < 3:
        return None
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[1] < 1e-6 * max(float(sv[0]), 1e-12):
        return None
    plane = Plane.fit(points)
    close = np.abs(plane.signed_distance(points)) <= refine
    if close.sum() >= 3:
        plane = Plane.fit(points[close])
    return plane.facing(facing)


def mean_plane(
    detections: list[Detection], facing: FloatArray, weights: FloatArray | None = None
) -> Plane:
    """The planes of several detections averaged (by default weighted by surface points)."""
    w = (
        np.array([max(d.surface.shape[0], 1) for d in detections], dtype=np.float64)
        if weights is None
        else weights
    )
    normals = np.array([d.plane.facing(facing).normal for d in detections])
    n = (w[:, None] * normals).sum(axis=0)
    n /= np.linalg.norm(n)
    centres = np.array([d.rectangle.centre for d in detections])
    c = (w[:, None] * centres).sum(axis=0) / w.sum()
    return Plane(n, float(-n @ c))


def group_plane(detections: list[Detection], refine: float, mirror: bool = False) -> Plane:
    """The plane of a group: the views' planes averaged, refitted on all their surface points.

    The mean of the views' planes (each fitted by the pre-filter's RANSAC and refit) starts
    the refit; the refit takes the pooled surface points within ``refine`` of it, twice, so
    that a second layer (a frame, a dirty pane's scattered echoes) does not pull the plane off
    the one the views agree on. For a mirror (``mirror``), the planes its mirror-typed views
    measured by registering their phantoms onto the room (ICP ∘ reflection) are averaged,
    each weighted by the phantoms the room explained, and not refitted: a mirror's own
    surface echoes are few dust returns and a saturated spot, and a plane tilted by 0.2°
    moves phantoms 3 m behind it by 1 cm.
    """
    facing = np.mean([d.origin for d in detections], axis=0)
    if mirror:
        views = [d for d in detections if d.object.type is ObjectType.MIRROR]
        w = np.array(
            [d.object.checks.transformation.fitness * d.object.n_behind for d in views],
            dtype=np.float64,
        )
        if views and w.sum() > 0:
            return mean_plane(views, facing, w)
    start = mean_plane(detections, facing)
    centre = np.mean([d.rectangle.centre for d in detections], axis=0)[None, :]
    plane = start
    pts = np.vstack([d.surface for d in detections])
    for _ in range(2):
        close = pts[np.abs(plane.signed_distance(pts)) <= refine]
        fitted = fit_plane(close, refine, facing)
        # A refit that leaves the views (a few scattered echoes of a dirty pane, points of
        # two panes at an angle) is not trusted; the mean of the views' planes is.
        if (
            fitted is None
            or fitted.angle_to(start) > 5.0
            or abs(float(fitted.signed_distance(centre)[0] - start.signed_distance(centre)[0]))
            > refine
        ):
            return plane
        plane = fitted
    return plane


def union_rectangle(plane: Plane, rects: list[Rectangle]) -> Rectangle:
    """The smallest rectangle on ``plane`` around the projected corners of ``rects``."""
    corners = np.vstack([r.corners() for r in rects])
    return Rectangle.from_points(plane, corners)
