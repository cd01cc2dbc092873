"""The command line: a thin layer over the library.

Every :class:`~reflectfilter.errors.ReflectFilterError` and every usage error is caught
here once and becomes one line on stderr with exit code 2.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

import typer

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError, OutputError, ReflectFilterError
from reflectfilter.io.sources import expand_inputs
from reflectfilter.profiles import config_for, load_config

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Find mirrors and glass in multi-echo lidar scans and clean the scans.",
)


def _echo_err(message: str) -> None:
    typer.echo(message, err=True)


class _Interrupts:
    """Ctrl-C (SIGINT) and SIGTERM: at once an exception, so that every output being written
    is removed whole; while a batch runs, the first asks it to stop after the scans in
    progress (their outputs complete), and only a second one breaks off at once."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.batch = False
        self.reported = False

    def __call__(self, signum: int, frame: object) -> None:
        first = self.signum is None
        self.signum = signum if first else self.signum
        if not (self.batch and first):
            raise KeyboardInterrupt

    @property
    def exit_code(self) -> int:
        return 128 + (self.signum or signal.SIGINT)

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield  # only the main thread may handle signals
            return
        before = {sig: signal.signal(sig, self) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for sig, handler in before.items():
                signal.signal(sig, handler)


_interrupts = _Interrupts()


@app.command("filter")
def filter_cmd(
    inputs: Annotated[
        list[Path], typer.Argument(help="Scan files (.pcd, .ply, .las, .laz), folders, or a bag.")
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Output file, or folder for many.")
    ],
    objects: Annotated[
        Path | None, typer.Option("--objects", help="Objects JSON (one input only).")
    ] = None,
    config: Annotated[Path | None, typer.Option("--config", help="YAML configuration.")] = None,
    profile: Annotated[
        str | None, typer.Option("--profile", help="Sensor profile (see `reflectfilter profiles`).")
    ] = None,
    topic: Annotated[
        list[str] | None,
        typer.Option("--topic", "-t", help="Bag: scan topic(s); two for one cloud per return."),
    ] = None,
    joint: Annotated[
        str | None, typer.Option("--joint", help="Bag: mount angle from this JointState joint.")
    ] = None,
    frame: Annotated[
        str | None, typer.Option("--frame", help="Bag: fixed frame of assembled scans (tf).")
    ] = None,
    storage: Annotated[
        str | None, typer.Option("--storage", help="Bag: ROS 2 output storage, sqlite3 or mcap.")
    ] = None,
    jobs: Annotated[
        int, typer.Option("--jobs", "-j", help="Scans filtered at once, in worker processes.")
    ] = 1,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Dask scheduler address: one task per scan there."),
    ] = None,
) -> None:
    """Pre-filter scans: label every point, find mirrors and glass."""
    from reflectfilter.io.bag import is_bag

    # A bag in, a bag out: every message copied, the results added.
    if any(is_bag(p) for p in inputs):
        if len(inputs) != 1 or objects is not None:
            raise OutputError("a bag is filtered on its own, its objects go into the output bag")
        _filter_bag(inputs[0], output, load_config(config, profile), topic, joint, frame, storage)
        return
    from reflectfilter.batch import filter_scans, prefilter_for
    from reflectfilter.io.console import progress_bar
    from reflectfilter.io.outputs import plan

    files = expand_inputs(inputs)
    many = len(files) > 1 or any(p.is_dir() for p in inputs)
    if many and objects is not None:
        raise OutputError("--objects takes one input; with many, each scan's JSON goes beside it")
    # Made before any folder is made or scan read, so that a bad config fails first; the
    # scans filtered in this process use it.
    prefilter_for(config, profile)
    targets = plan(files, output, objects, many)
    finished = failed = 0
    _interrupts.batch = True
    try:
        with progress_bar(many) as bar:
            for done in filter_scans(
                targets,
                config,
                profile,
                jobs=jobs,
                scheduler=scheduler,
                progress=bar,
                stop=lambda: _interrupts.signum is not None,
            ):
                finished += 1
                for warning in done.warnings:
                    _echo_err(f"reflectfilter: warning: {warning}")
                if done.failed:
                    failed += 1
                    _echo_err(f"reflectfilter: error: {done.line}")
                else:
                    typer.echo(done.line)
    except KeyboardInterrupt:
        pass  # a second signal: the scans in progress were given up, their outputs removed
    finally:
        _interrupts.batch = False
    if _interrupts.signum is not None:
        _echo_err(f"reflectfilter: interrupted: {finished} of {len(targets)} scans done")
        _interrupts.reported = True
        raise typer.Exit(_interrupts.exit_code)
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
    bag: Annotated[Path, typer.Argument(help="A ROS 1 .bag or a ROS 2 bag folder.")],
    topic: Annotated[list[str] | None, typer.Option("--topic", "-t", help="Scan topic(s).")] = None,
    joint: Annotated[str | None, typer.Option("--joint", help="JointState joint.")] = None,
    frame: Annotated[str | None, typer.Option("--frame", help="Fixed frame (tf).")] = None,
) -> None:
    """List a bag's topics and the scan source `filter` would use."""
    from reflectfilter.io.bag import bag_info, format_info

    typer.echo(format_info(bag_info(bag, topic or (), joint=joint, fixed_frame=frame)))


