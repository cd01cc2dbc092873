"""The room: the valid points of a scan that the checks and decisions compare phantoms with.

Built once per scan (:class:`IcpTarget`): the valid points downsampled on a voxel grid, on
a hashed grid of cells for the bounded questions ("does a valid point lie this close?") and
the transformation check's registration, small_gicp's k-d tree and point-to-plane
registration where those are asked for, and the returns by direction from the sensor
(:func:`room_sight`).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.prefilter.type_cues import RoomSight
from reflectfilter.prefilter.walls import Wall, room_walls
from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.cells import in_box
from reflectfilter.spatial.geometry import FloatArray
from reflectfilter.spatial.registration import ReachGrid
from reflectfilter.spatial.voxels import voxel_centroids


def _threads() -> int:
    """Threads for small_gicp's builds: numba's count, which a batch sets per worker."""
    import numba

    return int(numba.get_num_threads())


class IcpTarget:
    """The valid points as an ICP target: downsampled once per scan, its k-d tree reused."""

    def __init__(
        self,
        points: FloatArray,
        voxel: float,
        select: NDArray[np.bool_] | None = None,
        reach: float = 0.5,
    ) -> None:
        """The target of ``points`` (those of the mask ``select`` only, if given); ``reach``:
        the largest correspondence distance the registration will use."""
        self.n_points = int(points.shape[0] if select is None else np.count_nonzero(select))
        self.select = select
        self.voxel = voxel
        #: The room's returns by direction, built on first use for the scan they belong to.
        self.sight: tuple[int, RoomSight] | None = None
        #: The room's largest planes, built on first use for the scan they belong to.
        self.walls: tuple[int, list[Wall]] | None = None
        self.points: FloatArray = voxel_centroids(points, voxel, select)
        # The questions asked of the room are bounded ("is a valid point this close?"): the
        # grid answers them without a k-d tree's long walk for points far from the room.
        self.grid = ReachGrid(self.points, reach)
        self._wide: dict[float, ReachGrid] = {}
        self._surfaces: tuple[FloatArray, FloatArray, tuple[Any, Any]] | None = None

    @functools.cached_property
    def cloud(self) -> Any:
        import small_gicp

        return small_gicp.PointCloud(self.points)

    @functools.cached_property
    def tree(self) -> Any:
        """A k-d tree, built only when a question reaches beyond the grid. It answers exact
        nearest neighbours however many threads built it."""
        import small_gicp

        return small_gicp.KdTree(self.cloud, num_threads=_threads())

    def surfaces(self, lo: FloatArray, hi: FloatArray) -> tuple[Any, Any] | None:
        """The room's points in a box that holds ``lo`` … ``hi``, with their normals (from 10
        neighbours each) and their k-d tree; None with fewer than 10 points there.

        The last box is kept and serves every later call whose box it holds (the type test
        asks up to two registrations of one object's points): a correspondence lies within
        the registration's distance of the moving points and its normal's neighbours a few
        voxels from it, so any box around the source gives it the same normal; the whole
        room would too, but costs its every normal (a room of 40k voxels: 40 ms).
        """
        import small_gicp

        kept = self._surfaces
        if kept is not None and (kept[0] <= lo).all() and (hi <= kept[1]).all():
            return kept[2]
        near = in_box(self.points, lo, hi)
        if near.size < 10:
            return None
        cloud = small_gicp.PointCloud(np.ascontiguousarray(self.points[near]))
        tree = small_gicp.KdTree(cloud)
        small_gicp.estimate_normals(cloud, tree, num_neighbors=10, num_threads=_threads())
        self._surfaces = (lo, hi, (cloud, tree))
        return cloud, tree

    def register_on_surfaces(
        self, source: FloatArray, max_distance: float, iterations: int
    ) -> FloatArray | None:
        """T (target ← source) by point-to-plane ICP, or None if it did not converge.

        Point-to-plane fits a set onto the room's walls and floor far more tightly than
        point-to-point onto their samples. Only the target points around the source take
        part (:meth:`surfaces`): the rest could never be a correspondence.
        """
        import small_gicp

        if source.shape[0] < 3 or self.n_points < 10:
            return None
        reach = 2 * max_distance
        local = self.surfaces(source.min(axis=0) - reach, source.max(axis=0) + reach)
        if local is None:
            return None
        cloud, tree = local
        result = small_gicp.align(
            cloud,
            small_gicp.PointCloud(np.ascontiguousarray(source, dtype=np.float64)),
            tree,
            registration_type="PLANE_ICP",
            max_correspondence_distance=max_distance,
            max_iterations=iterations,
            num_threads=1,
        )
        return np.asarray(result.T_target_source) if result.converged else None

    def nearest_distance(
        self, points: FloatArray, upper: float | FloatArray | None = None
    ) -> FloatArray:
        """The distance from each point to the nearest target point. With ``upper`` (one
        bound, or one per point) it is exact up to the bound only: beyond, it may be ``inf``."""
        q = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if upper is None:
            return self._tree_distance(q)
        d = self.grid.nearest_distance(q, upper)
        # The grid sees as far as its reach; a bound beyond it asks a wider grid, or the
        # tree beyond that (a k-d tree walks long for points far from every target point).
        bound = np.broadcast_to(np.asarray(upper, np.float64), d.shape)
        far = np.flatnonzero(np.isinf(d) & (bound > self.grid.reach))
        if far.size:
            wide = self._wide_grid(float(bound[far].max()))
            if wide is None:
                d[far] = self._tree_distance(q[far])
            else:
                d[far] = wide.nearest_distance(q[far], bound[far])
        return d

    def _wide_grid(self, reach: float) -> ReachGrid | None:
        """A grid of the target points that reaches ``reach``: four or eight times the
        registration's reach (the far landing tolerances of a scan mostly fit the first, so
        it is built once per scan), each built once; None beyond."""
        for factor in (4.0, 8.0):
            wide = factor * self.grid.reach
            if reach <= wide:
                if factor not in self._wide:
                    self._wide[factor] = ReachGrid(self.points, wide)
                grid = self._wide[factor]
                return grid if grid.fits else None
        return None

    def _tree_distance(self, q: FloatArray) -> FloatArray:
        _, sq = self.tree.batch_nearest_neighbor_search(q)
        return np.sqrt(np.asarray(sq, dtype=np.float64))


def room_sight(scan: ScanTuple, target: IcpTarget) -> RoomSight:
    """The room's returns by direction from the sensor, once per scan."""
    if target.sight is None or target.sight[0] != id(scan):
        sel = np.arange(len(scan)) if target.select is None else np.flatnonzero(target.select)
        sight = RoomSight.of(scan.xyz[sel], scan.intensity[sel], scan.origin)
        target.sight = (id(scan), sight)
    return target.sight[1]


def room_planes(scan: ScanTuple, target: IcpTarget, cfg: Config) -> list[Wall]:
    """The room's largest planes (walls, floor, ceiling) fitted on the target's points, seen
    from the scan's origin; once per scan."""
    if target.walls is None or target.walls[0] != id(scan):
        rng = np.random.default_rng(cfg.seed)
        target.walls = (id(scan), room_walls(target.points, scan.origin, cfg, rng))
    return target.walls[1]
