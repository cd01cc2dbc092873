"""The two paths the benchmark compares ours with, both the real pipeline with parts swapped.

* :func:`unoptimised`: every kernel the speed work replaced, in its plain form (k-d tree
  radius counts, sort-based echo grouping, numpy range and box masks, the on-surface and
  vision-cone tests on the whole cloud in numpy, the type cues' lines of sight by a k-d
  tree and their ray samples in numpy, Euclidean clusters from all pairs and
  scipy's connected components, k-d trees for the line of sight over every direction of
  the scan, for the pairing of returns and for the sample spacing, qhull's convex hull,
  small_gicp's sorted voxel grid for the ICP target). The labels must equal ours to the
  bit; corrected points agree to 1e-9 m (a voxel's centroid sums its points in another
  order there).
* :func:`open3d_primitives`: the stages built from Open3D as a user would write them —
  ``remove_radius_outlier`` (or, for per-point radii, Open3D's batched multi-radius search),
  ``segment_plane`` for the plane RANSAC, ``voxel_down_sample`` + ``registration_icp`` and
  Open3D's nearest-neighbour search for the ICP check — with the same inputs and parameters.
  Its labels need not equal ours (another RANSAC, another voxel grid); the bench reports
  how many differ.

Both patch module attributes for the time of a ``with`` block only.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from types import SimpleNamespace
from typing import Any
from unittest import mock

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import BoxFilterConfig, CleanConfig, RangeFilterConfig
from reflectfilter.errors import MissingExtraError
from reflectfilter.prefilter.pulses import pair_in_rings_reference
from reflectfilter.prefilter.reflections import identify_reflections_reference
from reflectfilter.prefilter.type_cues import crosses_seen_surface_reference
from reflectfilter.scan import Pose, ScanTuple
from reflectfilter.spatial.clusters import connected_within_reference
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle
from reflectfilter.spatial.nearest import nearest_within_reference
from reflectfilter.spatial.outline import nearest_along_reference, rectangle_in_plane_reference
from reflectfilter.spatial.radius import count_neighbours_reference
from reflectfilter.spatial.registration import ReachGridReference
from reflectfilter.spatial.sight_reference import DirectionGridReference, unit_rays_reference


def _distance_threshold(ranges: NDArray[np.float64], cfg: RangeFilterConfig) -> NDArray[np.bool_]:
    with np.errstate(invalid="ignore"):
        keep: NDArray[np.bool_] = (ranges >= cfg.d_min) & (ranges <= cfg.d_max)
    return keep


def _box(local_xyz: NDArray[np.float64], cfg: BoxFilterConfig) -> NDArray[np.bool_]:
    if not cfg.enabled:
        return np.ones(local_xyz.shape[0], dtype=np.bool_)
    inside: NDArray[np.bool_] = np.all(
        (local_xyz >= cfg.min_xyz) & (local_xyz <= cfg.max_xyz), axis=1
    )
    return ~inside


def _ranges_unoptimised(
    scan: ScanTuple, cfg: RangeFilterConfig
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    finite = np.asarray(np.isfinite(scan.xyz).all(axis=1), dtype=np.bool_)
    ranges = np.where(finite, scan.ranges(), np.inf)
    return ranges, _distance_threshold(ranges, cfg)


def _outside_box_unoptimised(
    xyz: FloatArray, viewpoint: Pose, cfg: BoxFilterConfig
) -> NDArray[np.bool_]:
    finite = np.asarray(np.isfinite(xyz).all(axis=1), dtype=np.bool_)
    local = (xyz - viewpoint.translation) @ viewpoint.rotation_matrix()
    return _box(np.where(finite[:, None], local, np.inf), cfg)


def _on_surface_unoptimised(
    rect: Rectangle, points: FloatArray, cfg: CleanConfig
) -> NDArray[np.bool_]:
    near = np.abs(rect.plane.signed_distance(points)) <= cfg.plane_distance
    inside: NDArray[np.bool_] = near & rect.contains(rect.plane.project(points))
    return inside


def _in_vision_cone_unoptimised(
    rect: Rectangle, origin: FloatArray, points: FloatArray, cfg: CleanConfig
) -> NDArray[np.bool_]:
    s_origin = float(rect.plane.signed_distance(origin[None, :])[0])
    sd = rect.plane.signed_distance(points)
    out = np.zeros(points.shape[0], np.bool_)
    idx = np.flatnonzero(sd < -cfg.behind_distance)
    if idx.size == 0 or s_origin <= 0:
        return out
    crossing = rect.plane.ray_crossings(origin, points[idx])
    out[idx] = rect.contains(crossing, cfg.vision_cone_margin)
    return out


def _on_and_behind_unoptimised(
    rect: Rectangle, origin: FloatArray, xyz: FloatArray, idx: NDArray[np.intp], cfg: CleanConfig
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    pts = xyz[idx]
    return _on_surface_unoptimised(rect, pts, cfg), _in_vision_cone_unoptimised(
        rect, origin, pts, cfg
    )


def _convex_hull_qhull(uv: FloatArray) -> FloatArray:
    from scipy.spatial import ConvexHull, QhullError

    try:
        corners: FloatArray = uv[ConvexHull(uv).vertices]
    except QhullError:  # flat: no hull, as ours gives fewer than three corners
        corners = uv[:0]
    return corners


def _voxel_centroids_small_gicp(
    points: FloatArray, size: float, select: NDArray[np.bool_] | None = None
) -> FloatArray:
    import small_gicp

    points = points if select is None else points[select]
    cloud = small_gicp.PointCloud(np.ascontiguousarray(points, dtype=np.float64))
    if cloud.size() == 0:
        return np.zeros((0, 3))
    return np.asarray(small_gicp.voxelgrid_sampling(cloud, size).points())[:, :3].copy()


def _patches(stack: ExitStack, patches: dict[str, Any]) -> None:
    for target, new in patches.items():
        stack.enter_context(mock.patch(target, new))


@contextmanager
def unoptimised() -> Iterator[None]:
    """The pipeline with the plain forms of every optimised kernel."""
    with ExitStack() as stack:
        _patches(
            stack,
            {
                "reflectfilter.prefilter.pipeline.scan_ranges": _ranges_unoptimised,
                "reflectfilter.prefilter.pipeline.outside_box": _outside_box_unoptimised,
                "reflectfilter.prefilter.outlier.count_neighbours": count_neighbours_reference,
                "reflectfilter.prefilter.pipeline.identify_reflections": (
                    identify_reflections_reference
                ),
                "reflectfilter.prefilter.objects.on_and_behind": _on_and_behind_unoptimised,
                "reflectfilter.prefilter.objects.connected_within": connected_within_reference,
                "reflectfilter.prefilter.continuation.nearest_within": nearest_within_reference,
                "reflectfilter.prefilter.behind.DirectionGrid": DirectionGridReference,
                "reflectfilter.prefilter.pulses._pair_in_rings": pair_in_rings_reference,
                "reflectfilter.prefilter.room.voxel_centroids": _voxel_centroids_small_gicp,
                "reflectfilter.prefilter.room.ReachGrid": ReachGridReference,
                "reflectfilter.spatial.outline._nearest_along": nearest_along_reference,
                "reflectfilter.spatial.outline.convex_hull_2d": _convex_hull_qhull,
                "reflectfilter.spatial.geometry.rectangle_in_plane": rectangle_in_plane_reference,
                "reflectfilter.prefilter.type_cues.unit_rays": unit_rays_reference,
                "reflectfilter.prefilter.type_cues.DirectionGrid": DirectionGridReference,
                "reflectfilter.prefilter.type_cues.crosses_seen_surface": (
                    crosses_seen_surface_reference
                ),
            },
        )
        yield


# --- Open3D ------------------------------------------------------------------------------


def import_open3d() -> Any:
    """Open3D, or :class:`MissingExtraError` naming the extra (and the Debian package)."""
    try:
        import open3d
    except ImportError as exc:
        err = MissingExtraError("open3d", "open3d")
        if "libusb" in str(exc):
            err.args = (f"{err} (and Debian's libusb-1.0-0: apt-get install libusb-1.0-0)",)
        raise err from None
    return open3d


def _cloud(o3d: Any, points: FloatArray) -> Any:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points)))


def _count_open3d(
    query: FloatArray, ref: FloatArray, radius: float | FloatArray, stop_at: int
) -> NDArray[np.int64]:
    """``count_neighbours`` as the outlier filter uses it (``counts >= stop_at``), by Open3D."""
    o3d = import_open3d()
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (query.shape[0],))
    out = np.zeros(query.shape[0], np.int64)
    if query.shape[0] == 0 or ref.shape[0] == 0:
        return out
    if query is ref and float(np.ptp(r)) == 0.0:
        # The primitive: a point stays with more than nb_points neighbours, itself included.
        _, kept = _cloud(o3d, ref).remove_radius_outlier(nb_points=stop_at - 1, radius=r[0])
        out[np.asarray(kept, dtype=np.int64)] = stop_at  # only the comparison is used
        return out
    # Per-point radii: Open3D's batched multi-radius search (all neighbours, in chunks).
    nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(np.ascontiguousarray(ref)))
    nns.multi_radius_index()
    q = np.ascontiguousarray(query)
    for c0 in range(0, q.shape[0], 20_000):
        c1 = min(c0 + 20_000, q.shape[0])
        _, _, splits = nns.multi_radius_search(
            o3d.core.Tensor(q[c0:c1]), o3d.core.Tensor(np.ascontiguousarray(r[c0:c1]))
        )
        out[c0:c1] = np.minimum(np.diff(splits.numpy()), stop_at)
    return out


def _ransac_open3d(
    points: FloatArray,
    distance: float,
    iterations: int,
    rng: np.random.Generator,
    refine_distance: float | None = None,
) -> tuple[Plane, NDArray[np.bool_]] | None:
    """``objects.ransac_plane`` with Open3D's ``segment_plane`` finding the plane."""
    o3d = import_open3d()
    if points.shape[0] < 3:
        return None
    _, inl = _cloud(o3d, points).segment_plane(
        distance_threshold=distance, ransac_n=3, num_iterations=iterations
    )
    inliers = np.zeros(points.shape[0], np.bool_)
    inliers[np.asarray(inl, dtype=np.int64)] = True
    if inliers.sum() < 3:
        return None
    plane = Plane.fit(points[inliers])  # refitted as ours: same refinement, other sampler
    if refine_distance is not None:
        close = np.abs(plane.signed_distance(points)) <= refine_distance
        if close.sum() >= 3:
            plane = Plane.fit(points[close])
    return plane, np.abs(plane.signed_distance(points)) <= distance


