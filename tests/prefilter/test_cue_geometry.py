"""The incidence of a phantom's beam and the brightness test on a calibrated sensor, against
intensities computed here by Lambert's law from the geometry (no simulator, no detection)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from reflectfilter import Config, Label
from reflectfilter.labels import Vote
from reflectfilter.prefilter.checks import reflection_checks
from reflectfilter.prefilter.cue_geometry import GRAZING_COS, at_phantom_incidence
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.spatial.geometry import Plane, Rectangle

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import analytic


def test_a_phantom_over_its_source_carried_to_its_incidence_is_r_squared() -> None:
    """A mirror x = 2 (R = 0.9) before the sensor at the origin, its image o' at x = 4; the
    sources on a wall y = 3 (normal -y, reflectivity 0.6). A phantom returns R² ρ cos θ'
    (θ' seen from o'), the direct view ρ cos θ: their ratio is R² cos θ' / cos θ, which the
    factor turns into R² exactly; beyond 75° from the normal (either view) the factor is 1."""
    plane = Plane(np.array([-1.0, 0.0, 0.0]), 2.0)
    origin, image = np.zeros(3), np.array([4.0, 0.0, 0.0])
    q = np.array([[x, 3.0, 0.5] for x in np.linspace(-3.0, 1.5, 10)] + [[-20.0, 3.0, 0.0]])
    normal = np.tile([0.0, -1.0, 0.0], (q.shape[0], 1))

    def cos(view: np.ndarray) -> np.ndarray:
        v = q - view
        out: np.ndarray = np.abs(v @ normal[0]) / np.linalg.norm(v, axis=1)
        return out

    rho, r = 0.6, 0.9
    direct, via = rho * cos(origin), r**2 * rho * cos(image)
    factor = at_phantom_incidence(plane, origin, q, normal, np.ones(q.shape[0], np.bool_))
    readable = np.minimum(cos(origin), cos(image)) >= GRAZING_COS
    assert readable[:-1].all() and not readable[-1]  # the last one is seen at grazing incidence
    assert np.allclose(via[:-1] / (direct[:-1] * factor[:-1]), r**2)
    assert factor[-1] == 1.0
    # Uncorrected, the ratio strays from R² by the two incidences (here by up to a third).
    assert np.abs(via[:-1] / direct[:-1] - r**2).max() > 0.2
    # Where the room gives no plane at a point, nothing is carried.
    none = at_phantom_incidence(plane, origin, q, normal, np.zeros(q.shape[0], np.bool_))
    assert (none == 1.0).all()


def test_a_tinted_panes_image_is_glass_by_its_brightness() -> None:
    """A free-standing pane with R = 0.2 before the room's +x wall, its phantoms R ρ cos θ'
    of the wall they image (analytic.pane_scene; the sensor's curve taken out by hand: a
    calibrated reflectivity). The phantoms are an image: they land on the room, and the
    geometry alone would say mirror. Against their sources carried to their incidence they
    are 0.2 (± the 3 % noise) as bright, below 0.28: dim, glass; and then the image is no
    evidence of a mirror."""
    scene = analytic.pane_scene(reflectance=0.2)
    o = scene.scan.origin
    ranges = np.linalg.norm(scene.scan.xyz - o, axis=1)
    calibrated = (scene.scan.intensity / analytic.curve(ranges)).astype(np.float32)
    scan = dataclasses.replace(scene.scan, intensity=calibrated)
    p = scene.rect
    plane = Plane(p.normal, -float(p.normal @ p.centre)).facing(o)
    rect = Rectangle.from_points(plane, p.corners())
    room = scene.label == Label.VALID
    target = IcpTarget(scan.xyz, 0.05, room, 0.5)
    phantoms = np.flatnonzero(scene.label == Label.MIRRORED)
    assert phantoms.size > 200
    cfg = Config().updated(sensor={"intensity_calibrated": True})
    image_only = cfg.updated(checks={"dim_image_is_glass": False})
    geo_image, _ = reflection_checks(scan, rect, phantoms, target, image_only)
    assert geo_image.vote is Vote.MIRROR  # an image, as a mirror's
    geo, bright = reflection_checks(scan, rect, phantoms, target, cfg)
    assert bright.vote is Vote.GLASS and bright.value is not None and bright.value > 0.9
    assert 0.17 < bright.median_ratio < 0.23  # type: ignore[attr-defined]
    assert geo.vote is Vote.ABSTAIN and geo.value == geo_image.value
