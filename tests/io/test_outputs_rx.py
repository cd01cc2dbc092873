"""``rx ry rz`` in written outputs, against the geometry of a hand-built mirror scene.

`reflectfilter filter` runs on the analytic mirror scene (tests/analytic.py) saved as PCD,
PLY, LAS and a bag; the output is read back with the project's readers. A mirrored point's
corrected position must be the real hit point the test computed by reflecting the beam at
the mirror; every other point's must be its own position, exactly as written.
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from reflectfilter import Label
from reflectfilter.cli import main
from reflectfilter.io import read_scan, write_scan
from reflectfilter.scan import ScanTuple

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import analytic

#: Ranges are whole mm and the mirror plane is fitted from its dust echoes: a phantom moved
#: back lands within a centimetre or two of its real surface (median), a few cm at worst.
MEDIAN_TOL, WORST_TOL = 0.03, 0.06


@pytest.fixture(scope="module")
def scene() -> analytic.AnalyticScan:
    return analytic.mirror_scene()


def _labels(out: ScanTuple) -> np.ndarray:
    if "label" in out.fields:
        return np.asarray(out.fields["label"])
    # LAS writes labels as classification codes (the reader gives the field back as is).
    from reflectfilter.io.las import labels_from_classification

    return labels_from_classification(np.asarray(out.fields["classification"]))


def _check_output(out: ScanTuple, truth: np.ndarray, want_mirrored: np.ndarray) -> None:
    assert len(out) == len(truth)
    label = _labels(out)
    got = label == Label.MIRRORED
    hit = int((got & want_mirrored).sum())
    assert hit >= 0.95 * want_mirrored.sum() and hit >= 0.95 * got.sum()
    r = np.stack([np.asarray(out.fields[k], np.float64) for k in ("rx", "ry", "rz")], axis=1)
    err = np.linalg.norm(r[got & want_mirrored] - truth[got & want_mirrored], axis=1)
    assert np.median(err) < MEDIAN_TOL and err.max() < WORST_TOL, (np.median(err), err.max())
    # Mirrored points moved far (they were metres behind the mirror) ...
    assert np.median(np.linalg.norm(r[got] - out.xyz[got], axis=1)) > 1.0
    # ... every other point's corrected position is its position, to the last bit written.
    rest = ~got
    for axis, name in enumerate(("rx", "ry", "rz")):
        col = np.asarray(out.fields[name])[rest]
        np.testing.assert_array_equal(col, out.xyz[rest, axis].astype(col.dtype))


@pytest.mark.parametrize("suffix", [".pcd", ".ply", ".las"])
def test_rx_in_file_outputs(
    suffix: str, scene: analytic.AnalyticScan, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if suffix == ".las":
        pytest.importorskip("laspy", reason="LAS is an optional extra: reflectfilter[las]")
    src, dst = tmp_path / f"in{suffix}", tmp_path / f"out{suffix}"
    write_scan(src, scene.scan)
    assert main(["filter", str(src), "-o", str(dst)]) == 0, capsys.readouterr().err
    back = read_scan(src)
    # The input as the file holds it is what the output's points must equal.
    assert back.viewpoint.translation == pytest.approx(scene.scan.viewpoint.translation)
    out = read_scan(dst)
    np.testing.assert_array_equal(out.xyz, back.xyz)
    _check_output(out, scene.true_xyz, scene.label == Label.MIRRORED)


def test_rx_in_a_bag_output(kit: ModuleType, scene: analytic.AnalyticScan, tmp_path: Path) -> None:
    pytest.importorskip("rosbags", reason="bags are an optional extra: reflectfilter[bag]")
    from reflectfilter.io.bag import iter_bag_scans

    # A PointCloud2 is in the sensor's frame: so is the truth, then.
    pose = scene.scan.viewpoint
    sensor = scene.scan.in_sensor_frame()
    truth = (scene.true_xyz - pose.translation) @ pose.rotation_matrix()
    src, dst = tmp_path / "in.bag", tmp_path / "out.bag"
    with kit.BagMaker(src, "ros1") as bag:
        bag.add("/points", "sensor_msgs/msg/PointCloud2")
        bag.write("/points", kit.START_NS, bag.cloud(kit.START_NS, sensor))
    assert main(["filter", str(src), "-o", str(dst)]) == 0
    ((_, out),) = list(iter_bag_scans(dst, topics=["/reflectfilter/labelled"]))
    # The bag carries float32 points: they are what the corrected ones must equal.
    np.testing.assert_allclose(out.xyz, sensor.xyz, atol=1e-5)
    _check_output(out, truth, scene.label == Label.MIRRORED)
