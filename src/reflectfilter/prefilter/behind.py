"""Beyond the paper: the evidence, point by point, of what lies behind a detected plane.

The paper gives every point behind an object its object's type: all phantoms behind a mirror,
all real behind glass. Real glass both transmits and reflects, so behind one pane lie phantoms
of the room (the reflected part of the pulse) and real surfaces outside (the transmitted part).
Each point behind the plane is decided here on its own evidence:

- **geometry**: the point reflected back across the plane, ``q``, *lands* on the room when a
  valid point lies near it (the phantom's source is there). Its place is *seen free* when the
  sensor measured returns in the direction of ``q`` farther than ``q`` (no surface can have
  been there), *hidden* when all returns in that direction lie in front of it (the sensor
  cannot have seen a surface there, directly or by recognising it); neither without returns.
  Behind a mirror, hidden decides a point only if its ray could have passed beside it
  (:mod:`~reflectfilter.prefilter.opaque`), elsewhere it counts in the prior only: the
  mirror sees past what stands before the sensor, and what another mirror images.
- **behind glass** the geometry is that of the type test
  (:func:`reflectfilter.prefilter.type_cues.reflect_and_look`): the point is *contradicted*
  (real) when the sensor saw through ``q`` or the ray from the plane to ``q`` crosses a
  surface the sensor saw (a reflected ray cannot have passed there). A landing is evidence
  of a phantom only where the point does not *continue* the surface it lands on
  (:func:`~reflectfilter.prefilter.continuation.continues_surface`): the walls, floor and
  ceiling of a corridor perpendicular to the pane reflect onto themselves, so every real
  point on them behind the pane lands, and a phantom of them would lie exactly where the
  real surface does. There only brightness tells them: a phantom is at most R² ≤
  ``continue_dim_ratio`` of its source (ranges, and for raw amplitudes the incidence, taken
  out): that dim, it keeps its landing. The continuation keeps (1 − R)² ≥ 0.42 of its own:
  a calibrated one brighter than ``CONTINUE_BRIGHT_RATIO`` × its source carried to its own
  incidence is real, where the pane's continuing landings are not largely dim (3DRef's
  front phantoms reach 0.7–0.9 of the return matched as their source; between the two
  bounds, no evidence). Failure cases: a dark real
  surface behind the pane that continues a bright one is taken for a phantom; the matched
  source is not the true one (another return in that direction); a phantom of a surface
  tilted by less than ``continue_angle_deg`` from perpendicular is taken for its
  continuation; a continuing surface not sampled between ``q`` and the pane (hidden, one
  line of samples) is not recognised and its landing counts.
- **ground**: the ground outside a glass front at the floor's height continues the floor
  through the pane; its pulses tell it (:mod:`reflectfilter.prefilter.ground`).
- **pulse**: one pane splits a pulse into a reflected and a transmitted part, so an echo
  whose pulse has another echo behind the plane that is real (the transmitted part) is the
  reflected part; one whose other echo is a phantom is the transmitted part as likely as the
  pane transmits (a mirror's two echoes behind it are both phantoms). An echo of the pane
  itself in the pulse says only that the pulse met the pane (3DRef: such points are
  phantoms as often as the others). On a sensor that reports a pulse's nearest echoes, an
  echo alone behind a glass plane is the transmitted part
  (:func:`~reflectfilter.prefilter.pulse_cues.transmitted_evidence`).
- **intensity**: a phantom is its source seen via the pane, out and back: R² of the
  source's brightness measured directly, ranges taken out (a calibrated reflectivity as it
  is, a raw amplitude by the sensor's curve). Behind glass (R ≤ 0.35) a landing point as
  bright as ``glass_brighter_factor`` × its source is real; behind a mirror (R² ≈ 0.8) only
  a calibrated one brighter than its source is, the source carried to the incidence at which
  the phantom's beam meets it where that is squarer
  (:func:`~reflectfilter.prefilter.pulse_cues.source_at_phantom_incidence`).
  On a raw sensor a point behind glass brighter than R² of a white target is real whatever
  its source
  (:func:`~reflectfilter.prefilter.pulse_cues.brighter_than_glass_reflects`). Fails
  where the return matched as the source is not the true one (another surface in the same
  direction) or where the two are seen at very different incidences; a dark real surface
  behind glass that mirrors onto a bright one stays a phantom.
- **prior**: the share of phantoms among the points behind the same plane that have
  geometric evidence (the object's type when none has). It decides the points without
  evidence (behind glass only within ``guess_share`` of 0 or 1, else they are unresolved:
  they are no sample of the decided); behind a mirror (and glass without the type test's
  view of the room) it also tips weak evidence, e.g. a phantom seen "free" at a grazing
  table top stays a phantom.
  Behind glass with the type test's geometry it decides those points only: a point is a
  phantom there on its own evidence (a pane that lets most through still shows the
  phantoms that land, 3DRef: a fifth of the points behind its front), and adds to those
  whose only evidence is a real partner in their pulse (an edge behind splits one too).

The evidence is summed as log-odds of a phantom (weights in :class:`BehindConfig`); a
positive sum is a phantom.

>>> import numpy as np
>>> from reflectfilter.spatial.geometry import Plane
>>> from reflectfilter.prefilter.room import IcpTarget
>>> plane = Plane(np.array([-1.0, 0, 0]), 5.0)  # x = 5, the sensor at the origin in front
>>> wall = np.array([[0.0, y, z] for y in np.arange(-1, 1, 0.05) for z in (-0.05, 0, 0.05)])
>>> room = np.vstack([wall + [2.0, 0, 0], wall - [1.0, 0, 0]])  # walls at x = 2 and x = -1
>>> behind = np.array([[8.0, 0.0, 0.0], [12.0, 0.0, 0.0]])  # reflected: x = 2 and x = -2
>>> sight = SightLines(room, np.ones(len(room), np.float32), np.zeros(3), SensorProfile())
>>> d = decide_behind(plane, np.zeros(3), behind, np.ones(2, np.float32), np.arange(2),
...                   IcpTarget(room, 0.01), sight, BehindConfig(), SensorProfile(),
...                   ObjectType.MIRROR)
>>> d.phantom.tolist(), d.geometry.tolist()  # on the wall at 2; hidden behind the one at -1
([True, False], [1, -1])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import BehindConfig, CheckConfig, SensorProfile
from reflectfilter.labels import ObjectType
from reflectfilter.prefilter.evidence_cache import PointEvidence
from reflectfilter.prefilter.glass_evidence import (
    glass_point_geometry,
    ground_of,
    landing_tolerance,
)
from reflectfilter.prefilter.pulse_cues import (
    NONE,
    PHANTOM,
    REAL,
    brighter_limit,
    brighter_than_glass_reflects,
    pulse_evidence,
    range_free,
    source_at_phantom_incidence,
    transmitted_evidence,
)
from reflectfilter.prefilter.room import IcpTarget
from reflectfilter.prefilter.type_cues import RoomSight, Walls
from reflectfilter.spatial.geometry import FloatArray, Plane
from reflectfilter.spatial.sight import DirectionGrid

#: The share of a pane's continuing landings as dim as a reflection above which a brighter one
#: is no evidence of the continuation: a real continuation is dim only on the dark objects on
#: it (dev split, QT64 partitions: 2-12 %); the 3DRef front's continuing landings, mostly
#: phantoms, a third to a half.
CONTINUE_DIM_SHARE = 0.25


@nb.njit(cache=True, nogil=True)
def _unit_rays(
    xyz: FloatArray, intensity: NDArray[np.float32], origin: FloatArray, select: NDArray[np.bool_]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Directions, ranges and intensities of the selected points at a distance from
    ``origin``; rounded as ``rays / np.linalg.norm(rays)``. Ranges and intensities end
    with one NaN more: a neighbour not found (the index past the last direction) reads it."""
    n = xyz.shape[0]
    directions = np.empty((n, 3))
    ranges = np.empty(n + 1)
    selected = np.empty(n + 1)
    m = 0
    for i in range(n):
        if not select[i]:
            continue
        x, y, z = xyz[i, 0] - origin[0], xyz[i, 1] - origin[1], xyz[i, 2] - origin[2]
        r = np.sqrt(x * x + y * y + z * z)
        if not r > 0:
            continue
        ranges[m] = r
        selected[m] = np.float64(intensity[i])
        directions[m, 0], directions[m, 1], directions[m, 2] = x / r, y / r, z / r
        m += 1
    ranges[m] = np.nan
    selected[m] = np.nan
    return directions[:m], ranges[: m + 1], selected[: m + 1]


