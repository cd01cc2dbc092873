"""Scan files: read and write PCD and PLY, and never leave a half-written output behind.

:func:`read_scan` and :func:`write_scan` pick the format by the file's suffix
(:mod:`reflectfilter.io.formats`). Every writer goes through :func:`atomic_write`
(:mod:`reflectfilter.io.atomic`), so an output either appears whole or not at all. This
module only gathers the names a user needs; each job lives in a module of its own.

>>> import tempfile
>>> from pathlib import Path
>>> from reflectfilter.scan import ScanTuple
>>> scan = ScanTuple.from_arrays([[1.0, 2.0, 3.0]], intensity=[7], echo=[1], beam=[0])
>>> with tempfile.TemporaryDirectory() as folder:
...     write_scan(Path(folder) / "one.pcd", scan)
...     read_scan(Path(folder) / "one.pcd").xyz.tolist()
[[1.0, 2.0, 3.0]]
"""

from reflectfilter.io.atomic import StrPath, atomic_write, durable_at_end
from reflectfilter.io.columns import ECHO_NAMES, DataKind
from reflectfilter.io.formats import SCAN_SUFFIXES, read_scan, write_scan
from reflectfilter.io.pcd import read_pcd, write_pcd
from reflectfilter.io.ply import read_ply, write_ply
from reflectfilter.io.sources import iter_scans

__all__ = [
    "ECHO_NAMES",
    "SCAN_SUFFIXES",
    "DataKind",
    "StrPath",
    "atomic_write",
    "durable_at_end",
    "iter_scans",
    "read_pcd",
    "read_ply",
    "read_scan",
    "write_pcd",
    "write_ply",
    "write_scan",
]
