"""The scan model: one scan tuple of a multi-echo laser scanner.

A :class:`ScanTuple` holds per-point arrays of equal length: position, intensity,
echo number (1-based) and, where the format has one, the beam (pulse) id shared by
all echoes of one emitted pulse. Any other field is carried through untouched in
:attr:`ScanTuple.fields`. The sensor pose (PCD ``VIEWPOINT``) is the origin of every
range, ray and vision cone.

>>> import numpy as np
>>> scan = ScanTuple.from_arrays(np.array([[1.0, 0, 0], [2.0, 0, 0]]), intensity=[5, 3],
...                              echo=[1, 2], beam=[0, 0])
>>> scan.ranges().tolist()
[1.0, 2.0]
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reflectfilter.errors import ScanDataError

FloatArray = NDArray[np.float64]
#: Core fields every scan has (``beam`` may be absent in the file and derived later).
CORE_FIELDS = ("x", "y", "z", "intensity", "echo", "beam")


@dataclass(frozen=True, slots=True)
class Pose:
    """Sensor pose in the frame of the points: translation and unit quaternion (w, x, y, z)."""

    translation: FloatArray = field(default_factory=lambda: np.zeros(3))
    rotation: FloatArray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))

    def __post_init__(self) -> None:
        t = np.asarray(self.translation, dtype=np.float64).reshape(-1)
        q = np.asarray(self.rotation, dtype=np.float64).reshape(-1)
        if (
            t.shape != (3,)
            or q.shape != (4,)
            or not (np.isfinite(t).all() and np.isfinite(q).all())
        ):
            raise ScanDataError("viewpoint: needs 3 finite translation and 4 quaternion values")
        norm = float(np.linalg.norm(q))
        if norm < 1e-9:
            raise ScanDataError("viewpoint: quaternion has zero length")
        object.__setattr__(self, "translation", t)
        object.__setattr__(self, "rotation", q / norm)

    @classmethod
    def identity(cls) -> Pose:
        return cls()

    @classmethod
    def from_matrix(cls, matrix: ArrayLike) -> Pose:
        """The pose of a 4×4 rigid transform (sensor frame → point frame)."""
        m = np.asarray(matrix, dtype=np.float64)
        return cls(m[:3, 3].copy(), rotation_to_quaternion(m[:3, :3]))

    def rotation_matrix(self) -> FloatArray:
        return quaternion_to_rotation(self.rotation)

    def matrix(self) -> FloatArray:
        m = np.eye(4)
        m[:3, :3] = self.rotation_matrix()
        m[:3, 3] = self.translation
        return m

    def compose(self, other: Pose) -> Pose:
        """``self ∘ other``: apply ``other`` first, then ``self``."""
        return Pose.from_matrix(self.matrix() @ other.matrix())

    def rotates(self) -> bool:
        """Whether the rotation is anything but exactly the identity (which then needs no
        matrix product: a product with it rounds nothing, but costs a pass)."""
        return not np.array_equal(self.rotation, [1.0, 0.0, 0.0, 0.0])

    def is_identity(self) -> bool:
        return bool(
            np.allclose(self.translation, 0.0) and np.allclose(np.abs(self.rotation[0]), 1.0)
        )


def quaternion_to_rotation(q: ArrayLike) -> FloatArray:
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_to_quaternion(r: ArrayLike) -> FloatArray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method, numerically stable)."""
    m = np.asarray(r, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    out = np.asarray(q)
    return out if out[0] >= 0 else -out


@dataclass(frozen=True, slots=True)
class ScanTuple:
    """One multi-echo scan: per-point arrays of length ``n`` and the sensor pose.

    Attributes:
        xyz: (n, 3) float64 positions in the frame of the points.
        intensity: (n,) float32 intensity in device units.
        echo: (n,) uint8 return number of the point's pulse, 1 = first.
        beam: (n,) int64 pulse id shared by the echoes of one pulse, or ``None`` when the
            source has none (then pulses are paired by direction, see
            :mod:`reflectfilter.prefilter.pulses`).
        fields: any other per-point field, carried through to the output untouched.
        viewpoint: sensor pose; ranges and rays start at its translation.
    """

    xyz: FloatArray
    intensity: NDArray[np.float32]
    echo: NDArray[np.uint8]
    beam: NDArray[np.int64] | None = None
    fields: Mapping[str, NDArray[Any]] = field(default_factory=dict)
    viewpoint: Pose = field(default_factory=Pose)
    #: Names the source file used for core fields when they differ (e.g. PLY ``return`` for
    #: ``echo``), so writers can give a file back with the names it came with.
    aliases: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.xyz.shape[0] if self.xyz.ndim == 2 else -1
        if self.xyz.ndim != 2 or self.xyz.shape[1] != 3:
            raise ScanDataError(f"xyz must have shape (n, 3), got {self.xyz.shape}")
        for name, arr in (("intensity", self.intensity), ("echo", self.echo), ("beam", self.beam)):
            if arr is not None and arr.shape != (n,):
                raise ScanDataError(f"field '{name}' has shape {arr.shape}, expected ({n},)")
        for name, arr in self.fields.items():
            if name in CORE_FIELDS:
                raise ScanDataError(f"extra field '{name}' clashes with a core field")
            if arr.shape[:1] != (n,):
                raise ScanDataError(f"field '{name}' has {arr.shape[0]} values, expected {n}")
        if n and (self.echo < 1).any():
            raise ScanDataError("field 'echo' must be 1-based (1 = first return)")

    @classmethod
    def from_arrays(
        cls,
        xyz: ArrayLike,
        intensity: ArrayLike | None = None,
        echo: ArrayLike | None = None,
        beam: ArrayLike | None = None,
        fields: Mapping[str, ArrayLike] | None = None,
        viewpoint: Pose | None = None,
        aliases: Mapping[str, str] | None = None,
    ) -> ScanTuple:
        """Build a scan from array-likes, casting to the model's dtypes.

        Missing intensity becomes 0, a missing echo number 1 (single-return data).
        """
        p = np.asarray(xyz, dtype=np.float64)
        if p.ndim == 1 and p.size == 0:
            p = p.reshape(0, 3)
        n = p.shape[0]
        inten = np.zeros(n, np.float32) if intensity is None else np.asarray(intensity, np.float32)
        ech = np.ones(n, np.uint8) if echo is None else np.asarray(echo).astype(np.uint8)
        bm = None if beam is None else np.asarray(beam).astype(np.int64)
        extra = {k: np.asarray(v) for k, v in (fields or {}).items()}
        return cls(p, inten, ech, bm, extra, viewpoint or Pose(), dict(aliases or {}))

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def origin(self) -> FloatArray:
        """Sensor position in the frame of the points."""
        return self.viewpoint.translation

    def rays(self) -> FloatArray:
        """Vectors from the sensor to each point."""
        return self.xyz - self.origin

    def ranges(self) -> FloatArray:
        """Range d of each point from the sensor: √((x² + y²) + z²) of its ray, in that order."""
        x, y, z = self.rays().T
        with np.errstate(invalid="ignore", over="ignore"):
            out: FloatArray = np.sqrt((x * x + y * y) + z * z)
        return out

    def directions(self) -> FloatArray:
        """Unit ray directions from the sensor (zero for points at the sensor)."""
        r = self.rays()
        d = np.sqrt(np.einsum("ij,ij->i", r, r))
        with np.errstate(invalid="ignore", divide="ignore"):
            out = r / d[:, None]
        clean: FloatArray = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
        return clean

    def local_xyz(self) -> FloatArray:
        """Points in the sensor frame (the inverse of the viewpoint applied)."""
        with np.errstate(invalid="ignore", over="ignore"):  # NaN/inf points stay NaN/inf
            local: FloatArray = self.xyz - self.origin
            if self.viewpoint.rotates():
                local = local @ self.viewpoint.rotation_matrix()
        return local

    def select(self, mask: NDArray[np.bool_] | NDArray[np.intp]) -> ScanTuple:
        """The sub-scan of the points a boolean mask or an index array picks."""
        return ScanTuple(
            self.xyz[mask],
            self.intensity[mask],
            self.echo[mask],
            None if self.beam is None else self.beam[mask],
            {k: v[mask] for k, v in self.fields.items()},
            self.viewpoint,
            self.aliases,
        )

    def in_sensor_frame(self) -> ScanTuple:
        """The same scan with its points in the sensor frame (identity viewpoint)."""
        return replace(self, xyz=self.local_xyz(), viewpoint=Pose())

    def transformed(self, pose: Pose) -> ScanTuple:
        """The same scan expressed in another frame: points and viewpoint moved by ``pose``."""
        r = pose.rotation_matrix()
        return replace(
            self, xyz=self.xyz @ r.T + pose.translation, viewpoint=pose.compose(self.viewpoint)
        )