class SightLines:
    """The measured returns of one scan by direction from the sensor.

    Every return in a direction attests that the beam travelled straight up to the range of
    the return or up to the first surface on its way that reflected it: in front of a plane,
    every return behind the plane in that direction attests free space up to the plane.
    """

    def __init__(
        self,
        xyz: FloatArray,
        intensity: NDArray[np.float32],
        origin: FloatArray,
        sensor: SensorProfile,
        select: NDArray[np.bool_] | None = None,
    ) -> None:
        """The returns ``xyz`` (those of ``select`` only, if given) seen from ``origin``."""
        xyz = np.ascontiguousarray(xyz, np.float64)
        if select is None:
            select = np.ones(xyz.shape[0], np.bool_)
        intensity = np.ascontiguousarray(intensity, np.float32)
        rays = _unit_rays(xyz, intensity, origin, select)
        self.directions: FloatArray = rays[0]
        # One NaN past the end: a neighbour not found (index len(directions)) reads NaN.
        self._ranges: FloatArray = rays[1]
        self._intensity: FloatArray = rays[2]
        self.origin = origin
        self.step = sensor.beam_step
        #: The directions on a grid per search radius, built on first use: every plane of
        #: the scan asks the same returns.
        self._grids: dict[float, DirectionGrid] = {}

    def look(
        self, points: FloatArray, spacings: float, k: int
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per point: its range, and the ranges and intensities ``(n, k)`` of up to ``k``
        returns within ``spacings`` beam spacings of its direction (NaN where none)."""
        rays = points - self.origin
        rng = np.linalg.norm(rays, axis=1)
        n = points.shape[0]
        if not (self.directions.shape[0] and n):
            return rng, np.full((n, k), np.nan), np.full((n, k), np.nan)
        dirs = rays / np.maximum(rng, 1e-12)[:, None]
        # Chord of a small angle ≈ the angle.
        radius = spacings * self.step
        grid = self._grids.get(radius)
        if grid is None:
            grid = self._grids[radius] = DirectionGrid(self.directions, radius)
        idx, _ = grid.look(dirs, self._ranges[:-1], k)
        return rng, self._ranges[idx], self._intensity[idx]


@dataclass(frozen=True, slots=True)
class BehindDecision:
    """The per-point decision over the points behind one plane, and its evidence."""

    phantom: NDArray[np.bool_]  #: reflected (a phantom) rather than a real surface behind
    score: FloatArray  #: the weighted sum of the evidence (phantom > 0)
    landing_distance: FloatArray  #: from the reflected point to the nearest valid point
    geometry: NDArray[np.int8]  #: +1 lands on the room, −1 seen free or hidden, 0 neither
    pulse: NDArray[np.int8]  #: +1 / −1 from the other echoes of its pulse behind the plane
    intensity: NDArray[np.int8]  #: −1 brighter than the surface it would mirror
    #: Share of phantoms among the points with geometric evidence (0.5 when none has); its
    #: log-odds is the prior of every point behind the plane (behind glass: of those with
    #: evidence by geometry alone, not by brightness on a continuing surface).
    phantom_share: float
    #: −1 behind glass: the only echo of its pulse behind the plane, the transmitted part
    transmitted: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, np.int8))
    #: −1 behind glass: the ground the floor continues through the pane, the last echo of
    #: its pulse (:mod:`reflectfilter.prefilter.ground`)
    ground: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, np.int8))
    #: Behind glass: no evidence of its own and a prior too near even to decide it
    #: (``BehindConfig.guess_share``): neither phantom nor real
    unresolved: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, np.bool_))

    @property
    def n_phantom(self) -> int:
        return int(self.phantom.sum())


def _type_sign(kind: ObjectType) -> float:
    return {ObjectType.MIRROR: 1.0, ObjectType.GLASS: -1.0}.get(kind, 0.0)


def decide_behind(
    plane: Plane,
    origin: FloatArray,
    xyz: FloatArray,
    intensity: NDArray[np.float32],
    pulse: NDArray[np.int64],
    target: IcpTarget,
    sight: SightLines,
    cfg: BehindConfig,
    sensor: SensorProfile,
    kind: ObjectType,
    room: RoomSight | None = None,
    checks: CheckConfig | None = None,
    alone: NDArray[np.bool_] | None = None,
    beside: NDArray[np.bool_] | None = None,
    walls: Walls | None = None,
    last: NDArray[np.bool_] | None = None,
) -> BehindDecision:
    """Decide, for each point ``xyz`` behind ``plane``, phantom or real surface.

    ``pulse``: the pulse id of each point (an echo of the pane itself in the same pulse
    carries no evidence either way, see the module text);
    ``target``: the valid points (the room); ``sight``: the scan's returns by direction;
    ``kind``: the object's type, the prior when no point has geometric evidence;
    ``room`` and ``checks``: the valid returns by direction and the type test's settings;
    given, the geometry behind glass is the type test's (see the module text);
    ``alone``: per point, whether no other echo of its pulse lies behind the plane (of all
    the scan's echoes), given only for a sensor that reports the nearest echoes of a pulse
    (:func:`transmitted_evidence`); ``beside``: per point, whether it is the room seen beside
    a mirror, inside the wall it stands against (:func:`walls.beside_on_its_wall`): real;
    ``walls``: the room's largest planes, asked behind glass where the room gives no evidence;
    ``last``: per point, whether it is the last echo of a pulse that met the plane, its
    only echo behind it (:func:`~reflectfilter.prefilter.pulse_cues.last_after_nearer`),
    for the ground seen through glass (:mod:`reflectfilter.prefilter.ground`).
    """
    glass_test = kind is ObjectType.GLASS and room is not None and checks is not None
    args = (target, sight, cfg, sensor, kind, glass_test, room, checks, walls)
    evidence = point_evidence(plane, origin, xyz, intensity, *args)
    ground = None
    if glass_test:
        assert room is not None
        ground = ground_of(xyz, room.origin, evidence.lands, evidence.floor, last, cfg, sensor)
    return decide_from_evidence(evidence, pulse, cfg, kind, alone, beside, ground)


def point_evidence(
    plane: Plane,
    origin: FloatArray,
    xyz: FloatArray,
    intensity: NDArray[np.float32],
    target: IcpTarget,
    sight: SightLines,
    cfg: BehindConfig,
    sensor: SensorProfile,
    kind: ObjectType,
    glass_test: bool,
    room: RoomSight | None = None,
    checks: CheckConfig | None = None,
    walls: Walls | None = None,
) -> PointEvidence:
    """Each point's own evidence for :func:`decide_behind` (its arguments; ``glass_test``:
    glass with ``room`` and ``checks`` given): geometry, landing, brightness. The rest of the
    decision depends on the set of points (:func:`decide_from_evidence`)."""
    n = xyz.shape[0]
    if n == 0:
        e_b, e_i, e_f = np.zeros(0, np.bool_), np.zeros(0, np.int8), np.zeros(0)
        e_n = np.zeros((0, 3))
        return PointEvidence(
            e_f, e_b, e_i, e_b, e_i, e_b, glass_test, e_b, e_b, e_n, e_b, e_b, e_b, e_b
        )
    q = plane.reflect(xyz)
    rng = np.linalg.norm(q - sight.origin, axis=1)  # as ``sight.look`` measures it
    tol = landing_tolerance(rng, cfg, sensor)
    # Only distances up to the near-miss bound are read below.
    bound = cfg.miss_factor * tol
    if glass_test:
        assert room is not None and checks is not None
        # The type test asks the same reflected points up to its own bound: one question.
        own = checks.miss_factor * np.maximum(
            checks.land_distance, checks.land_spacings * rng * sensor.beam_step
        )
        bound = np.maximum(bound, own)
    landing = target.nearest_distance(q, bound) if target.n_points else np.full(n, np.inf)
    lands = landing <= tol
    geometry = np.zeros(n, np.int8)
    by_brightness = np.zeros(n, np.bool_)
    e_b = np.zeros(n, np.bool_)
    floor = (e_b, e_b, np.zeros((n, 3)), e_b, e_b)  # the ground's inputs: behind glass only
    transmits = hidden_only = e_b
    if glass_test:
        assert room is not None and checks is not None
        geometry, lands, by_brightness, floor, transmits = glass_point_geometry(
            plane, xyz, intensity, target, room, cfg, checks, sensor, landing, walls
        )
        # The returns in a reflected point's direction are read only by the intensity cue,
        # which only a landing point can have: most points behind glass do not land.
        ask = np.flatnonzero(lands)
        _, nbr_r, nbr_i = sight.look(q[ask], cfg.sight_spacings, cfg.sight_neighbours)
    else:
        ask = np.arange(n)
        _, nbr_r, nbr_i = sight.look(q, cfg.sight_spacings, cfg.sight_neighbours)
        found = np.isfinite(nbr_r)
        nearest = np.where(found, nbr_r, np.inf).min(axis=1)
        farthest = np.where(found, nbr_r, -np.inf).max(axis=1)
        seen: NDArray[np.bool_] = np.isfinite(nearest)
        free = seen & (rng < nearest - tol)
        # A near miss is no evidence of a real surface: the room may be sampled sparser than
        # one beam spacing there (a floor at grazing incidence), and the plane is known to a
        # degree.
        near_miss = landing <= cfg.miss_factor * tol
        hidden = seen & (rng > farthest + cfg.miss_factor * tol) & ~near_miss
        geometry[lands] = PHANTOM
        # Seen free beats landing: a valid point may lie near the place the sensor saw
        # through (beside an edge), but nothing stood where the beam passed.
        geometry[free | (hidden & ~lands)] = REAL
        hidden_only = hidden & ~lands & ~free

    intensity_cue = np.zeros(n, np.int8)
    limit = brighter_limit(kind, cfg, sensor)
    if limit is not None and ask.size:
        # The source: the return in the reflected point's direction nearest to it in range.
        rows = np.arange(ask.size)
        gap = np.abs(np.nan_to_num(nbr_r, nan=np.inf) - rng[ask, None])
        best = np.argmin(gap, axis=1)
        src_gap = gap[rows, best]
        src_i = nbr_i[rows, best]
        known = lands[ask] & (src_gap <= tol[ask]) & np.isfinite(src_i)
        own = range_free(intensity[ask], np.linalg.norm(xyz[ask] - origin, axis=1), sensor)
        source = range_free(src_i, nbr_r[rows, best], sensor)
        if kind is ObjectType.MIRROR:
            # Glass's limit leaves room for the incidence (R² ≤ 0.12 against 0.35); a
            # mirror's phantom returns R² ≥ 0.64 of its source, so there the incidence at
            # which the phantom's beam meets the source must be taken out.
            k = np.flatnonzero(known)
            source[k] = source_at_phantom_incidence(
                plane, origin, q[ask[k]], source[k], tol[ask[k]], target.points, cfg
            )
        brighter = known & (own > limit * np.nan_to_num(source, nan=np.inf))
        intensity_cue[ask[brighter]] = REAL
    too_bright = brighter_than_glass_reflects(intensity, xyz, origin, kind, cfg, sensor)
    intensity_cue[too_bright] = REAL
    return PointEvidence(
        landing,
        lands,
        geometry,
        by_brightness,
        intensity_cue,
        too_bright,
        glass_test,
        *floor,
        transmits,
        hidden_only,
    )


def decide_from_evidence(
    ev: PointEvidence,
    pulse: NDArray[np.int64],
    cfg: BehindConfig,
    kind: ObjectType,
    alone: NDArray[np.bool_] | None = None,
    beside: NDArray[np.bool_] | None = None,
    ground: NDArray[np.int8] | None = None,
    through: NDArray[np.bool_] | None = None,
) -> BehindDecision:
    """The decision of :func:`decide_behind` from the points' own evidence ``ev`` and what
    depends on the set: the pulse partners among the points, the prior, the weights, and
    the ``ground``'s cue (:func:`~reflectfilter.prefilter.glass_evidence.ground_of`).
    ``through``: behind a mirror, whose ray met the mirror (:mod:`~reflectfilter.prefilter.
    opaque`): a place hidden from the sensor does not decide the point, only the prior."""
    n = ev.geometry.shape[0]
    if n == 0:
        empty_i = np.zeros(0, np.int8)
        return BehindDecision(
            np.zeros(0, np.bool_), np.zeros(0), np.zeros(0), empty_i, empty_i, empty_i, 0.5
        )
    landing, geometry, by_brightness = ev.landing, ev.geometry, ev.by_brightness
    intensity_cue, too_bright, glass_test = ev.intensity, ev.too_bright, ev.glass_test
    if glass_test and ev.bright.any():
        # A surface continued through the pane is there as a whole or not: seen through, its
        # points keep (1 − R)² of their own brightness, and only a dark object on it is as
        # dim as a reflection (R² of the source). Where more than ``CONTINUE_DIM_SHARE`` of
        # the pane's continuing landings are that dim, what continues is largely the
        # phantoms of the room's surface (the real world behind lies elsewhere: 3DRef's
        # front, half of whose floor phantoms are dim), and a brighter one is as likely a
        # phantom of a mismatched source (a quarter of those are brighter than 0.35 of it).
        dim = np.count_nonzero(ev.dim & ev.continues)
        if dim <= CONTINUE_DIM_SHARE * np.count_nonzero(ev.continues):
            intensity_cue = intensity_cue.copy()
            intensity_cue[ev.bright] = REAL
    if beside is not None and not glass_test:
        # Inside the room, not beyond the wall the mirror stands against: no image, so
        # no evidence of what the mirror's image is either (decided real below).
        geometry = geometry.copy()
        geometry[beside] = NONE
    own = geometry
    if through is not None and not glass_test:
        # Behind an opaque mirror the sensor's blocked view of the reflected place does not
        # decide a point: the mirror sees it past what stands before the sensor, or via
        # another mirror. It still counts in the plane's share (the prior): behind an object
        # typed mirror that is none (an opening, a pane), most places are hidden.
        own = geometry.copy()
        own[through & ev.hidden] = NONE
    pulse_cue = pulse_evidence(pulse, own)
    if ground is None:
        ground = np.zeros(n, np.int8)

    transmitted = transmitted_evidence(kind, alone, n)
    decided = geometry != NONE
    # The share counts a landing too bright for a reflection as real: behind glass whose
    # walls continue through it every real point lands (they reflect onto themselves);
    # and a landing that is its pulse's transmitted part.
    consistent = (geometry == PHANTOM) & (intensity_cue != REAL) & (transmitted != REAL)
    share = float(np.mean(consistent[decided])) if decided.any() else 0.5
    # The prior from geometry alone (``prior_geometry_only``): a dark continuation of a
    # bright surface behind clear glass must not make the rest of its points phantoms.
    if cfg.prior_geometry_only:
        decided &= ~by_brightness
    prior_share = float(np.mean(consistent[decided])) if decided.any() else 0.5
    if decided.any():
        # Log-odds of a phantom behind this pane, from the share of its decided points
        # (kept off 0 and 1: a few points must not make it certain).
        p = min(max(prior_share, cfg.prior_clip), 1.0 - cfg.prior_clip)
        prior = float(np.log(p / (1.0 - p)))
    else:
        prior = _type_sign(kind)
    # The partner is a phantom: this echo is the transmitted part as likely as the pane
    # transmits (the share of real points among those decided behind it; ~0 for a mirror).
    pulse_weight = np.where(pulse_cue < 0, 1.0 - share, 1.0) * cfg.weight_pulse
    geometry_weight = np.where(own > 0, cfg.weight_lands, cfg.weight_real)
    evidence = (
        geometry_weight * own
        + pulse_weight * pulse_cue
        + cfg.weight_intensity * intensity_cue
        + cfg.weight_alone * transmitted
        + cfg.weight_real * ground
        - cfg.weight_too_bright * too_bright
    ).astype(np.float64)
    unresolved = np.zeros(n, np.bool_)
    if glass_test:
        # Behind glass the prior decides only the points without evidence: a pane that lets
        # most through still shows the phantoms that land on the room (a glass front, 3DRef:
        # a fifth of the points behind it).
        score = np.where(evidence != 0, evidence, cfg.weight_prior * prior)
        # And only where the decided points nearly all agree. Those without evidence are no
        # sample of the decided: a surface continued through the pane, or a place the sensor
        # did not see, holds the real points and phantoms the evidence could not tell, so a
        # share near one half says nothing of them (an even share flipped from 0.47 to 0.51
        # made 1,600 real points behind a tinted partition phantoms at once). Fails for a
        # pane of nearly all phantoms whose real points all lack evidence (taken for
        # phantoms), and loses the phantoms without evidence of a pane in between.
        guess = min(prior_share, 1.0 - prior_share) <= cfg.guess_share
        unresolved = (evidence == 0) & (not guess) & bool(decided.any())
        # A real partner makes an echo the reflected part only if the pane split the pulse,
        # not a footprint straddling an edge behind it: as likely as the pane reflects, the
        # prior (a phantom partner is weighed by the share above). Fails for a phantom known
        # by its pulse alone behind a pane of few phantoms: taken for real.
        only_pulse = (geometry == NONE) & (intensity_cue == NONE) & (transmitted == NONE)
        only_pulse &= ground == NONE
        only_pulse &= (pulse_cue > 0) & ~too_bright
        score[only_pulse] += cfg.weight_prior * prior
    else:
        score = evidence + cfg.weight_prior * prior
    phantom = score > 0
    if prior == 0.0:
        phantom |= (score == 0) & (kind is ObjectType.MIRROR)
    if beside is not None:
        phantom &= ~beside
    phantom &= ~unresolved
    return BehindDecision(
        phantom,
        score,
        landing,
        own,
        pulse_cue,
        intensity_cue,
        share,
        transmitted,
        ground,
        unresolved,
    )
