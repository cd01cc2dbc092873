"""A 64-ring spinning dual-return lidar (default: a Hesai Pandar QT64), with per-point truth.

Geometry. 64 lasers fan out vertically (-52.8° to +52.1°, rings 1.46° apart at the horizon and
2.3° at the edges) and the head turns about its vertical axis; every ring fires once per
``azimuth_step_deg``, so a frame has 64 × 600 pulses at 0.6°. There is no beam id in the data:
each point carries its ``ring`` and ``azimuth`` instead, as the sensor's driver publishes them.

Light. The same tracer as the rotating scanner's (:func:`~reflectfilter.sim.raycast.trace`);
its signal is the return's energy share times the surface's echo strength (``ρ cos θ`` for a
diffuse surface; the specular lobe and dust of a mirror or pane), with no range factor.

Reported values. The intensity is a calibrated reflectivity, 0–255, independent of range:
``reflectivity_scale`` times the signal, clipped. Detection, though, is on the raw amplitude,
which falls as 1/d²: an echo is reported when ``signal / d² ≥ detect_reflectivity /
detect_range²`` (the datasheet's "20 m at 10 %"). Returns of one pulse closer than
``echo_separation`` merge (energies add, the stronger one's range wins). Of what is left the
sensor reports, in its "last and strongest" dual-return mode, the last return (``echo`` 2) and
the strongest of the others (``echo`` 1: the strongest return, or the second strongest when the
last is the strongest); a pulse with a single return gives one point (``echo`` 1).

>>> lidar = SpinningLidar()
>>> lidar.rings, lidar.azimuths, lidar.n_beams
(64, 600, 38400)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from reflectfilter.scan import Pose, ScanTuple
from reflectfilter.sim.raycast import trace
from reflectfilter.sim.scene import Scene
from reflectfilter.sim.sensor import (
    FloatArray,
    IntArray,
    Returns,
    merge_returns,
    rank_within,
)
from reflectfilter.sim.truth import GroundTruth, SimulatedScan, TruthClass

#: Elevations of the QT64's 64 rings (degrees, bottom to top), as its frames in the public
#: 3DRef recordings show them (the median elevation of each ring's points).
QT64_RING_ELEVATION_DEG: tuple[float, ...] = (
    -52.76, -50.44, -48.26, -46.14, -44.12, -42.16, -40.26, -38.41, -36.62, -34.87,
    -33.16, -31.47, -29.80, -28.18, -26.57, -24.99, -23.46, -21.91, -20.36, -18.82,
    -17.30, -15.80, -14.29, -12.80, -11.32, -9.83, -8.35, -6.88, -5.41, -3.95,
    -2.48, -1.02, 0.45, 1.91, 3.37, 4.83, 6.30, 7.78, 9.24, 10.72,
    12.20, 13.70, 15.19, 16.70, 18.22, 19.75, 21.27, 22.83, 24.44, 26.03,
    27.64, 29.27, 30.92, 32.59, 34.31, 36.06, 37.84, 39.68, 41.56, 43.51,
    45.53, 47.62, 49.80, 52.09,
)  # fmt: skip


class SpinningLidar(BaseModel):
    """Every parameter of the simulated spinning lidar; defaults are a Hesai Pandar QT64.

    Datasheet figures: 64 channels over 104.2°, 0.6° at 10 Hz, 0.1–60 m, 20 m at 10 %
    reflectivity, ±3 cm, dual return (last and strongest), distances in 4 mm units, reflectivity
    0–255. The other values are assumptions, explained at each field.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = "hesai-qt64"
    ring_elevation_deg: tuple[float, ...] = QT64_RING_ELEVATION_DEG
    azimuth_step_deg: float = Field(0.6, gt=0.0, le=10.0)
    start_azimuth_deg: float = 0.0

    min_range: float = Field(0.1, ge=0.0)
    max_range: float = Field(60.0, gt=0.0)
    #: ±3 cm read as 3 σ.
    range_noise_sigma: float = Field(0.01, ge=0.0)
    #: The data packet's distance unit: 4 mm.
    range_resolution: float = Field(0.004, gt=0.0)
    #: No datasheet figure: a pulse of a few ns cannot split returns closer than ~0.3 m.
    echo_separation: float = Field(0.3, gt=0.0)

    #: Calibrated reflectivity of a white diffuse surface at normal incidence, before clipping
    #: at 255. On the QT64's 3DRef frames ordinary indoor surfaces read a median 255 and a
    #: 10th percentile ≈ 150, i.e. about 400 × ρ cos θ for walls of ρ ≈ 0.5–0.8.
    reflectivity_scale: float = Field(400.0, gt=0.0)
    intensity_max: float = Field(255.0, gt=0.0)
    intensity_noise: float = Field(0.03, ge=0.0)
    #: Detection: reflectivity ``detect_reflectivity`` is just seen at ``detect_range``.
    detect_reflectivity: float = Field(0.1, gt=0.0)
    detect_range: float = Field(20.0, gt=0.0)

    #: Full-angle divergence of a beam; taken equal to the azimuth step (footprints touch).
    beam_divergence_deg: float = Field(0.6, ge=0.0)
    footprint_ring: int = Field(4, ge=0)
    footprint_center_weight: float = Field(0.4, gt=0.0, le=1.0)

    max_interactions: int = Field(4, ge=1)
    #: Lower than the Hokuyo's: the raw detection limit lets a surface at 2 m be seen through
    #: a path share of 0.001 (e.g. reflected twice by clear glass).
    min_path_energy: float = Field(0.001, ge=0.0)

    @model_validator(mode="after")
    def _check(self) -> SpinningLidar:
        if self.min_range >= self.max_range:
            raise ValueError(f"min_range {self.min_range} must be below max_range {self.max_range}")
        if not self.ring_elevation_deg:
            raise ValueError("the lidar has no rings")
        return self

    @property
    def rings(self) -> int:
        return len(self.ring_elevation_deg)

    @property
    def azimuths(self) -> int:
        """Firings of each ring per turn (600 at 0.6°)."""
        return round(360.0 / self.azimuth_step_deg)

    @property
    def n_beams(self) -> int:
        return self.rings * self.azimuths

    def intensity_curve(self, d: FloatArray) -> FloatArray:
        """No range factor: the tracer's signal is the echo strength itself."""
        return np.ones_like(d)

    def beam_angles(self) -> tuple[IntArray, FloatArray, FloatArray]:
        """Per beam (``azimuth_index * rings + ring``): ring, azimuth and elevation (radians)."""
        beam = np.arange(self.n_beams, dtype=np.int64)
        ring = beam % self.rings
        az = np.deg2rad(self.start_azimuth_deg + self.azimuth_step_deg * (beam // self.rings))
        el = np.deg2rad(np.asarray(self.ring_elevation_deg, np.float64))[ring]
        return ring, az, el

    def beam_frames(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per beam, in the sensor frame: unit direction, the azimuth tangent, the elevation
        tangent."""
        _, az, el = self.beam_angles()
        ca, sa, ce, se = np.cos(az), np.sin(az), np.cos(el), np.sin(el)
        direction = np.stack([ce * ca, ce * sa, se], axis=1)
        tangent = np.stack([-sa, ca, np.zeros_like(az)], axis=1)
        normal = np.stack([-se * ca, -se * sa, ce], axis=1)
        return direction, tangent, normal

    def footprint(self) -> tuple[FloatArray, FloatArray]:
        """Sub-ray offsets ``(k, 2)`` (along azimuth, along elevation; radians) and weights."""
        n = self.footprint_ring
        if n == 0 or self.beam_divergence_deg == 0.0:
            return np.zeros((1, 2)), np.ones(1)
        half = 0.5 * np.deg2rad(self.beam_divergence_deg)
        ang = 2.0 * np.pi * np.arange(n) / n
        offsets = np.vstack([np.zeros((1, 2)), half * np.stack([np.cos(ang), np.sin(ang)], axis=1)])
        w = self.footprint_center_weight
        return offsets, np.concatenate([[w], np.full(n, (1.0 - w) / n)])


@dataclass(frozen=True, slots=True)
class DualEchoes:
    """The points the lidar reports, sorted by beam then range; ``source`` indexes
    :class:`~reflectfilter.sim.sensor.Returns`."""

    beam: IntArray
    echo: NDArray[np.uint8]
    range: FloatArray
    true_range: FloatArray
    intensity: NDArray[np.float32]
    source: IntArray


def form_dual_echoes(ret: Returns, lidar: SpinningLidar, rng: np.random.Generator) -> DualEchoes:
    """Merge, detect and perturb the returns of each pulse; keep the last and the strongest of
    the others."""
    if ret.beam.size == 0:
        e, f = np.zeros(0, np.int64), np.zeros(0, np.float64)
        return DualEchoes(e, e.astype(np.uint8), f, f, f.astype(np.float32), e)
    win, total = merge_returns(ret, lidar.echo_separation)
    true_range: FloatArray = ret.path[win]
    limit = lidar.detect_reflectivity / lidar.detect_range**2
    keep = total / np.maximum(true_range, 1e-3) ** 2 >= limit
    win, total, true_range = win[keep], total[keep], true_range[keep]
    noisy = true_range + rng.standard_normal(true_range.size) * lidar.range_noise_sigma
    measured: FloatArray = np.round(noisy / lidar.range_resolution) * lidar.range_resolution
    gain = np.maximum(1.0 + lidar.intensity_noise * rng.standard_normal(total.size), 0.0)
    refl = np.clip(np.round(lidar.reflectivity_scale * total * gain), 0.0, lidar.intensity_max)
    inside = (measured >= lidar.min_range) & (measured <= lidar.max_range)
    win, total, true_range, measured, refl = (
        win[inside],
        total[inside],
        true_range[inside],
        measured[inside],
        refl[inside],
    )
    b = ret.beam[win]
    # The last return of each pulse, and the strongest of the others (by raw energy; ties: the
    # nearer): the sensor's "last and strongest" mode, which gives the second strongest when
    # the last is the strongest. A pulse with one return gives one point.
    o3 = np.lexsort((measured, b))
    run_end = np.ones(o3.size, bool)
    run_end[:-1] = b[o3][1:] != b[o3][:-1]
    last = o3[run_end]
    others = o3[~run_end]
    o4 = others[np.lexsort((measured[others], -total[others], b[others]))]
    first = np.ones(o4.size, bool)
    first[1:] = b[o4][1:] != b[o4][:-1]
    strong = o4[first]
    pick = np.concatenate([strong, last])
    echo = np.ones(pick.size, np.uint8)
    echo[strong.size :][np.isin(b[last], b[strong])] = 2
    o5 = np.lexsort((measured[pick], b[pick]))
    pick, echo = pick[o5], echo[o5]
    return DualEchoes(
        beam=b[pick],
        echo=echo,
        range=measured[pick],
        true_range=true_range[pick],
        intensity=refl[pick].astype(np.float32),
        source=win[pick],
    )


def simulate_spinning(
    scene: Scene, lidar: SpinningLidar | None = None, pose: Pose | None = None, seed: int = 0
) -> SimulatedScan:
    """One frame of the spinning lidar in ``scene`` and its ground truth.

    The points are in the scene frame with ``pose`` (default: the scene's sensor pose) as
    viewpoint; they carry ``ring`` and ``azimuth`` (degrees, sensor frame) and no beam id.
    """
    lidar = lidar or SpinningLidar()
    pose = pose or scene.sensor_pose
    rng = np.random.default_rng(seed)
    rot = pose.rotation_matrix()
    origin = pose.translation
    d, tg, nm = (a @ rot.T for a in lidar.beam_frames())
    offsets, weights = lidar.footprint()
    subs = []
    for a, c in offsets:
        r = float(np.hypot(a, c))
        subs.append(d if r == 0.0 else np.cos(r) * d + np.sin(r) * (a / r * tg + c / r * nm))
    beams = np.arange(lidar.n_beams, dtype=np.int64)
    ret = trace(
        scene,
        lidar,
        origin,
        np.concatenate(subs),
        np.repeat(weights, beams.size),
        np.tile(beams, len(subs)),
    )
    ech = form_dual_echoes(ret, lidar, rng)
    xyz = origin + ech.range[:, None] * d[ech.beam]
    cls = ret.kind[ech.source].copy()
    # A further (farther) ordinary echo of a pulse that has one already: the footprint split
    # at an edge. Echoes are sorted by beam, then range.
    real = np.flatnonzero(cls == TruthClass.REAL)
    cls[real[rank_within(ech.beam[real]) > 0]] = TruthClass.EDGE
    phantom = cls == TruthClass.PHANTOM
    true_xyz = np.where(
        phantom[:, None], ret.point[ech.source], origin + ech.true_range[:, None] * d[ech.beam]
    )
    ring, az, _ = lidar.beam_angles()
    fields: dict[str, NDArray[np.generic]] = {
        "ring": ring[ech.beam].astype(np.uint16),
        "azimuth": np.rad2deg(az[ech.beam] % (2.0 * np.pi)).astype(np.float32),
    }
    scan = ScanTuple(xyz, ech.intensity, ech.echo, None, fields, pose)
    truth = GroundTruth(
        cls=cls,
        true_xyz=true_xyz,
        object_id=ret.object_id[ech.source].astype(np.int32),
        objects=list(scene.objects),
        scene=scene.name,
        seed=seed,
        sensor={"kind": "spinning", **lidar.model_dump()},
    )
    return SimulatedScan(scan, truth)
