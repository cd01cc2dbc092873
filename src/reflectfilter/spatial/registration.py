"""Nearest points within a reach, and point-to-point ICP on them (numba).

The transformation check registers the points behind a plane, reflected across it, to the
room. Many of them land far from every valid point (the phantoms of what the sensor saw
only through the mirror, real points behind a pane). A k-d tree answers such a query only
after a long walk, and an ICP that asks the tree for every point in every iteration spends
milliseconds on points that can never be a correspondence. A grid of cells one reach wide
answers "the nearest point within the reach" from the 27 cells around the query: a far
point costs 27 empty lookups. The grid is built once per scan and kept.

ICP here is the classic point-to-point form (Besl & McKay): correspondences within the
reach, then the rigid motion that minimises their squared distances in closed form
(Kabsch/Umeyama, by SVD), repeated until the update is below the convergence limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.spatial.cells import (
    CELL_SLACK,
    MAX_CELLS_PER_AXIS,
    NEIGHBOUR_OFFSETS,
    build_grid,
    lookup,
)

FloatArray = NDArray[np.float64]
#: The fine grid (hash table, cell ids, sorted coordinates (3, n), start per cell) and the
#: coarse grid's hash table and cell ids.
ReachCells = tuple[
    NDArray[np.int64],
    NDArray[np.int64],
    FloatArray,
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.int64],
]


#: Fine cells per reach: a query whose nearest point is within one fine cell (the usual
#: case once ICP has closed in) searches 27 cells half a reach wide, not one reach wide.
#: Finer cells cost more hash lookups than they save distances (measured on the 3DRef
#: front: 2 beats 1, 3, 4 and 6).
FINE = 2


def _offsets(fine: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The cell offsets that can hold a point within ``fine`` cells, ordered by the least
    distance (in cells) any point in them can have from a query in the centre cell."""
    r = np.arange(-fine - 1, fine + 2)
    d = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    bound = (np.maximum(np.abs(d) - 1, 0) ** 2).sum(axis=1).astype(np.float64)
    keep = bound < fine * fine
    order = np.lexsort((d[keep, 2], d[keep, 1], d[keep, 0], bound[keep]))
    return np.ascontiguousarray(d[keep][order]), np.ascontiguousarray(bound[keep][order])


OFFSETS, OFFSET_BOUNDS = _offsets(FINE)
#: How a query finds its cells: the fine cell's inverse size and size, the coarse cell's
#: inverse size, the cell base (fine x y z, then coarse x y z), the offsets searched and
#: their least distances in cells (:data:`OFFSETS`, :data:`OFFSET_BOUNDS`).
CellFrame = tuple[float, float, float, NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]


@nb.njit(cache=True, nogil=True)
def _cell_of(x: float, inv: float, base: np.int64) -> np.int64:
    return np.int64(np.floor(x * inv)) - base


@nb.njit(cache=True, nogil=True)
def _occupied_near(
    x: float,
    y: float,
    z: float,
    table: NDArray[np.int64],
    ids: NDArray[np.int64],
    inv: float,
    base: NDArray[np.int64],
) -> bool:
    """Whether any of the 27 coarse cells (one reach wide) around (x, y, z) holds a point."""
    cx, cy, cz = _cell_of(x, inv, base[0]), _cell_of(y, inv, base[1]), _cell_of(z, inv, base[2])
    for o in range(NEIGHBOUR_OFFSETS.shape[0]):
        ax = cx + NEIGHBOUR_OFFSETS[o, 0]
        ay = cy + NEIGHBOUR_OFFSETS[o, 1]
        az = cz + NEIGHBOUR_OFFSETS[o, 2]
        if min(ax, ay, az) < 0 or max(ax, ay, az) >= MAX_CELLS_PER_AXIS:
            continue
        if lookup(table, ids, np.int64((ax << 42) | (ay << 21) | az)) >= 0:
            return True
    return False


