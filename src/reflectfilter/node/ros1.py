"""The ROS 1 node: ``reflectfilter node`` (or ``python -m reflectfilter.node.ros1``).

Subscribes to the lidar driver's scans, pre-filters them one at a time in a worker thread
behind a drop-oldest queue (the driver's callbacks never wait), and publishes per scan, with
the input's stamp and frame: ``~labelled`` (every point with ``label`` and ``rx ry rz``),
``~valid`` (what a map keeps) and ``~objects`` (MarkerArray); ``/diagnostics`` carries
scans/s, latency per scan and drops. Inputs, as the bag reader's, guessed from the graph
when ``~topics`` is not set: a PointCloud2 with an echo field, two organised PointCloud2
(one per return), or MultiEchoLaserScan lines with ``/tf`` or ``/joint_states``.

Needs rospy and the message packages (Debian: ``ros-core python3-rospy python3-sensor-msgs
python3-visualization-msgs python3-tf2-ros python3-diagnostic-msgs``) importable beside the
project's numpy; the README's "Live node (ROS 1)" section says how.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

import numpy as np

from reflectfilter.errors import (
    ConfigError,
    MissingExtraError,
    ReflectFilterError,
    ScanFormatError,
)
from reflectfilter.io.bag.info import MULTIECHO, POINTCLOUD2, SourceSpec, guess_source
from reflectfilter.io.laserscan import parse_multi_echo
from reflectfilter.io.multiecho import (
    AssembledScan,
    JointStateMount,
    MultiEchoAssembler,
    TfMount,
)
from reflectfilter.io.ros import CloudData
from reflectfilter.node.convert import (
    MarkerSpec,
    cloud_scan,
    dual_scan,
    labelled_cloud,
    marker_specs,
    msg_type_name,
    stamp_ns,
    topic_summaries,
    valid_cloud,
)
from reflectfilter.node.params import NodeOptions, node_options
from reflectfilter.node.worker import Filtered, FilterWorker, Pending
from reflectfilter.scan import ScanTuple

__all__ = ["ReflectFilterNode", "RosMissingError", "main", "package_path", "run"]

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


def package_path() -> str:
    """The folder to put on ROS_PACKAGE_PATH so that roslaunch finds the node (its
    package.xml, launch/reflectfilter.launch and scripts/reflectfilter_node)."""
    from pathlib import Path

    return str(Path(__file__).resolve().parent)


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


class _Pairer:
    """The two returns' clouds of one scan, matched by header stamp (within 1 ms)."""

    def __init__(self, first: str, second: str, keep: int = 8, tolerance_ns: int = 1_000_000):
        self.first, self.second = first, second
        self.waiting: dict[str, deque[tuple[int, Any]]] = {first: deque(), second: deque()}
        self.keep, self.tolerance_ns = keep, tolerance_ns
        self.unpaired = 0
        self._lock = threading.Lock()

    def add(self, topic: str, stamp: int, msg: Any) -> tuple[Any, Any] | None:
        with self._lock:
            other = self.waiting[self.second if topic == self.first else self.first]
            while other and other[0][0] < stamp - self.tolerance_ns:
                other.popleft()
                self.unpaired += 1
            if other and abs(other[0][0] - stamp) <= self.tolerance_ns:
                _, partner = other.popleft()
                return (msg, partner) if topic == self.first else (partner, msg)
            mine = self.waiting[topic]
            mine.append((stamp, msg))
            if len(mine) > self.keep:
                mine.popleft()
                self.unpaired += 1
            return None


def _ready(assembled: AssembledScan) -> Callable[[], tuple[ScanTuple, None]]:
    """An assembled scan needs no more decoding."""
    return lambda: (assembled.scan, None)


class _SeqGaps:
    """Messages lost before the node's callback (transport, rospy's own queue), from the gaps
    in the header ``seq`` that ROS 1 publishers number their messages with."""

    def __init__(self) -> None:
        self.last: dict[str, int] = {}
        self.lost = 0
        self._lock = threading.Lock()

    def see(self, topic: str, header: Any) -> None:
        seq = int(getattr(header, "seq", 0))
        with self._lock:
            last = self.last.get(topic)
            if last is not None and seq > last + 1:
                self.lost += seq - last - 1
            self.last[topic] = seq


