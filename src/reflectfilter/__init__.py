"""reflectfilter: find mirrors and glass in multi-echo lidar scans (3D-Reflection-Pre-Filter).

>>> from reflectfilter import Label
>>> Label.MIRRORED.value
3
"""

from reflectfilter.config import Config
from reflectfilter.errors import ReflectFilterError
from reflectfilter.labels import Label, ObjectType
from reflectfilter.pipeline import PreFilter, Result
from reflectfilter.scan import Pose, ScanTuple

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
