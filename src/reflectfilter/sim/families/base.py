"""A drawn scene and the furniture shared by the families."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.scan import Pose
from reflectfilter.sim.families._build import SceneBuilder, Sensor
from reflectfilter.sim.raycast import simulate
from reflectfilter.sim.scene import Scene
from reflectfilter.sim.spinning import SpinningLidar, simulate_spinning
from reflectfilter.sim.truth import SimulatedScan

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class FamilyScene:
    """One scene of a family, drawn from ``seed``: the scene, the sensor and its pose."""

    family: str
    seed: int
    scene: Scene
    sensor: Sensor
    pose: Pose
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def sensor_name(self) -> str:
        return "hesai-qt64" if isinstance(self.sensor, SpinningLidar) else "hokuyo-utm30lx-ew"

    def simulate(self) -> SimulatedScan:
        """The scan of the scene with its truth (the noise drawn from the same seed)."""
        noise = int(np.random.SeedSequence([self.seed, 1]).generate_state(1)[0])
        if isinstance(self.sensor, SpinningLidar):
            return simulate_spinning(self.scene, self.sensor, self.pose, noise)
        return simulate(self.scene, self.sensor, self.pose, noise)


def inward_wall(size: FloatArray, k: int) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Wall ``k`` (0: y = 0, 1: y = W, 2: x = 0, 3: x = L) of the room ``[0, size]``: a corner
    at floor level, the direction along it, its inward normal (``along × up = inward``) and its
    length."""
    length, width = float(size[0]), float(size[1])
    x, y = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    return {
        0: (np.array([length, 0.0, 0.0]), -x, y, length),
        1: (np.array([0.0, width, 0.0]), x, -y, length),
        2: (np.zeros(3), y, x, width),
        3: (np.array([length, width, 0.0]), -y, -x, width),
    }[k]


def pillars(
    b: SceneBuilder,
    rng: np.random.Generator,
    n: int,
    x: tuple[float, float],
    y: tuple[float, float],
    half: tuple[float, float],
    height: float,
) -> None:
    """``n`` square pillars from floor to ceiling, centres drawn in ``x`` × ``y``, half
    widths in ``half``: edges that give double echoes."""
    for i in range(n):
        c = np.array([rng.uniform(*x), rng.uniform(*y)])
        h = float(rng.uniform(*half))
        b.box(
            (c[0] - h, c[1] - h, 0.0),
            (c[0] + h, c[1] + h, height),
            b.diffuse(),
            f"pillar{i}",
            omit=["z_min", "z_max"],
        )


def furnish(
    b: SceneBuilder, size: FloatArray, n: int, x_range: tuple[float, float] | None = None
) -> None:
    """``n`` pieces of furniture: cabinets and shelves against the walls, tables with legs (their
    edges give double echoes), within ``x_range`` of the room if given."""
    rng = b.rng
    lo_x, hi_x = x_range if x_range is not None else (0.0, float(size[0]))
    for i in range(n):
        kind = rng.integers(3)
        if kind < 2:  # against a wall
            k = int(rng.integers(4))
            origin, along, inward, length = inward_wall(size, k)
            w = float(rng.uniform(0.4, 1.6))
            depth = float(rng.uniform(0.35, 0.8))
            height = float(rng.uniform(0.7, 2.0)) if kind == 0 else float(rng.uniform(0.4, 1.1))
            s = float(rng.uniform(0.5 * w + 0.05, max(0.5 * w + 0.05, length - 0.5 * w - 0.05)))
            gap = float(rng.uniform(0.01, 0.1))
            centre = origin + s * along + (gap + 0.5 * depth) * inward
            half = np.abs(along) * 0.5 * w + np.abs(inward) * 0.5 * depth
            lo, hi = centre - half, centre + half
            lo[2], hi[2] = 0.0, height
            lo[0], hi[0] = max(lo[0], lo_x), min(hi[0], hi_x)
            if hi[0] - lo[0] > 0.1:
                b.box(lo, hi, b.diffuse(), f"furniture{i}", omit=["z_min"])
        else:  # a free-standing table
            w, d = float(rng.uniform(0.6, 1.6)), float(rng.uniform(0.6, 0.9))
            top = float(rng.uniform(0.7, 0.76))
            c = np.array(
                [
                    rng.uniform(
                        lo_x + 0.5 * w + 0.3, max(lo_x + 0.5 * w + 0.3, hi_x - 0.5 * w - 0.3)
                    ),
                    rng.uniform(0.5 * d + 0.3, max(0.5 * d + 0.3, size[1] - 0.5 * d - 0.3)),
                    0.0,
                ]
            )
            mat = b.diffuse()
            b.box(
                c + [-0.5 * w, -0.5 * d, top - 0.03], c + [0.5 * w, 0.5 * d, top], mat, f"table{i}"
            )
            for sx in (-1.0, 1.0):
                for sy in (-1.0, 1.0):
                    leg = c + [sx * (0.5 * w - 0.05), sy * (0.5 * d - 0.05), 0.0]
                    b.box(
                        leg - [0.025, 0.025, 0.0],
                        leg + [0.025, 0.025, top - 0.03],
                        mat,
                        f"table{i}-leg",
                        omit=["z_min", "z_max"],
                        solid=False,
                    )
