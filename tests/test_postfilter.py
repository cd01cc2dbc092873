"""The Post-Filter: association, fusion, re-labelling, the online trigger, bounded
history, poses, output; on small synthetic inputs with known answers, and end to end on
simulated trajectories at reduced resolution."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from reflectfilter.cli import main
from reflectfilter.config import Config
from reflectfilter.errors import ScanDataError, ScanFormatError
from reflectfilter.eval.postfilter import evaluate_real_sequence, score_run
from reflectfilter.io import read_scan, write_scan
from reflectfilter.labels import Label, ObjectType, Vote
from reflectfilter.postfilter import Detection, PostFilter, PostFilterRun, postfilter_sequence
from reflectfilter.postfilter.detections import group_detections, rectangle_gap, same_object
from reflectfilter.postfilter.evidence import CellCounts, PlaneGrid, grow_region
from reflectfilter.postfilter.fusion import type_score
from reflectfilter.postfilter.output import Phantoms, fused_map, objects_json
from reflectfilter.postfilter.poses import PoseTable
from reflectfilter.prefilter.checks import (
    CheckResult,
    TransformationResult,
    TypeChecks,
    check_weights,
)
from reflectfilter.prefilter.objects import DetectedObject
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.scan import Pose, ScanTuple
from reflectfilter.sim import SensorModel, SimulatedScan
from reflectfilter.sim.trajectory import load_trajectory, simulate_trajectory
from reflectfilter.spatial.geometry import Plane, Rectangle

#: The synthetic wall: the plane y = 2 facing the sensors (at y = 0).
PLANE = Plane(np.array([0.0, -1.0, 0.0]), 2.0)
AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
PANE_HALF = np.array([1.0, 0.8])  # the pane: x in [-1, 1], z in [-0.8, 0.8]


def _rect(
    centre: tuple[float, float, float], half: tuple[float, float], plane: Plane = PLANE
) -> Rectangle:
    return Rectangle(plane, np.array(centre, dtype=np.float64), AXES, np.array(half))


def _checks(kind: ObjectType, strength: float = 1.0) -> TypeChecks:
    v = Vote.MIRROR if kind is ObjectType.MIRROR else Vote.GLASS
    return TypeChecks(
        CheckResult(1.0, v, strength),
        TransformationResult(
            0.0, v, strength, fitness=1.0 if v is Vote.MIRROR else 0.0, converged=True
        ),
        CheckResult(0.5, v, strength),
        kind,
    )


def _cfg(**postfilter: object) -> Config:
    # The paper's rule behind the planes: the per-point decision has its own tests.
    return Config().updated(behind={"per_point": False}, postfilter=dict(postfilter))


def pane_scan(
    x0: float, kind: ObjectType = ObjectType.GLASS, detect: bool = True
) -> tuple[ScanTuple, Result]:
    """A scan from (x0, 0, 0) of the wall y = 2 with a pane (or a mirror) in it.

    Glass: rays through the pane end on a back wall at y = 4 (single echoes). Mirror: they
    come back from the room's wall at y = -2 (behind the sensor), measured as phantoms at
    y = 6; that wall is in the scan too. Within 3° of perpendicular incidence the pane echoes
    as well (a double echo: its surface spot). Rays that meet the wall around the pane end
    there. The pre-filter's result is made by hand: everything valid, the spot labelled
    surface and, with ``detect``, one object: the spot.
    """
    step = np.deg2rad(0.6)
    az = np.arange(np.deg2rad(-60), np.deg2rad(60), step)
    el = np.arange(np.deg2rad(-40), np.deg2rad(40), step)
    a, e = np.meshgrid(az, el, indexing="ij")
    d = np.stack([np.sin(a) * np.cos(e), np.cos(a) * np.cos(e), np.sin(e)], -1).reshape(-1, 3)
    origin = np.array([x0, 0.0, 0.0])
    hit = origin + d * (2.0 / d[:, 1])[:, None]
    in_pane = (np.abs(hit[:, 0]) <= PANE_HALF[0]) & (np.abs(hit[:, 2]) <= PANE_HALF[1])
    on_wall = ~in_pane & (np.abs(hit[:, 0]) <= 3.0) & (np.abs(hit[:, 2]) <= 2.0)
    depth = 4.0 if kind is ObjectType.GLASS else 6.0
    back = origin + d * (depth / d[:, 1])[:, None]
    spot = in_pane & (d[:, 1] >= np.cos(np.deg2rad(3.0)))
    g = np.arange(-4.0, 4.0, 0.03)
    fx, fz = np.meshgrid(g + x0, g / 2, indexing="ij")
    front = np.stack([fx.ravel(), np.full(fx.size, -2.0), fz.ravel()], -1)  # the room behind
    xyz = np.vstack([hit[on_wall], back[in_pane], hit[spot], front])
    beams = np.arange(d.shape[0])
    beam = np.concatenate(
        [beams[on_wall], beams[in_pane], beams[spot], d.shape[0] + np.arange(len(front))]
    )
    echo = np.ones(len(xyz))
    n_wall, n_pane, n_spot = int(on_wall.sum()), int(in_pane.sum()), int(spot.sum())
    echo[n_wall : n_wall + n_pane][spot[in_pane]] = 2
    pose = Pose(origin, np.array([1.0, 0, 0, 0]))
    scan = ScanTuple.from_arrays(xyz, np.full(len(xyz), 1000.0), echo, beam, viewpoint=pose)
    labels = np.zeros(len(xyz), np.uint8)
    objects = []
    if detect and n_spot:
        s0 = n_wall + n_pane
        glass = kind is ObjectType.GLASS
        labels[s0 : s0 + n_spot] = Label.GLASS_SURFACE if glass else Label.MIRROR_SURFACE
        r = Rectangle.from_points(PLANE, hit[spot], sampled=True)
        spot_idx = np.arange(s0, s0 + n_spot)
        objects.append(DetectedObject(0, kind, r, _checks(kind), spot_idx, spot_idx))
    return scan, Result(labels, xyz.copy(), objects, {}, _cfg())


# --- association -------------------------------------------------------------------------


def test_association_tolerances() -> None:
    cfg = Config().postfilter
    a = _rect((0.0, 2.0, 0.0), (0.2, 0.2))
    assert rectangle_gap(a, a) == 0.0
    assert same_object(a, _rect((0.9, 2.0, 0.0), (0.2, 0.2)), cfg)  # 0.5 m apart on one pane
    assert not same_object(a, _rect((2.0, 2.0, 0.0), (0.2, 0.2)), cfg)  # 1.6 m: beyond the gap
    assert not same_object(a, _rect((0.0, 2.3, 0.0), (0.2, 0.2), Plane(PLANE.normal, 2.3)), cfg)
    turned = Plane(np.array([np.sin(np.deg2rad(20)), -np.cos(np.deg2rad(20)), 0.0]), 2.0)
    assert not same_object(
        a, Rectangle(turned, np.array([0.0, 2.0, 0.0]), AXES, np.array([0.2, 0.2])), cfg
    )
    back = Plane(-PLANE.normal, -PLANE.d)  # the same plane seen from its other side
    assert not same_object(a, _rect((0.0, 2.0, 0.0), (0.2, 0.2), back), cfg)
    # Transitive: the middle spot links the outer two, which are too far apart on their own.
    rects = [_rect((x, 2.0, 0.0), (0.1, 0.1)) for x in (-1.0, 0.0, 1.0, 5.0)]
    assert sorted(map(sorted, group_detections(rects, cfg))) == [[0, 1, 2], [3]]


def test_type_score_sums_scans_by_margin() -> None:
    scan, res = pane_scan(0.0)
    d = (
        postfilter_sequence([scan], _cfg(min_observations=1), results=[res])
        .objects[0]
        .detections[0]
    )

    def view(index: int, kind: ObjectType, margin: float) -> Detection:
        return replace(d, scan=index, object=replace(d.object, checks=_checks(kind, margin)))

    cfg = Config().checks
    one = type_score([d], cfg)
    # Weighted as the pre-filter's vote: each check's weight times its capped margin.
    expect = sum(
        w * min(1.0, c.margin) * (1 if c.vote is Vote.MIRROR else -1)
        for c, w in zip(d.object.checks.results(), check_weights(cfg), strict=True)
        if c.vote is not Vote.ABSTAIN
    )
    assert one < 0 and one == pytest.approx(expect)
    assert type_score([d, d], cfg) == pytest.approx(one)  # two detections of one scan: once
    weak = view(1, ObjectType.MIRROR, 0.1)  # a scan whose checks sit on their thresholds
    assert type_score([d, weak], cfg) < 0
    assert (
        type_score([d, view(1, ObjectType.MIRROR, 1.0), view(2, ObjectType.MIRROR, 1.0)], cfg) > 0
    )


# --- evidence and growth -------------------------------------------------------------------


def test_grid_and_growth_known_answer() -> None:
    rect = _rect((0.0, 2.0, 0.0), (0.5, 0.5))
    grid = PlaneGrid.around(rect, PLANE, 0.0, 0.1)
    assert grid.shape == (10, 10)
    centres = grid.centres(np.ones(grid.shape, np.bool_))
    assert np.allclose(PLANE.signed_distance(centres), 0.0)
    assert (grid.index(centres) == np.arange(100)).all()
    assert grid.index(np.array([[5.0, 2.0, 0.0]]))[0] == -1
    z = np.zeros(grid.shape, np.int64)
    cross = z + 5
    opaque = z.copy()
    opaque[4, :] = 10  # an opaque column (a mullion) parts the pane in two
    opaque[:, 8:] = 10  # and a wall on one side
    cross[7, 4] = 0  # a cell no ray went through, inside the right part: a hole
    seeds = np.zeros(grid.shape, np.bool_)
    seeds[1, 1] = seeds[6, 6] = True
    seeds[4, 2] = True  # a seed on the opaque column is no seed
    labels, n = grow_region(CellCounts(cross, z, opaque), seeds, 0.3)
    assert n == 2
    left, right = labels[1, 1], labels[6, 6]
    assert left != right and left > 0 and right > 0
    assert (labels[:4, :8] == left).all() and (labels[5:, :8] == right).all()
    assert (labels[4, :] == 0).all() and (labels[:, 8:] == 0).all()


def test_fusion_grows_a_pane_from_its_spots() -> None:
    """Three scans each see a ≈ 20 cm spot of a 2 × 1.6 m pane; the fusion finds the pane."""
    pairs = [pane_scan(x) for x in (-0.6, 0.0, 0.6)]
    run = postfilter_sequence([s for s, _ in pairs], _cfg(), results=[r for _, r in pairs])
    assert len(run.objects) == 1
    obj = run.objects[0]
    assert obj.type is ObjectType.GLASS and obj.seen_in == [0, 1, 2]
    for d in obj.detections:  # each view alone: a spot
        assert max(d.object.width, d.object.height) < 0.35
    assert obj.plane.angle_to(PLANE) < 0.5
    assert abs(float(obj.plane.signed_distance(np.array([[0.0, 2.0, 0.0]]))[0])) < 0.01
    assert sorted([obj.rectangle.width, obj.rectangle.height]) == pytest.approx(
        [1.6, 2.0], abs=0.09
    )
    assert np.allclose(obj.rectangle.centre, [0.0, 2.0, 0.0], atol=0.05)
    # Every scan is labelled against the pane: the back wall seen through it is behind
    # glass, its spot is its surface, the wall around it stays valid.
    for f in run.scans:
        y = f.scan.xyz[:, 1]
        through = np.isclose(y, 4.0)
        inside = (np.abs(f.scan.xyz[:, 0]) < 1.6) & (np.abs(f.scan.xyz[:, 2]) < 1.3)  # the cone
        assert (f.labels[through & inside] == Label.BEHIND_GLASS).mean() > 0.97
        wall = np.isclose(y, 2.0) & (
            (np.abs(f.scan.xyz[:, 0]) > 1.1) | (np.abs(f.scan.xyz[:, 2]) > 0.9)
        )
        assert (f.labels[wall] == Label.VALID).all()
        assert np.array_equal(f.corrected, f.scan.xyz)


def test_relabel_mirror_reflects_and_reaches_scans_without_detection() -> None:
    pairs = [pane_scan(x, ObjectType.MIRROR) for x in (-0.5, 0.5)]
    pairs.append(pane_scan(0.0, ObjectType.MIRROR, detect=False))  # the pre-filter missed it
    run = postfilter_sequence([s for s, _ in pairs], _cfg(), results=[r for _, r in pairs])
    assert [o.type for o in run.objects] == [ObjectType.MIRROR]
    assert run.objects[0].seen_in == [0, 1]
    f = run.scans[2]
    xyz = f.scan.xyz
    phantom = np.isclose(xyz[:, 1], 6.0) & (np.abs(xyz[:, 0]) < 2.5) & (np.abs(xyz[:, 2]) < 2.0)
    assert (f.labels[phantom] == Label.MIRRORED).mean() > 0.97
    moved = f.labels == Label.MIRRORED
    assert np.allclose(f.corrected[moved, 1], -2.0, atol=0.02)  # y = 6 reflected across y = 2
    assert np.allclose(f.corrected[moved][:, [0, 2]], f.scan.xyz[moved][:, [0, 2]], atol=0.02)


def test_min_observations_drops_single_sightings_and_undoes_their_labels() -> None:
    scan, res = pane_scan(0.0)
    other, other_res = pane_scan(2.5, detect=False)
    run = postfilter_sequence([scan, other], _cfg(min_observations=2), results=[res, other_res])
    assert run.objects == []
    assert (run.scans[0].labels == Label.VALID).all()  # the spot's surface label is undone
    kept = postfilter_sequence([scan, other], _cfg(min_observations=1), results=[res, other_res])
    assert len(kept.objects) == 1 and kept.objects[0].observations == 1


# --- online ------------------------------------------------------------------------------


def test_online_trigger_when_passed() -> None:
    """The pane is finalised once the sensor has moved away past it, before the end; scans
    are given out once no open object concerns them and the sensor has moved 2 m on."""
    cfg = _cfg(pass_distance=1.0, release_distance=2.0)
    pf = PostFilter(cfg)
    out: list[list[int]] = []
    for x in (-0.6, 0.0, 0.6):
        scan, res = pane_scan(x)
        out.append([f.index for f in pf.push(scan, res)])
    assert out == [[], [], []] and pf.objects == []  # the pane is still in view
    for x in (3.0, 4.5, 5.5):
        scan, res = pane_scan(x, detect=False)
        out.append([f.index for f in pf.push(scan, res)])
        if x == 3.0:  # 3.05 m from the pane, 1.05 m farther than at the closest: passed
            assert len(pf.objects) == 1
    assert out[3:] == [[0, 1, 2], [], [3]]
    assert [f.index for f in pf.finish()] == [4, 5]
    with pytest.raises(ScanDataError, match="after finish"):
        pf.push(*pane_scan(0.0))


def test_bounded_history() -> None:
    """With room for two scans the third pushes the first out, labelled by the object as far
    as it is known; its evidence stays with the object for the final fusion."""
    pf = PostFilter(_cfg(max_history=2, release_distance=100.0))
    given: list[int] = []
    labels = {}
    for x in (-0.6, 0.0, 0.6, 0.3):
        scan, res = pane_scan(x)
        for f in pf.push(scan, res):
            given.append(f.index)
            labels[f.index] = f
        assert pf.held <= 2
    assert given == [0, 1]
    first = labels[0]
    through = np.isclose(first.scan.xyz[:, 1], 4.0) & (np.abs(first.scan.xyz[:, 0]) < 0.9)
    assert (
        first.labels[through & (np.abs(first.scan.xyz[:, 2]) < 0.7)] == Label.BEHIND_GLASS
    ).mean() > 0.95
    rest = pf.finish()
    assert [f.index for f in rest] == [2, 3]
    assert len(pf.objects) == 1 and pf.objects[0].seen_in == [0, 1, 2, 3]
    assert sorted([pf.objects[0].rectangle.width, pf.objects[0].rectangle.height]) == pytest.approx(
        [1.6, 2.0], abs=0.09
    )


def test_push_checks_result_length() -> None:
    scan, res = pane_scan(0.0)
    short = Result(res.labels[:-1], res.corrected[:-1], [], {}, res.config)
    with pytest.raises(ScanDataError, match="labels"):
        PostFilter(_cfg()).push(scan, short)


# --- output and poses -------------------------------------------------------------------------


def test_map_and_json() -> None:
    pairs = [pane_scan(x, ObjectType.MIRROR) for x in (-0.5, 0.5)]
    run = postfilter_sequence([s for s, _ in pairs], _cfg(), results=[r for _, r in pairs])
    doc = objects_json(run)
    (o,) = doc["objects"]
    assert (
        o["type"] == "mirror"
        and o["seen_in"] == [0, 1]
        and o["seen_in_names"] == ["scan0", "scan1"]
    )
    assert len(o["corners"]) == 4 and len(o["plane"]) == 4
    assert {"mean_intensity_factor", "transformation", "intensity_variation"} <= set(o["checks"])
    assert o["n_behind"] == sum(f.counts[o["id"]][1] for f in run.scans) > 0
    restored = fused_map(run.scans, Phantoms.RESTORE)
    removed = fused_map(run.scans, Phantoms.REMOVE)
    n_mirrored = sum(int((f.labels == Label.MIRRORED).sum()) for f in run.scans)
    assert len(restored) == len(removed) + n_mirrored == sum(len(f.scan) for f in run.scans)
    # Restored phantoms sit in front of the mirror, where the real surface is.
    m = restored.fields["label"] == Label.MIRRORED
    assert (restored.xyz[m, 1] < 2.0).all()
    assert set(np.unique(restored.fields["scan"])) == {0, 1}


def test_pose_table(tmp_path: Path) -> None:
    p = tmp_path / "poses.txt"
    p.write_text("# t x y z qx qy qz qw\n1.0 1 2 3 0 0 0 1\n\n2.5 0 0 0 0 0 0.7071068 0.7071068\n")
    t = PoseTable.read(p)
    assert t.lookup("1.000").translation.tolist() == [1.0, 2.0, 3.0]
    r = t.pose_at(2.501).rotation_matrix()
    assert np.allclose(r @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-6)  # 90° about z
    with pytest.raises(ScanDataError, match="no pose within"):
        t.pose_at(1.7)
    with pytest.raises(ScanDataError, match="timestamp"):
        t.lookup("frame_a")
    p.write_text("1.0 1 2 3 0 0 0\n")
    with pytest.raises(ScanFormatError, match=r"poses.txt:1: expected 8 values"):
        PoseTable.read(p)
    with pytest.raises(ScanFormatError, match="not found"):
        PoseTable.read(tmp_path / "none.txt")


# --- simulated trajectories, end to end (reduced resolution) ----------------------------------

#: Half the Hokuyo's resolution both ways (29k points a scan): the panes' spots keep ≈ 25
#: points, so the pre-filter's minimum object size is lowered to match.
LOW = {"step_deg": 0.5, "lines_per_second": 20.0}


def _low_config() -> Config:
    return Config().updated(
        objects={"n_object": 20}, sensor={"angular_step_deg": 0.5, "line_step_deg": 3.0}
    )


@pytest.fixture(scope="module")
def corridor() -> tuple[list[SimulatedScan], list[Result], PostFilterRun]:
    return _run("corridor-glass-doors")


@pytest.fixture(scope="module")
def mirror_pass() -> tuple[list[SimulatedScan], list[Result], PostFilterRun]:
    return _run("mirror-pass")


def _run(name: str) -> tuple[list[SimulatedScan], list[Result], PostFilterRun]:
    sims = simulate_trajectory(load_trajectory(name), SensorModel(**LOW), seed=0)
    cfg = _low_config()
    pre = PreFilter(cfg)
    results = [pre.process(s.scan) for s in sims]
    return sims, results, postfilter_sequence([s.scan for s in sims], cfg, results=results)


def test_corridor_doors_fused(
    corridor: tuple[list[SimulatedScan], list[Result], PostFilterRun],
) -> None:
    sims, results, run = corridor
    ev = score_run("corridor-glass-doors", 0, sims, results, run)
    assert {o.type for o in run.objects} == {ObjectType.GLASS}
    assert min(ev.coverage_fused.values()) >= 0.8  # the target, at half resolution
    assert ev.area_precision >= 0.95
    assert ev.fused.behind_glass_kept >= ev.single.behind_glass_kept - 0.01
    seen = {i for o in run.objects for i in o.seen_in}
    assert len(seen) >= 2


def test_mirror_pass_fused(
    mirror_pass: tuple[list[SimulatedScan], list[Result], PostFilterRun],
) -> None:
    sims, results, run = mirror_pass
    ev = score_run("mirror-pass", 0, sims, results, run)
    assert [o.type for o in run.objects] == [ObjectType.MIRROR]
    assert ev.fused.mirrored_recall >= 0.98 and ev.fused.mirrored_precision >= 0.95
    # Fusing never loses what the scans alone found, nor adds false phantoms.
    assert ev.fused.mirrored_recall >= ev.single.mirrored_recall
    assert ev.fused.mirrored_precision >= ev.single.mirrored_precision - 0.02
    # The scans whose pre-filter found nothing have their phantoms labelled now.
    missed = [i for i, r in enumerate(results) if not r.objects]
    assert missed and all(ev.per_scan_recall[i] > 0.9 for i in missed)


def test_online_equals_batch_on_a_trajectory(
    mirror_pass: tuple[list[SimulatedScan], list[Result], PostFilterRun],
) -> None:
    """Fed one scan at a time with room for three, the labels stay those of the batch run
    on almost every point."""
    sims, results, run = mirror_pass
    pf = PostFilter(_low_config())
    pf.config = pf.config.updated(postfilter={"max_history": 3})
    final = []
    for s, r in zip(sims, results, strict=True):
        final += pf.push(s.scan, r)
        assert pf.held <= 3
    final += pf.finish()
    assert [f.index for f in final] == list(range(len(sims)))
    same = np.concatenate([a.labels == b.labels for a, b in zip(final, run.scans, strict=True)])
    assert same.mean() > 0.995


def test_cli_postfilter(
    mirror_pass: tuple[list[SimulatedScan], list[Result], PostFilterRun],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    sims, _, run = mirror_pass
    scans = tmp_path / "scans"
    scans.mkdir()
    for i, s in enumerate(sims):
        write_scan(scans / f"s{i}.pcd", s.scan)  # the pose travels as VIEWPOINT
    cfg = tmp_path / "low.yaml"
    cfg.write_text(_low_config().to_yaml())
    out = tmp_path / "out"
    assert main(["postfilter", str(scans), "-o", str(out), "--config", str(cfg)]) == 0
    text = capsys.readouterr().out
    assert "object 0: mirror" in text
    doc = json.loads((out / "objects.json").read_text())
    (obj,) = doc["objects"]
    assert obj["type"] == "mirror" and obj["seen_in"] == run.objects[0].seen_in
    assert obj["seen_in_names"] == [f"s{i}" for i in obj["seen_in"]]
    first = read_scan(out / "s0.pcd")
    assert np.array_equal(first.fields["label"], run.scans[0].labels)
    assert np.array_equal(first.xyz, sims[0].scan.xyz)
    m = read_scan(out / "map.pcd")
    assert {"label", "scan"} <= set(m.fields) and Label.FILTERED not in set(m.fields["label"])
    # Errors: one line and exit 2, nothing half written.
    assert main(["postfilter", str(scans), "-o", str(out / "s0.pcd")]) == 2
    assert "writes a folder" in _one_error_line(capsys)
    assert main(["postfilter", str(scans), "-o", str(tmp_path / "x"), "--phantoms", "keep"]) == 2
    assert "--phantoms" in _one_error_line(capsys)
    poses = tmp_path / "poses.txt"
    poses.write_text("1.0 0 0 0 0 0 0 1\n")
    assert main(["postfilter", str(scans), "-o", str(tmp_path / "y"), "--poses", str(poses)]) == 2
    assert "timestamp" in _one_error_line(capsys)
    assert not (tmp_path / "y").exists()


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("reflectfilter: error: ")
    return err[0]


def test_real_frames_with_poses(shared_data: Path) -> None:
    """The three 3DRef frames with their poses: the fused result no worse than single frames
    on the real-data figures (within half a percent)."""
    folder = shared_data / "3dref"
    ev = evaluate_real_sequence(sorted(folder.glob("*.ply")), folder / "hesai_pose.txt")
    assert all(ev.no_worse().values()), (ev.single_total, ev.fused_total)
    assert ev.objects and all(o["seen_in"] == [0, 1, 2] for o in ev.objects)


def test_cli_postfilter_bag_with_pose_file(
    mirror_pass: tuple[list[SimulatedScan], list[Result], PostFilterRun], tmp_path: Path
) -> None:
    """Scans in the sensor frame in a bag, placed by a pose file at their stamps: the same
    fused object as from the posed files."""
    pytest.importorskip("rosbags")
    from reflectfilter.io.bag import write_cloud_bag

    sims, _, run = mirror_pass
    local, lines = [], []
    for i, s in enumerate(sims):
        v = s.scan.viewpoint
        local.append(
            ((i + 1) * 10**9, s.scan.transformed(Pose.from_matrix(np.linalg.inv(v.matrix()))))
        )
        (x, y, z), (w, qx, qy, qz) = v.translation, v.rotation
        lines.append(f"{i + 1}.0 {x} {y} {z} {qx} {qy} {qz} {w}")
    poses = tmp_path / "poses.txt"
    poses.write_text("\n".join(lines) + "\n")
    bag = tmp_path / "run.bag"
    write_cloud_bag(bag, local)
    cfg = tmp_path / "low.yaml"
    cfg.write_text(_low_config().to_yaml())
    out = tmp_path / "out"
    assert (
        main(["postfilter", str(bag), "--poses", str(poses), "-o", str(out), "--config", str(cfg)])
        == 0
    )
    (obj,) = json.loads((out / "objects.json").read_text())["objects"]
    want = run.objects[0]
    assert obj["type"] == "mirror" and obj["seen_in"] == want.seen_in
    assert np.allclose(obj["corners"], want.rectangle.corners(), atol=0.02)
    # The re-labelled scans are written in their input (sensor) frame.
    first = read_scan(out / "run_00000.pcd")
    assert np.allclose(first.xyz, local[0][1].xyz, atol=1e-4)
