"""The families by name, and drawing scene ``seed`` of one."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from reflectfilter.errors import SceneError
from reflectfilter.sim.families import (
    clear_glass,
    glass_front,
    mirrors,
    no_reflector,
    reflective_glass,
)
from reflectfilter.sim.families.base import FamilyScene

FAMILIES: dict[str, Callable[[int, np.random.Generator], FamilyScene]] = {
    "mirrors": mirrors.draw,
    "clear-glass": clear_glass.draw,
    "reflective-glass": reflective_glass.draw,
    "glass-front": glass_front.draw,
    "no-reflector": no_reflector.draw,
}


def family_names() -> list[str]:
    return list(FAMILIES)


def draw(family: str, seed: int) -> FamilyScene:
    """Scene ``seed`` of ``family``."""
    try:
        fn = FAMILIES[family]
    except KeyError:
        raise SceneError(
            f"unknown scene family '{family}' (families: {', '.join(FAMILIES)})"
        ) from None
    return fn(seed, np.random.default_rng(seed))
