"""Halls before a dusty glass front (R0 0.1–0.3, a wide echo lobe), with the world outside:
the ground at the floor's height, buildings, trees; always the spinning lidar."""

from __future__ import annotations

import numpy as np

from reflectfilter.sim.families._build import SceneBuilder, level_pose
from reflectfilter.sim.families.base import FamilyScene, furnish, pillars
from reflectfilter.sim.spinning import SpinningLidar


def draw(seed: int, rng: np.random.Generator) -> FamilyScene:
    b = SceneBuilder(rng)
    size = np.array([rng.uniform(12.0, 30.0), rng.uniform(8.0, 20.0), rng.uniform(3.0, 6.0)])
    length, depth, height = (float(v) for v in size)
    floor = b.diffuse(0.1, 0.5)
    b.room(
        (0.0, 0.0, 0.0),
        tuple(size),
        b.diffuse(0.3, 0.9),
        {"floor": floor, "ceiling": b.diffuse(0.6, 0.9)},
        omit=["y_max"],
    )
    glass = b.material(
        {
            "type": "glass",
            "reflectance": float(rng.uniform(0.1, 0.3)),
            "dust": float(rng.uniform(0.03, 0.12)),
            "lobe_deg": float(rng.uniform(3.0, 10.0)),
        }
    )
    wall, frame = b.diffuse(0.3, 0.9), b.diffuse(0.1, 0.9)
    z0 = 0.0 if rng.uniform() < 0.5 else float(rng.uniform(0.2, 0.5))
    z1 = height if rng.uniform() < 0.5 else float(rng.uniform(height - 1.0, height - 0.3))
    for za, zb, name in ((0.0, z0, "sill"), (z1, height, "fascia")):
        if zb - za > 1e-3:
            b.box((0.0, depth - 0.1, za), (length, depth + 0.1, zb), wall, name)
    n_panes = int(np.ceil(length / rng.uniform(1.2, 3.0)))
    edges = np.linspace(0.0, length, n_panes + 1)
    mw = float(rng.uniform(0.05, 0.1))
    for i in range(n_panes + 1):
        xa, xb = max(edges[i] - 0.5 * mw, 0.0), min(edges[i] + 0.5 * mw, length)
        b.box((xa, depth - 0.05, z0), (xb, depth + 0.05, z1), frame, f"mullion{i}")
    # A transom bar across the front, where the glass is tall enough for one above a door's
    # height (2.2 m) and 0.3 m below its top.
    if rng.uniform() < 0.5 and z1 - 0.3 > 2.2:
        zt = float(rng.uniform(2.2, min(3.0, z1 - 0.3)))
        b.box(
            (0.0, depth - 0.05, zt - 0.5 * mw),
            (length, depth + 0.05, zt + 0.5 * mw),
            frame,
            "transom",
        )
    # One pane along the whole front, the mullions standing through it: the front is one plane
    # and one true object (the glass inside a mullion is never reached).
    b.rect(
        (0.5 * length, depth, 0.5 * (z0 + z1)), (length, z1 - z0), (0.0, -1.0, 0.0), glass, "front"
    )
    # Inside: pillars and furniture.
    pillars(
        b, rng, int(rng.integers(0, 4)), (1.0, length - 1.0), (1.0, depth - 1.5), (0.2, 0.3), height
    )
    furnish(b, size, int(rng.integers(3, 9)))
    # Outside: the ground at the floor's height, trees, buildings.
    ground = b.diffuse(0.1, 0.4)
    b.rect(
        (0.5 * length, depth + 22.5, 0.0), (length + 60.0, 45.0), (0.0, 0.0, 1.0), ground, "ground"
    )
    for i in range(int(rng.integers(3, 9))):
        c = np.array([rng.uniform(-5.0, length + 5.0), depth + rng.uniform(3.0, 12.0)])
        trunk = float(rng.uniform(2.0, 3.0))
        crown = float(rng.uniform(2.0, 4.0))
        b.box(
            (c[0] - 0.15, c[1] - 0.15, 0.0),
            (c[0] + 0.15, c[1] + 0.15, trunk),
            b.diffuse(0.1, 0.4),
            f"tree{i}-trunk",
            omit=["z_min", "z_max"],
        )
        b.box(
            (c[0] - 0.5 * crown, c[1] - 0.5 * crown, trunk),
            (c[0] + 0.5 * crown, c[1] + 0.5 * crown, trunk + crown),
            b.diffuse(0.1, 0.5),
            f"tree{i}-crown",
        )
    for i in range(int(rng.integers(2, 6))):
        x0 = float(rng.uniform(-25.0, length + 10.0))
        y0 = depth + float(rng.uniform(15.0, 35.0))
        b.box(
            (x0, y0, 0.0),
            (x0 + rng.uniform(8.0, 25.0), y0 + rng.uniform(8.0, 15.0), rng.uniform(6.0, 25.0)),
            b.diffuse(0.2, 0.7),
            f"building{i}",
            omit=["z_min"],
        )
    pos = np.array([0.5 * length, depth - 3.0, 1.0])
    for _ in range(200):
        cand = np.array(
            [rng.uniform(1.0, length - 1.0), depth - rng.uniform(1.0, 8.0), rng.uniform(0.5, 1.8)]
        )
        if cand[1] > 0.5 and b.free(cand):
            pos = cand
            break
    pose = level_pose(rng, pos)
    params = {"panes": n_panes, "hall": size.tolist()}
    scene = b.to_scene(f"glass-front-{seed}", "hall before a dusty glass front", pose)
    return FamilyScene("glass-front", seed, scene, SpinningLidar(), pose, params)
