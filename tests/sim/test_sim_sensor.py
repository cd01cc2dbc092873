"""Sensor model: geometry of the rotating scanner and echo formation."""

from __future__ import annotations

import numpy as np
import pytest

from reflectfilter.errors import ConfigError
from reflectfilter.sim import Scene, SensorModel, TruthClass, simulate
from reflectfilter.sim.sensor import Returns, form_echoes


def test_default_is_a_rotating_utm30lx_half_turn() -> None:
    s = SensorModel()
    assert (s.steps, s.lines, s.n_beams) == (1081, 120, 129_720)
    direction, tangent, normal = s.beam_frames()
    assert np.allclose(np.linalg.norm(direction, axis=1), 1.0)
    assert np.allclose(np.einsum("ij,ij->i", direction, tangent), 0.0)
    assert np.allclose(np.abs(normal[:, 2]), 0.0)  # the scan plane is vertical
    # The 90° blind sector points down into the mount: no beam is steeper than 45° below.
    assert direction[:, 2].min() == pytest.approx(-np.sin(np.pi / 4), abs=1e-9)
    # A half turn covers every azimuth (both halves of a line look opposite ways).
    horiz = direction[np.abs(direction[:, 2]) < 0.05]
    az = np.degrees(np.arctan2(horiz[:, 1], horiz[:, 0])) % 360
    assert np.histogram(az, bins=36, range=(0, 360))[0].min() > 0
    # The mount shadows 15° at each fan end: 961 of 1081 steps leave it.
    assert s.unblocked_steps().sum() == 961


def test_sensor_from_mapping_names_bad_key() -> None:
    with pytest.raises(ConfigError, match="step_deg"):
        SensorModel.from_mapping({"step_deg": -1})
    with pytest.raises(ConfigError, match="max_range"):
        SensorModel.from_mapping({"min_range": 40.0})
    with pytest.raises(ConfigError, match="colour"):
        SensorModel.from_mapping({"colour": "red"})


def _returns(beam: list[int], path: list[float], signal: list[float]) -> Returns:
    n = len(beam)
    return Returns(
        np.array(beam, np.int64),
        np.array(path),
        np.array(signal),
        np.zeros(n, np.uint8),
        np.full(n, -1, np.int32),
        np.zeros((n, 3)),
        np.arange(n, dtype=np.int32),  # each on its own surface
    )


def test_close_returns_merge_stronger_wins_far_returns_split() -> None:
    s = SensorModel(range_noise_sigma=0.0, intensity_noise=0.0, range_resolution=1e-6)
    ret = _returns(
        beam=[7, 7, 7, 7, 9],
        path=[2.00, 2.05, 3.0, 4.5, 1.0],  # 2.00/2.05 merge; 3.0 and 4.5 are own echoes
        signal=[300.0, 900.0, 500.0, 50.0, 1000.0],  # 4.5 m is below the threshold
    )
    e = form_echoes(ret, s, np.random.default_rng(0))
    assert e.beam.tolist() == [7, 7, 9]
    assert e.echo.tolist() == [1, 2, 1]
    assert e.range == pytest.approx([2.05, 3.0, 1.0])
    assert e.intensity.tolist() == [1200.0, 500.0, 1000.0]
    assert e.source.tolist() == [1, 2, 4]


def test_one_surface_gives_one_echo_however_smeared() -> None:
    # Grazing incidence: the footprint's samples on one rectangle spread over 0.5 m of range.
    s = SensorModel(range_noise_sigma=0.0, intensity_noise=0.0, range_resolution=1e-6)
    ret = _returns([3, 3, 3], [5.0, 5.25, 5.5], [100.0, 400.0, 100.0])
    ret = Returns(*[getattr(ret, k) for k in Returns.__slots__[:-1]], np.zeros(3, np.int32))
    e = form_echoes(ret, s, np.random.default_rng(0))
    assert e.range == pytest.approx([5.25])
    assert e.intensity.tolist() == [600.0]


def test_at_most_max_echoes_nearest_first_and_range_gate() -> None:
    s = SensorModel(range_noise_sigma=0.0, intensity_noise=0.0)
    ret = _returns([1] * 5, [0.05, 1.0, 2.0, 3.0, 4.0], [5000.0] * 5)
    e = form_echoes(ret, s, np.random.default_rng(0))
    assert e.range == pytest.approx([1.0, 2.0, 3.0])  # 0.05 m is inside min_range
    assert e.echo.tolist() == [1, 2, 3]


def test_intensity_saturates() -> None:
    s = SensorModel(intensity_noise=0.0)
    e = form_echoes(_returns([0], [2.0], [1e7]), s, np.random.default_rng(0))
    assert e.intensity.tolist() == [65535.0]


def _wall_scene() -> Scene:
    return Scene.from_dict(
        {
            "name": "wall",
            "materials": {"white": {"type": "diffuse", "reflectivity": 0.7}},
            "objects": [
                {
                    "type": "rectangle",
                    "center": [10.0, 0.0, 0.0],
                    "size": [40.0, 40.0],
                    "normal": [-1, 0, 0],
                    "material": "white",
                }
            ],
        },
        "wall",
    )


def test_intensity_falls_with_range() -> None:
    from reflectfilter.scan import Pose

    scene = _wall_scene()
    sensor = SensorModel(step_deg=1.0, lines_per_second=8)
    medians = []
    for dist in (1.0, 2.0, 4.0, 8.0):
        sim = simulate(scene, sensor, pose=Pose(np.array([10.0 - dist, 0.0, 0.0])), seed=1)
        d = sim.scan.directions()
        near_normal = d[:, 0] > np.cos(np.radians(10))
        assert near_normal.sum() > 5
        assert (sim.truth.cls == TruthClass.REAL).all()
        medians.append(float(np.median(sim.scan.intensity[near_normal])))
    assert medians == sorted(medians, reverse=True)
    # The white-paper curve: 0.7 · (5270 / d² + 2020) at normal incidence.
    assert medians[0] == pytest.approx(0.7 * 7290, rel=0.05)
    assert medians[-1] == pytest.approx(0.7 * (5270 / 64 + 2020), rel=0.05)


def test_range_noise_and_mm_quantisation() -> None:
    sim = simulate(_wall_scene(), SensorModel(step_deg=1.0, lines_per_second=8), seed=3)
    r = sim.scan.ranges()
    true_r = np.linalg.norm(sim.truth.true_xyz - sim.scan.origin, axis=1)
    err = r - true_r
    assert abs(err.mean()) < 0.002
    assert 0.008 < err.std() < 0.012  # σ = 10 mm up to 10 m
    assert np.allclose(r * 1000, np.round(r * 1000), atol=1e-6)
