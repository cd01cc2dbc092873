"""``view`` and ``bench``: the browser view of results, and the speed benchmark."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import typer

from reflectfilter.cli.app import app
from reflectfilter.cli.options import SUFFIXES
from reflectfilter.errors import ReflectFilterError
from reflectfilter.profiles import load_config


@app.command("view")
def view_cmd(
    paths: Annotated[
        list[Path],
        typer.Argument(
            help=f"Filtered scans ({SUFFIXES} with label, rx ry rz), raw scans "
            "(filtered first), or one post-filter output folder.",
            metavar="PATH",
        ),
    ],
    objects: Annotated[
        Path | None,
        typer.Option(
            "--objects",
            metavar="JSON",
            help="Objects JSON of one filtered scan (default: beside it).",
        ),
    ] = None,
    config: Annotated[
        Path | None,
        typer.Option("--config", metavar="YAML", help="YAML configuration for raw scans."),
    ] = None,
    port: Annotated[
        int, typer.Option("--port", metavar="PORT", help="Port (the next free one if taken).")
    ] = 8080,
    host: Annotated[
        str,
        typer.Option(
            "--host", metavar="ADDRESS", help="Address to listen on (0.0.0.0: every interface)."
        ),
    ] = "127.0.0.1",
    timing: Annotated[
        bool,
        typer.Option(
            "--timing",
            help="Print on stderr where the start went (viser's import, reading the scans, "
            "the scene), once the address is out.",
        ),
    ] = False,
) -> None:
    """A 3D view of scans and their objects in the browser.

    Labels can be switched on and off, phantoms moved to their real place; objects and
    the sensor pose are drawn. Prints the
    address and serves until Ctrl-C (optional extra: pip install 'reflectfilter[view]').
    """
    import time

    from reflectfilter.view.model import load_view
    from reflectfilter.view.server import Viewer, require_viser

    t0 = time.perf_counter()
    require_viser()  # a missing extra fails before any scan is read
    t1 = time.perf_counter()
    viewer: Viewer | None = None
    # Ctrl-C at any moment (reading, filtering, serving) is main's one line and exit code 130.
    try:
        model = load_view(paths, objects, load_config(config) if config else None)
        t2 = time.perf_counter()
        viewer = Viewer(model, host=host, port=port)
        t3 = time.perf_counter()
        typer.echo(f"reflectfilter view: {viewer.url} (Ctrl-C to stop)")
        if timing:
            typer.echo(
                f"view: viser imported in {t1 - t0:.2f} s, scans read in {t2 - t1:.2f} s, "
                f"server and scene in {t3 - t2:.2f} s",
                err=True,
            )
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        if viewer is not None:
            viewer.close()
        raise typer.Abort() from None


@app.command(
    "bench",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    add_help_option=False,
)
def bench_cmd(ctx: typer.Context) -> None:
    """Speed: stage timings, cold start and batches.

    Stage timings beside an Open3D-built reference. The options are those of
    `python -m benchmarks` (see `reflectfilter bench --help`).
    """
    # The benchmark is a tool of the source tree, not part of the package (an installed
    # package may ship a top-level `benchmarks` of its own): it runs as `python -m
    # benchmarks` in a process of its own with the checkout first on that process's path,
    # so this one neither imports it nor changes its own import path; relative paths in
    # its options still mean the user's working folder.
    root = Path(__file__).resolve().parents[3]  # src layout: the checkout holds benchmarks/
    if not (root / "benchmarks" / "__main__.py").is_file():
        raise ReflectFilterError(
            "the benchmark lives in the source tree (benchmarks/): run it from a checkout"
        )
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, (str(root), env.get("PYTHONPATH"))))
    done = subprocess.run([sys.executable, "-m", "benchmarks", *ctx.args], env=env, check=False)
    raise typer.Exit(done.returncode)