@app.command("config")
def config_cmd(
    config: Annotated[Path | None, typer.Option("--config", help="Start from this YAML.")] = None,
    profile: Annotated[str | None, typer.Option("--profile", help="Sensor profile.")] = None,
) -> None:
    """Print the configuration (defaults) as YAML, loadable with --config."""
    typer.echo(load_config(config, profile).to_yaml(), nl=False)


@app.command("profiles")
def profiles_cmd() -> None:
    """List the sensor profiles."""
    from reflectfilter.profiles import PROFILES

    for name, prof in PROFILES.items():
        typer.echo(f"{name}: {prof.description}")


@app.command("simulate")
def simulate_cmd(
    scene: Annotated[str, typer.Argument(help="Built-in scene name or scene YAML file.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output scan (.pcd).")],
    seed: Annotated[int, typer.Option("--seed", help="Random seed.")] = 0,
) -> None:
    """Simulate a multi-echo scan of a scene, with its ground truth beside it."""
    from reflectfilter.io import write_scan
    from reflectfilter.sim import load_scene, save_truth, simulate

    sim = simulate(load_scene(scene), seed=seed)
    write_scan(output, sim.scan)
    save_truth(output.with_suffix(""), sim)
    typer.echo(f"{output}: {len(sim.scan)} points, truth in {output.with_suffix('')}.truth.*")


@app.command("eval")
def eval_cmd(
    scenes: Annotated[
        list[str] | None,
        typer.Argument(
            help="Built-in scene names or scene YAML files; or labelled scan files or folders "
            "(real data, see --mapping)."
        ),
    ] = None,
    seeds: Annotated[str, typer.Option("--seeds", help="Comma-separated seeds.")] = "0,1,2",
    config: Annotated[Path | None, typer.Option("--config", help="YAML configuration.")] = None,
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Write the figures as JSON.")
    ] = None,
    trajectory: Annotated[
        list[str] | None,
        typer.Option(
            "--trajectory", help="Post-filter a simulated trajectory (a name, a YAML, or 'all')."
        ),
    ] = None,
    sequence: Annotated[
        list[Path] | None,
        typer.Option("--sequence", help="Post-filter labelled real scans (files or a folder)."),
    ] = None,
    poses: Annotated[
        Path | None,
        typer.Option("--poses", help="With --sequence: pose file 't x y z qx qy qz qw'."),
    ] = None,
    mapping: Annotated[
        str, typer.Option("--mapping", help="Label mapping of labelled real scans (3dref).")
    ] = "3dref",
    profile: Annotated[
        str | None,
        typer.Option("--profile", help="Sensor profile of real scans (default: from the layout)."),
    ] = None,
) -> None:
    """Simulate scenes (or read labelled real scans), filter them, print metrics and targets."""
    from rich.console import Console

    if scenes and _are_scan_paths(scenes):  # labelled real data
        from reflectfilter.eval.real import evaluate_and_print

        evaluate_and_print([Path(s) for s in scenes], mapping, config, profile, json_out)
        return

    from reflectfilter.eval.report import point_table, target_rows, target_table
    from reflectfilter.eval.simulated import evaluate_scene
    from reflectfilter.eval.targets import TARGET_SCENES

    seed_list = _parse_seeds(seeds)
    cfg = load_config(config)
    if trajectory or sequence:
        from reflectfilter.eval.postfilter import run_postfilter_eval

        files = expand_inputs(sequence) if sequence else []
        run_postfilter_eval(
            trajectory or [],
            seed_list,
            cfg,
            files,
            poses,
            config_for(config, profile),
            mapping,
            json_out,
            Console(width=200),
        )
        return
    names = scenes or list(TARGET_SCENES)
    evals = [evaluate_scene(s, seed, cfg) for s in names for seed in seed_list]
    rows = target_rows(evals)
    console = Console(width=200)  # wide tables stay readable in files and CI logs
    console.print(point_table(evals))
    console.print(target_table(rows))
    if json_out is not None:
        from reflectfilter.io.outputs import write_json

        write_json(json_out, {"scans": [e.as_dict() for e in evals], "targets": rows})


