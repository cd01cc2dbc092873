"""``postfilter``: a sequence of scans fused into one set of objects and a map."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from reflectfilter.cli.app import app, echo_err
from reflectfilter.cli.options import (
    SUFFIXES,
    ConfigOption,
    PcdDataOption,
    ProfileOption,
    pcd_data_for,
)
from reflectfilter.errors import ConfigError
from reflectfilter.io.sources import expand_inputs
from reflectfilter.profiles import config_for


@app.command("postfilter")
def postfilter_cmd(
    inputs: Annotated[
        list[Path],
        typer.Argument(
            help=f"Scans in order: files ({SUFFIXES}) with a VIEWPOINT or --poses, folders of "
            "them, or a bag.",
            metavar="SCAN",
        ),
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="FOLDER", help="Output folder.")
    ],
    poses: Annotated[
        Path | None,
        typer.Option(
            "--poses",
            metavar="FILE",
            help="Pose file 't x y z qx qy qz qw'; a scan's name is its t.",
        ),
    ] = None,
    config: ConfigOption = None,
    profile: ProfileOption = None,
    phantoms: Annotated[
        str,
        typer.Option(
            "--phantoms",
            metavar="restore|remove",
            help="In the map: moved to rx ry rz, or removed.",
        ),
    ] = "restore",
    map_name: Annotated[
        str, typer.Option("--map", metavar="NAME", help="File name of the fused map (.pcd, .ply).")
    ] = "map.pcd",
    pcd_data: PcdDataOption = None,
    topic: Annotated[
        list[str] | None, typer.Option("--topic", "-t", metavar="TOPIC", help="Bag: scan topic(s).")
    ] = None,
    frame: Annotated[
        str | None,
        typer.Option("--frame", metavar="FRAME", help="Bag: fixed frame (tf) of the scans."),
    ] = None,
) -> None:
    """Post-filter a sequence of scans: fused objects and a map.

    Fuses the objects of all scans, re-labels every scan and builds a map; writes
    FOLDER/<scan> (re-labelled, in its input frame; a .ply stays .ply, any other
    becomes .pcd), FOLDER/objects.json (fused objects, the scans each was seen in) and
    FOLDER/map.pcd (all scans in the common frame, phantoms moved back or removed, glass
    kept as an obstacle).
    """
    from reflectfilter.io.bag import is_bag
    from reflectfilter.postfilter.command import read_inputs, run_postfilter
    from reflectfilter.postfilter.output import Phantoms

    try:
        mode = Phantoms(phantoms)
    except ValueError:
        raise ConfigError(f"--phantoms: expected 'restore' or 'remove', got '{phantoms}'") from None
    files = [q for p in inputs for q in ([p] if is_bag(p) else expand_inputs([p]))]
    # The scans' outputs keep .ply; everything else is written as PCD.
    outputs = [output / map_name] + [
        output / (f.name if f.suffix.lower() == ".ply" else f"{f.stem}.pcd") for f in files
    ]
    data = pcd_data_for(pcd_data, outputs)
    scans = read_inputs(files, poses, topic or (), frame)

    cfg_for = config_for(config, profile)
    run_postfilter(scans, output, cfg_for, mode, map_name, typer.echo, echo_err, pcd_data=data)