class _Open3dTarget:
    """The ICP target as Open3D builds it: voxel_down_sample, its own neighbour search."""

    def __init__(
        self, points: FloatArray, voxel: float, select: NDArray[np.bool_] | None = None
    ) -> None:
        o3d = import_open3d()
        points = points if select is None else points[select]
        self.n_points = int(points.shape[0])
        cloud = _cloud(o3d, points)
        self.cloud = cloud.voxel_down_sample(voxel) if self.n_points else cloud
        self._nns = o3d.core.nns.NearestNeighborSearch(
            o3d.core.Tensor(np.asarray(self.cloud.points))
        )
        self._nns.knn_index()
        self.tree = None

    def register_on_surfaces(
        self, source: FloatArray, max_distance: float, iterations: int
    ) -> FloatArray | None:
        """The point-to-plane registration as Open3D does it (normals from 10 neighbours)."""
        o3d = import_open3d()
        if source.shape[0] < 3 or self.n_points < 10:
            return None
        reg = o3d.pipelines.registration
        if not self.cloud.has_normals():
            self.cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(10))
        result = reg.registration_icp(
            _cloud(o3d, source),
            self.cloud,
            max_distance,
            np.eye(4),
            reg.TransformationEstimationPointToPlane(),
            reg.ICPConvergenceCriteria(max_iteration=iterations),
        )
        t: FloatArray = np.asarray(result.transformation)
        return t if result.fitness > 0 else None

    def nearest_distance(self, points: FloatArray) -> FloatArray:
        o3d = import_open3d()
        if points.shape[0] == 0:
            return np.zeros(0)
        _, sq = self._nns.knn_search(o3d.core.Tensor(np.ascontiguousarray(points)), 1)
        dist: FloatArray = np.sqrt(sq.numpy()[:, 0].astype(np.float64))
        return dist


