"""distanceThresFilter and boxFilter (Algorithm 1, lines 3–4)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import BoxFilterConfig, RangeFilterConfig


def distance_threshold(ranges: NDArray[np.float64], cfg: RangeFilterConfig) -> NDArray[np.bool_]:
    """Keep points whose range lies in [d_min, d_max]; NaN and inf ranges are dropped.

    >>> distance_threshold(np.array([0.1, 1.0, np.nan, 40.0]), RangeFilterConfig()).tolist()
    [False, True, False, False]
    """
    with np.errstate(invalid="ignore"):
        keep: NDArray[np.bool_] = (ranges >= cfg.d_min) & (ranges <= cfg.d_max)
    return keep


def box(local_xyz: NDArray[np.float64], cfg: BoxFilterConfig) -> NDArray[np.bool_]:
    """Keep points outside the robot's footprint box (sensor frame)."""
    if not cfg.enabled:
        return np.ones(local_xyz.shape[0], dtype=np.bool_)
    inside: NDArray[np.bool_] = np.all(
        (local_xyz >= cfg.min_xyz) & (local_xyz <= cfg.max_xyz), axis=1
    )
    return ~inside
