"""The node's own reading and writing of ROS 1 serialized PointCloud2 messages: against
bytes packed by hand from the message definition, and against genpy's own serializer."""

from __future__ import annotations

import io
import struct
from typing import Any

import numpy as np
import pytest

from reflectfilter.errors import ScanFormatError
from reflectfilter.io.ros import CloudData, CloudField
from reflectfilter.node.convert import cloud_scan, wire_cloud, wire_cloud_parts


def _string(text: str) -> bytes:
    return struct.pack("<I", len(text)) + text.encode()


def _by_hand(points: bytes, seq: int = 9) -> bytes:
    """sensor_msgs/PointCloud2 of two points, x y z float32 then echo uint8 (16 bytes a
    point), packed field by field as the message definition orders them."""
    out = struct.pack("<3I", seq, 12, 345) + _string("lidar")  # Header: seq, stamp, frame
    out += struct.pack("<2I", 1, 2)  # height, width
    out += struct.pack("<I", 4)  # four PointFields: name, offset, datatype, count
    for name, offset, datatype in (("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("echo", 12, 2)):
        out += _string(name) + struct.pack("<IBI", offset, datatype, 1)
    out += struct.pack("<BII", 0, 16, 32)  # is_bigendian, point_step, row_step
    out += struct.pack("<I", len(points)) + points  # uint8[] data
    return out + b"\x01"  # is_dense


POINTS = struct.pack("<3fB3x", 1.0, 2.0, 3.0, 1) + struct.pack("<3fB3x", 4.0, 5.0, 6.0, 2)


def test_a_cloud_packed_by_hand_is_read_with_its_header_and_points() -> None:
    header, view = wire_cloud(_by_hand(POINTS))
    assert (header.seq, header.stamp_ns, header.frame_id) == (9, 12 * 10**9 + 345, "lidar")
    assert [f.name for f in view.fields] == ["x", "y", "z", "echo"]
    assert (view.height, view.width, view.point_step, view.row_step) == (1, 2, 16, 32)
    assert view.data.tobytes() == POINTS
    scan, layout = cloud_scan(view)
    assert scan.xyz.tolist() == [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    assert scan.echo.tolist() == [1, 2] and layout is None


def test_the_points_are_a_view_of_the_received_bytes() -> None:
    raw = bytearray(_by_hand(POINTS))
    _, view = wire_cloud(raw)  # type: ignore[arg-type]
    raw[-2] = 0xAB  # the last point's last pad byte, in the received buffer
    assert view.data[-1] == 0xAB


@pytest.mark.parametrize("cut", [3, 20, 60, len(_by_hand(POINTS)) - 10])
def test_a_cut_message_is_one_error_naming_its_size(cut: int) -> None:
    raw = _by_hand(POINTS)[:cut]
    with pytest.raises(ScanFormatError, match=f"PointCloud2 message of {cut} bytes is cut short"):
        wire_cloud(raw)


def _cloud() -> CloudData:
    data = np.frombuffer(POINTS, np.uint8)
    fields = (CloudField("x", 0, 7), CloudField("y", 4, 7), CloudField("z", 8, 7))
    return CloudData(fields + (CloudField("echo", 12, 2),), 16, 1, 2, data.copy())


def test_written_parts_are_the_message_packed_by_hand() -> None:
    parts = wire_cloud_parts(9, 12 * 10**9 + 345, "lidar", _cloud())
    written = b"".join(bytes(p) for p in parts)
    assert written == _by_hand(POINTS)[:-1] + b"\x00"  # CloudData says not dense


def test_written_and_read_as_genpy_writes_and_reads(ros_msgs: Any) -> None:
    import rospy
    from sensor_msgs.msg import PointCloud2, PointField
    from std_msgs.msg import Header

    cloud = _cloud()
    msg = PointCloud2(
        header=Header(seq=3, stamp=rospy.Time(7, 8), frame_id="hesai"),
        height=1,
        width=2,
        fields=[PointField(f.name, f.offset, f.datatype, f.count) for f in cloud.fields],
        is_bigendian=False,
        point_step=16,
        row_step=32,
        data=POINTS,
        is_dense=False,
    )
    buff = io.BytesIO()
    msg.serialize(buff)
    ours = io.BytesIO()
    for part in wire_cloud_parts(3, 7 * 10**9 + 8, "hesai", cloud):
        ours.write(part)
    assert ours.getvalue() == buff.getvalue()
    back = PointCloud2().deserialize(ours.getvalue())
    assert (back.header.seq, back.header.frame_id, back.data) == (3, "hesai", POINTS)
    header, view = wire_cloud(buff.getvalue())
    assert (header.seq, header.stamp_ns, header.frame_id) == (3, 7 * 10**9 + 8, "hesai")
    assert view.data.tobytes() == POINTS


def test_wire_message_publishes_its_parts_as_rospy_serializes(ros_msgs: Any) -> None:
    from rospy.msg import serialize_message

    from reflectfilter.node.messages import ros_modules, wire_msg

    parts = wire_cloud_parts(0, 5, "f", _cloud())
    buff = io.BytesIO()
    serialize_message(buff, 41, wire_msg(ros_modules(), parts))
    body = b"".join(bytes(p) for p in parts)
    assert buff.getvalue() == struct.pack("<I", len(body)) + body  # length, then the bytes
