"""Where the laser of a rotating mount is: poses from ``/tf`` or from ``/joint_states``.

A rotating Hokuyo publishes one ``sensor_msgs/MultiEchoLaserScan`` per line (40 per second);
the mount's pose comes from one of:

- ``/tf`` (and ``/tf_static``): :class:`TfMount` chains the transforms from the line's frame
  up to a fixed frame (by default the root of that chain), interpolating in time;
- ``/joint_states``: :class:`JointStateMount` turns the joint angle into a pose with a
  :class:`MountGeometry` (default: the simulator's turntable, see below).

>>> import numpy as np
>>> mount = JointStateMount()
>>> mount.add(0, ["spin"], [0.0]); mount.add(10**9, ["spin"], [np.pi / 2])
>>> float(np.rad2deg(mount.angles(np.array([5 * 10**8]))[0][0]))
45.0
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reflectfilter.errors import ConfigError
from reflectfilter.scan import Pose

__all__ = ["HOKUYO_ON_TURNTABLE", "JointStateMount", "MountGeometry", "PoseSource", "TfMount"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: The laser frame at joint angle 0 on the simulator's turntable (:mod:`reflectfilter.sim`):
#: the fan lies in a vertical plane, step angle 0 (laser x) points up, laser y is the
#: horizontal direction at azimuth 0; the turntable turns about the base's z axis.
HOKUYO_ON_TURNTABLE = Pose(
    np.zeros(3),
    np.array([0.5, -0.5, -0.5, -0.5]),  # columns (0,0,1), (1,0,0), (0,1,0)
)


# --- small rotation helpers (vectorised) -----------------------------------------------------


def _axis_angle_matrices(axis: FloatArray, angles: FloatArray) -> FloatArray:
    """Rotations about one unit ``axis`` by each angle: ``(n, 3, 3)`` (Rodrigues)."""
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    out: FloatArray = np.eye(3)[None] + s * kx[None] + (1.0 - c) * (kx @ kx)[None]
    return out


def _quat_matrices(q: FloatArray) -> FloatArray:
    """``(n, 3, 3)`` rotations of ``(n, 4)`` unit quaternions (w, x, y, z)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((q.shape[0], 3, 3))
    out[:, 0, 0] = 1 - 2 * (y * y + z * z)
    out[:, 0, 1] = 2 * (x * y - z * w)
    out[:, 0, 2] = 2 * (x * z + y * w)
    out[:, 1, 0] = 2 * (x * y + z * w)
    out[:, 1, 1] = 1 - 2 * (x * x + z * z)
    out[:, 1, 2] = 2 * (y * z - x * w)
    out[:, 2, 0] = 2 * (x * z - y * w)
    out[:, 2, 1] = 2 * (y * z + x * w)
    out[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def _slerp(q0: FloatArray, q1: FloatArray, f: FloatArray) -> FloatArray:
    """Row-wise spherical interpolation of unit quaternions."""
    dot = np.einsum("ij,ij->i", q0, q1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)  # the short way round
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-9
    safe = np.where(small, 1.0, sin)
    w0 = np.where(small, 1.0 - f, np.sin((1.0 - f) * theta) / safe)
    w1 = np.where(small, f, np.sin(f * theta) / safe)
    q = w0[:, None] * q0 + w1[:, None] * q1
    out: FloatArray = q / np.linalg.norm(q, axis=1, keepdims=True)
    return out


def _rotation_angle(a: FloatArray, b: FloatArray) -> float:
    """Angle of the rotation between two orientations; atan2 keeps small angles exact."""
    r = a.T @ b
    v = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return float(np.arctan2(np.linalg.norm(v), 0.5 * (np.trace(r) - 1.0)))


def _matrices(rot: FloatArray, trans: FloatArray) -> FloatArray:
    out = np.zeros((rot.shape[0], 4, 4))
    out[:, :3, :3] = rot
    out[:, :3, 3] = trans
    out[:, 3, 3] = 1.0
    return out


# --- pose sources ----------------------------------------------------------------------------


class PoseSource(Protocol):
    """Where the laser is: poses (laser frame → ``frame_id``) at given times."""

    @property
    def frame_id(self) -> str | None: ...

    def horizon(self, laser_frame: str) -> int | None:
        """Newest time (ns) up to which poses are known, or None when none are."""
        ...

    def poses(self, laser_frame: str, times: NDArray[np.int64]) -> tuple[FloatArray, BoolArray]:
        """``(n, 4, 4)`` poses at ``times`` and which of them could be determined."""
        ...

    def trim(self, before_ns: int) -> None:
        """Forget data older than ``before_ns`` (keeps memory flat on long streams)."""
        ...


@dataclass(frozen=True, slots=True)
class MountGeometry:
    """A rotating mount driven by one joint: the laser's pose at angle φ is
    ``Rot(axis, φ + zero_offset) ∘ base_from_laser`` in the frame ``frame_id``."""

    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    base_from_laser: Pose = HOKUYO_ON_TURNTABLE
    zero_offset_rad: float = 0.0
    frame_id: str = "laser_mount"

    def __post_init__(self) -> None:
        if not np.isfinite(self.axis).all() or np.linalg.norm(self.axis) < 1e-9:
            raise ConfigError(f"mount axis {self.axis} must be a finite non-zero vector")

    def poses(self, angles: FloatArray) -> FloatArray:
        rot = _axis_angle_matrices(np.asarray(self.axis, np.float64), angles + self.zero_offset_rad)
        base = self.base_from_laser.matrix()
        out: FloatArray = _matrices(rot, np.zeros((angles.size, 3))) @ base[None]
        return out


class JointStateMount:
    """Mount poses from ``sensor_msgs/JointState`` angles of one joint (linear in time).

    ``joint`` names it; by default the first joint of the first message is used. Angles
    are unwrapped, so a continuous joint reporting ±π interpolates the short way.
    """

    def __init__(
        self,
        geometry: MountGeometry | None = None,
        joint: str | None = None,
        tolerance_s: float = 0.05,
    ) -> None:
        self.geometry = geometry or MountGeometry()
        self.joint = joint
        self.tolerance_ns = int(tolerance_s * 1e9)
        self._t: list[int] = []
        self._a: list[float] = []

    @property
    def frame_id(self) -> str | None:
        return self.geometry.frame_id

    def add(self, stamp_ns: int, names: Sequence[str], positions: ArrayLike) -> None:
        """One JointState message; messages without the joint are ignored."""
        pos = np.asarray(positions, np.float64).reshape(-1)
        names = list(names)
        if self.joint is None:
            if not names:
                return
            self.joint = names[0]
        if self.joint not in names:
            return
        i = names.index(self.joint)
        if i >= pos.size or not np.isfinite(pos[i]):
            return
        angle = float(pos[i])
        if self._a:
            step = angle - self._a[-1]
            angle = self._a[-1] + float((step + np.pi) % (2 * np.pi) - np.pi)
        if self._t and stamp_ns <= self._t[-1]:
            return  # out of order or repeated: interpolation needs increasing times
        self._t.append(int(stamp_ns))
        self._a.append(angle)

    def horizon(self, laser_frame: str) -> int | None:
        # Not the tolerance: a line waits for data past it rather than being extrapolated.
        return self._t[-1] if self._t else None

    def angles(self, times: NDArray[np.int64]) -> tuple[FloatArray, BoolArray]:
        """Joint angle at each time, and which times lie within the known span (± tolerance)."""
        if not self._t:
            return np.zeros(times.size), np.zeros(times.size, np.bool_)
        t = np.asarray(self._t, np.int64)
        a = np.asarray(self._a, np.float64)
        ok = (times >= t[0] - self.tolerance_ns) & (times <= t[-1] + self.tolerance_ns)
        if t.size == 1:
            return np.full(times.size, a[0]), ok
        # Linear through the bracketing samples, extrapolated past the ends (within the
        # tolerance); relative times keep float64 exact for nanosecond stamps.
        hi = np.clip(np.searchsorted(t, times), 1, t.size - 1)
        lo = hi - 1
        f = (times - t[lo]).astype(np.float64) / np.maximum(t[hi] - t[lo], 1).astype(np.float64)
        return a[lo] + f * (a[hi] - a[lo]), ok

    def poses(self, laser_frame: str, times: NDArray[np.int64]) -> tuple[FloatArray, BoolArray]:
        a, ok = self.angles(times)
        return self.geometry.poses(a), ok

    def trim(self, before_ns: int) -> None:
        # Keep one sample before the cut so that interpolation still brackets it.
        cut = int(np.searchsorted(np.asarray(self._t, np.int64), before_ns)) - 1
        if cut > 64:
            del self._t[:cut]
            del self._a[:cut]


@dataclass
class _Edge:
    parent: str
    static: bool
    t: list[int] = field(default_factory=list)
    trans: list[tuple[float, float, float]] = field(default_factory=list)
    quat: list[tuple[float, float, float, float]] = field(default_factory=list)


class TfMount:
    """Mount poses from ``tf2_msgs/TFMessage`` transforms, as a small TF buffer.

    The pose of the laser frame in ``fixed_frame`` (default: the root of the laser's
    chain, e.g. ``base_link`` or ``odom``) is the product of the chain's transforms, each
    dynamic one interpolated at the pulse time (slerp). Static transforms hold at all times.
    """

    def __init__(self, fixed_frame: str | None = None, tolerance_s: float = 0.05) -> None:
        self.fixed_frame = fixed_frame
        self.tolerance_ns = int(tolerance_s * 1e9)
        self._edges: dict[str, _Edge] = {}
        self._root: str | None = None

    @property
    def frame_id(self) -> str | None:
        return self.fixed_frame or self._root

    def add(
        self,
        stamp_ns: int,
        parent: str,
        child: str,
        translation: Sequence[float],
        rotation_wxyz: Sequence[float],
        static: bool = False,
    ) -> None:
        """One transform (geometry_msgs/TransformStamped) of a /tf or /tf_static message."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        edge = self._edges.get(child)
        if edge is None or edge.parent != parent or edge.static != static:
            edge = self._edges[child] = _Edge(parent, static)
        tr = (float(translation[0]), float(translation[1]), float(translation[2]))
        q = np.asarray(rotation_wxyz, np.float64)
        norm = float(np.linalg.norm(q))
        if not (np.isfinite(q).all() and np.isfinite(tr).all()) or norm < 1e-9:
            return
        q = q / norm
        quat = (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
        if static:
            edge.t, edge.trans, edge.quat = [int(stamp_ns)], [tr], [quat]
            return
        if edge.t and stamp_ns <= edge.t[-1]:
            if stamp_ns == edge.t[-1]:
                edge.trans[-1], edge.quat[-1] = tr, quat
            return
        edge.t.append(int(stamp_ns))
        edge.trans.append(tr)
        edge.quat.append(quat)

    def _chain(self, laser_frame: str) -> list[_Edge] | None:
        """Edges from the fixed frame down to the laser, or None while not connected."""
        frame = laser_frame.lstrip("/")
        # Once found, the root stays the scans' frame even if tf later grows above it.
        fixed = self.fixed_frame or self._root
        target = fixed.lstrip("/") if fixed else None
        chain: list[_Edge] = []
        seen: set[str] = set()
        while frame != target:
            edge = self._edges.get(frame)
            if edge is None:
                if target is None and chain:
                    break  # reached the root of the laser's chain
                return None
            if frame in seen:
                return None  # a loop in the tf data
            seen.add(frame)
            chain.append(edge)
            frame = edge.parent
        if target is None:
            self._root = frame
        return chain[::-1]

    def horizon(self, laser_frame: str) -> int | None:
        chain = self._chain(laser_frame)
        if chain is None:
            return None
        dynamic = [e.t[-1] for e in chain if not e.static and e.t]
        if any(not e.static and not e.t for e in chain):
            return None
        return min(dynamic) if dynamic else 2**62

    def poses(self, laser_frame: str, times: NDArray[np.int64]) -> tuple[FloatArray, BoolArray]:
        n = times.size
        out = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        ok = np.ones(n, np.bool_)
        chain = self._chain(laser_frame)
        if chain is None:
            return out, np.zeros(n, np.bool_)
        for edge in chain:
            t = np.asarray(edge.t, np.int64)
            tr = np.asarray(edge.trans, np.float64)
            q = np.asarray(edge.quat, np.float64)
            if edge.static or t.size == 1:
                m = _matrices(_quat_matrices(q[:1]), tr[:1])
                if not edge.static:
                    ok &= np.abs(times - t[0]) <= self.tolerance_ns
                out = out @ m
                continue
            ok &= (times >= t[0] - self.tolerance_ns) & (times <= t[-1] + self.tolerance_ns)
            hi = np.clip(np.searchsorted(t, times), 1, t.size - 1)
            lo = hi - 1
            # Past the ends (within the tolerance) slerp extrapolates the last motion.
            f = (times - t[lo]).astype(np.float64) / np.maximum(t[hi] - t[lo], 1)
            rot = _quat_matrices(_slerp(q[lo], q[hi], f))
            trans = tr[lo] + f[:, None] * (tr[hi] - tr[lo])
            out = out @ _matrices(rot, trans)
        return out, ok

    def trim(self, before_ns: int) -> None:
        for edge in self._edges.values():
            if edge.static or len(edge.t) < 128:
                continue
            cut = int(np.searchsorted(np.asarray(edge.t, np.int64), before_ns)) - 1
            if cut > 64:
                del edge.t[:cut]
                del edge.trans[:cut]
                del edge.quat[:cut]
