"""Synthetic multi-echo scans and bags built with rosbags, for the bag/LAS/source tests.

The scene: a rotating scanner at the origin in a box room, a free-standing mirror 2.5 m
away on +y. Beams that hit the mirror return a weak first echo on it and a second echo
from the room wall the reflected ray reaches, measured along the original ray (a phantom).
The mount turns a half turn about z in 120 lines of 25 ms (10 rpm), 221 steps of 0.5° per
line from 20° to 130° off the up axis; each step is fired ``TIME_INC`` after the previous.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from reflectfilter.scan import ScanTuple

NS = 1_000_000_000
LINES, STEPS = 120, 221
ALPHA0, STEP_DEG = 20.0, 0.5
LINE_PERIOD = 0.025
OMEGA = np.deg2rad(60.0)  # 10 rpm in rad/s
TIME_INC = LINE_PERIOD * STEP_DEG / 360.0
ROOM_LO, ROOM_HI = np.array([-4.0, -3.0, -1.0]), np.array([4.0, 5.0, 2.5])
MIRROR_Y, MIRROR_X, MIRROR_Z = 2.5, (-0.6, 0.6), (-0.3, 0.6)
START_NS = 1_700_000_000 * NS


def _room_hit(origin: NDArray[np.float64], d: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance along each ray from inside the box room to its walls."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hi = (ROOM_HI - origin) / d
        t_lo = (ROOM_LO - origin) / d
    t = np.where(d > 0, t_hi, np.where(d < 0, t_lo, np.inf))
    out: NDArray[np.float64] = t.min(axis=1)
    return out


def cast(dirs: NDArray[np.float64], rng: np.random.Generator) -> tuple[NDArray[Any], ...]:
    """Echo ranges and intensities (n, 2) of unit rays from the origin; NaN: no echo."""
    n = dirs.shape[0]
    r = np.full((n, 2), np.nan)
    inten = np.full((n, 2), np.nan)
    wall = _room_hit(np.zeros(3), dirs)
    with np.errstate(divide="ignore", invalid="ignore"):
        tm = MIRROR_Y / dirs[:, 1]
    hit = np.zeros(n, bool)
    ok = (dirs[:, 1] > 0) & (tm < wall)
    pm = dirs * np.where(ok, tm, 0)[:, None]
    hit = ok & (pm[:, 0] > MIRROR_X[0]) & (pm[:, 0] < MIRROR_X[1])
    hit &= (pm[:, 2] > MIRROR_Z[0]) & (pm[:, 2] < MIRROR_Z[1])
    r[:, 0] = np.where(hit, tm, wall)
    inten[:, 0] = np.where(hit, 6000.0, 5270.0 / wall**2 + 2020.0)
    refl = dirs.copy()
    refl[:, 1] = -refl[:, 1]  # mirror normal is y
    s = _room_hit(pm[hit], refl[hit])
    r[hit, 1] = tm[hit] + s
    # Mirrored intensities vary with what the reflected ray meets (Fig. 6 of the paper).
    inten[hit, 1] = (5270.0 / (tm[hit] + s) ** 2 + 1800.0) * rng.uniform(0.3, 1.7, hit.sum())
    r += rng.normal(0.0, 0.003, r.shape)
    r = np.round(r, 3)  # integer mm, as the device reports
    inten = np.round(inten)
    return r, inten


@dataclass
class Sweep:
    """One half turn: per line and step the time, mount angle, echoes; and the 3D scan."""

    times_ns: NDArray[np.int64]  # (lines, steps)
    phi: NDArray[np.float64]  # (lines, steps)
    ranges: NDArray[np.float64]  # (lines, steps, 2)
    intensities: NDArray[np.float64]
    start_ns: int

    @property
    def alpha(self) -> NDArray[np.float64]:
        out: NDArray[np.float64] = np.deg2rad(ALPHA0 + STEP_DEG * np.arange(STEPS))
        return out

    def scan(self) -> ScanTuple:
        """The 3D scan these lines were cut from (beam = line * steps + step)."""
        a = np.broadcast_to(self.alpha[None, :], self.phi.shape)
        d = _directions(a, self.phi).reshape(-1, 3)
        r = self.ranges.reshape(-1, 2)
        inten = self.intensities.reshape(-1, 2)
        beam, echo = np.nonzero(np.isfinite(r))
        xyz = d[beam] * r[beam, echo][:, None]
        t = (self.times_ns.reshape(-1)[beam] - self.start_ns) * 1e-9
        return ScanTuple.from_arrays(
            xyz,
            intensity=inten[beam, echo],
            echo=echo + 1,
            beam=beam,
            fields={"t": t.astype(np.float32)},
        )


def _directions(alpha: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.float64]:
    h = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
    up = np.array([0.0, 0.0, 1.0])
    out: NDArray[np.float64] = np.sin(alpha)[..., None] * h + np.cos(alpha)[..., None] * up
    return out


def make_sweep(index: int = 0, seed: int = 0, lines: int = LINES) -> Sweep:
    """The ``index``-th half turn of a continuously turning mount."""
    k = np.arange(lines) + index * LINES
    t = k[:, None] * LINE_PERIOD + np.arange(STEPS)[None, :] * TIME_INC
    phi = OMEGA * t
    a = np.broadcast_to(np.deg2rad(ALPHA0 + STEP_DEG * np.arange(STEPS))[None, :], phi.shape)
    d = _directions(a, phi).reshape(-1, 3)
    r, inten = cast(d, np.random.default_rng(seed + index))
    times = START_NS + np.round(t * NS).astype(np.int64)
    return Sweep(
        times, phi, r.reshape(lines, STEPS, 2), inten.reshape(lines, STEPS, 2), int(times[0, 0])
    )


@pytest.fixture(scope="session")
def sweeps() -> list[Sweep]:
    return [make_sweep(i) for i in range(3)]


@pytest.fixture(scope="session")
def kit() -> ModuleType:
    """This module, for its helpers (test files cannot import a conftest by name)."""
    return sys.modules[__name__]


# --- bags ------------------------------------------------------------------------------------


def store_for(fmt: str) -> Any:
    # rosbags is imported here, not at the top, so the other io tests run without it.
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if fmt == "ros1" else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.fielddefs:
        ts.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return ts


class BagMaker:
    """Writes a bag of one format with rosbags: ``add(topic, msgtype)``, ``write(...)``."""

    def __init__(self, path: Path, fmt: str) -> None:
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        self.fmt, self.ts = fmt, store_for(fmt)
        if fmt == "ros1":
            self.writer: Any = Writer1(path)
        else:
            plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer2(path, version=9, storage_plugin=plugin)
        self.conns: dict[str, Any] = {}
        self.seq = 0

    def __enter__(self) -> BagMaker:
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def add(self, topic: str, msgtype: str) -> None:
        self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.ts)

    def raw(self, topic: str, t: int, data: bytes) -> None:
        self.writer.write(self.conns[topic], t, data)

    def serialize(self, msg: Any) -> bytes:
        if self.fmt == "ros1":
            return bytes(self.ts.serialize_ros1(msg, msg.__msgtype__))
        return bytes(self.ts.serialize_cdr(msg, msg.__msgtype__))

    def write(self, topic: str, t: int, msg: Any) -> bytes:
        data = self.serialize(msg)
        self.raw(topic, t, data)
        return data

    def header(self, stamp: int, frame: str) -> Any:
        T = self.ts.types
        time = T["builtin_interfaces/msg/Time"](sec=stamp // NS, nanosec=stamp % NS)
        self.seq += 1
        if self.fmt == "ros1":
            return T["std_msgs/msg/Header"](seq=self.seq, stamp=time, frame_id=frame)
        return T["std_msgs/msg/Header"](stamp=time, frame_id=frame)

    def string(self, text: str) -> Any:
        return self.ts.types["std_msgs/msg/String"](data=text)

    def cloud(self, stamp: int, scan: ScanTuple, frame: str = "laser") -> Any:
        """A PointCloud2 laid out unlike the library's: padded 32-byte points, echo named
        'return', a ring field, intensity last."""
        T = self.ts.types
        dtype = np.dtype(
            {
                "names": ["x", "y", "z", "return", "beam", "ring", "intensity"],
                "formats": ["<f4", "<f4", "<f4", "u1", "<i4", "<u2", "<f4"],
                "offsets": [0, 4, 8, 12, 16, 20, 24],
                "itemsize": 32,
            }
        )
        rec = np.zeros(len(scan), dtype)
        rec["x"], rec["y"], rec["z"] = scan.xyz.T
        rec["return"] = scan.echo
        rec["beam"] = scan.beam
        rec["ring"] = 0 if scan.beam is None else scan.beam // STEPS
        rec["intensity"] = scan.intensity
        PF = T["sensor_msgs/msg/PointField"]
        fields = [
            PF(name="x", offset=0, datatype=7, count=1),
            PF(name="y", offset=4, datatype=7, count=1),
            PF(name="z", offset=8, datatype=7, count=1),
            PF(name="return", offset=12, datatype=2, count=1),
            PF(name="beam", offset=16, datatype=5, count=1),
            PF(name="ring", offset=20, datatype=4, count=1),
            PF(name="intensity", offset=24, datatype=7, count=1),
        ]
        return T["sensor_msgs/msg/PointCloud2"](
            header=self.header(stamp, frame),
            height=1,
            width=len(scan),
            fields=fields,
            is_bigendian=False,
            point_step=32,
            row_step=32 * len(scan),
            data=np.frombuffer(rec.tobytes(), np.uint8),
            is_dense=False,
        )

    def multi_echo(self, stamp: int, ranges: NDArray[Any], inten: NDArray[Any]) -> Any:
        T = self.ts.types
        LE = T["sensor_msgs/msg/LaserEcho"]

        def echoes(row: NDArray[Any]) -> Any:
            return LE(echoes=row[np.isfinite(row)].astype(np.float32))

        return T["sensor_msgs/msg/MultiEchoLaserScan"](
            header=self.header(stamp, "laser"),
            angle_min=float(np.deg2rad(ALPHA0)),
            angle_max=float(np.deg2rad(ALPHA0 + STEP_DEG * (STEPS - 1))),
            angle_increment=float(np.deg2rad(STEP_DEG)),
            time_increment=TIME_INC,
            scan_time=LINE_PERIOD,
            range_min=0.1,
            range_max=30.0,
            ranges=[echoes(row) for row in ranges],
            intensities=[echoes(row) for row in inten],
        )

    def joint_state(self, stamp: int, angle: float) -> Any:
        T = self.ts.types
        return T["sensor_msgs/msg/JointState"](
            header=self.header(stamp, ""),
            name=["laser_spin"],
            position=np.array([angle]),
            velocity=np.array([OMEGA]),
            effort=np.zeros(1),
        )

    def tf(
        self, stamp: int, parent: str, child: str, quat_wxyz: Any, trans: Any = (0, 0, 0)
    ) -> Any:
        T = self.ts.types
        g = "geometry_msgs/msg/"
        tr = T[g + "TransformStamped"](
            header=self.header(stamp, parent),
            child_frame_id=child,
            transform=T[g + "Transform"](
                translation=T[g + "Vector3"](x=trans[0], y=trans[1], z=trans[2]),
                rotation=T[g + "Quaternion"](
                    x=quat_wxyz[1], y=quat_wxyz[2], z=quat_wxyz[3], w=quat_wxyz[0]
                ),
            ),
        )
        return T["tf2_msgs/msg/TFMessage"](transforms=[tr])


FORMATS = ("ros1", "sqlite3", "mcap")


def bag_path(tmp: Path, fmt: str, name: str = "in") -> Path:
    return tmp / (f"{name}.bag" if fmt == "ros1" else name)
