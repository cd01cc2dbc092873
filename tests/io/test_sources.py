"""The scan source API: files, folders and bags as one stream of scans."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from reflectfilter.errors import ScanFormatError
from reflectfilter.io import write_scan
from reflectfilter.io.keys import ScanKey
from reflectfilter.io.sources import iter_scans


def test_iter_scans_over_files_and_folders(kit: ModuleType, tmp_path: Path) -> None:
    a = kit.make_sweep(0, lines=10).scan()
    b = kit.make_sweep(1, lines=10).scan()
    write_scan(tmp_path / "a.pcd", a)
    write_scan(tmp_path / "b.ply", b)
    (tmp_path / "notes.txt").write_text("not a scan")
    got = list(iter_scans(tmp_path))
    assert [Path(k.source).name for k, _ in got] == ["a.pcd", "b.ply"]
    assert [k.index for k, _ in got] == [0, 1]
    np.testing.assert_allclose(got[0][1].xyz, a.xyz, atol=1e-6)
    ((key, one),) = iter_scans(tmp_path / "a.pcd")
    assert str(key) == str(tmp_path / "a.pcd") and len(one) == len(a)
    with pytest.raises(ScanFormatError, match="no such file"):
        list(iter_scans(tmp_path / "missing.pcd"))
    with pytest.raises(ScanFormatError, match="apply to bags"):
        list(iter_scans(tmp_path / "a.pcd", topics=["/x"]))
    assert str(ScanKey("run.bag", 3, "/points", 1_500_000_000)) == "run.bag:/points@1.500000"


@pytest.mark.parametrize("name", ["clouds.bag", "clouds"])
def test_bag_scans_through_the_generic_readers(kit: ModuleType, tmp_path: Path, name: str) -> None:
    pytest.importorskip("rosbags")
    from reflectfilter.io import read_scan
    from reflectfilter.io.bag import write_cloud_bag

    scans = [kit.make_sweep(i, lines=8).scan() for i in range(3)]
    stamps = [kit.START_NS + i * kit.NS for i in range(3)]
    assert write_cloud_bag(tmp_path / name, list(zip(stamps, scans, strict=True))) == 3
    got = list(iter_scans(tmp_path / name))
    assert [k.stamp_ns for k, _ in got] == stamps and [k.index for k, _ in got] == [0, 1, 2]
    for (_, back), scan in zip(got, scans, strict=True):
        np.testing.assert_allclose(back.xyz, scan.xyz, atol=1e-5)
        np.testing.assert_array_equal(back.beam, scan.beam)
        np.testing.assert_allclose(back.fields["t"], scan.fields["t"])
    first = read_scan(tmp_path / name)
    np.testing.assert_array_equal(first.xyz, got[0][1].xyz)
