"""The command line: the outputs of `filter`, and one line + exit 2 for every bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from reflectfilter.cli import main
from reflectfilter.io import read_scan, write_scan
from reflectfilter.sim import load_scene, simulate


@pytest.fixture(scope="module")
def mirror_pcd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scans") / "mirror.pcd"
    write_scan(path, simulate(load_scene("paper-mirror"), seed=0).scan)
    return path


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("reflectfilter: error: ")
    return err[0]


def test_filter_one_file(
    mirror_pcd: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, objs = tmp_path / "out.pcd", tmp_path / "objects.json"
    assert main(["filter", str(mirror_pcd), "-o", str(out), "--objects", str(objs)]) == 0
    summary = capsys.readouterr().out
    assert "mirror.pcd:" in summary and "1 objects (mirror" in summary
    scan_in, scan_out = read_scan(mirror_pcd), read_scan(out)
    assert len(scan_out) == len(scan_in)
    assert np.array_equal(scan_out.xyz, scan_in.xyz)
    assert {"label", "rx", "ry", "rz"} <= set(scan_out.fields)
    assert scan_out.fields["label"].dtype == np.uint8
    doc = json.loads(objs.read_text())
    assert doc["objects"][0]["type"] == "mirror"
    assert "total" in doc["timing_ms"] and "checks" in doc["config"]


def test_filter_a_folder(mirror_pcd: Path, tmp_path: Path) -> None:
    out = tmp_path / "outdir"
    assert main(["filter", str(mirror_pcd.parent), "-o", str(out)]) == 0
    assert (out / "mirror.pcd").exists() and (out / "mirror.objects.json").exists()


def test_config_prints_loadable_yaml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config"]) == 0
    path = tmp_path / "c.yaml"
    path.write_text(capsys.readouterr().out)
    assert main(["config", "--config", str(path)]) == 0


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (b"", "bad.pcd"),
        (
            b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
            b"WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n",
            "intensity",
        ),
        (
            b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity echo\nSIZE 4 4 4 4 1\n"
            b"TYPE F F F F U\nCOUNT 1 1 1 1 1\nWIDTH 4\nHEIGHT 1\nPOINTS 4\nDATA binary\n\x00\x01",
            "truncated",
        ),
    ],
)
def test_broken_inputs_give_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, fragment: str
) -> None:
    bad = tmp_path / "bad.pcd"
    bad.write_bytes(content)
    out = tmp_path / "out.pcd"
    assert main(["filter", str(bad), "-o", str(out)]) == 2
    assert fragment in _one_error_line(capsys)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [bad]  # no partial or temporary file left


def test_bad_config_value(
    mirror_pcd: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("outlier:\n  radius: -2\n")
    out = tmp_path / "out.pcd"
    assert main(["filter", str(mirror_pcd), "-o", str(out), "--config", str(cfg)]) == 2
    line = _one_error_line(capsys)
    assert "outlier.radius" in line and "bad.yaml" in line
    assert not out.exists()


def test_unwritable_output(
    mirror_pcd: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "missing-dir" / "out.pcd"
    assert main(["filter", str(mirror_pcd), "-o", str(out)]) == 2
    assert "out.pcd" in _one_error_line(capsys)
    assert not out.exists()


def test_missing_input_and_bad_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["filter", str(tmp_path / "nope.pcd"), "-o", str(tmp_path / "o.pcd")]) == 2
    assert "nope.pcd" in _one_error_line(capsys)
    assert main(["filter", "--frobnicate"]) == 2
    _one_error_line(capsys)
    assert main(["config", "--profile", "no-such-sensor"]) == 2
    assert "no-such-sensor" in _one_error_line(capsys)


def test_empty_scan_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "empty.pcd"
    empty.write_text(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity echo\nSIZE 4 4 4 4 1\n"
        "TYPE F F F F U\nCOUNT 1 1 1 1 1\nWIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA ascii\n"
    )
    assert main(["filter", str(empty), "-o", str(tmp_path / "o.pcd")]) == 2
    assert "empty.pcd" in _one_error_line(capsys)


def test_scan_with_nan_coordinates(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    xyz = np.c_[rng.uniform(-2, 2, 3000), np.full(3000, 3.0), rng.uniform(0, 2, 3000)]
    xyz[:10] = np.nan
    from reflectfilter.scan import ScanTuple

    path = tmp_path / "nan.pcd"
    write_scan(path, ScanTuple.from_arrays(xyz, intensity=np.ones(3000), echo=np.ones(3000)))
    out = tmp_path / "o.pcd"
    assert main(["filter", str(path), "-o", str(out)]) == 0
    assert (read_scan(out).fields["label"][:10] == 5).all()


def _bytes_of(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["-o", "{scan}"], "overwrite the input"),
        (["-o", "{tmp}/o.pcd", "--objects", "{scan}"], "overwrite the input"),
        (["-o", "{tmp}/o.pcd", "--objects", "{tmp}/o.pcd"], "two outputs"),
        (["-o", "{tmp}/./o.pcd", "--objects", "{tmp}/o.pcd"], "two outputs"),
    ],
)
def test_outputs_never_replace_an_input_or_each_other(
    mirror_pcd: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    args: list[str],
    fragment: str,
) -> None:
    scan = tmp_path / "in" / "a.pcd"
    scan.parent.mkdir()
    scan.write_bytes(mirror_pcd.read_bytes())
    before = scan.read_bytes()
    words = [a.format(scan=scan, tmp=tmp_path) for a in args]
    assert main(["filter", str(scan), *words]) == 2
    assert fragment in _one_error_line(capsys)
    assert scan.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]  # nothing made


def test_an_input_reached_through_a_link_is_not_overwritten(
    mirror_pcd: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scan = tmp_path / "a.pcd"
    scan.write_bytes(mirror_pcd.read_bytes())
    (tmp_path / "hard.pcd").hardlink_to(scan)
    (tmp_path / "soft.pcd").symlink_to(scan)
    before = _bytes_of(tmp_path)
    for link in ("hard.pcd", "soft.pcd"):
        assert main(["filter", str(scan), "-o", str(tmp_path / link)]) == 2
        assert "overwrite the input" in _one_error_line(capsys)
    assert _bytes_of(tmp_path) == before


def test_a_folder_is_not_filtered_into_itself_but_may_be_into_a_subfolder(
    mirror_pcd: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "scans"
    src.mkdir()
    for name in ("a.pcd", "b.pcd"):
        (src / name).write_bytes(mirror_pcd.read_bytes())
    before = _bytes_of(src)
    for out in (src, src / ".", tmp_path / "scans"):
        assert main(["filter", str(src), "-o", str(out)]) == 2
        assert "overwrite the input" in _one_error_line(capsys)
        assert _bytes_of(src) == before
    # Inside it, names cannot collide: a folder's scans are the files directly in it.
    assert main(["filter", str(src), "-o", str(src / "out")]) == 0
    assert sorted(p.name for p in (src / "out").iterdir()) == [
        "a.objects.json",
        "a.pcd",
        "b.objects.json",
        "b.pcd",
    ]
    assert _bytes_of(src) == before


def test_a_scan_out_of_range_says_so_in_one_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from reflectfilter.scan import ScanTuple

    # A wall 3000 units away: a scan in millimetres read as metres (the filter keeps 0.3..30 m).
    rng = np.random.default_rng(0)
    xyz = np.c_[rng.uniform(-2000, 2000, 3000), np.full(3000, 3000.0), rng.uniform(0, 2000, 3000)]
    path = tmp_path / "far.pcd"
    write_scan(path, ScanTuple.from_arrays(xyz, intensity=np.ones(3000), echo=np.ones(3000)))
    out = tmp_path / "o.pcd"
    assert main(["filter", str(path), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert len(err) == 1 and err[0].startswith("reflectfilter: warning: ")
    assert "far.pcd" in err[0] and "0.3..30 m" in err[0]
    assert (read_scan(out).fields["label"] == 5).all()  # every point filtered, as warned
    # A scan with points in range gives no warning.
    near = tmp_path / "near.pcd"
    write_scan(
        near, ScanTuple.from_arrays(xyz / 1000.0, intensity=np.ones(3000), echo=np.ones(3000))
    )
    assert main(["filter", str(near), "-o", str(tmp_path / "n.pcd")]) == 0
    assert capsys.readouterr().err == ""
