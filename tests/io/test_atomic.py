"""atomic_write and the suffix dispatch: an output appears whole or not at all."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

import reflectfilter.io.atomic as rio
from reflectfilter.errors import OutputError, ScanFormatError
from reflectfilter.io import atomic_write, read_scan, write_scan
from reflectfilter.scan import ScanTuple

SCAN = ScanTuple.from_arrays([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], intensity=[1, 2], echo=[1, 2])


def test_success_replaces_the_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    target.write_text("old")
    with atomic_write(target) as tmp:
        assert tmp.parent == tmp_path and tmp != target
        tmp.write_text("new")
        assert target.read_text() == "old"  # not yet
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_new_file_gets_the_ordinary_mode_and_an_old_file_keeps_its_mode(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    os.umask(mask)
    fresh = tmp_path / "fresh.bin"
    with atomic_write(fresh) as tmp:
        tmp.write_bytes(b"x")
    assert fresh.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600
    kept = tmp_path / "kept.bin"
    kept.write_bytes(b"old")
    kept.chmod(0o640)
    with atomic_write(kept) as tmp:
        tmp.write_bytes(b"new")
    assert kept.stat().st_mode & 0o777 == 0o640


def test_an_exception_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="boom"), atomic_write(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_an_os_error_inside_becomes_output_error(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    message = rf"^{re.escape(str(target))}: cannot write \(No space left"
    with pytest.raises(OutputError, match=message), atomic_write(target):
        raise OSError(28, "No space left on device")
    assert list(tmp_path.iterdir()) == []


def test_missing_folder(tmp_path: Path) -> None:
    target = tmp_path / "no" / "such" / "scan.pcd"
    with pytest.raises(OutputError, match=rf"^{re.escape(str(target))}: cannot write"):
        write_scan(target, SCAN)


def test_target_is_a_folder(tmp_path: Path) -> None:
    (tmp_path / "scan.pcd").mkdir()
    with pytest.raises(OutputError, match=r"scan\.pcd: cannot write"):
        write_scan(tmp_path / "scan.pcd", SCAN)
    assert [p.name for p in tmp_path.iterdir()] == ["scan.pcd"]


@pytest.mark.parametrize("name", ["scan.pcd", "scan.ply"])
def test_a_writer_failing_at_the_end_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str
) -> None:
    target = tmp_path / name
    write_scan(target, SCAN)
    before = target.read_bytes()

    def broken_fsync(fd: int) -> None:
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    bigger = ScanTuple.from_arrays(np.zeros((10, 3)))
    with pytest.raises(
        OutputError, match=rf"^{re.escape(str(target))}: cannot write \(Input/output"
    ):
        write_scan(target, bigger, data="ascii")
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_dispatch_by_suffix(tmp_path: Path) -> None:
    for name in ("a.PCD", "b.Ply"):
        write_scan(tmp_path / name, SCAN)
        assert len(read_scan(tmp_path / name)) == 2
    with pytest.raises(ScanFormatError, match=r"scan\.xyz: unknown scan format '\.xyz'"):
        read_scan(tmp_path / "scan.xyz")
    with pytest.raises(OutputError, match=r"scan\.xyz: unknown scan format '\.xyz'"):
        write_scan(tmp_path / "scan.xyz", SCAN)
    with pytest.raises(OutputError, match="PLY has no DATA kind 'binary_compressed'"):
        write_scan(tmp_path / "c.ply", SCAN, data="binary_compressed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.PCD", "b.Ply"]


def test_empty_scan_is_not_written_as_it_would_not_read_back(tmp_path: Path) -> None:
    empty = ScanTuple.from_arrays(np.zeros((0, 3)))
    for name in ("e.pcd", "e.ply"):
        with pytest.raises(
            OutputError, match=rf"^{re.escape(str(tmp_path / name))}: a scan with no points"
        ):
            write_scan(tmp_path / name, empty)
    assert list(tmp_path.iterdir()) == []


def test_durable_at_end_syncs_every_output_once_when_the_block_ends(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    synced: list[str] = []
    started: list[str] = []
    monkeypatch.setattr(rio, "_fsync", lambda p: synced.append(Path(p).name))
    monkeypatch.setattr(rio, "_start_writeback", lambda p: started.append(Path(p).name))
    outputs = [tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "never-written.txt"]
    with rio.durable_at_end(outputs):
        for p in outputs[:2]:
            with rio.atomic_write(p) as tmp:
                tmp.write_text(p.stem)
        assert synced == [] and len(started) == 2  # writeback started, nobody waited
    assert synced == ["a.txt", "b.txt"]  # the outputs that exist, once each
    assert [p.read_text() for p in outputs[:2]] == ["a", "b"]
    with rio.atomic_write(tmp_path / "c.txt") as tmp:  # outside: synced at once, as before
        tmp.write_text("c")
    assert len(synced) == 3


def test_durable_at_end_still_leaves_no_half_written_file(tmp_path: Path) -> None:
    out = tmp_path / "out.txt"
    with rio.durable_at_end([out]), pytest.raises(RuntimeError), rio.atomic_write(out) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert not out.exists() and list(tmp_path.iterdir()) == []
