"""Simulator trajectories: poses along a path, one cloud per pose in the world frame, truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reflectfilter.errors import SceneError
from reflectfilter.sim import SensorModel, TruthClass
from reflectfilter.sim.trajectory import (
    builtin_trajectories,
    load_trajectory,
    scan_seed,
    simulate_trajectory,
    straight_path,
    trajectory_from_dict,
)

#: A coarse scanner (2° steps, 8 lines a half turn): ~1000 beams a cloud, fast.
COARSE = SensorModel(step_deg=2.0, lines_per_second=2.7)


def test_builtin_trajectories() -> None:
    assert builtin_trajectories() == ["corridor-glass-doors", "mirror-pass"]
    doors = load_trajectory("corridor-glass-doors")
    assert len(doors.poses) == 8
    assert [(o.type, o.width, o.height) for o in doors.scene.objects] == [
        ("glass", 0.88, 1.98),
        ("glass", 0.88, 1.98),
    ]
    # Passed at 2 m down to 1 m from the doors' plane (y = 1.5).
    dist = 1.5 - doors.positions()[:, 1]
    assert dist.max() == pytest.approx(2.0) and dist.min() == pytest.approx(1.0)
    assert np.all(np.diff(doors.positions()[:, 0]) > 0)
    mirror = load_trajectory("mirror-pass")
    assert [o.type for o in mirror.scene.objects] == ["mirror"]
    # At an angle to the mirror's wall (y = 5), not along it.
    step = np.diff(mirror.positions(), axis=0)[0]
    assert 10 < np.degrees(np.arctan2(step[1], step[0])) < 30


def test_straight_path_heading() -> None:
    poses = straight_path((0.0, 0.0, 1.0), (0.0, 2.0, 1.0), 3)
    assert [p.translation.tolist() for p in poses] == [[0, 0, 1], [0, 1, 1], [0, 2, 1]]
    r = poses[0].rotation_matrix()
    assert np.allclose(r @ [1.0, 0, 0], [0, 1.0, 0])  # heading along +y
    assert len(straight_path((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 1)) == 1


def test_simulated_clouds_are_in_the_world_frame() -> None:
    traj = load_trajectory("mirror-pass")
    sims = simulate_trajectory(traj, COARSE, seed=3)
    assert len(sims) == len(traj.poses)
    for sim, pose in zip(sims, traj.poses, strict=True):
        assert np.allclose(sim.scan.viewpoint.translation, pose.translation)
        assert np.allclose(sim.scan.viewpoint.rotation, pose.rotation)
        assert len(sim.truth) == len(sim.scan)
        # Real points lie inside the room (x 0..8, y 0..5, z 0..2.7) whatever the pose.
        real = sim.truth.cls == TruthClass.REAL
        p = sim.scan.xyz[real]
        assert (p.min(axis=0) > [-0.1, -0.1, -0.1]).all() and (
            p.max(axis=0) < [8.1, 5.1, 2.8]
        ).all()
        # Phantoms lie behind the mirror's wall.
        ph = sim.truth.cls == TruthClass.PHANTOM
        assert (sim.scan.xyz[ph, 1] > 4.95).all()
    again = simulate_trajectory(traj, COARSE, seed=3)
    assert all(np.array_equal(a.scan.xyz, b.scan.xyz) for a, b in zip(sims, again, strict=True))
    other = simulate_trajectory(traj, COARSE, seed=4)
    assert not np.array_equal(sims[0].scan.xyz, other[0].scan.xyz)


def test_scan_seeds_differ_per_scan() -> None:
    seeds = [scan_seed(0, i) for i in range(8)] + [scan_seed(1, i) for i in range(8)]
    assert len(set(seeds)) == 16
    # Pinned: the seeds of recorded trajectories (README figures) must not change silently.
    assert scan_seed(5, 2) == 3226123765


def test_trajectory_files(tmp_path: Path) -> None:
    f = tmp_path / "t.yaml"
    f.write_text(
        "name: t\nscene: paper-glass\npath: {start: [0, 0, 0.75], end: [0, -1, 0.75], scans: 4}\n"
    )
    t = load_trajectory(f)
    assert t.name == "t" and len(t.poses) == 4 and t.scene.name == "paper-glass"
    f.write_text(
        "name: u\nscene: paper-mirror\nposes:\n"
        "  - {position: [1, 2, 0.75], yaw_deg: 90}\n  - {position: [2, 2, 0.75]}\n"
    )
    u = load_trajectory(f)
    assert np.allclose(u.poses[0].rotation_matrix() @ [1.0, 0, 0], [0, 1.0, 0])
    for text, message in (
        ("name: v\nscene: paper-glass\n", "exactly one of 'path' and 'poses'"),
        ("name: v\nscene: nowhere\nposes: [{position: [0, 0, 0]}]\n", "unknown scene"),
        (
            "name: v\nscene: paper-glass\npath: {start: [0, 0], end: [1, 1, 1], scans: 2}\n",
            "path.start",
        ),
        (
            "name: v\nscene: paper-glass\npath: {start: [0, 0, 0], end: [1, 1, 1], scans: 0}\n",
            "path.scans",
        ),
        ("[1, 2\n", "not valid YAML"),
    ):
        f.write_text(text)
        with pytest.raises(SceneError, match=message):
            load_trajectory(f)
    with pytest.raises(SceneError, match="unknown trajectory"):
        load_trajectory("no-such-trajectory")
    with pytest.raises(SceneError, match="must be a mapping"):
        trajectory_from_dict([1, 2])
