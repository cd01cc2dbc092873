"""The demo: its table prints the figures of its own run, its pictures are real PNGs."""

from __future__ import annotations

import io
import struct
from pathlib import Path

from rich.console import Console

from reflectfilter.demo import run_demo
from reflectfilter.eval.report import fmt

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _row(text: str, name: str) -> list[str]:
    """The cells of the table row starting with ``name``."""
    for line in text.splitlines():
        cells = [c.strip() for c in line.replace("┃", "│").split("│")]
        cells = [c for c in cells if c]
        if cells and cells[0] == name:
            return cells
    raise AssertionError(f"no row {name!r} in the demo's output")


def test_demo_prints_its_measurements_and_writes_pictures(tmp_path: Path) -> None:
    buf = io.StringIO()
    runs = run_demo(tmp_path / "demo", console=Console(file=buf, width=200))
    out = buf.getvalue()
    assert [r.scene for r in runs] == ["paper-mirror", "paper-glass"]
    # Each experiment finds its object, of the type the simulated scene holds.
    for run, kind in zip(runs, ("mirror", "glass"), strict=True):
        assert {o.type for o in run.sim.truth.objects} >= {kind}
        main = max(run.result.objects, key=lambda o: o.n_surface + o.n_behind)
        assert main.type.value == kind
    # The table's "ours" columns hold this run's figures (paper, ours, paper, ours).
    types = _row(out, "type")
    assert types[1:] == ["mirror", "mirror", "glass", "glass"]
    sizes = _row(out, "measured size")  # rich reads "[cm]" as markup
    for run, cell in zip(runs, (sizes[2], sizes[4]), strict=True):
        obj = max(run.result.objects, key=lambda o: o.n_surface + o.n_behind)
        assert cell == f"{100 * obj.width:.1f} x {100 * obj.height:.1f}"
    mirror = max(runs[0].result.objects, key=lambda o: o.n_surface + o.n_behind)
    # The mirror is 60 x 40 cm in the scene: the size measured is near it.
    assert abs(max(mirror.width, mirror.height) - 0.6) < 0.1
    assert abs(min(mirror.width, mirror.height) - 0.4) < 0.1
    # The point table prints this run's figures against the simulator's truth.
    row = _row(out, "paper-mirror")
    points = runs[0].evaluation.points
    assert row[2] == str(points.n_points) == str(len(runs[0].sim.scan))
    assert row[3] == fmt(points.mirrored_recall) and row[4] == fmt(points.mirrored_precision)
    assert points.mirrored_recall > 0.9
    # Pictures: every file named in the output exists and is a PNG with a size.
    pictures = sorted((tmp_path / "demo").glob("*.png"))
    names = {p.name for p in pictures}
    assert {"paper-mirror-labels.png", "paper-glass-labels.png"} <= names
    assert any(n.startswith("paper-mirror-intensity") for n in names)
    for p in pictures:
        assert p.name in out
        head = p.read_bytes()[:24]
        assert head[:8] == PNG_SIGNATURE and head[12:16] == b"IHDR", p.name
        width, height = struct.unpack(">II", head[16:24])
        assert width >= 200 and height >= 200, p.name
