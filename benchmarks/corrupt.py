"""The corruption campaign: broken and lying scan files through ``reflectfilter filter``.

Run ``python -m benchmarks.corrupt`` (or ``python benchmarks/corrupt.py``) from the
repository root. A simulated scan is written as binary, ascii and binary_compressed PCD,
binary and ascii PLY, and LAS and LAZ; each is then truncated, padded with trailing bytes, given
headers that lie about counts, sizes, types, format and byte order, flipped byte by byte,
and put behind a FIFO or a device. Every variant is filtered by a fresh process with a
timeout, and the table counts:

- **crashes**: a traceback, an exit code other than 0 and 2, or a timeout;
- **lies accepted**: exit 0 on a variant that is corrupt by construction (random flips are
  not: a flipped byte of a binary body is a valid file with other values);
- **multi-line errors**: exit 2 without exactly one line on stderr;
- **leftovers**: any file in the output folder after exit 2, or besides the output after 0.

The target is 0 of each; ``--jobs`` variants run at once (default 2), ``--flips`` random
flips per format (default 20), ``--keep DIR`` keeps the variants.
"""

from __future__ import annotations

import argparse
import os
import re
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a file: the repository root holds the package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reflectfilter.io import write_scan
from reflectfilter.sim import load_scene, simulate

_RUN = "import sys; from reflectfilter.cli import main; sys.exit(main(sys.argv[1:]))"
_FORMATS = ("pcd-binary", "pcd-ascii", "pcd-compressed", "ply-binary", "ply-ascii", "las", "laz")


@dataclass(frozen=True)
class Variant:
    """One file to filter: its format, kind of damage, name, and whether it must be refused
    (corrupt by construction) or may be accepted (a random flip)."""

    fmt: str
    kind: str
    name: str
    suffix: str
    content: bytes | None  # None: a special file made by ``special``
    must_refuse: bool = True
    special: str = ""


@dataclass
class Outcome:
    variant: Variant
    code: int | None  # None: timed out
    stderr: str
    leftovers: list[str]

    @property
    def crash(self) -> bool:
        return self.code not in (0, 2) or "Traceback" in self.stderr

    @property
    def lie(self) -> bool:
        return self.code == 0 and self.variant.must_refuse

    @property
    def multi_line(self) -> bool:
        return self.code == 2 and len(self.stderr.strip().splitlines()) != 1


# --- the files -------------------------------------------------------------------------------


def base_files(folder: Path) -> dict[str, bytes]:
    """The simulated scan in every format of the campaign."""
    scan = simulate(load_scene("mirror-and-glass"), seed=0).scan
    out: dict[str, bytes] = {}
    for fmt, name, data in (
        ("pcd-binary", "b.pcd", "binary"),
        ("pcd-ascii", "a.pcd", "ascii"),
        ("pcd-compressed", "c.pcd", "binary_compressed"),
        ("ply-binary", "b.ply", "binary"),
        ("ply-ascii", "a.ply", "ascii"),
        ("las", "l.las", "binary"),
        ("laz", "z.laz", "binary"),
    ):
        write_scan(folder / name, scan, data=data)  # type: ignore[arg-type]
        out[fmt] = (folder / name).read_bytes()
    return out


def _split_header(raw: bytes, end_marker: bytes) -> tuple[list[bytes], bytes]:
    """Header lines (without newlines) up to and including the line ``end_marker`` starts,
    and the body after it."""
    lines, pos = [], 0
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end]
        lines.append(line)
        pos = end + 1
        if line.startswith(end_marker):
            return lines, raw[pos:]


def _with_lines(raw: bytes, marker: bytes, edit: Callable[[list[bytes]], list[bytes]]) -> bytes:
    lines, body = _split_header(raw, marker)
    return b"\n".join(edit(lines)) + b"\n" + body


def _set(key: bytes, value: str) -> Callable[[list[bytes]], list[bytes]]:
    """Replace the value of every header line that starts with ``key``."""

    def edit(lines: list[bytes]) -> list[bytes]:
        return [key + b" " + value.encode() if ln.startswith(key + b" ") else ln for ln in lines]

    return edit


def _sub(old: bytes, new: bytes) -> Callable[[list[bytes]], list[bytes]]:
    def edit(lines: list[bytes]) -> list[bytes]:
        return [ln.replace(old, new) for ln in lines]

    return edit


