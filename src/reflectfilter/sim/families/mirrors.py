"""Offices with mirrors: 0.3–1.5 m, framed or not, on a wall, leaning on it, beside a door or
partly hidden by furniture, seen from 1–5 m."""

from __future__ import annotations

import numpy as np

from reflectfilter.sim.families._build import SceneBuilder, draw_sensor, level_pose, vec
from reflectfilter.sim.families.base import FamilyScene, furnish, inward_wall

PLACEMENTS = ("wall", "leaning", "beside-door", "hidden")


def draw(seed: int, rng: np.random.Generator) -> FamilyScene:
    b = SceneBuilder(rng)
    size = np.array([rng.uniform(4.0, 8.0), rng.uniform(3.0, 6.0), rng.uniform(2.5, 3.2)])
    wall = b.diffuse(0.3, 0.9)
    b.room(
        (0.0, 0.0, 0.0),
        tuple(size),
        wall,
        {"floor": b.diffuse(0.1, 0.5), "ceiling": b.diffuse(0.6, 0.9)},
    )
    n_mirrors = 1 if rng.uniform() < 0.7 else 2
    walls = rng.permutation(4)[:n_mirrors]
    mirrors = []
    for k, w_idx in enumerate(walls):
        mirrors.append(_mirror(b, size, int(w_idx), k))
    furnish(b, size, int(rng.integers(2, 6)))
    sensor = draw_sensor(rng)
    # 1–5 m from the first mirror, within 60° of its normal, inside the room.
    c0, n0 = mirrors[0]
    pos = c0 + 2.0 * n0
    for _ in range(200):
        d = rng.uniform(1.0, 5.0)
        ang = np.deg2rad(rng.uniform(-60.0, 60.0))
        nh = np.array([n0[0], n0[1], 0.0])
        nh /= np.linalg.norm(nh)
        side = np.array([-nh[1], nh[0], 0.0])
        cand = c0 + d * (np.cos(ang) * nh + np.sin(ang) * side)
        cand[2] = rng.uniform(0.4, 1.3)
        if np.all(cand[:2] > 0.4) and np.all(cand[:2] < size[:2] - 0.4) and b.free(cand):
            pos = cand
            break
    pose = level_pose(rng, pos)
    params = {"room": size.tolist(), "mirrors": n_mirrors}
    return FamilyScene(
        "mirrors",
        seed,
        b.to_scene(f"mirrors-{seed}", "office with mirrors", pose),
        sensor,
        pose,
        params,
    )


def _mirror(b: SceneBuilder, size: np.ndarray, w_idx: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Put one mirror on wall ``w_idx``; returns its centre and normal."""
    rng = b.rng
    origin, along, inward, length = inward_wall(size, w_idx)
    w, h = float(rng.uniform(0.3, 1.5)), float(rng.uniform(0.3, 1.5))
    placement = PLACEMENTS[int(rng.integers(len(PLACEMENTS)))]
    mat = b.material(
        {
            "type": "mirror",
            "reflectance": float(rng.uniform(0.8, 0.95)),
            "dust": float(rng.uniform(0.02, 0.08)),
        }
    )
    room_h = float(size[2])
    margin = 0.3 + (1.1 if placement == "beside-door" else 0.0)
    s = float(rng.uniform(margin + 0.5 * w, max(margin + 0.5 * w, length - margin - 0.5 * w)))
    up = np.array([0.0, 0.0, 1.0])
    if placement == "leaning":
        h = min(h, room_h - 0.3)
        gap = float(rng.uniform(0.05, min(0.2, 0.5 * h)))
        tilt = float(np.arcsin(gap / h))
        n = np.cos(tilt) * inward + np.sin(tilt) * up
        v = np.cross(n, np.cross(up, n))
        v /= np.linalg.norm(v)
        bottom = origin + s * along + gap * inward
        c = bottom + 0.5 * h * v + 0.003 * n
    else:
        z0 = float(rng.uniform(0.3, max(0.3, room_h - h - 0.2)))
        n = inward.copy()
        c = origin + s * along + (z0 + 0.5 * h) * up + 0.005 * inward
        v = up
    u = np.cross(v, n)
    b.rect(c, (w, h), n, mat, f"mirror{k}", up=vec(v))
    if rng.uniform() < 0.5:
        b.frame(
            c,
            u,
            v,
            (0.5 * w, 0.5 * h),
            float(rng.uniform(0.02, 0.06)),
            float(rng.uniform(0.015, 0.04)),
            b.diffuse(),
            f"mirror{k}-frame",
        )
    if placement == "beside-door":
        # A door leaf (slightly proud of the wall) and its casing beside the mirror.
        side = -1.0 if rng.uniform() < 0.5 else 1.0
        dc = origin + (s + side * (0.5 * w + 0.2 + 0.45)) * along + 1.0 * up + 0.01 * inward
        b.rect(dc, (0.9, 2.0), inward, b.diffuse(), f"door{k}")
        b.frame(
            dc - 0.01 * inward, along, up, (0.45, 1.0), 0.06, 0.02, b.diffuse(), f"door{k}-casing"
        )
    elif placement == "hidden":
        # A cabinet in front of part of the mirror.
        depth = float(rng.uniform(0.35, 0.6))
        cover = float(rng.uniform(0.2, 0.5)) * w
        top = float(rng.uniform(0.8, 1.6))
        shift = (0.5 * w - 0.5 * cover) * (1.0 if rng.uniform() < 0.5 else -1.0)
        centre = origin + (s + shift) * along + (0.1 + 0.5 * depth) * inward
        half = np.abs(along) * (0.5 * cover + 0.2) + np.abs(inward) * 0.5 * depth
        lo, hi = centre - half, centre + half
        lo[2], hi[2] = 0.0, top
        b.box(lo, hi, b.diffuse(), f"cabinet{k}", omit=["z_min"])
    return c, n