@app.command("postfilter")
def postfilter_cmd(
    inputs: Annotated[
        list[Path], typer.Argument(help="Scans in order (files with VIEWPOINT, folders, a bag).")
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder.")],
    poses: Annotated[
        Path | None,
        typer.Option("--poses", help="Pose file 't x y z qx qy qz qw'; a scan's name is its t."),
    ] = None,
    config: Annotated[Path | None, typer.Option("--config", help="YAML configuration.")] = None,
    profile: Annotated[
        str | None, typer.Option("--profile", help="Sensor profile (see `reflectfilter profiles`).")
    ] = None,
    phantoms: Annotated[
        str, typer.Option("--phantoms", help="In the map: 'restore' (to rx ry rz) or 'remove'.")
    ] = "restore",
    map_name: Annotated[str, typer.Option("--map", help="File name of the fused map.")] = "map.pcd",
    topic: Annotated[
        list[str] | None, typer.Option("--topic", "-t", help="Bag: scan topic(s).")
    ] = None,
    frame: Annotated[
        str | None, typer.Option("--frame", help="Bag: fixed frame (tf) of the scans.")
    ] = None,
) -> None:
    """Post-filter a sequence: fuse the objects of all scans, re-label every scan, build a map.

    Writes OUT/<scan> (re-labelled, in its input frame), OUT/objects.json (fused objects, the
    scans each was seen in) and OUT/map.pcd (all scans in the common frame, phantoms moved
    back or removed, glass kept as an obstacle).
    """
    from reflectfilter.io.bag import is_bag
    from reflectfilter.postfilter.command import read_inputs, run_postfilter
    from reflectfilter.postfilter.output import Phantoms

    try:
        mode = Phantoms(phantoms)
    except ValueError:
        raise ConfigError(f"--phantoms: expected 'restore' or 'remove', got '{phantoms}'") from None
    files = [q for p in inputs for q in ([p] if is_bag(p) else expand_inputs([p]))]
    scans = read_inputs(files, poses, topic or (), frame)

    cfg_for = config_for(config, profile)
    run_postfilter(scans, output, cfg_for, mode, map_name, typer.echo, _echo_err)


@app.command(
    "bench",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    add_help_option=False,
)
def bench_cmd(ctx: typer.Context) -> None:
    """Speed: stage timings beside an Open3D-built reference, cold start, batches.

    The options are those of `python -m benchmarks` (see `reflectfilter bench --help`).
    """
    # The benchmark is a tool of the source tree, not part of the package (an installed
    # package may ship a top-level `benchmarks` of its own): it runs as `python -m
    # benchmarks` in a process of its own with the checkout first on that process's path,
    # so this one neither imports it nor changes its own import path; relative paths in
    # its options still mean the user's working folder.
    root = Path(__file__).resolve().parents[2]  # src layout: the checkout holds benchmarks/
    if not (root / "benchmarks" / "__main__.py").is_file():
        raise ReflectFilterError(
            "the benchmark lives in the source tree (benchmarks/): run it from a checkout"
        )
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, (str(root), env.get("PYTHONPATH"))))
    done = subprocess.run([sys.executable, "-m", "benchmarks", *ctx.args], env=env, check=False)
    raise typer.Exit(done.returncode)


@app.command("demo")
def demo_cmd(
    out: Annotated[Path, typer.Option("--out", help="Folder for the pictures.")] = Path("demo-out"),
    seed: Annotated[int, typer.Option("--seed", help="Random seed of the simulation.")] = 0,
) -> None:
    """The paper's two experiments: simulate, filter, compare with its table, draw pictures."""
    from rich.console import Console

    from reflectfilter.demo import run_demo

    run_demo(out, seed=seed, console=Console(width=200))


