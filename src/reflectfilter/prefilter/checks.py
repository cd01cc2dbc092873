"""analyzeObjectType (Algorithm 3): three checks of an object's type and their vote.

Where the paper contradicts itself, each check is read as Eq. 2 and the authors' code read
it: the mean intensity factor is f = mean I(behind) / mean I(on plane), glass above the
threshold; the intensity variation (Algorithm 4) is the *fraction* of behind-plane
intensities within ``similar`` × median of the median, glass at or above ``vary``; the
transformation check reflects the behind-plane points across the plane and registers them
(ICP) against the valid points: a small rigid motion means they were a mirror image of the
room. A check that cannot run abstains; evaluateResults' undefined ``m_PhongCurve`` is left
out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CheckConfig, Config, SensorProfile, VoteMode
from reflectfilter.labels import ObjectType, Vote
from reflectfilter.prefilter.continuation import surface_normals
from reflectfilter.prefilter.cue_geometry import at_phantom_incidence
from reflectfilter.prefilter.room import IcpTarget, room_planes, room_sight
from reflectfilter.prefilter.type_cues import (
    echo_vote,
    reflection_brightness,
    tested_geometry,
)
from reflectfilter.scan import ScanTuple
from reflectfilter.spatial.geometry import FloatArray, Plane, Rectangle
from reflectfilter.spatial.outline import even_sample


@dataclass(frozen=True, slots=True)
class CheckResult:
    """One check: its measured value, its vote, and how sure it is (0 = at the threshold)."""

    value: float | None
    vote: Vote
    margin: float = 0.0


@dataclass(frozen=True, slots=True)
class TransformationResult(CheckResult):
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fitness: float = 0.0  #: fraction of reflected points with a valid point near them after ICP
    converged: bool = False
    #: The 4×4 ICP result T (target ← reflected source); T ∘ reflection is the measured mirror.
    matrix: FloatArray = field(default_factory=lambda: np.eye(4))

    def transformed(self, rotation: FloatArray, translation: FloatArray) -> TransformationResult:
        """The same registration in the frame x ↦ R x + t: T' = P T P⁻¹."""
        p = np.eye(4)
        p[:3, :3], p[:3, 3] = rotation, translation
        t = p @ self.matrix @ np.linalg.inv(p)
        return replace(
            self,
            rotation_deg=rotation_angles_deg(t[:3, :3]),
            translation_m=(float(t[0, 3]), float(t[1, 3]), float(t[2, 3])),
            matrix=t,
        )


@dataclass(frozen=True, slots=True)
class GeometryResult(CheckResult):
    """Reflection geometry (:func:`type_cues.reflection_geometry`): the value is the share
    of the decided reflected points that the room contradicts."""

    lands: float = 0.0  #: share of the tested points that land on the room
    decided: int = 0  #: points landing or contradicted
    n: int = 0  #: points tested
    #: The plane the reflected points measured, where the test ran on it (not reported).
    plane: Plane | None = None


@dataclass(frozen=True, slots=True)
class BrightnessResult(CheckResult):
    """Reflection brightness (:func:`type_cues.reflection_brightness`): the value is the
    share of the landing points as dim as a glass reflection makes them."""

    median_ratio: float | None = None
    n: int = 0


def _abstain() -> CheckResult:
    return CheckResult(None, Vote.ABSTAIN)


#: The checks as named in the objects JSON: the paper's three in its order, then ours.
CHECK_NAMES = (
    "mean_intensity_factor",
    "transformation",
    "intensity_variation",
    "reflection_geometry",
    "reflection_brightness",
)


