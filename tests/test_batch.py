"""Folders of scans: one process, a process pool, a Dask cluster; the same files either way."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from reflectfilter.cli import main
from reflectfilter.io import read_scan, write_scan
from reflectfilter.sim import load_scene, simulate

N_SCANS = 4


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A few different, smallish scans (every 3rd point of the mirror scene, shifted)."""
    root = tmp_path_factory.mktemp("batch")
    scan = simulate(load_scene("paper-mirror"), seed=0).scan
    for i in range(N_SCANS):
        write_scan(root / f"scan{i}.pcd", scan.select(np.arange(i, len(scan), 3)))
    return root


@pytest.fixture(scope="module")
def serial_out(folder: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("serial")
    assert main(["filter", str(folder), "-o", str(out)]) == 0
    return out


def _same_outputs(a: Path, b: Path) -> None:
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert len([n for n in names if n.endswith(".pcd")]) == N_SCANS
    for name in names:
        if name.endswith(".pcd"):
            sa, sb = read_scan(a / name), read_scan(b / name)
            assert np.array_equal(sa.fields["label"], sb.fields["label"])
            assert np.array_equal(sa.xyz, sb.xyz)


def _summary_names(text: str) -> list[str]:
    return sorted(line.split(":")[0] for line in text.splitlines() if line.strip())


def test_serial_folder_writes_every_scan(serial_out: Path) -> None:
    assert sorted(p.name for p in serial_out.glob("*.objects.json")) == [
        f"scan{i}.objects.json" for i in range(N_SCANS)
    ]


def test_process_pool_gives_the_same_files(
    folder: Path, serial_out: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "pool"
    assert main(["filter", str(folder), "-o", str(out), "--jobs", "2"]) == 0
    assert _summary_names(capsys.readouterr().out) == [f"scan{i}.pcd" for i in range(N_SCANS)]
    _same_outputs(serial_out, out)


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_broken_scan_is_one_error_line_and_the_others_go_on(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], jobs: str
) -> None:
    src = tmp_path / "in"
    src.mkdir()
    (src / "a.pcd").write_bytes((folder / "scan0.pcd").read_bytes())
    (src / "b.pcd").write_text("not a pcd file\n")
    (src / "c.pcd").write_bytes((folder / "scan1.pcd").read_bytes())
    out = tmp_path / "out"
    assert main(["filter", str(src), "-o", str(out), "-j", jobs]) == 2
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert len(err) == 1 and err[0].startswith("reflectfilter: error: ") and "b.pcd" in err[0]
    assert _summary_names(captured.out) == ["a.pcd", "c.pcd"]  # the scans after it too
    assert sorted(p.name for p in out.iterdir()) == [
        "a.objects.json",
        "a.pcd",
        "c.objects.json",
        "c.pcd",
    ]  # nothing of b, no temporary file
    for name, original in (("a.pcd", "scan0.pcd"), ("c.pcd", "scan1.pcd")):
        assert len(read_scan(out / name)) == len(read_scan(folder / original))


def test_folder_mode_leaves_stderr_empty(
    folder: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    assert main(["filter", str(folder), "-o", str(tmp_path / "out")]) == 0
    assert capfd.readouterr().err == ""


def test_jobs_must_be_positive(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["filter", str(folder), "-o", str(tmp_path / "o"), "--jobs", "0"]) == 2
    assert "--jobs" in capsys.readouterr().err


def test_dask_without_the_extra_names_it(
    folder: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails as if not installed
    args = ["filter", str(folder), "-o", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1"]
    assert main(args) == 2
    assert "reflectfilter[dask]" in capsys.readouterr().err


def test_dask_local_cluster_one_task_per_scan(
    folder: Path, serial_out: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    distributed = pytest.importorskip(
        "distributed", reason="Dask is an optional extra: pip install 'reflectfilter[dask]'"
    )
    out = tmp_path / "dask"
    # Threads in this process: starts in a second; the tasks are the same as on a cluster.
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        args = ["filter", str(folder), "-o", str(out), "--scheduler", cluster.scheduler_address]
        assert main(args) == 0
    assert _summary_names(capsys.readouterr().out) == [f"scan{i}.pcd" for i in range(N_SCANS)]
    _same_outputs(serial_out, out)


@pytest.mark.parametrize(
    ("jobs", "signum", "group"),
    [("1", signal.SIGINT, True), ("2", signal.SIGINT, True), ("2", signal.SIGTERM, False)],
)
def test_a_signal_stops_the_batch_with_every_finished_output_whole(
    folder: Path, tmp_path: Path, jobs: str, signum: int, group: bool
) -> None:
    src = tmp_path / "in"
    src.mkdir()
    for k in range(8):
        (src / f"s{k}.pcd").write_bytes((folder / f"scan{k % N_SCANS}.pcd").read_bytes())
    before = {p.name: p.read_bytes() for p in src.iterdir()}
    out = tmp_path / "out"
    cli = Path(sys.executable).with_name("reflectfilter")
    proc = subprocess.Popen(
        [str(cli), "filter", str(src), "-o", str(out), "-j", jobs],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # a group of its own, as a terminal gives (Ctrl-C: all of it)
    )
    first = proc.stdout.readline() if proc.stdout else ""
    assert first.startswith("s"), first
    if group:
        os.killpg(proc.pid, signum)
    else:
        os.kill(proc.pid, signum)
    rest = proc.stdout.read() if proc.stdout else ""  # what readline buffered beyond a line too
    err = proc.communicate(timeout=600)[1]
    assert proc.returncode == 128 + signum
    lines = err.splitlines()
    assert len(lines) == 1, lines  # no traceback from any worker
    done = int(lines[0].removeprefix("reflectfilter: interrupted: ").split(" of 8 ")[0])
    assert 1 <= done < 8
    names = _summary_names(first + rest)
    assert len(names) == done
    made = sorted(p.name for p in out.iterdir())
    assert made == sorted(names + [n.replace(".pcd", ".objects.json") for n in names])
    for name in names:  # whole: every point of its input, labelled
        assert len(read_scan(out / name).fields["label"]) == len(read_scan(src / name))
    assert {p.name: p.read_bytes() for p in src.iterdir()} == before