class ReflectFilterNode:
    """The node's subscribers, publishers and worker (after ``rospy.init_node``)."""

    def __init__(self, options: NodeOptions, ros: dict[str, ModuleType] | None = None) -> None:
        self.ros = ros or ros_modules()
        self.rospy = rospy = self.ros["rospy"]
        self.options = options
        sensor, vis, diag = (
            self.ros["sensor_msgs.msg"],
            self.ros["visualization_msgs.msg"],
            self.ros["diagnostic_msgs.msg"],
        )
        self.worker = FilterWorker(
            options.config,
            self._publish,
            queue_size=options.queue_size,
            clock=lambda: int(rospy.get_rostime().to_nsec()),
            on_error=self._on_error,
        )
        self.pub_labelled = rospy.Publisher("~labelled", sensor.PointCloud2, queue_size=2)
        self.pub_valid = rospy.Publisher("~valid", sensor.PointCloud2, queue_size=2)
        self.pub_objects = rospy.Publisher("~objects", vis.MarkerArray, queue_size=2)
        self.pub_diag = rospy.Publisher("/diagnostics", diag.DiagnosticArray, queue_size=2)
        self.worker.warm_up()
        self.spec = self._source()
        self.gaps = _SeqGaps()
        self.subscribers: list[Any] = []
        self._subscribe()
        self.worker.start()
        self.timer = rospy.Timer(
            rospy.Duration.from_sec(options.diagnostics_period), self._diagnostics
        )
        rospy.loginfo("reflectfilter: input %s", self.spec.describe())

    # --- input ---------------------------------------------------------------------------

    def _published(self) -> list[tuple[str, str]]:
        return [(str(n), str(t)) for n, t in self.rospy.get_published_topics()]

    def _source(self) -> SourceSpec:
        """The input topics: as asked (``~topics``), or guessed from the graph as for bags."""
        opts, rospy = self.options, self.rospy
        ours = rospy.get_name()
        deadline = time.monotonic() + opts.wait
        while True:
            published = self._published()
            names = {n for n, _ in published}
            if opts.topics:
                ready = all(t in names for t in opts.topics)
            else:
                ready = any(
                    msg_type_name(t) in (POINTCLOUD2, MULTIECHO) and not n.startswith(ours + "/")
                    for n, t in published
                )
            if ready or time.monotonic() >= deadline or rospy.is_shutdown():
                break
            time.sleep(0.1)
        if opts.topics:
            # A driver started later: its topics are taken to be what the options say
            # (MultiEchoLaserScan when a mount is set, else PointCloud2).
            line = opts.mount is not None or opts.joint is not None
            late = "sensor_msgs/MultiEchoLaserScan" if line else "sensor_msgs/PointCloud2"
            published += [(t, late) for t in opts.topics if t not in names]
            if line and opts.mount == "joint_states" and "/joint_states" not in names:
                published.append(("/joint_states", "sensor_msgs/JointState"))
            elif line and "/tf" not in names:
                published.append(("/tf", "tf2_msgs/TFMessage"))
        samples: dict[str, Any] = {}
        if not opts.topics:
            cloud_type = self.ros["sensor_msgs.msg"].PointCloud2
            for name, t in published:
                if msg_type_name(t) == POINTCLOUD2 and not name.startswith(ours + "/"):
                    try:  # the fields and size of one message decide the guess
                        samples[name] = rospy.wait_for_message(
                            name, cloud_type, timeout=max(opts.wait, 1.0)
                        )
                    except rospy.ROSException:
                        continue
        summaries = topic_summaries(published, samples)
        try:
            spec = guess_source(
                summaries,
                opts.topics,
                joint=opts.joint,
                fixed_frame=opts.fixed_frame,
                prefix=ours,
            )
        except ScanFormatError as exc:  # worded for bags
            text = str(exc).replace("the bag", "the ROS graph")
            raise ConfigError(f"{text} (waited {opts.wait:g} s; set ~topics)") from None
        if spec.kind == "multiecho" and opts.mount is not None and opts.mount != spec.mount:
            topic = "/tf" if opts.mount == "tf" else "/joint_states"
            spec = SourceSpec(
                "multiecho", spec.topics, opts.mount, (topic,), opts.joint, opts.fixed_frame
            )
        return spec

    def _subscribe(self) -> None:
        rospy, sensor = self.rospy, self.ros["sensor_msgs.msg"]
        spec = self.spec
        sub = rospy.Subscriber
        # The callbacks only queue. When rospy's receiving thread falls behind (the filter
        # holds the interpreter) rospy drops beyond its own small queue: counted by _SeqGaps.
        big = 1 << 26
        if spec.kind == "cloud":
            topic = spec.topics[0]
            self.subscribers.append(
                sub(topic, sensor.PointCloud2, self._on_cloud, topic, queue_size=2, buff_size=big)
            )
        elif spec.kind == "dual":
            self.pairer = _Pairer(spec.topics[0], spec.topics[1])
            for topic in spec.topics:
                self.subscribers.append(
                    sub(
                        topic, sensor.PointCloud2, self._on_dual, topic, queue_size=4, buff_size=big
                    )
                )
        else:
            self._assembly_lock = threading.Lock()
            self.mount: TfMount | JointStateMount
            if spec.mount == "joint_states":
                self.mount = JointStateMount(None, spec.joint)
                self.subscribers.append(
                    sub(spec.mount_topics[0], sensor.JointState, self._on_joints, queue_size=100)
                )
            else:
                self.mount = TfMount(spec.fixed_frame)
                tf = self.ros["tf2_msgs.msg"].TFMessage
                for topic in ("/tf", "/tf_static"):
                    self.subscribers.append(
                        sub(topic, tf, self._on_tf, topic.endswith("static"), queue_size=100)
                    )
            self.assembler = MultiEchoAssembler(self.mount, turn_deg=self.options.turn_deg)
            self.subscribers.append(
                sub(spec.topics[0], rospy.AnyMsg, self._on_line, queue_size=200, buff_size=big)
            )

    def _on_cloud(self, msg: Any, topic: str) -> None:
        self.gaps.see(topic, msg.header)
        self.worker.submit(
            Pending(topic, stamp_ns(msg.header), str(msg.header.frame_id), lambda: cloud_scan(msg))
        )

    def _on_dual(self, msg: Any, topic: str) -> None:
        self.gaps.see(topic, msg.header)
        stamp = stamp_ns(msg.header)
        pair = self.pairer.add(topic, stamp, msg)
        if pair is not None:
            first, second = pair
            self.worker.submit(
                Pending(
                    self.pairer.first,
                    stamp_ns(first.header),
                    str(first.header.frame_id),
                    lambda: (dual_scan(first, second), None),
                )
            )

    def _on_line(self, msg: Any) -> None:
        # AnyMsg: the serialized bytes, decoded by the bag reader's MultiEchoLaserScan walk.
        try:
            line = parse_multi_echo(msg._buff, cdr=False)
        except ReflectFilterError as exc:
            self.rospy.logwarn_throttle(5.0, f"reflectfilter: {self.spec.topics[0]}: {exc}")
            return
        with self._assembly_lock:
            self._submit_assembled(self.assembler.add_line(line))

    def _on_tf(self, msg: Any, static: bool) -> None:
        mount = self.mount
        assert isinstance(mount, TfMount)
        with self._assembly_lock:
            for tr in msg.transforms:
                tt, q = tr.transform.translation, tr.transform.rotation
                mount.add(
                    stamp_ns(tr.header),
                    str(tr.header.frame_id),
                    str(tr.child_frame_id),
                    (tt.x, tt.y, tt.z),
                    (q.w, q.x, q.y, q.z),
                    static=static,
                )
            self._submit_assembled(self.assembler.poll())

    def _on_joints(self, msg: Any) -> None:
        mount = self.mount
        assert isinstance(mount, JointStateMount)
        with self._assembly_lock:
            mount.add(stamp_ns(msg.header), [str(n) for n in msg.name], np.asarray(msg.position))
            self._submit_assembled(self.assembler.poll())

    def _submit_assembled(self, done: Sequence[AssembledScan]) -> None:
        for stamp, reason in self.assembler.problems:
            self.rospy.logwarn_throttle(5.0, f"reflectfilter: line at {stamp / _NS:.3f}: {reason}")
        self.assembler.problems.clear()
        for a in done:
            self.worker.submit(Pending(self.spec.topics[0], a.end_ns, a.frame_id, _ready(a)))

    # --- output --------------------------------------------------------------------------

    def _header(self, stamp: int, frame_id: str) -> Any:
        std = self.ros["std_msgs.msg"]
        return std.Header(stamp=self.rospy.Time(stamp // _NS, stamp % _NS), frame_id=frame_id)

    def _cloud(self, header: Any, cloud: CloudData) -> Any:
        sensor = self.ros["sensor_msgs.msg"]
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

    def _markers(self, header: Any, specs: Sequence[MarkerSpec]) -> Any:
        vis, geo, std = (
            self.ros["visualization_msgs.msg"],
            self.ros["geometry_msgs.msg"],
            self.ros["std_msgs.msg"],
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

    def _publish(self, done: Filtered) -> None:
        header = self._header(done.pending.stamp_ns, done.pending.frame_id)
        self.pub_labelled.publish(self._cloud(header, labelled_cloud(done.labelled, done.layout)))
        self.pub_valid.publish(self._cloud(header, valid_cloud(done.labelled)))
        self.pub_objects.publish(self._markers(header, marker_specs(done.result.objects)))

    def _on_error(self, item: Pending, message: str) -> None:
        self.rospy.logwarn_throttle(
            5.0, f"reflectfilter: {item.topic} at {item.stamp_ns / _NS:.3f}: {message}"
        )

    def _diagnostics(self, _event: Any = None) -> None:
        diag = self.ros["diagnostic_msgs.msg"]
        status = self.worker.status()
        values = [diag.KeyValue(k, v) for k, v in status.values()]
        values.append(diag.KeyValue("messages lost before the node", str(self.gaps.lost)))
        if self.spec.kind == "dual":
            values.append(diag.KeyValue("clouds unpaired", str(self.pairer.unpaired)))
        msg = diag.DiagnosticArray(
            header=self._header(int(self.rospy.get_rostime().to_nsec()), ""),
            status=[
                diag.DiagnosticStatus(
                    level=status.level,
                    name=f"{self.rospy.get_name()}: pre-filter",
                    message=status.message,
                    hardware_id=self.spec.topics[0],
                    values=values,
                )
            ],
        )
        self.pub_diag.publish(msg)

    def shutdown(self) -> None:
        self.timer.shutdown()
        for s in self.subscribers:
            s.unregister()
        self.worker.stop()


def run(
    argv: Sequence[str] = (),
    *,
    config: str | None = None,
    profile: str | None = None,
    topics: Sequence[str] = (),
    name: str = "reflectfilter",
    on_ready: Callable[[ReflectFilterNode], None] | None = None,
) -> None:
    """Start the node and spin until ROS shuts it down. ``argv`` are ROS arguments
    (``__name:=``, ``_param:=value``, ``topic:=remap``); ``config``, ``profile`` and ``topics``
    are defaults that the node's private parameters override."""
    ros = ros_modules()
    rospy = ros["rospy"]
    rospy.init_node(name, argv=[sys.argv[0] if sys.argv else "reflectfilter", *argv])
    params = dict(rospy.get_param("~", {}) or {})
    for key, value in (("config", config), ("profile", profile)):
        if value is not None:
            params.setdefault(key, value)
    if topics:
        params.setdefault("topics", list(topics))
    node = ReflectFilterNode(node_options(params), ros)
    if on_ready is not None:
        on_ready(node)
    try:
        rospy.spin()
    finally:
        node.shutdown()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m reflectfilter.node.ros1 [ROS args]``: errors as one line, exit code 2."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        run(args)
    except ReflectFilterError as exc:
        print(f"reflectfilter: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
