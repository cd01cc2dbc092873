"""outlierFilter (Algorithm 1, lines 5 and 8): a point needs enough neighbours nearby."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import OutlierConfig, SensorProfile
from reflectfilter.spatial.radius import count_neighbours


def outlier_radius(
    ranges: NDArray[np.float64], cfg: OutlierConfig, sensor: SensorProfile
) -> NDArray[np.float64]:
    """Search radius per point: fixed, or growing with range to span a few beam spacings.

    >>> outlier_radius(np.array([1.0, 10.0]), OutlierConfig(), SensorProfile()).round(3).tolist()
    [0.1, 0.785]
    """
    base = np.full(ranges.shape, cfg.radius)
    if not cfg.adaptive:
        return base
    spacing = ranges * sensor.beam_step
    radius: NDArray[np.float64] = np.maximum(base, cfg.adaptive_spacings * spacing)
    return radius


def outlier(
    xyz: NDArray[np.float64],
    ranges: NDArray[np.float64],
    cfg: OutlierConfig,
    sensor: SensorProfile,
) -> NDArray[np.bool_]:
    """Keep the points with at least ``n_inlier`` other points within the radius.

    Each point counts itself among its neighbours, hence ``+ 1``.
    """
    if cfg.n_inlier == 0 or xyz.shape[0] == 0:
        return np.ones(xyz.shape[0], dtype=np.bool_)
    need = cfg.n_inlier + 1
    counts = count_neighbours(xyz, xyz, outlier_radius(ranges, cfg, sensor), stop_at=need)
    return counts >= need
