"""ROS 1 and ROS 2 bags (with ``rosbags``, no ROS needed): scans out, filtered bags back.

Supported bags: ROS 1 ``.bag`` files and ROS 2 bag folders (``sqlite3`` or ``mcap``
storage; a bare ``.db3``/``.mcap`` file reads too). Scan sources (:class:`SourceSpec`):

- ``cloud``: one ``sensor_msgs/PointCloud2`` topic holding all echoes of its pulses
  (fields echo/return and beam, or ring and a time or column index to pair by);
- ``dual``: two PointCloud2 topics of one dual-return lidar, one organised cloud per return,
  paired by header stamp and then by point index (as Ouster drivers publish them);
- ``multiecho``: ``sensor_msgs/MultiEchoLaserScan`` lines of a rotating mount, assembled into
  3D scans over half a turn, the mount pose taken from ``/tf`` or ``/joint_states``
  (:mod:`reflectfilter.io.multiecho`).

Topics are guessed from the bag when not given (:func:`guess_source`, shown by
``reflectfilter info BAG``). Everything streams: one message is in memory at a time, plus
the lines of the scan being assembled.

:func:`filter_bag` copies every input message unchanged (same raw bytes, time, connection
metadata) and adds, per scan, ``<prefix>/labelled`` (PointCloud2 with ``label`` and
``rx ry rz``), ``<prefix>/valid`` (the points a map keeps: labels valid and behind_glass)
and ``<prefix>/objects`` (visualization_msgs/MarkerArray: one outline and one translucent
fill per found object, after a DELETEALL), stamped and framed as the scan, written at the
bag time of the message that completed it. A message that cannot be decoded is reported
(topic and time), counted, copied through, and the run goes on. The output bag appears
whole at the end or not at all.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from types import ModuleType
from typing import Any, Literal

import numpy as np
import yaml

from reflectfilter.errors import ConfigError, MissingExtraError, OutputError, ScanFormatError
from reflectfilter.io import ECHO_NAMES
from reflectfilter.io.multiecho import (
    AssembledScan,
    JointStateMount,
    MountGeometry,
    MultiEchoAssembler,
    TfMount,
)
from reflectfilter.io.ros import (
    MessageDecodeError,
    cloud_to_scan,
    dual_clouds_to_scan,
    encode_cloud,
    object_markers,
    parse_multi_echo,
    stamp_of,
    valid_cloud_scan,
)
from reflectfilter.io.sources import ScanKey
from reflectfilter.scan import ScanTuple

__all__ = [
    "BagFormat",
    "BagInfo",
    "BagScan",
    "BagScans",
    "BagSummary",
    "Problem",
    "SourceSpec",
    "TopicSummary",
    "bag_format",
    "bag_info",
    "filter_bag",
    "format_info",
    "guess_source",
    "is_bag",
    "iter_bag_scans",
    "write_cloud_bag",
]

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
MULTIECHO = "sensor_msgs/msg/MultiEchoLaserScan"
JOINTSTATE = "sensor_msgs/msg/JointState"
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
MARKERARRAY = "visualization_msgs/msg/MarkerArray"
DEFAULT_PREFIX = "/reflectfilter"
_NS = 1_000_000_000
#: Suffix pairs that name the two returns of one dual-return lidar.
_DUAL_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("", "2"),
    ("_first", "_last"),
    ("_strongest", "_last"),
    ("_strongest", "_second"),
    ("_1", "_2"),
    ("/first", "/last"),
    ("/strongest", "/last"),
)


def _rosbags() -> ModuleType:
    """The rosbags package, or the error that says how to install it."""
    try:
        import rosbags.highlevel
        import rosbags.rosbag1
        import rosbags.rosbag2
        import rosbags.typesys
    except ImportError:
        raise MissingExtraError("rosbags", "bags") from None
    return rosbags


class BagFormat(StrEnum):
    """Container of a bag: ROS 1, or ROS 2 with sqlite3 or MCAP storage."""

    ROS1 = "ros1"
    SQLITE3 = "sqlite3"
    MCAP = "mcap"

    @property
    def is2(self) -> bool:
        return self is not BagFormat.ROS1


def is_bag(path: str | os.PathLike[str]) -> bool:
    """True for a ROS 1 ``.bag``, a ROS 2 bag folder (with metadata.yaml), ``.db3``, ``.mcap``."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.suffix.lower() in (".bag", ".db3", ".mcap")


def bag_format(path: str | os.PathLike[str]) -> BagFormat:
    """The format of an existing bag."""
    p = Path(path)
    if p.is_dir():
        meta = p / "metadata.yaml"
        try:
            doc = yaml.safe_load(meta.read_text(encoding="utf-8"))
            storage = str(doc["rosbag2_bagfile_information"]["storage_identifier"])
        except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
            raise ScanFormatError(f"{p}: not a readable ROS 2 bag folder ({exc})") from None
        try:
            return BagFormat(storage)
        except ValueError:
            raise ScanFormatError(f"{p}: unsupported bag storage '{storage}'") from None
    suffix = p.suffix.lower()
    formats = {".bag": BagFormat.ROS1, ".db3": BagFormat.SQLITE3, ".mcap": BagFormat.MCAP}
    if suffix not in formats:
        raise ScanFormatError(f"{p}: not a bag (expected .bag, a ROS 2 bag folder, .db3, .mcap)")
    return formats[suffix]


