"""A multi-echo rotating-scanner simulator with per-point ground truth.

>>> from reflectfilter.sim import builtin_scenes
>>> "paper-mirror" in builtin_scenes()
True

Typical use::

    scene = load_scene("paper-mirror")          # or the path of a scene YAML file
    sim = simulate(scene, SensorModel(), seed=0)
    sim.scan                                    # a ScanTuple: xyz, intensity, echo, beam, viewpoint
    sim.truth.cls                               # TruthClass per point, aligned with sim.scan
    save_truth("out/scan", sim)                 # out/scan.truth.npz + out/scan.truth.json

A 64-ring spinning dual-return lidar (Hesai QT64) is :class:`SpinningLidar`
(:func:`simulate_spinning`); scenes drawn at random from a seed are in
:mod:`reflectfilter.sim.families`.
"""

from reflectfilter.sim.raycast import simulate
from reflectfilter.sim.scene import Scene, builtin_scenes, load_scene
from reflectfilter.sim.sensor import SensorModel
from reflectfilter.sim.spinning import SpinningLidar, simulate_spinning
from reflectfilter.sim.trajectory import (
    Trajectory,
    builtin_trajectories,
    load_trajectory,
    simulate_trajectory,
)
from reflectfilter.sim.truth import (
    GroundTruth,
    SimulatedScan,
    TrueObject,
    TruthClass,
    load_truth,
    save_truth,
)

__all__ = [
    "GroundTruth",
    "Scene",
    "SensorModel",
    "SimulatedScan",
    "SpinningLidar",
    "Trajectory",
    "TrueObject",
    "TruthClass",
    "builtin_scenes",
    "builtin_trajectories",
    "load_scene",
    "load_trajectory",
    "load_truth",
    "save_truth",
    "simulate",
    "simulate_spinning",
    "simulate_trajectory",
]
