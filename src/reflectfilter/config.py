"""One typed configuration for the whole pre-filter, with the authors' effective defaults.

Every parameter of the paper lives here, with the authors' reference values unless a
comment says why it differs. The
sensor-dependent ones sit in :class:`SensorProfile`; the rest follow the stages of
Algorithm 1. YAML in and out:

>>> cfg = Config()
>>> cfg.objects.n_object
50
>>> Config.from_yaml_text(cfg.to_yaml()) == cfg
True
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Any, Self

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from reflectfilter.errors import ConfigError


class _Section(BaseModel):
    # NaN passes no comparison and inf every upper bound it is not checked against: a
    # non-finite parameter is reported as such, not as out of range (or not at all).
    model_config = ConfigDict(
        extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False
    )


class SensorProfile(_Section):
    """What the filter needs to know about the scanner (defaults: rotating Hokuyo UTM-30LX-EW)."""

    name: str = "hokuyo-utm30lx-ew"
    #: Angle between neighbouring beams along a scan line / between lines (coarsest), degrees.
    #: The rotating Hokuyo: 0.25° along the line, 1.5° between lines (120 lines per half turn).
    angular_step_deg: float = Field(0.25, gt=0, le=10)
    line_step_deg: float = Field(1.5, gt=0, le=20)
    max_echoes: int = Field(3, ge=1, le=8)
    #: Intensity scale of the device (Hokuyo: 0..65535, Hesai: 0..255).
    intensity_max: float = Field(65535.0, gt=0)
    #: Whether the intensity is a range-compensated reflectivity (Hesai), so that intensities
    #: at different ranges compare; a raw echo amplitude falls with range (Hokuyo).
    intensity_calibrated: bool = False
    #: A raw amplitude falls with range as a / d² + b for a white diffuse target at normal
    #: incidence (d in metres; the Hokuyo's curve in the authors' code). Unused when the
    #: intensity is calibrated.
    intensity_a: float = Field(5270.0, ge=0)
    intensity_b: float = Field(2020.0, ge=0)

    @property
    def beam_step(self) -> float:
        """The coarsest angle between neighbouring beams, radians: how far apart the scanner
        samples a surface, per metre of range."""
        return float(np.deg2rad(max(self.line_step_deg, self.angular_step_deg)))


class RangeFilterConfig(_Section):
    """distanceThresFilter: keep ranges in [d_min, d_max]."""

    d_min: float = Field(0.3, ge=0)
    d_max: float = Field(30.0, gt=0)

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.d_min >= self.d_max:
            raise ValueError("d_min must be below d_max")
        return self


class BoxFilterConfig(_Section):
    """boxFilter: drop points inside the robot's footprint (sensor frame, metres)."""

    enabled: bool = True
    min_xyz: tuple[float, float, float] = (-0.1, -0.1, -0.1)
    max_xyz: tuple[float, float, float] = (0.1, 0.1, 0.1)

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if any(lo > hi for lo, hi in zip(self.min_xyz, self.max_xyz, strict=True)):
            raise ValueError("min_xyz must not exceed max_xyz")
        return self


class OutlierConfig(_Section):
    """outlierFilter: a point needs ``n_inlier`` neighbours within a radius.

    With ``adaptive`` the radius grows with range so that it spans
    ``adaptive_spacings`` beam spacings of the profile's coarsest angular step:
    r(d) = max(radius, adaptive_spacings · d · line_step). A fixed radius is density-blind
    : with 120 lines per half turn a surface ~3.5 m away has too few neighbours in
    0.1 m and would vanish whole.
    """

    #: 15, not the reference 20, for the first pass: surfaces near the detection limit
    #: (a floor behind glass at grazing incidence) return every other beam; at 20, 1 % of the
    #: points behind the `paper-glass` doors were dropped, at 15, 0.1–0.4 %.
    n_inlier: int = Field(15, ge=0, le=1000)
    radius: float = Field(0.1, gt=0, le=10)
    adaptive: bool = True
    #: 3 measured on the simulated scenes: with 2, 1.1 % of the real points of `clutter` and
    #: 18 % of the points behind the `paper-glass` doors were dropped; with 3, < 0.1 %.
    adaptive_spacings: float = Field(3.0, gt=0, le=20)


