"""Scan sources: every supported format as one stream of scans, and a filter fed one at a time.

:func:`iter_scans` yields ``(key, scan)`` pairs from a PCD, PLY, LAS/LAZ file, a folder of
them, or a ROS 1/ROS 2 bag (streamed: one message in memory at a time). :class:`StreamFilter`
takes scans one at a time, e.g. from a callback in the user's own framework::

    from reflectfilter.io.ros import cloud_to_scan
    from reflectfilter.io.sources import StreamFilter

    stream = StreamFilter()                      # default configuration
    def on_cloud(msg):                           # a ROS node's subscriber callback
        labelled, result = stream.push(cloud_to_scan(msg))
        ...                                      # publish labelled / result.objects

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

import os
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from reflectfilter.errors import ScanFormatError
from reflectfilter.scan import ScanTuple

if TYPE_CHECKING:
    from reflectfilter.config import Config
    from reflectfilter.prefilter.pipeline import Result

__all__ = ["FILE_SUFFIXES", "ScanKey", "StreamFilter", "iter_scans"]

#: Single-scan file formats a folder is searched for.
FILE_SUFFIXES = (".pcd", ".ply", ".las", ".laz")
K = TypeVar("K")


@dataclass(frozen=True, slots=True)
class ScanKey:
    """Where a scan came from: its file, its number in that file, and for bags the topic and
    header stamp (ns)."""

    source: str
    index: int = 0
    topic: str | None = None
    stamp_ns: int | None = None

    def __str__(self) -> str:
        if self.topic is None:
            return self.source
        stamp = "" if self.stamp_ns is None else f"@{self.stamp_ns / 1e9:.6f}"
        return f"{self.source}:{self.topic}{stamp}"


def iter_scans(path: str | os.PathLike[str], **options: Any) -> Iterator[tuple[ScanKey, ScanTuple]]:
    """The scans of ``path``, one at a time, with a key naming each.

    Files: ``.pcd``, ``.ply``, ``.las``, ``.laz`` (one scan each; ``viewpoint=Pose`` sets a
    LAS sensor pose). A folder: its scan files sorted by name, or, holding metadata.yaml,
    a ROS 2 bag. Bags (``.bag``, ROS 2 folders, ``.db3``, ``.mcap``) take the options of
    :class:`reflectfilter.io.bag.BagScans`: ``topics``, ``joint``, ``fixed_frame``,
    ``geometry``, ``turn_deg``.
    """
    from reflectfilter.io.bag import is_bag, iter_bag_scans

    p = Path(path)
    if is_bag(p):
        if not p.exists():
            raise ScanFormatError(f"{p}: no such file or folder")
        yield from iter_bag_scans(p, **options)
        return
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in FILE_SUFFIXES)
        if not files:
            raise ScanFormatError(f"{p}: folder holds no scans ({', '.join(FILE_SUFFIXES)})")
        for i, f in enumerate(files):
            yield ScanKey(str(f), i), _read_file(f, options)
        return
    if not p.exists():
        raise ScanFormatError(f"{p}: no such file or folder")
    yield ScanKey(str(p)), _read_file(p, options)


def _read_file(path: Path, options: dict[str, Any]) -> ScanTuple:
    if path.suffix.lower() in (".las", ".laz"):
        from reflectfilter.io.las import read_las

        return read_las(path, **options)
    from reflectfilter.io import read_scan

    if options:
        raise ScanFormatError(f"{path}: options {sorted(options)} apply to bags and LAS only")
    return read_scan(path)


class StreamFilter:
    """The pre-filter for a stream of scans: push them one at a time.

    Keeps one :class:`~reflectfilter.prefilter.pipeline.PreFilter` (one configuration) and running
    totals; nothing of a scan is kept after :meth:`push` returns, so memory stays flat.
    """

    def __init__(self, config: Config | None = None) -> None:
        from reflectfilter.prefilter.pipeline import PreFilter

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
        for obj in result.objects:
            self.objects[obj.type.value] = self.objects.get(obj.type.value, 0) + 1
        return result

    def push(self, scan: ScanTuple) -> tuple[ScanTuple, Result]:
        """Filter one scan: the labelled scan (``label``, ``rx ry rz`` added) and the result."""
        result = self.process(scan)
        return result.labelled_scan(scan), result

    def run(self, source: Iterable[tuple[K, ScanTuple]]) -> Iterator[tuple[K, ScanTuple, Result]]:
        """Filter every scan of a source such as :func:`iter_scans`, lazily."""
        for key, scan in source:
            labelled, result = self.push(scan)
            yield key, labelled, result

    @property
    def rate(self) -> float:
        """Scans per second of filter time so far."""
        return self.scans / self.seconds if self.seconds > 0 else 0.0
