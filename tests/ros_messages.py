"""PointCloud2 messages as the node tests publish them (rospy imported on use)."""

from __future__ import annotations

from typing import Any

from reflectfilter.io.ros import CloudData, as_published
from reflectfilter.scan import ScanTuple


def as_sent(scan: ScanTuple) -> ScanTuple:
    """The scan a PointCloud2 of float32 positions and intensities carries."""
    return as_published(scan)


def to_msg(parts: CloudData, stamp: int, frame: str) -> Any:
    import rospy
    from sensor_msgs.msg import PointCloud2, PointField
    from std_msgs.msg import Header

    return PointCloud2(
        header=Header(stamp=rospy.Time(stamp // 10**9, stamp % 10**9), frame_id=frame),
        height=parts.height,
        width=parts.width,
        fields=[PointField(f.name, f.offset, f.datatype, f.count) for f in parts.fields],
        is_bigendian=False,
        point_step=parts.point_step,
        row_step=parts.row_step,
        data=parts.data.tobytes(),
        is_dense=False,
    )
