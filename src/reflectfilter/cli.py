"""The command line: a thin layer over the library.

Every :class:`~reflectfilter.errors.ReflectFilterError` and every usage error is caught
here once and becomes one line on stderr with exit code 2.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError, OutputError, ReflectFilterError, ScanFormatError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Find mirrors and glass in multi-echo lidar scans and clean the scans.",
)

SCAN_SUFFIXES = (".pcd", ".ply", ".las", ".laz")


def _echo_err(message: str) -> None:
    typer.echo(message, err=True)


def load_config(path: Path | None, profile: str | None = None) -> Config:
    """The configuration: defaults, a sensor profile, then the user's YAML on top."""
    from reflectfilter.profiles import apply_profile

    cfg = apply_profile(Config(), profile) if profile else Config()
    if path is None:
        return cfg
    user = Config.load(path)  # validated on its own first: errors name the file
    if not profile:
        return user
    # Only what the file sets overrides the profile (issue 4: the profile used to win).
    import yaml

    data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    return cfg.updated(**data)


def expand_inputs(inputs: list[Path]) -> list[Path]:
    """Files as given; folders expand to the scans they hold, sorted by name."""
    out: list[Path] = []
    for p in inputs:
        if p.is_dir() and not (p / "metadata.yaml").is_file():  # a ROS 2 bag is a folder
            found = sorted(f for f in p.iterdir() if f.suffix.lower() in SCAN_SUFFIXES)
            if not found:
                raise ScanFormatError(f"{p}: folder holds no .pcd, .ply, .las or .laz scans")
            out.extend(found)
        elif p.exists():
            out.append(p)
        else:
            raise ScanFormatError(f"{p}: no such file or folder")
    return out


def _summary(name: str, n: int, objects: list[dict[str, object]], ms: float) -> str:
    objs = ", ".join(f"{o['type']} {o['width']:.2f} x {o['height']:.2f} m" for o in objects)
    return (
        f"{name}: {n} points, {len(objects)} objects"
        + (f" ({objs})" if objs else "")
        + (f", {ms:.0f} ms")
    )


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
    # --- issue 6: bag options ---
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
    # --- end issue 6 ---
    # --- issue 5: batches ---
    jobs: Annotated[
        int, typer.Option("--jobs", "-j", help="Scans filtered at once, in worker processes.")
    ] = 1,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Dask scheduler address: one task per scan there."),
    ] = None,
    # --- end issue 5 ---
) -> None:
    """Pre-filter scans: label every point, find mirrors and glass."""
    from reflectfilter.io.bag import is_bag  # issue 6

    # --- issue 6: a bag in, a bag out (every message copied, results added) ---
    if any(is_bag(p) for p in inputs):
        if len(inputs) != 1 or objects is not None:
            raise OutputError("a bag is filtered on its own, its objects go into the output bag")
        _filter_bag(inputs[0], output, load_config(config, profile), topic, joint, frame, storage)
        return
    # --- end issue 6 ---
    files = expand_inputs(inputs)
    many = len(files) > 1 or any(p.is_dir() for p in inputs)
    if many and objects is not None:
        raise OutputError("--objects takes one input; with many, each scan's JSON goes beside it")
    load_config(config, None)  # a bad config fails before any scan is read
    targets = _plan(files, output, objects, many)
    from reflectfilter.batch import filter_scans, progress_bar  # issue 5

    with progress_bar(many) as bar:
        for line in filter_scans(
            targets, config, profile, jobs=jobs, scheduler=scheduler, progress=bar
        ):
            typer.echo(line)


# --- issue 6: bags ---------------------------------------------------------------------------


def _filter_bag(
    src: Path,
    dst: Path,
    cfg: Config,
    topics: list[str] | None,
    joint: str | None,
    frame: str | None,
    storage: str | None,
) -> None:
    from reflectfilter.io.bag import filter_bag
    from reflectfilter.io.console import bag_feedback
    from reflectfilter.pipeline import PreFilter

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


# --- end issue 6 ---


def _plan(
    files: list[Path], output: Path, objects: Path | None, many: bool
) -> list[tuple[Path, Path, Path | None]]:
    """(input, output scan, objects JSON) per scan; with many, the output folder is made."""
    if not many:
        return [(files[0], output, objects)]
    if output.exists() and not output.is_dir():
        raise OutputError(f"{output}: with many inputs the output must be a folder")
    try:
        output.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{output}: cannot create folder ({exc.strerror})") from None
    return [(f, output / f.name, output / f"{f.stem}.objects.json") for f in files]


