"""PCD reading and writing: known answers, lossless round trips, broken files, LZF."""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from reflectfilter.errors import OutputError, ScanFormatError
from reflectfilter.io import read_scan, write_scan
from reflectfilter.io.pcd import lzf_compress, lzf_decompress, read_pcd, write_pcd
from reflectfilter.scan import Pose, ScanTuple

HEADER = """# .PCD v0.7 - Point Cloud Data file format
VERSION 0.7
FIELDS {fields}
SIZE {sizes}
TYPE {types}
COUNT {counts}
WIDTH {n}
HEIGHT 1
{viewpoint}POINTS {n}
DATA {data}
"""


def header(fields: str, sizes: str, types: str, n: int, data: str, **kw: str) -> bytes:
    counts = kw.get("counts", " ".join("1" for _ in fields.split()))
    viewpoint = f"VIEWPOINT {kw['viewpoint']}\n" if "viewpoint" in kw else ""
    text = HEADER.format(
        fields=fields, sizes=sizes, types=types, counts=counts, n=n, data=data, viewpoint=viewpoint
    )
    return text.encode("ascii")


def put(tmp_path: Path, content: bytes, name: str = "scan.pcd") -> Path:
    path = tmp_path / name
    path.write_bytes(content)
    return path


def error_of(path: Path, *, reader: Any = read_pcd) -> str:
    """The message of the ScanFormatError reading ``path`` raises, checked to be one line
    that starts with the file's path."""
    with pytest.raises(ScanFormatError) as info:
        reader(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    assert "\n" not in msg
    return msg


# --- known answers ---------------------------------------------------------------------

ASCII_FIELDS = "x y z intensity echo beam ring"


def test_ascii_known_answer(tmp_path: Path) -> None:
    head = header(
        ASCII_FIELDS,
        "4 4 4 4 1 4 2",
        "F F F F U I U",
        3,
        "ascii",
        viewpoint="1 2 3 0 0 0 1",
    )
    rows = b"1.5 0 -2 100 1 7 3\n2.25 1e3 0.1 55.5 2 7 4\n-1 -1 -1 0 1 -8 63\n"
    scan = read_pcd(put(tmp_path, head + rows))
    assert len(scan) == 3
    assert scan.xyz.dtype == np.float64
    np.testing.assert_array_equal(
        scan.xyz, np.array([[1.5, 0, -2], [2.25, 1000, np.float32(0.1)], [-1, -1, -1]])
    )
    np.testing.assert_array_equal(scan.intensity, np.array([100, 55.5, 0], np.float32))
    assert scan.echo.tolist() == [1, 2, 1] and scan.echo.dtype == np.uint8
    assert scan.beam is not None and scan.beam.tolist() == [7, 7, -8]
    assert scan.beam.dtype == np.int64
    assert list(scan.fields) == ["ring"]
    assert scan.fields["ring"].dtype == np.uint16 and scan.fields["ring"].tolist() == [3, 4, 63]
    np.testing.assert_array_equal(scan.viewpoint.translation, [1, 2, 3])
    np.testing.assert_array_equal(scan.viewpoint.rotation, [0, 0, 0, 1])  # w x y z: 180° about z
    assert scan.aliases == {}


def test_binary_known_answer_with_count_and_unknown_fields(tmp_path: Path) -> None:
    head = header(
        "x y z intensity echo normal t _ beam",
        "8 8 8 4 1 4 8 2 8",
        "F F F F U F F U I",
        2,
        "binary",
        counts="1 1 1 1 1 3 1 1 1",
    )
    fmt = "<dddfB3fdHq"
    body = struct.pack(fmt, 0.1, 0.2, 0.3, 9.0, 1, 0.0, 0.0, 1.0, 12.5, 0, 2**40)
    body += struct.pack(fmt, -5.0, 1e300, 7.0, 3.0, 3, 1.0, 0.0, 0.0, -1.0, 0xFFFF, -1)
    scan = read_pcd(put(tmp_path, head + body))
    np.testing.assert_array_equal(scan.xyz, [[0.1, 0.2, 0.3], [-5.0, 1e300, 7.0]])
    assert scan.echo.tolist() == [1, 3]
    assert scan.beam is not None and scan.beam.tolist() == [2**40, -1]
    assert list(scan.fields) == ["normal", "t"]  # the `_` padding is dropped
    assert scan.fields["normal"].shape == (2, 3) and scan.fields["normal"].dtype == np.float32
    np.testing.assert_array_equal(scan.fields["normal"], [[0, 0, 1], [1, 0, 0]])
    assert scan.fields["t"].dtype == np.float64 and scan.fields["t"].tolist() == [12.5, -1.0]
    assert scan.viewpoint.is_identity()


# Made by liblzf 3.6 (python-lzf) from the columns of the file below: x, y, z, intensity,
# echo, beam; checks that our decoder reads what PCL's compressor writes.
LIBLZF_COLUMNS = (
    b"\x04\x00\x00\xc0?\x00\xe0\x04\x03\x01\x00\xc0\xe0\x06\x03\xa0\x00\x01\x80>\x80\x03\x01"
    b"\xe0@\xe0\x01\x03\x06\x10A\x01\x01\x02\x01\n !@\x03\x00\x0b \x07 \x03\x00\x00"
)


def test_binary_compressed_known_answer(tmp_path: Path) -> None:
    head = header("x y z intensity echo beam", "4 4 4 4 1 4", "F F F F U I", 4, "binary_compressed")
    body = struct.pack("<II", len(LIBLZF_COLUMNS), 84) + LIBLZF_COLUMNS
    scan = read_pcd(put(tmp_path, head + body))
    np.testing.assert_array_equal(scan.xyz, [[1.5, -2, 0]] * 2 + [[1.5, -2, 0.25]] * 2)
    assert scan.intensity.tolist() == [7, 7, 7, 9]
    assert scan.echo.tolist() == [1, 1, 2, 1]
    assert scan.beam is not None and scan.beam.tolist() == [10, 10, 11, 11]


@pytest.mark.parametrize("name", ["return", "return_number"])
def test_echo_aliases_are_read_and_written_back(tmp_path: Path, name: str) -> None:
    head = header(f"x y z intensity {name}", "4 4 4 4 4", "F F F F F", 2, "ascii")
    path = put(tmp_path, head + b"0 0 1 5 1\n0 0 2 4 2\n")
    scan = read_pcd(path)
    assert scan.echo.tolist() == [1, 2] and scan.aliases == {"echo": name}
    assert scan.beam is None and not scan.fields
    write_pcd(path, scan)
    assert f"FIELDS x y z intensity {name}\n".encode() in path.read_bytes()
    assert read_pcd(path).aliases == {"echo": name}


def test_echo_wins_over_return_which_stays_an_extra_field(tmp_path: Path) -> None:
    head = header("x y z intensity return echo", "4 4 4 4 1 1", "F F F F U U", 1, "ascii")
    scan = read_pcd(put(tmp_path, head + b"0 0 1 5 9 2\n"))
    assert scan.echo.tolist() == [2] and scan.fields["return"].tolist() == [9]


def test_nan_and_inf_coordinates_are_read(tmp_path: Path) -> None:
    head = header("x y z intensity echo", "4 4 4 4 1", "F F F F U", 2, "ascii")
    scan = read_pcd(put(tmp_path, head + b"nan inf -inf 1 1\n1 2 3 nan 1\n"))
    assert np.isnan(scan.xyz[0, 0]) and scan.xyz[0, 1] == np.inf and scan.xyz[0, 2] == -np.inf
    assert np.isnan(scan.intensity[1])
    binary = header("x y z intensity echo", "4 4 4 4 1", "F F F F U", 1, "binary")
    body = struct.pack("<ffffB", np.nan, np.inf, 0, 1, 1)
    assert np.isnan(read_pcd(put(tmp_path, binary + body)).xyz[0, 0])


def test_organised_cloud_and_crlf_header(tmp_path: Path) -> None:
    text = (
        "VERSION .7\r\nFIELDS x y z intensity echo\r\nSIZE 4 4 4 4 1\r\nTYPE F F F F U\r\n"
        "WIDTH 2\r\nHEIGHT 2\r\nDATA ascii\r\n" + "1 2 3 4 1\r\n" * 4
    )
    scan = read_pcd(put(tmp_path, text.encode()))
    assert len(scan) == 4 and scan.viewpoint.is_identity()


def test_writer_field_types(tmp_path: Path) -> None:
    def types_of(scan: ScanTuple) -> tuple[bytes, bytes]:
        path = tmp_path / "out.pcd"
        write_pcd(path, scan)
        lines = path.read_bytes().split(b"\n")
        size = next(x for x in lines if x.startswith(b"SIZE"))
        kind = next(x for x in lines if x.startswith(b"TYPE"))
        return size, kind

    small = ScanTuple.from_arrays([[0.5, 1, 2]], intensity=[1], echo=[1], beam=[2**31 - 1])
    assert types_of(small) == (b"SIZE 4 4 4 4 1 4", b"TYPE F F F F U I")
    big = ScanTuple.from_arrays([[0.1, 1, 2]], intensity=[1], echo=[1], beam=[2**31])
    assert types_of(big) == (b"SIZE 8 8 8 4 1 8", b"TYPE F F F F U I")
    flags = ScanTuple.from_arrays(
        [[0, 0, 0]], fields={"ok": [True], "h": np.array([0.5], np.float16)}
    )
    assert types_of(flags) == (b"SIZE 4 4 4 4 1 1 4", b"TYPE F F F F U U F")


def test_viewpoint_is_written(tmp_path: Path) -> None:
    pose = Pose(np.array([0.1, -2.0, 3e-9]), np.array([0.5, 0.5, -0.5, 0.5]))
    scan = ScanTuple.from_arrays([[1, 2, 3]], intensity=[1], echo=[1], viewpoint=pose)
    path = tmp_path / "vp.pcd"
    write_pcd(path, scan, "ascii")
    assert b"VIEWPOINT 0.1 -2.0 3e-09 0.5 0.5 -0.5 0.5\n" in path.read_bytes()
    np.testing.assert_array_equal(read_pcd(path).viewpoint.translation, pose.translation)


def test_write_rejects_what_pcd_cannot_hold(tmp_path: Path) -> None:
    path = tmp_path / "bad.pcd"
    scan = ScanTuple.from_arrays([[0, 0, 0]], fields={"c": np.array([1j])})
    with pytest.raises(OutputError, match=r"bad\.pcd: field 'c' has unsupported dtype"):
        write_pcd(path, scan)
    with pytest.raises(OutputError, match="unknown PCD DATA kind 'text'"):
        write_pcd(path, ScanTuple.from_arrays([[0, 0, 0]]), "text")  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_ascii_read_of_130k_points_is_fast(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    n = 130_000
    scan = ScanTuple.from_arrays(
        rng.normal(size=(n, 3)) * 10,
        intensity=rng.integers(0, 65535, n),
        echo=rng.integers(1, 4, n),
        beam=np.arange(n) // 2,
    )
    path = tmp_path / "big.pcd"
    write_pcd(path, scan, "ascii")
    start = time.perf_counter()
    back = read_pcd(path)
    assert time.perf_counter() - start < 1.0
    np.testing.assert_array_equal(back.xyz, scan.xyz)


# --- broken files ------------------------------------------------------------------------

CORE = ("x y z intensity echo", "4 4 4 4 1", "F F F F U")


def test_truncated_binary_data(tmp_path: Path) -> None:
    head = header(*CORE, 100, "binary")
    msg = error_of(put(tmp_path, head + bytes(800)))
    assert msg.endswith("truncated binary data (expected 1700 bytes, found 800)")


def test_no_points(tmp_path: Path) -> None:
    assert error_of(put(tmp_path, header(*CORE, 0, "binary"))).endswith(": has no points")


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (header(*CORE, 1, "binary").replace(b"WIDTH 1", b"WIDE 1"), "malformed header line 7"),
        (header(*CORE, 1, "binary").replace(b"WIDTH 1", b"WIDTH one"), "malformed WIDTH line"),
        (header(*CORE, 1, "binary").replace(b"SIZE 4 4 4 4 1", b"SIZE 4 4 4 4"), "malformed SIZE"),
        (header(*CORE, 1, "text"), "unknown DATA kind 'text'"),
        (header(*CORE, 1, "ascii").replace(b"F F F F U", b"F F F F"), "TYPE has 4 entries"),
        (
            header("x y z intensity echo", "4 4 4 2 1", "F F F F U", 1, "binary"),
            "TYPE F cannot have SIZE 2",
        ),
        (
            header("x y z intensity echo", "4 4 4 4 3", "F F F F U", 1, "binary"),
            "TYPE U cannot have SIZE 3",
        ),
        (header("x y z intensity echo", "4 4 4 4 1", "F F F F Q", 1, "binary"), "unknown TYPE 'Q'"),
        (
            header(*CORE, 1, "ascii").replace(b"POINTS 1", b"POINTS 2"),
            "does not match WIDTH*HEIGHT",
        ),
        (header(*CORE, 1, "ascii", viewpoint="0 0 0 1 0 0"), "malformed VIEWPOINT"),
        (header(*CORE, 1, "ascii", viewpoint="0 0 0 0 0 0 0"), "quaternion has zero length"),
        (
            header("x x y z intensity echo", "4 4 4 4 4 1", "F F F F F U", 1, "ascii"),
            "'x' appears twice",
        ),
        (b"VERSION 0.7\nFIELDS x y z\n", "header has no DATA line"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "not a PCD file"),
        (header(*CORE, 1, "binary").replace(b"SIZE", b"#SIZE"), "header has no SIZE line"),
    ],
)
def test_broken_header(tmp_path: Path, content: bytes, expected: str) -> None:
    assert expected in error_of(put(tmp_path, content))


