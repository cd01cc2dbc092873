"""PLY reading and writing: known answers, the real 3DRef frames, round trips, broken files."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import NDArray

from reflectfilter.errors import OutputError, ScanFormatError
from reflectfilter.io import read_scan, write_scan
from reflectfilter.io.ply import read_ply, write_ply
from reflectfilter.scan import Pose, ScanTuple


def put(tmp_path: Path, content: bytes | str, name: str = "scan.ply") -> Path:
    path = tmp_path / name
    path.write_bytes(content.encode("ascii") if isinstance(content, str) else content)
    return path


def error_of(path: Path) -> str:
    """The one-line message, starting with the file's path, of reading ``path``."""
    with pytest.raises(ScanFormatError) as info:
        read_ply(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    assert "\n" not in msg
    return msg


ASCII = """ply
format ascii 1.0
comment made by hand
element vertex 3
property float x
property float y
property float z
property uchar intensity
property int beam
property float return
property short t
element face 2
property list uchar int vertex_indices
end_header
0 0 1.5 10 5 1 -3
1 0 1 20 5 2 4
nan 1 1 30 6 1 5
3 0 1 2
4 0 1 2 1
"""


def test_ascii_known_answer_with_faces_after_the_vertices(tmp_path: Path) -> None:
    scan = read_ply(put(tmp_path, ASCII))
    assert len(scan) == 3
    np.testing.assert_array_equal(scan.xyz, [[0, 0, 1.5], [1, 0, 1], [np.nan, 1, 1]])
    assert scan.intensity.tolist() == [10, 20, 30]
    assert scan.echo.tolist() == [1, 2, 1] and scan.aliases == {"echo": "return"}
    assert scan.beam is not None and scan.beam.tolist() == [5, 5, 6]
    assert list(scan.fields) == ["t"] and scan.fields["t"].dtype == np.int16
    assert scan.fields["t"].tolist() == [-3, 4, 5]
    assert scan.viewpoint.is_identity()


def test_echo_alias_is_written_back(tmp_path: Path) -> None:
    scan = read_ply(put(tmp_path, ASCII))
    out = tmp_path / "out.ply"
    write_ply(out, scan, binary=False)
    text = out.read_text()
    assert "property uchar return\n" in text and "echo" not in text
    assert "element face" not in text
    back = read_ply(out)
    assert back.aliases == {"echo": "return"} and back.echo.tolist() == [1, 2, 1]


def test_binary_with_elements_before_the_vertices(tmp_path: Path) -> None:
    head = (
        b"ply\nformat binary_little_endian 1.0\n"
        b"element camera 1\nproperty float view_px\nproperty uchar id\n"
        b"element range_grid 2\nproperty list uchar int vertex_indices\n"
        b"element vertex 2\nproperty double x\nproperty double y\nproperty double z\n"
        b"property float intensity\nproperty uchar echo\nproperty uint8 flags\n"
        b"element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
    camera = struct.pack("<fB", 1.0, 7)
    grid = struct.pack("<B3i", 3, 1, 2, 3) + struct.pack("<B", 0)
    vertices = struct.pack("<dddfBB", 0.1, 0.2, 0.3, 4.0, 1, 9)
    vertices += struct.pack("<dddfBB", 1e-300, -2.0, np.inf, 5.0, 2, 8)
    face = struct.pack("<B3i", 3, 0, 1, 0)
    scan = read_ply(put(tmp_path, head + camera + grid + vertices + face))
    np.testing.assert_array_equal(scan.xyz, [[0.1, 0.2, 0.3], [1e-300, -2.0, np.inf]])
    assert scan.echo.tolist() == [1, 2] and scan.aliases == {}
    assert scan.fields["flags"].tolist() == [9, 8] and scan.fields["flags"].dtype == np.uint8


ALL_TYPES = [
    ("char", "b", -5),
    ("uchar", "B", 250),
    ("short", "h", -30000),
    ("ushort", "H", 60000),
    ("int", "i", -(2**31)),
    ("uint", "I", 2**32 - 1),
    ("float", "f", 0.5),
    ("double", "d", 1e-300),
    ("int8", "b", 5),
    ("uint8", "B", 1),
    ("int16", "h", 2),
    ("uint16", "H", 3),
    ("int32", "i", 4),
    ("uint32", "I", 5),
    ("float32", "f", -0.25),
    ("float64", "d", 6.5),
]


@pytest.mark.parametrize("endian", ["<", ">"])
def test_binary_every_property_type(tmp_path: Path, endian: str) -> None:
    kind = {"<": "binary_little_endian", ">": "binary_big_endian"}[endian]
    props = "".join(f"property {t} p{i}\n" for i, (t, _, _) in enumerate(ALL_TYPES))
    head = (
        f"ply\nformat {kind} 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
        f"property float z\nproperty float intensity\nproperty uchar echo\n{props}end_header\n"
    ).encode()
    fmt = endian + "ffffB" + "".join(code for _, code, _ in ALL_TYPES)
    body = struct.pack(fmt, 1, 2, 3, 4, 1, *(v for _, _, v in ALL_TYPES))
    scan = read_ply(put(tmp_path, head + body))
    assert scan.xyz.tolist() == [[1, 2, 3]]
    for i, (_, code, value) in enumerate(ALL_TYPES):
        got = scan.fields[f"p{i}"]
        assert got.dtype == np.dtype(code) and got.dtype.isnative
        assert got.tolist() == [value]


def test_viewpoint_comment_round_trip(tmp_path: Path) -> None:
    pose = Pose(np.array([1.0, -2.5, 0.1]), np.array([0.5, 0.5, 0.5, 0.5]))
    scan = ScanTuple.from_arrays([[1, 2, 3]], intensity=[1], echo=[1], viewpoint=pose)
    path = tmp_path / "vp.ply"
    write_ply(path, scan)
    assert b"comment VIEWPOINT 1.0 -2.5 0.1 0.5 0.5 0.5 0.5\n" in path.read_bytes()
    np.testing.assert_array_equal(read_ply(path).viewpoint.translation, pose.translation)
    write_ply(path, ScanTuple.from_arrays([[1, 2, 3]]))
    assert b"VIEWPOINT" not in path.read_bytes()  # identity: nothing to say


def test_someone_elses_viewpoint_comment_is_ignored(tmp_path: Path) -> None:
    text = ASCII.replace("made by hand", "VIEWPOINT of the camera is not known yet ok")
    assert read_ply(put(tmp_path, text)).viewpoint.is_identity()


def test_writer_types_for_wide_and_multi_column_fields(tmp_path: Path) -> None:
    fields: dict[str, NDArray[Any]] = {
        "small": np.array([-1, 2**31 - 1], np.int64),
        "unsigned": np.array([0, 2**32 - 1], np.uint64),
        "wide": np.array([-(2**53), 2**53], np.int64),
        "normal": np.array([[0, 0, 1], [1, 0, 0]], np.float32),
        "ok": np.array([True, False]),
    }
    scan = ScanTuple.from_arrays(
        [[0, 0, 0], [1, 1, 1]], intensity=[1, 2], echo=[1, 1], beam=[0, 2**40], fields=fields
    )
    path = tmp_path / "wide.ply"
    write_ply(path, scan, binary=False)
    text = path.read_text()
    for line in (
        "property double beam",
        "property int small",
        "property uint unsigned",
        "property double wide",
        "property float normal_0",
        "property float normal_2",
        "property uchar ok",
    ):
        assert line + "\n" in text
    back = read_ply(path)
    assert back.beam is not None and back.beam.tolist() == [0, 2**40]
    for name in ("small", "unsigned", "wide", "ok"):
        assert back.fields[name].tolist() == fields[name].tolist()
    assert back.fields["normal_1"].tolist() == [0, 0]
    too_wide = ScanTuple.from_arrays([[0, 0, 0]], fields={"id": np.array([2**60])})
    with pytest.raises(OutputError, match=r"too\.ply: field 'id' holds integers PLY cannot"):
        write_ply(tmp_path / "too.ply", too_wide)
    assert not (tmp_path / "too.ply").exists()


# --- broken files ------------------------------------------------------------------------

VERTEX = (
    "element vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
    "property float intensity\nproperty uchar echo\n"
)


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("PLY\nformat ascii 1.0\nend_header\n", "not a PLY file (first line is not 'ply')"),
        ("ply\nformat ascii 1.0\n" + VERTEX, "not a PLY file (no end_header line)"),
        ("ply\n" + VERTEX + "end_header\n", "header has no format line"),
        ("ply\nformat ascii 1.0\nend_header\n", "has no vertex element"),
        ("ply\nformat utf8 1.0\n" + VERTEX + "end_header\n", "malformed header line 2"),
        ("ply\nformat ascii 1.0\nproperty float x\nend_header\n", "malformed header line 3"),
        ("ply\nformat ascii 1.0\nelement vertex many\nend_header\n", "malformed header line 3"),
        ("ply\nformat ascii 1.0\nmystery 1\nend_header\n", "malformed header line 3"),
        (
            "ply\nformat ascii 1.0\n" + VERTEX + "property half h\nend_header\n",
            "header line 9: unknown property type 'half'",
        ),
        (
            "ply\nformat ascii 1.0\n" + VERTEX + "property list uchar int idx\nend_header\n",
            "list properties in the vertex element are not supported",
        ),
        (
            "ply\nformat ascii 1.0\n" + VERTEX + "property float x\nend_header\n",
            "vertex property 'x' appears twice",
        ),
        ("ply\nformat ascii 1.0\n" + VERTEX.replace("2", "0") + "end_header\n", "has no points"),
        ("ply\nformat ascii 1.0\n" + VERTEX + "end_header\n0 0 0 1 1\n", "truncated ascii data"),
        (
            "ply\nformat ascii 1.0\n" + VERTEX + "end_header\n0 0 0 1 1\n0 0 z 1 1\n",
            "line 11: bad value 'z' for field 'z' (float32)",
        ),
        (
            "ply\nformat ascii 1.0\n" + VERTEX + "end_header\n0 0 0 1 1\n0 0 0 1\n",
            "line 11: expected 5 values, found 4",
        ),
        (
            "ply\nformat ascii 1.0\n" + VERTEX.replace("intensity", "i") + "end_header\n",
            "missing field 'intensity'",
        ),
        (
            "ply\nformat ascii 1.0\n" + VERTEX.replace("echo", "e") + "end_header\n",
            "missing field 'echo'",
        ),
        (
            "ply\nformat ascii 1.0\n" + VERTEX.replace(" x", " u") + "end_header\n",
            "missing field 'x'",
        ),
    ],
)
def test_broken_file(tmp_path: Path, content: str, expected: str) -> None:
    assert expected in error_of(put(tmp_path, content))


