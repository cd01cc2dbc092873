"""The benchmark runs end to end on a small budget (its figures are shown, not asserted)."""

from __future__ import annotations

import io
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # benchmarks/ lives in the checkout (and dash ships its own)

from benchmarks.cli import parse, print_report  # noqa: E402
from benchmarks.run import BenchScan, Options, bench_open3d, benchmark  # noqa: E402

from reflectfilter.cli import main  # noqa: E402
from reflectfilter.config import Config  # noqa: E402
from reflectfilter.sim import load_scene, simulate  # noqa: E402

QUICK = Options(
    repeat=2, ref_repeat=1, warmup=0, open3d=False, real=False, cold_runs=0, batch_scans=0
)


def test_in_process_bench_checks_labels_and_prints_a_table() -> None:
    from rich.console import Console

    doc = benchmark(QUICK)
    scan = doc["scans"][0]
    assert scan["points"] > 100_000
    assert scan["ours"]["labels_equal_unoptimised"] is True
    assert {"outlier", "total"} <= set(scan["ours"]["stages"])
    assert scan["ours"]["wall_ms"]["n"] == 2
    assert doc["targets"][0]["target"].startswith("warm")
    out = io.StringIO()
    print_report(doc, Console(file=out, width=200))
    assert "wall (whole call)" in out.getvalue() and "targets" in out.getvalue()


def test_options_and_help(capfd: pytest.CaptureFixture[str]) -> None:
    opts, json_out = parse(["--repeat", "3", "--batch-jobs", "1,2", "--json"])
    assert opts.repeat == 3 and opts.batch_jobs == [1, 2] and json_out == "-"
    # `reflectfilter bench` runs `python -m benchmarks` in a process of its own: its exit
    # code comes back, and this process has not imported the benchmark through the CLI.
    before = set(sys.modules)
    assert main(["bench", "--help"]) == 0
    assert "--ref-repeat" in capfd.readouterr().out
    assert main(["bench", "--batch-jobs", "x"]) == 2
    assert "--batch-jobs" in capfd.readouterr().err
    assert not {m for m in set(sys.modules) - before if m.startswith("benchmarks")}


def test_open3d_path_patches_names_that_exist(monkeypatch: pytest.MonkeyPatch) -> None:
    """The Open3D reference swaps the pipeline's kernels by name: every name must exist
    (a module move once left one behind, and the reference then failed on entry)."""
    from unittest import mock

    import benchmarks.reference as reference

    monkeypatch.setattr(reference, "import_open3d", lambda: mock.MagicMock())
    with reference.open3d_primitives(0):
        pass


def test_open3d_reference_takes_the_same_decisions() -> None:
    """With Open3D's neighbour counts, plane RANSAC and ICP the pipeline finds the same
    object and labels (almost) every point alike: a cross-check of our kernels."""
    pytest.importorskip("open3d", reason="Open3D is an optional extra: reflectfilter[open3d]")
    # The whole scan: a quarter of its points is too sparse for either path to find the
    # mirror, which made an earlier form of this check compare nothing with nothing.
    scan = BenchScan("paper-mirror", simulate(load_scene("paper-mirror"), seed=0).scan, Config())
    from reflectfilter.prefilter.pipeline import PreFilter

    ours_result = PreFilter(scan.config).process(scan.scan)
    ref = bench_open3d(scan, QUICK, ours_result.labels)
    assert {"outlier", "total"} <= set(ref["stages"])
    assert [o.type.value for o in ours_result.objects] == ["mirror"]
    assert ref["objects"] == ["mirror"]
    # RANSAC draws differ between the two: a few boundary points may differ (2 of 115,602
    # measured).
    assert ref["n_labels_differing_from_ours"] <= 0.001 * len(scan.scan)