@dataclass(frozen=True, slots=True)
class TypeChecks:
    mean_intensity_factor: CheckResult
    transformation: TransformationResult
    intensity_variation: CheckResult
    type: ObjectType = field(default=ObjectType.UNRESOLVED)
    reflection_geometry: CheckResult = field(default_factory=_abstain)
    reflection_brightness: CheckResult = field(default_factory=_abstain)

    def results(self) -> list[CheckResult]:
        """The checks in the order of :data:`CHECK_NAMES`."""
        return [
            self.mean_intensity_factor,
            self.transformation,
            self.intensity_variation,
            self.reflection_geometry,
            self.reflection_brightness,
        ]

    def transformed(self, rotation: FloatArray, translation: FloatArray) -> TypeChecks:
        """The checks with the registration (and a measured plane) in the frame x ↦ R x + t."""
        geo = self.reflection_geometry
        if isinstance(geo, GeometryResult) and geo.plane is not None:
            geo = replace(geo, plane=geo.plane.transformed(rotation, translation))
        return replace(
            self,
            transformation=self.transformation.transformed(rotation, translation),
            reflection_geometry=geo,
        )

    def to_dict(self) -> dict[str, Any]:
        t = self.transformation
        return {
            "mean_intensity_factor": {
                "value": _number(self.mean_intensity_factor.value),
                "vote": self.mean_intensity_factor.vote.value,
            },
            "transformation": {
                "rotation_deg": [_number(v) for v in t.rotation_deg],
                "translation_m": [_number(v) for v in t.translation_m],
                "fitness": _number(t.fitness),
                "converged": t.converged,
                "vote": t.vote.value,
            },
            "intensity_variation": {
                "value": _number(self.intensity_variation.value),
                "vote": self.intensity_variation.vote.value,
            },
            "reflection_geometry": _cue_dict(self.reflection_geometry),
            "reflection_brightness": _cue_dict(self.reflection_brightness),
        }


def _cue_dict(c: CheckResult) -> dict[str, Any]:
    out: dict[str, Any] = {"value": _number(c.value), "vote": c.vote.value}
    if isinstance(c, GeometryResult):
        out |= {"lands": _number(c.lands), "decided": c.decided, "n": c.n}
    elif isinstance(c, BrightnessResult):
        out |= {"median_ratio": _number(c.median_ratio), "n": c.n}
    return out


def _finite(intensity: NDArray[np.float32]) -> NDArray[np.float32]:
    """The intensities a check can use: a NaN or inf says nothing about the surface."""
    ok = np.isfinite(intensity)
    return intensity if ok.all() else intensity[ok]


def _number(value: float | None) -> float | None:
    """A value for the JSON, which has no NaN or inf: those become null."""
    return value if value is None or np.isfinite(value) else None


def mean_intensity_factor(
    on_plane: NDArray[np.float32], behind: NDArray[np.float32], cfg: CheckConfig
) -> CheckResult:
    """Eq. 2: f = mean I(behind) / mean I(on plane); glass above the threshold.

    >>> mean_intensity_factor(np.full(10, 100.0), np.full(10, 90.0), CheckConfig()).vote.value
    'glass'
    """
    on_plane, behind = _finite(on_plane), _finite(behind)
    if on_plane.size < cfg.min_points or behind.size < cfg.min_points:
        return CheckResult(None, Vote.ABSTAIN)
    denom = float(np.mean(on_plane, dtype=np.float64))
    if denom <= 0:
        return CheckResult(None, Vote.ABSTAIN)
    f = float(np.mean(behind, dtype=np.float64)) / denom
    thr = cfg.intensity_factor_threshold
    margin = float(abs(np.log(max(f, 1e-12) / thr)))
    return CheckResult(f, Vote.GLASS if f > thr else Vote.MIRROR, margin)


def surface_echo_reading(mif: CheckResult, cfg: CheckConfig, sensor: SensorProfile) -> CheckResult:
    """The mean intensity factor read by what the object's own echo is (the weighted vote;
    :func:`type_cues.echo_vote`); Eq. 2's reading kept on a calibrated sensor."""
    if mif.value is None or sensor.intensity_calibrated:
        return mif
    return CheckResult(mif.value, *echo_vote(mif.value, cfg))


def intensity_variation(behind: NDArray[np.float32], cfg: CheckConfig) -> CheckResult:
    """Algorithm 4: fraction of behind-plane intensities close to their median.

    Almost constant intensities (a fraction at or above ``vary``) mean glass.

    >>> intensity_variation(np.array([10.0, 10, 10, 11, 50]), CheckConfig()).value
    0.8
    """
    behind = _finite(behind)
    if behind.size < cfg.min_points // 2 or behind.size == 0:
        return CheckResult(None, Vote.ABSTAIN)
    med = float(np.median(behind))
    if med <= 0:  # a sensor without intensities (all zero) says nothing here
        return CheckResult(None, Vote.ABSTAIN)
    close = np.abs(behind - med) < cfg.similar * med
    fraction = float(close.mean())
    margin = abs(fraction - cfg.vary) / cfg.vary
    return CheckResult(fraction, Vote.GLASS if fraction >= cfg.vary else Vote.MIRROR, margin)


