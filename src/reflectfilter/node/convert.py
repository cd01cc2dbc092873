"""Messages of a live ROS graph ↔ scans, for any ROS client library.

The decoding itself is :mod:`reflectfilter.io.ros` (the bag reader's): this module only
turns what a client library hands over into the raw inputs those decoders read. A rospy
``PointCloud2`` carries its point bytes as ``bytes`` and its stamp as ``secs``/``nsecs``;
rclpy carries an ``array`` and ``sec``/``nanosec``; both become a :class:`CloudView`.

>>> import numpy as np
>>> from types import SimpleNamespace as NS
>>> from reflectfilter.io.ros import encode_cloud
>>> from reflectfilter.scan import ScanTuple
>>> parts = encode_cloud(ScanTuple.from_arrays([[1.0, 2, 3]], intensity=[4], echo=[2], beam=[0]))
>>> msg = NS(height=1, width=1, fields=parts.fields, is_bigendian=False,
...          point_step=parts.point_step, row_step=parts.row_step, data=parts.data.tobytes(),
...          header=NS(stamp=NS(secs=5, nsecs=7), frame_id="laser"))
>>> scan, layout = cloud_scan(msg)
>>> scan.xyz.tolist(), scan.echo.tolist(), layout, stamp_ns(msg.header)
([[1.0, 2.0, 3.0]], [2], None, 5000000007)
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.errors import ScanFormatError
from reflectfilter.io.bag.info import POINTCLOUD2, TopicSummary
from reflectfilter.io.markers import object_markers
from reflectfilter.io.ros import (
    KEPT_LABELS,
    POINT_FIELD_DTYPES,
    CloudData,
    CloudField,
    cloud_to_scan,
    dual_clouds_to_scan,
    encode_cloud,
    valid_cloud_scan,
)
from reflectfilter.prefilter.objects import DetectedObject
from reflectfilter.prefilter.pipeline import OUTPUT_FIELDS
from reflectfilter.scan import ScanTuple

__all__ = [
    "CloudView",
    "MarkerSpec",
    "WireHeader",
    "cloud_scan",
    "cloud_view",
    "dual_scan",
    "labelled_cloud",
    "marker_specs",
    "msg_type_name",
    "stamp_ns",
    "topic_summaries",
    "valid_cloud",
    "wire_cloud",
    "wire_cloud_parts",
]

_NS = 1_000_000_000
_DATATYPE = {np.dtype(v).str[1:]: k for k, v in POINT_FIELD_DTYPES.items()}
#: visualization_msgs/Marker types and actions used here.
LINE_STRIP, TRIANGLE_LIST, ADD, DELETEALL = 4, 11, 0, 3


def stamp_ns(header: Any) -> int:
    """Nanoseconds of a std_msgs/Header stamp: ROS 1 (``secs``, ``nsecs``) or ROS 2
    (``sec``, ``nanosec``)."""
    stamp = header.stamp
    if hasattr(stamp, "secs"):
        return int(stamp.secs) * _NS + int(stamp.nsecs)
    return int(stamp.sec) * _NS + int(stamp.nanosec)


@dataclass(frozen=True, slots=True)
class CloudView:
    """The parts of a received PointCloud2 that :func:`reflectfilter.io.ros.cloud_arrays`
    reads, with the point bytes as a numpy view (no copy)."""

    height: int
    width: int
    fields: Sequence[Any]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: NDArray[np.uint8]


def cloud_view(msg: Any) -> CloudView:
    """A PointCloud2 of any client library as a :class:`CloudView`."""
    data = msg.data
    if isinstance(data, np.ndarray):
        buf = data.reshape(-1).view(np.uint8)
    else:  # bytes (rospy), array.array or memoryview (rclpy)
        buf = np.frombuffer(data, np.uint8)
    return CloudView(
        int(msg.height),
        int(msg.width),
        list(msg.fields),
        bool(msg.is_bigendian),
        int(msg.point_step),
        int(msg.row_step),
        buf,
    )


@dataclass(frozen=True, slots=True)
class WireHeader:
    """A std_msgs/Header read from the wire (the ``seq`` and ``stamp_ns`` the node uses)."""

    seq: int
    stamp_ns: int
    frame_id: str


_U32, _FIELD_TAIL, _U8 = struct.Struct("<I"), struct.Struct("<IBI"), struct.Struct("<B")
_HEAD, _SIZE = struct.Struct("<3I"), struct.Struct("<2I")
_STEPS = struct.Struct("<B2I")


def wire_cloud(buff: bytes) -> tuple[WireHeader, CloudView]:
    """A ROS 1 sensor_msgs/PointCloud2 as serialized (what rospy hands an ``AnyMsg``
    subscriber): its header and a :class:`CloudView` whose points are a view of ``buff``.

    Reading the bytes here spares rospy's own decoding and its copy of the points.
    """
    try:
        seq, secs, nsecs = _HEAD.unpack_from(buff, 0)
        (n,) = _U32.unpack_from(buff, 12)
        at = 16 + n
        frame_id = bytes(buff[16:at]).decode("utf-8", "replace")
        height, width = _SIZE.unpack_from(buff, at)
        (nfields,) = _U32.unpack_from(buff, at + 8)
        at += 12
        fields = []
        for _ in range(nfields):  # a handful of fields, not points
            (n,) = _U32.unpack_from(buff, at)
            name = bytes(buff[at + 4 : at + 4 + n]).decode("utf-8", "replace")
            offset, datatype, count = _FIELD_TAIL.unpack_from(buff, at + 4 + n)
            fields.append(CloudField(name, offset, datatype, count))
            at += 4 + n + _FIELD_TAIL.size
        bigendian, point_step, row_step = _STEPS.unpack_from(buff, at)
        (size,) = _U32.unpack_from(buff, at + _STEPS.size)
        at += _STEPS.size + 4
    except struct.error:
        raise ScanFormatError(
            f"PointCloud2 message of {len(buff)} bytes is cut short in its header or fields"
        ) from None
    if at + size > len(buff):
        raise ScanFormatError(
            f"PointCloud2 message of {len(buff)} bytes is cut short: its points need "
            f"{size} bytes from byte {at}"
        )
    data = np.frombuffer(buff, np.uint8, count=size, offset=at)
    header = WireHeader(seq, secs * _NS + nsecs, frame_id)
    return header, CloudView(height, width, fields, bool(bigendian), point_step, row_step, data)


def _wire_string(text: str) -> bytes:
    raw = text.encode("utf-8")
    return _U32.pack(len(raw)) + raw


def wire_cloud_parts(seq: int, stamp_ns: int, frame_id: str, cloud: CloudData) -> list[Any]:
    """A cloud serialized as a ROS 1 sensor_msgs/PointCloud2 (little endian), as buffers to
    write one after the other: the header and fields, the points (a view, not a copy), the
    last byte. Publishing these spares building the message object and its copy of points."""
    data = np.ascontiguousarray(cloud.data).reshape(-1).view(np.uint8)
    head = [
        _HEAD.pack(seq & 0xFFFFFFFF, stamp_ns // _NS, stamp_ns % _NS),
        _wire_string(frame_id),
        _SIZE.pack(cloud.height, cloud.width),
        _U32.pack(len(cloud.fields)),
    ]
    for f in cloud.fields:
        head += [_wire_string(f.name), _FIELD_TAIL.pack(f.offset, f.datatype, f.count)]
    head += [_STEPS.pack(0, cloud.point_step, cloud.row_step), _U32.pack(data.size)]
    return [b"".join(head), data.data, _U8.pack(int(cloud.is_dense))]


def _layout(msg: Any) -> tuple[int, int] | None:
    return (int(msg.height), int(msg.width)) if int(msg.height) > 1 else None


def cloud_scan(msg: Any) -> tuple[ScanTuple, tuple[int, int] | None]:
    """The scan of one PointCloud2 holding all echoes (a message or its :class:`CloudView`),
    and its (height, width) when it is organised (so the labelled cloud keeps the layout)."""
    view = msg if isinstance(msg, CloudView) else cloud_view(msg)
    return cloud_to_scan(view), _layout(view)


def dual_scan(first: Any, second: Any) -> ScanTuple:
    """The scan of the two organised clouds of a dual-return lidar (first, second return)."""
    return dual_clouds_to_scan(cloud_view(first), cloud_view(second))


def _rows(source: CloudView | None, n: int) -> NDArray[np.uint8] | None:
    """The input's points as an (n, point_step) byte view, when its rows are not padded and
    its byte order is the machine's (else the cloud is encoded from the scan)."""
    if (
        source is None
        or source.is_bigendian
        or source.height * source.width != n
        or source.row_step != source.width * source.point_step
        or source.data.size < n * source.point_step
    ):
        return None
    return source.data[: n * source.point_step].reshape(n, source.point_step)


