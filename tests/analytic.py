"""Analytic multi-echo scans: a box room with a plane mirror or a glass pane, by hand.

Every echo is computed here from the geometry (ray–plane intersections and the law of
reflection), not by the simulator, so its label and the place of its real surface are known
exactly. The scanner samples the Hokuyo's grid: 0.25° along a line (elevation), 1.5° between
lines (azimuth), ranges rounded to millimetres, raw intensities from the white-paper curve
I(d) = 5270 / d² + 2020 scaled by reflectivity and the cosine of incidence (Lambert).

- Mirror: a beam that hits it returns a weak first echo on its plane (dust) and a second
  echo along the incoming ray at the whole path length: the phantom, which is the real hit
  point reflected across the mirror plane. The phantom is as bright as its source.
- Glass: a beam returns a weak first echo from the pane only near perpendicular incidence
  (a few per cent of the beams through it); every beam through it goes on to the surface
  behind, which returns the transmitted part, (1 − R)² of its own intensity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reflectfilter import Label, Pose, ScanTuple

F64 = NDArray[np.float64]

STEP_DEG, LINE_DEG = 0.25, 1.5  # along a line, between lines
DETECTION = 100.0  # device units; weaker echoes are not reported
#: Box room (metres) and the reflectivity of its faces: -x, +x, -y, +y, floor, ceiling.
ROOM_LO, ROOM_HI = np.array([-2.0, -2.0, 0.0]), np.array([2.5, 2.0, 2.4])
ROOM_RHO = np.array([0.7, 0.6, 0.5, 0.8, 0.3, 0.9])
PANE_R = 0.077  # a pane's two surfaces at normal incidence (n ≈ 1.5)


@dataclass(frozen=True)
class Rect:
    """A rectangle: centre, two orthogonal unit axes in its plane and half sizes."""

    centre: F64
    u: F64
    v: F64
    half_u: float
    half_v: float

    @property
    def normal(self) -> F64:
        n: F64 = np.cross(self.u, self.v)
        return n / np.linalg.norm(n)

    def hit(self, origin: F64, dirs: F64) -> tuple[F64, NDArray[np.bool_]]:
        """Distance along each ray to the rectangle's plane and whether it hits inside."""
        n = self.normal
        den = dirs @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((self.centre - origin) @ n) / den
        p = origin + dirs * np.where(np.isfinite(t), t, 0.0)[:, None] - self.centre
        inside = (np.abs(p @ self.u) <= self.half_u) & (np.abs(p @ self.v) <= self.half_v)
        return t, inside & np.isfinite(t) & (t > 0)

    def reflect(self, points: F64) -> F64:
        n = self.normal
        out: F64 = points - 2.0 * ((points - self.centre) @ n)[:, None] * n
        return out

    def corners(self) -> F64:
        """The four corners, in order around the rectangle."""
        signs = ((-1, -1), (1, -1), (1, 1), (-1, 1))
        out: F64 = self.centre + np.array(
            [s * self.half_u * self.u + t * self.half_v * self.v for s, t in signs]
        )
        return out


def wall_grid(x: float, half: float = 1.0, step: float = 0.02) -> F64:
    """Points of a wall x = ``x``, a square |y|, |z| <= ``half`` sampled every ``step``."""
    g = np.arange(-half, half + 1e-9, step)
    yy, zz = np.meshgrid(g, g)
    out: F64 = np.c_[np.full(yy.size, x), yy.ravel(), zz.ravel()]
    return out


