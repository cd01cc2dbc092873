"""3D scans from the 2D lines of a rotating multi-echo scanner (MultiEchoLaserScan).

A rotating Hokuyo publishes one ``sensor_msgs/MultiEchoLaserScan`` per line (40 per second);
the 3D scan is the lines of half a turn of its mount. The mount's pose comes from one of:

- ``/tf`` (and ``/tf_static``): :class:`TfMount` chains the transforms from the line's frame
  up to a fixed frame (by default the root of that chain), interpolating in time;
- ``/joint_states``: :class:`JointStateMount` turns the joint angle into a pose with a
  :class:`MountGeometry` (default: the simulator's turntable, see below).

Every pulse is placed with the mount pose at its own firing time (line stamp + step ·
``time_increment``): the mount turns about 1° during one line, a few centimetres at 3 m.
:class:`MultiEchoAssembler` cuts the stream of posed lines into scans of ``turn_deg`` of
accumulated mount rotation, so that scan ``k`` holds the lines whose rotation since the
first line lies in ``[k, k + 1) · turn``. The beam id is ``line · steps + step`` (SPEC §1),
the viewpoint the mean laser position of the scan's lines.

Lines and pose data come in the order of the bag (or of a live system): a line whose pose
is not yet known waits (up to ``wait_s`` behind the newest line), so transforms published a
little after a line still place it.

>>> import numpy as np
>>> mount = JointStateMount()
>>> mount.add(0, ["spin"], [0.0]); mount.add(10**9, ["spin"], [np.pi / 2])
>>> float(np.rad2deg(mount.angles(np.array([5 * 10**8]))[0][0]))
45.0
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reflectfilter.errors import ConfigError
from reflectfilter.io.ros import MultiEchoLine
from reflectfilter.scan import Pose, ScanTuple

__all__ = [
    "HOKUYO_ON_TURNTABLE",
    "AssembledScan",
    "JointStateMount",
    "MountGeometry",
    "MultiEchoAssembler",
    "PoseSource",
    "TfMount",
]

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


# --- the assembler ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AssembledScan:
    """One 3D scan cut from the line stream."""

    index: int
    scan: ScanTuple
    frame_id: str
    stamp_ns: int  # stamp of its first line
    end_ns: int  # stamp of its last line
    lines: int
    turn_deg: float  # mount rotation covered by its lines


@dataclass
class _Part:
    xyz: FloatArray
    intensity: NDArray[np.float32]
    echo: NDArray[np.uint8]
    step: NDArray[np.int64]
    t_ns: NDArray[np.int64]
    origin: FloatArray
    steps: int
    stamp: int


class MultiEchoAssembler:
    """Turn MultiEchoLaserScan lines and mount poses into 3D scans of ``turn_deg`` each.

    Feed lines with :meth:`add_line` and pose data to ``mount`` directly (``mount.add``)
    followed by :meth:`poll`; each returns the scans completed so far. :meth:`flush` at the
    end of the stream returns the last one if it covers ``min_fraction`` of a turn.
    Lines that cannot be posed are dropped and described in :attr:`problems`.
    """

    def __init__(
        self,
        mount: PoseSource,
        *,
        turn_deg: float = 180.0,
        per_beam_time: bool = True,
        wait_s: float = 1.0,
        max_lines: int = 4000,
        min_fraction: float = 0.5,
    ) -> None:
        if not 0.0 < turn_deg <= 3600.0:
            raise ConfigError(f"turn_deg must be in (0, 3600], got {turn_deg}")
        self.mount = mount
        self.turn = np.deg2rad(turn_deg)
        self.per_beam_time = per_beam_time
        self.wait_ns = int(wait_s * 1e9)
        self.max_lines = max_lines
        self.min_fraction = min_fraction
        self.problems: list[tuple[int, str]] = []
        self._pending: deque[MultiEchoLine] = deque()
        self._parts: list[_Part] = []
        self._first_angle = 0.0
        self._angle = 0.0  # accumulated mount rotation since the very first line
        self._last_rot: FloatArray | None = None
        self._scan_index = 0
        self._emitted = 0
        self._newest = -(2**62)

    def add_line(self, line: MultiEchoLine) -> list[AssembledScan]:
        self._pending.append(line)
        self._newest = max(self._newest, line.stamp_ns)
        return self.poll()

    def poll(self) -> list[AssembledScan]:
        """Place the waiting lines whose poses are now known."""
        return self._drain(final=False)

    def flush(self) -> list[AssembledScan]:
        """End of stream: place what can be placed, return the last (partial) scan."""
        out = self._drain(final=True)
        if self._parts:
            span = self._angle - self._first_angle
            if span + 1e-9 >= self.min_fraction * self.turn:
                out.append(self._emit())
            else:
                self.problems.append(
                    (
                        self._parts[0].stamp,
                        f"last scan dropped: it covers {np.rad2deg(span):.0f}° of the "
                        f"{np.rad2deg(self.turn):.0f}° turn",
                    )
                )
                self._parts = []
        return out

    def _times(self, line: MultiEchoLine) -> NDArray[np.int64]:
        steps = np.arange(line.steps, dtype=np.int64)
        if not self.per_beam_time or not np.isfinite(line.time_increment):
            return np.full(line.steps, line.stamp_ns, np.int64)
        out: NDArray[np.int64] = line.stamp_ns + np.round(steps * line.time_increment * 1e9).astype(
            np.int64
        )
        return out

    def _drain(self, final: bool) -> list[AssembledScan]:
        out: list[AssembledScan] = []
        while self._pending:
            line = self._pending[0]
            times = self._times(line)
            end = int(times.max()) if times.size else line.stamp_ns
            horizon = self.mount.horizon(line.frame_id)
            waited_out = self._newest - line.stamp_ns > self.wait_ns
            if not final and not waited_out and (horizon is None or horizon < end):
                break
            self._pending.popleft()
            if times.size == 0:
                continue
            poses, ok = self.mount.poses(line.frame_id, times)
            if not ok.all():
                self.problems.append(
                    (line.stamp_ns, f"no mount pose for the line in frame '{line.frame_id}'")
                )
                continue
            out.extend(self._place(line, poses, times))
        if self._pending:
            self.mount.trim(self._pending[0].stamp_ns - self.wait_ns)
        else:
            self.mount.trim(self._newest - self.wait_ns)
        return out

    def _place(
        self, line: MultiEchoLine, poses: FloatArray, times: NDArray[np.int64]
    ) -> list[AssembledScan]:
        out: list[AssembledScan] = []
        rot = poses[0, :3, :3]
        if self._last_rot is not None:
            self._angle += _rotation_angle(self._last_rot, rot)
        self._last_rot = rot
        # A small tolerance: the angle accumulated over a turn is a sum of many steps.
        index = int(np.floor(self._angle / self.turn + 1e-6))
        if self._parts and (index != self._scan_index or len(self._parts) >= self.max_lines):
            if len(self._parts) >= self.max_lines and index == self._scan_index:
                self.problems.append(
                    (line.stamp_ns, f"mount turned less than a turn in {self.max_lines} lines")
                )
            out.append(self._emit())
        if not self._parts:
            self._scan_index = index
            self._first_angle = self._angle
        xyz, inten, echo, step = line.points()
        world = np.einsum("nij,nj->ni", poses[step, :3, :3], xyz) + poses[step, :3, 3]
        self._parts.append(
            _Part(
                world,
                inten,
                echo,
                step,
                times[step],
                poses[0, :3, 3].copy(),
                line.steps,
                line.stamp_ns,
            )
        )
        return out

    def _emit(self) -> AssembledScan:
        parts, self._parts = self._parts, []
        steps = max(p.steps for p in parts)
        line_no = np.concatenate([np.full(p.step.size, i, np.int64) for i, p in enumerate(parts)])
        t = np.concatenate([p.t_ns for p in parts])
        start = parts[0].stamp
        scan = ScanTuple(
            np.concatenate([p.xyz for p in parts]).reshape(-1, 3),
            np.concatenate([p.intensity for p in parts]),
            np.concatenate([p.echo for p in parts]),
            line_no * steps + np.concatenate([p.step for p in parts]),
            {"t": ((t - start) * 1e-9).astype(np.float32)},
            Pose(np.mean([p.origin for p in parts], axis=0)),
        )
        result = AssembledScan(
            self._emitted,
            scan,
            self.mount.frame_id or "",
            parts[0].stamp,
            parts[-1].stamp,
            len(parts),
            float(np.rad2deg(self._angle - self._first_angle)),
        )
        self._emitted += 1
        return result
