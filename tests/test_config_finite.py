"""Config files that are not text and parameters that are not numbers: one clear line each."""

from __future__ import annotations

from pathlib import Path

import pytest

from reflectfilter.cli import main
from reflectfilter.config import Config
from reflectfilter.errors import ConfigError
from reflectfilter.io import write_scan
from reflectfilter.scan import ScanTuple


def test_a_config_that_is_not_utf8_is_one_config_error(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes("outlier:\n  radius: 0.2  # Größe\n".encode("latin-1"))
    with pytest.raises(ConfigError) as info:
        Config.load(path)
    msg = str(info.value)
    assert msg == f"{path}: config is not UTF-8 text (byte 0xf6 at offset 28)"


def test_cli_reports_a_non_utf8_config_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_bytes(b"seed: 1\n\xff\n")
    scan, out = tmp_path / "in.pcd", tmp_path / "o.pcd"
    write_scan(scan, ScanTuple.from_arrays([[1.0, 0.0, 0.0]]))
    assert main(["filter", str(scan), "-o", str(out), "--config", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.yaml: config is not UTF-8" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])
@pytest.mark.parametrize(
    "parameter",
    ["outlier.radius", "reflections.echo_distance", "sensor.intensity_max", "objects.grow_limit"],
)
def test_non_finite_parameters_are_named_as_such(parameter: str, value: str) -> None:
    section, name = parameter.split(".")
    with pytest.raises(ConfigError) as info:
        Config.from_yaml_text(f"{section}:\n  {name}: {value}\n", "c.yaml")
    assert str(info.value) == f"c.yaml: parameter '{parameter}': Input should be a finite number"


def test_non_finite_entry_of_a_box_corner() -> None:
    with pytest.raises(ConfigError, match=r"'box_filter\.min_xyz\.1': Input should be a finite"):
        Config.from_yaml_text("box_filter:\n  min_xyz: [0, .nan, 0]\n")
