"""``node``: the live pre-filter between a lidar driver and SLAM (ROS 1)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from reflectfilter.cli.app import app


@app.command(
    "node",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
)
def node_cmd(
    ctx: typer.Context,
    config: Annotated[
        Path | None, typer.Option("--config", metavar="YAML", help="YAML config file.")
    ] = None,
    profile: Annotated[
        str | None, typer.Option("--profile", metavar="NAME", help="Sensor profile.")
    ] = None,
    topic: Annotated[
        list[str] | None,
        typer.Option("--topic", "-t", metavar="TOPIC", help="Input topic(s); default: guessed."),
    ] = None,
    postfilter: Annotated[
        bool,
        typer.Option(
            "--postfilter", help="Also fuse the scans: ~final (re-labelled) and ~map (latched)."
        ),
    ] = False,
    package_path: Annotated[
        bool, typer.Option("--package-path", help="Print the folder for ROS_PACKAGE_PATH.")
    ] = False,
) -> None:
    """A live ROS 1 node: filters each scan as it comes, for SLAM.

    Further arguments go to ROS (`__name:=rf`, `_queue_size:=3`, `_outlier/n_inlier:=7`,
    `/points:=/velodyne_points`); the node's private parameters override these options.
    It publishes ~labelled, ~valid, ~objects and /diagnostics (scans/s, latency, drops);
    with --postfilter also ~final and ~map (`_fixed_frame:=map` fuses at the /tf poses).
    """
    from reflectfilter.node import ros1

    if package_path:
        typer.echo(ros1.package_path())
        return
    ros1.run(
        list(ctx.args),
        config=str(config) if config is not None else None,
        profile=profile,
        topics=topic or (),
        postfilter=postfilter,
    )