def _write_outputs(
    out_path: Path, json_path: Path | None, labelled: object, doc: dict[str, object]
) -> None:
    """Write the scan and its JSON; both or neither (atomic renames)."""
    from reflectfilter.io import atomic_write, write_scan
    from reflectfilter.scan import ScanTuple

    assert isinstance(labelled, ScanTuple)
    if json_path is None:
        write_scan(out_path, labelled)
        return
    with atomic_write(json_path) as tmp_json:
        tmp_json.write_text(json.dumps(doc, indent=2), encoding="utf-8")
        write_scan(out_path, labelled)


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
    # --- issue 7: post-filter ---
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
    # --- end issue 7 ---
    # --- issue 4: labelled real scans ---
    mapping: Annotated[
        str, typer.Option("--mapping", help="Label mapping of labelled real scans (3dref).")
    ] = "3dref",
    profile: Annotated[
        str | None,
        typer.Option("--profile", help="Sensor profile of real scans (default: from the layout)."),
    ] = None,
    # --- end issue 4 ---
    # --- scene families ---
    family: Annotated[
        str | None,
        typer.Option("--family", help="Evaluate drawn scenes of a family (a name or 'all')."),
    ] = None,
    n_scenes: Annotated[int, typer.Option("--scenes", help="With --family: scenes a family.")] = 50,
    split: Annotated[
        str, typer.Option("--split", help="With --family: seeds of the 'dev' or 'test' split.")
    ] = "test",
    # --- end scene families ---
) -> None:
    """Simulate scenes (or read labelled real scans), filter them, print metrics and targets."""
    from rich.console import Console

    if family is not None:
        from reflectfilter.eval.families import run_family_eval

        cfg = load_config(config)
        run_family_eval(family, n_scenes, split, cfg, json_out, Console(width=200))
        return

    if scenes and _are_scan_paths(scenes):  # issue 4: labelled real data
        _eval_real([Path(s) for s in scenes], mapping, config, profile, json_out)
        return

    from reflectfilter.eval.report import point_table, target_rows, target_table
    from reflectfilter.eval.simulated import evaluate_scene
    from reflectfilter.eval.targets import TARGET_SCENES

    seed_list = _parse_seeds(seeds)
    cfg = load_config(config)
    # --- issue 7: post-filter ---
    if trajectory or sequence:
        from reflectfilter.postfilter.command import run_postfilter_eval
        from reflectfilter.profiles import profile_for_scan

        def cfg_for(scan: object) -> Config:
            from reflectfilter.scan import ScanTuple

            assert isinstance(scan, ScanTuple)
            return load_config(config, profile or profile_for_scan(scan))

        files = expand_inputs(sequence) if sequence else []
        run_postfilter_eval(
            trajectory or [],
            seed_list,
            cfg,
            files,
            poses,
            cfg_for,
            mapping,
            json_out,
            Console(width=200),
        )
        return
    # --- end issue 7 ---
    names = scenes or list(TARGET_SCENES)
    evals = [evaluate_scene(s, seed, cfg) for s in names for seed in seed_list]
    rows = target_rows(evals)
    console = Console(width=200)  # wide tables stay readable in files and CI logs
    console.print(point_table(evals))
    console.print(target_table(rows))
    if json_out is not None:
        from reflectfilter.io import atomic_write

        doc = {"scans": [e.as_dict() for e in evals], "targets": rows}
        with atomic_write(json_out) as tmp:
            tmp.write_text(json.dumps(doc, indent=2, default=float), encoding="utf-8")


# --- issue 7: post-filter -------------------------------------------------------------------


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
    from reflectfilter.postfilter.command import read_inputs, run_postfilter
    from reflectfilter.postfilter.output import Phantoms
    from reflectfilter.profiles import profile_for_scan

    try:
        mode = Phantoms(phantoms)
    except ValueError:
        raise ConfigError(f"--phantoms: expected 'restore' or 'remove', got '{phantoms}'") from None
    files = [q for p in inputs for q in ([p] if _is_bag_path(p) else expand_inputs([p]))]
    scans = read_inputs(files, poses, topic or (), frame)

    def cfg_for(scan: object) -> Config:
        from reflectfilter.scan import ScanTuple

        assert isinstance(scan, ScanTuple)
        return load_config(config, profile or profile_for_scan(scan))

    run_postfilter(scans, output, cfg_for, mode, map_name, typer.echo, _echo_err)


