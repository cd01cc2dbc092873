"""``python -m benchmarks.node``: the ROS 1 node live, against a roscore of its own.

Publishes the three 3DRef frames cycled at 10 Hz (one PointCloud2 each, the ``return``
field as echo) and simulated Hokuyo scans at the scanner's rate (one cloud per half turn),
and prints per stream: latency per scan (header stamp to the labelled cloud received here)
median and 95th percentile, scans dropped (the node's count and messages lost before it),
node memory (VmRSS, its filter processes included) after the first and after the last
scan, and whether every labelled cloud received equals ``PreFilter(config).process`` of its
scan as published (float32 positions; the 3DRef frames also against their PLY values). A
drop is a published cloud whose labelled cloud never arrived here. Per stream it also
prints where a scan's time went in the node (its ``/diagnostics`` over every scan:
reception, queue wait, decoding, filter, hand-off to the publishing thread, encoding and
publishing the labelled cloud, the other outputs after it; all but the filter, and of that
all but the wait), and the conversions of a 3DRef frame timed alone in this process
(rospy's message decoding and encoding against the node's own reading and writing of the
bytes). ``--workers`` and ``--worker-mode`` set
the node's filter workers. Needs ROS 1 (README: "Live node (ROS 1)").
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import xmlrpc.client
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.io.ros import CloudData, as_published, cloud_arrays, encode_cloud
from reflectfilter.node.convert import cloud_view, stamp_ns
from reflectfilter.node.worker import STAGES
from reflectfilter.prefilter.pipeline import PreFilter
from reflectfilter.scan import ScanTuple

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


# --- a roscore and the node as processes -----------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return int(s.getsockname()[1])


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(15)
        except ProcessLookupError:
            pass


@contextlib.contextmanager
def roscore(home: Path) -> Iterator[dict[str, str]]:
    """``roscore -p PORT`` on a free port; the environment that points at it."""
    port = _free_port()
    uri = f"http://localhost:{port}"
    env = {**os.environ, "ROS_MASTER_URI": uri, "ROS_HOME": str(home), "ROS_LOG_DIR": str(home)}
    proc = subprocess.Popen(
        ["roscore", "-p", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                state: Any = xmlrpc.client.ServerProxy(uri).getSystemState("/bench")
                if state[0] == 1:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError("roscore did not start")
            time.sleep(0.2)
        os.environ.update(ROS_MASTER_URI=uri, ROS_HOME=str(home), ROS_LOG_DIR=str(home))
        yield env
    finally:
        _stop(proc)


def rss_kb(pid: int) -> int:
    """VmRSS of the process and of its children (the node's filter processes)."""
    total = 0
    with contextlib.suppress(OSError):
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                total += int(line.split()[1])
        for task in Path(f"/proc/{pid}/task").iterdir():
            total += sum(rss_kb(int(c)) for c in (task / "children").read_text().split())
    return total


# --- one stream ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Checkpoint:
    """The figures after ``published`` clouds."""

    published: int
    received: int
    latency_median_ms: float
    latency_p95_ms: float
    dropped: int
    lost: int
    rss_kb: int
    filter_ms: str
    stages: tuple[tuple[str, str, str], ...] = ()  # (stage, median ms, p95 ms), the node's
    node_latency: str = "-"  # its own stamp-to-published median / p95


@dataclass
class Figures:
    name: str
    published: int = 0
    received: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    mismatched: int = 0
    dropped: int = 0
    lost: int = 0
    checkpoints: list[Checkpoint] = field(default_factory=list)
    equal_to_ply: bool | None = None
    wall_s: float = 0.0
    filter_ms: str = "-"
    stages: tuple[tuple[str, str, str], ...] = ()
    node_latency: str = "-"
    load: tuple[float, float] = (0.0, 0.0)
    workers: str = "-"  # the node's filter workers, as its /diagnostics say

    def checkpoint(self, rss: int) -> Checkpoint:
        lat = np.asarray(self.latencies_ms)
        c = Checkpoint(
            self.published,
            self.received,
            float(np.median(lat)) if lat.size else float("nan"),
            float(np.percentile(lat, 95)) if lat.size else float("nan"),
            self.dropped,
            self.lost,
            rss,
            self.filter_ms,
            self.stages,
            self.node_latency,
        )
        self.checkpoints.append(c)
        return c

    def row(self) -> str:
        lines = [
            f"{self.name}, filter workers {self.workers} (load average {self.load[0]:.1f} "
            f"before, {self.load[1]:.1f} after):"
        ]
        for c in self.checkpoints:
            lines.append(
                f"  after {c.published} published: {c.received} labelled received; latency per "
                f"scan (stamp to labelled cloud) median {c.latency_median_ms:.1f} ms, 95th "
                f"percentile {c.latency_p95_ms:.1f} ms; filter alone median {c.filter_ms} ms; "
                f"dropped {c.dropped} by the node + {c.lost} before it, "
                f"{c.published - c.received} labelled clouds never received here; node "
                f"memory {c.rss_kb / 1024:.1f} MB"
            )
            if c.stages:
                lines.append(
                    "    per scan in the node, median / 95th percentile ms: "
                    + ", ".join(f"{n} {m} / {p}" for n, m, p in c.stages)
                    + f"; stamp to published in the node {c.node_latency} ms"
                )
                medians = {n: m for n, m, _ in c.stages}
                with contextlib.suppress(KeyError, ValueError, ZeroDivisionError):
                    share = float(medians["filter"]) / c.latency_median_ms
                    lines.append(
                        f"    the filter's median is {100 * share:.0f} % of the latency median; "
                        f"overhead (latency minus filter) {medians['overhead']} ms, of which "
                        f"{medians['own']} ms the node's own work (all but the wait for the "
                        "filter to be free)"
                    )
        if len(self.checkpoints) >= 2:
            a, b = self.checkpoints[0].rss_kb, self.checkpoints[-1].rss_kb
            lines.append(
                f"  node memory after {self.checkpoints[-1].published} vs after "
                f"{self.checkpoints[0].published}: {100.0 * (b - a) / a:+.1f} %"
            )
        labels = "equal" if self.mismatched == 0 and self.received else f"{self.mismatched} differ"
        labels += f" ({self.received} clouds compared)"
        if self.equal_to_ply is not None:
            labels += (
                f"; the library on the PLY values: {'equal' if self.equal_to_ply else 'differ'}"
            )
        lines.append(f"  labels against the file-based run: {labels}")
        return "\n".join(lines)


class Stream:
    """Publish clouds at a rate; collect the node's labelled clouds and diagnostics."""

    def __init__(self, node_name: str, topic: str) -> None:
        import rospy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import PointCloud2

        self.rospy = rospy
        self.pub = rospy.Publisher(topic, PointCloud2, queue_size=4)
        self.expected: dict[int, NDArray[np.uint8]] = {}
        self.lock = threading.Lock()
        self.node_name = node_name
        self.figures = Figures("")
        self.status: dict[str, str] = {}
        self.sub = rospy.Subscriber(
            f"/{node_name}/labelled",
            PointCloud2,
            self._on_labelled,
            queue_size=None,
            buff_size=1 << 26,
            tcp_nodelay=True,
        )
        self.diag = rospy.Subscriber("/diagnostics", DiagnosticArray, self._on_diag)

    def _on_labelled(self, msg: Any) -> None:
        now = int(self.rospy.get_rostime().to_nsec())
        stamp = stamp_ns(msg.header)
        labels = cloud_arrays(cloud_view(msg))["label"]
        with self.lock:
            f = self.figures
            f.received += 1
            f.latencies_ms.append((now - stamp) / 1e6)
            want = self.expected.pop(stamp, None)
            if want is None or not np.array_equal(want, labels):
                f.mismatched += 1

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            if st.name.startswith(f"/{self.node_name}:"):
                with self.lock:
                    self.status = {kv.key: kv.value for kv in st.values}

    def connected(self) -> bool:
        return bool(self.pub.get_num_connections() and self.sub.get_num_connections())

    def publish(self, parts: CloudData, data: bytes, frame: str, labels: NDArray[np.uint8]) -> None:
        from sensor_msgs.msg import PointCloud2, PointField
        from std_msgs.msg import Header

        rospy = self.rospy
        stamp = rospy.get_rostime()
        with self.lock:
            self.expected[int(stamp.to_nsec())] = labels
            self.figures.published += 1
        self.pub.publish(
            PointCloud2(
                header=Header(stamp=stamp, frame_id=frame),
                height=parts.height,
                width=parts.width,
                fields=[PointField(f.name, f.offset, f.datatype, f.count) for f in parts.fields],
                is_bigendian=False,
                point_step=parts.point_step,
                row_step=parts.row_step,
                data=data,
                is_dense=False,
            )
        )

    def settle(self, timeout: float = 60.0) -> None:
        """Wait until the node has accounted for every scan published."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                st = dict(self.status)
                sent = self.figures.published
            if st:
                got = int(st["scans received"]) + int(st["messages lost before the node"])
                done = int(st["scans published"]) + int(st["scans dropped"])
                done += int(st["scans failed"])
                if got == sent and done == int(st["scans received"]):
                    break
            time.sleep(0.2)
        time.sleep(1.0)  # the last labelled clouds in flight
        with self.lock:
            self.figures.dropped = int(self.status.get("scans dropped", 0))
            self.figures.lost = int(self.status.get("messages lost before the node", 0))
            self.figures.filter_ms = self.status.get("filter median ms", "-")
            self.figures.workers = self.status.get("filter workers", "-")
            st = self.status
            self.figures.node_latency = (
                f"{st.get('latency median ms', '-')} / {st.get('latency p95 ms', '-')}"
            )
            self.figures.stages = tuple(
                (n, self.status[f"{n} median ms"], self.status[f"{n} p95 ms"])
                for n in (*STAGES, "overhead", "own")
                if f"{n} median ms" in self.status
            )

    def close(self) -> None:
        self.pub.unregister()
        self.sub.unregister()
        self.diag.unregister()


@dataclass
class Frame:
    parts: CloudData
    data: bytes  # one copy of the points, shared by the messages
    labels: NDArray[np.uint8]
    name: str


def _frame(scan: ScanTuple, cfg: Config, name: str) -> Frame:
    sent = as_published(scan)
    parts = encode_cloud(scan)
    return Frame(parts, parts.data.tobytes(), PreFilter(cfg).process(sent).labels, name)


def run_stream(
    env: dict[str, str],
    name: str,
    frames: Sequence[Frame],
    rate_hz: float,
    counts: Sequence[int],
    node_args: Sequence[str],
    log: Path,
) -> Figures:
    """Start a node, publish ``max(counts)`` clouds at ``rate_hz`` (the frames cycled), note
    the node's memory after each of ``counts``."""
    node_name = f"rf_bench_{name.split()[0].lower()}"
    topic = f"/bench_{node_name}/points"
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "reflectfilter.node.ros1",
                f"__name:={node_name}",
                f"_topics:={topic}",
                "_diagnostics_period:=0.5",
                f"_diagnostics_window:={max(counts)}",
                *node_args,
            ],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        stream = Stream(node_name, topic)
        stream.figures.name = name
        load0 = os.getloadavg()[0]
        try:
            deadline = time.monotonic() + 120
            while not stream.connected():
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"the node did not start (log: {log})")
                time.sleep(0.1)
            time.sleep(1.0)
            period = 1.0 / rate_hz
            t0 = time.monotonic()
            total = max(counts)
            for k in range(total):
                delay = t0 + k * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                f = frames[k % len(frames)]
                stream.publish(f.parts, f.data, f.name, f.labels)
                if k + 1 in counts:
                    stream.settle(timeout=30.0)
                    with stream.lock:
                        c = stream.figures.checkpoint(rss_kb(proc.pid))
                    print(f"  {name}: {c}", file=sys.stderr, flush=True)
            stream.figures.wall_s = time.monotonic() - t0
        finally:
            stream.close()
            _stop(proc)
    stream.figures.load = (load0, os.getloadavg()[0])
    return stream.figures


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.node", description=__doc__)
    p.add_argument("--frames", type=int, default=300, help="3DRef clouds for the latency")
    p.add_argument("--memory-scans", type=int, default=3000, help="3DRef clouds in all")
    p.add_argument("--rate", type=float, default=10.0, help="3DRef clouds per second")
    p.add_argument("--sim-scans", type=int, default=20, help="simulated Hokuyo scans")
    p.add_argument("--shared-data", type=Path, default=SHARED)
    p.add_argument(
        "--node-arg",
        action="append",
        default=[],
        help="a ROS argument for the node, e.g. _publish_thread:=false (repeatable)",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="the node's ~workers (default: the node's)"
    )
    p.add_argument(
        "--worker-mode",
        choices=("process", "thread"),
        default=None,
        help="the node's ~worker_mode (default: the node's)",
    )
    a = p.parse_args(argv)
    if a.workers is not None:
        a.node_arg.append(f"_workers:={a.workers}")
    if a.worker_mode is not None:
        a.node_arg.append(f"_worker_mode:={a.worker_mode}")
    missing = [m for m in ("rospy", "sensor_msgs", "diagnostic_msgs") if not _importable(m)]
    if missing or shutil.which("roscore") is None:
        print(f"ROS 1 is absent ({', '.join(missing) or 'no roscore'}): see the README")
        return 2
    import rospy

    from reflectfilter.profiles import apply_profile
    from reflectfilter.sim import SensorModel, load_scene, simulate

    results: list[Figures] = []
    with tempfile.TemporaryDirectory(prefix="rf-bench-node-") as tmp, roscore(Path(tmp)) as env:
        rospy.init_node("rf_bench", anonymous=True, disable_signals=True)
        folder = a.shared_data / "3dref"
        plys = sorted(folder.glob("*.ply")) if folder.is_dir() else []
        if plys:
            from reflectfilter.io import read_scan

            cfg = apply_profile(Config(), "hesai-qt64")
            scans = [read_scan(f) for f in plys]
            frames = [_frame(s, cfg, "hesai") for s in scans]
            equal_ply = all(
                np.array_equal(PreFilter(cfg).process(s).labels, f.labels)
                for s, f in zip(scans, frames, strict=True)
            )
            conversion = conversion_row(frames, cfg)
            counts = sorted({a.frames, max(a.frames, a.memory_scans)})
            fig = run_stream(
                env,
                f"3DRef frames at {a.rate:g} Hz",
                frames,
                a.rate,
                counts,
                ["_profile:=hesai-qt64", *a.node_arg],
                Path(tmp) / "node-3dref.log",
            )
            fig.equal_to_ply = equal_ply
            results.append(fig)
        else:
            print(f"3DRef frames absent ({folder}): skipped", file=sys.stderr)
        if a.sim_scans:
            sensor = SensorModel()
            period = sensor.turn_fraction * 60.0 / sensor.rotation_rpm  # one cloud per half turn
            cfg = Config()
            frames = [
                _frame(simulate(load_scene(n), sensor, seed=0).scan.in_sensor_frame(), cfg, "laser")
                for n in ("paper-mirror", "paper-glass")
            ]
            results.append(
                run_stream(
                    env,
                    f"Simulated Hokuyo scans every {period:g} s",
                    frames,
                    1.0 / period,
                    [a.sim_scans],
                    list(a.node_arg),
                    Path(tmp) / "node-sim.log",
                )
            )
        rospy.signal_shutdown("done")
    print(f"node arguments: {' '.join(a.node_arg) or '(defaults)'}")
    for fig in results:
        print(fig.row())
    if plys:
        print(conversion)
    return 0