class ReflectionConfig(_Section):
    """identifyReflections: echoes of one pulse further apart than this mark a reflection."""

    echo_distance: float = Field(0.05, gt=0)


class ObjectConfig(_Section):
    """identifyObjects: plane RANSAC on the surface candidates, corners by PCA."""

    #: 50, not the reference 100: at 120 lines per half turn the paper's own 24 × 21 cm glass
    #: patch at 2 m holds only ~90 points (86 in the simulated `paper-glass`).
    n_object: int = Field(50, ge=3)
    ransac_distance: float = Field(0.1, gt=0)
    ransac_iterations: int = Field(100, ge=1, le=100000)
    cluster_tolerance: float = Field(0.05, gt=0)
    #: Two candidates join a cluster within this many beam spacings at their range (or
    #: ``cluster_tolerance``, the larger): 2.5 bridges one missing scan line, which a mirror
    #: shows where it reflects the beam back to the robot or onto a floor at grazing angle.
    cluster_spacings: float = Field(2.5, ge=0)
    #: After RANSAC the plane is refitted on the candidates within this distance of it.
    refine_distance: float = Field(0.03, gt=0)
    #: Clusters whose smaller PCA extent is below this are lines (edges), not panes.
    min_extent: float = Field(0.1, ge=0)
    max_objects: int = Field(16, ge=1)
    #: Beyond the paper: grow the rectangle over the plane crossings of the rays to points lying
    #: more than ``grow_depth`` behind it, connected to the surface candidates. A mirror's
    #: single-echo phantoms and a pane's see-through area then belong to the object too.
    grow: bool = True
    grow_depth: float = Field(0.1, gt=0)
    grow_limit: float = Field(2.0, ge=0)
    #: Explained phantoms join across gaps of this many beam spacings: a mirror image has
    #: holes where the reflected beam finds nothing it can detect (a floor at grazing angle).
    grow_spacings: float = Field(4.0, ge=0)
    #: Beyond the paper: after the objects found by their surface echoes, look for mirrors
    #: without any (a clean mirror a few metres from a scanner whose raw intensity falls
    #: with range) in the room's walls, by the points seen behind them
    #: (:mod:`reflectfilter.prefilter.echoless_mirrors`).
    echoless_mirrors: bool = True


class CleanConfig(_Section):
    """cleanScanTuple: plane and vision-cone thresholds."""

    plane_distance: float = Field(0.05, gt=0)
    #: 0.02, not the reference 0.05: rectangles are already widened by half a beam spacing
    #: (the expected distance from the outermost hit to the edge), so the margin only covers
    #: range noise; at 0.05 the cone took in the wall just behind a mirror leaning on it
    #: (mirrored precision 0.94–0.95 on `paper-mirror`, 0.97–0.98 at 0.02).
    vision_cone_margin: float = Field(0.02, ge=0)
    #: A point is behind the object only beyond this distance from its plane (the reference
    #: uses ``plane_distance``, 0.05): the wall a mirror leans on lies up to 6–8 cm behind its
    #: plane at the edges (on `paper-mirror` seeds 3–6 mirrored precision was 0.949–0.966
    #: at 0.05); a phantom is as far behind the plane as its real surface is in front of it,
    #: and 10 cm in front of a mirror there is rarely a surface but the floor it stands on.
    behind_distance: float = Field(0.1, gt=0)

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        # A point within the plane band is on the surface; one beyond behind_distance is
        # behind it. The two must not overlap, or a point would be both.
        if self.plane_distance >= self.behind_distance:
            raise ValueError("plane_distance must be below behind_distance")
        return self


class VoteMode(StrEnum):
    MAJORITY = "majority"
    WEIGHTED = "weighted"


