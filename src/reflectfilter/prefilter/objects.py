"""identifyObjects (Algorithm 2, line 3) and the objects of Algorithm 2 at each stage of life.

A *plane candidate* is a plane found among the surface candidates; Algorithm 2 works on the
*candidates* of one scan (its points and masks after identifyReflections) and turns a plane
candidate into a *detected object* once its type is checked and its points are known.


Surface candidates are clustered (neighbours within a tolerance that follows the beam
spacing at their range), a plane is fitted to each cluster by seeded RANSAC, and the
corners, width and height come from the principal axes of the plane's inliers, as the
paper's PCA feature extractor does. Clusters that are lines rather than panes (furniture
edges, whose double echoes are the commonest false alarm) are rejected by their extent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CleanConfig, ObjectConfig, SensorProfile
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.checks import TypeChecks
from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.clusters import connected_within
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle, on_and_behind


@dataclass(frozen=True, slots=True)
class PlaneCandidate:
    """A plane found among the surface candidates."""

    rectangle: Rectangle
    inliers: NDArray[np.intp]  #: indices into the candidate points

    @property
    def plane(self) -> Plane:
        return self.rectangle.plane


def cluster(
    points: FloatArray, ranges: FloatArray, cfg: ObjectConfig, sensor: SensorProfile
) -> NDArray[np.int64]:
    """Euclidean clusters; two points join when closer than the tolerance at their range.

    The tolerance is the larger of ``cluster_tolerance`` and ``cluster_spacings`` beam
    spacings at the nearer point's range, so that a pane is not cut into its scan lines.
    """
    n = points.shape[0]
    if n == 0:
        return np.zeros(0, np.int64)
    tol = np.maximum(cfg.cluster_tolerance, cfg.cluster_spacings * ranges * sensor.beam_step)
    return connected_within(points, tol)


def ransac_plane(
    points: FloatArray,
    distance: float,
    iterations: int,
    rng: np.random.Generator,
    refine_distance: float | None = None,
) -> tuple[Plane, NDArray[np.bool_]] | None:
    """The plane with most inliers over random 3-point samples, refitted on its inliers.

    The refit uses the points within ``refine_distance`` (default: ``distance``) of the best
    sample plane: RANSAC's loose threshold finds the plane, a tight one places it.
    """
    n = points.shape[0]
    if n < 3:
        return None
    samples = rng.integers(0, n, size=(iterations, 3))
    a, b, c = points[samples[:, 0]], points[samples[:, 1]], points[samples[:, 2]]
    normals = np.cross(b - a, c - a)
    length = np.linalg.norm(normals, axis=1)
    good = length > 1e-12
    if not good.any():
        return None
    normals = normals[good] / length[good, None]
    offsets = -np.einsum("ij,ij->i", normals, a[good])
    scores = (np.abs(points @ normals.T + offsets) <= distance).sum(axis=0)
    best = int(np.argmax(scores))
    inliers = np.abs(points @ normals[best] + offsets[best]) <= distance
    plane = Plane.fit(points[inliers])
    if refine_distance is not None:
        close = np.abs(plane.signed_distance(points)) <= refine_distance
        if close.sum() >= 3:
            plane = Plane.fit(points[close])
    return plane, np.abs(plane.signed_distance(points)) <= distance


def identify_objects(
    points: FloatArray,
    ranges: FloatArray,
    origin: FloatArray,
    cfg: ObjectConfig,
    sensor: SensorProfile,
    rng: np.random.Generator,
) -> list[PlaneCandidate]:
    """Planar objects among the surface candidates ``points``, largest cluster first."""
    labels = cluster(points, ranges, cfg, sensor)
    sizes = np.bincount(labels) if labels.size else np.zeros(0, np.int64)
    found: list[PlaneCandidate] = []
    for c in np.argsort(-sizes, kind="stable"):
        if sizes[c] < cfg.n_object or len(found) >= cfg.max_objects:
            break
        members = np.flatnonzero(labels == c)
        fit = ransac_plane(
            points[members], cfg.ransac_distance, cfg.ransac_iterations, rng, cfg.refine_distance
        )
        if fit is None:
            continue
        plane, inl = fit
        if inl.sum() < cfg.n_object:
            continue
        inliers = members[inl]
        rect = Rectangle.from_points(plane.facing(origin), points[inliers], sampled=True)
        if min(rect.width, rect.height) < cfg.min_extent:
            continue
        found.append(PlaneCandidate(rect, inliers))
    return found


@dataclass(frozen=True, slots=True)
class Candidates:
    """What Algorithm 2 works on: one scan after identifyReflections (the paper's P5).

    Masks and indices are over the scan's points.
    """

    scan: ScanTuple
    ranges: FloatArray
    pulse: NDArray[np.int64]  #: an id per point, equal for the echoes of one pulse
    measured: NDArray[np.bool_]  #: passed the range, box and outlier filters
    #: What an object may claim: the measured points and the outlier-dropped ones in range
    #: (a phantom is a phantom even when isolated).
    claimable: NDArray[np.bool_]
    affected: NDArray[np.bool_]  #: the far echoes of pulses with an echo discontinuity
    surface: NDArray[np.intp]  #: the surface candidates that passed the surface outlier filter


@dataclass(frozen=True, slots=True)
class DetectedObject:
    """A mirror or glass pane found in one scan, and the points it explains."""

    id: int
    type: ObjectType
    rectangle: Rectangle
    checks: TypeChecks
    surface: NDArray[np.intp]  #: points on the object's plane inside its rectangle
    behind: NDArray[np.intp]  #: points behind the plane inside its vision cone
    #: Per point behind the plane, decided on its own: a phantom (True) or a real surface seen
    #: through (False); None: the paper's rule, every point behind takes the object's type.
    phantom: NDArray[np.bool_] | None = None
    #: Per point behind the plane, with ``phantom``: neither phantom nor real, the evidence
    #: cannot decide it (labelled unresolved); None: every point decided.
    unresolved: NDArray[np.bool_] | None = None

    @property
    def width(self) -> float:
        return self.rectangle.width

    @property
    def height(self) -> float:
        return self.rectangle.height

    @property
    def n_surface(self) -> int:
        return int(self.surface.size)

    @property
    def n_behind(self) -> int:
        return int(self.behind.size)

    def to_dict(self) -> dict[str, Any]:
        c = self.checks
        return {
            "id": self.id,
            "type": self.type.value,
            "corners": self.rectangle.corners().round(6).tolist(),
            "width": round(self.width, 6),
            "height": round(self.height, 6),
            "plane": [round(v, 9) for v in self.rectangle.plane.as_tuple()],
            "n_surface": self.n_surface,
            "n_behind": self.n_behind,
            "checks": c.to_dict(),
        }


class Split:
    """The points on and behind a rectangle among the points ``pool`` not yet claimed."""

    def __init__(
        self,
        rect: Rectangle,
        scan: ScanTuple,
        pool: NDArray[np.intp],
        measured: NDArray[np.bool_],
        cfg: CleanConfig,
    ) -> None:
        """``measured``: per point of ``pool``, whether it passed the filters."""
        on, behind = on_and_behind(rect, scan.origin, scan.xyz, pool, cfg)
        self.surface = pool[on & measured]
        self.behind = pool[behind]
        self.behind_measured = pool[behind & measured]