@nb.njit(cache=True, nogil=True)
def _nearest_one(
    x: float,
    y: float,
    z: float,
    grid: ReachCells,
    frame: CellFrame,
    r2: float,
    guess: np.int64,
) -> tuple[np.int64, float]:
    """The sorted position of the reference nearest to (x, y, z) closer than √r2, and its
    squared distance; (-1, inf) if none. ``guess`` (a sorted position, or -1) starts the
    search as the best so far: the answer is the same, found sooner when it is near.

    Cells are visited by their least possible distance; a cell whose box lies farther than
    the best so far is skipped, and the search stops once no cell left can hold a nearer
    point. Cells outside the grid's key range hold nothing.
    """
    table, ids, ref_sorted, r_start, c_table, c_ids = grid
    inv, cell, coarse_inv, base, offsets, bounds = frame
    best_j = np.int64(-1)
    best_d2 = np.inf
    if guess >= 0:
        ex = ref_sorted[0, guess] - x
        ey = ref_sorted[1, guess] - y
        ez = ref_sorted[2, guess] - z
        d2 = ex * ex + ey * ey + ez * ez
        if d2 < r2:
            best_j, best_d2 = guess, d2
    c2 = cell * cell
    # The coarse cells first where the search would read more than the 27 fine cells about
    # the query (a bound beyond one fine cell): a query far from every point then costs 27
    # lookups, not all of those. Within one fine cell, the fine cells the bound reaches are
    # fewer than the coarse lookups (a landing tolerance of 0.1 m on cells of 0.25 m: the
    # query's own and those its bound reaches across a face).
    if best_j < 0 and r2 > c2 and not _occupied_near(x, y, z, c_table, c_ids, coarse_inv, base[3:]):
        return best_j, best_d2
    cx, cy, cz = _cell_of(x, inv, base[0]), _cell_of(y, inv, base[1]), _cell_of(z, inv, base[2])
    # The query's place in its cell, in cells: the gap to a neighbour's box per axis.
    fx = x * inv - np.floor(x * inv)
    fy = y * inv - np.floor(y * inv)
    fz = z * inv - np.floor(z * inv)
    for o in range(offsets.shape[0]):
        # A cell exactly as far as the best may hold an equal one that wins the tie.
        if bounds[o] * c2 >= r2 or bounds[o] * c2 > best_d2:
            break
        dx, dy, dz = offsets[o, 0], offsets[o, 1], offsets[o, 2]
        gx = (dx - fx) if dx > 0 else ((fx - 1 - dx) if dx < 0 else 0.0)
        gy = (dy - fy) if dy > 0 else ((fy - 1 - dy) if dy < 0 else 0.0)
        gz = (dz - fz) if dz > 0 else ((fz - 1 - dz) if dz < 0 else 0.0)
        gap2 = (gx * gx + gy * gy + gz * gz) * c2
        if gap2 >= r2 or gap2 > best_d2:
            continue
        ax, ay, az = cx + dx, cy + dy, cz + dz
        if min(ax, ay, az) < 0 or max(ax, ay, az) >= MAX_CELLS_PER_AXIS:
            continue
        nid = lookup(table, ids, np.int64((ax << 42) | (ay << 21) | az))
        if nid < 0:
            continue
        for j in range(r_start[nid], r_start[nid + 1]):
            ex = ref_sorted[0, j] - x
            ey = ref_sorted[1, j] - y
            ez = ref_sorted[2, j] - z
            d2 = ex * ex + ey * ey + ez * ez
            # Ties go to the earlier reference, so the answer does not depend on the order
            # of the cells' visit.
            if d2 < r2 and (d2 < best_d2 or (d2 == best_d2 and j < best_j)):
                best_d2 = d2
                best_j = np.int64(j)
    return best_j, best_d2


