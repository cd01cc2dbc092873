"""The ROS 1 node with two filter workers against a real roscore: the labels of the
library, stamps and frames carried, the order received kept, drops counted, no process left.

The node runs as its own process; this test process publishes clouds faster than one
filter run takes, so that both workers filter at once. The labels expected are those of
``PreFilter(config).process`` on the scan the published bytes decode to.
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
from reflectfilter.io.ros import CloudData, cloud_arrays, encode_cloud
from reflectfilter.node.convert import cloud_view, stamp_ns
from reflectfilter.prefilter.pipeline import PreFilter
from reflectfilter.scan import ScanTuple

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import ros_messages
from ros_messages import as_sent, to_msg

TIMEOUT = 240.0  # s: a loaded 2-core machine; never a figure the test asserts


@pytest.fixture(scope="module")
def sim_scans() -> list[ScanTuple]:
    from reflectfilter.sim import load_scene, simulate

    return [
        simulate(load_scene(name), seed=0).scan.in_sensor_frame()
        for name in ("paper-mirror", "paper-glass")
    ]


class Labelled:
    """The node's labelled clouds in the order they arrive, and its latest /diagnostics."""

    def __init__(self, name: str) -> None:
        import rospy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import PointCloud2

        self.items: list[Any] = []
        self.status: dict[str, str] = {}
        self.lock = threading.Lock()
        self.name = name
        self.sub = rospy.Subscriber(
            f"/{name}/labelled", PointCloud2, self._on, queue_size=None, buff_size=1 << 26
        )
        self.diag = rospy.Subscriber("/diagnostics", DiagnosticArray, self._on_diag)

    def _on(self, msg: Any) -> None:
        with self.lock:
            self.items.append(msg)

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            if st.name.startswith(f"/{self.name}:"):
                with self.lock:
                    self.status = {kv.key: kv.value for kv in st.values}

    def taken_in(self, sent: int) -> bool:
        """The node has received, or counted lost, every scan sent."""
        with self.lock:
            st = dict(self.status)
        return (
            bool(st)
            and int(st["scans received"]) + int(st["messages lost before the node"]) == sent
        )

    def settled(self, sent: int) -> bool:
        """Every scan sent is accounted for by the node and its labelled clouds are here."""
        with self.lock:
            st, got = dict(self.status), len(self.items)
        if not st:
            return False
        received = int(st["scans received"])
        done = int(st["scans published"]) + int(st["scans dropped"]) + int(st["scans failed"])
        return (
            received + int(st["messages lost before the node"]) == sent
            and done == received
            and got == int(st["scans published"])
        )

    def close(self) -> None:
        self.sub.unregister()
        self.diag.unregister()


def wait_for(what: Callable[[], Any], message: str, node: Any) -> Any:
    return ros_messages.wait_for(what, message, node, TIMEOUT)


def children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out += [int(c) for c in text]
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _empty() -> CloudData:
    parts = encode_cloud(ScanTuple.from_arrays(np.zeros((1, 3)), intensity=[1.0], echo=[1]))
    return CloudData(parts.fields, parts.point_step, 1, 0, parts.data[:0])


