"""identifyObjects (Algorithm 2, line 3): planar objects among the surface candidates.

Surface candidates are clustered (neighbours within a tolerance that follows the beam
spacing at their range), a plane is fitted to each cluster by seeded RANSAC, and the
corners, width and height come from the principal axes of the plane's inliers, as the
paper's PCA feature extractor does. Clusters that are lines rather than panes (furniture
edges, whose double echoes are the commonest false alarm) are rejected by their extent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import ObjectConfig, SensorProfile
from reflectfilter.spatial.clusters import connected_within
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle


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
    step = np.deg2rad(max(sensor.line_step_deg, sensor.angular_step_deg))
    tol = np.maximum(cfg.cluster_tolerance, cfg.cluster_spacings * ranges * step)
    # Same clusters and numbering as all pairs within tolerance + connected components
    # (connected_within_reference), found cell by cell (issue 5: speed).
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


def plane_crossings(plane: Plane, origin: FloatArray, points: FloatArray) -> FloatArray:
    """Where the rays from ``origin`` to ``points`` cross the plane (points behind it)."""
    s_origin = float(plane.signed_distance(origin[None, :])[0])
    t = s_origin / (s_origin - plane.signed_distance(points))
    crossing: FloatArray = origin + t[:, None] * (points - origin)
    return crossing


def joinable_near(rect: Rectangle, joinable: FloatArray, cfg: ObjectConfig) -> NDArray[np.bool_]:
    """Which ``joinable`` points :func:`grow_extent` considers: within ``grow_limit`` of the
    rectangle, projected onto its plane."""
    out: NDArray[np.bool_] = rect.contains(rect.plane.project(joinable), cfg.grow_limit)
    return out


def grow_extent(
    rect: Rectangle,
    seeds: FloatArray,
    joinable: FloatArray,
    origin: FloatArray,
    cfg: ObjectConfig,
    sensor: SensorProfile,
    considered: NDArray[np.bool_] | None = None,
) -> Rectangle:
    """The rectangle grown over the ``joinable`` points connected to the ``seeds``.

    Both sets are projected onto the rectangle's plane; joinable points further than
    ``grow_limit`` from the rectangle are not considered (``considered``: that mask, if the
    caller has it, :func:`joinable_near`). Points join across gaps of ``grow_spacings``
    beam spacings.
    """
    plane = rect.plane
    if joinable.shape[0] == 0:
        return rect
    if considered is None:
        considered = joinable_near(rect, joinable, cfg)
    near = plane.project(joinable)[considered]
    if near.shape[0] == 0:
        return rect
    on_seeds = plane.project(seeds)
    both = np.vstack([on_seeds, near])
    wide = cfg.model_copy(update={"cluster_spacings": cfg.grow_spacings})
    labels = cluster(both, np.linalg.norm(both - origin, axis=1), wide, sensor)
    connected = np.isin(labels, np.unique(labels[: on_seeds.shape[0]]))
    return Rectangle.from_points(plane, both[connected], sampled=True)
