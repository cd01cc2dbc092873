"""The growth over crossings with a lazily asked test: only near crossings are asked."""

import sys
from pathlib import Path

import numpy as np

from reflectfilter import Label
from reflectfilter.config import Config
from reflectfilter.prefilter.extent import grow_until_stable, refine_on_surfaces
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.spatial.geometry import Plane, Rectangle

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import analytic


def _grid(x0: float, x1: float, z0: float, z1: float, step: float = 0.02) -> np.ndarray:
    x, z = np.meshgrid(np.arange(x0, x1 + 1e-9, step), np.arange(z0, z1 + 1e-9, step))
    return np.c_[x.ravel(), np.full(x.size, 2.0), z.ravel()]


def test_grow_asks_only_near_crossings_and_stops_where_the_test_says() -> None:
    plane = Plane(np.array([0.0, -1.0, 0.0]), 2.0)  # y = 2, the sensor at the origin in front
    seeds = _grid(-0.3, 0.3, 0.0, 0.4)
    # Crossings continuing the pane to x = 1.2, and a block 10 m away (beyond grow_limit).
    crossings = np.vstack([_grid(0.32, 1.2, 0.0, 0.4), _grid(10.0, 10.4, 0.0, 0.4)])
    far = crossings[:, 0] > 5
    asked: list[np.ndarray] = []

    def keep(idx: np.ndarray) -> np.ndarray:
        asked.append(idx)
        out: np.ndarray = crossings[idx, 0] <= 0.705  # what the landing test would explain
        return out

    cfg = Config()
    rect = Rectangle.from_points(plane, seeds, sampled=True)
    grown = grow_until_stable(rect, seeds, crossings, np.zeros(3), cfg, keep)
    all_asked = np.concatenate(asked)
    assert not far[all_asked].any()
    assert all_asked.size == np.unique(all_asked).size  # each crossing asked once
    # By hand: the pane spans x -0.3 .. 0.7 and z 0 .. 0.4, widened by half the 2 cm spacing.
    assert abs(grown.width - 1.02) < 0.01 and abs(grown.height - 0.42) < 0.01
    assert abs(grown.centre[0] - 0.2) < 0.01


def test_the_plane_is_measured_on_the_surfaces_only_from_enough_landing_phantoms() -> None:
    """The analytic mirror on the +x wall, its plane turned 2° about the mirror's horizontal
    axis: a phantom h behind it, reflected, lies 2 h sin 2° = 7 cm per metre of h off the
    wall it images; those that still land, registered onto the walls, measure the true
    plane. From fewer phantoms than the
    reflection tests need (``checks.cue_min_points``), bunched where they land, the
    plane is kept as fitted."""
    scene = analytic.mirror_scene()
    r = scene.rect
    true = Plane(r.normal, -float(r.normal @ r.centre)).facing(scene.scan.origin)
    a = np.deg2rad(2.0)
    n = np.cos(a) * r.normal + np.sin(a) * r.v
    tilted = Plane(n, -float(n @ r.centre)).facing(scene.scan.origin)
    target = IcpTarget(scene.scan.xyz, 0.05, scene.label == Label.VALID, 0.5)
    deep = scene.scan.xyz[scene.label == Label.MIRRORED]
    cfg = Config()
    measured = refine_on_surfaces(tilted, r.centre, deep, target, cfg)
    assert measured.angle_to(true) < 0.3
    few = deep[np.argsort(deep[:, 1])[: cfg.checks.cue_min_points - 10]]
    assert refine_on_surfaces(tilted, r.centre, few, target, cfg) is tilted