def test_truncated_binary(tmp_path: Path) -> None:
    head = ("ply\nformat binary_little_endian 1.0\n" + VERTEX + "end_header\n").encode()
    msg = error_of(put(tmp_path, head + bytes(20)))
    assert msg.endswith("truncated binary data (expected 34 bytes, found 20)")
    listed = (
        "ply\nformat binary_big_endian 1.0\nelement face 1\nproperty list uchar int idx\n"
        + VERTEX
        + "end_header\n"
    ).encode()
    assert "truncated binary data in element 'face'" in error_of(put(tmp_path, listed + b"\x09"))


def test_binary_header_is_not_text(tmp_path: Path) -> None:
    assert "header line 2 is not text" in error_of(put(tmp_path, b"ply\n\xff\xfe\n"))


# --- the real 3DRef frames ------------------------------------------------------------------


def test_3dref_frame(shared_data: Path, tmp_path: Path) -> None:
    frames = sorted((shared_data / "3dref").glob("*.ply"))
    assert len(frames) == 3
    scan = read_scan(frames[0])
    assert len(scan) == 33718
    assert scan.beam is None and scan.viewpoint.is_identity()
    assert scan.aliases == {"echo": "return"}
    assert set(np.unique(scan.echo).tolist()) == {1, 2}
    assert list(scan.fields) == ["nx", "ny", "nz", "ring", "label"]
    assert all(v.dtype == np.float32 for v in scan.fields.values())
    assert set(np.unique(scan.fields["ring"]).tolist()) <= set(range(64))
    assert scan.intensity.min() >= 3 and scan.intensity.max() <= 255
    # The file's first row, read as the float32 values its header declares.
    np.testing.assert_array_equal(
        scan.xyz[0], np.array([2.6758089, 11.371753, 1.3117709], np.float32)
    )
    for name, data in (("b.ply", "binary"), ("a.ply", "ascii"), ("c.pcd", "binary_compressed")):
        write_scan(tmp_path / name, scan, data=data)  # type: ignore[arg-type]
        back = read_scan(tmp_path / name)
        np.testing.assert_array_equal(back.xyz, scan.xyz)
        np.testing.assert_array_equal(back.intensity, scan.intensity)
        np.testing.assert_array_equal(back.echo, scan.echo)
        for key, values in scan.fields.items():
            np.testing.assert_array_equal(back.fields[key], values)
        assert back.aliases == scan.aliases and back.beam is None
    assert "property float x\n" in (tmp_path / "a.ply").read_text()  # float32 stays float


