"""The ROS 1 node: ``reflectfilter node`` (or ``python -m reflectfilter.node.ros1``).

Subscribes to the lidar driver's scans, pre-filters them in ``~workers`` threads (or
processes) behind a drop-oldest queue (the driver's callbacks never wait), and publishes, in
the order received (clouds read and written as their serialized bytes), per scan, with the input's
stamp and frame: ``~labelled`` (every point with ``label`` and ``rx ry rz``),
``~valid`` (what a map keeps) and ``~objects`` (MarkerArray); ``/diagnostics`` carries
scans/s, latency per scan and drops. Inputs, as the bag reader's, guessed from the graph
when ``~topics`` is not set: a PointCloud2 with an echo field, two organised PointCloud2
(one per return), or MultiEchoLaserScan lines with ``/tf`` or ``/joint_states``. With
``~fuse`` (``--postfilter``) the scans are also fused: ``~final`` carries each scan the
post-filter made final (re-labelled) and ``~map`` the fused map (latched, at ``~map_rate``).

Needs rospy and the message packages (Debian: ``ros-core python3-rospy python3-sensor-msgs
python3-visualization-msgs python3-tf2-ros python3-diagnostic-msgs``) importable beside the
project's numpy; the README's "Live node (ROS 1)" section says how.
"""

from __future__ import annotations

import itertools
import sys
import threading
import time
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

import numpy as np

