"""ROS 1 messages of the node's outputs, built from the client-free parts of
:mod:`reflectfilter.node.convert` (``ros`` holds the modules :func:`ros_modules` imports)."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from types import ModuleType
from typing import Any

from reflectfilter.errors import MissingExtraError, ReflectFilterError
from reflectfilter.io.ros import CloudData
from reflectfilter.node.convert import MarkerSpec

__all__ = [
    "DEBIAN_PACKAGES",
    "RosMissingError",
    "cloud_msg",
    "diagnostics_msg",
    "header_msg",
    "markers_msg",
    "ros_modules",
    "wire_msg",
]

_NS = 1_000_000_000
#: The Debian packages that give a ROS 1 to this node.
DEBIAN_PACKAGES = (
    "ros-core",
    "python3-rospy",
    "python3-sensor-msgs",
    "python3-visualization-msgs",
    "python3-tf2-ros",
    "python3-diagnostic-msgs",
)


class RosMissingError(MissingExtraError):
    """rospy or a message package cannot be imported (no pip package gives ROS 1)."""

    def __init__(self, module: str) -> None:
        ReflectFilterError.__init__(
            self,
            f"ROS 1 module '{module}' is not importable: apt-get install "
            f"{' '.join(DEBIAN_PACKAGES)}, and let the venv see /usr/lib/python3/dist-packages "
            "(README: 'Live node (ROS 1)')",
        )


def ros_modules() -> dict[str, ModuleType]:
    """rospy and the message modules, or the error that says how to get them."""
    import importlib

    out: dict[str, ModuleType] = {}
    for name in (
        "rospy",
        "sensor_msgs.msg",
        "std_msgs.msg",
        "geometry_msgs.msg",
        "visualization_msgs.msg",
        "diagnostic_msgs.msg",
        "tf2_msgs.msg",
    ):
        try:
            out[name] = importlib.import_module(name)
        except ImportError:
            raise RosMissingError(name) from None
    return out


def header_msg(ros: dict[str, ModuleType], stamp: int, frame_id: str) -> Any:
    std, rospy = ros["std_msgs.msg"], ros["rospy"]
    return std.Header(stamp=rospy.Time(stamp // _NS, stamp % _NS), frame_id=frame_id)


def cloud_msg(ros: dict[str, ModuleType], header: Any, cloud: CloudData) -> Any:
    """A PointCloud2 whose data is the cloud's bytes (one copy: genpy writes ``bytes``)."""
    sensor = ros["sensor_msgs.msg"]
    return sensor.PointCloud2(
        header=header,
        height=cloud.height,
        width=cloud.width,
        fields=[
            sensor.PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
            for f in cloud.fields
        ],
        is_bigendian=False,
        point_step=cloud.point_step,
        row_step=cloud.row_step,
        data=cloud.data.tobytes(),
        is_dense=cloud.is_dense,
    )


@functools.cache
def _wire_class(any_msg: type) -> type:
    """rospy's AnyMsg (which rospy publishes on a topic of any type, as its bytes) written
    from several buffers, so that the points are not joined into one first."""

    class WireMsg(any_msg):  # type: ignore[misc]
        __slots__ = ("_parts",)

        def __init__(self, parts: Sequence[Any]) -> None:
            super().__init__()
            self._parts = parts

        def serialize(self, buff: Any) -> None:
            for part in self._parts:
                buff.write(part)

    return WireMsg


def wire_msg(ros: dict[str, ModuleType], parts: Sequence[Any]) -> Any:
    """A message, already serialized as ``parts`` (see
    :func:`reflectfilter.node.convert.wire_cloud_parts`), for any rospy publisher."""
    return _wire_class(ros["rospy"].AnyMsg)(parts)


def diagnostics_msg(
    ros: dict[str, ModuleType],
    header: Any,
    name: str,
    level: int,
    message: str,
    hardware_id: str,
    values: Sequence[tuple[str, str]],
) -> Any:
    """A DiagnosticArray of one status."""
    diag = ros["diagnostic_msgs.msg"]
    status = diag.DiagnosticStatus(
        level=level,
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[diag.KeyValue(k, v) for k, v in values],
    )
    return diag.DiagnosticArray(header=header, status=[status])


def markers_msg(ros: dict[str, ModuleType], header: Any, specs: Sequence[MarkerSpec]) -> Any:
    vis, geo, std = (
        ros["visualization_msgs.msg"],
        ros["geometry_msgs.msg"],
        ros["std_msgs.msg"],
    )
    items = []
    for m in specs:
        r, g, b, a = m.color
        items.append(
            vis.Marker(
                header=header,
                ns="reflectfilter",
                id=m.id,
                type=m.type,
                action=m.action,
                pose=geo.Pose(orientation=geo.Quaternion(w=1.0)),
                scale=geo.Vector3(m.scale, m.scale, m.scale),
                color=std.ColorRGBA(r, g, b, a),
                points=[geo.Point(*map(float, p)) for p in m.points],  # 5 or 6 corners
                text=m.text,
            )
        )
    return vis.MarkerArray(markers=items)