# --- round trips ---------------------------------------------------------------------------

PLY_DTYPES = ("i1", "u1", "i2", "u2", "i4", "u4", "f4", "f8")


@st.composite
def ply_scans(draw: st.DrawFn) -> ScanTuple:
    """A random scan within what PLY holds with the same dtypes: scalar fields, no 64-bit
    integers in extra fields, beam ids within ±2**53 (written as double when past int32)."""
    n = draw(st.integers(0, 12))
    width: Literal[32, 64] = 32 if draw(st.booleans()) else 64
    xyz = draw(arrays(np.float64, (n, 3), elements=st.floats(width=width)))
    intensity = draw(arrays(np.float32, n, elements=st.floats(width=32)))
    echo = draw(arrays(np.uint8, n, elements=st.integers(1, 255)))
    ids = st.integers(-(2**53), 2**53)
    beam = draw(st.none() | arrays(np.int64, n, elements=ids))
    alias = draw(st.sampled_from([None, "return", "return_number"]))
    names = draw(
        st.lists(st.sampled_from(["ring", "label", "nx", "t", "rx"]), unique=True, max_size=3)
    )
    fields = {k: draw(arrays(np.dtype(draw(st.sampled_from(PLY_DTYPES))), n)) for k in names}
    t = draw(arrays(np.float64, 3, elements=st.floats(-1e6, 1e6)))
    q = draw(arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda v: v @ v > 0.01))
    pose = draw(st.sampled_from([Pose(), Pose(t, q)]))
    aliases = {} if alias is None else {"echo": alias}
    return ScanTuple(xyz, intensity, echo, beam, fields, pose, aliases)


