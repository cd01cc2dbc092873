"""Beyond the paper: which echoes on a detected pane's plane are the pane's own.

A pane stands in a frame, between mullions, in a wall; their echoes lie on its plane inside
its outline too. :func:`pane_echoes` tells them apart by the pulse and, where the intensity
is a calibrated reflectivity, by the brightness (:func:`as_dim_as_pane`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from reflectfilter.config import Config
from reflectfilter.prefilter.objects import Candidates


def as_dim_as_pane(
    intensity: NDArray[np.float32], own: NDArray[np.float32], cfg: Config
) -> NDArray[np.bool_] | None:
    """Which echoes on a plane are no brighter than the pane's ``own`` echoes allow.

    ``own``: the intensities of the echoes on the plane whose pulse goes on behind it (the
    pane's for sure). Glass returns a few per cent, a frame, mullion or wall tens of per
    cent, so an echo brighter than ``behind.opaque_factor`` × their median is opaque. None
    when that cannot be told: raw intensities (they fall with range), or fewer than
    ``checks.min_points`` own echoes.

    >>> from reflectfilter.config import Config
    >>> cfg = Config().updated(sensor={"intensity_calibrated": True}, checks={"min_points": 2})
    >>> as_dim_as_pane(np.array([20.0, 200.0]), np.array([20.0, 30.0]), cfg).tolist()
    [True, False]
    """
    factor = cfg.behind.opaque_factor
    if not cfg.sensor.intensity_calibrated or factor <= 0 or own.size < cfg.checks.min_points:
        return None
    out: NDArray[np.bool_] = intensity <= factor * float(np.median(own))
    return out


def pane_echoes(
    on_plane: NDArray[np.intp], behind: NDArray[np.intp], cands: Candidates, cfg: Config
) -> NDArray[np.intp]:
    """The points on the plane that are the pane, not an opaque part of the front.

    With calibrated intensities, a single echo on the plane brighter than
    ``opaque_factor`` × the median of the pane's own echoes (those with an echo behind
    the plane in their pulse) is a frame, mullion or pillar: glass returns a few per
    cent, a diffuse surface tens of per cent (3DRef: the glass's echoes a median 25,
    the frames and walls on the plane 170–230). It stays valid.

    A raw amplitude cannot tell them: a pane's echo spans three orders of magnitude
    with the incidence (its specular lobe), a frame's does not. The pulse can: a pane
    passes most of the pulse on, so its echo is followed by a further one beyond the
    echo distance (the paper's surface candidate, Sec. III), where an opaque frame,
    jamb or the wall around a mirror ends the pulse. A multi-echo scanner's echo on
    the plane with nothing beyond it in its pulse stays valid. Fails where a pane has
    nothing in range behind it (a window onto the open sky) or the surface behind is
    nearer than the echo distance: that pane's echo is kept as a real surface, at the
    place of the pane.
    """
    pulse = cands.pulse
    own = np.isin(pulse[on_plane], pulse[behind])
    intensity = cands.scan.intensity[on_plane]
    sensor = cfg.sensor
    pane_like = as_dim_as_pane(intensity, intensity[own], cfg)
    if pane_like is None and not sensor.intensity_calibrated and sensor.max_echoes >= 2:
        pane_like = np.isin(pulse[on_plane], pulse[cands.affected])  # its pulse goes on
    if pane_like is None:
        return on_plane
    out: NDArray[np.intp] = on_plane[own | pane_like]
    return out
