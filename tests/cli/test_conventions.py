"""The command line fits the conventions: ``-h``, ``--version``, whole summaries, placeholders
that say what goes there, the suffixes each command takes, and ``--pcd-data``."""

from __future__ import annotations

import importlib.metadata
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

import reflectfilter
from reflectfilter.cli import app, main
from reflectfilter.io import read_scan, write_scan
from reflectfilter.scan import ScanTuple

ROOT = Path(__file__).resolve().parents[2]
#: What every command has, whatever else joins them.
COMMANDS = (
    "filter",
    "info",
    "postfilter",
    "config",
    "profiles",
    "simulate",
    "eval",
    "demo",
    "view",
    "bench",
)
#: The single-scan formats the readers take.
SUFFIXES = (".pcd", ".ply", ".las", ".laz")


def _commands() -> dict[str, object]:
    import typer

    group = typer.main.get_command(app)
    return dict(group.commands)  # type: ignore[attr-defined]


def _help(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    assert main([*args, "--help"]) == 0
    return capsys.readouterr().out


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("reflectfilter: error: ")
    return err[0]


def test_every_command_is_there() -> None:
    assert set(COMMANDS) <= set(_commands())


@pytest.mark.parametrize("command", [c for c in COMMANDS if c != "bench"])
def test_dash_h_is_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, "-h"]) == 0
    short = capsys.readouterr().out
    assert short.startswith(f"Usage: reflectfilter {command} ")
    assert short == _help(capsys, command)


def test_dash_h_of_the_app_and_of_bench(capfd: pytest.CaptureFixture[str]) -> None:
    assert main(["-h"]) == 0
    assert capfd.readouterr().out.startswith("Usage: reflectfilter [OPTIONS] COMMAND")
    # bench hands its options to `python -m benchmarks`, whose help -h is too.
    assert main(["bench", "-h"]) == 0
    assert "usage: python -m benchmarks" in capfd.readouterr().out


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--version"]) == 0
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert capsys.readouterr().out == f"reflectfilter {project['version']}\n"
    assert importlib.metadata.version("reflectfilter") == reflectfilter.__version__


def test_summaries_are_whole_and_one_line(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "80")
    text = _help(capsys)
    section = text.split("Commands:\n", 1)[1]
    assert "..." not in section
    lines = {
        ln.split()[0]: ln for ln in section.splitlines() if ln.startswith("  ") and ln[2] != " "
    }
    for name, cmd in _commands().items():
        first = " ".join(str(cmd.callback.__doc__).split("\n\n")[0].split())  # type: ignore[attr-defined]
        assert first.endswith("."), (name, first)
        assert lines[name].split(None, 1)[1] == first, name
        assert len(lines[name]) <= 80