@pytest.mark.parametrize("binary", [True, False])
@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(scan=ply_scans())
def test_round_trip_is_lossless(tmp_path: Path, binary: bool, scan: ScanTuple) -> None:
    path = tmp_path / "rt.ply"
    path.unlink(missing_ok=True)
    if len(scan) == 0:  # refused, so that every file written reads back
        with pytest.raises(OutputError, match="a scan with no points is not written"):
            write_ply(path, scan, binary=binary)
        assert not path.exists()
        return
    write_ply(path, scan, binary=binary)
    got = read_ply(path)
    np.testing.assert_array_equal(got.xyz, scan.xyz)
    np.testing.assert_array_equal(got.intensity, scan.intensity)
    np.testing.assert_array_equal(got.echo, scan.echo)
    if scan.beam is None:
        assert got.beam is None
    else:
        assert got.beam is not None
        np.testing.assert_array_equal(got.beam, scan.beam)
    assert list(got.fields) == list(scan.fields)
    for name, values in scan.fields.items():
        np.testing.assert_array_equal(got.fields[name], values)
        assert got.fields[name].dtype == values.dtype
    assert got.aliases == scan.aliases
    np.testing.assert_array_equal(got.viewpoint.translation, scan.viewpoint.translation)
    np.testing.assert_allclose(got.viewpoint.rotation, scan.viewpoint.rotation, atol=1e-15)


