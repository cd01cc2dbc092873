"""The 3DRef frames: reader, return pairing, profile, and the filter's figures.

Test data only, read from ../shared/data/3dref through the ``shared_data`` fixture (skipped
without it, failing under CI=true); nothing of it is copied into the repository. The metric
thresholds sit a margin below the figures measured when this was written (README), so a
change that makes the filter worse on these frames fails.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reflectfilter.cli import load_config, main
from reflectfilter.eval.real import (
    MAPPINGS,
    FrameEvaluation,
    evaluate_scan,
    pooled,
    target_rows,
)
from reflectfilter.io import read_scan
from reflectfilter.prefilter.pulses import pulse_ids
from reflectfilter.profiles import profile_for_scan
from reflectfilter.scan import ScanTuple

pytestmark = pytest.mark.shared

#: Points, second returns and pulses with both returns, per frame (sorted by name).
FRAMES = {
    "1689496219.652560.ply": (33718, 1091, 1091),
    "1689496220.652376.ply": (33624, 1080, 1073),
    "1689496221.652594.ply": (33538, 1084, 1079),
}


@pytest.fixture(scope="module")
def folder(shared_data: Path) -> Path:
    path = shared_data / "3dref"
    if not path.is_dir():
        pytest.fail(f"{path} is missing from the shared data")
    return path


@pytest.fixture(scope="module")
def scans(folder: Path) -> dict[str, ScanTuple]:
    return {name: read_scan(folder / name) for name in FRAMES}


@pytest.fixture(scope="module")
def evaluated(scans: dict[str, ScanTuple]) -> list[FrameEvaluation]:
    out = []
    for name, scan in scans.items():
        profile = profile_for_scan(scan)
        assert profile == "hesai-qt64"
        cfg = load_config(None, profile)
        out.append(evaluate_scan(scan, cfg, MAPPINGS["3dref"], name, profile))
    return out


def test_reader_fields_and_counts(scans: dict[str, ScanTuple]) -> None:
    for name, scan in scans.items():
        n, second, _ = FRAMES[name]
        assert len(scan) == n
        assert sorted(scan.fields) == ["label", "nx", "ny", "nz", "ring"]
        assert scan.aliases == {"echo": "return"}  # written back under its own name
        assert scan.beam is None  # pulses are paired from the data
        assert scan.viewpoint.is_identity()  # sensor frame
        assert np.bincount(scan.echo).tolist() == [0, n - second, second]
        ring = scan.fields["ring"]
        assert ring.min() == 0 and ring.max() == 63 and np.unique(ring).size == 64
        assert scan.intensity.min() >= 3 and scan.intensity.max() == 255
        assert set(np.unique(scan.fields["label"]).astype(int)) == {0, 1, 2, 3, 4, 5, 6}


def test_pairing_strongest_and_last_returns(scans: dict[str, ScanTuple]) -> None:
    for name, scan in scans.items():
        _, second, pairs = FRAMES[name]
        pulse = pulse_ids(scan)
        ids, counts = np.unique(pulse, return_counts=True)
        assert counts.max() == 2  # never more than the sensor's two returns
        first = scan.echo == 1
        # Every first return is a pulse of its own: no two first returns share one.
        assert np.unique(pulse[first]).size == int(first.sum())
        both = np.isin(pulse, ids[counts == 2])
        assert int((both & ~first).sum()) == pairs
        # The rest of the second returns found no first return: few, counted in the data.
        alone = np.isin(pulse, ids[counts == 1]) & ~first
        assert int(alone.sum()) == second - pairs <= 7
        # The two returns of a pulse lie in one direction (same ring, within half a step).
        order = np.argsort(pulse[both], kind="stable")
        idx = np.flatnonzero(both)[order].reshape(-1, 2)
        ring = scan.fields["ring"]
        assert (ring[idx[:, 0]] == ring[idx[:, 1]]).all()
        az = np.arctan2(scan.xyz[idx, 1], scan.xyz[idx, 0])
        gap = np.rad2deg(np.abs(np.angle(np.exp(1j * (az[:, 0] - az[:, 1])))))
        assert gap.max() <= 0.3


def test_profile_is_picked_from_the_layout(scans: dict[str, ScanTuple]) -> None:
    for scan in scans.values():
        assert profile_for_scan(scan) == "hesai-qt64"


#: Measured (all frames pooled): recall 0.899, precision 0.880, kept 0.806, glass surface
#: 0.802, ordinary false alarms 0.0054; the paper's rule on the same objects: recall 0,
#: kept 0.986 (every pane typed glass).
POOLED_AT_LEAST = {
    "reflections_recall": 0.87,
    "reflections_precision": 0.85,
    "behind_kept": 0.77,
    "glass_surface": 0.77,
}


def test_figures_pooled(evaluated: list[FrameEvaluation]) -> None:
    total = pooled(evaluated)
    point = total["per_point"]
    for attr, floor in POOLED_AT_LEAST.items():
        assert getattr(point, attr) >= floor, attr
    assert point.ordinary_false_alarm <= 0.007
    assert point.n_reflections == 1413 + 1456 + 1472
    assert point.n_behind == 515 + 479 + 494
    # The per-point decision beats the paper's per-object rule on the first two figures. With
    # the front's panes typed glass, that rule labels the phantoms of none of them (recall
    # 0); where it labels none, its precision counts as 0.
    paper = total["per_object"]
    paper_precision = np.nan_to_num(paper.reflections_precision, nan=0.0)
    paper_mean = (0.5 * (paper.reflections_recall + paper_precision) + paper.behind_kept) / 2
    assert point.reflections_recall > paper.reflections_recall + 0.5
    assert point.first_two_mean > paper_mean + 0.1
    assert all(row["met"] for row in target_rows(total))


def test_figures_per_frame_meet_the_targets(evaluated: list[FrameEvaluation]) -> None:
    for frame in evaluated:
        f = frame.figures["per_point"]
        assert f.reflections_recall >= 0.85, frame.name
        assert f.reflections_precision >= 0.85, frame.name
        assert f.behind_kept >= 0.75, frame.name
        assert f.glass_surface >= 0.70, frame.name
        assert f.ordinary_false_alarm <= 0.01, frame.name
        # The glass front is found: its main pane is several metres wide, not a patch.
        assert max(o["width"] for o in frame.objects) > 5.0


def test_cli_eval_on_real_data(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "real.json"
    frame = folder / next(iter(FRAMES))
    assert main(["eval", str(frame), "--mapping", "3dref", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "per point" in printed and "total" in printed
    doc = json.loads(out.read_text())
    assert doc["mapping"] == "3dref"
    assert [f["frame"] for f in doc["frames"]] == [frame.name]
    assert doc["frames"][0]["profile"] == "hesai-qt64"
    assert set(doc["total"]) == {"per_point", "per_object"}
    assert doc["total"]["per_point"]["reflections_recall"] >= 0.85
    assert len(doc["targets"]) == 6


def test_cli_eval_unknown_mapping(folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frame = folder / next(iter(FRAMES))
    assert main(["eval", str(frame), "--mapping", "nope"]) == 2
    assert "unknown label mapping 'nope'" in capsys.readouterr().err