class CheckConfig(_Section):
    """analyzeObjectType: the three checks and their vote (how each is read: see
    :mod:`reflectfilter.prefilter.checks`)."""

    intensity_factor_threshold: float = Field(0.55, gt=0)
    #: The weighted vote reads a raw sensor's mean intensity factor by what the object's own
    #: echo is (``checks.surface_echo_reading``): above this, mirror; below, glass.
    #: ``false``: Eq. 2's reading in the weighted vote too.
    echo_reading: bool = True
    echo_factor_threshold: float = Field(1.0, gt=0)
    icp_max_translation: float = Field(0.6, gt=0)
    #: Read but unused in the authors' code; here it is applied (radians → degrees: 10°).
    icp_max_rotation_deg: float = Field(10.0, gt=0, le=180)
    icp_max_correspondence: float = Field(0.5, gt=0)
    #: 30: a mirror's registration converges in under 15 iterations on every simulated and
    #: real scene here; one that has not after 30 is no mirror (and each costs 3–12 ms).
    icp_max_iterations: int = Field(30, ge=1)
    #: At most this many reflected points (on the target's voxel grid) go into the ICP.
    icp_max_points: int = Field(1000, ge=10)
    icp_min_points: int = Field(10, ge=3)
    #: A reflected point is explained by the room when a valid point lies this close after ICP.
    icp_inlier_distance: float = Field(0.1, gt=0)
    #: A mirror vote needs this share of the reflected points explained: ICP that finds no
    #: correspondences stays at the identity, which must not pass for a mirror.
    icp_min_fitness: float = Field(0.5, ge=0, le=1)
    #: Beyond the paper: a mirror's plane is re-measured from ICP ∘ reflection (the phantoms
    #: registered onto the room) within these limits of the fitted one: a small pane's fit
    #: tilts by a degree or two, 10–20 cm of back-projection error 3 m behind it.
    refine_plane: bool = True
    refine_max_angle_deg: float = Field(5.0, ge=0)
    refine_max_offset: float = Field(0.1, ge=0)
    #: Where the fitted plane leaves the reflection geometry undecided or voting glass, it is
    #: run on the plane the reflected points measure (``type_cues.registered_plane``) within
    #: this angle of the fitted one: dev's small mirrors are fitted up to 7° off their echoes.
    cue_registered_plane: bool = True
    cue_plane_max_angle_deg: float = Field(8.0, ge=0, le=45)
    #: ... but not where more than this share is contradicted on the fitted plane: dev
    #: mirrors fitted up to 7° off showed at most 0.66, half the glass objects above 0.7.
    cue_plane_contradicted: float = Field(0.7, gt=0, le=1)
    #: ... and only for an object whose smaller side is at most this (m): echoes spread wider
    #: tilt by less (2 cm of noise over 2 m: 0.6°; a glass front, a full-height partition).
    cue_plane_max_extent: float = Field(2.0, gt=0)
    #: Before that, the plane of the wall it stands against (``cue_geometry.wall_plane``),
    #: from this angle off the fitted one (below 0.5° the image moves < 10 cm 5 m behind).
    cue_wall_plane: bool = True
    cue_wall_min_angle_deg: float = Field(0.5, ge=0, le=45)
    #: Then once more, point-to-plane, with the phantoms whose reflection lands on the room.
    refine_on_surfaces: bool = True
    #: Steps of the point-to-plane registrations that measure a mirror's plane from its
    #: image (the one above and ``cue_registered_plane``'s): turned by a plane fitted 3° off,
    #: the image lies up to 0.5 m off the room 5 m behind, which correspondences within 0.2 m
    #: close in more steps than ``icp_max_iterations`` (dev, a QT64 mirror 2.7° off: 31–60).
    plane_icp_iterations: int = Field(60, ge=1)
    #: Voxel size of the ICP target (the valid points), for speed.
    icp_target_voxel: float = Field(0.05, gt=0)
    similar: float = Field(0.2, gt=0, le=1)
    vary: float = Field(0.4, gt=0, le=1)
    min_points: int = Field(10, ge=1)
    #: ``weighted`` (measured better than the paper's majority: see the README): each check
    #: counts with its margin times its weight (below). Both intensity checks sit near their
    #: thresholds in the paper's own table (38 % and 51 % about a 0.4 threshold) and point
    #: the wrong way on a mirror that reflects evenly lit walls; what the points behind the
    #: plane show when reflected back onto the room is the physical proof.
    vote: VoteMode = VoteMode.WEIGHTED
    #: At 0 the registration runs only on an object typed mirror (it measures the plane).
    icp_weight: float = Field(0.0, ge=0)
    #: The two physical tests of the points behind the plane (see
    #: :mod:`reflectfilter.prefilter.type_cues`): at most this many of them, taken evenly.
    cue_max_points: int = Field(3000, ge=10)
    #: A reflected point lands within max(land_distance, land_spacings · beam spacing at its
    #: range) of a valid point; its direction is looked at within ``sight_spacings`` beam
    #: spacings (``sight_neighbours`` returns); a hidden place misses by ``miss_factor`` × it.
    land_distance: float = Field(0.1, gt=0)
    land_spacings: float = Field(1.0, ge=0)
    sight_spacings: float = Field(1.0, gt=0)
    sight_neighbours: int = Field(16, ge=1, le=64)
    miss_factor: float = Field(2.0, ge=1)
    #: Places along the ray from the plane to a hidden reflected point at which it is asked
    #: whether it crossed a surface the sensor saw.
    crossing_samples: int = Field(12, ge=1, le=64)
    #: A landing point at most this bright against its source (ranges taken out) is as dim
    #: as only a glass reflection makes it: R² ≤ 0.35² = 0.12 for glass, ≥ 0.8² = 0.64 for a
    #: mirror; 0.28 is their geometric mean.
    dim_ratio: float = Field(0.28, gt=0)
    #: ... its source carried to the phantom's incidence (``cue_geometry.at_phantom_incidence``).
    brightness_incidence: bool = True
    #: Fewer landing or contradicted (with a source, for the brightness): abstains (50: ±7 %).
    cue_min_points: int = Field(50, ge=1)
    #: Reflection geometry: more than this share of the decided points contradicted → glass,
    #: else mirror. Dev split, 20 scenes a family: mirrors 0–0.06, glass mostly above 0.18.
    contradicted_threshold: float = Field(0.12, gt=0, lt=1)
    #: Reflection brightness: more than this share of the landing points dim → glass (then
    #: the image the geometry found is a pane's, no mirror vote: ``dim_image_is_glass``);
    #: fewer is no evidence (real points behind glass are bright too). Dev mirrors 0-99,
    #: calibrated, sources carried to the phantom's incidence: at most 0.29.
    dim_threshold: float = Field(0.4, gt=0, lt=1)
    dim_image_is_glass: bool = True
    brightness_raw: bool = True  #: a raw amplitude too, carried as a reflectivity is
    #: Raw sensors: landing points' median below a mirror's least R² → glass (``checks.py``).
    transmission_ratio: float = Field(0.64, ge=0, lt=1)
    transmission_floor: float = Field(0.42, ge=0, lt=1)
    #: The weight of each check in the weighted vote. Fitted on the dev split, 50 scenes of
    #: every family with a reflector together (a grid over 0–4 per weight, the share of
    #: scenes typed right, each family counting alike; `benchmarks.object_types --json`
    #: rows): the geometry and brightness tests carry the vote; the paper's point-to-point
    #: ICP check adds nothing there (it slides along walls behind a mirror and registers the
    #: phantoms of tinted glass), so it weighs 0 but is still run and reported (and measures
    #: a mirror's plane). The intensity variation votes glass on most objects of either type
    #: (a Hokuyo) or the opposite of the truth (a calibrated sensor): half a vote. The
    #: majority vote counts the paper's three checks only.
    intensity_factor_weight: float = Field(0.5, ge=0)
    variation_weight: float = Field(0.5, ge=0)
    geometry_weight: float = Field(2.0, ge=0)
    brightness_weight: float = Field(3.0, ge=0)


