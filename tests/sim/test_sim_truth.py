"""Ground truth files: save, load, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reflectfilter.errors import ScanFormatError
from reflectfilter.sim import SensorModel, TruthClass, load_scene, load_truth, save_truth, simulate


def test_truth_round_trip(tmp_path: Path) -> None:
    sim = simulate(load_scene("mirror-and-glass"), SensorModel(step_deg=1.0, lines_per_second=10))
    assert len(sim.truth) == len(sim.scan)
    (tmp_path / "out").mkdir()
    npz, js = save_truth(tmp_path / "out" / "scan", sim)
    assert npz.name == "scan.truth.npz" and js.name == "scan.truth.json"
    assert sorted(p.name for p in npz.parent.iterdir()) == ["scan.truth.json", "scan.truth.npz"]
    meta = json.loads(js.read_text())
    assert meta["scene"] == "mirror-and-glass" and meta["seed"] == 0
    assert meta["sensor"]["step_deg"] == 1.0
    assert [o["type"] for o in meta["objects"]] == ["mirror", "glass"]
    for path in (tmp_path / "out" / "scan", npz, js):
        t = load_truth(path)
        assert np.array_equal(t.cls, sim.truth.cls)
        assert np.array_equal(t.true_xyz, sim.truth.true_xyz)
        assert np.array_equal(t.object_id, sim.truth.object_id)
        assert t.objects[1].corners == pytest.approx(sim.truth.objects[1].corners)
        assert t.objects[1].plane == pytest.approx(sim.truth.objects[1].plane)
        assert t.counts() == sim.truth.counts()
    assert set(t.counts()) == {k.name for k in TruthClass}


def test_truth_load_errors(tmp_path: Path) -> None:
    with pytest.raises(ScanFormatError, match="not found"):
        load_truth(tmp_path / "none")
    sim = simulate(load_scene("paper-mirror"), SensorModel(step_deg=2.0, lines_per_second=5))
    npz, js = save_truth(tmp_path / "a", sim)
    js.write_text("{}")
    with pytest.raises(ScanFormatError, match="format"):
        load_truth(npz)
    npz.write_bytes(b"garbage")
    with pytest.raises(ScanFormatError, match=str(npz)):
        load_truth(npz)


def test_truth_write_error_leaves_nothing(tmp_path: Path) -> None:
    from reflectfilter.errors import OutputError

    sim = simulate(load_scene("paper-mirror"), SensorModel(step_deg=2.0, lines_per_second=5))
    with pytest.raises(OutputError, match="no-such-folder"):
        save_truth(tmp_path / "no-such-folder" / "a", sim)
    assert list(tmp_path.iterdir()) == []
