"""A 3D view of filtered scans in the browser (optional extra ``view``, built on viser).

:mod:`reflectfilter.view.model` loads paths into plain arrays (tested without a browser);
:mod:`reflectfilter.view.server` puts them on a page.
"""

from __future__ import annotations

from reflectfilter.view.model import (
    MAX_DISPLAY_POINTS,
    CloudView,
    ViewModel,
    ViewObject,
    load_view,
)

__all__ = ["MAX_DISPLAY_POINTS", "CloudView", "ViewModel", "ViewObject", "load_view"]