def _patch(raw: bytes, offset: int, fmt: str, value: int) -> bytes:
    out = bytearray(raw)
    struct.pack_into(fmt, out, offset, value)
    return bytes(out)


def _body_start(raw: bytes, marker: bytes) -> int:
    _, body = _split_header(raw, marker)
    return len(raw) - len(body)


def _common(fmt: str, suffix: str, raw: bytes, marker: bytes) -> Iterator[Variant]:
    """Truncations and trailing bytes, for every format."""
    start = _body_start(raw, marker) if marker else 375
    n = len(raw)
    cuts = {
        "empty": 0,
        "inside-header": start // 2,
        "header-only": start,
        "one-byte-of-body": start + 1,
        "a-third": start + (n - start) // 3,
        "half": start + (n - start) // 2,
        "short-by-7": n - 7,
        "short-by-one-record": n - 23,
    }
    for label, cut in cuts.items():
        if fmt.endswith("ascii") and cut > start:
            # A cut inside a number leaves a shorter number, a valid row: cut after a space,
            # so the last row lacks values.
            space = raw.rfind(b" ", start, cut)
            cut = space + 1 if space >= 0 else cut
        yield Variant(fmt, "truncated", label, suffix, raw[:cut])
    rng = np.random.default_rng(7)
    garbage = rng.integers(0, 256, 7000, dtype=np.uint8).tobytes()
    yield Variant(fmt, "trailing", "7000-random-bytes", suffix, raw + garbage)
    yield Variant(fmt, "trailing", "one-zero-byte", suffix, raw + b"\x00")
    yield Variant(fmt, "trailing", "the-file-again", suffix, raw + raw)
    yield Variant(fmt, "trailing", "1000-zero-bytes", suffix, raw + bytes(1000))


def _ascii_rows(fmt: str, suffix: str, raw: bytes) -> Iterator[Variant]:
    lines = raw.split(b"\n")
    yield Variant(fmt, "rows", "100-rows-missing", suffix, b"\n".join(lines[:-101]) + b"\n")
    yield Variant(
        fmt, "rows", "100-rows-repeated", suffix, raw + b"\n".join(lines[-101:-1]) + b"\n"
    )
    yield Variant(fmt, "rows", "text-garbage-row", suffix, raw + b"what is this\n")
    yield Variant(fmt, "rows", "binary-garbage", suffix, raw + b"\xff\xfe\x00\x01")
    last = lines[-2]
    short = last[: last.rindex(b" ")]
    yield Variant(fmt, "rows", "last-row-short", suffix, raw[: -len(last) - 1] + short + b"\n")
    yield Variant(fmt, "rows", "last-row-long", suffix, raw[:-1] + b" 7\n")


