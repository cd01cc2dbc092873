"""The extent and the plane of a found object, measured beyond its own echoes.

A mirror's own echoes are few (the dust on it); most of its phantoms come without a surface
echo in their pulse, yet each one's ray crossed the plane where the mirror is. So the extent
grows over the crossings of the phantoms, and the plane is measured from the registration of
the phantoms onto the room: T ∘ reflection is the reflection across the true plane
(Sec. III-B's ICP check, used to measure rather than only to vote).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config, ObjectConfig, SensorProfile
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.checks import GeometryResult, TypeChecks
from reflectfilter.prefilter.objects import cluster
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle


def refine_mirror_plane(rect: Rectangle, checks: TypeChecks, cfg: Config) -> Plane:
    """The mirror plane measured by ICP ∘ reflection, if close to the fitted plane.

    A mirror's only: behind glass most points are real, and their reflection measures no
    plane."""
    plane = rect.plane
    t = checks.transformation
    if not cfg.checks.refine_plane or checks.type is not ObjectType.MIRROR:
        return plane
    geo = checks.reflection_geometry
    if isinstance(geo, GeometryResult) and geo.plane is not None:
        # The type test measured the plane from the image (the fitted one was degrees off)
        # and found the image fits the room on it: the mirror's plane.
        return geo.plane
    if not t.converged:
        return plane
    return _measured_plane(plane, t.matrix, rect.centre, cfg)


def _measured_plane(plane: Plane, t: FloatArray, centre: FloatArray, cfg: Config) -> Plane:
    """The plane of the reflection T ∘ (reflection across ``plane``), facing the same side,
    if it lies within the refinement limits of ``plane`` at ``centre``; else ``plane``."""
    refined = Plane.from_reflection(t @ plane.reflection_matrix()).facing(centre + plane.normal)
    offset = abs(float(refined.signed_distance(centre[None, :])[0]))
    c = cfg.checks
    if refined.angle_to(plane) <= c.refine_max_angle_deg and offset <= c.refine_max_offset:
        return refined
    return plane


def refine_on_surfaces(
    plane: Plane, centre: FloatArray, deep: FloatArray, target: IcpTarget, cfg: Config
) -> Plane:
    """The mirror plane measured again by registering its explained phantoms point-to-plane.

    The phantoms ``deep`` behind the plane (more than ``objects.grow_depth``) whose
    reflection lands on the room are registered onto the room's surfaces; T ∘ reflection is
    the reflection across the measured plane. Kept only when it stays within the refinement
    limits of the plane it started from, and measured only from as many landing phantoms as
    the reflection tests need (``checks.cue_min_points``): a mirror that images mostly what
    the sensor did not see (the ceiling above a QT64) lands a few dozen, bunched on one
    surface, whose noise turns the plane more than its echoes' fit is off.
    """
    c = cfg.checks
    image = plane.reflect(deep)
    image = image[target.nearest_distance(image, c.icp_inlier_distance) <= c.icp_inlier_distance]
    if image.shape[0] < c.cue_min_points:
        return plane
    t = target.register_on_surfaces(image, 2 * c.icp_inlier_distance, c.icp_max_iterations)
    return plane if t is None else _measured_plane(plane, t, centre, cfg)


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
    # Clustered in the plane's own coordinates (distances are the same): the points are
    # flat there, and the cluster search spans a square of cells instead of a cube.
    flat = np.zeros_like(both)
    flat[:, :2] = (both - rect.centre) @ rect.axes.T
    labels = cluster(flat, np.linalg.norm(both - origin, axis=1), wide, sensor)
    connected = np.isin(labels, np.unique(labels[: on_seeds.shape[0]]))
    return Rectangle.from_points(plane, both[connected], sampled=True)


#: Which of the crossings (by index) the growth may follow: asked lazily, see below.
Keep = Callable[[NDArray[np.intp]], NDArray[np.bool_]]


class LazyKeep:
    """A per-crossing test asked once per crossing and only for those asked about.

    The growth considers only the crossings within ``grow_limit`` of its rectangle; the
    test of the others (a nearest-neighbour search per point deep behind the plane, most
    of a scan behind a pane seen through) is never needed.
    """

    def __init__(self, n: int, keep: Keep) -> None:
        self.keep = keep
        self.known = np.zeros(n, np.bool_)
        self.kept = np.zeros(n, np.bool_)

    def among(self, mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """``mask`` and the test."""
        ask = np.flatnonzero(mask & ~self.known)
        if ask.size:
            self.kept[ask] = self.keep(ask)
            self.known[ask] = True
        out: NDArray[np.bool_] = mask & self.kept
        return out


def grow_until_stable(
    rect: Rectangle,
    seeds: FloatArray,
    crossings: FloatArray,
    origin: FloatArray,
    cfg: Config,
    keep: Keep | None = None,
) -> Rectangle:
    """``grow_extent`` repeated from its own result until the rectangle stops growing.

    One pass reaches ``grow_limit`` beyond the rectangle; a pane wider than that (the 3DRef
    glass front: 8.6 m where the glass's own echoes cover 3.4 m) needs several. ``keep``:
    which crossings count, if not all (asked only about those near enough to join).
    """
    lazy = None if keep is None else LazyKeep(crossings.shape[0], keep)
    previous: NDArray[np.bool_] | None = None
    for _ in range(cfg.behind.grow_passes):
        near = joinable_near(rect, crossings, cfg.objects)
        if lazy is not None:
            near = lazy.among(near)
        if previous is not None and np.array_equal(near, previous):
            # The same points as the pass that made ``rect``: it would make ``rect`` again.
            return rect
        previous = near
        grown = grow_extent(rect, seeds, crossings, origin, cfg.objects, cfg.sensor, near)
        if grown.width * grown.height <= rect.width * rect.height * (1 + 1e-6):
            return grown
        rect = grown
    return rect