def _default_store(rb: ModuleType, is2: bool, distro: str | None = None) -> Any:
    """The typestore for messages this module writes (and for bags without definitions)."""
    stores = rb.typesys.Stores
    store = stores.ROS1_NOETIC
    if is2:
        store = stores.ROS2_HUMBLE
        with contextlib.suppress(ValueError):
            if distro:
                store = stores(f"ros2_{distro.lower()}")
    ts = rb.typesys.get_typestore(store)
    if "tf2_msgs/msg/TFMessage" not in ts.fielddefs:
        # The noetic store lacks tf2_msgs; its definition is one line.
        ts.register(
            rb.typesys.get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return ts


@contextlib.contextmanager
def _open_reader(path: Path) -> Iterator[Any]:
    rb = _rosbags()
    if not path.exists():
        raise ScanFormatError(f"{path}: no such file or folder")
    fmt = bag_format(path)
    try:
        reader = rb.highlevel.AnyReader([path], default_typestore=_default_store(rb, fmt.is2))
        reader.open()
    except Exception as exc:  # rosbags raises many kinds on a broken bag
        raise ScanFormatError(f"{path}: cannot read bag ({_reason(exc)})") from None
    try:
        yield reader
    finally:
        with contextlib.suppress(Exception):
            reader.close()


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


# --- what is in a bag ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TopicSummary:
    """One topic: its type, message count and, for clouds, the first message's layout."""

    name: str
    msgtype: str
    count: int
    fields: tuple[str, ...] = ()
    size: tuple[int, int] | None = None  # (height, width) of the first cloud
    frame_id: str | None = None

    @property
    def has_echo(self) -> bool:
        return any(f in ECHO_NAMES for f in self.fields)


@dataclass(frozen=True, slots=True)
class SourceSpec:
    """Which topics make the scans, and how."""

    kind: Literal["cloud", "dual", "multiecho"]
    topics: tuple[str, ...]
    mount: Literal["tf", "joint_states"] | None = None
    mount_topics: tuple[str, ...] = ()
    joint: str | None = None
    fixed_frame: str | None = None
    reason: str = ""

    def describe(self) -> str:
        text = f"{self.kind}: {', '.join(self.topics)}"
        if self.kind == "multiecho":
            text += f" (mount from {', '.join(self.mount_topics)}"
            text += f", joint {self.joint})" if self.joint else ")"
        return text + (f" — {self.reason}" if self.reason else "")


@dataclass(frozen=True, slots=True)
class BagInfo:
    path: Path
    format: BagFormat
    start_ns: int
    end_ns: int
    message_count: int
    topics: tuple[TopicSummary, ...]
    source: SourceSpec | None
    source_error: str | None = None

    @property
    def duration_s(self) -> float:
        return max(self.end_ns - self.start_ns, 0) / _NS


def _summaries(reader: Any) -> list[TopicSummary]:
    out: list[TopicSummary] = []
    for name, info in sorted(reader.topics.items()):
        msgtype = str(info.msgtype or "")
        fields: tuple[str, ...] = ()
        size = frame = None
        if msgtype == POINTCLOUD2 and info.msgcount:
            # One message tells the layout; reading it costs one chunk.
            with contextlib.suppress(Exception):
                _, _, raw = next(iter(reader.messages(connections=info.connections)))
                msg = reader.deserialize(raw, msgtype)
                fields = tuple(str(f.name) for f in msg.fields)
                size, frame = (int(msg.height), int(msg.width)), str(msg.header.frame_id)
        out.append(TopicSummary(name, msgtype, int(info.msgcount), fields, size, frame))
    return out


def bag_info(
    path: str | os.PathLike[str],
    topics: Sequence[str] = (),
    joint: str | None = None,
    fixed_frame: str | None = None,
) -> BagInfo:
    """Topics, counts, times of a bag, and the scan source :func:`filter_bag` would use."""
    p = Path(path)
    fmt = bag_format(p)
    with _open_reader(p) as reader:
        summaries = _summaries(reader)
        start, end, count = int(reader.start_time), int(reader.end_time), int(reader.message_count)
    spec: SourceSpec | None = None
    error: str | None = None
    try:
        spec = guess_source(summaries, topics, joint=joint, fixed_frame=fixed_frame)
    except ScanFormatError as exc:
        error = str(exc)
    if count == 0:
        start = end = 0
    return BagInfo(p, fmt, start, end, count, tuple(summaries), spec, error)


def format_info(info: BagInfo) -> str:
    """The text of ``reflectfilter info BAG``."""
    lines = [
        f"{info.path}: {info.format.value} bag, {info.message_count} messages, "
        f"{info.duration_s:.1f} s",
    ]
    width = max((len(t.name) for t in info.topics), default=5)
    for t in info.topics:
        line = f"  {t.name:<{width}}  {t.count:>7}  {t.msgtype}"
        if t.fields:
            size = f"{t.size[0]}x{t.size[1]}" if t.size else ""
            line += f"  [{' '.join(t.fields)}] {size}"
        lines.append(line)
    if info.source is not None:
        lines.append(f"scan source: {info.source.describe()}")
    else:
        lines.append(f"scan source: none ({info.source_error})")
    return "\n".join(lines)


def _dual_partner(name: str, clouds: dict[str, TopicSummary]) -> str | None:
    for a, b in _DUAL_SUFFIXES:
        if (not a or name.endswith(a)) and (base := name[: len(name) - len(a)]) + b in clouds:
            other = clouds[base + b]
            mine = clouds[name]
            if other.name != name and other.size == mine.size and mine.size is not None:
                return other.name
    return None


def guess_source(
    topics: Sequence[TopicSummary],
    requested: Sequence[str] = (),
    *,
    joint: str | None = None,
    fixed_frame: str | None = None,
    prefix: str = DEFAULT_PREFIX,
) -> SourceSpec:
    """The scan source: the topics asked for, or the best guess from the bag's topics.

    Without ``requested``, in order: a PointCloud2 with an echo field; MultiEchoLaserScan
    lines (with /tf or /joint_states); two same-sized PointCloud2 topics named as a pair
    (``points``/``points2``, ``_first``/``_last``, ...); any PointCloud2 (``ring`` first).
    """
    by_name = {t.name: t for t in topics}
    ours = prefix.rstrip("/") + "/"
    usable = [t for t in topics if not t.name.startswith(ours)]
    clouds = {t.name: t for t in usable if t.msgtype == POINTCLOUD2}
    lines = [t for t in usable if t.msgtype == MULTIECHO]
    for name in requested:
        if name not in by_name:
            raise ScanFormatError(f"topic '{name}' is not in the bag")
    if requested:
        kinds = {by_name[n].msgtype for n in requested}
        if len(requested) == 1 and kinds == {POINTCLOUD2}:
            return SourceSpec("cloud", tuple(requested), reason="as asked")
        if len(requested) == 1 and kinds == {MULTIECHO}:
            return _with_mount(by_name[requested[0]], usable, joint, fixed_frame, "as asked")
        if len(requested) == 2 and kinds == {POINTCLOUD2}:
            return SourceSpec("dual", tuple(requested), reason="as asked: one cloud per return")
        raise ScanFormatError(
            "topics must be one PointCloud2, one MultiEchoLaserScan, or two PointCloud2 "
            f"(one per return); got {', '.join(f'{n} ({by_name[n].msgtype})' for n in requested)}"
        )
    echo_clouds = sorted((t for t in clouds.values() if t.has_echo), key=lambda t: -t.count)
    if echo_clouds:
        t = echo_clouds[0]
        return SourceSpec("cloud", (t.name,), reason="the PointCloud2 with an echo field")
    if lines:
        best = max(lines, key=lambda t: t.count)
        return _with_mount(best, usable, joint, fixed_frame, "MultiEchoLaserScan lines")
    for name in sorted(clouds):
        partner = _dual_partner(name, clouds)
        if partner is not None:
            return SourceSpec(
                "dual", (name, partner), reason="two same-sized clouds named as returns"
            )
    if clouds:
        ranked = sorted(clouds.values(), key=lambda t: ("ring" not in t.fields, -t.count, t.name))
        return SourceSpec(
            "cloud", (ranked[0].name,), reason="no echo field: echoes paired by direction"
        )
    raise ScanFormatError("the bag has no PointCloud2 or MultiEchoLaserScan topic")


def _with_mount(
    line: TopicSummary,
    usable: Sequence[TopicSummary],
    joint: str | None,
    fixed_frame: str | None,
    reason: str,
) -> SourceSpec:
    tf = tuple(sorted(t.name for t in usable if t.msgtype in TF_TYPES))
    js = [t.name for t in usable if t.msgtype == JOINTSTATE]
    if joint is not None or (js and not tf):
        if not js:
            raise ScanFormatError("a joint was given but the bag has no JointState topic")
        topic = "/joint_states" if "/joint_states" in js else js[0]
        return SourceSpec(
            "multiecho", (line.name,), "joint_states", (topic,), joint, fixed_frame, reason
        )
    if tf:
        return SourceSpec("multiecho", (line.name,), "tf", tf, None, fixed_frame, reason)
    raise ScanFormatError(
        f"MultiEchoLaserScan topic {line.name} needs the mount angle: the bag has no /tf "
        "or JointState topic"
    )


# --- the scan stream -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Problem:
    """A message that could not be used (``kind`` "decode"), or a line, cloud or scan that
    could not be placed, paired or filtered ("pose", "pair", "scan")."""

    topic: str
    time_ns: int
    reason: str
    kind: Literal["decode", "pose", "pair", "scan"] = "decode"

    def __str__(self) -> str:
        return f"{self.topic} at {self.time_ns / _NS:.6f} s: {self.reason}"


@dataclass(frozen=True, slots=True)
class BagScan:
    """One scan of a bag, with what is needed to publish results beside it."""

    key: ScanKey
    scan: ScanTuple
    frame_id: str
    stamp_ns: int
    layout: tuple[int, int] | None = None  # (height, width) of an organised input cloud


class _Decoder:
    """Turns the messages of the source topics into scans."""

    topics: frozenset[str] = frozenset()

    def __init__(self, bag: BagScans) -> None:
        self.bag = bag

    def feed(self, topic: str, msgtype: str, t: int, raw: bytes) -> list[BagScan]:
        raise NotImplementedError

    def finish(self) -> list[BagScan]:
        return []


class _CloudDecoder(_Decoder):
    def __init__(self, bag: BagScans) -> None:
        super().__init__(bag)
        self.topics = frozenset(bag.spec.topics)

    def feed(self, topic: str, msgtype: str, t: int, raw: bytes) -> list[BagScan]:
        msg = self.bag.deserialize(raw, msgtype)
        scan = cloud_to_scan(msg)
        layout = (int(msg.height), int(msg.width)) if int(msg.height) > 1 else None
        return [
            self.bag.make_scan(topic, scan, str(msg.header.frame_id), stamp_of(msg.header), layout)
        ]


class _DualDecoder(_Decoder):
    """Pairs the two returns' clouds by header stamp (within ``tolerance_ns``)."""

    def __init__(self, bag: BagScans, tolerance_ns: int = 1_000_000, keep: int = 8) -> None:
        super().__init__(bag)
        self.first, self.second = bag.spec.topics
        self.topics = frozenset(bag.spec.topics)
        self.tolerance_ns = tolerance_ns
        self.waiting: dict[str, deque[tuple[int, Any]]] = {
            self.first: deque(),
            self.second: deque(),
        }
        self.keep = keep

    def feed(self, topic: str, msgtype: str, t: int, raw: bytes) -> list[BagScan]:
        msg = self.bag.deserialize(raw, msgtype)
        stamp = stamp_of(msg.header)
        other = self.second if topic == self.first else self.first
        queue = self.waiting[other]
        while queue and queue[0][0] < stamp - self.tolerance_ns:
            old, _ = queue.popleft()
            self.bag.problem(other, old, "no cloud of the other return with its stamp", "pair")
        if queue and abs(queue[0][0] - stamp) <= self.tolerance_ns:
            _, partner = queue.popleft()
            first, second = (msg, partner) if topic == self.first else (partner, msg)
            scan = dual_clouds_to_scan(first, second)
            frame = str(first.header.frame_id)
            return [self.bag.make_scan(self.first, scan, frame, stamp_of(first.header))]
        mine = self.waiting[topic]
        mine.append((stamp, msg))
        if len(mine) > self.keep:
            old, _ = mine.popleft()
            self.bag.problem(topic, old, "no cloud of the other return with its stamp", "pair")
        return []

    def finish(self) -> list[BagScan]:
        for topic, queue in self.waiting.items():
            for stamp, _ in queue:
                self.bag.problem(
                    topic, stamp, "no cloud of the other return with its stamp", "pair"
                )
            queue.clear()
        return []


class _MultiEchoDecoder(_Decoder):
    def __init__(self, bag: BagScans) -> None:
        super().__init__(bag)
        spec = bag.spec
        self.line_topic = spec.topics[0]
        self.mount_topics = frozenset(spec.mount_topics)
        self.topics = frozenset((*spec.topics, *spec.mount_topics))
        self.mount: JointStateMount | TfMount
        if spec.mount == "joint_states":
            self.mount = JointStateMount(bag.geometry, spec.joint)
        else:
            self.mount = TfMount(spec.fixed_frame)
        self.assembler = MultiEchoAssembler(self.mount, turn_deg=bag.turn_deg)

    def feed(self, topic: str, msgtype: str, t: int, raw: bytes) -> list[BagScan]:
        if topic == self.line_topic:
            try:
                line = parse_multi_echo(raw, cdr=self.bag.format.is2)
            except MessageDecodeError:
                raise
            except Exception as exc:  # anything else a garbled message triggers
                raise MessageDecodeError(
                    f"cannot decode MultiEchoLaserScan ({_reason(exc)})"
                ) from None
            done = self.assembler.add_line(line)
        elif isinstance(self.mount, TfMount):
            msg = self.bag.deserialize(raw, msgtype)
            static = topic.rstrip("/").endswith("tf_static")
            for tr in msg.transforms:  # a handful of transforms per message
                tt, q = tr.transform.translation, tr.transform.rotation
                self.mount.add(
                    stamp_of(tr.header),
                    str(tr.header.frame_id),
                    str(tr.child_frame_id),
                    (tt.x, tt.y, tt.z),
                    (q.w, q.x, q.y, q.z),
                    static=static,
                )
            done = self.assembler.poll()
        else:
            msg = self.bag.deserialize(raw, msgtype)
            stamp = stamp_of(msg.header) or t
            self.mount.add(stamp, [str(n) for n in msg.name], np.asarray(msg.position))
            done = self.assembler.poll()
        return self._scans(done)

    def finish(self) -> list[BagScan]:
        return self._scans(self.assembler.flush())

    def _scans(self, done: list[AssembledScan]) -> list[BagScan]:
        for stamp, reason in self.assembler.problems:
            self.bag.problem(self.line_topic, stamp, reason, "pose")
        self.assembler.problems.clear()
        return [self.bag.make_scan(self.line_topic, a.scan, a.frame_id, a.end_ns) for a in done]


class BagScans:
    """A bag opened as a stream of its messages and the scans they make.

    >>> # with BagScans("run.bag") as bag:
    >>> #     for conn, t, raw, scans in bag.stream(): ...
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        spec: SourceSpec | None = None,
        *,
        topics: Sequence[str] = (),
        joint: str | None = None,
        fixed_frame: str | None = None,
        geometry: MountGeometry | None = None,
        turn_deg: float = 180.0,
        prefix: str = DEFAULT_PREFIX,
    ) -> None:
        self.path = Path(path)
        self.format = bag_format(self.path)
        self.geometry = geometry
        self.turn_deg = turn_deg
        self.prefix = prefix
        self._requested = (tuple(topics), joint, fixed_frame)
        self.spec: SourceSpec = spec  # type: ignore[assignment]  # set on open when None
        self.problems: list[Problem] = []
        self.scans = 0
        self.on_problem: Callable[[Problem], None] | None = None
        self._stack = contextlib.ExitStack()
        self.reader: Any = None
        self.topics: list[TopicSummary] = []

    def __enter__(self) -> BagScans:
        self.reader = self._stack.enter_context(_open_reader(self.path))
        try:
            if self.spec is None:
                self.topics = _summaries(self.reader)
                topics, joint, fixed = self._requested
                self.spec = guess_source(
                    self.topics, topics, joint=joint, fixed_frame=fixed, prefix=self.prefix
                )
            decoders: dict[str, type[_Decoder]] = {
                "cloud": _CloudDecoder,
                "dual": _DualDecoder,
                "multiecho": _MultiEchoDecoder,
            }
            self.decoder = decoders[self.spec.kind](self)
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()

    @property
    def message_count(self) -> int:
        return int(self.reader.message_count)

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        try:
            ts = self.reader.typestore
            if self.format.is2:
                return ts.deserialize_cdr(raw, msgtype)
            return ts.deserialize_ros1(raw, msgtype)
        except Exception as exc:  # generated deserializers raise anything on garbage
            raise MessageDecodeError(f"cannot deserialize {msgtype} ({_reason(exc)})") from None

    def problem(
        self,
        topic: str,
        time_ns: int,
        reason: str,
        kind: Literal["decode", "pose", "pair", "scan"] = "decode",
    ) -> None:
        p = Problem(topic, time_ns, reason, kind)
        self.problems.append(p)
        if self.on_problem is not None:
            self.on_problem(p)

    def make_scan(
        self,
        topic: str,
        scan: ScanTuple,
        frame_id: str,
        stamp_ns: int,
        layout: tuple[int, int] | None = None,
    ) -> BagScan:
        key = ScanKey(str(self.path), self.scans, topic, stamp_ns)
        self.scans += 1
        return BagScan(key, scan, frame_id, stamp_ns, layout)

    def stream(self) -> Iterator[tuple[Any, int, bytes | None, list[BagScan]]]:
        """Every message in bag order as ``(connection, time_ns, raw, scans)``, where
        ``scans`` are those the message completed; last, ``(None, t, None, scans)`` with
        what the end of the stream completes."""
        wanted = self.decoder.topics
        last = 0
        messages = iter(self.reader.messages())
        while True:
            try:
                conn, t, raw = next(messages)
            except StopIteration:
                break
            except Exception as exc:  # only the reader's own errors land here
                raise ScanFormatError(f"{self.path}: bag is corrupt ({_reason(exc)})") from None
            last = t
            scans: list[BagScan] = []
            if conn.topic in wanted:
                try:
                    scans = self.decoder.feed(conn.topic, conn.msgtype, t, raw)
                except MessageDecodeError as exc:
                    self.problem(conn.topic, t, str(exc))
            yield conn, t, raw, scans
        tail = self.decoder.finish()
        yield None, last, None, tail


def iter_bag_scans(
    path: str | os.PathLike[str], **options: Any
) -> Iterator[tuple[ScanKey, ScanTuple]]:
    """The scans of a bag, one at a time (options as :class:`BagScans`)."""
    with BagScans(path, **options) as bag:
        for _, _, _, scans in bag.stream():
            for s in scans:
                yield s.key, s.scan


# --- writing ---------------------------------------------------------------------------------


@contextlib.contextmanager
def _atomic_bag(dst: Path, folder: bool) -> Iterator[Path]:
    """A fresh path where the writer creates the bag; it replaces ``dst`` only at the end.

    The bag is built inside a temporary folder beside ``dst`` under ``dst``'s own name (a
    ROS 2 bag names its storage file after its folder), then renamed into place.
    """
    dst = dst.absolute()
    if dst.exists():
        if folder and not (dst.is_dir() and (dst / "metadata.yaml").is_file()):
            raise OutputError(f"{dst}: exists and is not a ROS 2 bag folder; not replacing it")
        if not folder and dst.is_dir():
            raise OutputError(f"{dst}: is a folder; a ROS 1 bag is a file")
    try:
        tmp = Path(tempfile.mkdtemp(dir=dst.parent, prefix=f".{dst.name}.", suffix=".tmp"))
    except OSError as exc:
        raise OutputError(f"{dst}: cannot write ({exc.strerror or exc})") from None
    try:
        inner = tmp / dst.name
        yield inner
        if folder and dst.exists():
            old = tmp / f"{dst.name}.old"
            os.replace(dst, old)
            os.replace(inner, dst)
        else:
            os.replace(inner, dst)
    except OSError as exc:
        raise OutputError(f"{dst}: cannot write ({exc.strerror or exc})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class _Writer:
    """A rosbags writer with connection bookkeeping: copies keep their metadata."""

    def __init__(self, rb: ModuleType, fmt: BagFormat, path: Path, store: Any) -> None:
        self.rb, self.fmt, self.store = rb, fmt, store
        if fmt.is2:
            plugin = (
                rb.rosbag2.StoragePlugin.MCAP
                if fmt is BagFormat.MCAP
                else rb.rosbag2.StoragePlugin.SQLITE3
            )
            version = getattr(rb.rosbag2.Writer, "VERSION_LATEST", 8)
            self.writer = rb.rosbag2.Writer(path, version=version, storage_plugin=plugin)
        else:
            self.writer = rb.rosbag1.Writer(path)
        self.copies: dict[tuple[Any, ...], Any] = {}

    def open(self) -> None:
        self.writer.open()

    def close(self) -> None:
        self.writer.close()

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            abort = getattr(self.writer, "abort", None)
            if abort is not None:
                abort()

    def copy_of(self, conn: Any, reader_store: Any) -> Any:
        key = (conn.topic, conn.msgtype, conn.msgdef, conn.digest, repr(conn.ext))
        out = self.copies.get(key)
        if out is not None:
            return out
        w = self.writer
        have_def = conn.msgdef.data and conn.digest and conn.msgdef.format.name != "NONE"
        if self.fmt.is2:
            defs: dict[str, Any] = (
                {"msgdef": conn.msgdef.data, "rihs01": conn.digest}
                if have_def
                else {"typestore": reader_store}
            )
            out = w.add_connection(
                conn.topic,
                conn.msgtype,
                serialization_format=conn.ext.serialization_format,
                offered_qos_profiles=conn.ext.offered_qos_profiles,
                **defs,
            )
        else:
            defs = (
                {"msgdef": conn.msgdef.data, "md5sum": conn.digest}
                if have_def
                else {"typestore": reader_store}
            )
            out = w.add_connection(
                conn.topic,
                conn.msgtype,
                callerid=conn.ext.callerid,
                latching=conn.ext.latching,
                **defs,
            )
        self.copies[key] = out
        return out

    def new(self, topic: str, msgtype: str) -> Any:
        if self.fmt.is2:
            return self.writer.add_connection(topic, msgtype, typestore=self.store)
        return self.writer.add_connection(
            topic, msgtype, typestore=self.store, callerid="/reflectfilter"
        )

    def write(self, conn: Any, t: int, data: bytes | memoryview) -> None:
        self.writer.write(conn, t, data)

    def serialize(self, msg: Any) -> bytes | memoryview:
        if self.fmt.is2:
            out: memoryview = self.store.serialize_cdr(msg, msg.__msgtype__)
            return out
        out = self.store.serialize_ros1(msg, msg.__msgtype__)
        return out


def _make(store: Any, msgtype: str, **values: Any) -> Any:
    """A message of ``msgtype`` with the given fields and defaults (0, '', empty) for the
    rest, so one code builds the ROS 1 and the ROS 2 variants of a type."""
    nodetype = _rosbags().interfaces.Nodetype
    args: dict[str, Any] = {}
    for name, (kind, desc) in store.fielddefs[msgtype][1]:
        if name in values:
            args[name] = values[name]
        elif kind == nodetype.BASE:
            args[name] = "" if desc[0] == "string" else (False if desc[0] == "bool" else 0)
        elif kind == nodetype.NAME:
            args[name] = _make(store, desc)
        else:
            sub, size = desc
            size = 0 if kind == nodetype.SEQUENCE else size
            if sub[0] == nodetype.BASE and sub[1][0] != "string":
                args[name] = np.zeros(size, "uint8" if sub[1][0] == "char" else sub[1][0])
            elif sub[0] == nodetype.BASE:
                args[name] = [""] * size
            else:
                args[name] = [_make(store, sub[1]) for _ in range(size)]
    return store.types[msgtype](**args)


class _Publisher:
    """Builds and writes the three result messages of one scan."""

    def __init__(self, out: _Writer, prefix: str | None) -> None:
        self.out = out
        self.seq = 0
        self.conns: dict[str, Any] = {}
        if prefix is not None:  # None: a writer of plain clouds (write_cloud_bag)
            base = prefix.rstrip("/")
            self.conns = {
                "labelled": out.new(f"{base}/labelled", POINTCLOUD2),
                "valid": out.new(f"{base}/valid", POINTCLOUD2),
                "objects": out.new(f"{base}/objects", MARKERARRAY),
            }

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        store = self.out.store
        stamp = _make(
            store, "builtin_interfaces/msg/Time", sec=stamp_ns // _NS, nanosec=stamp_ns % _NS
        )
        values: dict[str, Any] = {"stamp": stamp, "frame_id": frame_id}
        if not self.out.fmt.is2:
            values["seq"] = self.seq
        return _make(store, "std_msgs/msg/Header", **values)

    def cloud(self, stamp_ns: int, frame_id: str, scan: ScanTuple) -> bytes | memoryview:
        """One serialized PointCloud2 of a scan."""
        msg = self._cloud(self._header(stamp_ns, frame_id), scan, None)
        self.seq += 1
        return self.out.serialize(msg)

    def _cloud(self, header: Any, scan: ScanTuple, layout: tuple[int, int] | None) -> Any:
        store = self.out.store
        cloud = encode_cloud(scan, layout)
        fields = [
            _make(
                store,
                "sensor_msgs/msg/PointField",
                name=f.name,
                offset=f.offset,
                datatype=f.datatype,
                count=f.count,
            )
            for f in cloud.fields
        ]
        return _make(
            store,
            POINTCLOUD2,
            header=header,
            height=cloud.height,
            width=cloud.width,
            fields=fields,
            is_bigendian=False,
            point_step=cloud.point_step,
            row_step=cloud.row_step,
            data=cloud.data,
            is_dense=cloud.is_dense,
        )

    def _markers(self, header: Any, doc: dict[str, Any]) -> Any:
        store = self.out.store
        marker = "visualization_msgs/msg/Marker"
        items = [_make(store, marker, header=header, ns="reflectfilter", action=3)]
        identity = _make(
            store,
            "geometry_msgs/msg/Pose",
            orientation=_make(store, "geometry_msgs/msg/Quaternion", w=1.0),
        )
        for m in object_markers(doc):
            r, g, b, a = m.color
            for shape, points, alpha, scale in (
                (4, m.outline(), a, 0.02),  # LINE_STRIP outline, 2 cm wide
                (11, m.triangles(), 0.35 * a, 1.0),  # TRIANGLE_LIST fill
            ):
                pts = [
                    _make(
                        store,
                        "geometry_msgs/msg/Point",
                        x=float(p[0]),
                        y=float(p[1]),
                        z=float(p[2]),
                    )
                    for p in points  # 5 or 6 corners
                ]
                items.append(
                    _make(
                        store,
                        marker,
                        header=header,
                        ns="reflectfilter",
                        id=2 * m.id + (shape == 11),
                        type=shape,
                        action=0,
                        pose=identity,
                        scale=_make(store, "geometry_msgs/msg/Vector3", x=scale, y=scale, z=scale),
                        color=_make(store, "std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=alpha),
                        points=pts,
                        text=m.text,
                    )
                )
        return _make(store, MARKERARRAY, markers=items)

    def publish(self, t: int, item: BagScan, labelled: ScanTuple, doc: dict[str, Any]) -> None:
        header = self._header(item.stamp_ns, item.frame_id)
        out = self.out
        msgs = (
            ("labelled", self._cloud(header, labelled, item.layout)),
            ("valid", self._cloud(header, valid_cloud_scan(labelled), None)),
            ("objects", self._markers(header, doc)),
        )
        for name, msg in msgs:
            out.write(self.conns[name], t, out.serialize(msg))
        self.seq += 1


@dataclass
class BagSummary:
    """What :func:`filter_bag` did."""

    output: Path
    format: BagFormat
    messages: int = 0
    scans: int = 0
    points: int = 0
    objects: dict[str, int] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def undecodable(self) -> int:
        return sum(p.kind == "decode" for p in self.problems)

    def text(self) -> str:
        objs = ", ".join(f"{n} {k}" for k, n in sorted(self.objects.items())) or "no objects"
        rate = self.scans / self.seconds if self.seconds > 0 else 0.0
        other = len(self.problems) - self.undecodable
        return (
            f"{self.output}: {self.format.value} bag, {self.messages} messages copied, "
            f"{self.scans} scans ({self.points} points, {objs}), "
            f"{self.undecodable} undecodable"
            + (f", {other} other problems" if other else "")
            + f", {self.seconds:.1f} s ({rate:.1f} scans/s)"
        )


ProgressFn = Callable[[int, int, int], None]


def output_format(src: BagFormat, dst: Path, storage: str | None = None) -> BagFormat:
    """The output bag's format: ``.bag`` is ROS 1, else a ROS 2 folder with the input's
    storage (or ``storage``). Converting between ROS 1 and ROS 2 is left to rosbags-convert."""
    if dst.suffix.lower() in (".db3", ".mcap"):
        raise OutputError(f"{dst}: a ROS 2 bag is a folder; give the folder's name")
    if dst.suffix.lower() == ".bag":
        if src.is2 or storage not in (None, "ros1"):
            raise OutputError(
                f"{dst}: the input is a ROS 2 bag; converting it to ROS 1 is not supported "
                "(name the output without .bag, or convert with rosbags-convert)"
            )
        return BagFormat.ROS1
    if not src.is2:
        raise OutputError(
            f"{dst}: the input is a ROS 1 bag, so the output must be a .bag file "
            "(convert with rosbags-convert for ROS 2)"
        )
    if storage is None:
        return src
    try:
        fmt = BagFormat(storage)
    except ValueError:
        raise ConfigError(f"unknown bag storage '{storage}' (sqlite3 or mcap)") from None
    if not fmt.is2:
        raise OutputError(f"{dst}: storage '{storage}' is not a ROS 2 storage")
    return fmt


def filter_bag(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    process: Callable[[ScanTuple], Any],
    *,
    storage: str | None = None,
    prefix: str = DEFAULT_PREFIX,
    progress: ProgressFn | None = None,
    on_problem: Callable[[Problem], None] | None = None,
    **options: Any,
) -> BagSummary:
    """Filter every scan of ``src`` and write ``dst``: all input messages plus the results.

    ``process`` maps a scan to a :class:`reflectfilter.prefilter.pipeline.Result` (e.g.
    ``PreFilter(config).process``); ``options`` choose the source as in :class:`BagScans`.
    ``progress(messages_done, messages_total, scans_done)`` is called a few times a second.
    """
    rb = _rosbags()
    src_path, dst_path = Path(src), Path(dst)
    if dst_path.absolute() == src_path.absolute():
        raise OutputError(f"{dst_path}: the output would overwrite the input")
    fmt = output_format(bag_format(src_path), dst_path, storage)
    t0 = time.perf_counter()
    summary = BagSummary(dst_path, fmt)
    with BagScans(src_path, prefix=prefix, **options) as bag:
        bag.on_problem = on_problem
        ours = prefix.rstrip("/") + "/"
        clash = [c.topic for c in bag.reader.connections if c.topic.startswith(ours)]
        if clash:
            raise OutputError(f"{src_path}: already has topic {clash[0]}; choose another --prefix")
        distro = None
        with contextlib.suppress(Exception):
            distro = bag.reader.readers[0].ros_distro
        store = _default_store(rb, fmt.is2, distro)
        total = bag.message_count
        with _atomic_bag(dst_path, fmt.is2) as tmp:
            out = _Writer(rb, fmt, tmp, store)
            try:
                out.open()
                publisher = _Publisher(out, prefix)
                last_report = 0.0
                for conn, t, raw, scans in bag.stream():
                    if conn is not None and raw is not None:
                        out.write(out.copy_of(conn, bag.reader.typestore), t, raw)
                        summary.messages += 1
                    for item in scans:
                        _filter_one(item, t, process, publisher, summary, bag)
                    now = time.perf_counter()
                    if progress is not None and (scans or now - last_report > 0.2):
                        last_report = now
                        progress(summary.messages, total, summary.scans)
                out.close()
            except BaseException:
                out.abort()
                raise
        summary.problems = list(bag.problems)
    summary.seconds = time.perf_counter() - t0
    if progress is not None:
        progress(summary.messages, total, summary.scans)
    return summary


def _filter_one(
    item: BagScan,
    t: int,
    process: Callable[[ScanTuple], Any],
    publisher: _Publisher,
    summary: BagSummary,
    bag: BagScans,
) -> None:
    from reflectfilter.errors import ScanDataError

    try:
        result = process(item.scan)
    except ScanDataError as exc:
        # An empty or inconsistent scan is skipped like an undecodable message.
        bag.problem(item.key.topic or "", item.stamp_ns, f"scan not filtered ({exc})", "scan")
        return
    labelled = result.labelled_scan(item.scan)
    doc = result.objects_json()
    publisher.publish(t, item, labelled, doc)
    summary.scans += 1
    summary.points += len(item.scan)
    for obj in doc["objects"]:
        summary.objects[obj["type"]] = summary.objects.get(obj["type"], 0) + 1


def write_cloud_bag(
    path: str | os.PathLike[str],
    scans: Sequence[tuple[int, ScanTuple]] | Iterator[tuple[int, ScanTuple]],
    *,
    topic: str = "/points",
    frame_id: str = "laser",
    format: BagFormat | str | None = None,
) -> int:
    """Write scans as PointCloud2 messages (bag time = stamp); returns the message count.

    The format follows the name (``.bag``: ROS 1, else a ROS 2 folder, sqlite3 by default).
    """
    rb = _rosbags()
    dst = Path(path)
    if format is None:
        fmt = BagFormat.ROS1 if dst.suffix.lower() == ".bag" else BagFormat.SQLITE3
    else:
        fmt = BagFormat(format)
    store = _default_store(rb, fmt.is2)
    count = 0
    with _atomic_bag(dst, fmt.is2) as tmp:
        out = _Writer(rb, fmt, tmp, store)
        try:
            out.open()
            pub = _Publisher(out, None)
            conn = out.new(topic, POINTCLOUD2)
            for stamp, scan in scans:
                out.write(conn, stamp, pub.cloud(stamp, frame_id, scan))
                count += 1
            out.close()
        except BaseException:
            out.abort()
            raise
    return count