def pcd_variants(fmt: str, raw: bytes, n: int) -> Iterator[Variant]:
    s = ".pcd"
    yield from _common(fmt, s, raw, b"DATA")
    counts: dict[str, int] = {
        "n-100": n - 100,
        "n-1": n - 1,
        "n+1": n + 1,
        "half": n // 2,
        "double": 2 * n,
        "1e12": 10**12,
        "2^63": 2**63,
        "2^64+n": 2**64 + n,
        "zero": 0,
    }
    for label, value in counts.items():
        both = _with_lines(raw, b"DATA", _set(b"POINTS", str(value)))
        both = _with_lines(both, b"DATA", _set(b"WIDTH", str(value)))
        yield Variant(fmt, "count", f"width=points={label}", s, both)
    yield Variant(
        fmt,
        "count",
        "points-only-n-100",
        s,
        _with_lines(raw, b"DATA", _set(b"POINTS", str(n - 100))),
    )
    yield Variant(fmt, "count", "height-2", s, _with_lines(raw, b"DATA", _set(b"HEIGHT", "2")))
    yield Variant(
        fmt, "count", "points-negative", s, _with_lines(raw, b"DATA", _set(b"POINTS", "-5"))
    )
    yield Variant(
        fmt, "count", "points-not-a-number", s, _with_lines(raw, b"DATA", _set(b"POINTS", "many"))
    )
    for label, value in {
        "2^31": 2**31,
        "2^32": 2**32,
        "2^31-1": 2**31 - 1,
        "2^63": 2**63,
        "0": 0,
    }.items():
        yield Variant(
            fmt,
            "count",
            f"COUNT-beam={label}",
            s,
            _with_lines(raw, b"DATA", _set(b"COUNT", f"1 1 1 1 1 {value}")),
        )
    yield Variant(
        fmt,
        "count",
        "COUNT-intensity=2",
        s,
        _with_lines(raw, b"DATA", _set(b"COUNT", "1 1 1 2 1 1")),
    )
    yield Variant(
        fmt, "count", "COUNT-beam=3", s, _with_lines(raw, b"DATA", _set(b"COUNT", "1 1 1 1 1 3"))
    )
    # In ascii data SIZE only sets the type a value is parsed as: valid either way.
    binary = fmt != "pcd-ascii"
    edit = _sub(b"SIZE 8 8 8", b"SIZE 4 8 8")
    yield Variant(fmt, "size", "SIZE-x=4", s, _with_lines(raw, b"DATA", edit), binary)
    edit = _sub(b"4 1 4", b"4 1 8")
    yield Variant(fmt, "size", "SIZE-beam=8", s, _with_lines(raw, b"DATA", edit), binary)
    yield Variant(
        fmt, "size", "SIZE-echo=3", s, _with_lines(raw, b"DATA", _sub(b"4 1 4", b"4 3 4"))
    )
    yield Variant(
        fmt, "size", "SIZE-huge", s, _with_lines(raw, b"DATA", _sub(b"4 1 4", b"4 1 1099511627776"))
    )
    yield Variant(
        fmt, "fields", "a-field-missing", s, _with_lines(raw, b"DATA", _sub(b"echo beam", b"echo"))
    )
    yield Variant(
        fmt, "fields", "x-renamed", s, _with_lines(raw, b"DATA", _sub(b"FIELDS x", b"FIELDS u"))
    )
    yield Variant(fmt, "fields", "no-DATA-line", s, raw.replace(b"\nDATA ", b"\nDATUM ", 1))
    yield Variant(
        fmt, "fields", "non-utf8-header", s, raw.replace(b"VERSION 0.7", b"VERSION \xff\xfe", 1)
    )
    yield Variant(
        fmt,
        "fields",
        "TYPE-count-short",
        s,
        _with_lines(raw, b"DATA", _sub(b"TYPE F F F F U I", b"TYPE F F F F U")),
    )
    kinds = ("ascii", "binary", "binary_compressed")
    own = {"pcd-ascii": "ascii", "pcd-binary": "binary", "pcd-compressed": "binary_compressed"}[fmt]
    for other in kinds:
        if other != own:
            yield Variant(
                fmt,
                "format",
                f"declared-{other}",
                s,
                _with_lines(raw, b"DATA", _set(b"DATA", other)),
            )
    if fmt == "pcd-ascii":
        yield from _ascii_rows(fmt, s, raw)
    if fmt == "pcd-compressed":
        at = _body_start(raw, b"DATA")
        packed, size = struct.unpack_from("<II", raw, at)
        for label, p, u in (
            ("packed+1", packed + 1, size),
            ("packed-1", packed - 1, size),
            ("packed=0", 0, size),
            ("packed=2^32-1", 2**32 - 1, size),
            ("size+1", packed, size + 1),
            ("size=0", packed, 0),
            ("size=2^32-1", packed, 2**32 - 1),
        ):
            body = raw[:at] + struct.pack("<II", p, u) + raw[at + 8 :]
            yield Variant(fmt, "lzf-sizes", label, s, body)
        yield Variant(
            fmt, "lzf-sizes", "stream-zeroed", s, raw[: at + 8] + bytes(len(raw) - at - 8)
        )