@pytest.mark.parametrize(
    ("fields", "row", "expected"),
    [
        ("y z intensity echo", b"0 0 1 1\n", "missing field 'x'"),
        ("x z intensity echo", b"0 0 1 1\n", "missing field 'y'"),
        ("x y intensity echo", b"0 0 1 1\n", "missing field 'z'"),
        ("x y z echo", b"0 0 1 1\n", "missing field 'intensity'"),
        ("x y z intensity", b"0 0 1 1\n", "missing field 'echo'"),
        ("x y z intensity echo", b"0 0 1 1 0\n", "field 'echo' must hold whole numbers in 1..255"),
        ("x y z intensity echo", b"0 0 1 1 1.5\n", "found 1.5"),
        ("x y z intensity echo beam", b"0 0 1 1 1 0.5\n", "field 'beam' must hold whole numbers"),
    ],
)
def test_missing_or_bad_core_field(tmp_path: Path, fields: str, row: bytes, expected: str) -> None:
    k = len(fields.split())
    head = header(fields, " ".join(["4"] * k), " ".join(["F"] * k), 1, "ascii")
    assert expected in error_of(put(tmp_path, head + row))


def test_core_field_with_count(tmp_path: Path) -> None:
    head = header("x y z intensity echo", "4 4 4 4 1", "F F F F U", 1, "ascii", counts="1 1 1 2 1")
    assert "field 'intensity' must have COUNT 1" in error_of(put(tmp_path, head + b"0 0 0 1 2 1\n"))


