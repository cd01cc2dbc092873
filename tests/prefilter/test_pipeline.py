"""The whole pre-filter on simulated rooms (the simulator's truth is the answer)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reflectfilter import Config, Label, Pose, PreFilter, ScanTuple
from reflectfilter.config import CheckConfig
from reflectfilter.errors import ScanDataError
from reflectfilter.labels import ObjectType
from reflectfilter.sim import SimulatedScan, TruthClass, load_scene, simulate

SCENES = ("paper-mirror", "paper-glass", "clutter")


@pytest.fixture(scope="module")
def sims() -> dict[str, SimulatedScan]:
    return {name: simulate(load_scene(name), seed=1) for name in SCENES}


@pytest.fixture(scope="module")
def results(sims: dict[str, SimulatedScan]) -> dict[str, object]:
    return {name: PreFilter().process(sim.scan) for name, sim in sims.items()}


def test_room_with_a_mirror(sims, results) -> None:  # type: ignore[no-untyped-def]
    sim, res = sims["paper-mirror"], results["paper-mirror"]
    assert [o.type for o in res.objects] == [ObjectType.MIRROR]
    phantom = sim.truth.cls == TruthClass.PHANTOM
    assert np.mean(res.labels[phantom] == Label.MIRRORED) > 0.95
    # The corrected positions of the phantoms lie back on the real surfaces.
    hit = phantom & (res.labels == Label.MIRRORED)
    err = np.linalg.norm(res.corrected[hit] - sim.truth.true_xyz[hit], axis=1)
    assert np.median(err) < 0.05
    # Everything else keeps its position.
    rest = res.labels != Label.MIRRORED
    assert np.array_equal(res.corrected[rest], sim.scan.xyz[rest])
    obj = res.objects[0]
    assert (
        abs(max(obj.width, obj.height) - 0.6) < 0.1 and abs(min(obj.width, obj.height) - 0.4) < 0.1
    )


def test_room_with_glass_doors(sims, results) -> None:  # type: ignore[no-untyped-def]
    sim, res = sims["paper-glass"], results["paper-glass"]
    assert res.objects and all(o.type is ObjectType.GLASS for o in res.objects)
    behind = sim.truth.cls == TruthClass.BEHIND_GLASS
    assert behind.sum() > 5000  # the doors' whole see-through area, not the glass patch
    # Kept as real (0.996 measured, seed 1): valid or behind glass, never a phantom.
    assert np.isin(res.labels[behind], [Label.VALID, Label.BEHIND_GLASS]).mean() >= 0.99
    assert not np.isin(res.labels[behind], [Label.MIRRORED, Label.UNRESOLVED]).any()
    # The pulses with an echo on the glass: their echo from behind is behind the glass found.
    through_patch = behind & np.isin(
        sim.scan.beam, sim.scan.beam[sim.truth.cls == TruthClass.ON_GLASS]
    )
    assert through_patch.sum() > 50
    assert np.mean(res.labels[through_patch] == Label.BEHIND_GLASS) >= 0.95
    on_glass = sim.truth.cls == TruthClass.ON_GLASS
    assert np.mean(res.labels[on_glass] == Label.GLASS_SURFACE) > 0.9
    assert not (res.labels == Label.MIRRORED).any()


def test_room_with_furniture_and_no_mirror(sims, results) -> None:  # type: ignore[no-untyped-def]
    sim, res = sims["clutter"], results["clutter"]
    # Furniture edges give double echoes; none of them may become an object.
    assert (sim.truth.cls == TruthClass.EDGE).sum() > 100
    assert res.objects == []
    alarms = [Label.MIRROR_SURFACE, Label.GLASS_SURFACE, Label.MIRRORED, Label.UNRESOLVED]
    assert not np.isin(res.labels, alarms).any()


def test_output_is_aligned_with_input(sims, results) -> None:  # type: ignore[no-untyped-def]
    sim, res = sims["paper-mirror"], results["paper-mirror"]
    out = res.labelled_scan(sim.scan)
    assert len(out) == len(sim.scan)
    assert np.array_equal(out.fields["label"], res.labels)
    assert out.fields["rx"].dtype == np.float32
    doc = res.objects_json()
    assert set(doc) == {"frame", "objects", "timing_ms", "memory_mb", "config"}
    assert doc["frame"] == "points"
    obj = doc["objects"][0]
    paper = {"mean_intensity_factor", "transformation", "intensity_variation"}
    assert set(obj["checks"]) == paper | {"reflection_geometry", "reflection_brightness"}
    assert len(obj["corners"]) == 4 and len(obj["plane"]) == 4


def test_another_frame_gives_the_same_labels(sims, results) -> None:  # type: ignore[no-untyped-def]
    sim, res = sims["paper-mirror"], results["paper-mirror"]
    pose = Pose(np.array([10.0, -3.0, 1.5]), np.array([0.9, 0.1, -0.2, 0.35]))
    moved = PreFilter().process(sim.scan.transformed(pose))
    # The work is done in the sensor frame, which the moved scan reaches only up to round-off
    # (1e-15 m): a point exactly at a tolerance's edge may flip, and with it one point of a
    # rectangle's outline. Anything more than such a flip is a frame-dependent result.
    assert [o.type for o in moved.objects] == [o.type for o in res.objects]
    rot, trans = pose.rotation_matrix(), pose.translation
    for a, b in zip(res.objects, moved.objects, strict=True):
        back = (b.rectangle.corners() - trans) @ rot  # in any order: axes may flip
        gaps = np.linalg.norm(back[:, None] - a.rectangle.corners()[None], axis=2)
        assert gaps.min(axis=0).max() < 2e-3
    assert np.count_nonzero(moved.labels != res.labels) <= 1e-4 * len(res.labels)


@settings(
    max_examples=3, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**32 - 1))
def test_shuffling_points_does_not_change_labels(sims, results, seed: int) -> None:  # type: ignore[no-untyped-def]
    sim, res = sims["paper-mirror"], results["paper-mirror"]
    perm = np.random.default_rng(seed).permutation(len(sim.scan))
    shuffled = PreFilter().process(sim.scan.select(perm))
    assert np.array_equal(shuffled.labels, res.labels[perm])


def test_single_echo_scan_has_no_objects(sims) -> None:  # type: ignore[no-untyped-def]
    scan = sims["paper-mirror"].scan
    first = scan.select(scan.echo == 1)
    res = PreFilter().process(first)
    assert res.objects == []
    assert set(np.unique(res.labels).tolist()) <= {Label.VALID, Label.FILTERED}


def test_nan_and_inf_points_are_filtered_not_fatal() -> None:
    rng = np.random.default_rng(0)
    xyz = np.c_[rng.uniform(-2, 2, 2000), np.full(2000, 3.0), rng.uniform(0, 2, 2000)]
    xyz[:5] = np.nan
    xyz[5:8] = np.inf
    scan = ScanTuple.from_arrays(xyz, intensity=np.ones(2000), echo=np.ones(2000))
    res = PreFilter().process(scan)
    assert (res.labels[:8] == Label.FILTERED).all()
    assert (res.labels[8:] == Label.VALID).mean() > 0.9


def test_empty_scan_is_an_error() -> None:
    with pytest.raises(ScanDataError, match="no points"):
        PreFilter().process(ScanTuple.from_arrays(np.zeros((0, 3))))


def test_majority_vote_is_the_papers_rule(sims) -> None:  # type: ignore[no-untyped-def]
    cfg = Config().updated(checks={"vote": "majority"})
    res = PreFilter(cfg).process(sims["paper-glass"].scan)
    assert res.objects and all(o.type is ObjectType.GLASS for o in res.objects)


def test_far_from_the_origin_corrected_points_keep_float64(sims) -> None:  # type: ignore[no-untyped-def]
    """A scan in UTM coordinates: float32 would round rx ry rz by centimetres, so they stay
    float64; every phantom's corrected point is its reflection across the mirror's plane
    (by hand)."""
    sim = sims["paper-mirror"]
    shift = np.array([512_345.678, 5_401_234.567, 310.25])
    pose = Pose(sim.scan.viewpoint.translation + shift, sim.scan.viewpoint.rotation)
    moved = ScanTuple(
        sim.scan.xyz + shift, sim.scan.intensity, sim.scan.echo, sim.scan.beam, {}, pose
    )
    res = PreFilter().process(moved)
    out = res.labelled_scan(moved)
    assert out.fields["rx"].dtype == np.float64
    (mirror,) = [o for o in res.objects if o.type is ObjectType.MIRROR]
    a, b, c, d = mirror.rectangle.plane.as_tuple()
    n = np.array([a, b, c])
    phantoms = np.flatnonzero(res.labels == Label.MIRRORED)
    assert phantoms.size > 100
    p = moved.xyz[phantoms]
    by_hand = p - 2 * (p @ n + d)[:, None] * n
    got = np.stack([out.fields[k][phantoms] for k in ("rx", "ry", "rz")], axis=1)
    np.testing.assert_allclose(got, by_hand, rtol=0, atol=1e-6)
    unmoved = res.labels != Label.MIRRORED
    assert np.array_equal(out.fields["rx"][unmoved], moved.xyz[unmoved, 0])


def test_a_pane_with_more_points_behind_than_are_tested_gives_the_same_labels_shuffled() -> None:
    # A corridor pane with 8,770 points behind it: more than the type tests take
    # (checks.cue_max_points), so their sample must not depend on the points' order.
    from reflectfilter.sim.families import draw

    scan = draw("clear-glass", 5).simulate().scan
    res = PreFilter().process(scan)
    assert max(len(o.behind) for o in res.objects) > CheckConfig().cue_max_points
    perm = np.random.default_rng(11).permutation(len(scan))
    shuffled = PreFilter().process(scan.select(perm))
    assert np.array_equal(shuffled.labels, res.labels[perm])
    assert [o.type for o in shuffled.objects] == [o.type for o in res.objects]
