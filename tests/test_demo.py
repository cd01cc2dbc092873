"""Smoke test of the demo: the paper's table, the metrics and the pictures."""

from __future__ import annotations

from pathlib import Path

import pytest

from reflectfilter.cli import main


def test_demo_prints_the_table_and_writes_pictures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    for row in ("measured size", "f_material", "intensVariation", "ICP", "type"):
        assert row in out
    assert "58.4 x 31.6" in out and "24.2 x 20.9" in out  # the paper's column
    assert "mirrored recall" in out and "behind glass kept" in out  # our metrics
    pictures = sorted(p.name for p in (tmp_path / "demo").iterdir())
    assert "paper-mirror-labels.png" in pictures and "paper-glass-labels.png" in pictures
    assert any(p.startswith("paper-mirror-intensity") for p in pictures)
    assert all((tmp_path / "demo" / p).stat().st_size > 10_000 for p in pictures)