def conversion_row(frames: Sequence[Frame], cfg: Config, repeat: int = 10) -> str:
    """The node's conversions of a 3DRef frame timed here, in one thread and without
    transport: what they cost when nothing else wants the CPU."""
    from sensor_msgs.msg import PointCloud2, PointField
    from std_msgs.msg import Header

    from reflectfilter.node.convert import cloud_scan, labelled_cloud, marker_specs, valid_cloud

    def msg_of(parts: CloudData, data: bytes) -> Any:
        return PointCloud2(
            header=Header(frame_id="hesai"),
            height=parts.height,
            width=parts.width,
            fields=[PointField(f.name, f.offset, f.datatype, f.count) for f in parts.fields],
            is_bigendian=False,
            point_step=parts.point_step,
            row_step=parts.row_step,
            data=data,
            is_dense=False,
        )

    times: dict[str, list[float]] = {}

    def timed(name: str, fn: Any) -> Any:
        t0 = time.perf_counter()
        out = fn()
        times.setdefault(name, []).append((time.perf_counter() - t0) * 1e3)
        return out

    import io

    from reflectfilter.node.convert import wire_cloud, wire_cloud_parts

    def wire_write(parts: CloudData) -> None:
        buff = io.BytesIO()
        for part in wire_cloud_parts(0, 0, "hesai", parts):
            buff.write(part)

    for f in frames:
        raw = io.BytesIO()
        msg_of(f.parts, f.data).serialize(raw)
        received = raw.getvalue()
        scan0, _ = cloud_scan(cloud_view(msg_of(f.parts, f.data)))
        result = PreFilter(cfg).process(scan0)
        labelled0 = result.labelled_scan(scan0)
        for _ in range(repeat):
            # rospy's own message decoding and encoding, as the node did before it read and
            # wrote the bytes itself (the "wire" figures)
            msg = timed("rospy decode", lambda r=received: PointCloud2().deserialize(r))
            timed("wire read", lambda r=received: wire_cloud(r))
            view = cloud_view(msg)
            timed("decode", lambda view=view: cloud_scan(view))
            lab = timed(
                "encode",
                lambda view=view, lab0=labelled0, res=result: (
                    labelled_cloud(lab0, None, view),
                    valid_cloud(lab0, view),
                    marker_specs(res.objects),
                )[0],
            )
            out = msg_of(lab, lab.data.tobytes())
            timed("rospy encode", lambda out=out: out.serialize(io.BytesIO()))
            timed("wire write", lambda lab=lab: wire_write(lab))
    return "3DRef frame conversions in one thread, no transport, median ms: " + ", ".join(
        f"{k} {np.median(v):.2f}" for k, v in times.items()
    )


def _importable(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is not None


if __name__ == "__main__":
    sys.exit(main())
