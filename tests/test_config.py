from pathlib import Path

import pytest

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError
from reflectfilter.profiles import PROFILES, apply_profile


def test_defaults_are_the_reference_values() -> None:
    cfg = Config()
    assert (cfg.range_filter.d_min, cfg.range_filter.d_max) == (0.3, 30.0)
    # First pass 15, not 20: measured reason in config.py (surfaces at the detection limit).
    assert (cfg.outlier.n_inlier, cfg.outlier.radius) == (15, 0.1)
    assert (cfg.surface_outlier.n_inlier, cfg.surface_outlier.radius) == (20, 0.1)
    assert cfg.reflections.echo_distance == 0.05
    # n_object 50, not 100: measured reason in config.py (the paper's glass patch is ~90 points).
    assert (cfg.objects.n_object, cfg.objects.ransac_distance) == (50, 0.1)
    assert cfg.checks.intensity_factor_threshold == 0.55
    assert (cfg.checks.similar, cfg.checks.vary, cfg.checks.icp_max_translation) == (0.2, 0.4, 0.6)


def test_yaml_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    cfg = Config().updated(outlier={"n_inlier": 7}, seed=3)  # type: ignore[arg-type]
    path = tmp_path / "c.yaml"
    path.write_text(cfg.to_yaml())
    assert Config.load(path) == cfg


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("outlier: {radius: -1}", "outlier.radius"),
        ("range_filter: {d_min: 5, d_max: 1}", "range_filter"),
        ("objects: {n_objekt: 3}", "objects.n_objekt"),
        ("checks: {vote: loudest}", "checks.vote"),
        ("[1, 2]", "mapping"),
        ("a: [", "YAML"),
    ],
)
def test_bad_values_name_the_parameter(text: str, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment.replace(".", r"\.")):
        Config.from_yaml_text(text, "my.yaml")


def test_missing_file_names_it(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match=r"nope\.yaml"):
        Config.load(tmp_path / "nope.yaml")


def test_the_paper_configuration_runs_the_papers_decision() -> None:
    """``configs/paper.yaml``: the three checks with one vote each, every point behind an
    object given its type, the extent of its surface echoes; nothing added beyond the paper."""
    path = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"
    cfg = Config.load(path)
    assert cfg.checks.vote == "majority"
    assert not cfg.behind.per_point and not cfg.behind.coplanar_panes
    assert not cfg.objects.grow and not cfg.objects.echoless_mirrors
    assert not (cfg.checks.refine_plane or cfg.checks.refine_on_surfaces)
    assert not cfg.checks.cue_registered_plane
    # The reference's 5 cm vision-cone threshold.
    assert cfg.clean.vision_cone_margin == 0.05
    # It stands with every sensor profile (the QT64's wider surface band).
    for name in PROFILES:
        apply_profile(cfg, name)