def labelled_cloud(
    labelled: ScanTuple, layout: tuple[int, int] | None = None, source: CloudView | None = None
) -> CloudData:
    """``~labelled``: every point with ``label`` and ``rx ry rz``, in input order.

    With the received cloud as ``source``, its point bytes are copied as they are and the
    four columns appended behind them (an input field of one of those names is renamed
    ``<name>_input``, as in a labelled file); otherwise the scan is encoded field by field.
    """
    rows = _rows(source, len(labelled))
    names = {str(f.name) for f in source.fields} if source is not None else set()
    if rows is None or source is None or any(f"{k}_input" in names for k in OUTPUT_FIELDS):
        return encode_cloud(labelled, layout)
    extra = [(k, np.asarray(labelled.fields[k])) for k in OUTPUT_FIELDS]
    offsets, at = [], source.point_step
    for _, v in extra:
        size = v.dtype.itemsize
        at = -(-at // size) * size  # aligned to its size, as encode_cloud's fields
        offsets.append(at)
        at += size
    step = -(-at // 4) * 4
    dtype = np.dtype(
        {
            "names": ["input", *(k for k, _ in extra)],
            "formats": [(np.uint8, (source.point_step,)), *(v.dtype for _, v in extra)],
            "offsets": [0, *offsets],
            "itemsize": step,
        }
    )
    records = np.zeros(len(labelled), dtype)
    records["input"] = rows
    for k, v in extra:
        records[k] = v
    fields = [
        CloudField(
            f"{f.name}_input" if f.name in OUTPUT_FIELDS else str(f.name),
            int(f.offset),
            int(f.datatype),
            int(f.count),
        )
        for f in source.fields
    ]
    fields += [
        CloudField(k, off, _DATATYPE[v.dtype.str[1:]])
        for (k, v), off in zip(extra, offsets, strict=True)
    ]
    height, width = (source.height, source.width)
    return CloudData(tuple(fields), step, height, width, records.view(np.uint8).reshape(-1))


def valid_cloud(labelled: ScanTuple, source: CloudView | None = None) -> CloudData:
    """``~valid``: the points a map keeps, with the input's fields (with ``source``, the
    received cloud's own point bytes of those points, in one row)."""
    rows = _rows(source, len(labelled))
    if rows is None or source is None:
        return encode_cloud(valid_cloud_scan(labelled))
    kept = np.isin(np.asarray(labelled.fields["label"]), np.asarray(KEPT_LABELS, np.uint8))
    data = rows[kept].reshape(-1)
    fields = tuple(
        CloudField(str(f.name), int(f.offset), int(f.datatype), int(f.count)) for f in source.fields
    )
    return CloudData(fields, source.point_step, 1, int(kept.sum()), data)


@dataclass(frozen=True, slots=True)
class MarkerSpec:
    """One visualization_msgs/Marker, as plain values."""

    id: int
    type: int
    action: int
    points: NDArray[np.float64]  # (n, 3)
    color: tuple[float, float, float, float]
    scale: float
    text: str


def marker_specs(objects: Iterable[DetectedObject]) -> list[MarkerSpec]:
    """``~objects``: a DELETEALL (the previous scan's objects go), then per found object a
    2 cm outline (LINE_STRIP) and a translucent fill (TRIANGLE_LIST), as the bag writer's."""
    out = [MarkerSpec(0, 0, DELETEALL, np.zeros((0, 3)), (0.0, 0.0, 0.0, 0.0), 1.0, "")]
    for m in object_markers(objects):
        r, g, b, a = m.color
        out.append(MarkerSpec(2 * m.id, LINE_STRIP, ADD, m.outline(), (r, g, b, a), 0.02, m.text))
        out.append(
            MarkerSpec(
                2 * m.id + 1, TRIANGLE_LIST, ADD, m.triangles(), (r, g, b, 0.35 * a), 1.0, m.text
            )
        )
    return out


def msg_type_name(ros_type: str) -> str:
    """A ROS 1 type name (``sensor_msgs/PointCloud2``) in the bag reader's spelling
    (``sensor_msgs/msg/PointCloud2``)."""
    pkg, _, name = ros_type.partition("/")
    if not name or name.startswith("msg/"):
        return ros_type
    return f"{pkg}/msg/{name}"


def topic_summaries(
    published: Iterable[tuple[str, str]], samples: Mapping[str, Any]
) -> list[TopicSummary]:
    """The bag reader's topic summaries of a live graph, for
    :func:`reflectfilter.io.bag.guess_source`: the master's ``(topic, type)`` list, and one
    received message per PointCloud2 topic (its fields and size decide the guess)."""
    out: list[TopicSummary] = []
    for name, ros_type in sorted(published):
        msgtype = msg_type_name(ros_type)
        sample = samples.get(name)
        if msgtype == POINTCLOUD2 and sample is not None:
            out.append(
                TopicSummary(
                    name,
                    msgtype,
                    1,
                    tuple(str(f.name) for f in sample.fields),
                    (int(sample.height), int(sample.width)),
                    str(sample.header.frame_id),
                )
            )
        else:
            out.append(TopicSummary(name, msgtype, 1))
    return out
