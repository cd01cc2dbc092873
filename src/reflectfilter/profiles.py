"""Sensor profiles: the parameters that depend on the scanner, by name.

A profile is a partial configuration applied over the defaults; the user's YAML
can still override any of its values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from reflectfilter.config import Config
from reflectfilter.errors import ConfigError
from reflectfilter.scan import ScanTuple


@dataclass(frozen=True, slots=True)
class Profile:
    description: str
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)


PROFILES: dict[str, Profile] = {
    "hokuyo-utm30lx-ew": Profile(
        "rotating Hokuyo UTM-30LX-EW, 3 echoes, 0.25° steps, 120 lines per half turn (default)"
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


def profile_for_scan(scan: ScanTuple) -> str | None:
    """The profile a scan's layout implies, if any (e.g. the 3DRef PLY layout)."""
    return None