class PostFilterConfig(_Section):
    """The Post-Filter: the objects of many pre-filtered scans fused into one each.

    Detections of different scans are associated when their planes agree within
    ``associate_angle_deg`` and ``associate_offset`` and their rectangles lie within
    ``associate_gap`` of each other. The fused extent is grown on a grid of ``cell`` on the
    fused plane over the cells that rays pass through (points more than ``grow_depth`` behind
    the plane), up to cells where an opaque surface lies on the plane (wall, frame).
    """

    associate_angle_deg: float = Field(10.0, ge=0, le=90)
    associate_offset: float = Field(0.15, ge=0)
    #: Generous: a pane is seen in separate spots of perpendicular incidence (one per pose);
    #: the grid growth, not this gap, decides where one pane ends and the next begins.
    associate_gap: float = Field(1.0, ge=0)
    #: A fused object needs detections in at least this many scans (1 keeps single sightings).
    min_observations: int = Field(2, ge=1)
    grow: bool = True
    cell: float = Field(0.04, gt=0, le=1)
    grow_limit: float = Field(2.5, ge=0)
    grow_depth: float = Field(0.1, gt=0)
    #: A cell is opaque when single echoes on the plane make up this share of its opaque
    #: echoes and crossing rays. Simulated corridor (3 seeds): 0.2 and 0.3 cover the doors
    #: alike (≥ 94.5 %), real points labelled glass surface (the mullion) 0.01–0.02 % at 0.2,
    #: 0.03–0.06 % at 0.3; at 0.5 the mullion no longer parts the two doors. 3DRef: the same.
    blocked_fraction: float = Field(0.2, gt=0, le=1)
    #: A ray through a mirror-typed plane counts only if its point, reflected back, lands
    #: this close to a surface of the fused map (it is a phantom, not an opening).
    explain_distance: float = Field(0.1, gt=0)
    #: Trigger: an object is passed when the sensor is behind its plane, farther than
    #: ``view_range`` from it, or ``pass_distance`` farther than at its closest approach.
    view_range: float = Field(15.0, gt=0)
    pass_distance: float = Field(1.0, gt=0)
    #: Online: at most this many scans are held; a scan is given out earlier once no open
    #: object concerns it and the sensor has moved ``release_distance`` from where it was taken.
    max_history: int = Field(50, ge=1)
    release_distance: float = Field(2.0, ge=0)


