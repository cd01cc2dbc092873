"""The ROS 1 node against a real roscore: labels, headers, config parameters, drops, memory.

The node runs as its own process (``python -m reflectfilter.node.ros1``); this test process
publishes the scans as a driver would and subscribes to the node's outputs. The labels
expected are those of ``PreFilter(config).process`` on the scan the published bytes decode
to, i.e. the file-based run on the same scan.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from reflectfilter.config import Config
from reflectfilter.io.ros import KEPT_LABELS, CloudData, CloudField, encode_cloud
from reflectfilter.node.convert import cloud_view, stamp_ns
from reflectfilter.prefilter.pipeline import PreFilter
from reflectfilter.scan import ScanTuple

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import ros_messages
from ros_messages import as_sent, to_msg

TIMEOUT = 180.0  # s: a loaded 2-core machine; never a figure the test asserts


@pytest.fixture(scope="module")
def sim_scans() -> list[ScanTuple]:
    """Two simulated Hokuyo scans (a mirror, glass doors) as a driver sends them: in the
    sensor frame."""
    from reflectfilter.sim import load_scene, simulate

    return [
        simulate(load_scene(name), seed=0).scan.in_sensor_frame()
        for name in ("paper-mirror", "paper-glass")
    ]


def _header(msg: Any) -> Any:
    # A MarkerArray has no header of its own: its markers have.
    return msg.markers[0].header if hasattr(msg, "markers") else msg.header


class Collector:
    """Every message of a topic, kept; ``delay`` makes it a slow subscriber."""

    def __init__(self, topic: str, msg_type: Any, delay: float = 0.0) -> None:
        import rospy

        self.items: list[Any] = []
        self.lock = threading.Lock()
        self.delay = delay
        self.sub = rospy.Subscriber(topic, msg_type, self._on, queue_size=None, buff_size=1 << 26)

    def _on(self, msg: Any) -> None:
        with self.lock:
            self.items.append(msg)
        if self.delay:
            time.sleep(self.delay)

    def find(self, stamp: int) -> Any | None:
        with self.lock:
            return next((m for m in self.items if stamp_ns(_header(m)) == stamp), None)

    def close(self) -> None:
        self.sub.unregister()


def wait_for(
    what: Callable[[], Any], message: str, node: Any, timeout: float = TIMEOUT, fail: bool = True
) -> Any:
    return ros_messages.wait_for(what, message, node, timeout, fail)


class Outputs:
    """Subscribers to a node's three outputs and /diagnostics."""

    def __init__(self, name: str, slow: float = 0.0) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import PointCloud2
        from visualization_msgs.msg import MarkerArray

        self.labelled = Collector(f"/{name}/labelled", PointCloud2, slow)
        self.valid = Collector(f"/{name}/valid", PointCloud2)
        self.objects = Collector(f"/{name}/objects", MarkerArray)
        self.diag = Collector("/diagnostics", DiagnosticArray)
        self.name = name

    def status(self) -> dict[str, str] | None:
        with self.diag.lock:
            for msg in reversed(self.diag.items):
                for st in msg.status:
                    if st.name.startswith(f"/{self.name}:"):
                        return {kv.key: kv.value for kv in st.values}
        return None

    def close(self) -> None:
        for c in (self.labelled, self.valid, self.objects, self.diag):
            c.close()


def fresh_status(out: Outputs, node: Any) -> dict[str, str]:
    """The node's status from a diagnostics message sent after this call: not one from
    before, when a scan may have been in the filter."""
    seen = len(out.diag.items)
    wait_for(lambda: len(out.diag.items) > seen + 1, "fresh diagnostics", node)
    st = out.status()
    assert st is not None
    return st


def connected(pub: Any, out: Outputs) -> bool:
    return bool(pub.get_num_connections() > 0 and out.labelled.sub.get_num_connections() > 0)


def labels_of(msg: Any) -> np.ndarray[Any, Any]:
    from reflectfilter.io.ros import cloud_arrays

    return cloud_arrays(cloud_view(msg))["label"]