@nb.njit(cache=True, nogil=True, parallel=True)
def _nearest_all(
    query: FloatArray, grid: ReachCells, frame: CellFrame, r2: FloatArray
) -> FloatArray:
    out = np.full(query.shape[0], np.inf)
    for i in nb.prange(query.shape[0]):
        x, y, z = query[i, 0], query[i, 1], query[i, 2]
        _, d2 = _nearest_one(x, y, z, grid, frame, r2[i], np.int64(-1))
        out[i] = np.sqrt(d2)
    return out


@nb.njit(cache=True, nogil=True)
def _icp(
    source: FloatArray,
    grid: ReachCells,
    frame: CellFrame,
    max_distance: float,
    iterations: int,
    rotation_eps: float,
    translation_eps: float,
) -> tuple[FloatArray, int, bool, int]:
    """Point-to-point ICP of ``source`` onto the grid's points; T, iterations, converged,
    correspondences of the last iteration."""
    ref = grid[2]
    n = source.shape[0]
    rot = np.eye(3)
    trans = np.zeros(3)
    r2 = max_distance * max_distance
    src = np.empty((n, 3))
    dst = np.empty((n, 3))
    converged = False
    done = 0
    m = 0
    # Each point's match of the previous iteration starts its search: after a small step
    # the nearest point is mostly the same or beside it, and the cells farther are skipped.
    match = np.full(n, -1, np.int64)
    moved = np.empty((n, 3))
    for _ in range(iterations):
        done += 1
        # Serial: a parallel region per iteration waits, on a loaded machine, for a thread
        # to get a core each time; one registration is a few milliseconds.
        for i in range(n):
            for a in range(3):
                moved[i, a] = (
                    rot[a, 0] * source[i, 0]
                    + rot[a, 1] * source[i, 1]
                    + rot[a, 2] * source[i, 2]
                    + trans[a]
                )
            j, _ = _nearest_one(moved[i, 0], moved[i, 1], moved[i, 2], grid, frame, r2, match[i])
            match[i] = j
        m = 0
        for i in range(n):
            j = match[i]
            if j < 0:
                continue
            src[m, 0], src[m, 1], src[m, 2] = moved[i, 0], moved[i, 1], moved[i, 2]
            dst[m, 0], dst[m, 1], dst[m, 2] = ref[0, j], ref[1, j], ref[2, j]
            m += 1
        if m < 3:
            break  # no motion is determined: not converged
        cs = np.zeros(3)
        cd = np.zeros(3)
        for k in range(m):
            for a in range(3):
                cs[a] += src[k, a]
                cd[a] += dst[k, a]
        cs /= m
        cd /= m
        h = np.zeros((3, 3))
        for k in range(m):
            for a in range(3):
                for b in range(3):
                    h[a, b] += (src[k, a] - cs[a]) * (dst[k, b] - cd[b])
        u, _, vt = np.linalg.svd(h)
        d = np.eye(3)
        # A reflection is no rigid motion: flip the axis of the smallest singular value.
        if np.linalg.det(vt.T @ u.T) < 0:
            d[2, 2] = -1.0
        d_rot = vt.T @ d @ u.T
        d_trans = cd - d_rot @ cs
        rot = d_rot @ rot
        trans = d_rot @ trans + d_trans
        cos = min(1.0, max(-1.0, (d_rot[0, 0] + d_rot[1, 1] + d_rot[2, 2] - 1.0) / 2.0))
        step = np.sqrt(d_trans[0] ** 2 + d_trans[1] ** 2 + d_trans[2] ** 2)
        if np.arccos(cos) < rotation_eps and step < translation_eps:
            converged = True
            break
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = trans
    return t, done, converged, m


@dataclass(frozen=True, slots=True)
class Registration:
    """An ICP result: ``transform`` (target ← source, 4 × 4), whether the update fell below
    the limits within the iterations, how many ran, and the last correspondences."""

    transform: FloatArray
    converged: bool
    iterations: int
    correspondences: int


