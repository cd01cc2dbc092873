"""Offices divided by a tinted or coated glass partition (R0 0.15–0.35): panes between
mullions, floor to ceiling or above a sill and below a bulkhead, desks on both sides."""

from __future__ import annotations

import numpy as np

from reflectfilter.sim.families._build import SceneBuilder, draw_sensor, level_pose
from reflectfilter.sim.families.base import FamilyScene, furnish


def draw(seed: int, rng: np.random.Generator) -> FamilyScene:
    b = SceneBuilder(rng)
    size = np.array([rng.uniform(6.0, 12.0), rng.uniform(4.0, 8.0), rng.uniform(2.6, 3.2)])
    length, width, height = (float(v) for v in size)
    b.room(
        (0.0, 0.0, 0.0),
        tuple(size),
        b.diffuse(0.3, 0.9),
        {"floor": b.diffuse(0.1, 0.5), "ceiling": b.diffuse(0.6, 0.9)},
    )
    xp = float(rng.uniform(0.4, 0.6)) * length
    glass = b.material(
        {
            "type": "glass",
            "reflectance": float(rng.uniform(0.15, 0.35)),
            "dust": float(rng.uniform(0.0, 0.05)),
        }
    )
    wall, frame = b.diffuse(0.3, 0.9), b.diffuse(0.1, 0.9)
    z0 = 0.0 if rng.uniform() < 0.5 else float(rng.uniform(0.7, 1.0))
    z1 = height if rng.uniform() < 0.5 else float(rng.uniform(2.0, min(2.4, height - 0.1)))
    if z0 > 0:
        b.box((xp - 0.05, 0.0, 0.0), (xp + 0.05, width, z0), wall, "sill")
    if z1 < height:
        b.box((xp - 0.05, 0.0, z1), (xp + 0.05, width, height), wall, "bulkhead")
    n_panes = int(np.ceil(width / rng.uniform(1.0, 1.6)))
    edges = np.linspace(0.0, width, n_panes + 1)
    mw = float(rng.uniform(0.04, 0.08))
    for i in range(n_panes + 1):
        ya, yb = max(edges[i] - 0.5 * mw, 0.0), min(edges[i] + 0.5 * mw, width)
        b.box((xp - 0.03, ya, z0), (xp + 0.03, yb, z1), frame, f"mullion{i}")
    # One pane across the partition, the mullions standing through it: one true object, as
    # the partition is one plane (the glass inside a mullion is never reached).
    b.rect(
        (xp, 0.5 * width, 0.5 * (z0 + z1)), (width, z1 - z0), (-1.0, 0.0, 0.0), glass, "partition"
    )
    furnish(b, size, int(rng.integers(2, 6)), (0.0, xp - 0.2))
    furnish(b, size, int(rng.integers(2, 6)), (xp + 0.2, length))
    sensor = draw_sensor(rng)
    pos = np.array([xp - 2.0, 0.5 * width, 0.8])
    for _ in range(200):
        cand = np.array(
            [xp - rng.uniform(1.0, 5.0), rng.uniform(0.4, width - 0.4), rng.uniform(0.4, 1.3)]
        )
        if cand[0] > 0.4 and b.free(cand):
            pos = cand
            break
    pose = level_pose(rng, pos)
    params = {"panes": n_panes, "sill": z0, "top": z1}
    scene = b.to_scene(f"reflective-glass-{seed}", "office with a tinted glass partition", pose)
    return FamilyScene("reflective-glass", seed, scene, sensor, pose, params)