class BehindConfig(_Section):
    """Beyond the paper: a decision per point behind each detected plane on its own evidence
    (:mod:`reflectfilter.prefilter.decision`): real glass both transmits and reflects, so
    phantoms of the room and real surfaces outside lie behind one pane. Off: every point
    behind a plane takes the object's type (the paper)."""

    per_point: bool = True
    #: A point reflected across the plane *lands* on the room when a valid point lies within
    #: max(land_distance, land_spacings · beam spacing at the reflected point's range): the
    #: room is sampled at one beam spacing, so its nearest sample can be that far away.
    land_distance: float = Field(0.1, gt=0)
    land_spacings: float = Field(1.0, ge=0)
    #: Line of sight: the valid returns within ``sight_spacings`` beam spacings of the
    #: reflected point's direction say whether the sensor saw through its place (free space:
    #: no surface can have been there) or only up to a surface in front of it (occluded).
    sight_spacings: float = Field(1.0, gt=0)
    sight_neighbours: int = Field(16, ge=1, le=64)
    #: A reflected point hidden behind the room's surface in its direction is evidence of a
    #: real surface only if it misses the room by more than this many landing tolerances.
    #: 3DRef: the hidden phantoms miss by a median 0.25 m (the real points hidden: 12 m);
    #: recall of the phantoms 0.855 at 1, 0.897 at 2, 0.900 at 3; real points kept 0.826,
    #: 0.796, 0.790.
    miss_factor: float = Field(2.0, ge=1)
    #: Calibrated intensities only: a phantom is the reflection of a room surface and cannot
    #: be brighter than it (behind a mirror: than it seen at the phantom's incidence, where
    #: that is squarer); brighter than ``brighter_factor`` × its source is evidence of a
    #: real surface.
    brighter_factor: float = Field(1.0, gt=0)
    #: Behind glass (any sensor): a point that lands but is brighter than this times its
    #: source, range taken out, is real. A phantom via glass returns R² of its source (it
    #: reflects off the pane out and back); R ≤ 0.35 even for coated glass, so R² ≤ 0.12,
    #: and the margin (× 3) covers the other incidence at which the phantom's source is
    #: seen. What passes through glass keeps (1 − R)² ≥ 0.42 of its own brightness.
    glass_brighter_factor: float = Field(0.35, gt=0)
    #: The growth of a pane over its phantoms is repeated until it stops (at most this often).
    grow_passes: int = Field(16, ge=1)
    #: Look for further panes on the plane of each found one (a glass front of several panes
    #: between pillars): where rays cross the plane outside the found rectangles.
    coplanar_panes: bool = True
    #: Calibrated intensities only: a single echo on the plane brighter than this many times
    #: the pane's own echoes is an opaque part of the front (frame, mullion), not the pane.
    #: 4: glass returns a few per cent, diffuse paint or metal tens of per cent; on 3DRef any
    #: factor from 2 to 6 kept 80–90 % of the frames off the glass and 93–97 % of the glass on.
    opaque_factor: float = Field(4.0, ge=0)
    #: The evidence is summed as log-odds of a phantom (phantom +, real −). Geometry: a
    #: landing is weaker evidence than seen free space or a hidden place, for a surface that
    #: continues through the pane perpendicular to it reflects onto itself (a floor, a
    #: corridor's walls: every point behind lands). Measured on 3DRef with the fitted glass
    #: plane: 65 % of the phantoms land and 20 % of the real points (ratio ≈ 3, ln 3 ≈ 1.1);
    #: 7 % of the phantoms and 75 % of the real points are seen free or hidden (≈ 1/10,
    #: ln 10 ≈ 2.3).
    weight_lands: float = Field(1.1, ge=0)
    weight_real: float = Field(2.3, ge=0)
    #: The pulse's other echo behind the plane (one pane splits a pulse into a reflected and
    #: a transmitted part) and a phantom brighter than its source (calibrated intensities).
    weight_pulse: float = Field(1.0, ge=0)
    weight_intensity: float = Field(2.0, ge=0)
    #: Behind glass, on a sensor that reports at least ``alone_min_echoes`` echoes of a
    #: pulse, nearest first: an echo with no other echo of its pulse behind the plane is the
    #: transmitted part, real. A pane sends (1 − R)² of the pulse on, ≥ 3.4 × the R² of its
    #: reflected part for R ≤ 0.35, so the pulse of a phantom also returns what lies behind
    #: (the pane's echo, the transmitted and the reflected part: 3 echoes). Weight: the
    #: log-odds ln(0.96 / 0.27) of being alone, real against phantom, among the points that
    #: land behind the glass planes of the Hokuyo on the dev split. A dual-return sensor
    #: (strongest and last) drops the transmitted part when the pane's echo is the strongest
    #: (3DRef: 84 % of the phantoms have no other return behind the front): not used there.
    weight_alone: float = Field(1.3, ge=0)
    #: Behind glass, on a raw sensor: a point brighter than this, its range taken out by the
    #: white-target curve, is brighter than a reflection by glass can make it (R² ≤ 0.1225
    #: for R ≤ 0.35; × 1.1 for the intensity noise, 3 σ of 3 %). Dev split, Hokuyo: no
    #: phantom behind a glass plane is (the brightest 0.099 of 20 824), 59 % of the real
    #: points taken for phantoms are. Its weight outweighs the landing and the pulse cues
    #: together (1.1 + 1.0).
    glass_phantom_max: float = Field(0.135, ge=0)
    weight_too_bright: float = Field(4.0, ge=0)
    alone_min_echoes: int = Field(3, ge=2)
    #: A glass object with at least this share of its own echoes behind the plane of
    #: another glass object, seen through its rectangle, is a surface seen through that
    #: pane (the wall beyond a tinted partition, with the partition's phantoms behind it)
    #: and is merged into it. Above 1: never. One half: most of what it is was seen through.
    seen_through_share: float = Field(0.5, ge=0)
    #: The prior: the log-odds of the share of phantoms among the points behind the same
    #: plane that have geometric evidence, kept within [prior_clip, 1 − prior_clip]. It
    #: decides the points without evidence and, behind a mirror, tips the weak ones (share
    #: ≈ 1: a phantom seen "free" at a grazing table top stays a phantom). Behind glass it
    #: decides only the points without evidence: a landing that continues the room's
    #: surface through the pane is no evidence there (``continue_*``).
    weight_prior: float = Field(1.0, ge=0)
    prior_clip: float = Field(0.02, gt=0, lt=0.5)
    #: Behind glass: a point that lies on the room's surface where its reflection lands,
    #: continued through the pane, is as well a real surface as a phantom (a corridor's walls,
    #: floor and ceiling perpendicular to the pane reflect onto themselves), so its landing is
    #: no evidence. The surface's normal is fitted to the valid points within
    #: ``continue_tolerances`` landing tolerances of the reflected point (at least
    #: ``continue_min_points``); the point continues it when it lies within the landing
    #: tolerance of its plane, or the normal is within ``continue_angle_deg`` of the pane's
    #: plane (a normal fitted to noisy samples is a few degrees off).
    continue_surfaces: bool = True
    continue_tolerances: float = Field(3.0, gt=0)
    continue_min_points: int = Field(6, ge=3)
    continue_angle_deg: float = Field(8.0, ge=0, lt=90)
    #: Where no plane fits (an edge or corner of the room): places between the reflected
    #: point and the pane at which the room must go on.
    continue_samples: int = Field(4, ge=1, le=16)
    #: On a continuing surface a phantom and the real continuation lie in the same place; a
    #: landing there stays evidence of a phantom when the point is at most this bright
    #: against its source, ranges taken out: R² of the most reflective glass (R ≤ 0.35). The
    #: continuation keeps (1 − R)² of its own brightness.
    continue_dim_ratio: float = Field(0.12, ge=0)
    #: The prior behind glass from the geometric evidence alone, without the dim landings on
    #: continuing surfaces. Off: those count too (on 3DRef they are the floor's phantoms
    #: that show the front reflects, and 60 % of its phantoms image places the sensor did
    #: not see, which the prior decides: phantom recall 0.38 on, 0.90 off).
    prior_geometry_only: bool = False
    #: Behind glass a point without evidence takes the prior only where the decided points'
    #: share of phantoms lies within this of 0 or 1; else it is unresolved (0.5: always).
    guess_share: float = Field(0.5, ge=0, le=0.5)


