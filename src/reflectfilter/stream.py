"""Scans filtered as they come: one at a time from the user's own loop, or a whole bag.

:class:`StreamFilter` takes scans one at a time, e.g. from a callback in the user's own
framework::

    from reflectfilter.io.ros import cloud_to_scan
    from reflectfilter.stream import StreamFilter

    stream = StreamFilter()                      # default configuration
    def on_cloud(msg):                           # a ROS node's subscriber callback
        labelled, result = stream.push(cloud_to_scan(msg))
        ...                                      # publish labelled / result.objects

:func:`filter_bag` copies every message of a bag unchanged (same raw bytes, time,
connection metadata) and adds, per scan, the results of :mod:`reflectfilter.io.bag.write`,
written at the bag time of the message that completed the scan. A message that cannot be
decoded is reported (topic and time), counted, copied through, and the run goes on. The
output bag appears whole at the end or not at all.

>>> import numpy as np
>>> from reflectfilter.scan import ScanTuple
>>> rng = np.random.default_rng(0)
>>> scan = ScanTuple.from_arrays(rng.random((300, 3)) + 1.0, intensity=np.ones(300),
...                              echo=np.ones(300), beam=np.arange(300))
>>> stream = StreamFilter()
>>> labelled, result = stream.push(scan)
>>> len(labelled) == len(scan), stream.scans
(True, 1)
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from reflectfilter.config import Config
from reflectfilter.errors import OutputError, ScanDataError
from reflectfilter.io.bag.info import DEFAULT_PREFIX, _default_store, _rosbags, bag_format
from reflectfilter.io.bag.read import BagScan, BagScans, Problem
from reflectfilter.io.bag.write import BagSummary, _Publisher, bag_writer, output_format
from reflectfilter.io.keys import K
from reflectfilter.io.outputs import check_outputs
from reflectfilter.prefilter.objects import DetectedObject
from reflectfilter.prefilter.pipeline import PreFilter, Result
from reflectfilter.scan import ScanTuple

__all__ = ["ProgressFn", "StreamFilter", "filter_bag"]

#: ``progress(messages_done, messages_total, scans_done)``
ProgressFn = Callable[[int, int, int], None]


def _tally(counts: dict[str, int], objects: Iterable[DetectedObject]) -> None:
    """Count the objects by type into ``counts``."""
    for obj in objects:
        counts[obj.type.value] = counts.get(obj.type.value, 0) + 1


class StreamFilter:
    """The pre-filter for a stream of scans: push them one at a time.

    Keeps one :class:`~reflectfilter.prefilter.pipeline.PreFilter` (one configuration) and running
    totals; nothing of a scan is kept after :meth:`push` returns, so memory stays flat.
    """

    def __init__(self, config: Config | None = None) -> None:
        self.prefilter = PreFilter(config)
        self.scans = 0
        self.points = 0
        self.objects: dict[str, int] = {}
        self.seconds = 0.0

    @property
    def config(self) -> Config:
        return self.prefilter.config

    def process(self, scan: ScanTuple) -> Result:
        """The pipeline's result for one scan (counted in the totals)."""
        t0 = time.perf_counter()
        result = self.prefilter.process(scan)
        self.seconds += time.perf_counter() - t0
        self.scans += 1
        self.points += len(scan)
        _tally(self.objects, result.objects)
        return result

    def push(self, scan: ScanTuple) -> tuple[ScanTuple, Result]:
        """Filter one scan: the labelled scan (``label``, ``rx ry rz`` added) and the result."""
        result = self.process(scan)
        return result.labelled_scan(scan), result

    def run(self, source: Iterable[tuple[K, ScanTuple]]) -> Iterator[tuple[K, ScanTuple, Result]]:
        """Filter every scan of a source such as :func:`reflectfilter.io.iter_scans`, lazily."""
        for key, scan in source:
            labelled, result = self.push(scan)
            yield key, labelled, result

    @property
    def rate(self) -> float:
        """Scans per second of filter time so far."""
        return self.scans / self.seconds if self.seconds > 0 else 0.0


def filter_bag(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    process: Callable[[ScanTuple], Result],
    *,
    storage: str | None = None,
    prefix: str = DEFAULT_PREFIX,
    progress: ProgressFn | None = None,
    on_problem: Callable[[Problem], None] | None = None,
    **options: Any,
) -> BagSummary:
    """Filter every scan of ``src`` and write ``dst``: all input messages plus the results.

    ``process`` maps a scan to a :class:`reflectfilter.prefilter.pipeline.Result` (e.g.
    ``PreFilter(config).process``); ``options`` choose the source as in
    :class:`~reflectfilter.io.bag.read.BagScans`.
    ``progress(messages_done, messages_total, scans_done)`` is called a few times a second.
    """
    rb = _rosbags()
    src_path, dst_path = Path(src), Path(dst)
    check_outputs([src_path], [dst_path])
    if src_path.is_dir() and dst_path.resolve().is_relative_to(src_path.resolve()):
        # A ROS 2 bag is its folder: an output inside it would change the input.
        raise OutputError(f"{dst_path}: the output would be written inside the input bag")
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
        with bag_writer(dst_path, fmt, store) as out:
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
        summary.problems = list(bag.problems)
    summary.seconds = time.perf_counter() - t0
    if progress is not None:
        progress(summary.messages, total, summary.scans)
    return summary


def _filter_one(
    item: BagScan,
    t: int,
    process: Callable[[ScanTuple], Result],
    publisher: _Publisher,
    summary: BagSummary,
    bag: BagScans,
) -> None:
    try:
        result = process(item.scan)
    except ScanDataError as exc:
        # An empty or inconsistent scan is skipped like an undecodable message.
        bag.problem(item.key.topic or "", item.stamp_ns, f"scan not filtered ({exc})", "scan")
        return
    publisher.publish(t, item, result.labelled_scan(item.scan), result.objects)
    summary.scans += 1
    summary.points += len(item.scan)
    _tally(summary.objects, result.objects)