def ply_variants(fmt: str, raw: bytes, n: int) -> Iterator[Variant]:
    s = ".ply"
    yield from _common(fmt, s, raw, b"end_header")
    for label, value in {
        "half": n // 2,
        "n-100": n - 100,
        "n+1": n + 1,
        "double": 2 * n,
        "1e12": 10**12,
        "zero": 0,
    }.items():
        edit = _sub(f"element vertex {n}".encode(), f"element vertex {value}".encode())
        yield Variant(fmt, "count", f"vertex={label}", s, _with_lines(raw, b"end_header", edit))
    yield Variant(
        fmt,
        "count",
        "vertex-negative",
        s,
        _with_lines(raw, b"end_header", _sub(f"vertex {n}".encode(), b"vertex -3")),
    )

    def faces(count: int) -> Callable[[list[bytes]], list[bytes]]:
        def edit(lines: list[bytes]) -> list[bytes]:
            face = [f"element face {count}".encode(), b"property list uchar int vertex_indices"]
            return lines[:-1] + face + lines[-1:]

        return edit

    for count in (1, 10, 10**12):
        yield Variant(
            fmt,
            "elements",
            f"faces={count}-absent",
            s,
            _with_lines(raw, b"end_header", faces(count)),
        )

    def before(lines: list[bytes]) -> list[bytes]:
        at = next(i for i, ln in enumerate(lines) if ln.startswith(b"element vertex"))
        return [*lines[:at], b"element camera 1000", b"property float view", *lines[at:]]

    yield Variant(
        fmt, "elements", "camera-before-absent", s, _with_lines(raw, b"end_header", before)
    )
    formats = ("ascii", "binary_little_endian", "binary_big_endian")
    own = "ascii" if fmt == "ply-ascii" else "binary_little_endian"
    for other in formats:
        if other != own:
            edit = _sub(f"format {own}".encode(), f"format {other}".encode())
            yield Variant(
                fmt, "format", f"declared-{other}", s, _with_lines(raw, b"end_header", edit)
            )
    yield Variant(
        fmt,
        "format",
        "format-line-missing",
        s,
        _with_lines(
            raw, b"end_header", lambda ls: [ln for ln in ls if not ln.startswith(b"format")]
        ),
    )
    # In ascii data a property's type only sets how its text is parsed: valid either way.
    binary = fmt != "ply-ascii"
    for label, old, new in (
        ("x-float", b"double x", b"float x"),
        ("echo-ushort", b"uchar echo", b"ushort echo"),
        ("beam-double", b"int beam", b"double beam"),
    ):
        edited = _with_lines(raw, b"end_header", _sub(old, new))
        yield Variant(fmt, "size", label, s, edited, binary)
    yield Variant(fmt, "fields", "no-end_header", s, raw.replace(b"end_header", b"end_headers", 1))
    yield Variant(fmt, "fields", "not-ply", s, b"plx" + raw[3:])
    yield Variant(
        fmt,
        "fields",
        "unknown-type",
        s,
        _with_lines(raw, b"end_header", _sub(b"float intensity", b"half intensity")),
    )
    if fmt == "ply-ascii":
        yield from _ascii_rows(fmt, s, raw)


def las_variants(raw: bytes, n: int) -> Iterator[Variant]:
    f, s = "las", ".las"
    yield from _common(f, s, raw, b"")
    for label, value in {"n+1": n + 1, "n-1": n - 1, "double": 2 * n, "2^64-1": 2**64 - 1}.items():
        yield Variant(f, "count", f"points={label}", s, _patch(raw, 247, "<Q", value))
    yield Variant(f, "count", "points=0", s, _patch(raw, 247, "<Q", 0))
    yield Variant(f, "count", "legacy-count=n+1", s, _patch(raw, 107, "<I", n + 1))
    offset = struct.unpack_from("<I", raw, 96)[0]
    for label, value in {
        "1e9": 10**9,
        "file+1": len(raw) + 1,
        "+1": offset + 1,
        "-1": offset - 1,
        "below-header": 300,
    }.items():
        yield Variant(f, "offset", f"offset_to_point_data={label}", s, _patch(raw, 96, "<I", value))
    vlrs = struct.unpack_from("<I", raw, 100)[0]
    for label, value in {"1e6": 10**6, "+1": vlrs + 1, "2^32-1": 2**32 - 1}.items():
        yield Variant(f, "vlr", f"vlr-count={label}", s, _patch(raw, 100, "<I", value))
    yield Variant(f, "vlr", "vlr-length-huge", s, _patch(raw, 375 + 20, "<H", 65535))
    yield Variant(f, "size", "header-size=100", s, _patch(raw, 94, "<H", 100))
    yield Variant(f, "size", "header-size=60000", s, _patch(raw, 94, "<H", 60000))
    record = struct.unpack_from("<H", raw, 105)[0]
    for label, value in {"+1": record + 1, "-1": record - 1, "0": 0, "65535": 65535}.items():
        yield Variant(f, "size", f"record-length={label}", s, _patch(raw, 105, "<H", value))
    yield Variant(f, "format", "point-format=9", s, _patch(raw, 104, "<B", 9))
    yield Variant(f, "format", "point-format=99", s, _patch(raw, 104, "<B", 99))
    yield Variant(f, "format", "compressed-bit-set", s, _patch(raw, 104, "<B", 0x86))
    yield Variant(f, "format", "signature", s, b"LASG" + raw[4:])
    yield Variant(
        f,
        "vlr",
        "evlr-count=1-beyond",
        s,
        _patch(_patch(raw, 243, "<I", 1), 235, "<Q", len(raw) + 10),
    )
    yield Variant(
        f,
        "vlr",
        "evlr-start-inside-points",
        s,
        _patch(_patch(raw, 243, "<I", 1), 235, "<Q", offset + 100),
    )