def _align_open3d(
    target: Any,
    source: Any,
    tree: Any = None,
    *,
    max_correspondence_distance: float,
    max_iterations: int,
    **_: Any,
) -> SimpleNamespace:
    """``small_gicp.align`` replaced by Open3D's point-to-point ``registration_icp``."""
    o3d = import_open3d()
    reg = o3d.pipelines.registration
    src = _cloud(o3d, np.asarray(source.points())[:, :3])
    result = reg.registration_icp(
        src,
        target,
        max_correspondence_distance,
        np.eye(4),
        reg.TransformationEstimationPointToPoint(),
        reg.ICPConvergenceCriteria(max_iteration=max_iterations),
    )
    # Open3D reports no convergence flag: a registration with correspondences counts.
    return SimpleNamespace(
        T_target_source=np.asarray(result.transformation), converged=result.fitness > 0
    )


@contextmanager
def open3d_primitives(seed: int = 0) -> Iterator[None]:
    """The pipeline with its neighbour counts, plane RANSAC and ICP built from Open3D."""
    o3d = import_open3d()
    o3d.utility.random.seed(seed)
    with unoptimised(), ExitStack() as stack:
        _patches(
            stack,
            {
                "reflectfilter.prefilter.outlier.count_neighbours": _count_open3d,
                "reflectfilter.prefilter.objects.ransac_plane": _ransac_open3d,
                "reflectfilter.prefilter.separate.IcpTarget": _Open3dTarget,
                "small_gicp.align": _align_open3d,
            },
        )
        yield