@pytest.mark.parametrize(
    ("rows", "expected"),
    [
        (b"1 2 3 4 1\n1 2 x 4 1\n", "line 12: bad value 'x' for field 'z' (float32)"),
        (b"1 2 3 4 1\n1 2 3 4\n", "line 12: expected 5 values, found 4"),
        (b"1 2 3 4 1 9\n1 2 3 4 1\n", "line 11: expected 5 values, found 6"),
        (b"1 2 3 4 1\n1 2 3 4 256\n", "line 12: bad value '256' for field 'echo' (uint8)"),
        (b"1 2 3 4 1\n", "expected 2 points, found 1 rows"),
        (b"1 2 3 4 1\n" * 3, "expected 2 points, found 3 rows"),
        (b"1 2 3 4 1\n\xff\n", "ascii data holds non-text bytes"),
    ],
)
def test_broken_ascii_data(tmp_path: Path, rows: bytes, expected: str) -> None:
    assert expected in error_of(put(tmp_path, header(*CORE, 2, "ascii") + rows))


def compressed_file(columns: bytes, packed: bytes | None = None, size: int | None = None) -> bytes:
    packed = lzf_compress(columns) if packed is None else packed
    size = len(columns) if size is None else size
    return header(*CORE, 2, "binary_compressed") + struct.pack("<II", len(packed), size) + packed