class ReachGrid:
    """Points on a grid of cells ``reach`` wide: the nearest point within the reach, exact,
    and point-to-point ICP with correspondences within it.

    >>> grid = ReachGrid(np.array([[0.0, 0, 0], [1.0, 0, 0]]), 0.5)
    >>> grid.nearest_distance(np.array([[0.1, 0, 0], [0.5, 0.4, 0], [9.0, 0, 0]])).round(2).tolist()
    [0.1, inf, inf]
    """

    def __init__(self, points: FloatArray, reach: float) -> None:
        if not reach > 0:
            raise ValueError("ReachGrid: the reach must be positive")
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        self.reach = float(reach)
        self.n_points = int(p.shape[0])
        coarse = self.reach * CELL_SLACK
        self.cell = coarse / FINE
        finite = p[np.isfinite(p).all(axis=1)]
        if finite.shape[0] == 0:
            lo = hi = np.zeros(3)
        else:
            lo, hi = finite.min(axis=0), finite.max(axis=0)
        self.inv = 1.0 / self.cell
        self.coarse_inv = 1.0 / (self.cell * FINE)  # as build_grid computes it
        #: Too wide a box for 21-bit cell keys: searched by a k-d tree instead.
        self.fits = bool(float(np.max((hi - lo) / self.cell)) + 3 < MAX_CELLS_PER_AXIS)
        self.points = p
        if self.fits:
            # A cell's base as build_grid takes it, so that keys computed here match.
            self.base = np.concatenate(
                [np.floor(lo * self.inv) - 1, np.floor(lo * self.coarse_inv) - 1]
            ).astype(np.int64)
            none = np.zeros(0, np.int64)
            table, ids, _, ref_sorted, r_start, _, _, _ = build_grid(p, p, none, self.cell, lo, hi)
            c_table, c_ids, *_ = build_grid(p, p, none, self.cell * FINE, lo, hi)
            self._grid = (table, ids, ref_sorted, r_start, c_table, c_ids)
            self._frame = (self.inv, self.cell, self.coarse_inv, self.base, OFFSETS, OFFSET_BOUNDS)

    def _tree_distance(self, query: FloatArray) -> FloatArray:
        from scipy.spatial import cKDTree

        d, _ = cKDTree(self.points).query(query, distance_upper_bound=self.reach)
        return np.asarray(d, dtype=np.float64)

    def nearest_distance(
        self, query: FloatArray, upper: float | FloatArray | None = None
    ) -> FloatArray:
        """The distance from each query to the nearest point, ``inf`` beyond the reach, or
        beyond ``upper`` (one bound, or one per query) where that is nearer.

        A bound lets a query that lands nowhere stop at the cells within it: most points
        reflected behind glass land nowhere, and the reach (the registration's) is several
        times the landing tolerances asked.
        """
        q = np.ascontiguousarray(query, dtype=np.float64).reshape(-1, 3)
        if self.n_points == 0 or q.shape[0] == 0:
            return np.full(q.shape[0], np.inf)
        if not self.fits:
            d = self._tree_distance(q)
            if upper is not None:
                d[d > np.broadcast_to(upper, d.shape)] = np.inf
            return d
        reach = np.full(q.shape[0], self.reach)
        if upper is not None:
            reach = np.minimum(reach, np.broadcast_to(np.asarray(upper, np.float64), reach.shape))
        out: FloatArray = _nearest_all(
            q,
            self._grid,
            self._frame,
            np.ascontiguousarray(reach * reach),
        )
        return out

    def register(
        self,
        source: FloatArray,
        max_distance: float,
        iterations: int,
        rotation_eps: float = np.deg2rad(0.1),
        translation_eps: float = 1e-3,
    ) -> Registration | None:
        """Point-to-point ICP of ``source`` onto the points; None when the grid cannot
        serve (``max_distance`` beyond the reach, or a box too wide for its keys).

        Converged means an update of less than ``rotation_eps`` (radians) and
        ``translation_eps`` (m), as small_gicp's criteria.

        >>> grid = ReachGrid(np.random.default_rng(0).uniform(-1, 1, (2000, 3)), 0.5)
        >>> moved = grid.points[::4] + [0.05, -0.02, 0.0]
        >>> r = grid.register(moved, 0.5, 30)
        >>> r.converged, bool(np.abs(r.transform[:3, 3] - [-0.05, 0.02, 0.0]).max() < 0.01)
        (True, True)
        """
        if not self.fits or max_distance > self.reach or self.n_points == 0:
            return None
        s = np.ascontiguousarray(source, dtype=np.float64).reshape(-1, 3)
        t, done, converged, m = _icp(
            s,
            self._grid,
            self._frame,
            float(max_distance),
            int(iterations),
            float(rotation_eps),
            float(translation_eps),
        )
        return Registration(t, bool(converged), int(done), int(m))


