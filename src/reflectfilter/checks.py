"""analyzeObjectType (Algorithm 3): three checks of an object's type and their vote.

How each check is read follows NOTES §1: the mean intensity factor is
f = mean I(behind) / mean I(on plane), glass above the threshold; the intensity variation
is the fraction of behind-plane intensities within ``similar`` × median of the median,
glass at or above ``vary``; the transformation check reflects the behind-plane points
across the plane and registers them (ICP) against the valid points: a small rigid motion
means they were a mirror image of the room. A check that cannot run abstains.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import CheckConfig, VoteMode
from reflectfilter.geometry import FloatArray, Plane
from reflectfilter.labels import ObjectType, Vote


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


@dataclass(frozen=True, slots=True)
class TypeChecks:
    mean_intensity_factor: CheckResult
    transformation: TransformationResult
    intensity_variation: CheckResult
    type: ObjectType = field(default=ObjectType.UNRESOLVED)


def mean_intensity_factor(
    on_plane: NDArray[np.float32], behind: NDArray[np.float32], cfg: CheckConfig
) -> CheckResult:
    """Eq. 2: f = mean I(behind) / mean I(on plane); glass above the threshold.

    >>> mean_intensity_factor(np.full(10, 100.0), np.full(10, 90.0), CheckConfig()).vote.value
    'glass'
    """
    if on_plane.size < cfg.min_points or behind.size < cfg.min_points:
        return CheckResult(None, Vote.ABSTAIN)
    denom = float(np.mean(on_plane, dtype=np.float64))
    if denom <= 0:
        return CheckResult(None, Vote.ABSTAIN)
    f = float(np.mean(behind, dtype=np.float64)) / denom
    thr = cfg.intensity_factor_threshold
    margin = float(abs(np.log(max(f, 1e-12) / thr)))
    return CheckResult(f, Vote.GLASS if f > thr else Vote.MIRROR, margin)


def intensity_variation(behind: NDArray[np.float32], cfg: CheckConfig) -> CheckResult:
    """Algorithm 4: fraction of behind-plane intensities close to their median.

    Almost constant intensities (a fraction at or above ``vary``) mean glass.

    >>> intensity_variation(np.array([10.0, 10, 10, 11, 50]), CheckConfig()).value
    0.8
    """
    if behind.size < cfg.min_points // 2 or behind.size == 0:
        return CheckResult(None, Vote.ABSTAIN)
    med = float(np.median(behind))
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
    plane: Plane, behind: FloatArray, valid: FloatArray, cfg: CheckConfig
) -> TransformationResult:
    """Reflect the behind-plane points across the plane and register them to the valid points.

    Converged with every |translation| ≤ ``icp_max_translation`` and every |angle| ≤
    ``icp_max_rotation_deg`` → mirror; otherwise glass. Too few points abstain.
    """
    if behind.shape[0] < cfg.icp_min_points or valid.shape[0] < cfg.icp_min_points:
        return TransformationResult(None, Vote.ABSTAIN)
    import small_gicp

    source = plane.reflect(behind)
    result = small_gicp.align(
        np.ascontiguousarray(valid, dtype=np.float64),
        np.ascontiguousarray(source, dtype=np.float64),
        registration_type="ICP",
        downsampling_resolution=0.02,
        max_correspondence_distance=cfg.icp_max_correspondence,
        max_iterations=cfg.icp_max_iterations,
        num_threads=1,
    )
    t = np.asarray(result.T_target_source)
    angles = rotation_angles_deg(t[:3, :3])
    trans = tuple(float(v) for v in t[:3, 3])
    converged = bool(result.converged)
    # Fitness: how much of the reflected set lands on valid points (the strength of the proof).
    fitness = min(1.0, float(result.num_inliers) / max(1, source.shape[0]))
    small = (
        max(abs(v) for v in trans) <= cfg.icp_max_translation
        and max(abs(a) for a in angles) <= cfg.icp_max_rotation_deg
    )
    is_mirror = converged and small and fitness > 0
    # Margin: worst of translation/rotation headroom, scaled by the fit.
    headroom = min(
        1 - max(abs(v) for v in trans) / cfg.icp_max_translation,
        1 - max(abs(a) for a in angles) / cfg.icp_max_rotation_deg,
    )
    margin = abs(headroom) * fitness if converged else 0.0
    return TransformationResult(
        float(np.linalg.norm(t[:3, 3])),
        Vote.MIRROR if is_mirror else Vote.GLASS,
        margin,
        angles,
        (trans[0], trans[1], trans[2]),
        fitness,
        converged,
    )


def vote(checks: list[CheckResult], mode: VoteMode) -> ObjectType:
    """evaluateResults: the object's type from the checks' votes.

    ``majority``: a type needs more votes than the other among the checks that did not
    abstain; a tie (or no vote at all) is unresolved. ``weighted``: each vote counts with
    its margin from its threshold, so a check sitting on its threshold hardly counts.

    >>> m, g = CheckResult(1, Vote.MIRROR), CheckResult(1, Vote.GLASS)
    >>> a = CheckResult(None, Vote.ABSTAIN)
    >>> vote([m, m, g], VoteMode.MAJORITY).value, vote([m, g, a], VoteMode.MAJORITY).value
    ('mirror', 'unresolved')
    """
    if mode is VoteMode.WEIGHTED:
        score = sum(
            (c.margin if c.vote is Vote.MIRROR else -c.margin)
            for c in checks
            if c.vote is not Vote.ABSTAIN
        )
    else:
        score = sum(
            (1 if c.vote is Vote.MIRROR else -1) for c in checks if c.vote is not Vote.ABSTAIN
        )
    if score > 0:
        return ObjectType.MIRROR
    if score < 0:
        return ObjectType.GLASS
    return ObjectType.UNRESOLVED
