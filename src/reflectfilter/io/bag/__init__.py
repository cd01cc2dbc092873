"""ROS 1 and ROS 2 bags (with ``rosbags``, no ROS needed): what is in them
(:mod:`~reflectfilter.io.bag.info`), their scans (:mod:`~reflectfilter.io.bag.read`) and new
bags with the results beside the input's messages (:mod:`~reflectfilter.io.bag.write`).
Filtering a whole bag is :func:`reflectfilter.stream.filter_bag`.

This module only gathers the names a user needs.
"""

from reflectfilter.io.bag.info import (
    BagFormat,
    BagInfo,
    SourceSpec,
    TopicSummary,
    bag_format,
    bag_info,
    format_info,
    guess_source,
    is_bag,
)
from reflectfilter.io.bag.read import BagScan, BagScans, Problem, iter_bag_scans
from reflectfilter.io.bag.write import BagSummary, output_format, write_cloud_bag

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
    "format_info",
    "guess_source",
    "is_bag",
    "iter_bag_scans",
    "output_format",
    "write_cloud_bag",
]