from reflectfilter.errors import (
    ConfigError,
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
from reflectfilter.io.ros import CloudData, encode_cloud
from reflectfilter.node.convert import (
    cloud_scan,
    dual_scan,
    labelled_cloud,
    marker_specs,
    msg_type_name,
    stamp_ns,
    topic_summaries,
    valid_cloud,
    wire_cloud,
    wire_cloud_parts,
)
from reflectfilter.node.memory import heap_in_use
from reflectfilter.node.messages import (
    DEBIAN_PACKAGES,
    RosMissingError,
    diagnostics_msg,
    header_msg,
    markers_msg,
    ros_modules,
    wire_msg,
)
from reflectfilter.node.params import NodeOptions, node_options
from reflectfilter.node.postfilter import FinalOut, LivePostFilter, TfPoses
from reflectfilter.node.queue import Pairer, SeqGaps
from reflectfilter.node.worker import Filtered, FilterWorker, Pending
from reflectfilter.postfilter.output import Phantoms
from reflectfilter.scan import Pose, ScanTuple

__all__ = [
    "DEBIAN_PACKAGES",
    "ReflectFilterNode",
    "RosMissingError",
    "main",
    "package_path",
    "ros_modules",
    "run",
]

_NS = 1_000_000_000


def package_path() -> str:
    """The folder to put on ROS_PACKAGE_PATH so that roslaunch finds the node (its
    package.xml, launch/reflectfilter.launch and scripts/reflectfilter_node)."""
    from pathlib import Path

    return str(Path(__file__).resolve().parent)


def _ready(assembled: AssembledScan) -> Callable[[], tuple[ScanTuple, None]]:
    """An assembled scan needs no more decoding."""
    return lambda: (assembled.scan, None)


def _failing(exc: ReflectFilterError) -> Callable[[], tuple[ScanTuple, None]]:
    """A message that could not be read: the filter thread counts it as a failed scan."""

    def decode() -> tuple[ScanTuple, None]:
        raise exc

    return decode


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
            window=options.diagnostics_window,
            place=self._place if options.fuse else None,
            pipeline=options.publish_thread,
            workers=options.workers,
            mode=options.worker_mode,
        )
        # rospy serialises in publish() and writes from a thread per subscriber (queue_size
        # set), so the filter thread never waits for a slow subscriber's socket.
        pub = rospy.Publisher
        cloud = sensor.PointCloud2
        self.pub_labelled = pub("~labelled", cloud, queue_size=2, tcp_nodelay=True)
        self.pub_valid = pub("~valid", cloud, queue_size=2, tcp_nodelay=True)
        self.pub_objects = pub("~objects", vis.MarkerArray, queue_size=2, tcp_nodelay=True)
        self.pub_diag = pub("/diagnostics", diag.DiagnosticArray, queue_size=2)
        # The clouds go out already serialized: the header numbers of each topic are ours.
        self._seqs: dict[int, itertools.count[int]] = {}
        self.post: LivePostFilter | None = None
        self.poses: TfPoses | None = None
        self.fixed, self.map_frame, self._map_version = options.fixed_frame or "", "", 0
        if options.fuse:
            # A sequence's end gives out up to max_history scans at once: none is to be lost.
            burst = options.config.postfilter.max_history + 1
            self.pub_final = pub("~final", cloud, queue_size=burst, tcp_nodelay=True)
            self.pub_map = pub("~map", cloud, queue_size=1, latch=True)
            self.post = LivePostFilter(
                options.config,
                self._publish_final,
                phantoms=Phantoms(options.phantoms),
                voxel=options.map_voxel,
                end_after=options.end_after,
                on_error=lambda m: rospy.logwarn_throttle(5.0, f"reflectfilter: post-filter: {m}"),
            )
        self.worker.warm_up()
        self.spec = self._source()
        self.gaps = SeqGaps()
        self.subscribers: list[Any] = []
        self._subscribe()
        self.timers = [
            rospy.Timer(rospy.Duration.from_sec(options.diagnostics_period), self._diagnostics)
        ]
        if self.post is not None:
            self._post_poses()
            self.post.start()
            self.timers.append(
                rospy.Timer(rospy.Duration.from_sec(1.0 / options.map_rate), self._publish_map)
            )
        self.worker.start()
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
        # Clouds come as their serialized bytes (AnyMsg) and are read here without a copy.
        big = 1 << 26
        if spec.kind == "cloud":
            topic = spec.topics[0]
            self.subscribers.append(
                sub(
                    topic,
                    rospy.AnyMsg,
                    self._on_cloud,
                    topic,
                    queue_size=2,
                    buff_size=big,
                    tcp_nodelay=True,
                )
            )
        elif spec.kind == "dual":
            self.pairer = Pairer(spec.topics[0], spec.topics[1])
            for topic in spec.topics:
                self.subscribers.append(
                    sub(
                        topic,
                        rospy.AnyMsg,
                        self._on_dual,
                        topic,
                        queue_size=4,
                        buff_size=big,
                        tcp_nodelay=True,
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
        try:
            header, view = wire_cloud(msg._buff)  # the points stay in rospy's bytes
        except ReflectFilterError as exc:
            self.worker.submit(Pending(topic, 0, "", _failing(exc)))
            return
        self.gaps.see(topic, header)
        decode = lambda: cloud_scan(view)  # noqa: E731
        self.worker.submit(Pending(topic, header.stamp_ns, header.frame_id, decode, source=view))

    def _on_dual(self, msg: Any, topic: str) -> None:
        try:
            header, view = wire_cloud(msg._buff)
        except ReflectFilterError as exc:
            self.rospy.logwarn_throttle(5.0, f"reflectfilter: {topic}: {exc}")
            return
        self.gaps.see(topic, header)
        pair = self.pairer.add(topic, header.stamp_ns, (header, view))
        if pair is not None:
            (first, one), (_, two) = pair
            decode = lambda: (dual_scan(one, two), None)  # noqa: E731
            self.worker.submit(Pending(self.pairer.first, first.stamp_ns, first.frame_id, decode))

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
        return header_msg(self.ros, stamp, frame_id)

    def _cloud(self, pub: Any, stamp: int, frame_id: str, cloud: CloudData) -> Any:
        """``cloud`` serialized for ``pub``, numbered as rospy numbers its messages."""
        seq = next(self._seqs.setdefault(id(pub), itertools.count()))
        return wire_msg(self.ros, wire_cloud_parts(seq, stamp, frame_id, cloud))

    def _publish(self, done: Filtered) -> None:
        tick = time.perf_counter_ns
        stamp, frame = done.pending.stamp_ns, done.pending.frame_id
        source = done.pending.source
        # The labelled cloud is built and sent first: it is what the mapping waits for.
        t0 = tick()
        cloud = labelled_cloud(done.labelled, done.layout, source)
        labelled = self._cloud(self.pub_labelled, stamp, frame, cloud)
        t1 = tick()
        self.pub_labelled.publish(labelled)
        t2 = tick()
        done.mark_sent(int(self.rospy.get_rostime().to_nsec()))  # the filter thread goes on
        times = done.times
        times["encode"] = times.get("encode", 0) + t1 - t0
        times["send"] = t2 - t1
        self.pub_valid.publish(
            self._cloud(self.pub_valid, stamp, frame, valid_cloud(done.labelled, source))
        )
        # Objects found in the fixed frame (with the post-filter's poses) are shown there.
        where = self._header(stamp, frame if done.pose is None else self.fixed)
        self.pub_objects.publish(markers_msg(self.ros, where, marker_specs(done.result.objects)))
        if self.post is not None:
            self.post.submit(done)
        times["after"] = tick() - t2

    def _publish_final(self, out: FinalOut) -> None:
        cloud = labelled_cloud(out.labelled, out.layout)
        pub = self.pub_final
        pub.publish(self._cloud(pub, out.pending.stamp_ns, out.pending.frame_id, cloud))
        if not self.map_frame:
            self.map_frame = self.fixed or out.pending.frame_id

    def _publish_map(self, _event: Any = None) -> None:
        post = self.post
        if post is None or post.map.version == self._map_version:
            return
        self._map_version = post.map.version
        cloud = encode_cloud(post.map.scan())
        pub = self.pub_map
        pub.publish(self._cloud(pub, post.last_stamp_ns, self.map_frame, cloud))

    def _place(self, item: Pending) -> Pose | None:
        """The scan's pose in the fixed frame (None without one)."""
        if self.poses is None:
            return None
        wait = self.options.tf_wait
        return self.poses.pose(item.frame_id, item.stamp_ns, wait, self.rospy.is_shutdown)

    def _on_error(self, item: Pending, message: str) -> None:
        self.rospy.logwarn_throttle(
            5.0, f"reflectfilter: {item.topic} at {item.stamp_ns / _NS:.3f}: {message}"
        )

    def _diagnostics(self, _event: Any = None) -> None:
        status = self.worker.status()
        values = [*status.values(), ("messages lost before the node", str(self.gaps.lost))]
        values.append(("filter workers", f"{self.options.workers} ({self.options.worker_mode})"))
        if (heap := heap_in_use()) is not None:
            values.append(("heap in use MB", f"{heap / 2**20:.1f}"))
        if self.spec.kind == "dual":
            values.append(("clouds unpaired", str(self.pairer.unpaired)))
        if self.post is not None:
            values += self.post.values()
        rospy = self.rospy
        header = self._header(int(rospy.get_rostime().to_nsec()), "")
        name, topic = f"{rospy.get_name()}: pre-filter", self.spec.topics[0]
        msg = diagnostics_msg(self.ros, header, name, status.level, status.message, topic, values)
        self.pub_diag.publish(msg)

    def _post_poses(self) -> None:
        """With a fixed frame, clouds are fused at their /tf poses; MultiEchoLaserScan scans
        are assembled in their fixed frame already."""
        rospy = self.rospy
        if self.spec.kind == "multiecho":
            return
        if not self.fixed:
            rospy.logwarn(
                "reflectfilter: post-filter without ~fixed_frame: the scans are fused as if "
                "all were taken from one place"
            )
            return
        self.poses = poses = TfPoses(self.fixed)
        tf = self.ros["tf2_msgs.msg"].TFMessage
        for topic in ("/tf", "/tf_static"):
            self.subscribers.append(
                rospy.Subscriber(
                    topic,
                    tf,
                    lambda msg, static: poses.add(msg.transforms, static),
                    topic.endswith("static"),
                    queue_size=100,
                )
            )

    def shutdown(self) -> None:
        for t in self.timers:
            t.shutdown()
        for s in self.subscribers:
            s.unregister()
        self.worker.stop()
        if self.post is not None:
            self.post.stop()


def run(
    argv: Sequence[str] = (),
    *,
    config: str | None = None,
    profile: str | None = None,
    topics: Sequence[str] = (),
    name: str = "reflectfilter",
    postfilter: bool = False,
    on_ready: Callable[[ReflectFilterNode], None] | None = None,
) -> None:
    """Start the node and spin until ROS shuts it down. ``argv`` are ROS arguments
    (``__name:=``, ``_param:=value``, ``topic:=remap``); ``config``, ``profile``, ``topics``
    and ``postfilter`` are defaults that the node's private parameters override."""
    ros = ros_modules()
    rospy = ros["rospy"]
    # rospy's receiving threads take the interpreter back from the filter thread at every
    # switch interval: at the default 5 ms a cloud read in many chunks waited tens of ms.
    sys.setswitchinterval(0.0005)
    rospy.init_node(name, argv=[sys.argv[0] if sys.argv else "reflectfilter", *argv])
    params = dict(rospy.get_param("~", {}) or {})
    for key, value in (("config", config), ("profile", profile)):
        if value is not None:
            params.setdefault(key, value)
    if topics:
        params.setdefault("topics", list(topics))
    if postfilter:
        params.setdefault("fuse", True)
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