def test_corrupted_lzf_stream(tmp_path: Path) -> None:
    columns = bytes(32) + b"\x01\x01"
    good = lzf_compress(columns)
    # A back reference reaching before the start of the output.
    msg = error_of(put(tmp_path, compressed_file(columns, b"\x00\x00\xe0\x10\x40")))
    assert "corrupted LZF data" in msg
    # The stream stops in the middle of a literal run.
    assert "corrupted LZF data" in error_of(put(tmp_path, compressed_file(columns, b"\x1f\x00")))
    # Decodes to fewer bytes than the header says.
    short = compressed_file(columns, lzf_compress(bytes(30)))
    assert "corrupted LZF data (decodes to 30 bytes" in error_of(put(tmp_path, short))
    assert read_pcd(put(tmp_path, compressed_file(columns, good))).xyz.shape == (2, 3)


def test_broken_compressed_sizes(tmp_path: Path) -> None:
    columns = bytes(32) + b"\x01\x01"
    whole = compressed_file(columns)
    assert "truncated binary_compressed data" in error_of(put(tmp_path, whole[:-2]))
    head_only = header(*CORE, 2, "binary_compressed") + b"\x01\x00"
    assert "no size header" in error_of(put(tmp_path, head_only))
    wrong = compressed_file(columns, size=40)
    assert "uncompressed size 40 does not match 2 points of 17 bytes" in error_of(
        put(tmp_path, wrong)
    )


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nothere.pcd"
    assert "cannot read" in error_of(path, reader=read_scan)


