"""``filter`` and ``info``: scan files, folders and bags."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from reflectfilter.cli.app import app, echo_err, interrupts
from reflectfilter.cli.options import (
    SUFFIXES,
    ConfigOption,
    PcdDataOption,
    ProfileOption,
    pcd_data_for,
)
from reflectfilter.config import Config
from reflectfilter.errors import OutputError
from reflectfilter.io.sources import expand_inputs
from reflectfilter.profiles import load_config


@app.command("filter")
def filter_cmd(
    inputs: Annotated[
        list[Path],
        typer.Argument(
            help=f"Scan files ({SUFFIXES}), folders of them, or one bag (ROS 1 .bag, ROS 2 "
            "folder, .db3, .mcap).",
            metavar="SCAN",
        ),
    ],
    output: Annotated[
        Path,
        typer.Option(
            "-o",
            "--output",
            metavar="OUT",
            help="Output scan (its suffix picks the format), a folder for many, a bag for a bag.",
        ),
    ],
    objects: Annotated[
        Path | None, typer.Option("--objects", metavar="JSON", help="Objects JSON (one input).")
    ] = None,
    config: ConfigOption = None,
    profile: ProfileOption = None,
    pcd_data: PcdDataOption = None,
    topic: Annotated[
        list[str] | None,
        typer.Option(
            "--topic",
            "-t",
            metavar="TOPIC",
            help="Bag: scan topic(s); two for one cloud per return.",
        ),
    ] = None,
    joint: Annotated[
        str | None,
        typer.Option(
            "--joint", metavar="JOINT", help="Bag: mount angle from this JointState joint."
        ),
    ] = None,
    frame: Annotated[
        str | None,
        typer.Option("--frame", metavar="FRAME", help="Bag: fixed frame of assembled scans (tf)."),
    ] = None,
    storage: Annotated[
        str | None,
        typer.Option("--storage", metavar="sqlite3|mcap", help="Bag: ROS 2 output storage."),
    ] = None,
    jobs: Annotated[
        int,
        typer.Option(
            "--jobs", "-j", metavar="N", help="Scans filtered at once, in worker processes."
        ),
    ] = 1,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            metavar="ADDRESS",
            help="Dask scheduler address: one task per scan there.",
        ),
    ] = None,
) -> None:
    """Pre-filter scans: label every point, find mirrors and glass."""
    from reflectfilter.io.bag import is_bag

    # A bag in, a bag out: every message copied, the results added.
    if any(is_bag(p) for p in inputs):
        if len(inputs) != 1 or objects is not None:
            raise OutputError("a bag is filtered on its own, its objects go into the output bag")
        pcd_data_for(pcd_data, [output])
        _filter_bag(inputs[0], output, load_config(config, profile), topic, joint, frame, storage)
        return
    from reflectfilter.batch import filter_scans, prefilter_for
    from reflectfilter.io.console import progress_bar
    from reflectfilter.io.outputs import plan

    files = expand_inputs(inputs)
    many = len(files) > 1 or any(p.is_dir() for p in inputs)
    if many and objects is not None:
        raise OutputError("--objects takes one input; with many, each scan's JSON goes beside it")
    data = pcd_data_for(pcd_data, [output / f.name for f in files] if many else [output])
    # Made before any folder is made or scan read, so that a bad config fails first; the
    # scans filtered in this process use it.
    prefilter_for(config, profile)
    targets = plan(files, output, objects, many)
    finished = failed = 0
    interrupts.batch = True
    try:
        with progress_bar(many) as bar:
            for done in filter_scans(
                targets,
                config,
                profile,
                jobs=jobs,
                scheduler=scheduler,
                progress=bar,
                stop=lambda: interrupts.signum is not None,
                pcd_data=data,
            ):
                finished += 1
                for warning in done.warnings:
                    echo_err(f"reflectfilter: warning: {warning}")
                if done.failed:
                    failed += 1
                    echo_err(f"reflectfilter: error: {done.line}")
                else:
                    typer.echo(done.line)
    except KeyboardInterrupt:
        pass  # a second signal: the scans in progress were given up, their outputs removed
    finally:
        interrupts.batch = False
    if interrupts.signum is not None:
        echo_err(f"reflectfilter: interrupted: {finished} of {len(targets)} scans done")
        interrupts.reported = True
        raise typer.Exit(interrupts.exit_code)
    if failed:
        raise typer.Exit(2)


def _filter_bag(
    src: Path,
    dst: Path,
    cfg: Config,
    topics: list[str] | None,
    joint: str | None,
    frame: str | None,
    storage: str | None,
) -> None:
    from reflectfilter.io.console import bag_feedback
    from reflectfilter.prefilter.pipeline import PreFilter
    from reflectfilter.stream import filter_bag

    with bag_feedback(f"filtering {src.name}") as (progress, on_problem):
        summary = filter_bag(
            src,
            dst,
            PreFilter(cfg).process,
            storage=storage,
            progress=progress,
            on_problem=on_problem,
            topics=topics or (),
            joint=joint,
            fixed_frame=frame,
        )
    typer.echo(summary.text())


@app.command("info")
def info_cmd(
    bag: Annotated[Path, typer.Argument(help="A ROS 1 .bag or a ROS 2 bag folder.", metavar="BAG")],
    topic: Annotated[
        list[str] | None, typer.Option("--topic", "-t", metavar="TOPIC", help="Scan topic(s).")
    ] = None,
    joint: Annotated[
        str | None, typer.Option("--joint", metavar="JOINT", help="JointState joint.")
    ] = None,
    frame: Annotated[
        str | None, typer.Option("--frame", metavar="FRAME", help="Fixed frame (tf).")
    ] = None,
) -> None:
    """List a bag's topics and the scan source `filter` would use."""
    from reflectfilter.io.bag import bag_info, format_info

    typer.echo(format_info(bag_info(bag, topic or (), joint=joint, fixed_frame=frame)))