def check_scan(
    out: Outputs, stamp: int, frame: str, sent: ScanTuple, cfg: Config, layout: Any = None
) -> np.ndarray[Any, Any]:
    """The node's three messages of one scan against the library run on the same scan."""
    from reflectfilter.io.ros import cloud_arrays

    expected = PreFilter(cfg).process(sent)
    msg = out.labelled.find(stamp)
    cols = cloud_arrays(cloud_view(msg))
    assert msg.header.frame_id == frame
    np.testing.assert_array_equal(cols["label"], expected.labels)
    np.testing.assert_array_equal(
        np.column_stack([cols["x"], cols["y"], cols["z"]]), sent.xyz.astype(np.float32)
    )
    np.testing.assert_array_equal(
        np.column_stack([cols["rx"], cols["ry"], cols["rz"]]),
        expected.corrected.astype(np.float32),
    )
    if layout is not None:
        assert (msg.height, msg.width) == layout
    valid = out.valid.find(stamp)
    assert valid.header.frame_id == frame
    assert valid.width * valid.height == int(np.isin(expected.labels, KEPT_LABELS).sum())
    markers = out.objects.find(stamp)
    assert markers.markers[0].action == 3  # DELETEALL, then outline + fill per object
    assert len(markers.markers) == 1 + 2 * len(expected.objects)
    assert all(m.header.frame_id == frame for m in markers.markers)
    return expected.labels


def test_cloud_labels_headers_and_parameters(
    start_node: Any, publisher: Any, sim_scans: list[ScanTuple], tmp_path: Path
) -> None:
    """Echo-field clouds in; labels equal the library's under the config the file and the
    parameters make; stamps and frames carried over (here with the publishing thread)."""
    cfg_file = tmp_path / "node.yaml"
    cfg_file.write_text("objects:\n  n_object: 40\noutlier:\n  n_inlier: 10\n", encoding="utf-8")
    # The file sets two fields; the parameter overrides one of them.
    cfg = Config.load(cfg_file).updated(outlier={"n_inlier": 12})
    pub = publisher("/rft1/points")
    out = Outputs("rft1_node")
    node = start_node(
        "rft1_node",
        "_topics:=/rft1/points",
        "_publish_thread:=true",
        f"_config:={cfg_file}",
        "_outlier/n_inlier:=12",
        "_queue_size:=10",
    )
    try:
        wait_for(lambda: connected(pub, out), "the node to connect", node)
        kinds: set[int] = set()
        for i, scan in enumerate(sim_scans):
            parts = encode_cloud(scan, (1, len(scan)))
            stamp, frame = (1_700_000_000 + i) * 10**9 + 123_456_789, f"laser_{i}"
            pub.publish(to_msg(parts, stamp, frame))
            wait_for(
                lambda stamp=stamp: (
                    out.labelled.find(stamp) and out.valid.find(stamp) and out.objects.find(stamp)
                ),
                f"the results of scan {i}",
                node,
            )
            sent = as_sent(scan)
            kinds |= set(check_scan(out, stamp, frame, sent, cfg).tolist())
        # The scans are not trivial: a mirror's phantoms and glass were found.
        assert {3, 2} <= kinds
    finally:
        out.close()


def test_bad_parameter_is_one_line_and_exit_2(start_node: Any) -> None:
    """Through the command line, as a user starts it: the parameter is named, exit code 2."""
    node = start_node(
        "rft_bad", "--profile", "hesai-qt64", "_outlier/n_inlier:=-1", "-t", "/nothing", cli=True
    )
    node.proc.wait(TIMEOUT)
    assert node.proc.returncode == 2
    assert node.errors().strip() == (
        "reflectfilter: error: ROS parameters: parameter 'outlier.n_inlier': "
        "Input should be greater than or equal to 0"
    )


def test_guessed_echo_cloud(start_node: Any, publisher: Any, sim_scans: list[ScanTuple]) -> None:
    """Without ~topics the node finds the echo cloud among the graph's topics, as the bag
    reader guesses."""
    decoy = publisher("/rft2/no_echo")  # a cloud without echo field: not the one to take
    pub = publisher("/rft2/points")
    out = Outputs("rft2_node")
    scan = sim_scans[0]
    parts = encode_cloud(scan)
    xyz = scan.xyz[:100].astype(np.float32)
    plain = CloudData(
        tuple(CloudField(a, 4 * i, 7) for i, a in enumerate("xyz")),
        12,
        1,
        100,
        np.frombuffer(xyz.tobytes(), np.uint8),
    )
    node = start_node("rft2_node", "_wait:=60")
    stop = threading.Event()

    def drive() -> None:  # a driver publishing until the node answers
        i = 0
        while not stop.is_set():
            decoy.publish(to_msg(plain, 10**9 * (i + 1), "decoy"))
            pub.publish(to_msg(parts, 10**9 * (i + 1), "laser"))
            i += 1
            stop.wait(0.5)

    thread = threading.Thread(target=drive, daemon=True)
    thread.start()
    try:
        wait_for(lambda: out.labelled.items, "a labelled cloud", node)
    finally:
        stop.set()
        thread.join()
        out.close()
    assert "cloud: /rft2/points" in node.output()
    msg = out.labelled.items[0]
    assert msg.header.frame_id == "laser"
    np.testing.assert_array_equal(labels_of(msg), PreFilter(Config()).process(as_sent(scan)).labels)