# --- round trips ---------------------------------------------------------------------------

EXTRA_NAMES = ("ring", "t", "label", "rx", "nx", "curvature", "return", "return_number")
PCD_DTYPES = ("i1", "u1", "i2", "u2", "i4", "u4", "i8", "u8", "f4", "f8")


@st.composite
def poses(draw: st.DrawFn) -> Pose:
    if draw(st.booleans()):
        return Pose()
    t = draw(arrays(np.float64, 3, elements=st.floats(-1e6, 1e6)))
    q = draw(arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda v: v @ v > 0.01))
    return Pose(t, q)


@st.composite
def scans(draw: st.DrawFn, max_n: int = 12) -> ScanTuple:
    """A random scan: float32- or float64-exact positions with NaN and inf, any beam ids,
    an echo alias, extra fields of every PCD type, some with COUNT 3."""
    n = draw(st.integers(0, max_n))
    width: Literal[32, 64] = 32 if draw(st.booleans()) else 64
    xyz = draw(arrays(np.float64, (n, 3), elements=st.floats(width=width)))
    intensity = draw(arrays(np.float32, n, elements=st.floats(width=32)))
    echo = draw(arrays(np.uint8, n, elements=st.integers(1, 255)))
    beam = draw(st.none() | arrays(np.int64, n))
    alias = draw(st.sampled_from([None, "return", "return_number"]))
    names = draw(st.lists(st.sampled_from(EXTRA_NAMES), unique=True, max_size=3))
    if alias is not None:  # a file with both `return` and `return_number` would be ambiguous
        names = [k for k in names if k not in ("return", "return_number")]
    fields = {}
    for name in names:
        dtype = np.dtype(draw(st.sampled_from(PCD_DTYPES)))
        shape = (n,) if draw(st.booleans()) else (n, 3)
        fields[name] = draw(arrays(dtype, shape))
    aliases = {} if alias is None else {"echo": alias}
    return ScanTuple(xyz, intensity, echo, beam, fields, draw(poses()), aliases)


