"""PointCloud2 messages as the node tests publish them (rospy imported on use), and the wait
for a live node to show something."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest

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


def wait_for(
    what: Callable[[], Any], message: str, node: Any, timeout: float, fail: bool = True
) -> Any:
    """``what()`` once it is true, polled until ``timeout`` s; the test fails with the node's
    log if the node exits or time runs out (or, with ``fail=False``, None is returned)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = what()
        if value:
            return value
        if node.proc.poll() is not None:
            pytest.fail(f"node exited ({node.proc.returncode}): {node.output()[-2000:]}")
        time.sleep(0.05)
    if not fail:
        return None
    pytest.fail(f"timed out waiting for {message}; node log: {node.output()[-3000:]}")
