"""Scenes: planar primitives with materials, described in YAML.

A scene file is a mapping::

    name: my-room
    description: free text
    sensor: {position: [x, y, z], yaw_deg: 0}   # default scanner pose (also pitch_deg, roll_deg
                                                # or quaternion: [w, x, y, z])
    materials:                                  # named materials, used by name below
      wall: {type: diffuse, reflectivity: 0.7}
      mirror: {type: mirror}                    # reflectance 0.9, dust 0.05, ...
      glass: {type: glass}                      # refractive_index 1.5, or reflectance: R0
    objects:
      - {type: room, min: [0, 0, 0], max: [5, 4, 2.6], material: wall,
         face_materials: {floor: ..., ceiling: ...}, omit: [x_max]}   # faces look inwards
      - {type: box, min: [...], max: [...], material: ..., omit: [z_min]}  # faces look outwards
      - {type: rectangle, center: [...], size: [w, h], normal: [...], up: [0, 0, 1], material: ...}
      - {type: rectangle, corners: [[...], [...], [...], [...]], material: ...}

A rectangle's normal is its front: the reflective side of a mirror. ``size`` is (width along the
horizontal ``up × normal``, height along ``normal × width``); for a horizontal rectangle the width
runs along x. ``corners`` go counter-clockwise seen from the front (right-hand rule); an extra
``normal`` only chooses the side. Box and room faces are ``x_min x_max y_min y_max z_min z_max``
(``floor`` = ``z_min``, ``ceiling`` = ``z_max``). Every rectangle with a mirror or glass material
is one true object of the ground truth.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from reflectfilter.errors import SceneError
from reflectfilter.scan import Pose, rotation_to_quaternion
from reflectfilter.sim.truth import TrueObject

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]
_TOL = 1e-3  # 1 mm: corners given in a file are rounded


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --- materials -------------------------------------------------------------------------------


class Diffuse(_Strict):
    """A Lambertian surface of reflectivity ρ (at the laser's 905 nm)."""

    type: Literal["diffuse"] = "diffuse"
    reflectivity: float = Field(ge=0.0, le=1.0)


class Mirror(_Strict):
    """A flat mirror: specular reflectance, a faint diffuse return of dust and scratches on its
    surface, a diffuse back, and the angular spread of its specular lobe (1 σ, see raycast)."""

    type: Literal["mirror"] = "mirror"
    reflectance: float = Field(0.9, ge=0.0, le=1.0)
    #: Faint: with the default sensor it is reported near normal or at short range only.
    dust: float = Field(0.05, ge=0.0, le=1.0)
    back_reflectivity: float = Field(0.3, ge=0.0, le=1.0)
    #: Flatness of float glass (a mirror is silvered glass), set by the paper's glass patch.
    lobe_deg: float = Field(0.9, gt=0.0, le=45.0)


class Glass(_Strict):
    """A pane: Fresnel reflection at both surfaces, the rest transmitted.

    By default a clear pane of ``refractive_index`` (0.077 at normal incidence for 1.5). A
    ``reflectance`` (the pane's R0 at normal incidence) makes it tinted or coated glass instead:
    R(θ) = R0 + (1 − R0)(1 − cos θ)^5 (Schlick), for clear glass (0.04–0.08) to coated
    (0.15–0.35); what is not reflected is transmitted.
    """

    type: Literal["glass"] = "glass"
    refractive_index: float = Field(1.5, ge=1.0, le=4.0)
    reflectance: float | None = Field(None, ge=0.0, le=1.0)
    dust: float = Field(0.0, ge=0.0, le=1.0)
    #: Chosen so that at 2 m the surface echo is reported within ≈ 3.4° of perpendicular,
    #: a spot ≈ 24 cm across, as the paper measured (24.2 × 20.9 cm) on its glass doors.
    lobe_deg: float = Field(0.9, gt=0.0, le=45.0)


Material = Diffuse | Mirror | Glass
_MATERIALS: dict[str, type[Diffuse] | type[Mirror] | type[Glass]] = {
    "diffuse": Diffuse,
    "mirror": Mirror,
    "glass": Glass,
}


# --- objects ---------------------------------------------------------------------------------

MaterialRef = str | dict[str, Any]
Face = Literal["x_min", "x_max", "y_min", "y_max", "z_min", "z_max", "floor", "ceiling"]


class RectangleSpec(_Strict):
    type: Literal["rectangle"] = "rectangle"
    name: str | None = None
    material: MaterialRef
    corners: Annotated[list[Vec3], Field(min_length=4, max_length=4)] | None = None
    center: Vec3 | None = None
    size: tuple[Annotated[float, Field(gt=0.0)], Annotated[float, Field(gt=0.0)]] | None = None
    normal: Vec3 | None = None
    up: Vec3 = (0.0, 0.0, 1.0)


class BoxSpec(_Strict):
    type: Literal["box", "room"] = "box"
    name: str | None = None
    material: MaterialRef
    min: Vec3
    max: Vec3
    face_materials: dict[Face, MaterialRef] = Field(default_factory=dict)
    omit: list[Face] = Field(default_factory=list)


_OBJECTS: dict[str, type[RectangleSpec] | type[BoxSpec]] = {
    "rectangle": RectangleSpec,
    "box": BoxSpec,
    "room": BoxSpec,
}


class PoseSpec(_Strict):
    position: Vec3 = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    quaternion: tuple[float, float, float, float] | None = None


class _SceneFile(_Strict):
    name: str = Field(min_length=1)
    description: str = ""
    sensor: PoseSpec = Field(default_factory=PoseSpec)
    materials: dict[str, dict[str, Any]] = Field(default_factory=dict)
    objects: list[dict[str, Any]] = Field(min_length=1)


# --- the compiled scene ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Scene:
    """A scene ready for ray casting: ``P`` rectangles as arrays, their materials, the true
    mirror and glass objects and the default scanner pose.

    Rectangle ``p`` is ``center[p] + a·axis_u[p] + b·axis_v[p]`` for ``|a| ≤ half_size[p, 0]``,
    ``|b| ≤ half_size[p, 1]``; ``normal = axis_u × axis_v`` is its front.
    """

    name: str
    description: str
    source: str
    sensor_pose: Pose
    center: FloatArray
    axis_u: FloatArray
    axis_v: FloatArray
    normal: FloatArray
    half_size: FloatArray
    material: NDArray[np.int32]  # index into materials
    object_id: NDArray[np.int32]  # index into objects, -1 for a diffuse rectangle
    rect_names: tuple[str, ...]
    materials: tuple[Material, ...]
    objects: tuple[TrueObject, ...]

    @property
    def n_primitives(self) -> int:
        return int(self.center.shape[0])

    @classmethod
    def from_dict(cls, data: Any, source: str = "<scene>") -> Scene:
        """Build from a parsed YAML mapping; errors raise :class:`SceneError` with source, key."""
        return _Compiler(source).compile(data)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> Scene:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise SceneError(f"scene file {p}: not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise SceneError(f"scene file {p}: cannot read: {exc}") from None
        return cls.from_dict(_parse_yaml(text, str(p)), str(p))


def _parse_yaml(text: str, source: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise SceneError(f"scene file {source}:{where}: not valid YAML: {problem}") from None


def _key(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


class _Compiler:
    """Validates a scene mapping and flattens it into rectangles, naming the key of any fault."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.centers: list[FloatArray] = []
        self.us: list[FloatArray] = []
        self.vs: list[FloatArray] = []
        self.halves: list[tuple[float, float]] = []
        self.mat_idx: list[int] = []
        self.names: list[str] = []
        self.materials: list[Material] = []
        self.named: dict[str, int] = {}

    def fail(self, key: str, msg: str) -> SceneError:
        return SceneError(f"scene {self.source}: {key}: {msg}")

    def validate(self, model: type[_Strict], data: Any, key: str) -> Any:
        try:
            return model.model_validate(data)
        except ValidationError as exc:
            errs = exc.errors()
            err = errs[0]
            loc, msg = tuple(err["loc"]), err["msg"]
            if err["type"] == "missing" and loc and isinstance(loc[-1], int):
                loc, msg = loc[:-1], "too few values"  # a vector short of a coordinate
            sub = _key(loc)
            more = f" (and {len(errs) - 1} more)" if len(errs) > 1 else ""
            full = f"{key}.{sub}" if key and sub else (key or sub or "(top level)")
            raise self.fail(full, f"{msg}{more}") from None

    def compile(self, data: Any) -> Scene:
        if not isinstance(data, dict):
            raise self.fail("(top level)", "a scene must be a mapping with 'name' and 'objects'")
        spec: _SceneFile = self.validate(_SceneFile, data, "")
        for name, mdata in spec.materials.items():
            self.named[name] = self.material(mdata, f"materials.{name}")
        for i, obj in enumerate(spec.objects):
            self.add_object(obj, f"objects[{i}]")
        pose = self.pose(spec.sensor)
        center = np.array(self.centers)
        u, v = np.array(self.us), np.array(self.vs)
        normal = np.cross(u, v)
        mat = np.array(self.mat_idx, dtype=np.int32)
        object_id = np.full(len(mat), -1, dtype=np.int32)
        objects: list[TrueObject] = []
        for p in range(len(mat)):
            m = self.materials[mat[p]]
            if isinstance(m, Mirror | Glass):
                object_id[p] = len(objects)
                objects.append(
                    _true_object(
                        len(objects), m.type, self.names[p], center[p], u[p], v[p], self.halves[p]
                    )
                )
        return Scene(
            name=spec.name,
            description=spec.description,
            source=self.source,
            sensor_pose=pose,
            center=center,
            axis_u=u,
            axis_v=v,
            normal=normal,
            half_size=np.array(self.halves, dtype=np.float64),
            material=mat,
            object_id=object_id,
            rect_names=tuple(self.names),
            materials=tuple(self.materials),
            objects=tuple(objects),
        )

    # -- pieces --------------------------------------------------------------------------------

    def material(self, data: Any, key: str) -> int:
        if isinstance(data, str):
            if data not in self.named:
                known = ", ".join(sorted(self.named)) or "none defined"
                raise self.fail(key, f"unknown material '{data}' (materials: {known})")
            return self.named[data]
        if not isinstance(data, dict):
            raise self.fail(key, "a material is a name or a mapping with 'type'")
        kind = data.get("type")
        if kind not in _MATERIALS:
            raise self.fail(f"{key}.type", f"must be one of {', '.join(_MATERIALS)}, got {kind!r}")
        self.materials.append(self.validate(_MATERIALS[kind], data, key))
        return len(self.materials) - 1

    def add_object(self, data: Any, key: str) -> None:
        if not isinstance(data, dict):
            raise self.fail(key, "an object is a mapping with 'type'")
        kind = data.get("type")
        if kind not in _OBJECTS:
            raise self.fail(f"{key}.type", f"must be one of {', '.join(_OBJECTS)}, got {kind!r}")
        spec = self.validate(_OBJECTS[kind], data, key)
        name = spec.name or f"{kind}{len(self.names)}"
        if isinstance(spec, RectangleSpec):
            c, u, v, half = self.rectangle(spec, key)
            self.add_rect(c, u, v, half, self.material(spec.material, f"{key}.material"), name)
        else:
            self.box(spec, key, name)

    def add_rect(
        self,
        c: FloatArray,
        u: FloatArray,
        v: FloatArray,
        half: tuple[float, float],
        m: int,
        name: str,
    ) -> None:
        self.centers.append(c)
        self.us.append(u)
        self.vs.append(v)
        self.halves.append(half)
        self.mat_idx.append(m)
        self.names.append(name)

    def rectangle(
        self, spec: RectangleSpec, key: str
    ) -> tuple[FloatArray, FloatArray, FloatArray, tuple[float, float]]:
        if spec.corners is not None:
            if spec.center is not None or spec.size is not None:
                raise self.fail(key, "give either 'corners' or 'center' + 'size' + 'normal'")
            p = np.array(spec.corners, dtype=np.float64)
            e1, e2 = p[1] - p[0], p[3] - p[0]
            w, h = float(np.linalg.norm(e1)), float(np.linalg.norm(e2))
            if w < _TOL or h < _TOL:
                raise self.fail(f"{key}.corners", "two corners coincide")
            u, v = e1 / w, e2 / h
            if abs(float(u @ v)) > _TOL or float(np.linalg.norm(p[0] + e1 + e2 - p[2])) > _TOL:
                raise self.fail(
                    f"{key}.corners", "the 4 corners (in order) do not form a rectangle"
                )
            if spec.normal is not None:
                n = self.unit(spec.normal, f"{key}.normal")
                cos = float(n @ np.cross(u, v))
                if abs(cos) < np.cos(np.deg2rad(5.0)):
                    raise self.fail(f"{key}.normal", "is not perpendicular to the corners' plane")
                if cos < 0:  # the given normal picks the front: walk the corners the other way
                    u, v, w, h = v, u, h, w
            return p.mean(axis=0), u, v, (0.5 * w, 0.5 * h)
        if spec.center is None or spec.size is None or spec.normal is None:
            missing = [k for k in ("center", "size", "normal") if getattr(spec, k) is None]
            raise self.fail(
                key,
                f"needs 'corners' or 'center' + 'size' + 'normal' (missing {', '.join(missing)})",
            )
        n = self.unit(spec.normal, f"{key}.normal")
        up = self.unit(spec.up, f"{key}.up")
        u = np.cross(up, n)
        if np.linalg.norm(u) < 1e-6:  # horizontal rectangle: width along x
            u = np.cross(np.cross(n, [1.0, 0.0, 0.0]), n)
            if np.linalg.norm(u) < 1e-6:
                u = np.array([0.0, 1.0, 0.0])
        u = u / np.linalg.norm(u)
        v = np.cross(n, u)
        return (
            np.array(spec.center, dtype=np.float64),
            u,
            v,
            (0.5 * spec.size[0], 0.5 * spec.size[1]),
        )

    def box(self, spec: BoxSpec, key: str, name: str) -> None:
        lo, hi = np.array(spec.min, dtype=np.float64), np.array(spec.max, dtype=np.float64)
        if not (hi > lo).all():
            raise self.fail(
                f"{key}.max", f"must exceed 'min' on every axis ({spec.min} vs {spec.max})"
            )
        inward = spec.type == "room"
        base = self.material(spec.material, f"{key}.material")
        faces = {
            _face_name(f): self.material(m, f"{key}.face_materials.{f}")
            for f, m in spec.face_materials.items()
        }
        omit = {_face_name(f) for f in spec.omit}
        c, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        eye = np.eye(3)
        for axis in range(3):
            a1, a2 = (axis + 1) % 3, (axis + 2) % 3
            for side, label in ((-1.0, "min"), (1.0, "max")):
                face = f"{'xyz'[axis]}_{label}"
                if face in omit:
                    continue
                fc = c.copy()
                fc[axis] += side * half[axis]
                outward = side * (-1.0 if inward else 1.0)
                # u × v = e_axis; flip v for a normal along -e_axis.
                u, v = eye[a1], eye[a2] * outward
                self.add_rect(
                    fc, u, v, (half[a1], half[a2]), faces.get(face, base), f"{name}.{face}"
                )

    def unit(self, vec: Vec3, key: str) -> FloatArray:
        a = np.array(vec, dtype=np.float64)
        n = float(np.linalg.norm(a))
        if not np.isfinite(n) or n < 1e-9:
            raise self.fail(key, "must be a non-zero vector")
        return a / n

    def pose(self, spec: PoseSpec) -> Pose:
        t = np.array(spec.position, dtype=np.float64)
        if spec.quaternion is not None:
            q = np.array(spec.quaternion, dtype=np.float64)
            if np.linalg.norm(q) < 1e-9:
                raise self.fail("sensor.quaternion", "has zero length")
            return Pose(t, q)
        y, p, r = np.deg2rad([spec.yaw_deg, spec.pitch_deg, spec.roll_deg])
        rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
        ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
        rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
        return Pose(t, rotation_to_quaternion(rz @ ry @ rx))


def _face_name(face: str) -> str:
    return {"floor": "z_min", "ceiling": "z_max"}.get(face, face)


def _true_object(
    oid: int,
    kind: str,
    name: str,
    c: FloatArray,
    u: FloatArray,
    v: FloatArray,
    half: tuple[float, float],
) -> TrueObject:
    hu, hv = half[0] * u, half[1] * v
    corners = np.array([c - hu - hv, c + hu - hv, c + hu + hv, c - hu + hv])
    n = np.cross(u, v)
    return TrueObject(
        oid, kind, name, corners, 2 * half[0], 2 * half[1], np.append(n, -float(n @ c))
    )


# --- built-in scenes -------------------------------------------------------------------------


def _scene_dir() -> Any:
    return resources.files("reflectfilter.sim") / "scenes"


def builtin_scenes() -> list[str]:
    """Names of the scenes shipped with the package (``load_scene(name)``)."""
    return sorted(
        p.name[: -len(".yaml")] for p in _scene_dir().iterdir() if p.name.endswith(".yaml")
    )


def load_scene(name_or_path: str | os.PathLike[str]) -> Scene:
    """A built-in scene by name, or a scene YAML file by path."""
    s = os.fspath(name_or_path)
    looks_like_path = (
        isinstance(name_or_path, os.PathLike)
        or s.endswith((".yaml", ".yml"))
        or os.sep in s
        or "/" in s
        or os.path.exists(s)
    )
    if looks_like_path:
        return Scene.from_yaml(s)
    res = _scene_dir() / f"{s}.yaml"
    if not res.is_file():
        raise SceneError(
            f"unknown scene '{s}': built-in scenes are {', '.join(builtin_scenes())}; "
            "or give the path of a scene YAML file"
        )
    return Scene.from_dict(
        _parse_yaml(res.read_text(encoding="utf-8"), f"<builtin {s}>"), f"<builtin {s}>"
    )