class ReachGridReference:
    """:class:`ReachGrid`'s answers by scipy's k-d tree and numpy: the plain form, for the
    tests and the benchmark's check of the labels: the same nearest points (but for exact
    ties, which each breaks its own way) and the same closed-form ICP step."""

    def __init__(self, points: FloatArray, reach: float) -> None:
        from scipy.spatial import cKDTree

        self.points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        self.reach = float(reach)
        self.n_points = int(self.points.shape[0])
        self.fits = True  #: a tree has no key range to outgrow
        self._tree = cKDTree(self.points) if self.n_points else None

    def _nearest(self, query: FloatArray, radius: float) -> tuple[FloatArray, NDArray[np.intp]]:
        if self._tree is None:
            return np.full(query.shape[0], np.inf), np.full(query.shape[0], -1)
        finite = np.isfinite(query).all(axis=1)
        d = np.full(query.shape[0], np.inf)
        i = np.full(query.shape[0], -1)
        if finite.any():
            df, jf = self._tree.query(query[finite], distance_upper_bound=radius)
            ok = df < radius
            d[np.flatnonzero(finite)[ok]] = df[ok]
            i[np.flatnonzero(finite)[ok]] = jf[ok]
        return d, i

    def nearest_distance(
        self, query: FloatArray, upper: float | FloatArray | None = None
    ) -> FloatArray:
        q = np.ascontiguousarray(query, dtype=np.float64).reshape(-1, 3)
        d = self._nearest(q, self.reach)[0]
        if upper is not None:
            d[d >= np.broadcast_to(np.asarray(upper, np.float64), d.shape)] = np.inf
        return d

    def register(
        self,
        source: FloatArray,
        max_distance: float,
        iterations: int,
        rotation_eps: float = np.deg2rad(0.1),
        translation_eps: float = 1e-3,
    ) -> Registration | None:
        if max_distance > self.reach or self.n_points == 0:
            return None
        s = np.ascontiguousarray(source, dtype=np.float64).reshape(-1, 3)
        rot, trans = np.eye(3), np.zeros(3)
        converged, done, m = False, 0, 0
        for _ in range(iterations):
            done += 1
            moved = s @ rot.T + trans
            _, j = self._nearest(moved, max_distance)
            keep = j >= 0
            m = int(keep.sum())
            if m < 3:
                break
            src, dst = moved[keep], self.points[j[keep]]
            cs, cd = src.mean(axis=0), dst.mean(axis=0)
            u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
            d = np.eye(3)
            if np.linalg.det(vt.T @ u.T) < 0:
                d[2, 2] = -1.0
            d_rot = vt.T @ d @ u.T
            d_trans = cd - d_rot @ cs
            rot, trans = d_rot @ rot, d_rot @ trans + d_trans
            cos = np.clip((np.trace(d_rot) - 1.0) / 2.0, -1.0, 1.0)
            if np.arccos(cos) < rotation_eps and np.linalg.norm(d_trans) < translation_eps:
                converged = True
                break
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = rot, trans
        return Registration(t, converged, done, m)
