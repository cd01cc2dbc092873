"""Building blocks of the drawn scenes: a scene mapping assembled piece by piece.

Every family writes the same mapping a scene YAML file holds (see :mod:`reflectfilter.sim.scene`)
and compiles it with :meth:`Scene.from_dict`, so a drawn scene is an ordinary scene.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.scan import Pose
from reflectfilter.sim.scene import Scene
from reflectfilter.sim.sensor import SensorModel
from reflectfilter.sim.spinning import SpinningLidar
from reflectfilter.sim.trajectory import yaw_pose

FloatArray = NDArray[np.float64]
Vec = tuple[float, float, float]


def vec(a: Any) -> Vec:
    x, y, z = (float(v) for v in np.asarray(a, dtype=np.float64))
    return (round(x, 6), round(y, 6), round(z, 6))


class SceneBuilder:
    """Materials and objects of one scene, and the boxes that a sensor must stay out of."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.materials: dict[str, dict[str, Any]] = {}
        self.objects: list[dict[str, Any]] = []
        self.solids: list[tuple[FloatArray, FloatArray]] = []

    # -- materials ------------------------------------------------------------------------------

    def diffuse(self, lo: float = 0.1, hi: float = 0.9) -> str:
        """A new diffuse material of reflectivity drawn in [lo, hi]."""
        name = f"m{len(self.materials)}"
        self.materials[name] = {"type": "diffuse", "reflectivity": float(self.rng.uniform(lo, hi))}
        return name

    def material(self, spec: dict[str, Any]) -> str:
        name = f"m{len(self.materials)}"
        self.materials[name] = spec
        return name

    # -- objects --------------------------------------------------------------------------------

    def room(
        self,
        lo: Vec,
        hi: Vec,
        material: str,
        faces: dict[str, str] | None = None,
        omit: list[str] | None = None,
        name: str = "room",
    ) -> None:
        self.objects.append(
            {
                "type": "room",
                "name": name,
                "min": vec(lo),
                "max": vec(hi),
                "material": material,
                "face_materials": faces or {},
                "omit": omit or [],
            }
        )

    def box(
        self,
        lo: Any,
        hi: Any,
        material: str,
        name: str = "box",
        omit: list[str] | None = None,
        solid: bool = True,
    ) -> None:
        lo_a, hi_a = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        self.objects.append(
            {
                "type": "box",
                "name": name,
                "min": vec(lo_a),
                "max": vec(hi_a),
                "material": material,
                "omit": omit or [],
            }
        )
        if solid:
            self.solids.append((lo_a, hi_a))

    def rect(
        self,
        center: Any,
        size: tuple[float, float],
        normal: Any,
        material: str,
        name: str = "rect",
        up: Vec = (0.0, 0.0, 1.0),
    ) -> None:
        self.objects.append(
            {
                "type": "rectangle",
                "name": name,
                "center": vec(center),
                "size": (float(size[0]), float(size[1])),
                "normal": vec(normal),
                "up": up,
                "material": material,
            }
        )

    def quad(self, corners: FloatArray, material: str, name: str = "quad") -> None:
        """A rectangle by 4 corners, counter-clockwise seen from its front."""
        self.objects.append(
            {
                "type": "rectangle",
                "name": name,
                "corners": [vec(c) for c in corners],
                "material": material,
            }
        )

    def frame(
        self,
        center: FloatArray,
        u: FloatArray,
        v: FloatArray,
        half: tuple[float, float],
        width: float,
        depth: float,
        material: str,
        name: str = "frame",
    ) -> None:
        """A picture frame around the rectangle ``center ± half·(u, v)`` (front ``u × v``): four
        strips ``width`` wide standing ``depth`` proud of it, with their outer sides."""
        n = np.cross(u, v)
        hu, hv = half
        front = center + depth * n
        strips = (  # (centre offset along u, along v, half sizes along u, v)
            (-(hu + 0.5 * width), 0.0, 0.5 * width, hv + width),
            (hu + 0.5 * width, 0.0, 0.5 * width, hv + width),
            (0.0, -(hv + 0.5 * width), hu, 0.5 * width),
            (0.0, hv + 0.5 * width, hu, 0.5 * width),
        )
        for k, (cu, cv, su, sv) in enumerate(strips):
            c = front + cu * u + cv * v
            self.quad(_corners(c, u, v, su, sv), material, f"{name}.strip{k}")
        # Outer sides, facing away from the frame's centre: (front, spanning axis, its half).
        ou, ov = hu + width, hv + width
        for k, (out, a, ha, off) in enumerate(
            ((u, v, ov, ou), (-u, -v, ov, ou), (v, -u, ou, ov), (-v, u, ou, ov))
        ):
            c = center + off * out + 0.5 * depth * n  # a × n = out: counter-clockwise from out
            self.quad(_corners(c, a, n, ha, 0.5 * depth), material, f"{name}.side{k}")

    def to_scene(self, name: str, description: str, pose: Pose) -> Scene:
        data = {
            "name": name,
            "description": description,
            "sensor": {
                "position": vec(pose.translation),
                "quaternion": tuple(float(q) for q in pose.rotation),
            },
            "materials": self.materials,
            "objects": self.objects,
        }
        return Scene.from_dict(data, f"<{name}>")

    # -- the sensor -----------------------------------------------------------------------------

    def free(self, p: FloatArray, margin: float = 0.3) -> bool:
        """Whether ``p`` keeps ``margin`` away from every solid box."""
        return not any(
            bool(np.all(p > lo - margin) and np.all(p < hi + margin)) for lo, hi in self.solids
        )


def _corners(c: FloatArray, u: FloatArray, v: FloatArray, hu: float, hv: float) -> FloatArray:
    return np.array(
        [c - hu * u - hv * v, c + hu * u - hv * v, c + hu * u + hv * v, c - hu * u + hv * v]
    )


def level_pose(rng: np.random.Generator, position: FloatArray) -> Pose:
    """A level pose at ``position``, turned to a yaw drawn at random: off the room's axes."""
    return yaw_pose(position, float(rng.uniform(0.0, 360.0)))


Sensor = SensorModel | SpinningLidar


def draw_sensor(rng: np.random.Generator, p_spinning: float = 1.0 / 3.0) -> Sensor:
    """The rotating Hokuyo (default) or the spinning QT64, drawn."""
    return SpinningLidar() if rng.uniform() < p_spinning else SensorModel()