@app.command("view")
def view_cmd(
    paths: Annotated[
        list[Path],
        typer.Argument(
            help="Filtered scans (.pcd, .ply, .las, .laz with label, rx ry rz), raw scans "
            "(filtered first), or one post-filter output folder.",
            metavar="PATH",
        ),
    ],
    objects: Annotated[
        Path | None,
        typer.Option("--objects", help="Objects JSON of one filtered scan (default: beside it)."),
    ] = None,
    config: Annotated[
        Path | None, typer.Option("--config", help="YAML configuration for raw scans.")
    ] = None,
    port: Annotated[int, typer.Option("--port", help="Port (the next free one if taken).")] = 8080,
    host: Annotated[
        str, typer.Option("--host", help="Address to listen on (0.0.0.0: every interface).")
    ] = "127.0.0.1",
) -> None:
    """A 3D view in the browser: labels switchable, phantoms movable, objects and sensor pose.

    Prints the address and serves until Ctrl-C (optional extra: pip install 'reflectfilter[view]').
    """
    import time

    from reflectfilter.view.model import load_view
    from reflectfilter.view.server import Viewer, require_viser

    require_viser()  # a missing extra fails before any scan is read
    viewer: Viewer | None = None
    # Ctrl-C at any moment (reading, filtering, serving) is main's one line and exit code 130.
    try:
        model = load_view(paths, objects, load_config(config) if config else None)
        viewer = Viewer(model, host=host, port=port)
        typer.echo(f"reflectfilter view: {viewer.url} (Ctrl-C to stop)")
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        if viewer is not None:
            viewer.close()
        raise typer.Abort() from None


def _are_scan_paths(args: list[str]) -> bool:
    """Whether the arguments name scans (folders, or files other than scene YAML)."""
    real = [
        Path(a).is_dir() or (Path(a).is_file() and not a.endswith((".yaml", ".yml"))) for a in args
    ]
    if any(real) and not all(real):
        raise ConfigError("eval: give either scene names or scan files and folders, not both")
    return all(real)


def _parse_seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--seeds: expected comma-separated integers, got '{text}'") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ConfigError(f"--seeds: expected non-negative integers, got '{text}'")
    return seeds


@app.command(
    "node",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
)
def node_cmd(
    ctx: typer.Context,
    config: Annotated[Path | None, typer.Option("--config", help="YAML config file.")] = None,
    profile: Annotated[str | None, typer.Option("--profile", help="Sensor profile.")] = None,
    topic: Annotated[
        list[str] | None, typer.Option("--topic", "-t", help="Input topic(s); default: guessed.")
    ] = None,
    package_path: Annotated[
        bool, typer.Option("--package-path", help="Print the folder for ROS_PACKAGE_PATH.")
    ] = False,
) -> None:
    """The live pre-filter: a ROS 1 node publishing ~labelled, ~valid, ~objects, /diagnostics.

    Further arguments go to ROS (`__name:=rf`, `_queue_size:=3`, `_outlier/n_inlier:=7`,
    `/points:=/velodyne_points`); the node's private parameters override these options.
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
    )


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning every known error into one line and exit code 2."""
    _interrupts.signum, _interrupts.reported = None, False
    try:
        with _interrupts.installed():
            # Outside standalone mode, click hands back a command's typer.Exit code as value.
            code = app(args=argv, standalone_mode=False)
    except ReflectFilterError as exc:
        _echo_err(f"reflectfilter: error: {exc}")
        return 2
    except typer.Exit as exc:
        return int(exc.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        _echo_err("reflectfilter: aborted")
        return _interrupts.exit_code
    except typer.TyperException as exc:  # usage errors: bad option, missing argument, ...
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        if type(exc).__name__ == "NoArgsIsHelpError":  # bare `reflectfilter`: the help
            typer.echo(message)
            return 0
        _echo_err(f"reflectfilter: error: {message}")
        return 2
    if _interrupts.signum is not None and not _interrupts.reported:
        # typer turns the KeyboardInterrupt of a signal into exit code 130 on its own.
        _echo_err("reflectfilter: aborted")
        return _interrupts.exit_code
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
