"""reflectfilter: find mirrors and glass in multi-echo lidar scans (3D-Reflection-Pre-Filter)."""

from reflectfilter.errors import ReflectFilterError
from reflectfilter.labels import Label, ObjectType
from reflectfilter.scan import Pose, ScanTuple

__all__ = ["Label", "ObjectType", "Pose", "ReflectFilterError", "ScanTuple"]
__version__ = "0.1.0"
