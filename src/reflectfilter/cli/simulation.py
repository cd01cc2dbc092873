"""``simulate``, ``eval`` and ``demo``: simulated scenes, the figures, the paper's experiments."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from reflectfilter.cli.app import app
from reflectfilter.cli.options import SUFFIXES, ConfigOption, PcdDataOption, pcd_data_for
from reflectfilter.errors import ConfigError
from reflectfilter.io.sources import expand_inputs
from reflectfilter.profiles import config_for, load_config


@app.command("simulate")
def simulate_cmd(
    scene: Annotated[
        str,
        typer.Argument(help="Built-in scene name or scene YAML file.", metavar="SCENE"),
    ],
    output: Annotated[
        Path,
        typer.Option("-o", "--output", metavar="OUT", help=f"Output scan ({SUFFIXES})."),
    ],
    seed: Annotated[int, typer.Option("--seed", metavar="N", help="Random seed.")] = 0,
    pcd_data: PcdDataOption = None,
) -> None:
    """Simulate a multi-echo scan of a scene, and its ground truth.

    Writes OUT and, beside it, OUT without its suffix + .truth.npz and .truth.json.
    """
    from reflectfilter.io import write_scan
    from reflectfilter.sim import load_scene, save_truth, simulate

    data = pcd_data_for(pcd_data, [output])
    sim = simulate(load_scene(scene), seed=seed)
    write_scan(output, sim.scan, data=data)
    save_truth(output.with_suffix(""), sim)
    typer.echo(f"{output}: {len(sim.scan)} points, truth in {output.with_suffix('')}.truth.*")


@app.command("eval")
def eval_cmd(
    scenes: Annotated[
        list[str] | None,
        typer.Argument(
            help="Built-in scene names or scene YAML files (default: the paper's); or labelled "
            f"scan files ({SUFFIXES}) or folders (real data, see --mapping).",
            metavar="SCENE",
        ),
    ] = None,
    seeds: Annotated[
        str, typer.Option("--seeds", metavar="N,N,...", help="Comma-separated seeds.")
    ] = "0,1,2",
    config: ConfigOption = None,
    json_out: Annotated[
        Path | None, typer.Option("--json", metavar="JSON", help="Write the figures as JSON.")
    ] = None,
    trajectory: Annotated[
        list[str] | None,
        typer.Option(
            "--trajectory",
            metavar="NAME",
            help="Post-filter a simulated trajectory (a name, a YAML, or 'all').",
        ),
    ] = None,
    sequence: Annotated[
        list[Path] | None,
        typer.Option(
            "--sequence",
            metavar="SCAN",
            help="Post-filter labelled real scans (files or a folder).",
        ),
    ] = None,
    poses: Annotated[
        Path | None,
        typer.Option(
            "--poses", metavar="FILE", help="With --sequence: pose file 't x y z qx qy qz qw'."
        ),
    ] = None,
    mapping: Annotated[
        str,
        typer.Option("--mapping", metavar="NAME", help="Label mapping of labelled real scans."),
    ] = "3dref",
    profile: Annotated[
        str | None,
        typer.Option(
            "--profile",
            metavar="NAME",
            help="Sensor profile of real scans (default: from the layout).",
        ),
    ] = None,
    family: Annotated[
        str | None,
        typer.Option(
            "--family", metavar="NAME", help="Evaluate drawn scenes of a family (a name or 'all')."
        ),
    ] = None,
    n_scenes: Annotated[
        int, typer.Option("--scenes", metavar="N", help="With --family: scenes a family.")
    ] = 50,
    split: Annotated[
        str,
        typer.Option("--split", metavar="SPLIT", help="With --family: the 'dev' or 'test' seeds."),
    ] = "test",
) -> None:
    """Metrics and targets of the filter against a known truth.

    Simulates the scenes (or reads the labelled scans), filters them, and prints the
    point metrics and the targets met.
    """
    from rich.console import Console

    if family is not None:
        from reflectfilter.eval.families import run_family_eval

        cfg = load_config(config)
        run_family_eval(family, n_scenes, split, cfg, json_out, Console(width=200))
        return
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


@app.command("demo")
def demo_cmd(
    out: Annotated[
        Path, typer.Option("--out", metavar="FOLDER", help="Folder for the pictures.")
    ] = Path("demo-out"),
    seed: Annotated[
        int, typer.Option("--seed", metavar="N", help="Random seed of the simulation.")
    ] = 0,
) -> None:
    """The paper's two experiments beside its table, in pictures.

    Simulates the scenes, filters them, prints the figures beside the paper's and draws
    the pictures into FOLDER.
    """
    from rich.console import Console

    from reflectfilter.demo import run_demo

    run_demo(out, seed=seed, console=Console(width=200))