def _is_bag_path(path: Path) -> bool:
    from reflectfilter.io.bag import is_bag

    return bool(is_bag(path))


# --- end issue 7 ---


@app.command(
    "bench",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    add_help_option=False,
)
def bench_cmd(ctx: typer.Context) -> None:
    """Speed: stage timings beside an Open3D-built reference, cold start, batches (issue 5).

    The options are those of `python -m benchmarks` (see `reflectfilter bench --help`).
    """
    root = Path(__file__).resolve().parents[2]  # src layout: the checkout holds benchmarks/
    if (root / "benchmarks" / "__init__.py").is_file():
        # First on the path: some installed packages ship a top-level `benchmarks` of theirs.
        sys.path.insert(0, str(root))
    try:
        from benchmarks.cli import main as bench_main
    except ImportError:
        raise ReflectFilterError(
            "the benchmark lives in the source tree (benchmarks/): run it from a checkout"
        ) from None
    raise typer.Exit(bench_main(list(ctx.args)))


@app.command("demo")
def demo_cmd(
    out: Annotated[Path, typer.Option("--out", help="Folder for the pictures.")] = Path("demo-out"),
    seed: Annotated[int, typer.Option("--seed", help="Random seed of the simulation.")] = 0,
) -> None:
    """The paper's two experiments: simulate, filter, compare with its table, draw pictures."""
    from rich.console import Console

    from reflectfilter.demo import run_demo

    run_demo(out, seed=seed, console=Console(width=200))


# --- issue 4: labelled real scans ---------------------------------------------------------


def _are_scan_paths(args: list[str]) -> bool:
    """Whether the arguments name scans (folders, or files other than scene YAML)."""
    real = [
        Path(a).is_dir() or (Path(a).is_file() and not a.endswith((".yaml", ".yml"))) for a in args
    ]
    if any(real) and not all(real):
        raise ConfigError("eval: give either scene names or scan files and folders, not both")
    return all(real)


def _eval_real(
    inputs: list[Path],
    mapping: str,
    config: Path | None,
    profile: str | None,
    json_out: Path | None,
) -> None:
    """Evaluate labelled real scans per frame and pooled, under both rules (issue 4)."""
    from rich.console import Console

    from reflectfilter.eval.real import (
        FrameEvaluation,
        evaluate_scan,
        frame_table,
        mapping_named,
        pooled,
        target_rows,
        target_table,
    )
    from reflectfilter.io import read_scan
    from reflectfilter.profiles import profile_for_scan

    labels = mapping_named(mapping)
    frames: list[FrameEvaluation] = []
    for path in expand_inputs(inputs):
        scan = read_scan(path)
        name = profile or profile_for_scan(scan)
        cfg = load_config(config, name)
        frames.append(evaluate_scan(scan, cfg, labels, path.name, name or cfg.sensor.name))
    total = pooled(frames)
    rows = target_rows(total)
    console = Console(width=200)
    console.print(frame_table(frames, total))
    console.print(target_table(rows))
    if json_out is not None:
        from reflectfilter.io import atomic_write

        doc = {
            "mapping": mapping,
            "frames": [f.as_dict() for f in frames],
            "total": {rule: figs.as_dict() for rule, figs in total.items()},
            "targets": rows,
        }
        with atomic_write(json_out) as tmp:
            tmp.write_text(json.dumps(doc, indent=2, default=float), encoding="utf-8")


# --- end issue 4 ----------------------------------------------------------------------------


def _parse_seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--seeds: expected comma-separated integers, got '{text}'") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ConfigError(f"--seeds: expected non-negative integers, got '{text}'")
    return seeds


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning every known error into one line and exit code 2."""
    try:
        app(args=argv, standalone_mode=False)
    except ReflectFilterError as exc:
        _echo_err(f"reflectfilter: error: {exc}")
        return 2
    except typer.Exit as exc:
        return int(exc.exit_code)
    except typer.Abort:
        _echo_err("reflectfilter: aborted")
        return 130
    except typer.TyperException as exc:  # usage errors: bad option, missing argument, ...
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        if type(exc).__name__ == "NoArgsIsHelpError":  # bare `reflectfilter`: the help
            typer.echo(message)
            return 0
        _echo_err(f"reflectfilter: error: {message}")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
