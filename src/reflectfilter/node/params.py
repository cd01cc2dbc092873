"""The node's configuration: a YAML file (``~config``), a sensor profile (``~profile``) and
one ROS parameter per config field (``~outlier/n_inlier``), validated as the CLI's.

Later sources override earlier ones field by field: defaults, the profile, the file, the
parameters. Errors are the one-line :class:`~reflectfilter.errors.ConfigError` of
:class:`~reflectfilter.config.Config`, naming the file or the parameter.

>>> opts = node_options({"outlier": {"n_inlier": 7}, "queue_size": 3})
>>> opts.config.outlier.n_inlier, opts.queue_size, opts.topics
(7, 3, ())
>>> try:
...     node_options({"outlier": {"n_inlier": -1}})
... except ConfigError as exc:
...     print(exc)
ROS parameters: parameter 'outlier.n_inlier': Input should be greater than or equal to 0
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError

__all__ = ["NODE_PARAMETERS", "NodeOptions", "node_options"]


class _NodeParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    config: str | None = None
    profile: str | None = None
    topics: tuple[str, ...] = ()
    mount: Literal["tf", "joint_states"] | None = None
    joint: str | None = None
    fixed_frame: str | None = None
    turn_deg: float = Field(180.0, gt=0, le=3600)
    queue_size: int = Field(1, ge=1, le=1000)
    diagnostics_period: float = Field(1.0, gt=0)
    wait: float = Field(10.0, ge=0)
    diagnostics_window: int = Field(100, ge=1, le=100_000)
    fuse: bool = False
    map_rate: float = Field(0.5, gt=0, le=100)
    map_voxel: float = Field(0.05, ge=0)
    phantoms: Literal["restore", "remove"] = "restore"
    end_after: float = Field(2.0, gt=0)
    tf_wait: float = Field(0.5, ge=0)
    publish_thread: bool = False
    workers: int = Field(1, ge=1, le=64)
    worker_mode: Literal["process", "thread"] = "thread"

    @field_validator("fixed_frame", "joint", mode="before")
    @classmethod
    def _unset(cls, value: Any) -> Any:
        # A launch file's empty argument means "not set".
        return None if value == "" else value

    @field_validator("topics", mode="before")
    @classmethod
    def _split(cls, value: Any) -> Any:
        # A launch file's <param> gives one string; rosparam YAML gives a list.
        if isinstance(value, str):
            return tuple(t for t in value.replace(",", " ").split() if t)
        return value


#: The node's own parameters (besides the config sections) and what they mean.
NODE_PARAMETERS: dict[str, str] = {
    "config": "path of a YAML config file (`reflectfilter config` prints the defaults)",
    "profile": "sensor profile (`reflectfilter profiles`), applied before the file",
    "topics": "input: one PointCloud2 with an echo field, two organised PointCloud2 (one "
    "per return), or one MultiEchoLaserScan; default: guessed from the graph as for bags",
    "mount": "for MultiEchoLaserScan: `tf` or `joint_states` (default: guessed)",
    "joint": "for MultiEchoLaserScan: the mount's joint name in /joint_states",
    "fixed_frame": "for MultiEchoLaserScan with /tf: the frame the scan is assembled in; "
    "with ~fuse: the frame the scans are fused in (their poses from /tf)",
    "turn_deg": "for MultiEchoLaserScan: mount rotation per 3D scan (default 180)",
    "queue_size": "scans waiting for the filter; when full the oldest is dropped (default 1: "
    "the newest scan is filtered next, so a scan waits one filter time at most)",
    "diagnostics_period": "seconds between /diagnostics messages (default 1)",
    "wait": "seconds to wait for the input topics to appear when guessing (default 10)",
    "diagnostics_window": "recent scans the /diagnostics figures are taken over (default 100)",
    "fuse": "also run the post-filter (the scans fused) and publish ~final and ~map "
    "(default false; `reflectfilter node --postfilter`; `~postfilter/...` are its config)",
    "map_rate": "post-filter: ~map (latched) is published at most this often, Hz (default 0.5)",
    "map_voxel": "post-filter: ~map keeps one point per cube of this size, m; 0 keeps every "
    "point as `reflectfilter postfilter`'s map.pcd (default 0.05)",
    "phantoms": "post-filter: in ~map mirrored points are moved back (`restore`) or `remove`d",
    "end_after": "post-filter: seconds without a scan that end the sequence: open objects "
    "are fused and the scans held are given out (default 2)",
    "tf_wait": "post-filter with ~fixed_frame: seconds to wait for a scan's tf pose (default 0.5)",
    "publish_thread": "publish from a thread of its own, so that the filter thread starts the "
    "next scan at once (default false: the filter thread publishes each scan itself, which "
    "measured less time per scan on 2 cores, where the filter uses both)",
    "workers": "scans filtered at once, so that none is dropped when one filter run takes "
    "longer than the sensor's period; published in the order received (default 1: the "
    "3DRef frames filter in ~70 ms, within the 100 ms of 10 Hz, and one worker has every "
    "core; 2 dropped none of 300 where 1 dropped 5-37 when a run took ~110 ms)",
    "worker_mode": "where the workers filter: `thread` (the node's own threads) or `process` "
    "(one process each, the scans through shared memory; a crash takes only that process) "
    "(default thread: as few drops and 5 ms more latency than processes, a third of the "
    "memory)",
}


@dataclass(frozen=True, slots=True)
class NodeOptions:
    config: Config
    topics: tuple[str, ...] = ()
    mount: Literal["tf", "joint_states"] | None = None
    joint: str | None = None
    fixed_frame: str | None = None
    turn_deg: float = 180.0
    queue_size: int = 1
    diagnostics_period: float = 1.0
    wait: float = 10.0
    diagnostics_window: int = 100
    fuse: bool = False
    map_rate: float = 0.5
    map_voxel: float = 0.05
    phantoms: Literal["restore", "remove"] = "restore"
    end_after: float = 2.0
    tf_wait: float = 0.5
    publish_thread: bool = False
    workers: int = 1
    worker_mode: Literal["process", "thread"] = "thread"


def _merge(base: dict[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _file_data(path: str) -> dict[str, Any]:
    Config.load(path)  # validated on its own first: errors name the file
    data = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
    return dict(data)


def node_options(params: Mapping[str, Any], source: str = "ROS parameters") -> NodeOptions:
    """The options of the node's private parameters (``rospy.get_param("~")``: a nested
    mapping; ``outlier/n_inlier`` arrives as ``{"outlier": {"n_inlier": ...}}``)."""
    if not isinstance(params, Mapping):
        raise ConfigError(f"{source}: expected a mapping, got {type(params).__name__}")
    sections = set(Config.model_fields)
    config_part = {k: v for k, v in params.items() if k in sections}
    node_part = {k: v for k, v in params.items() if k not in sections}
    try:
        node = _NodeParams.model_validate(node_part)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = "/".join(str(p) for p in err["loc"])
        if err["type"] == "extra_forbidden":
            raise ConfigError(
                f"{source}: unknown parameter '~{where}' (node parameters: "
                f"{', '.join(NODE_PARAMETERS)}; config sections: {', '.join(sorted(sections))})"
            ) from None
        raise ConfigError(f"{source}: parameter '~{where}': {err['msg']}") from None
    from reflectfilter.profiles import apply_profile

    base = apply_profile(Config(), node.profile) if node.profile else Config()
    data = base.model_dump(mode="json")
    if node.config:
        data = _merge(data, _file_data(node.config))
    if config_part:
        data = _merge(data, config_part)
    cfg = Config.from_dict(data, source) if (node.config or config_part) else base
    return NodeOptions(
        cfg,
        node.topics,
        node.mount,
        node.joint,
        node.fixed_frame,
        node.turn_deg,
        node.queue_size,
        node.diagnostics_period,
        node.wait,
        node.diagnostics_window,
        node.fuse,
        node.map_rate,
        node.map_voxel,
        node.phantoms,
        node.end_after,
        node.tf_wait,
        node.publish_thread,
        node.workers,
        node.worker_mode,
    )