def test_fast_driver_slow_subscriber_drops_counted_memory_flat(
    start_node: Any, publisher: Any, sim_scans: list[ScanTuple]
) -> None:
    """A driver far faster than the filter and a subscriber that sleeps: the oldest scans
    are dropped and counted, every scan is accounted for, and memory stays flat."""
    pub = publisher("/rft3/points")
    out = Outputs("rft3_node", slow=0.5)
    node = start_node(
        "rft3_node", "_topics:=/rft3/points", "_queue_size:=1", "_diagnostics_period:=0.2"
    )
    parts = encode_cloud(sim_scans[0])
    msgs = [to_msg(parts, 10**9 * (k + 1), "laser") for k in range(3)]
    sent = 0
    rss: list[int] = []
    heap: list[float] = []

    def settled(expect: int) -> bool:
        st = out.status()
        if st is None:
            return False
        got = int(st["scans received"]) + int(st["messages lost before the node"])
        done = int(st["scans published"]) + int(st["scans dropped"]) + int(st["scans failed"])
        return got == expect and done == int(st["scans received"])

    try:
        wait_for(lambda: connected(pub, out), "the node to connect", node)
        for _batch in range(12):
            for k in range(30):
                msg = msgs[k % 3]
                pub.publish(msg)  # as fast as rospy serialises: ~100 Hz
                sent += 1

            # rospy drops beyond its small queue, and the node sees a loss only in the seq of
            # a later message: scans sent one at a time until one arrives show the tail's.
            for _flush in range(20):
                pub.publish(msgs[0])
                sent += 1
                if wait_for(partial(settled, sent), "", node, timeout=10.0, fail=False):
                    break
            wait_for(partial(settled, sent), f"the node to settle after {sent} scans", node)
            rss.append(node.rss_kb())
            heap.append(float(fresh_status(out, node)["heap in use MB"]))
        st = out.status()
        assert st is not None
        assert int(st["scans failed"]) == 0
        assert int(st["scans dropped"]) > 0  # the filter cannot keep up with ~100 Hz
        assert int(st["scans published"]) > 0
        # What the node holds after the 12th batch within 20 MB of the most after the first
        # eight. A queue that kept its 3.5 MB clouds would add ~100 MB a batch, one that kept
        # only the clouds it filters (a few a batch) > 37 MB over the last four. The heap in
        # use, not the resident size: that climbs by 20-40 MB in steps while the allocator's
        # pools grow to their working size, at moments that vary from run to run (measured:
        # one such step after the fourth batch on one run, after the eleventh on another).
        assert heap[-1] <= max(heap[:8]) + 20.0, heap
        # ... and the resident size within 100 MB of it (2.5 such steps), for what the
        # allocator does not count: a climb without bound.
        assert rss[-1] <= max(rss[:8]) + 100 * 1024, rss
    finally:
        out.close()


# --- the 3DRef frames as a dual-return driver publishes them ----------------------------------


def dual_clouds(scan: ScanTuple) -> tuple[ScanTuple, ScanTuple]:
    """A 3DRef frame split as a dual-return driver publishes it: one cloud per return, point
    ``i`` of both the same pulse (paired by ring and azimuth), NaN where a return is missing."""
    from reflectfilter.prefilter.pulses import pulse_ids

    ids = pulse_ids(scan)
    _, pulse = np.unique(ids, return_inverse=True)
    n = int(pulse.max()) + 1
    ring = np.zeros(n, np.uint16)
    ring[pulse] = np.asarray(scan.fields["ring"]).astype(np.uint16)
    out = []
    for echo in (1, 2):
        xyz = np.full((n, 3), np.nan)
        inten = np.zeros(n, np.float32)
        mine = np.flatnonzero(scan.echo == echo)
        xyz[pulse[mine]] = scan.xyz[mine]
        inten[pulse[mine]] = scan.intensity[mine]
        out.append(
            ScanTuple(
                xyz.astype(np.float32).astype(np.float64),
                inten,
                np.full(n, echo, np.uint8),
                None,
                {"ring": ring},
            )
        )
    return out[0], out[1]


