"""Sensor profiles: the hesai-qt64 values, picking a profile from a scan's layout, and the
order profile → user YAML in the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reflectfilter.cli import load_config, main
from reflectfilter.config import Config
from reflectfilter.errors import ConfigError
from reflectfilter.io import read_scan, write_scan
from reflectfilter.profiles import PROFILES, apply_profile, profile_for_scan
from reflectfilter.scan import ScanTuple


def _layout_3dref(n: int = 40, intensity_max: float = 255.0, rings: int = 64) -> ScanTuple:
    """A small made-up scan with the 3DRef PLY layout (not derived from the data)."""
    rng = np.random.default_rng(0)
    return ScanTuple.from_arrays(
        rng.uniform(1, 5, (n, 3)),
        intensity=np.linspace(3, intensity_max, n),
        echo=np.r_[np.ones(n - 5), np.full(5, 2)],
        fields={
            "nx": np.zeros(n, np.float32),
            "ny": np.zeros(n, np.float32),
            "nz": np.ones(n, np.float32),
            "ring": (np.arange(n) % rings).astype(np.float32),
            "label": np.ones(n, np.float32),
        },
        aliases={"echo": "return"},
    )


def test_hesai_profile_values() -> None:
    cfg = apply_profile(Config(), "hesai-qt64")
    s = cfg.sensor
    assert (s.name, s.angular_step_deg, s.line_step_deg) == ("hesai-qt64", 0.6, 1.66)
    assert (s.max_echoes, s.intensity_max, s.intensity_calibrated) == (2, 255.0, True)
    # Neighbour counts scaled by the beam cells a neighbourhood holds (profiles.py).
    assert (cfg.outlier.n_inlier, cfg.surface_outlier.n_inlier) == (7, 9)
    assert cfg.clean.plane_distance == 0.075
    # Untouched: the Hokuyo default.
    assert not Config().sensor.intensity_calibrated and Config().sensor.max_echoes == 3
    assert "hesai-qt64" in PROFILES and "hokuyo-utm30lx-ew" in PROFILES


def test_unknown_profile_names_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="hesai-qt64"):
        apply_profile(Config(), "velodyne")


def test_profile_for_the_3dref_layout() -> None:
    assert profile_for_scan(_layout_3dref()) == "hesai-qt64"


@pytest.mark.parametrize(
    "scan",
    [
        _layout_3dref(intensity_max=4000.0),  # not a 0..255 reflectivity
        _layout_3dref(n=130, rings=128),  # more rings than a QT64 has
        ScanTuple.from_arrays(np.ones((3, 3)), beam=[0, 0, 1]),  # a PCD of our own layout
    ],
)
def test_no_profile_for_other_layouts(scan: ScanTuple) -> None:
    assert profile_for_scan(scan) is None


def test_profile_survives_a_ply_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "frame.ply"
    write_scan(path, _layout_3dref(), data="ascii")
    assert profile_for_scan(read_scan(path)) == "hesai-qt64"


def test_user_yaml_overrides_the_profile(tmp_path: Path) -> None:
    path = tmp_path / "my.yaml"
    path.write_text("outlier: {n_inlier: 3}\n", encoding="utf-8")
    cfg = load_config(path, "hesai-qt64")
    assert cfg.outlier.n_inlier == 3  # the user's value
    assert cfg.sensor.name == "hesai-qt64" and cfg.surface_outlier.n_inlier == 9  # the profile's
    assert load_config(path).sensor.name == "hokuyo-utm30lx-ew"


def test_cli_config_prints_the_profile(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "--profile", "hesai-qt64"]) == 0
    text = capsys.readouterr().out
    assert "name: hesai-qt64" in text and "intensity_calibrated: true" in text
    assert "per_point: true" in text  # the behind section, switchable


def test_cli_filter_picks_the_profile_from_the_layout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "frame.ply"
    write_scan(src, _layout_3dref(), data="ascii")
    out = tmp_path / "out.ply"
    assert main(["filter", str(src), "-o", str(out), "--objects", str(tmp_path / "o.json")]) == 0
    doc = (tmp_path / "o.json").read_text()
    assert '"name": "hesai-qt64"' in doc
    assert main(["filter", str(src), "-o", str(out), "--profile", "nope"]) == 2
    assert "unknown sensor profile 'nope'" in capsys.readouterr().err