def room_hit(origin: F64, dirs: F64) -> tuple[F64, F64]:
    """Distance from ``origin`` (inside the room) along each ray to the wall it meets, and
    that wall's Lambert intensity factor ρ·cos θ."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dirs < 0, (ROOM_LO - origin) / dirs, (ROOM_HI - origin) / dirs)
    t = np.where(dirs == 0, np.inf, t)
    axis = np.argmin(t, axis=1)
    rows = np.arange(dirs.shape[0])
    face = 2 * axis + (dirs[rows, axis] > 0)
    return t[rows, axis], ROOM_RHO[face] * np.abs(dirs[rows, axis])


def curve(d: F64) -> F64:
    out: F64 = 5270.0 / np.maximum(d, 1e-3) ** 2 + 2020.0
    return out


def yaw_pose(position: tuple[float, float, float], yaw_deg: float) -> Pose:
    h = np.deg2rad(yaw_deg) / 2.0
    return Pose(np.asarray(position, float), np.array([np.cos(h), 0.0, 0.0, np.sin(h)]))


def grid(az_deg: tuple[float, float], el_deg: tuple[float, float]) -> tuple[F64, NDArray[np.int64]]:
    """Unit directions in the sensor frame on the Hokuyo grid and their beam ids
    (line · steps + step; a line is one azimuth)."""
    az = np.deg2rad(np.arange(az_deg[0], az_deg[1] + 1e-9, LINE_DEG))
    el = np.deg2rad(np.arange(el_deg[0], el_deg[1] + 1e-9, STEP_DEG))
    a, e = np.meshgrid(az, el, indexing="ij")
    dirs = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3)
    return dirs, np.arange(dirs.shape[0], dtype=np.int64)


@dataclass(frozen=True)
class AnalyticScan:
    """A scan with its truth per point: the label it should get and its real surface."""

    scan: ScanTuple
    label: NDArray[np.uint8]  #: the expected label
    true_xyz: F64  #: where the measured surface really is (the input point but for phantoms)
    through: NDArray[np.bool_]  #: measured through the object (behind its plane)
    rect: Rect  #: the mirror or the pane, in the frame of the points


def _noise(rng: np.random.Generator, n: int) -> F64:
    out: F64 = rng.normal(1.0, 0.03, n)
    return out


def _assemble(
    pose: Pose,
    dirs: F64,
    beam: NDArray[np.int64],
    echoes: list[tuple[NDArray[np.bool_], F64, F64, int, F64]],
    rect: Rect,
) -> AnalyticScan:
    """Points from per-beam echoes ``(has, range, intensity, label, true point)``, world frame.

    Ranges are rounded to mm; echoes below the detection threshold are dropped; the echo
    number counts the reported echoes of a beam, nearest first.
    """
    origin = pose.translation
    xyz, inten, ranges, beams, label, truth = [], [], [], [], [], []
    for has, rng_m, inten_i, lab, true_p in echoes:
        idx = np.flatnonzero(has & (inten_i >= DETECTION))
        r = np.round(rng_m[idx], 3)
        p = origin + dirs[idx] * r[:, None]
        xyz.append(p)
        inten.append(np.minimum(np.round(inten_i[idx]), 65535.0))
        ranges.append(r)
        beams.append(beam[idx])
        label.append(np.full(idx.size, lab, np.uint8))
        # A phantom's real surface is given; every other point is where it was measured.
        truth.append(p if lab != Label.MIRRORED else true_p[idx])
    b = np.concatenate(beams)
    order = np.lexsort((np.concatenate(ranges), b))  # beam by beam, nearest echo first
    b = b[order]
    first = np.r_[True, b[1:] != b[:-1]]
    start = np.maximum.accumulate(np.where(first, np.arange(b.size), 0))
    echo = np.arange(b.size) - start + 1
    lab_all = np.concatenate(label)[order]
    scan = ScanTuple.from_arrays(
        np.concatenate(xyz)[order],
        intensity=np.concatenate(inten)[order],
        echo=echo,
        beam=b,
        viewpoint=pose,
    )
    return AnalyticScan(
        scan,
        lab_all,
        np.concatenate(truth)[order],
        np.isin(lab_all, [Label.MIRRORED, Label.BEHIND_GLASS]),
        rect,
    )


def mirror_scene(
    pose: Pose | None = None,
    seed: int = 0,
    mirror: Rect | None = None,
    el_deg: tuple[float, float] = (-30.0, 90.0),
) -> AnalyticScan:
    """A mirror 1 cm in front of the room's +x wall (default 60 × 80 cm), seen from ``pose``
    by a sensor whose lines span the elevations ``el_deg``."""
    pose = pose or yaw_pose((0.3, -0.2, 0.8), 15.0)
    rng = np.random.default_rng(seed)
    dirs_s, beam = grid((-180.0, 178.5), el_deg)
    dirs = dirs_s @ pose.rotation_matrix().T
    o = pose.translation
    mirror = mirror or Rect(
        np.array([ROOM_HI[0] - 0.01, 0.1, 1.0]),
        np.array([0.0, 1.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.3,
        0.4,
    )
    n = dirs.shape[0]
    wall_t, wall_f = room_hit(o, dirs)
    tm, on = mirror.hit(o, dirs)
    on &= tm < wall_t
    # Direct: the room where the beam misses the mirror.
    direct = (~on, wall_t, wall_f * curve(wall_t) * _noise(rng, n), Label.VALID, np.zeros((n, 3)))
    # Dust on the mirror: weak, near the detection threshold.
    dust = (on, tm, rng.uniform(150.0, 450.0, n), Label.MIRROR_SURFACE, np.zeros((n, 3)))
    # The reflected beam goes on to the room; the sensor measures the whole path.
    hit_m = o + dirs * np.where(on, tm, 0.0)[:, None]
    refl = dirs - 2.0 * (dirs @ mirror.normal)[:, None] * mirror.normal
    s = np.zeros(n)
    f = np.zeros(n)
    s[on], f[on] = room_hit(hit_m[on], refl[on])
    true_p = hit_m + refl * s[:, None]
    path = tm + s
    phantom = (on, path, f * curve(path) * _noise(rng, n), Label.MIRRORED, true_p)
    return _assemble(pose, dirs, beam, [direct, dust, phantom], mirror)


def pane_scene(
    pose: Pose | None = None,
    seed: int = 0,
    lobe_deg: float = 4.0,
    reflectance: float = 0.0,
    mullion: float = 0.0,
    partition: bool = False,
) -> AnalyticScan:
    """A free-standing 1.2 × 1.5 m glass pane 1 m before the room's +x wall, seen from
    ``pose``; the pane returns an echo of its own within ``lobe_deg`` of its normal.

    With a ``mullion`` (its width, metres) an opaque vertical bar of reflectivity 0.6 runs
    through the middle of the pane, in its plane: a beam that meets it returns one diffuse
    echo there and goes no further (a real surface, labelled valid).

    With ``partition`` the pane is set in an opaque wall of reflectivity 0.6 across the whole
    room in its plane (an office partition with a window): a beam that meets the wall
    beside the pane returns one diffuse echo there and goes no further, so the room beyond
    is seen only through the pane.

    With a ``reflectance`` (tinted or coated glass) the part of each beam the pane reflects
    also comes back from the room in front of it: a phantom behind the pane, ``reflectance``
    times as bright as its source, besides the transmitted echo (two echoes closer than
    0.1 m would merge in the device: those beams keep only the transmitted one).
    """
    pose = pose or yaw_pose((0.0, 0.1, 0.9), -10.0)
    rng = np.random.default_rng(seed)
    dirs_s, beam = grid((-180.0, 178.5), (-30.0, 90.0))
    dirs = dirs_s @ pose.rotation_matrix().T
    o = pose.translation
    pane = Rect(
        np.array([ROOM_HI[0] - 1.0, 0.0, 1.05]),
        np.array([0.0, 1.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.6,
        0.75,
    )
    n = dirs.shape[0]
    wall_t, wall_f = room_hit(o, dirs)
    tp, through = pane.hit(o, dirs)
    through &= tp < wall_t
    cos_in = np.abs(dirs @ pane.normal)
    bar = Rect(pane.centre, pane.u, pane.v, 0.5 * mullion, pane.half_v)
    on_bar = bar.hit(o, dirs)[1] & through if mullion > 0 else np.zeros(n, np.bool_)
    through &= ~on_bar
    if partition:
        across = Rect(np.array([pane.centre[0], 0.0, 1.2]), pane.u, pane.v, 2.0, 1.2)
        t_wall, in_wall = across.hit(o, dirs)
        on_bar |= in_wall & (t_wall < wall_t) & ~through
    seen = through & (cos_in >= np.cos(np.deg2rad(lobe_deg)))
    loss = np.where(through, (1.0 - PANE_R) ** 2, 1.0)
    zeros = np.zeros((n, 3))
    glass = (seen, tp, rng.uniform(150.0, 600.0, n), Label.GLASS_SURFACE, zeros)
    direct = (
        ~through & ~on_bar,
        wall_t,
        wall_f * curve(wall_t) * _noise(rng, n),
        Label.VALID,
        zeros,
    )
    frame = (on_bar, tp, 0.6 * cos_in * curve(tp) * _noise(rng, n), Label.VALID, zeros)
    behind = (
        through,
        wall_t,
        loss * wall_f * curve(wall_t) * _noise(rng, n),
        Label.BEHIND_GLASS,
        zeros,
    )
    echoes = [glass, direct, behind, frame]
    if reflectance > 0.0:
        hit_p = o + dirs * np.where(through, tp, 0.0)[:, None]
        refl = dirs - 2.0 * (dirs @ pane.normal)[:, None] * pane.normal
        s = np.zeros(n)
        f = np.zeros(n)
        s[through], f[through] = room_hit(hit_p[through], refl[through])
        path = tp + s
        apart = through & (np.abs(path - wall_t) > 0.1)
        i_ph = reflectance * f * curve(path) * _noise(rng, n)
        echoes.append((apart, path, i_ph, Label.MIRRORED, hit_p + refl * s[:, None]))
    return _assemble(pose, dirs, beam, echoes, pane)
