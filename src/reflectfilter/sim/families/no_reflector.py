"""Rooms with no mirror and no glass: furniture, tables on legs, pillars and an inner wall with
a doorway, whose edges give double echoes."""

from __future__ import annotations

import numpy as np

from reflectfilter.sim.families._build import SceneBuilder, draw_sensor, level_pose
from reflectfilter.sim.families.base import FamilyScene, furnish, pillars


def draw(seed: int, rng: np.random.Generator) -> FamilyScene:
    b = SceneBuilder(rng)
    size = np.array([rng.uniform(4.0, 10.0), rng.uniform(3.0, 8.0), rng.uniform(2.4, 3.5)])
    length, width, height = (float(v) for v in size)
    b.room(
        (0.0, 0.0, 0.0),
        tuple(size),
        b.diffuse(0.1, 0.9),
        {"floor": b.diffuse(0.1, 0.5), "ceiling": b.diffuse(0.5, 0.9)},
    )
    inner = rng.uniform() < 0.6
    xp = float(rng.uniform(0.55, 0.75)) * length
    if inner:  # an inner wall with a doorway into the room's far part
        yd = float(rng.uniform(0.2, width - 1.1))
        wall = b.diffuse(0.2, 0.9)
        b.box((xp - 0.06, 0.0, 0.0), (xp + 0.06, yd, height), wall, "inner-wall0")
        b.box((xp - 0.06, yd + 0.9, 0.0), (xp + 0.06, width, height), wall, "inner-wall1")
        b.box((xp - 0.06, yd, 2.05), (xp + 0.06, yd + 0.9, height), wall, "inner-lintel")
    pillars(
        b,
        rng,
        int(rng.integers(0, 3)),
        (1.0, length - 1.0),
        (1.0, width - 1.0),
        (0.15, 0.3),
        height,
    )
    furnish(b, size, int(rng.integers(5, 13)))
    sensor = draw_sensor(rng)
    limit = xp - 0.5 if inner else length - 0.5
    pos = np.array([0.5 * limit, 0.5 * width, 0.8])
    for _ in range(200):
        cand = np.array(
            [rng.uniform(0.5, limit), rng.uniform(0.5, width - 0.5), rng.uniform(0.4, 1.3)]
        )
        if b.free(cand):
            pos = cand
            break
    pose = level_pose(rng, pos)
    scene = b.to_scene(f"no-reflector-{seed}", "room without reflectors", pose)
    return FamilyScene("no-reflector", seed, scene, sensor, pose, {"inner_wall": bool(inner)})
