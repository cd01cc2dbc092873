"""Trajectories: the scanner moving through a scene, one cloud per pose, each with its truth.

A trajectory is a scene and a path of sensor poses (:class:`~reflectfilter.scan.Pose`, the
turntable's pose in the scene frame). :func:`simulate_trajectory` scans the scene from each
pose; every cloud's points are in the scene (world, map) frame and its ``viewpoint`` is its
pose, so a PCD written from it carries the pose as ``VIEWPOINT``.

>>> "corridor-glass-doors" in builtin_trajectories()
True
>>> traj = load_trajectory("corridor-glass-doors")
>>> len(traj.poses), traj.scene.name
(8, 'corridor-glass-doors')

A trajectory file (YAML) names a scene (built-in name or path, relative to the file) and gives
either a straight path or a list of poses::

    name: my-pass
    scene: paper-glass                 # or scenes/my-room.yaml
    path: {start: [x, y, z], end: [x, y, z], scans: 8}   # heading along the path
    # or: poses: [{position: [x, y, z], yaw_deg: 0}, ...]  (also pitch_deg, roll_deg, quaternion)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from reflectfilter.errors import SceneError
from reflectfilter.scan import Pose, rotation_to_quaternion
from reflectfilter.sim.raycast import simulate
from reflectfilter.sim.scene import Scene, load_scene
from reflectfilter.sim.sensor import SensorModel
from reflectfilter.sim.truth import SimulatedScan

Vec3 = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PathSpec(_Strict):
    """A straight path: ``scans`` poses evenly from ``start`` to ``end``, heading along it."""

    start: Vec3
    end: Vec3
    scans: int = Field(ge=1, le=10000)


class PoseEntry(_Strict):
    position: Vec3
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    quaternion: tuple[float, float, float, float] | None = None


class _TrajectoryFile(_Strict):
    name: str = Field(min_length=1)
    description: str = ""
    scene: str = Field(min_length=1)
    path: PathSpec | None = None
    poses: list[PoseEntry] | None = None


@dataclass(frozen=True, slots=True)
class Trajectory:
    """A scene and the sensor poses along a path through it."""

    name: str
    description: str
    scene: Scene
    poses: tuple[Pose, ...]

    def positions(self) -> np.ndarray[Any, np.dtype[np.float64]]:
        """(n, 3) sensor positions along the path."""
        return np.array([p.translation for p in self.poses])


def yaw_pose(position: Vec3 | np.ndarray[Any, Any], yaw_deg: float = 0.0) -> Pose:
    """A level pose at ``position`` turned ``yaw_deg`` about the vertical axis."""
    y = np.deg2rad(yaw_deg)
    q = np.array([np.cos(y / 2), 0.0, 0.0, np.sin(y / 2)])
    return Pose(np.asarray(position, dtype=np.float64), q)


def straight_path(start: Vec3, end: Vec3, scans: int) -> tuple[Pose, ...]:
    """``scans`` level poses evenly spaced from ``start`` to ``end``, heading along the path."""
    a, b = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    step = b - a
    yaw = float(np.rad2deg(np.arctan2(step[1], step[0]))) if np.hypot(*step[:2]) > 0 else 0.0
    t = np.linspace(0.0, 1.0, scans) if scans > 1 else np.zeros(1)
    return tuple(yaw_pose(a + ti * step, yaw) for ti in t)


def _entry_pose(e: PoseEntry, key: str) -> Pose:
    t = np.asarray(e.position, dtype=np.float64)
    if e.quaternion is not None:
        q = np.asarray(e.quaternion, dtype=np.float64)
        if np.linalg.norm(q) < 1e-9:
            raise SceneError(f"{key}.quaternion: has zero length")
        return Pose(t, q)
    y, p, r = np.deg2rad([e.yaw_deg, e.pitch_deg, e.roll_deg])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    return Pose(t, rotation_to_quaternion(rz @ ry @ rx))


def trajectory_from_dict(
    data: Any, source: str = "<trajectory>", base: Path | None = None
) -> Trajectory:
    """Validate a trajectory mapping; errors raise :class:`SceneError` naming the key."""
    if not isinstance(data, dict):
        raise SceneError(f"trajectory {source}: must be a mapping with 'name', 'scene', 'path'")
    try:
        spec = _TrajectoryFile.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in err["loc"]) or "(top level)"
        raise SceneError(f"trajectory {source}: {key}: {err['msg']}") from None
    if (spec.path is None) == (spec.poses is None):
        raise SceneError(f"trajectory {source}: give exactly one of 'path' and 'poses'")
    scene_ref = spec.scene
    if base is not None and scene_ref.endswith((".yaml", ".yml")):
        scene_ref = os.fspath(base / scene_ref)
    scene = load_scene(scene_ref)
    if spec.path is not None:
        poses = straight_path(spec.path.start, spec.path.end, spec.path.scans)
    else:
        assert spec.poses is not None
        if not spec.poses:
            raise SceneError(f"trajectory {source}: poses: needs at least one pose")
        poses = tuple(
            _entry_pose(e, f"trajectory {source}: poses[{i}]") for i, e in enumerate(spec.poses)
        )
    return Trajectory(spec.name, spec.description, scene, poses)


#: Built-in trajectories (their scenes are YAML files in ``sim/scenes``).
BUILTIN: dict[str, dict[str, Any]] = {
    # The paper's two glass doors (Experiment 2), passed at 2 m down to 1 m in 8 scans: the
    # path runs 3.5 m along the corridor and 1 m closer to the doors. A single scan sees the
    # panes only in the ≈ 3.4° spot of perpendicular incidence (the paper: 24 × 21 cm).
    "corridor-glass-doors": {
        "name": "corridor-glass-doors",
        "description": "a corridor with the paper's double glass door, passed at 2 to 1 m",
        "scene": "corridor-glass-doors",
        "path": {"start": [-1.75, -0.5, 0.75], "end": [1.75, 0.5, 0.75], "scans": 8},
    },
    # A wall mirror passed at an angle: the path crosses the room diagonally (about 20° to
    # the mirror's wall), from 3.8 m to 1.8 m off the wall, so the mirror is seen from 40°
    # on one side to 55° on the other.
    "mirror-pass": {
        "name": "mirror-pass",
        "description": "a wall mirror passed at an angle across a furnished room",
        "scene": "mirror-pass",
        "path": {"start": [1.0, 1.2, 0.75], "end": [7.0, 3.2, 0.75], "scans": 8},
    },
}


def builtin_trajectories() -> list[str]:
    """Names of the trajectories shipped with the package."""
    return sorted(BUILTIN)


def load_trajectory(name_or_path: str | os.PathLike[str]) -> Trajectory:
    """A built-in trajectory by name, or a trajectory YAML file by path."""
    s = os.fspath(name_or_path)
    if s in BUILTIN:
        return trajectory_from_dict(BUILTIN[s], f"<builtin {s}>")
    p = Path(s)
    if not (s.endswith((".yaml", ".yml")) or p.exists()):
        raise SceneError(
            f"unknown trajectory '{s}': built-in trajectories are "
            f"{', '.join(builtin_trajectories())}; or give the path of a trajectory YAML file"
        )
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"trajectory file {p}: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"trajectory file {p}: cannot read: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SceneError(
            f"trajectory file {p}: not valid YAML ({str(exc).splitlines()[0]})"
        ) from None
    return trajectory_from_dict(data, str(p), p.parent)


def scan_seed(seed: int, index: int) -> int:
    """The simulator seed of scan ``index`` of a run with ``seed``: independent noise per scan,
    the same for the same (seed, index)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def simulate_trajectory(
    trajectory: Trajectory, sensor: SensorModel | None = None, seed: int = 0
) -> list[SimulatedScan]:
    """One simulated scan with ground truth per pose of the trajectory (world frame)."""
    sensor = sensor or SensorModel()
    return [
        simulate(trajectory.scene, sensor, pose, scan_seed(seed, i))
        for i, pose in enumerate(trajectory.poses)
    ]