def test_reading_is_dispatched_by_suffix(tmp_path: Path) -> None:
    path = put(tmp_path, ASCII, "SCAN.PLY")
    got: Any = read_scan(path)
    assert len(got) == 3


# --- lies and sizes ------------------------------------------------------------------------


def _lidar_like(n: int = 500) -> ScanTuple:
    """Points of a room a few metres across, as a scanner measures them (mm noise)."""
    rng = np.random.default_rng(4)
    xyz = rng.uniform(-6, 6, (n, 3)) + rng.normal(0, 0.003, (n, 3))
    return ScanTuple.from_arrays(
        xyz, intensity=rng.uniform(0, 4000, n), echo=np.ones(n), beam=np.arange(n)
    )


def _binary_ply(tmp_path: Path, scan: ScanTuple) -> tuple[bytes, bytes]:
    path = tmp_path / "src.ply"
    write_ply(path, scan)
    raw = path.read_bytes()
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    return raw[:end], raw[end:]


def test_half_the_vertices_declared_is_refused(tmp_path: Path) -> None:
    head, body = _binary_ply(tmp_path, _lidar_like(500))
    lied = head.replace(b"element vertex 500", b"element vertex 250")
    msg = error_of(put(tmp_path, lied + body))
    assert msg.endswith(
        f"{len(body) // 2} trailing bytes after the binary data "
        f"(expected {len(body) // 2} bytes, found {len(body)})"
    )
    assert "7000 trailing bytes" in error_of(put(tmp_path, head + body + bytes(7000)))


def test_declared_faces_must_be_there(tmp_path: Path) -> None:
    head, body = _binary_ply(tmp_path, _lidar_like(200))
    for count in (1, 10**12):
        faces = f"element face {count}\nproperty list uchar int vertex_indices\nend_header\n"
        lied = head.replace(b"end_header\n", faces.encode())
        msg = error_of(put(tmp_path, lied + body))
        assert "truncated binary data in element 'face'" in msg
    # Faces that are there are walked and accounted for; one more byte is not.
    faces = b"element face 2\nproperty list uchar int vertex_indices\nend_header\n"
    data = struct.pack("<B3i", 3, 0, 1, 2) + struct.pack("<B4i", 4, 0, 1, 2, 3)
    ok = head.replace(b"end_header\n", faces) + body + data
    assert len(read_ply(put(tmp_path, ok))) == 200
    assert "1 trailing bytes" in error_of(put(tmp_path, ok + b"\x00"))
    negative = head.replace(b"end_header\n", faces.replace(b"uchar", b"char")) + body
    assert "negative list length" in error_of(put(tmp_path, negative + b"\xff" + bytes(40)))


def test_a_float_list_length_is_refused(tmp_path: Path) -> None:
    text = ASCII.replace("property list uchar int", "property list float int")
    assert "a list length cannot be 'float'" in error_of(put(tmp_path, text))


