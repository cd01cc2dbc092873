"""Corridors and stairways closed by a clear glass partition: single or double doors (Fresnel
R0 0.04–0.08), jambs, header, mullions, side panes or walls, a transom or a lintel; the door
centred or not."""

from __future__ import annotations

import numpy as np

from reflectfilter.sim.families._build import SceneBuilder, draw_sensor, level_pose
from reflectfilter.sim.families.base import FamilyScene, furnish

_T = 0.05  # half the partition's thickness


def draw(seed: int, rng: np.random.Generator) -> FamilyScene:
    b = SceneBuilder(rng)
    width, height = float(rng.uniform(1.8, 3.5)), float(rng.uniform(2.4, 3.2))
    front, back = float(rng.uniform(4.0, 10.0)), float(rng.uniform(3.0, 12.0))
    size = np.array([front + back, width, height])
    xp = front
    b.room(
        (0.0, 0.0, 0.0),
        tuple(size),
        b.diffuse(0.3, 0.9),
        {"floor": b.diffuse(0.1, 0.5), "ceiling": b.diffuse(0.6, 0.9)},
    )
    glass = b.material(
        {
            "type": "glass",
            "reflectance": float(rng.uniform(0.04, 0.08)),
            "dust": float(rng.uniform(0.0, 0.02)),
        }
    )
    wall, frame = b.diffuse(0.3, 0.9), b.diffuse(0.1, 0.9)
    fw = float(rng.uniform(0.03, 0.06))  # frame width
    double = width > 2.0 and rng.uniform() < 0.5
    door_w = min(float(rng.uniform(1.6, 2.0) if double else rng.uniform(0.8, 1.0)), width - 0.1)
    symmetric = rng.uniform() < 0.5
    y0 = 0.5 * (width - door_w) if symmetric else float(rng.uniform(0.0, width - door_w))
    y1 = y0 + door_w
    door_h = float(rng.uniform(2.0, min(2.3, height - 0.1)))
    glass_sides = rng.uniform() < 0.5
    transom = rng.uniform() < 0.5

    def pane(ya: float, yb: float, za: float, zb: float, name: str) -> None:
        if yb - ya > 0.05 and zb - za > 0.05:
            c = (xp, 0.5 * (ya + yb), 0.5 * (za + zb))
            b.rect(c, (yb - ya, zb - za), (-1.0, 0.0, 0.0), glass, name)

    def bar(ya: float, yb: float, za: float, zb: float, name: str, depth: float = 0.03) -> None:
        if yb - ya > 1e-3 and zb - za > 1e-3:
            b.box((xp - depth, ya, za), (xp + depth, yb, zb), frame, name)

    # The sides of the opening: walls or fixed panes in a frame.
    for ya, yb, side in ((0.0, y0, "left"), (y1, width, "right")):
        if yb - ya < 0.02:
            continue
        if glass_sides:
            pane(ya + fw, yb - fw, fw, height - fw, f"side-{side}")
            bar(ya, ya + fw, 0.0, height, f"side-{side}-post0")
            bar(yb - fw, yb, 0.0, height, f"side-{side}-post1")
            bar(ya, yb, 0.0, fw, f"side-{side}-sill")
            bar(ya, yb, height - fw, height, f"side-{side}-head")
        else:
            b.box((xp - _T, ya, 0.0), (xp + _T, yb, height), wall, f"wall-{side}")
    # Above the door: a lintel of wall or a transom pane.
    if transom:
        pane(y0 + fw, y1 - fw, door_h + fw, height - fw, "transom")
        bar(y0, y1, height - fw, height, "transom-head")
    else:
        b.box((xp - _T, y0, door_h), (xp + _T, y1, height), wall, "lintel")
    # The door: jambs, header, a mullion between two leaves.
    bar(y0, y0 + fw, 0.0, door_h, "jamb-left", 0.035)
    bar(y1 - fw, y1, 0.0, door_h, "jamb-right", 0.035)
    bar(y0, y1, door_h - fw, door_h + fw, "header", 0.035)
    if double:
        ym = 0.5 * (y0 + y1)
        bar(ym - 0.5 * fw, ym + 0.5 * fw, 0.0, door_h - fw, "mullion", 0.035)
        pane(y0 + fw, ym - 0.5 * fw, 0.02, door_h - fw, "door-left")
        pane(ym + 0.5 * fw, y1 - fw, 0.02, door_h - fw, "door-right")
    else:
        pane(y0 + fw, y1 - fw, 0.02, door_h - fw, "door")
    stairway = rng.uniform() < 0.5
    if stairway:  # steps rising away behind the doors
        x0 = xp + float(rng.uniform(1.0, 3.0))
        rise, run = float(rng.uniform(0.15, 0.19)), float(rng.uniform(0.26, 0.32))
        n_steps = int(min(rng.integers(5, 11), (size[0] - x0) / run, (height - 1.0) / rise))
        stone = b.diffuse(0.2, 0.7)
        for i in range(n_steps):
            b.box(
                (x0 + i * run, 0.0, 0.0),
                (size[0], width, (i + 1) * rise),
                stone,
                f"step{i}",
                omit=["z_min", "x_max", "y_min", "y_max"],
            )
    furnish(b, size, int(rng.integers(0, 3)), (0.0, xp - 0.2))
    if not stairway:
        furnish(b, size, int(rng.integers(0, 3)), (xp + 0.2, float(size[0])))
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
    params = {
        "double": bool(double),
        "symmetric": bool(symmetric),
        "stairway": bool(stairway),
        "glass_sides": bool(glass_sides),
        "transom": bool(transom),
        "width": width,
    }
    scene = b.to_scene(f"clear-glass-{seed}", "corridor with a clear glass door", pose)
    return FamilyScene("clear-glass", seed, scene, sensor, pose, params)
