import numpy as np
import pytest

from reflectfilter.config import CheckConfig, VoteMode
from reflectfilter.labels import ObjectType, Vote
from reflectfilter.prefilter.checks import (
    CheckResult,
    intensity_variation,
    mean_intensity_factor,
    rotation_angles_deg,
    transformation_check,
    vote,
)
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.spatial.geometry import Plane

CFG = CheckConfig()


def test_mean_intensity_factor_reads_behind_over_on_plane() -> None:
    on = np.full(50, 1000.0, np.float32)
    res = mean_intensity_factor(on, np.full(50, 800.0, np.float32), CFG)
    assert np.isclose(res.value, 0.8) and res.vote is Vote.GLASS
    res = mean_intensity_factor(on, np.full(50, 300.0, np.float32), CFG)
    assert np.isclose(res.value, 0.3) and res.vote is Vote.MIRROR
    assert mean_intensity_factor(on[:3], on, CFG).vote is Vote.ABSTAIN


def test_intensity_variation_constant_is_glass_varying_is_mirror() -> None:
    rng = np.random.default_rng(0)
    constant = rng.normal(1000, 50, 200).astype(np.float32)  # nearly all within ±20 %
    varying = rng.uniform(100, 10000, 200).astype(np.float32)
    assert intensity_variation(constant, CFG).vote is Vote.GLASS
    res = intensity_variation(varying, CFG)
    assert res.vote is Vote.MIRROR and res.value is not None and res.value < CFG.vary


def _room(rng: np.random.Generator) -> np.ndarray:
    """Points on the floor, two walls and a box: enough structure to pin ICP down."""
    floor = np.c_[rng.uniform(-2, 2, 3000), rng.uniform(0, 4, 3000), np.zeros(3000)]
    wall = np.c_[np.full(2000, -2.0), rng.uniform(0, 4, 2000), rng.uniform(0, 2.5, 2000)]
    back = np.c_[rng.uniform(-2, 2, 2000), np.zeros(2000), rng.uniform(0, 2.5, 2000)]
    boxx = np.c_[rng.uniform(-1.5, -1.0, 500), np.full(500, 1.5), rng.uniform(0, 0.8, 500)]
    return np.vstack([floor, wall, back, boxx])


def test_transformation_check_recovers_mirror_and_rejects_glass() -> None:
    rng = np.random.default_rng(4)
    room = _room(rng)
    mirror = Plane(np.array([0.0, -1.0, 0.0]), 4.0)  # y = 4, facing the room
    # Phantoms: a part of the room seen in the mirror, i.e. reflected behind y = 4.
    seen = room[rng.choice(room.shape[0], 1500, replace=False)]
    phantoms = mirror.reflect(seen)
    target = IcpTarget(room, CFG.icp_target_voxel)
    res = transformation_check(mirror, phantoms, target, CFG)
    assert res.vote is Vote.MIRROR and res.converged and res.fitness > 0.9
    assert max(abs(v) for v in res.translation_m) < 0.05
    assert max(abs(a) for a in res.rotation_deg) < 1.0
    # Glass: real objects behind the pane; reflected they land in empty space.
    behind = np.c_[rng.uniform(-3, 3, 1500), rng.uniform(6, 9, 1500), rng.uniform(0, 3, 1500)]
    assert transformation_check(mirror, behind, target, CFG).vote is Vote.GLASS
    assert transformation_check(mirror, behind[:3], target, CFG).vote is Vote.ABSTAIN


def test_transformation_check_measures_a_known_rigid_offset() -> None:
    rng = np.random.default_rng(5)
    room = _room(rng)
    mirror = Plane(np.array([0.0, -1.0, 0.0]), 4.0)
    seen = room[rng.choice(room.shape[0], 3000, replace=False)]
    offset = np.array([0.1, 0.0, 0.05])  # the phantoms are displaced by a known offset
    target = IcpTarget(room, 0.02)
    res = transformation_check(mirror, mirror.reflect(seen + offset), target, CFG)
    assert np.allclose(res.translation_m, -offset, atol=0.02)


def test_rotation_angles() -> None:
    c, s = np.cos(np.deg2rad(30)), np.sin(np.deg2rad(30))
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert np.allclose(rotation_angles_deg(rz), (0, 0, 30))


def test_vote_majority_and_weighted() -> None:
    m, g, a = (
        CheckResult(1.0, Vote.MIRROR, 0.1),
        CheckResult(1.0, Vote.GLASS, 0.9),
        CheckResult(None, Vote.ABSTAIN),
    )
    assert vote([m, m, g], VoteMode.MAJORITY) is ObjectType.MIRROR
    assert vote([g, g, m], VoteMode.MAJORITY) is ObjectType.GLASS
    assert vote([m, g, a], VoteMode.MAJORITY) is ObjectType.UNRESOLVED
    assert vote([a, a, a], VoteMode.MAJORITY) is ObjectType.UNRESOLVED
    # Weighted: one sure glass vote outweighs two unsure mirror votes ...
    assert vote([m, m, g], VoteMode.WEIGHTED) is ObjectType.GLASS
    # ... and a heavily weighted check outweighs two sure votes against it.
    sure_m = CheckResult(1.0, Vote.MIRROR, 1.0)
    assert vote([g, sure_m, g], VoteMode.WEIGHTED, (1.0, 3.0, 1.0)) is ObjectType.MIRROR
    assert vote([g, sure_m, g], VoteMode.WEIGHTED) is ObjectType.GLASS


def test_intensity_checks_abstain_without_intensities() -> None:
    zeros = np.zeros(100, np.float32)
    assert intensity_variation(zeros, CFG).vote is Vote.ABSTAIN
    assert mean_intensity_factor(zeros, zeros, CFG).vote is Vote.ABSTAIN


def test_non_finite_intensities_are_left_out_and_never_reach_the_json() -> None:
    import json

    from reflectfilter.prefilter.checks import TransformationResult, TypeChecks

    cfg = CheckConfig()
    on = np.full(20, 100.0, np.float32)
    behind = np.full(20, 90.0, np.float32)
    behind[:5] = np.nan
    behind[5] = np.inf
    mif = mean_intensity_factor(on, behind, cfg)
    assert mif.value == pytest.approx(0.9)  # 14 finite values of 90 over 100
    var = intensity_variation(behind, cfg)
    assert var.value == pytest.approx(1.0)
    # All intensities NaN: the checks cannot run and abstain.
    nan = np.full(20, np.nan, np.float32)
    assert mean_intensity_factor(on, nan, cfg).vote is Vote.ABSTAIN
    assert intensity_variation(nan, cfg).vote is Vote.ABSTAIN
    doc = TypeChecks(
        CheckResult(float("nan"), Vote.ABSTAIN), TransformationResult(None, Vote.ABSTAIN), var
    ).to_dict()
    text = json.dumps(doc, allow_nan=False)  # raises on a NaN
    assert json.loads(text)["mean_intensity_factor"]["value"] is None