@pytest.mark.shared
def test_dual_return_3dref_frames(start_node: Any, publisher: Any, shared_data: Path) -> None:
    """Two organised clouds per frame (strongest, last return), paired by stamp; the labels
    equal the library's on the scan of both returns (pulse i of each cloud is beam i)."""
    from reflectfilter.io import read_scan
    from reflectfilter.profiles import apply_profile

    folder = shared_data / "3dref"
    plys = sorted(folder.glob("*.ply"))
    if not plys:
        pytest.fail(f"{folder} holds no 3DRef frames")
    cfg = apply_profile(Config(), "hesai-qt64")
    first_pub, last_pub = publisher("/rft4/points_strongest"), publisher("/rft4/points_last")
    out = Outputs("rft4_node")
    node = start_node(
        "rft4_node",
        "_topics:=/rft4/points_strongest /rft4/points_last",
        "_profile:=hesai-qt64",
        "_queue_size:=10",
    )
    try:
        wait_for(
            lambda: connected(first_pub, out) and last_pub.get_num_connections() > 0,
            "the node to connect",
            node,
        )
        for i, ply in enumerate(plys):
            first, last = dual_clouds(read_scan(ply))
            n = len(first)
            stamp = (1_689_496_219 + i) * 10**9 + 652_560_000
            # The last return's cloud may come first: pairing is by stamp.
            last_pub.publish(to_msg(encode_cloud(last), stamp, "hesai_lidar"))
            first_pub.publish(to_msg(encode_cloud(first), stamp, "hesai_lidar"))
            wait_for(
                lambda stamp=stamp: (
                    out.labelled.find(stamp) and out.valid.find(stamp) and out.objects.find(stamp)
                ),
                f"the results of frame {ply.name}",
                node,
            )
            both = ScanTuple(
                np.vstack([first.xyz, last.xyz]),
                np.concatenate([first.intensity, last.intensity]),
                np.repeat(np.array([1, 2], np.uint8), n),
                np.tile(np.arange(n), 2),
                {"ring": np.concatenate([first.fields["ring"], last.fields["ring"]])},
            )
            labels = check_scan(out, stamp, "hesai_lidar", both, cfg)
            assert (labels == 2).any()  # the glass front was found
    finally:
        out.close()


# --- MultiEchoLaserScan lines of a rotating mount, with /joint_states ------------------------