def assert_same_scan(got: ScanTuple, want: ScanTuple) -> None:
    """Every value equal (NaN equals NaN), the same field dtypes and aliases, the same pose."""
    np.testing.assert_array_equal(got.xyz, want.xyz)
    np.testing.assert_array_equal(got.intensity, want.intensity)
    np.testing.assert_array_equal(got.echo, want.echo)
    if want.beam is None:
        assert got.beam is None
    else:
        assert got.beam is not None and got.beam.dtype == np.int64
        np.testing.assert_array_equal(got.beam, want.beam)
    assert list(got.fields) == list(want.fields)
    for name, values in want.fields.items():
        np.testing.assert_array_equal(got.fields[name], values, err_msg=name)
        assert got.fields[name].dtype == values.dtype, name
    assert dict(got.aliases) == dict(want.aliases)
    np.testing.assert_array_equal(got.viewpoint.translation, want.viewpoint.translation)
    np.testing.assert_allclose(got.viewpoint.rotation, want.viewpoint.rotation, atol=1e-15)


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(scan=scans())
def test_round_trip_is_lossless(tmp_path: Path, data: Any, scan: ScanTuple) -> None:
    path = tmp_path / "rt.pcd"
    path.unlink(missing_ok=True)
    if len(scan) == 0:  # refused, so that every file written reads back
        with pytest.raises(OutputError, match="a scan with no points is not written"):
            write_scan(path, scan, data=data)
        assert not path.exists()
        return
    write_scan(path, scan, data=data)
    assert_same_scan(read_scan(path), scan)


# --- LZF -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("packed", "plain"),
    [  # streams made by liblzf
        (b"\x01aa\xa0\x00\x01aa", b"a" * 11),
        (b"\x02aba\xe0B\x01\x01ab", b"ab" * 40),
        (b"\x06hello h\xe0\x07\x05\x05, lzf!", b"hello hello hello hello, lzf!"),
        (b"\x05abcabc", b"abcabc"),
    ],
)
def test_lzf_known_answers(packed: bytes, plain: bytes) -> None:
    assert lzf_decompress(packed, len(plain)) == plain
    assert lzf_decompress(lzf_compress(plain), len(plain)) == plain


@settings(max_examples=200, deadline=None)
@given(
    st.binary(max_size=3000)
    | st.lists(st.binary(min_size=1, max_size=12), max_size=400).map(lambda p: b"".join(p * 3))
)
def test_lzf_round_trip(plain: bytes) -> None:
    packed = lzf_compress(plain)
    assert len(packed) <= len(plain) + len(plain) // 32 + 2
    assert lzf_decompress(packed, len(plain)) == plain


def test_lzf_long_runs_and_far_references() -> None:
    rng = np.random.default_rng(5)
    block = rng.integers(0, 256, 3000, dtype=np.uint8).tobytes()
    # The repeat of `block` starts 7000 bytes back, inside LZF's 8 KiB window.
    plain = block + bytes(4000) + block + block[:100] * 50
    packed = lzf_compress(plain)
    assert len(packed) < len(plain) // 4
    assert lzf_decompress(packed, len(plain)) == plain
    # Beyond the window nothing can be referenced, but the stream stays correct.
    far = block + rng.integers(0, 256, 9000, dtype=np.uint8).tobytes() + block
    assert lzf_decompress(lzf_compress(far), len(far)) == far


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.integers(0, 400))
def test_lzf_garbage_never_crashes(packed: bytes, size: int) -> None:
    try:
        out = lzf_decompress(packed, size)
    except ScanFormatError as exc:
        assert str(exc).startswith("corrupted LZF data")
    else:
        assert len(out) == size


# --- lies and sizes ------------------------------------------------------------------------


def _binary_file(n: int, declared: int | None = None, data: str = "binary") -> bytes:
    """A PCD of ``n`` points x = i, declaring ``declared`` (default n) in WIDTH and POINTS."""
    rec = np.zeros(
        n, np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("i", "<f4"), ("e", "u1")])
    )
    rec["x"] = np.arange(n)
    rec["e"] = 1
    head = header(*CORE, n if declared is None else declared, data)
    if data == "binary":
        return head + rec.tobytes()
    columns = b"".join(rec[name].tobytes() for name in rec.dtype.names or ())
    packed = lzf_compress(columns)
    return head + struct.pack("<II", len(packed), len(columns)) + packed


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
@pytest.mark.parametrize("count", [2**31, 2**32, 2**63, 2**31 - 1])
def test_a_huge_count_is_a_clean_error(tmp_path: Path, data: str, count: int) -> None:
    head = header(*CORE, 2, data, counts=f"1 1 1 {count} 1")  # COUNT of intensity
    body = b"0 0 0 1 1\n0 0 0 1 1\n" if data == "ascii" else bytes(40)
    msg = error_of(put(tmp_path, head + body))  # one line naming the file, nothing else
    if count >= 2**31:
        assert msg.endswith(f"field 'intensity' has COUNT {count} (expected 1 to {2**31 - 1})")


