"""The sensor model: a rotating multi-echo 2D scanner (default: Hokuyo UTM-30LX-EW on a turntable).

Geometry. The scanner's 270° fan lies in a vertical plane; its 90° blind sector points straight
down into the mount. The mount turns about its vertical (z) axis, so one line covers both sides of
the axis and half a turn covers the whole sphere except a cone below the mount (the blind sector
and the mount's shadow, ``mount_shadow_deg`` at each fan end). Step ``j`` of a line is at
``α = -fov/2 + j·step`` from the mount's up axis (α = 0 points up, ±90° horizontal).

Echo formation (:func:`form_echoes`) turns the traced returns of all footprint sub-rays of a pulse
into what the device reports: returns from one surface along one path are one echo; returns
closer than ``echo_separation`` merge (energies add, the stronger return's range wins); merged
echoes below ``detection_threshold`` are lost; ranges get noise and mm quantisation; and at most
``max_echoes`` echoes per pulse are kept, nearest first.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from reflectfilter.errors import ConfigError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class SensorModel(BaseModel):
    """Every parameter of the simulated scanner; defaults are a rotating Hokuyo UTM-30LX-EW.

    Figures from the datasheet: 270° at 0.25°, 25 ms per line, 0.1–30 m, ±30 mm to 10 m and
    ±50 mm to 30 m, 3 echoes, mm ranges, 16-bit intensity. The intensity curve is the
    white-paper fit used by the paper's authors. The other values are assumptions, each
    explained at its field.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    # --- scan geometry -------------------------------------------------------------------------
    fov_deg: float = Field(270.0, gt=0.0, le=360.0, description="opening of one scan line")
    step_deg: float = Field(0.25, gt=0.0, description="angle between two steps of a line")
    lines_per_second: float = Field(40.0, gt=0.0, description="scan lines per second (25 ms each)")
    rotation_rpm: float = Field(10.0, gt=0.0, description="turntable speed about the vertical axis")
    turn_fraction: float = Field(
        0.5, gt=0.0, le=1.0, description="part of a turn per cloud (a half turn covers the sphere)"
    )
    start_azimuth_deg: float = Field(0.0, description="azimuth of the first line's scan plane")
    #: The turntable keeps turning while the mirror sweeps a line (18.75 ms of each 25 ms), so the
    #: last step of a line is 1.1° further on than the first; a real cloud has that twist too.
    continuous_rotation: bool = True
    #: Degrees at each end of the fan (its steepest downward beams) that hit the mount and the
    #: robot carrying it, inside the minimum range: no echo. 15° leaves 961 of 1081 steps
    #: (±120°), i.e. 115,320 beams per half turn: the paper's "about 115,000 points" at 10 rpm.
    mount_shadow_deg: float = Field(15.0, ge=0.0)

    # --- range -----------------------------------------------------------------------------------
    min_range: float = Field(0.1, ge=0.0)
    max_range: float = Field(30.0, gt=0.0)
    #: ±30 mm (datasheet, to 10 m) read as 3 σ.
    range_noise_sigma: float = Field(0.01, ge=0.0)
    #: ±50 mm (datasheet, 10–30 m) as 3 σ, reached at ``max_range``; linear from the near limit.
    range_noise_sigma_far: float = Field(0.05 / 3.0, ge=0.0)
    range_noise_near_limit: float = Field(10.0, gt=0.0)
    range_resolution: float = Field(0.001, gt=0.0, description="ranges are integer mm")

    # --- echoes ----------------------------------------------------------------------------------
    max_echoes: int = Field(3, ge=1)
    #: No datasheet figure. Two returns nearer than this cannot be told apart in the pulse and
    #: merge. 0.1 m keeps the separation far above the range noise of two echoes (σ√2 ≈ 14 mm),
    #: so noise never fakes a second echo, while the centimetre steps of frames, doors and a
    #: mirror leaning on its wall stay single echoes, as a pulse a few ns long would report them.
    echo_separation: float = Field(0.1, gt=0.0)
    #: Echoes weaker than this (device units) are not reported. With the curve below a white
    #: surface at normal incidence gives ≥ 2020 at any range, so 100 means a return needs
    #: ρ·cos θ ≳ 0.05 far away (≳ 0.014 at 1 m): dark surfaces seen at grazing incidence drop out.
    detection_threshold: float = Field(100.0, ge=0.0)

    # --- intensity -------------------------------------------------------------------------------
    #: White-paper fit I(d) = a / d² + b for a white (ρ = 1) diffuse target at normal incidence.
    intensity_a: float = Field(5270.0, ge=0.0)
    intensity_b: float = Field(2020.0, ge=0.0)
    intensity_max: float = Field(65535.0, gt=0.0, description="16-bit saturation")
    #: Relative (1 σ) shot-to-shot spread of the intensity; assumed, a few percent.
    intensity_noise: float = Field(0.03, ge=0.0)

    # --- footprint -------------------------------------------------------------------------------
    #: Full-angle beam divergence. No datasheet figure; taken equal to the angular step, so the
    #: footprints of neighbouring steps just touch (the usual design rule of scanners).
    beam_divergence_deg: float = Field(0.25, ge=0.0)
    #: The footprint is sampled by its centre and this many sub-rays on a ring at half the
    #: divergence (0: a single ray, no edge double echoes).
    footprint_ring: int = Field(4, ge=0)
    #: Energy share of the centre sub-ray; a Gaussian beam puts more energy at its centre than
    #: at any one point of its rim. The ring shares the rest equally.
    footprint_center_weight: float = Field(0.4, gt=0.0, le=1.0)

    # --- tracing ---------------------------------------------------------------------------------
    #: Surface interactions followed per sub-ray (hit, transmit or reflect, hit, ...).
    max_interactions: int = Field(4, ge=1)
    #: A path whose two-way energy share falls below this is not followed: a diffuse echo from it
    #: would be < 0.01 · 7290 ≈ 73 units even at 1 m, below the default detection threshold.
    min_path_energy: float = Field(0.01, ge=0.0)

    @model_validator(mode="after")
    def _check(self) -> SensorModel:
        if self.min_range >= self.max_range:
            raise ValueError(f"min_range {self.min_range} must be below max_range {self.max_range}")
        if self.steps < 1 or self.lines < 1:
            raise ValueError("the sensor has no steps or no lines")
        return self

    @classmethod
    def from_mapping(cls, data: dict[str, Any], source: str = "sensor") -> SensorModel:
        """Build from a mapping (YAML, JSON); a bad value raises :class:`ConfigError`."""
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            key = ".".join(str(p) for p in err["loc"]) or "(top level)"
            raise ConfigError(f"{source}: {key}: {err['msg']}") from None

    # --- derived -----------------------------------------------------------------------------
    @property
    def steps(self) -> int:
        """Steps per line (1081 for 270° at 0.25°)."""
        return round(self.fov_deg / self.step_deg) + 1

    @property
    def lines(self) -> int:
        """Lines per cloud (120 for a half turn at 10 rpm and 40 lines/s)."""
        return round(self.turn_fraction * 60.0 / self.rotation_rpm * self.lines_per_second)

    @property
    def n_beams(self) -> int:
        return self.lines * self.steps

    def step_angles(self) -> FloatArray:
        """Angle α of each step from the mount's up axis (radians)."""
        out: FloatArray = np.deg2rad(-0.5 * self.fov_deg + self.step_deg * np.arange(self.steps))
        return out

    def unblocked_steps(self) -> NDArray[np.bool_]:
        """(steps,) True where the beam leaves the mount (outside the shadow at both fan ends)."""
        limit = np.deg2rad(0.5 * self.fov_deg - self.mount_shadow_deg) + 1e-9
        out: NDArray[np.bool_] = np.abs(self.step_angles()) <= limit
        return out

    def line_azimuths(self) -> FloatArray:
        """(lines, steps) azimuth of each beam's scan plane (radians), turning during a line."""
        line_period = 1.0 / self.lines_per_second
        omega = np.deg2rad(self.rotation_rpm * 6.0)  # rad/s: rpm · 360° / 60 s
        t = np.arange(self.lines)[:, None] * line_period + np.zeros((1, self.steps))
        if self.continuous_rotation:
            # The mirror turns once per line period; step j comes j·step/360° of a period later.
            t = t + np.arange(self.steps)[None, :] * (self.step_deg / 360.0) * line_period
        out: FloatArray = np.deg2rad(self.start_azimuth_deg) + omega * t
        return out

    def beam_frames(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per beam (``line * steps + step``), in the mount frame: the unit direction, the unit
        tangent of the scan line (direction of growing α) and the scan plane's normal."""
        alpha = np.broadcast_to(self.step_angles()[None, :], (self.lines, self.steps)).reshape(-1)
        phi = self.line_azimuths().reshape(-1)
        h = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
        up = np.array([0.0, 0.0, 1.0])
        sa, ca = np.sin(alpha)[:, None], np.cos(alpha)[:, None]
        direction = sa * h + ca * up
        tangent = ca * h - sa * up
        normal = np.cross(direction, tangent)
        return direction, tangent, normal

    def footprint(self) -> tuple[FloatArray, FloatArray]:
        """Sub-ray offsets ``(k, 2)`` (along tangent, along normal; radians) and their weights."""
        n = self.footprint_ring
        if n == 0 or self.beam_divergence_deg == 0.0:
            return np.zeros((1, 2)), np.ones(1)
        half = 0.5 * np.deg2rad(self.beam_divergence_deg)
        ang = 2.0 * np.pi * np.arange(n) / n
        offsets = np.vstack([np.zeros((1, 2)), half * np.stack([np.cos(ang), np.sin(ang)], axis=1)])
        w = self.footprint_center_weight
        weights = np.concatenate([[w], np.full(n, (1.0 - w) / n)])
        return offsets, weights

    def intensity_curve(self, d: FloatArray) -> FloatArray:
        """Device intensity of a white diffuse target at normal incidence at range ``d``."""
        out: FloatArray = self.intensity_a / np.maximum(d, 1e-3) ** 2 + self.intensity_b
        return out

    def range_sigma(self, d: FloatArray) -> FloatArray:
        span = max(self.max_range - self.range_noise_near_limit, 1e-9)
        f = np.clip((d - self.range_noise_near_limit) / span, 0.0, 1.0)
        return self.range_noise_sigma + f * (self.range_noise_sigma_far - self.range_noise_sigma)


@dataclass(frozen=True, slots=True)
class Returns:
    """Raw returns of traced sub-rays, before the sensor turns them into echoes.

    ``surface`` is the rectangle hit, ``kind`` the provisional truth class (see
    :class:`~.truth.TruthClass`), ``object_id`` the mirror or pane on the path, ``point`` the true
    3D position where the light was scattered, ``signal`` the intensity the return alone would
    have (device units, before saturation and noise).
    """

    beam: IntArray
    path: FloatArray
    signal: FloatArray
    kind: NDArray[np.uint8]
    object_id: NDArray[np.int32]
    point: FloatArray
    surface: NDArray[np.int32]


@dataclass(frozen=True, slots=True)
class Echoes:
    """The echoes the device reports, sorted by beam then range; ``source`` indexes the
    :class:`Returns` entry whose position won each echo."""

    beam: IntArray
    echo: NDArray[np.uint8]
    range: FloatArray
    true_range: FloatArray
    intensity: NDArray[np.float32]
    source: IntArray


def _pool(new: NDArray[np.bool_], signal: FloatArray) -> tuple[FloatArray, IntArray]:
    """Summed signal of each run (``new`` marks run starts) and the index of its strongest
    member; ties go to the earlier one."""
    cluster = np.cumsum(new) - 1
    starts = np.flatnonzero(new)
    total: FloatArray = np.add.reduceat(signal, starts)
    strongest: IntArray = np.lexsort((-signal, cluster))[starts]
    return total, strongest


def merge_returns(ret: Returns, separation: float) -> tuple[NDArray[np.int64], FloatArray]:
    """The echoes the returns of each pulse form: per echo, the return that gives it its range
    and truth (the strongest member), and the summed signal of its members.

    The sub-rays of a pulse that reach one rectangle along one kind of path see a continuous
    surface: their light comes back as one (stretched) pulse however far apart their ranges
    are at grazing incidence; the footprint's few samples must not split it into echoes.
    Returns of different surfaces merge when closer along the pulse than ``separation``
    (single linkage); a gap wider than that is a new echo.
    """
    o1 = np.lexsort((ret.path, ret.object_id, ret.kind, ret.surface, ret.beam))
    keys = np.stack([ret.beam[o1], ret.surface[o1], ret.kind[o1], ret.object_id[o1]], axis=1)
    new = np.ones(o1.size, bool)
    new[1:] = (keys[1:] != keys[:-1]).any(axis=1)
    g_signal, top = _pool(new, ret.signal[o1])
    g_src = o1[top]
    o2 = np.lexsort((ret.path[g_src], ret.beam[g_src]))
    src, signal = g_src[o2], g_signal[o2]
    beam, path = ret.beam[src], ret.path[src]
    new = np.ones(src.size, bool)
    new[1:] = (beam[1:] != beam[:-1]) | (np.diff(path) > separation)
    total, top = _pool(new, signal)
    winner: NDArray[np.int64] = src[top]
    return winner, total


def form_echoes(ret: Returns, sensor: SensorModel, rng: np.random.Generator) -> Echoes:
    """Merge, detect, perturb and count the returns of each pulse (vectorised over all returns)."""
    if ret.beam.size == 0:
        e, f = np.zeros(0, np.int64), np.zeros(0, np.float64)
        return Echoes(e, e.astype(np.uint8), f, f, f.astype(np.float32), e)
    winner, total = merge_returns(ret, sensor.echo_separation)
    keep = total >= sensor.detection_threshold
    cl_beam, win, total = ret.beam[winner[keep]], winner[keep], total[keep]
    true_range: FloatArray = ret.path[win]
    noisy = true_range + rng.standard_normal(true_range.size) * sensor.range_sigma(true_range)
    measured: FloatArray = np.round(noisy / sensor.range_resolution) * sensor.range_resolution
    gain = 1.0 + sensor.intensity_noise * rng.standard_normal(total.size)
    inten = np.clip(np.round(total * np.maximum(gain, 0.0)), 0.0, sensor.intensity_max)
    inside = (measured >= sensor.min_range) & (measured <= sensor.max_range)
    cl_beam, win, true_range = cl_beam[inside], win[inside], true_range[inside]
    measured, inten = measured[inside], inten[inside]
    # Noise can swap two echoes only when they are within a few σ, i.e. never at the default
    # separation; re-sorting keeps "echo number follows range" true for any parameters.
    o3 = np.lexsort((measured, cl_beam))
    cl_beam, win, true_range, measured, inten = (
        cl_beam[o3],
        win[o3],
        true_range[o3],
        measured[o3],
        inten[o3],
    )
    rank = rank_within(cl_beam)
    first = rank < sensor.max_echoes
    return Echoes(
        beam=cl_beam[first],
        echo=(rank[first] + 1).astype(np.uint8),
        range=measured[first],
        true_range=true_range[first],
        intensity=inten[first].astype(np.float32),
        source=win[first],
    )


def rank_within(sorted_keys: IntArray) -> IntArray:
    """0-based position of each element within its run of equal keys (keys sorted)."""
    n = sorted_keys.size
    if n == 0:
        return np.zeros(0, np.int64)
    start = np.ones(n, bool)
    start[1:] = sorted_keys[1:] != sorted_keys[:-1]
    idx = np.arange(n)
    run_start = np.maximum.accumulate(np.where(start, idx, 0))
    return idx - run_start