def _sweep_kit() -> Any:
    """The synthetic turning-mount sweeps of the io tests (lines, mount angles, and the 3D
    scan they were cut from), loaded from their file: test files cannot import a conftest."""
    import importlib.util
    import sys

    path = Path(__file__).resolve().parents[1] / "io" / "conftest.py"
    spec = importlib.util.spec_from_file_location("_io_sweeps", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _ros_time(t: int) -> Any:
    import rospy

    return rospy.Time(t // 10**9, t % 10**9)


def _transform(t: int, parent: str, child: str, q_wxyz: Any) -> Any:
    from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
    from std_msgs.msg import Header
    from tf2_msgs.msg import TFMessage

    w, x, y, z = (float(v) for v in q_wxyz)
    tr = TransformStamped(
        header=Header(stamp=_ros_time(t), frame_id=parent),
        child_frame_id=child,
        transform=Transform(translation=Vector3(0, 0, 0), rotation=Quaternion(x, y, z, w)),
    )
    return TFMessage(transforms=[tr])


@pytest.mark.parametrize("mount", ["joint_states", "tf"])
def test_multiecho_lines_with_the_mount_pose(start_node: Any, mount: str) -> None:
    """Lines and mount poses published live, at the mount's pace: the node assembles the
    half turns as the bag reader does and filters them; the geometry is the sweeps' own."""
    import io as bytes_io

    import rospy
    from sensor_msgs.msg import JointState, LaserEcho, MultiEchoLaserScan
    from std_msgs.msg import Header
    from tf2_msgs.msg import TFMessage

    from reflectfilter.io.laserscan import parse_multi_echo
    from reflectfilter.io.multiecho import JointStateMount, MultiEchoAssembler, TfMount

    kit = _sweep_kit()
    sweeps = [kit.make_sweep(i) for i in range(3)]
    name = f"rft5_{mount}"
    lines_pub = rospy.Publisher(f"/{name}/scan_multi", MultiEchoLaserScan, queue_size=1000)
    pubs: dict[str, Any] = {"line": lines_pub}
    if mount == "joint_states":
        pubs["pose"] = rospy.Publisher("/joint_states", JointState, queue_size=1000)
        args = ["_mount:=joint_states", "_joint:=laser_spin"]
        pose_source: JointStateMount | TfMount = JointStateMount(None, "laser_spin")
    else:
        pubs["pose"] = rospy.Publisher("/tf", TFMessage, queue_size=1000)
        pubs["static"] = rospy.Publisher("/tf_static", TFMessage, queue_size=10, latch=True)
        args = ["_mount:=tf"]
        pose_source = TfMount(None)
    out = Outputs(name)
    node = start_node(name, f"_topics:=/{name}/scan_multi", *args)

    def echoes(row: Any) -> Any:
        return LaserEcho(echoes=row[np.isfinite(row)].astype(np.float32).tolist())

    events: list[tuple[int, str, Any]] = []
    if mount == "tf":
        # The laser in the spinning frame: the simulator's turntable pose (x up).
        q0 = (0.5, -0.5, -0.5, -0.5)
        events.append(
            (kit.START_NS - 30_000_000, "static", _transform(kit.START_NS, "spin", "laser", q0))
        )
    for sw in sweeps:
        for k in range(sw.times_ns.shape[0]):
            t = int(sw.times_ns[k, 0])
            msg = MultiEchoLaserScan(
                header=Header(stamp=_ros_time(t), frame_id="laser"),
                angle_min=float(np.deg2rad(kit.ALPHA0)),
                angle_max=float(np.deg2rad(kit.ALPHA0 + kit.STEP_DEG * (kit.STEPS - 1))),
                angle_increment=float(np.deg2rad(kit.STEP_DEG)),
                time_increment=kit.TIME_INC,
                scan_time=kit.LINE_PERIOD,
                range_min=0.1,
                range_max=30.0,
                ranges=[echoes(r) for r in sw.ranges[k]],
                intensities=[echoes(r) for r in sw.intensities[k]],
            )
            events.append((t, "line", msg))
    end = max(e[0] for e in events) + 50_000_000
    for t in range(kit.START_NS - 20_000_000, end, 10_000_000):
        phi = kit.OMEGA * (t - kit.START_NS) / kit.NS
        if mount == "joint_states":
            pose = JointState(
                header=Header(stamp=_ros_time(t)), name=["laser_spin"], position=[phi]
            )
        else:
            pose = _transform(t, "base_link", "spin", (np.cos(phi / 2), 0, 0, np.sin(phi / 2)))
        events.append((t + 1, "pose", pose))  # published just after its stamp
    events.sort(key=lambda e: e[0])
    # The library run on the same messages: the bag reader's decoding and assembly.
    assembler = MultiEchoAssembler(pose_source)
    expected = []
    for _, kind, msg in events:
        if kind == "line":
            buf = bytes_io.BytesIO()
            msg.serialize(buf)
            expected += assembler.add_line(parse_multi_echo(buf.getvalue(), cdr=False))
            continue
        if isinstance(pose_source, JointStateMount):
            pose_source.add(stamp_ns(msg.header), list(msg.name), msg.position)
        else:
            for tr in msg.transforms:
                tt, q = tr.transform.translation, tr.transform.rotation
                pose_source.add(
                    stamp_ns(tr.header),
                    tr.header.frame_id,
                    tr.child_frame_id,
                    (tt.x, tt.y, tt.z),
                    (q.w, q.x, q.y, q.z),
                    static=kind == "static",
                )
        expected += assembler.poll()
    assert len(expected) == 2  # the third half turn ends only with the stream
    try:
        wait_for(
            lambda: (
                all(p.get_num_connections() for p in pubs.values())
                and out.labelled.sub.get_num_connections()
            ),
            "the node to connect",
            node,
        )
        t0, s0 = time.monotonic(), events[0][0]
        for t, kind, msg in events:  # at the mount's pace: 40 lines and 100 poses a second
            delay = (t - s0) / 1e9 - (time.monotonic() - t0)
            if delay > 0:
                time.sleep(delay)
            pubs[kind].publish(msg)
        echoes_seen: set[int] = set()
        for a, sw in zip(expected, sweeps, strict=False):
            wait_for(lambda a=a: out.labelled.find(a.end_ns), "an assembled scan", node)
            check_scan(out, a.end_ns, a.frame_id, a.scan, Config())
            echoes_seen |= set(a.scan.echo.tolist())
            want = sw.scan()
            np.testing.assert_allclose(a.scan.xyz, want.xyz, atol=2e-5)
            np.testing.assert_array_equal(a.scan.beam, want.beam)
        assert echoes_seen == {1, 2}  # the mirror's second echoes are in
    finally:
        out.close()
        for p in pubs.values():
            p.unregister()
