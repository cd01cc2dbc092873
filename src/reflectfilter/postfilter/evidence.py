"""What every scan of the history says about a plane, and the extent grown from it.

One scan sees a glass pane's surface only in the spot of near-perpendicular incidence, but
every ray that passes the plane and ends behind it shows that, where it crossed, the plane
holds no opaque surface: there is glass, a mirror, or an opening. Single echoes *on* the
plane show the opposite: a wall or a frame. Over many poses these two kinds of evidence
tile the plane. The fused object is the region of see-through cells connected to the
pre-filter's detections, bounded by opaque cells: a pane fills its opening up to the frame.

For a mirror, a ray counts only when its point, reflected back across the plane, lands on
a surface of the fused map: that is a phantom, and proves a mirror where the ray crossed.
An opening beside a mirror passes rays to real surfaces, which do not reflect onto anything.
For glass no such proof exists point by point: a see-through cell beside a pane could be an
opening in the same plane. The growth stops at opaque cells (the frame); an opening that
adjoins a pane with no frame between would be taken for glass. That is the assumption.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from reflectfilter.config import Config
from reflectfilter.labels import Label
from reflectfilter.postfilter.detections import ScanEntry
from reflectfilter.prefilter.pane_echoes import as_dim_as_pane
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle


def _empty() -> FloatArray:
    return np.zeros((0, 3))


@dataclass(frozen=True, slots=True)
class Evidence:
    """Points on a plane: where rays crossed it, surface echoes on it, opaque echoes on it."""

    cross: FloatArray
    surface: FloatArray  #: on the plane: a pane's own echo (its pulse goes on behind it, or dim)
    opaque: FloatArray  #: on the plane, the last echo of its pulse (nothing behind: opaque)

    @classmethod
    def empty(cls) -> Evidence:
        return cls(_empty(), _empty(), _empty())

    @classmethod
    def concat(cls, parts: list[Evidence]) -> Evidence:
        if not parts:
            return cls.empty()
        return cls(
            np.vstack([p.cross for p in parts]),
            np.vstack([p.surface for p in parts]),
            np.vstack([p.opaque for p in parts]),
        )


class Explainer:
    """The direct surfaces of the fused map: does a point reflected back land on one?"""

    def __init__(self, points: FloatArray, voxel: float, distance: float) -> None:
        import small_gicp

        self.n_points = int(points.shape[0])
        self.distance = distance
        cloud = small_gicp.PointCloud(np.ascontiguousarray(points, dtype=np.float64))
        self.cloud = small_gicp.voxelgrid_sampling(cloud, voxel) if self.n_points else cloud
        self.tree = small_gicp.KdTree(self.cloud)

    def explained(self, points: FloatArray) -> NDArray[np.bool_]:
        if self.n_points == 0 or points.shape[0] == 0:
            return np.zeros(points.shape[0], np.bool_)
        _, sq = self.tree.batch_nearest_neighbor_search(np.ascontiguousarray(points))
        out: NDArray[np.bool_] = np.sqrt(np.asarray(sq, dtype=np.float64)) <= self.distance
        return out

    @classmethod
    def of(cls, entries: list[ScanEntry], plane: Plane, cfg: Config) -> Explainer:
        """From the points the pre-filters kept as valid in front of the plane, all scans."""
        parts = []
        for e in entries:
            valid = e.result.labels == Label.VALID
            pts = e.scan.xyz[valid]
            parts.append(pts[plane.signed_distance(pts) > cfg.clean.plane_distance])
        pts = np.vstack(parts) if parts else _empty()
        return cls(pts, cfg.checks.icp_target_voxel, cfg.postfilter.explain_distance)


def scan_evidence(
    entry: ScanEntry,
    plane: Plane,
    roi: Rectangle,
    cfg: Config,
    explainer: Explainer | None = None,
) -> Evidence:
    """The evidence one scan gives about ``plane`` inside ``roi`` (widened by the grow limit).

    Only a scan in front of the plane says anything about its front. Crossing rays are those
    to claimable points more than ``grow_depth`` behind the plane; surface and opaque echoes
    are measured points (kept by the pre-filter's filters) within ``plane_distance`` of it.
    """
    pc = cfg.postfilter
    origin = entry.origin
    s_origin = float(plane.signed_distance(origin[None, :])[0])
    if s_origin <= cfg.clean.plane_distance:
        return Evidence.empty()
    xyz = entry.scan.xyz
    pool = entry.pool(cfg)
    measured = entry.result.labels != Label.FILTERED
    with np.errstate(invalid="ignore"):
        sd = plane.signed_distance(xyz)
        deep = pool & (sd < -pc.grow_depth)
        behind = pool & (sd < -cfg.clean.plane_distance)
        near = measured & (np.abs(sd) <= cfg.clean.plane_distance)
    pulse = entry.pulse()
    has_behind = np.isin(pulse, np.unique(pulse[behind]))
    single = near & ~has_behind
    # A single echo as dim as the pane's own is the pane's too (3DRef: 42 % of the glass's
    # own echoes are single); a brighter one is an opaque frame or wall.
    dim = as_dim_as_pane(entry.scan.intensity[single], entry.scan.intensity[near & has_behind], cfg)
    if dim is not None:
        single[single] = ~dim
    p = xyz[deep]
    if explainer is not None:
        p = p[explainer.explained(plane.reflect(p))]
    cross = plane.ray_crossings(origin, p)

    def inside(points: FloatArray) -> FloatArray:
        on = plane.project(points)
        return on[roi.contains(on, pc.grow_limit)]

    return Evidence(inside(cross), inside(xyz[near & ~single]), inside(xyz[single]))


@dataclass(frozen=True, slots=True)
class PlaneGrid:
    """Square cells of side ``cell`` on a plane, over a rectangle widened by a margin."""

    plane: Plane
    corner: FloatArray  #: 3D position of the low corner (u, v minimal)
    axes: FloatArray  #: (2, 3) in-plane axes
    cell: float
    shape: tuple[int, int]

    @classmethod
    def around(cls, rect: Rectangle, plane: Plane, margin: float, cell: float) -> PlaneGrid:
        axes = rect.axes - (rect.axes @ plane.normal)[:, None] * plane.normal
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        half = rect.half + margin
        centre = plane.project(rect.centre[None, :])[0]
        corner = centre - half @ axes
        nu, nv = (int(np.ceil(2 * h / cell)) for h in half)
        return cls(plane, corner, axes, cell, (max(nu, 1), max(nv, 1)))

    def index(self, points: FloatArray) -> NDArray[np.intp]:
        """Flat cell index of each point (projected onto the plane), -1 outside the grid."""
        uv = np.floor((points - self.corner) @ self.axes.T / self.cell).astype(np.intp)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < self.shape[0]) & (uv[:, 1] >= 0)
        ok &= uv[:, 1] < self.shape[1]
        out: NDArray[np.intp] = np.where(ok, uv[:, 0] * self.shape[1] + uv[:, 1], -1)
        return out

    def count(self, points: FloatArray) -> NDArray[np.int64]:
        idx = self.index(points)
        idx = idx[idx >= 0]
        size = self.shape[0] * self.shape[1]
        out: NDArray[np.int64] = np.bincount(idx, minlength=size).reshape(self.shape)
        return out

    def centres(self, mask: NDArray[np.bool_]) -> FloatArray:
        """3D centres of the cells in ``mask``."""
        iu, iv = np.nonzero(mask)
        uv = (np.stack([iu, iv], axis=1) + 0.5) * self.cell
        out: FloatArray = self.corner + uv @ self.axes
        return out

    def cover(self, rect: Rectangle) -> NDArray[np.bool_]:
        """Cells whose centre lies inside ``rect`` (projected onto the grid's plane)."""
        full = np.ones(self.shape, np.bool_)
        inside = rect.contains(rect.plane.project(self.centres(full)))
        out: NDArray[np.bool_] = inside.reshape(self.shape)
        return out


@dataclass(frozen=True, slots=True)
class CellCounts:
    cross: NDArray[np.int64]
    surface: NDArray[np.int64]
    opaque: NDArray[np.int64]

    @classmethod
    def of(cls, grid: PlaneGrid, ev: Evidence) -> CellCounts:
        return cls(grid.count(ev.cross), grid.count(ev.surface), grid.count(ev.opaque))

    def blocked(self, fraction: float) -> NDArray[np.bool_]:
        """Cells where opaque echoes make up ``fraction`` of opaque echoes and crossings.

        Surface echoes are left out of the share: a pulse split by a frame's edge gives one
        too, so they say nothing about whether the cell is opaque.
        """
        both = self.cross + self.opaque
        out: NDArray[np.bool_] = (self.opaque > 0) & (self.opaque >= fraction * both)
        return out

    def see_through(self, fraction: float) -> NDArray[np.bool_]:
        out: NDArray[np.bool_] = ((self.cross + self.surface) > 0) & ~self.blocked(fraction)
        return out


def grow_region(
    counts: CellCounts, seeds: NDArray[np.bool_], fraction: float
) -> tuple[NDArray[np.int32], int]:
    """Connected regions of see-through cells that hold a seed, holes filled.

    Returns a label per cell (0: not part of the object) and the number of regions.
    4-connectivity: a one-cell opaque line (a mullion) between two panes parts them.
    """
    blocked = counts.blocked(fraction)
    seeds = seeds & ~blocked
    region = counts.see_through(fraction) | seeds
    labels, _ = ndimage.label(region)
    keep = np.unique(labels[seeds])
    keep = keep[keep > 0]
    mask = np.isin(labels, keep)
    # Cells inside a region with no ray through them (gaps between scan lines, a sticker on
    # the pane) belong to it; a hole cannot be an opening the region goes around.
    filled = ndimage.binary_fill_holes(mask)
    out, n = ndimage.label(filled)
    return out.astype(np.int32), int(n)
