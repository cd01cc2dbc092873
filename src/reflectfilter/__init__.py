"""reflectfilter: find mirrors and glass in multi-echo lidar scans (3D-Reflection-Pre-Filter).

>>> from reflectfilter import Label
>>> Label.MIRRORED.value
3
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

# numba's parallel kernels run on OpenMP threads, which by default spin after each parallel
# region. Beside another busy process (SLAM, a second worker, the sensor driver) a spinning
# thread holds a core the other thread of the next region waits for: a 3DRef frame then took
# 0.6-1.0 s instead of 0.14. Sleeping threads cost a wake-up per region instead. Read once,
# when the first parallel kernel starts OpenMP; a value the user set is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from reflectfilter.config import Config
from reflectfilter.errors import ReflectFilterError
from reflectfilter.labels import Label, ObjectType
from reflectfilter.scan import Pose, ScanTuple

if TYPE_CHECKING:
    from reflectfilter.prefilter.pipeline import PreFilter, Result


def __getattr__(name: str) -> Any:
    # The pipeline (numba kernels, scipy, small_gicp) loads on first use, so that a process
    # that only hands scans to workers (``filter --jobs N``) starts fast.
    if name in ("PreFilter", "Result"):
        from reflectfilter.prefilter import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module 'reflectfilter' has no attribute {name!r}")


__all__ = [
    "Config",
    "Label",
    "ObjectType",
    "Pose",
    "PreFilter",
    "ReflectFilterError",
    "Result",
    "ScanTuple",
]
__version__ = "0.1.0"
