"""A bag as a stream of its messages and the scans they make.

Everything streams: one message is in memory at a time, plus the lines of the scan being
assembled. A message that cannot be decoded is reported (topic and time) as a
:class:`Problem`, and the stream goes on.
"""

from __future__ import annotations

import contextlib
import os
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from reflectfilter.errors import ScanFormatError
from reflectfilter.io.bag.info import (
    _NS,
    DEFAULT_PREFIX,
    SourceSpec,
    TopicSummary,
    _open_reader,
    _reason,
    _summaries,
    bag_format,
    guess_source,
)
from reflectfilter.io.keys import ScanKey
from reflectfilter.io.laserscan import parse_multi_echo
from reflectfilter.io.mount import JointStateMount, MountGeometry, TfMount
from reflectfilter.io.multiecho import AssembledScan, MultiEchoAssembler
from reflectfilter.io.ros import (
    MessageDecodeError,
    cloud_to_scan,
    dual_clouds_to_scan,
    stamp_of,
)
from reflectfilter.scan import ScanTuple

__all__ = ["BagScan", "BagScans", "Problem", "iter_bag_scans"]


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


class _Decoder(Protocol):
    """Turns the messages of the source topics into scans."""

    #: The topics whose messages it reads.
    topics: frozenset[str]

    def feed(self, topic: str, msgtype: str, t: int, raw: bytes) -> list[BagScan]:
        """The scans this message completes (often none)."""
        ...

    def finish(self) -> list[BagScan]:
        """The scans the end of the stream completes."""
        ...


class _CloudDecoder:
    def __init__(self, bag: BagScans) -> None:
        self.bag = bag
        self.topics = frozenset(bag.spec.topics)

    def feed(self, topic: str, msgtype: str, t: int, raw: bytes) -> list[BagScan]:
        msg = self.bag.deserialize(raw, msgtype)
        scan = cloud_to_scan(msg)
        layout = (int(msg.height), int(msg.width)) if int(msg.height) > 1 else None
        return [
            self.bag.make_scan(topic, scan, str(msg.header.frame_id), stamp_of(msg.header), layout)
        ]

    def finish(self) -> list[BagScan]:
        return []


class _DualDecoder:
    """Pairs the two returns' clouds by header stamp (within ``tolerance_ns``)."""

    def __init__(self, bag: BagScans, tolerance_ns: int = 1_000_000, keep: int = 8) -> None:
        self.bag = bag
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


class _MultiEchoDecoder:
    def __init__(self, bag: BagScans) -> None:
        self.bag = bag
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
            decoders: dict[str, Callable[[BagScans], _Decoder]] = {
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
