"""``config`` and ``profiles``: what a run is configured with."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from reflectfilter.cli.app import app
from reflectfilter.profiles import load_config


@app.command("config")
def config_cmd(
    config: Annotated[
        Path | None, typer.Option("--config", metavar="YAML", help="Start from this YAML.")
    ] = None,
    profile: Annotated[
        str | None, typer.Option("--profile", metavar="NAME", help="Sensor profile.")
    ] = None,
) -> None:
    """Print the configuration as YAML (the defaults), for --config.

    The output is loadable with ``--config``; with ``--profile`` it holds that profile's values.
    """
    typer.echo(load_config(config, profile).to_yaml(), nl=False)


@app.command("profiles")
def profiles_cmd() -> None:
    """List the sensor profiles."""
    from reflectfilter.profiles import PROFILES

    for name, prof in PROFILES.items():
        typer.echo(f"{name}: {prof.description}")