def test_count_out_of_range(tmp_path: Path) -> None:
    head = header(*CORE, 1, "binary", counts=f"1 1 1 1 {2**31}")
    msg = error_of(put(tmp_path, head + bytes(17)))
    assert msg.endswith(f"field 'echo' has COUNT {2**31} (expected 1 to {2**31 - 1})")


@pytest.mark.parametrize("data", ["binary", "binary_compressed"])
def test_width_and_points_100_short_of_the_data_is_refused(tmp_path: Path, data: str) -> None:
    msg = error_of(put(tmp_path, _binary_file(500, 400, data)))
    if data == "binary":
        assert msg.endswith(
            "1700 trailing bytes after the binary data (expected 6800 bytes, found 8500)"
        )
    else:
        assert "uncompressed size 8500 does not match 400 points of 17 bytes" in msg


@pytest.mark.parametrize("data", ["binary", "binary_compressed"])
def test_trailing_garbage_is_refused(tmp_path: Path, data: str) -> None:
    good = _binary_file(50, data=data)
    assert read_pcd(put(tmp_path, good)).xyz[:, 0].tolist() == list(range(50))
    msg = error_of(put(tmp_path, good + bytes(7000)))
    assert "7000 trailing bytes after the" in msg


def test_ascii_rows_must_match_points(tmp_path: Path) -> None:
    head = header(*CORE, 3, "ascii")
    rows = b"1 2 3 4 1\n" * 3
    assert len(read_pcd(put(tmp_path, head + rows + b"\n  \n"))) == 3  # blank lines are no rows
    assert error_of(put(tmp_path, head + rows + b"1 2 3 4 1\n")).endswith(
        "expected 3 points, found 4 rows"
    )
    huge = header(*CORE, 10**12, "ascii")
    assert error_of(put(tmp_path, huge + rows)).endswith(
        "expected 1000000000000 points, found 3 rows"
    )


def test_compressed_sizes_are_checked_against_the_file(tmp_path: Path) -> None:
    good = _binary_file(20, data="binary_compressed")
    at = good.index(b"DATA binary_compressed\n") + len(b"DATA binary_compressed\n")
    packed, size = struct.unpack_from("<II", good, at)
    body = good[at + 8 :]

    def with_sizes(p: int, u: int) -> bytes:
        return good[:at] + struct.pack("<II", p, u) + body

    assert f"1 trailing bytes after the binary_compressed data (expected {packed - 1}" in error_of(
        put(tmp_path, with_sizes(packed - 1, size))
    )
    assert "truncated binary_compressed data" in error_of(
        put(tmp_path, with_sizes(packed + 1, size))
    )
    # 20 points of 17 bytes declared by 3 bytes of LZF: more than LZF can expand to.
    tiny = header(*CORE, 20, "binary_compressed") + struct.pack("<II", 3, 340) + b"\x02abc"[:3]
    assert "3 bytes of LZF data cannot decode to the 340 bytes" in error_of(put(tmp_path, tiny))


def test_special_files_are_refused_before_reading(tmp_path: Path) -> None:
    import os

    fifo = tmp_path / "fifo.pcd"
    os.mkfifo(fifo)
    assert error_of(fifo).endswith("not a regular file (a FIFO); only files are read")
    zero = tmp_path / "zero.pcd"
    zero.symlink_to("/dev/zero")
    assert error_of(zero).endswith("not a regular file (a character device); only files are read")
    folder = tmp_path / "folder.pcd"
    folder.mkdir()
    assert error_of(folder).endswith("not a regular file (a folder); only files are read")


def test_an_empty_scan_is_not_written(tmp_path: Path) -> None:
    empty = ScanTuple.from_arrays(np.zeros((0, 3)))
    for data in ("ascii", "binary", "binary_compressed"):
        with pytest.raises(OutputError, match=r"e\.pcd: a scan with no points is not written"):
            write_pcd(tmp_path / "e.pcd", empty, data)  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []
