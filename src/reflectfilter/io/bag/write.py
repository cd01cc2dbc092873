"""Writing bags: new bags that appear whole at the end or not at all, and the messages of a
scan's results (the labelled and the valid cloud, the objects as markers).

Per scan, ``<prefix>/labelled`` (PointCloud2 with ``label`` and ``rx ry rz``),
``<prefix>/valid`` (the points a map keeps: labels valid and behind_glass) and
``<prefix>/objects`` (visualization_msgs/MarkerArray: one outline and one translucent fill
per found object, after a DELETEALL), stamped and framed as the scan.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from reflectfilter.errors import ConfigError, OutputError
from reflectfilter.io.bag.info import (
    _NS,
    MARKERARRAY,
    POINTCLOUD2,
    BagFormat,
    _default_store,
    _rosbags,
)
from reflectfilter.io.bag.read import BagScan, Problem
from reflectfilter.io.markers import object_markers
from reflectfilter.io.ros import encode_cloud, valid_cloud_scan
from reflectfilter.scan import ScanTuple

if TYPE_CHECKING:
    from reflectfilter.prefilter.objects import DetectedObject

__all__ = ["BagSummary", "bag_writer", "output_format", "write_cloud_bag"]


@contextlib.contextmanager
def _atomic_bag(dst: Path, folder: bool) -> Iterator[Path]:
    """A fresh path where the writer creates the bag; it replaces ``dst`` only at the end.

    The bag is built inside a temporary folder beside ``dst`` under ``dst``'s own name (a
    ROS 2 bag names its storage file after its folder), then renamed into place.
    """
    dst = dst.absolute()
    if dst.exists():
        if folder and not (dst.is_dir() and (dst / "metadata.yaml").is_file()):
            raise OutputError(f"{dst}: exists and is not a ROS 2 bag folder; not replacing it")
        if not folder and dst.is_dir():
            raise OutputError(f"{dst}: is a folder; a ROS 1 bag is a file")
    try:
        tmp = Path(tempfile.mkdtemp(dir=dst.parent, prefix=f".{dst.name}.", suffix=".tmp"))
    except OSError as exc:
        raise OutputError(f"{dst}: cannot write ({exc.strerror or exc})") from None
    try:
        inner = tmp / dst.name
        yield inner
        if folder and dst.exists():
            old = tmp / f"{dst.name}.old"
            os.replace(dst, old)
            os.replace(inner, dst)
        else:
            os.replace(inner, dst)
    except OSError as exc:
        raise OutputError(f"{dst}: cannot write ({exc.strerror or exc})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def bag_writer(dst: Path, fmt: BagFormat, store: Any) -> Iterator[_Writer]:
    """An open writer of a new bag that replaces ``dst`` when the block ends normally; on
    any exception nothing of it is left."""
    rb = _rosbags()
    with _atomic_bag(dst, fmt.is2) as tmp:
        out = _Writer(rb, fmt, tmp, store)
        try:
            out.open()
            yield out
            out.close()
        except BaseException:
            out.abort()
            raise


class _Writer:
    """A rosbags writer with connection bookkeeping: copies keep their metadata."""

    def __init__(self, rb: ModuleType, fmt: BagFormat, path: Path, store: Any) -> None:
        self.rb, self.fmt, self.store = rb, fmt, store
        if fmt.is2:
            plugin = (
                rb.rosbag2.StoragePlugin.MCAP
                if fmt is BagFormat.MCAP
                else rb.rosbag2.StoragePlugin.SQLITE3
            )
            version = getattr(rb.rosbag2.Writer, "VERSION_LATEST", 8)
            self.writer = rb.rosbag2.Writer(path, version=version, storage_plugin=plugin)
        else:
            self.writer = rb.rosbag1.Writer(path)
        self.copies: dict[tuple[Any, ...], Any] = {}

    def open(self) -> None:
        self.writer.open()

    def close(self) -> None:
        self.writer.close()

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            abort = getattr(self.writer, "abort", None)
            if abort is not None:
                abort()

    def copy_of(self, conn: Any, reader_store: Any) -> Any:
        key = (conn.topic, conn.msgtype, conn.msgdef, conn.digest, repr(conn.ext))
        out = self.copies.get(key)
        if out is not None:
            return out
        have_def = conn.msgdef.data and conn.digest and conn.msgdef.format.name != "NONE"
        # The input's own definition and hash go along when it has them; ROS 2 names the
        # hash rihs01, ROS 1 md5sum, and each has connection metadata of its own.
        if self.fmt.is2:
            digest = "rihs01"
            ext = {
                "serialization_format": conn.ext.serialization_format,
                "offered_qos_profiles": conn.ext.offered_qos_profiles,
            }
        else:
            digest = "md5sum"
            ext = {"callerid": conn.ext.callerid, "latching": conn.ext.latching}
        defs: dict[str, Any] = (
            {"msgdef": conn.msgdef.data, digest: conn.digest}
            if have_def
            else {"typestore": reader_store}
        )
        out = self.writer.add_connection(conn.topic, conn.msgtype, **ext, **defs)
        self.copies[key] = out
        return out

    def new(self, topic: str, msgtype: str) -> Any:
        if self.fmt.is2:
            return self.writer.add_connection(topic, msgtype, typestore=self.store)
        return self.writer.add_connection(
            topic, msgtype, typestore=self.store, callerid="/reflectfilter"
        )

    def write(self, conn: Any, t: int, data: bytes | memoryview) -> None:
        self.writer.write(conn, t, data)

    def serialize(self, msg: Any) -> bytes | memoryview:
        out: bytes | memoryview = (
            self.store.serialize_cdr(msg, msg.__msgtype__)
            if self.fmt.is2
            else self.store.serialize_ros1(msg, msg.__msgtype__)
        )
        return out


def _make(store: Any, msgtype: str, **values: Any) -> Any:
    """A message of ``msgtype`` with the given fields and defaults (0, '', empty) for the
    rest, so one code builds the ROS 1 and the ROS 2 variants of a type."""
    nodetype = _rosbags().interfaces.Nodetype
    args: dict[str, Any] = {}
    for name, (kind, desc) in store.fielddefs[msgtype][1]:
        if name in values:
            args[name] = values[name]
        elif kind == nodetype.BASE:
            args[name] = "" if desc[0] == "string" else (False if desc[0] == "bool" else 0)
        elif kind == nodetype.NAME:
            args[name] = _make(store, desc)
        else:
            sub, size = desc
            size = 0 if kind == nodetype.SEQUENCE else size
            if sub[0] == nodetype.BASE and sub[1][0] != "string":
                args[name] = np.zeros(size, "uint8" if sub[1][0] == "char" else sub[1][0])
            elif sub[0] == nodetype.BASE:
                args[name] = [""] * size
            else:
                args[name] = [_make(store, sub[1]) for _ in range(size)]
    return store.types[msgtype](**args)


class _Publisher:
    """Builds and writes the three result messages of one scan."""

    def __init__(self, out: _Writer, prefix: str | None) -> None:
        self.out = out
        self.seq = 0
        self.conns: dict[str, Any] = {}
        if prefix is not None:  # None: a writer of plain clouds (write_cloud_bag)
            base = prefix.rstrip("/")
            self.conns = {
                "labelled": out.new(f"{base}/labelled", POINTCLOUD2),
                "valid": out.new(f"{base}/valid", POINTCLOUD2),
                "objects": out.new(f"{base}/objects", MARKERARRAY),
            }

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        store = self.out.store
        stamp = _make(
            store, "builtin_interfaces/msg/Time", sec=stamp_ns // _NS, nanosec=stamp_ns % _NS
        )
        values: dict[str, Any] = {"stamp": stamp, "frame_id": frame_id}
        if not self.out.fmt.is2:
            values["seq"] = self.seq
        return _make(store, "std_msgs/msg/Header", **values)

    def cloud(self, stamp_ns: int, frame_id: str, scan: ScanTuple) -> bytes | memoryview:
        """One serialized PointCloud2 of a scan."""
        msg = self._cloud(self._header(stamp_ns, frame_id), scan, None)
        self.seq += 1
        return self.out.serialize(msg)

    def _cloud(self, header: Any, scan: ScanTuple, layout: tuple[int, int] | None) -> Any:
        store = self.out.store
        cloud = encode_cloud(scan, layout)
        fields = [
            _make(
                store,
                "sensor_msgs/msg/PointField",
                name=f.name,
                offset=f.offset,
                datatype=f.datatype,
                count=f.count,
            )
            for f in cloud.fields
        ]
        return _make(
            store,
            POINTCLOUD2,
            header=header,
            height=cloud.height,
            width=cloud.width,
            fields=fields,
            is_bigendian=False,
            point_step=cloud.point_step,
            row_step=cloud.row_step,
            data=cloud.data,
            is_dense=cloud.is_dense,
        )

    def _markers(self, header: Any, objects: Sequence[DetectedObject]) -> Any:
        store = self.out.store
        marker = "visualization_msgs/msg/Marker"
        items = [_make(store, marker, header=header, ns="reflectfilter", action=3)]
        identity = _make(
            store,
            "geometry_msgs/msg/Pose",
            orientation=_make(store, "geometry_msgs/msg/Quaternion", w=1.0),
        )
        for m in object_markers(objects):
            r, g, b, a = m.color
            for shape, points, alpha, scale in (
                (4, m.outline(), a, 0.02),  # LINE_STRIP outline, 2 cm wide
                (11, m.triangles(), 0.35 * a, 1.0),  # TRIANGLE_LIST fill
            ):
                pts = [
                    _make(
                        store,
                        "geometry_msgs/msg/Point",
                        x=float(p[0]),
                        y=float(p[1]),
                        z=float(p[2]),
                    )
                    for p in points  # 5 or 6 corners
                ]
                items.append(
                    _make(
                        store,
                        marker,
                        header=header,
                        ns="reflectfilter",
                        id=2 * m.id + (shape == 11),
                        type=shape,
                        action=0,
                        pose=identity,
                        scale=_make(store, "geometry_msgs/msg/Vector3", x=scale, y=scale, z=scale),
                        color=_make(store, "std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=alpha),
                        points=pts,
                        text=m.text,
                    )
                )
        return _make(store, MARKERARRAY, markers=items)

    def publish(
        self, t: int, item: BagScan, labelled: ScanTuple, objects: Sequence[DetectedObject]
    ) -> None:
        header = self._header(item.stamp_ns, item.frame_id)
        out = self.out
        msgs = (
            ("labelled", self._cloud(header, labelled, item.layout)),
            ("valid", self._cloud(header, valid_cloud_scan(labelled), None)),
            ("objects", self._markers(header, objects)),
        )
        for name, msg in msgs:
            out.write(self.conns[name], t, out.serialize(msg))
        self.seq += 1


@dataclass
class BagSummary:
    """What :func:`reflectfilter.stream.filter_bag` did."""

    output: Path
    format: BagFormat
    messages: int = 0
    scans: int = 0
    points: int = 0
    objects: dict[str, int] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def undecodable(self) -> int:
        return sum(p.kind == "decode" for p in self.problems)

    def text(self) -> str:
        objs = ", ".join(f"{n} {k}" for k, n in sorted(self.objects.items())) or "no objects"
        rate = self.scans / self.seconds if self.seconds > 0 else 0.0
        other = len(self.problems) - self.undecodable
        return (
            f"{self.output}: {self.format.value} bag, {self.messages} messages copied, "
            f"{self.scans} scans ({self.points} points, {objs}), "
            f"{self.undecodable} undecodable"
            + (f", {other} other problems" if other else "")
            + f", {self.seconds:.1f} s ({rate:.1f} scans/s)"
        )


def output_format(src: BagFormat, dst: Path, storage: str | None = None) -> BagFormat:
    """The output bag's format: ``.bag`` is ROS 1, else a ROS 2 folder with the input's
    storage (or ``storage``). Converting between ROS 1 and ROS 2 is left to rosbags-convert."""
    if dst.suffix.lower() in (".db3", ".mcap"):
        raise OutputError(f"{dst}: a ROS 2 bag is a folder; give the folder's name")
    if dst.suffix.lower() == ".bag":
        if src.is2 or storage not in (None, "ros1"):
            raise OutputError(
                f"{dst}: the input is a ROS 2 bag; converting it to ROS 1 is not supported "
                "(name the output without .bag, or convert with rosbags-convert)"
            )
        return BagFormat.ROS1
    if not src.is2:
        raise OutputError(
            f"{dst}: the input is a ROS 1 bag, so the output must be a .bag file "
            "(convert with rosbags-convert for ROS 2)"
        )
    if storage is None:
        return src
    try:
        fmt = BagFormat(storage)
    except ValueError:
        raise ConfigError(f"unknown bag storage '{storage}' (sqlite3 or mcap)") from None
    if not fmt.is2:
        raise OutputError(f"{dst}: storage '{storage}' is not a ROS 2 storage")
    return fmt


def write_cloud_bag(
    path: str | os.PathLike[str],
    scans: Sequence[tuple[int, ScanTuple]] | Iterator[tuple[int, ScanTuple]],
    *,
    topic: str = "/points",
    frame_id: str = "laser",
    format: BagFormat | str | None = None,
) -> int:
    """Write scans as PointCloud2 messages (bag time = stamp); returns the message count.

    The format follows the name (``.bag``: ROS 1, else a ROS 2 folder, sqlite3 by default).
    """
    rb = _rosbags()
    dst = Path(path)
    if format is None:
        fmt = BagFormat.ROS1 if dst.suffix.lower() == ".bag" else BagFormat.SQLITE3
    else:
        fmt = BagFormat(format)
    count = 0
    with bag_writer(dst, fmt, _default_store(rb, fmt.is2)) as out:
        pub = _Publisher(out, None)
        conn = out.new(topic, POINTCLOUD2)
        for stamp, scan in scans:
            out.write(conn, stamp, pub.cloud(stamp, frame_id, scan))
            count += 1
    return count