class Config(_Section):
    """The whole pre-filter configuration."""

    seed: int = Field(0, ge=0)
    sensor: SensorProfile = SensorProfile()
    range_filter: RangeFilterConfig = RangeFilterConfig()
    box_filter: BoxFilterConfig = BoxFilterConfig()
    outlier: OutlierConfig = OutlierConfig()
    reflections: ReflectionConfig = ReflectionConfig()
    #: The second pass, on the surface candidates only (Algorithm 1, line 8). Tighter (2 beam
    #: spacings) so that the thin strips of double echoes along furniture edges drop out.
    surface_outlier: OutlierConfig = OutlierConfig(n_inlier=20, adaptive_spacings=2.0)
    objects: ObjectConfig = ObjectConfig()
    checks: CheckConfig = CheckConfig()
    clean: CleanConfig = CleanConfig()
    behind: BehindConfig = BehindConfig()
    postfilter: PostFilterConfig = PostFilterConfig()

    @classmethod
    def from_dict(cls, data: Any, source: str = "config") -> Config:
        """Validate a mapping; errors name the parameter and what is allowed."""
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(
                f"{source}: expected a mapping of sections, got {type(data).__name__}"
            )
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(p) for p in err["loc"]) or "config"
            raise ConfigError(f"{source}: parameter '{where}': {err['msg']}") from None

    @classmethod
    def from_yaml_text(cls, text: str, source: str = "config") -> Config:
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{source}: not valid YAML ({str(exc).splitlines()[0]})") from None
        return cls.from_dict(data, source)

    @classmethod
    def load(cls, path: str | Path) -> Config:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read config ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(
                f"{p}: config is not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                f"{exc.start})"
            ) from None
        return cls.from_yaml_text(text, str(p))

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)

    def updated(self, **sections: dict[str, Any]) -> Config:
        """A copy with some fields of some sections replaced, validated."""
        data = self.model_dump(mode="json")
        for name, values in sections.items():
            data[name] = {**data[name], **values} if isinstance(data[name], dict) else values
        return Config.from_dict(data)
