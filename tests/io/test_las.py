"""LAS/LAZ: pulses from gps_time and return numbers, labels as classification, round trips."""

from __future__ import annotations

import os
import struct
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

laspy = pytest.importorskip("laspy")

from reflectfilter.cli import main  # noqa: E402
from reflectfilter.errors import MissingExtraError, OutputError, ScanFormatError  # noqa: E402
from reflectfilter.io import read_scan, write_scan  # noqa: E402
from reflectfilter.io.las import (  # noqa: E402
    CLASSIFICATION_CODES,
    labels_from_classification,
    pulses_from_returns,
    read_las,
)
from reflectfilter.labels import Label  # noqa: E402
from reflectfilter.prefilter.pipeline import PreFilter  # noqa: E402
from reflectfilter.scan import Pose, ScanTuple  # noqa: E402


def _survey_las(path: Path, scan: ScanTuple, point_format: int = 1) -> None:
    """A LAS 1.2 file as a survey scanner writes it: mm grid, returns of a pulse share its
    time, a ground/building classification; pulses stored in time order."""
    header = laspy.LasHeader(point_format=point_format, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([0.0, 0.0, 0.0])
    las = laspy.LasData(header)
    las.x, las.y, las.z = scan.xyz.T
    las.intensity = scan.intensity.astype(np.uint16)
    las.return_number = scan.echo
    counts = np.bincount(scan.beam)
    las.number_of_returns = counts[scan.beam]
    las.classification = np.where(scan.xyz[:, 2] < -0.9, 2, 6).astype(np.uint8)
    if "gps_time" in las.point_format.dimension_names:
        las.gps_time = 1000.0 + scan.beam * 1e-5
    las.write(str(path))


@pytest.fixture(scope="module")
def scan(kit: ModuleType) -> ScanTuple:
    return kit.make_sweep(0).scan()


def _same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Two pulse labelings group the points identically."""
    pairs = np.unique(np.column_stack([a, b]), axis=0)
    return len(pairs) == len(np.unique(a)) == len(np.unique(b))


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_read_pairs_returns_into_pulses(scan: ScanTuple, tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"survey{suffix}"
    _survey_las(path, scan)
    got = read_scan(path)
    assert len(got) == len(scan)
    np.testing.assert_allclose(got.xyz, scan.xyz, atol=5e-4 + 1e-9)
    np.testing.assert_array_equal(got.echo, scan.echo)
    assert got.beam is not None and _same_partition(got.beam, scan.beam)
    assert got.aliases["echo"] == "return_number"
    assert {"gps_time", "classification", "number_of_returns"} <= set(got.fields)


def test_pulses_without_gps_time_follow_file_order(scan: ScanTuple, tmp_path: Path) -> None:
    path = tmp_path / "no_time.las"
    _survey_las(path, scan, point_format=0)
    got = read_las(path)
    assert got.beam is not None and _same_partition(got.beam, scan.beam)


def test_pulse_rule_splits_pulses_that_share_a_time() -> None:
    rn = np.array([1, 2, 1, 1, 2, 1])
    nr = np.array([2, 2, 1, 2, 2, 1])
    t = np.array([5.0, 5.0, 5.0, 6.0, 6.0, 4.0])
    assert pulses_from_returns(rn, nr, t).tolist() == [1, 1, 2, 3, 3, 0]


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_cli_filter_las_round_trip(
    scan: ScanTuple,
    tmp_path: Path,
    suffix: str,
    capsys: pytest.CaptureFixture[str],
    kit: ModuleType,
) -> None:
    src, dst = tmp_path / f"in{suffix}", tmp_path / f"out{suffix}"
    _survey_las(src, scan)
    assert main(["filter", str(src), "-o", str(dst), "--objects", str(tmp_path / "o.json")]) == 0
    assert "objects" in capsys.readouterr().out
    original = read_las(src)
    want = PreFilter().process(original).labels
    las = laspy.read(str(dst))
    assert las.header.point_format.id == 6 and str(las.header.version) == "1.4"
    labels = labels_from_classification(np.asarray(las.classification))
    np.testing.assert_array_equal(labels, want)
    # valid points keep their survey class, the others carry ours
    cls_in = np.asarray(original.fields["classification"])
    valid = want == Label.VALID
    np.testing.assert_array_equal(np.asarray(las.classification)[valid], cls_in[valid])
    np.testing.assert_array_equal(np.asarray(las.classification_input), cls_in)
    back = read_las(dst)
    np.testing.assert_allclose(back.xyz, original.xyz, atol=1e-9)
    np.testing.assert_array_equal(back.echo, original.echo)
    np.testing.assert_array_equal(back.intensity, original.intensity)
    assert back.beam is not None and _same_partition(back.beam, original.beam)
    np.testing.assert_array_equal(back.fields["gps_time"], original.fields["gps_time"])
    corrected = np.column_stack([back.fields[name] for name in ("rx", "ry", "rz")])
    assert all(back.fields[name].dtype == np.float32 for name in ("rx", "ry", "rz"))
    # Every point keeps its place in rx ry rz but the phantoms; those are checked against
    # geometry computed by hand in tests/io/test_outputs_rx.py.
    moved = want == Label.MIRRORED
    np.testing.assert_allclose(corrected[~moved], original.xyz[~moved], atol=1e-5)


def test_write_keeps_beams_viewpoint_and_fields_of_a_non_las_scan(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    scan = ScanTuple.from_arrays(
        rng.normal(size=(50, 3)) * 3,
        intensity=rng.integers(0, 60000, 50),
        echo=np.tile([1, 2], 25),
        beam=np.repeat(np.arange(25), 2) + 1000,
        fields={"ring": rng.integers(0, 16, 50).astype(np.uint16), "normal": rng.random((50, 3))},
        viewpoint=Pose(np.array([1.0, 2.0, 0.5]), np.array([0.9, 0.0, 0.0, 0.1])),
    )
    write_scan(tmp_path / "x.laz", scan)
    back = read_scan(tmp_path / "x.laz")
    np.testing.assert_allclose(back.xyz, scan.xyz, atol=6e-7)
    np.testing.assert_array_equal(back.beam, scan.beam)
    np.testing.assert_array_equal(back.fields["ring"], scan.fields["ring"])
    np.testing.assert_allclose(back.fields["normal"], scan.fields["normal"])
    np.testing.assert_array_equal(back.fields["number_of_returns"], np.full(50, 2))
    np.testing.assert_allclose(back.viewpoint.translation, scan.viewpoint.translation)
    np.testing.assert_allclose(back.viewpoint.rotation, scan.viewpoint.rotation)


def test_codes_are_documented_values() -> None:
    assert CLASSIFICATION_CODES[Label.VALID] == 1
    assert [CLASSIFICATION_CODES[lab] for lab in Label][1:] == [65, 66, 67, 68, 69, 70]


def test_broken_las_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.laz"
    bad.write_bytes(b"LASF" + b"\x00" * 50)
    assert main(["filter", str(bad), "-o", str(tmp_path / "out.laz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.laz" in err[0] and err[0].startswith("reflectfilter: error:")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.laz"]
    with pytest.raises(ScanFormatError):
        read_las(tmp_path / "missing.las")


def test_missing_laspy_names_the_extra(
    scan: ScanTuple,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    src = tmp_path / "in.las"
    _survey_las(src, scan)
    monkeypatch.setitem(sys.modules, "laspy", None)
    with pytest.raises(MissingExtraError, match=r"reflectfilter\[las\]"):
        read_las(src)
    assert main(["filter", str(src), "-o", str(tmp_path / "out.las")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'reflectfilter[las]'" in err[0]


# --- lies and sizes ------------------------------------------------------------------------


def _patched(raw: bytes, offset: int, fmt: str, value: int) -> bytes:
    out = bytearray(raw)
    struct.pack_into(fmt, out, offset, value)
    return bytes(out)


def _error_of(path: Path) -> str:
    with pytest.raises(ScanFormatError) as info:
        read_las(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
    return msg


@pytest.fixture(scope="module")
def las_bytes(scan: ScanTuple, tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    folder = tmp_path_factory.mktemp("las")
    out = {}
    for suffix in (".las", ".laz"):
        write_scan(folder / f"s{suffix}", scan)
        out[suffix] = (folder / f"s{suffix}").read_bytes()
    return out


def test_header_sizes_are_checked_against_the_file(
    las_bytes: dict[str, bytes], scan: ScanTuple, tmp_path: Path
) -> None:
    raw = las_bytes[".las"]
    n = len(scan)
    path = tmp_path / "x.las"
    path.write_bytes(raw)
    assert len(read_las(path)) == n
    offset, vlrs = struct.unpack_from("<II", raw, 96)
    record = struct.unpack_from("<H", raw, 105)[0]
    cases = {
        raw[:200]: "truncated LAS header (expected 227 bytes, found 200)",
        raw[:300]: "truncated LAS header (expected 375 bytes, found 300)",
        _patched(raw, 96, "<I", 10**9): "offset_to_point_data 1000000000 lies outside the file",
        _patched(raw, 247, "<Q", n + 1): (
            f"truncated point data ({n + 1} points of {record} bytes) "
            f"(expected {(n + 1) * record} bytes, found {n * record})"
        ),
        _patched(raw, 247, "<Q", n - 1): f"{record} trailing bytes after the point data",
        _patched(raw, 247, "<Q", 2**64 - 1): "truncated point data",
        _patched(raw, 107, "<I", n + 1): f"legacy point count {n + 1} contradicts",
        _patched(raw, 100, "<I", 10**6): "1000000 VLRs need at least 54000000 bytes",
        _patched(raw, 100, "<I", vlrs + 1): f"VLR {vlrs + 1} of {vlrs + 1} runs into the point",
        _patched(raw, 105, "<H", 10): "point records of 10 bytes are shorter than point format 6",
        raw + bytes(7000): "7000 trailing bytes after the point data",
        raw[: offset + 10]: "truncated point data",
    }
    for content, expected in cases.items():
        path.write_bytes(content)
        assert expected in _error_of(path)


def test_laz_counts_are_checked(
    las_bytes: dict[str, bytes], scan: ScanTuple, tmp_path: Path
) -> None:
    raw = las_bytes[".laz"]
    n = len(scan)
    path = tmp_path / "x.laz"
    for count, expected in (
        (n + 1, f"the header declares {n + 1} points, the LAZ data {n}"),
        (n - 1, f"the header declares {n - 1} points, the LAZ data {n}"),
        (10**12, "LAZ chunks"),
    ):
        path.write_bytes(_patched(raw, 247, "<Q", count))
        assert expected in _error_of(path)
    offset = struct.unpack_from("<I", raw, 96)[0]
    path.write_bytes(_patched(raw, offset, "<q", 10**12))
    assert "LAZ chunk table at 1000000000000 lies outside the file" in _error_of(path)
    path.write_bytes(raw[: len(raw) // 2])
    assert _error_of(path)


def test_special_files_are_refused(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.las"
    os.mkfifo(fifo)
    assert _error_of(fifo).endswith("not a regular file (a FIFO); only files are read")
    zero = tmp_path / "zero.laz"
    zero.symlink_to("/dev/zero")
    assert "not a regular file (a character device)" in _error_of(zero)


def test_an_empty_scan_is_not_written(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="a scan with no points is not written"):
        write_scan(tmp_path / "e.las", ScanTuple.from_arrays(np.zeros((0, 3))))
    assert list(tmp_path.iterdir()) == []


def test_laz_output_is_compressed(las_bytes: dict[str, bytes]) -> None:
    las, laz = las_bytes[".las"], las_bytes[".laz"]
    assert las[104] == 6 and laz[104] & 0x80  # point format 6, the compressed bit on LAZ
    assert len(laz) < len(las) / 2
