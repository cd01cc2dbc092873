"""Every reader, fed truncated, flipped and lying files: the right points or a
ReflectFilterError, never another exception.

Each mutation knows what a correct reader must answer: a file cut short, given trailing
bytes or a count other than its points' is corrupt, so it must be refused; a flipped byte
may leave a valid file with other values, which must then still hold the declared points.
"""

from __future__ import annotations

import importlib.util
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reflectfilter.errors import ReflectFilterError
from reflectfilter.io import read_scan, write_scan
from reflectfilter.scan import ScanTuple

N = 40
FUZZ = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


def _scan() -> ScanTuple:
    rng = np.random.default_rng(11)
    return ScanTuple.from_arrays(
        np.round(rng.uniform(-20, 20, (N, 3)), 3),
        intensity=rng.integers(0, 65535, N),
        echo=np.tile([1, 2], N // 2),
        beam=np.repeat(np.arange(N // 2), 2),
    )


SCAN = _scan()
#: format: (file name, DATA kind, end of the header's marker, count pattern)
FORMATS: dict[str, tuple[str, str, bytes, bytes]] = {
    "pcd-binary": ("f.pcd", "binary", b"DATA binary\n", rb"POINTS (\d+)"),
    "pcd-ascii": ("f.pcd", "ascii", b"DATA ascii\n", rb"POINTS (\d+)"),
    "pcd-compressed": ("f.pcd", "binary_compressed", b"DATA binary_compressed\n", rb"POINTS (\d+)"),
    "ply-binary": ("f.ply", "binary", b"end_header\n", rb"element vertex (\d+)"),
    "ply-ascii": ("f.ply", "ascii", b"end_header\n", rb"element vertex (\d+)"),
    "las": ("f.las", "binary", b"", rb""),
}


def header_end(fmt: str, raw: bytes) -> int:
    if fmt == "las":
        return int(struct.unpack_from("<I", raw, 96)[0])
    marker = FORMATS[fmt][2]
    return raw.index(marker) + len(marker)


def with_count(fmt: str, raw: bytes, count: int) -> bytes:
    if fmt == "las":
        out = bytearray(raw)
        struct.pack_into("<Q", out, 247, count)
        return bytes(out)
    pattern = FORMATS[fmt][3]
    end = header_end(fmt, raw)
    head = re.sub(pattern, lambda m: m.group(0).replace(m.group(1), str(count).encode()), raw[:end])
    if fmt.startswith("pcd"):
        head = re.sub(rb"WIDTH \d+", f"WIDTH {count}".encode(), head)
    return head + raw[end:]


def read(tmp_path: Path, fmt: str, content: bytes) -> ScanTuple | ReflectFilterError:
    path = tmp_path / f"fuzz{Path(FORMATS[fmt][0]).suffix}"
    path.write_bytes(content)
    try:
        return read_scan(path)
    except ReflectFilterError as exc:  # anything else fails the test
        msg = str(exc)
        assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
        return exc


def same_points(got: ScanTuple, rows: slice = slice(None)) -> bool:
    return bool(
        np.allclose(got.xyz[rows], SCAN.xyz[rows], rtol=0, atol=1e-9)  # LAS: on a mm grid
        and np.array_equal(got.echo[rows], SCAN.echo[rows])
        and np.array_equal(got.intensity[rows], SCAN.intensity[rows])
    )


@pytest.fixture(scope="module")
def originals(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """The scan written in every format (LAS only with laspy)."""
    folder = tmp_path_factory.mktemp("originals")
    out = {}
    for fmt, (name, data, _, _) in FORMATS.items():
        if fmt == "las" and importlib.util.find_spec("laspy") is None:
            continue
        path = folder / f"{fmt}-{name}"
        write_scan(path, SCAN, data=data)  # type: ignore[arg-type]
        out[fmt] = path.read_bytes()
    return out


@pytest.fixture(scope="module", params=list(FORMATS))
def fmt(request: pytest.FixtureRequest) -> str:
    name: str = request.param
    if name == "las":
        pytest.importorskip("laspy")
    return name


def test_the_originals_read_back(fmt: str, originals: dict[str, bytes], tmp_path: Path) -> None:
    got = read(tmp_path, fmt, originals[fmt])
    assert isinstance(got, ScanTuple) and len(got) == N
    assert same_points(got)


@FUZZ
@given(data=st.data())
def test_truncated(
    fmt: str, originals: dict[str, bytes], tmp_path: Path, data: st.DataObject
) -> None:
    raw = originals[fmt]
    cut = data.draw(st.integers(0, len(raw) - 1), label="cut")
    got = read(tmp_path, fmt, raw[:cut])
    if isinstance(got, ScanTuple):
        # Only ascii can lose bytes and stay valid: the last newline, or digits of the last
        # value (a shorter number); every other point must be the original's.
        assert fmt.endswith("ascii") and len(got) == N, (cut, len(raw))
        assert same_points(got, slice(0, N - 1))


@FUZZ
@given(data=st.data())
def test_trailing_bytes(
    fmt: str, originals: dict[str, bytes], tmp_path: Path, data: st.DataObject
) -> None:
    raw = originals[fmt]
    extra = data.draw(st.binary(min_size=1, max_size=300), label="extra")
    if fmt.endswith("ascii") and not extra.strip():
        extra += b"0"  # trailing white space is no data
    assert isinstance(read(tmp_path, fmt, raw + extra), ReflectFilterError)


@FUZZ
@given(data=st.data())
def test_lying_counts(
    fmt: str, originals: dict[str, bytes], tmp_path: Path, data: st.DataObject
) -> None:
    raw = originals[fmt]
    near = st.integers(0, 3 * N)
    huge = st.integers(2**31 - 2, 2**64 - 1) if fmt == "las" else st.integers(2**31 - 2, 10**20)
    count = data.draw((near | huge).filter(lambda c: c != N), label="count")
    assert isinstance(read(tmp_path, fmt, with_count(fmt, raw, count)), ReflectFilterError)


@FUZZ
@given(data=st.data())
def test_flipped_bytes(
    fmt: str, originals: dict[str, bytes], tmp_path: Path, data: st.DataObject
) -> None:
    raw = originals[fmt]
    end = header_end(fmt, raw)
    # Half the examples in the header, where a flip changes what the body must be.
    region = data.draw(st.sampled_from([(0, end - 1), (0, len(raw) - 1)]), label="region")
    out = bytearray(raw)
    flips = st.tuples(st.integers(*region), st.integers(0, 255))
    for pos, value in data.draw(st.lists(flips, min_size=1, max_size=3), label="flips"):
        out[pos] = value
    got = read(tmp_path, fmt, bytes(out))
    if isinstance(got, ScanTuple):  # a valid file with other values: still whole points
        assert len(got) > 0 and got.xyz.shape == (len(got), 3)


@settings(FUZZ, max_examples=40)
@given(count=st.sampled_from([0, 2, 3, 2**31 - 1, 2**31, 2**32, 2**63]), field=st.integers(0, 5))
def test_pcd_count_lies(
    originals: dict[str, bytes], tmp_path: Path, count: int, field: int
) -> None:
    for fmt in ("pcd-binary", "pcd-ascii", "pcd-compressed"):
        counts = ["1"] * 6
        counts[field] = str(count)
        lied = originals[fmt].replace(b"COUNT 1 1 1 1 1 1", f"COUNT {' '.join(counts)}".encode())
        assert isinstance(read(tmp_path, fmt, lied), ReflectFilterError), (fmt, count, field)
