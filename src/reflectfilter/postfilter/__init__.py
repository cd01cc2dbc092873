"""The Post-Filter: many pre-filtered scans with poses fused, every scan re-labelled.

>>> from reflectfilter.postfilter import PostFilter, postfilter_sequence
"""

from reflectfilter.postfilter.detections import Detection, ScanEntry, group_detections
from reflectfilter.postfilter.fusion import FusedObject
from reflectfilter.postfilter.history import (
    FinalScan,
    PostFilter,
    PostFilterRun,
    postfilter_sequence,
)

__all__ = [
    "Detection",
    "FinalScan",
    "FusedObject",
    "PostFilter",
    "PostFilterRun",
    "ScanEntry",
    "group_detections",
    "postfilter_sequence",
]