@pytest.mark.parametrize("mode", ["process", "thread"])
def test_two_workers_labels_headers_order_and_a_failed_scan(
    start_node: Any, publisher: Any, sim_scans: list[ScanTuple], mode: str
) -> None:
    """Clouds 4 ms apart, much faster than one filter run: both workers filter at once;
    every labelled cloud equals the library's labels for its scan, carries its stamp and
    frame, and they arrive in the order published. An empty cloud fails in its worker, is
    counted, and the scans after it go out. With processes, stopping the node leaves none."""
    name = f"rftw1_{mode}"
    pub = publisher(f"/{name}/points")
    out = Labelled(name)
    node = start_node(
        name,
        f"_topics:=/{name}/points",
        "_workers:=2",
        f"_worker_mode:={mode}",
        "_queue_size:=40",
        "_diagnostics_period:=0.2",
    )
    cfg = Config()
    expected = [PreFilter(cfg).process(as_sent(s)).labels for s in sim_scans]
    clouds = [encode_cloud(s, (1, len(s))) for s in sim_scans]
    sent: list[tuple[int, str, int]] = []  # stamp, frame, which scan (-1: empty)
    try:
        wait_for(
            lambda: pub.get_num_connections() and out.sub.get_num_connections(),
            "the node to connect",
            node,
        )
        for k in range(12):
            which = -1 if k == 5 else k % 2
            if which < 0:
                # The node's input queue holds two messages and drops the oldest: the empty
                # one is sent into a drained queue and the burst goes on once it is taken in,
                # so that it cannot be the one lost. (A lost last message shows only in the
                # seq of a later one, hence a bounded wait here.)
                drained = partial(out.taken_in, len(sent))
                ros_messages.wait_for(drained, "", node, 10.0, fail=False)
            stamp, frame = (1_700_000_000 + k) * 10**9 + 1000 * k, f"laser_{k}"
            pub.publish(to_msg(_empty() if which < 0 else clouds[which], stamp, frame))
            sent.append((stamp, frame, which))
            if which < 0:
                wait_for(lambda: out.taken_in(len(sent)), "the node to take in the empty", node)
            time.sleep(0.004)
        wait_for(lambda: out.settled(len(sent)), "the node to account for every scan", node)
        st = dict(out.status)
        assert st["filter workers"] == f"2 ({mode})"
        assert (st["scans failed"], st["scans dropped"]) == ("1", "0")
        assert int(st["scans published"]) + int(st["messages lost before the node"]) == 11
        with out.lock:
            got = list(out.items)
        stamps = [stamp_ns(m.header) for m in got]
        assert stamps == sorted(stamps)  # the order published, never a newer one first
        by_stamp = {s: (f, w) for s, f, w in sent}
        assert sent[5][0] not in stamps
        for msg in got:
            frame, which = by_stamp[stamp_ns(msg.header)]
            assert msg.header.frame_id == frame
            labels = cloud_arrays(cloud_view(msg))["label"]
            np.testing.assert_array_equal(labels, expected[which])
        assert {2, 3} <= set(np.concatenate([cloud_arrays(cloud_view(m))["label"] for m in got]))
        kids = children(node.proc.pid)
        if mode == "process":
            assert len(kids) >= 2  # the two filter processes
    finally:
        out.close()
    node.stop()
    assert node.proc.returncode == 0, node.output()[-2000:]
    deadline = time.monotonic() + 30
    while any(alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(k) for k in kids), "a filter process outlived the node"


def test_two_workers_both_busy_drop_the_oldest_and_count_it(
    start_node: Any, publisher: Any, sim_scans: list[ScanTuple]
) -> None:
    """A burst far faster than two workers filter, queue of one: scans are dropped and
    counted, every scan is accounted for, and what is published is in order and equal to
    the library's labels."""
    name = "rftw2"
    pub = publisher(f"/{name}/points")
    out = Labelled(name)
    node = start_node(
        name,
        f"_topics:=/{name}/points",
        "_workers:=2",
        "_queue_size:=1",
        "_diagnostics_period:=0.2",
    )
    expected = PreFilter(Config()).process(as_sent(sim_scans[0])).labels
    msgs = [to_msg(encode_cloud(sim_scans[0]), 10**9 * (k + 1), "laser") for k in range(30)]
    try:
        wait_for(
            lambda: pub.get_num_connections() and out.sub.get_num_connections(),
            "the node to connect",
            node,
        )
        for msg in msgs:
            pub.publish(msg)  # as fast as rospy serialises
        wait_for(lambda: out.settled(len(msgs)), "the node to account for every scan", node)
        st = dict(out.status)
        assert int(st["scans dropped"]) > 0 and st["scans failed"] == "0"
        with out.lock:
            got = list(out.items)
        stamps = [stamp_ns(m.header) for m in got]
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
        assert len(got) == int(st["scans published"]) >= 2
        for msg in got:
            np.testing.assert_array_equal(cloud_arrays(cloud_view(msg))["label"], expected)
    finally:
        out.close()
