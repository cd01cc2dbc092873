"""Sensor profiles: the parameters that depend on the scanner, by name; and the
configuration a command runs with.

A profile is a partial configuration applied over the defaults; the user's YAML
can still override any of its values. :func:`load_config` lives here, not in
:mod:`reflectfilter.config`: it puts the two together (defaults, then a profile, then the
user's file), and this module already stands on ``config`` while ``config`` knows nothing of
profiles, so neither has to import the other both ways.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError
from reflectfilter.scan import ScanTuple


@dataclass(frozen=True, slots=True)
class Profile:
    description: str
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)


#: Hesai Pandar QT64 (measured on the 3DRef frames): 64 rings over 104.8° (-52.7° to
#: +52.1°; 1.46° apart at the horizon, 2.3° at the edges, 1.66° on average), 0.6° azimuth
#: steps (the median gap between first returns of a ring: 0.6001°), dual return (strongest
#: and last), reflectivity 0..255 (range-compensated: the phantoms behind a glass front are
#: 0.1 × as bright as the room surfaces they mirror at any range).
_QT64_LINE_DEG = 1.66
_QT64_AZIMUTH_DEG = 0.6

#: The neighbour counts of the outlier filters scale with the beam cells a neighbourhood of
#: k beam spacings holds, π k² · line_step / azimuth_step: the Hokuyo's ratio is 6, the QT64's
#: 2.77, so a QT64 neighbourhood holds 0.46 × as many points and the default counts (15 in 3,
#: 20 in 2 spacings) become 7 and 9. With the default counts, 29 % of the phantoms and 20 % of
#: the real points behind the 3DRef glass front were dropped and 59 % of the glass's own
#: echoes (of pulses with a far echo) were no surface candidates; with 7 and 9: 6.5 %, 5.8 %
#: and 16 % (ordinary points dropped: 1.7 % and 0.3 %).
_QT64_CELL_RATIO = (_QT64_LINE_DEG / _QT64_AZIMUTH_DEG) / (1.5 / 0.25)


def _scaled(count: int) -> int:
    return max(1, round(count * _QT64_CELL_RATIO))


PROFILES: dict[str, Profile] = {
    "hokuyo-utm30lx-ew": Profile(
        "rotating Hokuyo UTM-30LX-EW, 3 echoes, 0.25° steps, 120 lines per half turn (default)"
    ),
    "hesai-qt64": Profile(
        "Hesai Pandar QT64, dual return (strongest + last), 64 rings over 104°, 0.6° azimuth "
        "steps, reflectivity 0..255 (the 3DRef data)",
        {
            "sensor": {
                "name": "hesai-qt64",
                "angular_step_deg": _QT64_AZIMUTH_DEG,
                "line_step_deg": _QT64_LINE_DEG,
                "max_echoes": 2,
                "intensity_max": 255.0,
                "intensity_calibrated": True,
            },
            # The QT64 measures to 60 m (its datasheet; 20 m at 10 % reflectivity): the
            # paper's 30 m cut is the Hokuyo's range, and would drop all that a glass front
            # lets through beyond 30 m (outside buildings, trees).
            "range_filter": {"d_max": 60.0},
            "outlier": {"n_inlier": _scaled(15)},
            "surface_outlier": {"n_inlier": _scaled(20)},
            # The QT64's echoes of a pane spread wider about its plane than the Hokuyo's
            # ±3 cm (a wide footprint at oblique incidence comes back short): about the
            # 3DRef glass plane 50 % lie within 2.4 cm, 75 % within 4.8 cm, 90 % within 9 cm.
            # 0.075 takes in 86 % of them (0.05: 76 %); the frames it adds stay valid by
            # their brightness (behind.opaque_factor).
            "clean": {"plane_distance": 0.075},
            # Behind glass, the QT64's reflectivity of a phantom against the return matched
            # as its source is no sharper than "not brighter": on the 3DRef front a quarter of
            # the phantoms measure 0.7-0.9 × their matched source, which a pane with R <= 0.35
            # cannot give (the matched return is often not the true source: strongest and
            # last returns, a wide footprint). At 0.35, 3.5 % of those phantoms were lost.
            "behind": {"glass_brighter_factor": 1.0},
        },
    ),
}


def apply_profile(cfg: Config, name: str) -> Config:
    """``cfg`` with the named profile's values applied."""
    try:
        prof = PROFILES[name]
    except KeyError:
        known = ", ".join(sorted(PROFILES))
        raise ConfigError(f"unknown sensor profile '{name}' (known: {known})") from None
    return cfg.updated(**prof.overrides)


def load_config(path: Path | None, profile: str | None = None) -> Config:
    """The configuration: defaults, a sensor profile, then the user's YAML on top."""
    cfg = apply_profile(Config(), profile) if profile else Config()
    if path is None:
        return cfg
    user = Config.load(path)  # validated on its own first: errors name the file
    if not profile:
        return user
    # Only what the file sets overrides the profile: the file's values win, the profile's
    # stay where the file says nothing.
    return cfg.updated(**user.model_dump(exclude_unset=True))


def config_for(path: Path | None, profile: str | None) -> Callable[[ScanTuple], Config]:
    """The configuration of each scan: the profile given, else the one its layout implies
    (:func:`profile_for_scan`), the user's YAML on top."""

    def of(scan: ScanTuple) -> Config:
        return load_config(path, profile or profile_for_scan(scan))

    return of


#: The per-point fields of a 3DRef frame besides x y z intensity and the echo (``return``).
_3DREF_FIELDS = frozenset({"nx", "ny", "nz", "ring", "label"})


def profile_for_scan(scan: ScanTuple) -> str | None:
    """The profile a scan's layout implies, if any.

    The 3DRef PLY layout (``x y z nx ny nz intensity ring return label``: a Hesai QT64 with
    at most 64 rings, 2 returns and intensities up to 255) implies ``hesai-qt64``.
    """
    if set(scan.fields) != _3DREF_FIELDS or scan.aliases.get("echo") != "return":
        return None
    if len(scan) == 0:
        return None
    ring = np.asarray(scan.fields["ring"])
    if (
        int(scan.echo.max()) <= 2
        and float(np.nanmax(scan.intensity)) <= 255.0
        and float(np.nanmin(ring)) >= 0
        and float(np.nanmax(ring)) < 64
    ):
        return "hesai-qt64"
    return None