def test_ascii_counts_are_checked_before_anything_is_allocated(tmp_path: Path) -> None:
    huge = ASCII.replace("element vertex 3", "element vertex 1000000000000")
    assert error_of(put(tmp_path, huge)).endswith(
        "truncated ascii data (expected 1000000000002 lines: 1000000000000 vertex, 2 face; found 5)"
    )
    faces = ASCII.replace("element face 2", "element face 1000000000000")
    assert "truncated ascii data" in error_of(put(tmp_path, faces))
    more = ASCII + "3 0 1 2\n"
    assert error_of(put(tmp_path, more)).endswith(
        "1 lines of trailing data after the declared elements (expected 5 lines: 3 vertex, "
        "2 face; found 6)"
    )
    assert len(read_ply(put(tmp_path, ASCII + "\n \n"))) == 3  # blank lines are no items


def test_an_ascii_body_declared_binary_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "a.ply"
    write_ply(path, _lidar_like(300), binary=False)
    text = path.read_bytes()
    for fmt in (b"binary_little_endian", b"binary_big_endian"):
        msg = error_of(put(tmp_path, text.replace(b"format ascii", b"format " + fmt)))
        assert "binary data (expected" in msg


@pytest.mark.parametrize("width", [np.float32, np.float64])
def test_little_endian_data_declared_big_endian_is_refused(tmp_path: Path, width: type) -> None:
    scan = _lidar_like(300)
    scan = ScanTuple.from_arrays(
        scan.xyz.astype(width).astype(np.float64), intensity=scan.intensity, echo=scan.echo
    )
    head, body = _binary_ply(tmp_path, scan)
    assert len(read_ply(put(tmp_path, head + body))) == 300
    lied = head.replace(b"binary_little_endian", b"binary_big_endian")
    msg = error_of(put(tmp_path, lied + body))
    assert "the data is not binary_big_endian" in msg and "% as binary_little_endian" in msg
    # The same values written big-endian, and declared so, read back.
    big = _big_endian_copy(head, body, scan)
    np.testing.assert_array_equal(read_ply(put(tmp_path, big)).xyz, scan.xyz)


def _big_endian_copy(head: bytes, body: bytes, scan: ScanTuple) -> bytes:
    fields = [line.split()[1:] for line in head.split(b"\n") if line.startswith(b"property")]
    codes = {b"float": "f4", b"double": "f8", b"uchar": "u1", b"int": "i4"}
    dtype = np.dtype([(name.decode(), "<" + codes[t]) for t, name in fields])
    rec = np.frombuffer(body, dtype)
    swapped = rec.astype(dtype.newbyteorder(">"))
    return head.replace(b"binary_little_endian", b"binary_big_endian") + swapped.tobytes()


def test_noise_is_not_judged_by_byte_order(tmp_path: Path) -> None:
    """Values implausible in both byte orders (NaN clouds, random bits) are no evidence."""
    rng = np.random.default_rng(2)
    n = 300
    bits = rng.integers(0, 2**32, (n, 3), dtype=np.uint64).astype(np.uint32).view(np.float32)
    with np.errstate(invalid="ignore"):  # signalling NaNs among the bits
        xyz = bits.astype(np.float64)
    noise = ScanTuple.from_arrays(xyz, intensity=np.zeros(n), echo=np.ones(n))
    head, body = _binary_ply(tmp_path, noise)
    np.testing.assert_array_equal(read_ply(put(tmp_path, head + body)).xyz, noise.xyz)
    nan = ScanTuple.from_arrays(np.full((n, 3), np.nan), intensity=np.zeros(n), echo=np.ones(n))
    head, body = _binary_ply(tmp_path, nan)
    assert len(read_ply(put(tmp_path, head + body))) == n


def test_special_files_are_refused(tmp_path: Path) -> None:
    import os

    fifo = tmp_path / "fifo.ply"
    os.mkfifo(fifo)
    assert error_of(fifo).endswith("not a regular file (a FIFO); only files are read")
    zero = tmp_path / "zero.ply"
    zero.symlink_to("/dev/zero")
    assert "not a regular file (a character device)" in error_of(zero)