def laz_variants(raw: bytes, n: int) -> Iterator[Variant]:
    f, s = "laz", ".laz"
    offset = struct.unpack_from("<I", raw, 96)[0]
    for label, cut in {"inside-header": 200, "header-only": offset, "half": len(raw) // 2}.items():
        yield Variant(f, "truncated", label, s, raw[:cut])
    yield Variant(f, "truncated", "chunk-table-cut", s, raw[:-6])
    for label, value in {"n+1": n + 1, "n-1": n - 1, "double": 2 * n, "1e12": 10**12}.items():
        yield Variant(f, "count", f"points={label}", s, _patch(raw, 247, "<Q", value))
    yield Variant(f, "offset", "chunk-table-offset=1e12", s, _patch(raw, offset, "<q", 10**12))
    yield Variant(f, "offset", "offset_to_point_data=1e9", s, _patch(raw, 96, "<I", 10**9))
    yield Variant(f, "vlr", "vlr-count=1e6", s, _patch(raw, 100, "<I", 10**6))
    yield Variant(f, "format", "compressed-bit-cleared", s, _patch(raw, 104, "<B", raw[104] & 0x3F))


def flip_variants(fmt: str, suffix: str, raw: bytes, header: int, count: int) -> Iterator[Variant]:
    """Random bytes set to random values, half in the header, half in the body: a flip may
    give a valid file with other values, so these may be accepted (never crash)."""
    rng = np.random.default_rng(sum(map(ord, fmt)))
    for i in range(count):
        lo, hi = (0, header) if i % 2 == 0 else (header, len(raw))
        out = bytearray(raw)
        for pos in rng.integers(lo, hi, 1 + i % 3):
            out[int(pos)] = int(rng.integers(0, 256))
        where = "header" if i % 2 == 0 else "body"
        yield Variant(fmt, "flip", f"{where}-{i}", suffix, bytes(out), must_refuse=False)


def special_variants() -> Iterator[Variant]:
    for suffix in (".pcd", ".ply", ".las"):
        yield Variant("special", "not-a-file", f"fifo{suffix}", suffix, None, special="fifo")
        yield Variant(
            "special", "not-a-file", f"dev-zero{suffix}", suffix, None, special="/dev/zero"
        )
        yield Variant(
            "special", "not-a-file", f"dev-null{suffix}", suffix, None, special="/dev/null"
        )
        yield Variant(
            "special", "not-a-file", f"dev-urandom{suffix}", suffix, None, special="/dev/urandom"
        )


def variants(folder: Path, flips: int) -> list[Variant]:
    files = base_files(folder)
    n = int(re.search(rb"POINTS (\d+)", files["pcd-binary"]).group(1))  # type: ignore[union-attr]
    out: list[Variant] = []
    for fmt in ("pcd-binary", "pcd-ascii", "pcd-compressed"):
        out.extend(pcd_variants(fmt, files[fmt], n))
    for fmt in ("ply-binary", "ply-ascii"):
        out.extend(ply_variants(fmt, files[fmt], n))
    out.extend(las_variants(files["las"], n))
    out.extend(laz_variants(files["laz"], n))
    for fmt in _FORMATS:
        raw = files[fmt]
        if fmt in ("las", "laz"):
            header, suffix = struct.unpack_from("<I", raw, 96)[0], "." + fmt
        else:
            marker = b"DATA" if fmt.startswith("pcd") else b"end_header"
            header, suffix = _body_start(raw, marker), "." + fmt[:3]
        out.extend(flip_variants(fmt, suffix, raw, header, flips))
    out.extend(special_variants())
    return out


# --- the runs --------------------------------------------------------------------------------


def run_one(v: Variant, folder: Path, index: int, timeout: float) -> Outcome:
    work = folder / f"v{index:04d}"
    work.mkdir()
    src = work / f"in{v.suffix}"
    if v.content is not None:
        src.write_bytes(v.content)
    elif v.special == "fifo":
        os.mkfifo(src)
    else:
        src.symlink_to(v.special)
    out_dir = work / "out"
    out_dir.mkdir()
    target = out_dir / f"out{v.suffix}"
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "PYTHONWARNINGS": "default"}
    cmd = [sys.executable, "-c", _RUN, "filter", str(src), "-o", str(target)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
        code: int | None = done.returncode
        stderr = done.stderr
    except subprocess.TimeoutExpired as exc:
        code = None
        stderr = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else ""
    present = sorted(p.name for p in out_dir.iterdir())
    leftovers = [p for p in present if not (code == 0 and p == target.name)]
    if v.content is not None:
        src.unlink()
    return Outcome(v, code, stderr, leftovers)


def table(outcomes: list[Outcome]) -> str:
    groups: dict[str, list[Outcome]] = {}
    for o in outcomes:
        groups.setdefault(o.variant.fmt, []).append(o)
    rows = [
        (
            name,
            len(g),
            sum(o.code == 0 for o in g),
            sum(o.code == 2 for o in g),
            sum(o.crash for o in g),
            sum(o.lie for o in g),
            sum(o.multi_line for o in g),
            sum(bool(o.leftovers) for o in g),
        )
        for name, g in [*groups.items(), ("all", outcomes)]
    ]
    head = (
        "format",
        "variants",
        "exit 0",
        "exit 2",
        "crashes",
        "lies accepted",
        "multi-line",
        "leftovers",
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines.extend("| " + " | ".join(str(x) for x in row) + " |" for row in rows)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--jobs", type=int, default=2, help="variants filtered at once")
    parser.add_argument("--flips", type=int, default=20, help="random flips per format")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per variant")
    parser.add_argument("--keep", type=Path, default=None, help="keep the variants here")
    parser.add_argument("--only", default=None, help="one format (pcd-binary, ..., las, laz)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="corrupt-") as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        todo = [v for v in variants(folder, args.flips) if args.only in (None, v.fmt)]
        start = time.perf_counter()
        with ThreadPoolExecutor(max(1, args.jobs)) as pool:
            outcomes = list(
                pool.map(lambda iv: run_one(iv[1], folder, iv[0], args.timeout), enumerate(todo))
            )
        wall = time.perf_counter() - start
    print(table(outcomes))
    bad = [o for o in outcomes if o.crash or o.lie or o.multi_line or o.leftovers]
    for o in bad:
        v = o.variant
        what = [
            w
            for w, on in (
                ("crash", o.crash),
                ("lie accepted", o.lie),
                ("multi-line", o.multi_line),
                ("leftovers " + ",".join(o.leftovers), bool(o.leftovers)),
            )
            if on
        ]
        last = o.stderr.strip().splitlines()[-1:] or ["(no stderr)"]
        print(f"{v.fmt} {v.kind} {v.name}: exit {o.code}, {'; '.join(what)}: {last[0][:200]}")
    refused = sum(o.code == 2 and not o.multi_line for o in outcomes if o.variant.must_refuse)
    must = sum(o.variant.must_refuse for o in outcomes)
    print(
        f"{len(outcomes)} variants in {wall:.0f} s; {refused} of the {must} corrupt by "
        f"construction refused with one line and exit 2; "
        f"{sum(o.code == 0 for o in outcomes if not o.variant.must_refuse)} of "
        f"{len(outcomes) - must} random flips read as valid files"
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
