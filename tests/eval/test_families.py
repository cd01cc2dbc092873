"""The family evaluation: seeds of the splits, scores from a hand-made truth, the distribution
printer on a tiny run."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from reflectfilter.cli import main
from reflectfilter.config import Config
from reflectfilter.errors import ConfigError
from reflectfilter.eval.families import (
    SceneScore,
    distribution,
    family_list,
    plane_matches,
    run_family_eval,
    score_scene,
    split_seeds,
    summary,
)
from reflectfilter.labels import Label
from reflectfilter.sim.truth import GroundTruth, TrueObject, TruthClass


def test_splits_are_fixed_and_disjoint() -> None:
    dev, test = split_seeds("dev", 50), split_seeds("test", 50)
    assert dev == list(range(50))
    assert test == [1_000_000 + i for i in range(50)]
    assert not set(dev) & set(test)
    with pytest.raises(ConfigError, match="--split"):
        split_seeds("train", 5)
    with pytest.raises(ConfigError, match="--scenes"):
        split_seeds("dev", 0)
    assert family_list("all")[0] == "mirrors"
    with pytest.raises(ConfigError, match="--family"):
        family_list("kitchen")


def _score(seed: int, **metrics: float) -> SceneScore:
    keys = (
        "phantom_recall", "phantom_precision", "behind_glass_kept", "surface_found",
        "objects_found", "type_right", "false_alarm", "backprojection_m", "no_object",
        "false_objects",
    )  # fmt: skip
    full = {k: metrics.get(k, math.nan) for k in keys}
    return SceneScore("no-reflector", seed, "hokuyo-utm30lx-ew", 100, full)


def test_distribution_median_bad_tail_and_worst_seed() -> None:
    scores = [
        _score(7, phantom_recall=1.0, false_alarm=0.01, no_object=1.0),
        _score(8, phantom_recall=0.5, false_alarm=0.0, no_object=1.0),
        _score(9, phantom_recall=0.9, false_alarm=0.002, no_object=0.0),
        _score(10, phantom_recall=math.nan, false_alarm=0.0, no_object=1.0),
    ]
    d = distribution(scores, "phantom_recall")
    # Over 0.5, 0.9, 1.0 (the scene without phantoms left out): the 10th percentile lies a
    # fifth of the way from 0.5 to 0.9.
    assert d["n"] == 3 and d["median"] == pytest.approx(0.9)
    assert d["p10"] == pytest.approx(0.58)
    assert (d["worst"], d["worst_seed"]) == (0.5, 8)
    # Lower is better: the bad tail is the 90th percentile of 0, 0, 0.002, 0.01.
    d = distribution(scores, "false_alarm")
    assert d["p10"] == pytest.approx(0.002 + 0.7 * 0.008)
    assert (d["worst"], d["worst_seed"]) == (0.01, 7)
    doc = summary(scores)["no-reflector"]
    by = doc["by_sensor"]["hokuyo-utm30lx-ew"]["phantom_recall"]
    assert by["median"] == pytest.approx(0.9) and by["n"] == 3
    assert doc["metrics"]["no_object"]["share"] == pytest.approx(0.75)
    met = {t["metric"]: t["met"] for t in doc["targets"]}
    assert met == {"no_object": False, "false_alarm": False}


def _mirror(oid: int, x: float) -> TrueObject:
    """A 1 × 1 m mirror in the plane x = ``x``, facing -x, centred at (x, 0, 1)."""
    corners = np.array([[x, 0.5, 0.5], [x, -0.5, 0.5], [x, -0.5, 1.5], [x, 0.5, 1.5]])
    return TrueObject(oid, "mirror", f"m{oid}", corners, 1.0, 1.0, np.array([-1.0, 0, 0, x]))


def test_scores_from_a_hand_made_truth() -> None:
    n_real, n_ph = 100, 60
    cls = np.array([TruthClass.REAL] * n_real + [TruthClass.PHANTOM] * n_ph, np.uint8)
    oid = np.array([-1] * n_real + [0] * n_ph, np.int32)
    rng = np.random.default_rng(0)
    true_xyz = rng.uniform(-1, 1, (cls.size, 3))
    truth = GroundTruth(cls, true_xyz, oid, [_mirror(0, 3.0), _mirror(1, -3.0)])
    labels = np.zeros(cls.size, np.uint8)
    labels[n_real : n_real + 50] = Label.MIRRORED  # 50 of 60 phantoms found
    labels[:5] = Label.MIRRORED  # 5 false alarms
    corrected = true_xyz.copy()
    corrected[labels == Label.MIRRORED] += [0.0, 0.0, 0.02]
    found_mirror = _mirror(0, 3.05).to_dict()
    found_far = {**_mirror(0, 10.0).to_dict(), "type": "glass"}
    m = score_scene(truth, labels, corrected, [found_mirror, found_far])
    assert m["phantom_recall"] == pytest.approx(50 / 60)
    assert m["phantom_precision"] == pytest.approx(50 / 55)
    assert m["false_alarm"] == pytest.approx(5 / 100)
    assert m["backprojection_m"] == pytest.approx(0.02)
    # Mirror 1 has no point of its own: not observable, so not asked for.
    assert m["objects_found"] == 1.0 and m["type_right"] == 1.0
    assert m["false_objects"] == 1.0 and m["no_object"] == 0.0
    wrong = {**found_mirror, "type": "glass"}
    assert score_scene(truth, labels, corrected, [wrong])["type_right"] == 0.0
    nothing = score_scene(truth, labels, corrected, [])
    assert (nothing["objects_found"], nothing["type_right"], nothing["no_object"]) == (0, 0, 1)


def test_a_pane_seen_only_through_is_not_asked_for() -> None:
    """A pane that returned no echo of its own (clear glass hit obliquely) with 80 real points
    seen through it: nothing places it, so no type is asked of the scene; with 50 echoes of
    its surface it is asked for, and not finding it counts."""
    n_real, n_behind = 100, 80
    cls = np.array([TruthClass.REAL] * n_real + [TruthClass.BEHIND_GLASS] * n_behind, np.uint8)
    oid = np.array([-1] * n_real + [0] * n_behind, np.int32)
    pane = TrueObject(0, "glass", "g0", _mirror(0, 3.0).corners, 1.0, 1.0, _mirror(0, 3.0).plane)
    xyz = np.zeros((cls.size, 3))
    labels = np.zeros(cls.size, np.uint8)
    m = score_scene(GroundTruth(cls, xyz, oid, [pane]), labels, xyz, [])
    assert np.isnan(m["type_right"]) and np.isnan(m["objects_found"])
    assert m["behind_glass_kept"] == 1.0
    cls[n_real : n_real + 50] = TruthClass.ON_GLASS
    m = score_scene(GroundTruth(cls, xyz, oid, [pane]), labels, xyz, [])
    assert (m["type_right"], m["objects_found"]) == (0.0, 0.0)


def test_plane_match_of_pieces_and_of_a_merged_object() -> None:
    true = _mirror(0, 3.0).to_dict()
    assert plane_matches(true, _mirror(0, 3.1).to_dict())
    assert not plane_matches(true, _mirror(0, 3.5).to_dict())  # 0.5 m off its plane
    wide = {**true, "corners": [[3, 5, 0.5], [3, -0.3, 0.5], [3, -0.3, 1.5], [3, 5, 1.5]]}
    assert plane_matches(true, wide)  # its centre is off the true one, but it covers it
    aside = {**true, "corners": [[3, 5, 0.5], [3, 2, 0.5], [3, 2, 1.5], [3, 5, 1.5]]}
    assert not plane_matches(true, aside)


def test_the_printer_on_a_tiny_run(tmp_path: Path) -> None:
    out = tmp_path / "fam.json"
    buf = io.StringIO()
    run_family_eval("no-reflector", 1, "dev", Config(), out, Console(file=buf, width=200))
    text = buf.getvalue()
    assert "no-reflector" in text and "no object found" in text and ">= 99 %" in text
    assert "worst (seed)" in text and "s a scene" in text and "By sensor" in text
    doc = json.loads(out.read_text())
    assert doc["split"] == "dev" and doc["seeds"] == [0, 0]
    fam = doc["families"]["no-reflector"]
    assert fam["scenes"] == 1 and {t["metric"] for t in fam["targets"]} == {
        "no_object",
        "false_alarm",
    }
    (scene,) = doc["scenes"]
    assert scene["seed"] == 0 and scene["n_points"] > 10_000


def test_cli_rejects_a_bad_family_or_split(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "--family", "kitchen", "--scenes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--family" in err[0]
    assert main(["eval", "--family", "mirrors", "--split", "train"]) == 2
    assert "--split" in capsys.readouterr().err