@pytest.mark.parametrize(
    ("command", "usage", "placeholders"),
    [
        ("filter", "SCAN...", ["-o, --output OUT", "--objects JSON", "--config YAML"]),
        ("info", "BAG", ["-t, --topic TOPIC"]),
        ("postfilter", "SCAN...", ["-o, --output FOLDER", "--poses FILE"]),
        ("simulate", "SCENE", ["-o, --output OUT", "--seed N"]),
        ("eval", "[SCENE]...", ["--seeds N,N,...", "--json JSON"]),
        ("demo", "", ["--out FOLDER"]),
        ("view", "PATH...", ["--port PORT"]),
        ("config", "", ["--config YAML", "--profile NAME"]),
    ],
)
def test_placeholders_say_what_goes_there(
    command: str, usage: str, placeholders: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    text = _help(capsys, command)
    assert text.splitlines()[0] == f"Usage: reflectfilter {command} [OPTIONS] {usage}".rstrip()
    if usage:
        assert re.search(rf"^  {re.escape(usage)}  ", text, re.MULTILINE), text
    for p in placeholders:
        assert re.search(rf"^  {re.escape(p)} ", text, re.MULTILINE), (p, text)
    # No Python types or braces in place of a placeholder.
    assert not re.search(r"<(path|str|int|list\[\w+\])>|\{\w+\}", text), text


@pytest.mark.parametrize(
    ("command", "extra"),
    [
        ("filter", [".bag", ".db3", ".mcap"]),
        ("simulate", []),
        ("postfilter", ["bag"]),
        ("view", []),
        ("eval", []),
    ],
)
def test_every_suffix_is_named(
    command: str, extra: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    text = " ".join(_help(capsys, command).split())
    for suffix in (*SUFFIXES, *extra):
        assert suffix in text, suffix


# --pcd-data ------------------------------------------------------------------------------

#: A wall of 60 x 50 points 3 m in front of the sensor, on a grid of 1/64 m (numbers exact
#: in binary and short in text; dense enough that no point is an outlier), and 10 points
#: 0.125 m from it, closer than the range filter's 0.3 m: those are FILTERED (label 5), the
#: wall VALID (label 0).
_N = 3000
_NEAR = 10


def _wall() -> ScanTuple:
    i = np.arange(_N)
    xyz = np.c_[(i % 60 - 30) / 64, np.full(_N, 3.0), (i // 60) / 64]
    xyz[:_NEAR] = (0.0, 0.125, 0.0)
    return ScanTuple.from_arrays(xyz, intensity=np.full(_N, 100.0), echo=np.ones(_N))


@pytest.fixture(scope="module")
def wall(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("wall") / "wall.pcd"
    write_scan(path, _wall())
    return path


def test_pcd_data_ascii_reads_by_eye(wall: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.pcd"
    assert main(["filter", str(wall), "-o", str(out), "--pcd-data", "ascii"]) == 0
    lines = out.read_text(encoding="ascii").splitlines()
    assert "FIELDS x y z intensity echo label rx ry rz" in lines
    body = lines[lines.index("DATA ascii") + 1 :]
    assert len(body) == _N
    assert body[0] == "0 0.125 0 100 1 5 0 0.125 0"  # too close: filtered, not moved
    # Point 1531: column 31, row 25 of the wall; valid, its corrected place its own.
    assert body[1531] == "0.015625 3 0.390625 100 1 0 0.015625 3 0.390625"


def test_pcd_data_binary_compressed_keeps_the_labels_of_binary(wall: Path, tmp_path: Path) -> None:
    scans = {}
    for data in ("binary", "binary_compressed"):
        out = tmp_path / f"{data}.pcd"
        assert main(["filter", str(wall), "-o", str(out), "--pcd-data", data]) == 0
        assert f"\nDATA {data}\n".encode() in out.read_bytes()[:400]
        scans[data] = read_scan(out)
    labels = scans["binary"].fields["label"]
    assert (labels[:_NEAR] == 5).all() and (labels[_NEAR:] == 0).all()
    assert np.array_equal(scans["binary_compressed"].fields["label"], labels)
    for name in ("rx", "ry", "rz"):
        assert np.array_equal(scans["binary_compressed"].fields[name], scans["binary"].fields[name])


def test_pcd_data_is_binary_by_default(wall: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.pcd"
    assert main(["filter", str(wall), "-o", str(out)]) == 0
    assert b"\nDATA binary\n" in out.read_bytes()[:400]


def test_a_bad_pcd_data_is_one_line_and_exit_2(
    wall: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out.pcd"
    assert main(["filter", str(wall), "-o", str(out), "--pcd-data", "text"]) == 2
    line = _one_error_line(capsys)
    assert "--pcd-data" in line and "'text'" in line and "binary_compressed" in line
    assert not out.exists()


def test_pcd_data_without_a_pcd_output_is_refused(
    wall: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out.ply"
    assert main(["filter", str(wall), "-o", str(out), "--pcd-data", "ascii"]) == 2
    assert "--pcd-data" in _one_error_line(capsys)
    assert main(["simulate", "paper-mirror", "-o", str(out), "--pcd-data", "ascii"]) == 2
    assert "--pcd-data" in _one_error_line(capsys)
    assert list(tmp_path.iterdir()) == []  # nothing simulated, nothing written


def test_pcd_data_applies_to_the_pcd_outputs_of_a_folder(tmp_path: Path) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    write_scan(folder / "a.pcd", _wall())
    write_scan(folder / "b.ply", _wall())
    out = tmp_path / "out"
    assert main(["filter", str(folder), "-o", str(out), "--pcd-data", "ascii"]) == 0
    assert "\nDATA ascii\n" in (out / "a.pcd").read_text(encoding="ascii")
    head = (out / "b.ply").read_bytes()[:200]
    assert b"format binary_little_endian 1.0" in head  # PLY: its own default encoding
    assert np.array_equal(
        read_scan(out / "b.ply").fields["label"], read_scan(out / "a.pcd").fields["label"]
    )


def test_pcd_data_of_simulate_and_postfilter(tmp_path: Path) -> None:
    sim = tmp_path / "sim.pcd"
    assert main(["simulate", "paper-mirror", "-o", str(sim), "--pcd-data", "ascii"]) == 0
    assert "\nDATA ascii\n" in sim.read_text(encoding="ascii")[:600]
    folder = tmp_path / "seq"
    folder.mkdir()
    write_scan(folder / "1.pcd", _wall())
    write_scan(folder / "2.ply", _wall())
    out = tmp_path / "post"
    args = ["postfilter", str(folder), "-o", str(out), "--pcd-data", "binary_compressed"]
    assert main(args) == 0
    for name in ("map.pcd", "1.pcd"):
        assert b"\nDATA binary_compressed\n" in (out / name).read_bytes()[:400], name
    assert b"format binary_little_endian" in (out / "2.ply").read_bytes()[:200]