def rotation_angles_deg(r: FloatArray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (Φ, Θ, Ψ; x-y-z fixed axes) of a rotation matrix, in degrees."""
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    roll = float(np.arctan2(r[2, 1], r[2, 2]))
    yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    return (float(np.rad2deg(roll)), float(np.rad2deg(pitch)), float(np.rad2deg(yaw)))


def transformation_check(
    plane: Plane, behind: FloatArray, target: IcpTarget, cfg: CheckConfig
) -> TransformationResult:
    """Reflect the behind-plane points across the plane and register them to the valid points.

    Converged with every |translation| ≤ ``icp_max_translation``, every |angle| ≤
    ``icp_max_rotation_deg`` and a fitness of at least ``icp_min_fitness`` → mirror;
    otherwise glass. Too few points abstain. The fitness
    (share of reflected points that land on a valid point after ICP) measures how much of
    the image the room explains: the margin of the vote.
    """
    if behind.shape[0] < cfg.icp_min_points or target.n_points < cfg.icp_min_points:
        return TransformationResult(None, Vote.ABSTAIN)
    import small_gicp

    source = np.ascontiguousarray(plane.reflect(behind), dtype=np.float64)
    cloud = small_gicp.PointCloud(source)
    if source.shape[0] > cfg.icp_max_points:
        # A pane seen through can put thousands of points behind its plane; the registration
        # needs their shape, not every hit: the target's voxel grid, then every k-th voxel
        # (the grid's order does not depend on the input's order).
        source = np.asarray(small_gicp.voxelgrid_sampling(cloud, target.voxel).points())[:, :3]
        source = np.ascontiguousarray(source[:: -(-source.shape[0] // cfg.icp_max_points)])
        cloud = small_gicp.PointCloud(source)
    reg = target.grid.register(source, cfg.icp_max_correspondence, cfg.icp_max_iterations)
    if reg is not None:
        t, converged = reg.transform, reg.converged
    else:  # a correspondence distance beyond the grid's reach, or a box too wide for it
        result = small_gicp.align(
            target.cloud,
            cloud,
            target.tree,
            registration_type="ICP",
            max_correspondence_distance=cfg.icp_max_correspondence,
            max_iterations=cfg.icp_max_iterations,
            num_threads=1,
        )
        t, converged = np.asarray(result.T_target_source), bool(result.converged)
    angles = rotation_angles_deg(t[:3, :3])
    trans = (float(t[0, 3]), float(t[1, 3]), float(t[2, 3]))
    moved = source @ t[:3, :3].T + t[:3, 3]
    inlier = cfg.icp_inlier_distance
    fitness = float(np.mean(target.nearest_distance(moved, inlier) <= inlier))
    worst_t = max(abs(v) for v in trans) / cfg.icp_max_translation
    worst_r = max(abs(a) for a in angles) / cfg.icp_max_rotation_deg
    is_mirror = converged and worst_t <= 1 and worst_r <= 1 and fitness >= cfg.icp_min_fitness
    if is_mirror:
        margin = fitness  # how much of the image the room explains is the proof
    else:
        # A glass vote. When the room explains too little of the image, the shortfall: the
        # reflected points may land where the sensor never looked (a mirror facing away), so
        # this is weak evidence. When it explains enough, how far past a limit the motion
        # ended; one that did not settle within the iterations is evidence too, since a
        # mirror image snaps onto the room.
        if fitness < cfg.icp_min_fitness:
            margin = min(1.0, cfg.icp_min_fitness - fitness)
        else:
            excess = max(worst_t, worst_r) - 1
            margin = min(1.0, max(excess, 0.0 if converged else 0.5))
    return TransformationResult(
        float(np.linalg.norm(t[:3, 3])),
        Vote.MIRROR if is_mirror else Vote.GLASS,
        abs(margin),
        angles,
        trans,
        fitness,
        converged,
        t,
    )


def check_weights(cfg: CheckConfig) -> tuple[float, ...]:
    """The weight of each check in the vote, in the order of :data:`CHECK_NAMES`. The
    majority vote (the paper's rule) counts the paper's three checks only."""
    if cfg.vote is VoteMode.MAJORITY:
        return (1.0, 1.0, 1.0, 0.0, 0.0)
    return (
        cfg.intensity_factor_weight,
        cfg.icp_weight,
        cfg.variation_weight,
        cfg.geometry_weight,
        cfg.brightness_weight,
    )


def vote_score(checks: list[CheckResult], mode: VoteMode, weights: tuple[float, ...] = ()) -> float:
    """The checks' votes summed: > 0 mirror, < 0 glass; abstentions count nothing.

    ``majority``: one vote each of the checks whose weight is not 0. ``weighted``: each
    vote counts with its margin from its threshold (capped at 1), times the check's weight,
    so a check sitting on its threshold hardly counts.
    """
    if mode is VoteMode.WEIGHTED:
        w = weights or (1.0,) * len(checks)
        return float(
            sum(
                wi * min(1.0, c.margin) * (1 if c.vote is Vote.MIRROR else -1)
                for c, wi in zip(checks, w, strict=True)
                if c.vote is not Vote.ABSTAIN
            )
        )
    w = weights or (1.0,) * len(checks)
    return float(
        sum(
            (1 if c.vote is Vote.MIRROR else -1)
            for c, wi in zip(checks, w, strict=True)
            if c.vote is not Vote.ABSTAIN and wi > 0
        )
    )


def type_of_score(score: float) -> ObjectType:
    """The type a summed vote says: mirror above 0, glass below, unresolved at 0."""
    if score > 0:
        return ObjectType.MIRROR
    if score < 0:
        return ObjectType.GLASS
    return ObjectType.UNRESOLVED


def vote(checks: list[CheckResult], mode: VoteMode, weights: tuple[float, ...] = ()) -> ObjectType:
    """evaluateResults: the object's type from the checks' votes (:func:`vote_score`); a tie
    or no vote at all is unresolved.

    >>> m, g = CheckResult(1, Vote.MIRROR), CheckResult(1, Vote.GLASS)
    >>> a = CheckResult(None, Vote.ABSTAIN)
    >>> vote([m, m, g], VoteMode.MAJORITY).value, vote([m, g, a], VoteMode.MAJORITY).value
    ('mirror', 'unresolved')
    """
    return type_of_score(vote_score(checks, mode, weights))


def analyze_object_type(
    scan: ScanTuple,
    rect: Rectangle,
    on_idx: NDArray[np.intp],
    behind_idx: NDArray[np.intp],
    target: IcpTarget,
    cfg: Config,
    mirrors: Sequence[Rectangle] = (),
) -> TypeChecks:
    """Algorithm 3: the checks of the points on the object and behind it, and their vote.
    ``mirrors``: the mirrors found before, which may reflect its image once more."""
    c = cfg.checks
    mif = mean_intensity_factor(scan.intensity[on_idx], scan.intensity[behind_idx], c)
    if c.vote is VoteMode.WEIGHTED and c.echo_reading:
        mif = surface_echo_reading(mif, c, cfg.sensor)
    var = intensity_variation(scan.intensity[behind_idx], c)
    geo, bright = reflection_checks(scan, rect, behind_idx, target, cfg, mirrors)
    weights = check_weights(c)
    trans = TransformationResult(None, Vote.ABSTAIN)  # not run
    if weights[1] > 0:
        trans = transformation_check(rect.plane, scan.xyz[behind_idx], target, c)
    kind = vote([mif, trans, var, geo, bright], c.vote, weights)
    if kind is ObjectType.MIRROR and trans.value is None:
        # Without a say in the type, the registration still measures a mirror's plane
        # (extent.refine_mirror_plane) and weighs its views in the post-filter; of glass,
        # what lies behind is mostly real and measures no plane.
        trans = transformation_check(rect.plane, scan.xyz[behind_idx], target, c)
    return TypeChecks(mif, trans, var, kind, geo, bright)


def reflection_checks(
    scan: ScanTuple,
    rect: Rectangle,
    behind_idx: NDArray[np.intp],
    target: IcpTarget,
    cfg: Config,
    mirrors: Sequence[Rectangle] = (),
) -> tuple[CheckResult, CheckResult]:
    """The reflection geometry and brightness tests (:mod:`type_cues`) and their votes;
    ``mirrors``: the mirrors found before."""
    c = cfg.checks
    if behind_idx.size < c.cue_min_points or target.n_points < c.icp_min_points:
        return _abstain(), _abstain()
    # A bounded, even sample, taken whatever order the scan's points come in.
    idx = np.sort(behind_idx[even_sample(scan.xyz[behind_idx], c.cue_max_points)])
    sight = room_sight(scan, target)
    xyz = scan.xyz[idx]
    r, g = tested_geometry(
        rect,
        xyz,
        sight,
        target.nearest_distance,
        target.register_on_surfaces,
        c,
        cfg.sensor,
        lambda: room_planes(scan, target, cfg),
        mirrors,
        cfg.clean.plane_distance,
    )
    if g.decided < c.cue_min_points:
        geo: CheckResult = GeometryResult(None, Vote.ABSTAIN, 0.0, g.lands, g.decided, g.n)
    else:
        thr = c.contradicted_threshold
        is_glass = g.contradicted > thr
        margin = abs(g.contradicted - thr) / ((1.0 - thr) if is_glass else thr)
        says = Vote.GLASS if is_glass else Vote.MIRROR
        geo = GeometryResult(g.contradicted, says, margin, g.lands, g.decided, g.n, g.plane)
    if not (cfg.sensor.intensity_calibrated or c.brightness_raw):
        return geo, _abstain()
    own_rng = np.linalg.norm(xyz - scan.origin, axis=1)
    incidence = None
    if c.brightness_incidence:
        plane = rect.plane if g.plane is None else g.plane
        b_cfg = cfg.behind

        def incidence(q: FloatArray, tol: FloatArray) -> FloatArray:
            normal, planar = surface_normals(
                q, b_cfg.continue_tolerances * tol, target.points, b_cfg.continue_min_points
            )
            # A raw amplitude is compared by its median against R² bounds a few per cent
            # apart (``transmission_ratio``): a source that cannot be carried to the
            # phantom's incidence (no plane at it, or grazing) is left out (NaN).
            uncarried = 1.0 if cfg.sensor.intensity_calibrated else np.nan
            return at_phantom_incidence(plane, scan.origin, q, normal, planar, uncarried)

    b = reflection_brightness(r, scan.intensity[idx], own_rng, sight, c, cfg.sensor, incidence)
    if b.n < c.cue_min_points:
        bright: CheckResult = BrightnessResult(None, Vote.ABSTAIN, 0.0, None, b.n)
    else:
        # Only glass makes its phantoms dim; bright points behind a plane are a mirror's
        # phantoms or real surfaces behind glass alike: no vote.
        thr = c.dim_threshold
        is_glass = b.dim > thr
        margin = (b.dim - thr) / (1.0 - thr) if is_glass else 0.0
        top, floor = c.transmission_ratio, c.transmission_floor
        if not cfg.sensor.intensity_calibrated and b.median_ratio < top and floor < top:
            # What only glass shows: landing points dimmer than any mirror's image (R ≥ 0.8:
            # R² ≥ 0.64) are real surfaces seen through a tinted pane, at (1 − R)² of their
            # own (R 0.15–0.35: 0.42–0.72), that land where the room is symmetric about it;
            # the margin reaches 1 at (1 − 0.35)². Dev split 0-99, Hokuyo, sources carried
            # to the phantom's incidence: mirrors' medians 0.63–0.91 but two (0.26, 0.44),
            # panes with landing real points 0.51–0.70. Not on a calibrated sensor: there
            # (the QT64's strongest/last returns) mirrors measured down to 0.51 (dev).
            is_glass = True
            margin = max(margin, min(1.0, (top - b.median_ratio) / (top - floor)))
        bright = BrightnessResult(
            b.dim, Vote.GLASS if is_glass else Vote.ABSTAIN, margin, b.median_ratio, b.n
        )
        if is_glass and geo.vote is Vote.MIRROR and c.dim_image_is_glass:
            # The geometry says the points behind are an image; a tinted or coated pane's
            # phantoms are one too. Only the brightness tells whose: as dim as only glass
            # makes them, the image is no evidence of a mirror (3DRef: a front's second
            # pane, 0.09 contradicted and 0.55 of its landing points dim).
            geo = replace(geo, vote=Vote.ABSTAIN, margin=0.0)
    return geo, bright
