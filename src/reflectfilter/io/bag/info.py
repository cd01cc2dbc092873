"""What is in a bag, and which of its topics make the scans.

Supported bags: ROS 1 ``.bag`` files and ROS 2 bag folders (``sqlite3`` or ``mcap``
storage; a bare ``.db3``/``.mcap`` file reads too), read with ``rosbags`` (no ROS needed).
Scan sources (:class:`SourceSpec`):

- ``cloud``: one ``sensor_msgs/PointCloud2`` topic holding all echoes of its pulses
  (fields echo/return and beam, or ring and a time or column index to pair by);
- ``dual``: two PointCloud2 topics of one dual-return lidar, one organised cloud per return,
  paired by header stamp and then by point index (as Ouster drivers publish them);
- ``multiecho``: ``sensor_msgs/MultiEchoLaserScan`` lines of a rotating mount, assembled into
  3D scans over half a turn, the mount pose taken from ``/tf`` or ``/joint_states``
  (:mod:`reflectfilter.io.multiecho`).

Topics are guessed from the bag when not given (:func:`guess_source`, shown by
``reflectfilter info BAG``).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from types import ModuleType
from typing import Any, Literal

import yaml

from reflectfilter.errors import MissingExtraError, ScanFormatError
from reflectfilter.io.columns import ECHO_NAMES

__all__ = [
    "BagFormat",
    "BagInfo",
    "SourceSpec",
    "TopicSummary",
    "bag_format",
    "bag_info",
    "format_info",
    "guess_source",
    "is_bag",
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
    """Topics, counts, times of a bag, and the scan source
    :func:`reflectfilter.stream.filter_bag` would use."""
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
