"""Stage 1: choose service locations (disk centres) that cover every POI.

Methods are registered in :data:`COVER_METHODS` and chosen by name in
:func:`cover`; see ``docs/methods.md``.  The exact ``"ilp"`` comes from
``formulations`` through the registry's plugin entry point.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..geometry import as_points, check_radius, check_scale
from ..results import CoverResult
from . import greedy, grid, liu_lu, merge  # noqa: F401  (register the methods)
from .base import COVER_METHODS, check_cover

__all__ = ["cover", "COVER_METHODS", "check_cover", "default_cover"]

DEFAULT_COVER = "fastcover+"


def default_cover(radius) -> str:
    """The default cover method for ``radius``: :data:`DEFAULT_COVER` (the paper's FastCover+)
    for one radius, ``"greedy"`` (over the exact candidates) for per-POI radii, which the
    grid covers do not take."""
    return DEFAULT_COVER if np.ndim(radius) == 0 else "greedy"


def cover(points, radius: float, method: str | Callable = DEFAULT_COVER, **options) -> CoverResult:
    """Cover ``points`` with disks of radius ``radius``.

    Parameters
    ----------
    points
        ``(n, 2)`` finite points, ``n >= 1``.
    radius
        Disk radius ``r > 0``: one number, or one per point (POI ``i`` served
        from within ``radius[i]``) for the methods of
        :data:`~tourplan.cover.base.PER_POI_METHODS`; the others say so.
    method
        A name in :data:`COVER_METHODS` (``"fastcover+"``, ``"fastcover"``, ...)
        or a callable ``fn(points, radius, **options) -> CoverResult``.
    **options
        Passed to the method; an option it does not take is a TypeError listing
        the valid ones (``time_limit`` and ``seed`` go to the methods that use them).

    Returns
    -------
    CoverResult
        With ``runtime`` measured here and ``method`` set to the registry name.
        When it carries a solution, every point is checked to lie within ``r``
        (plus the documented tolerance) of its assigned centre, the centres to
        be finite and ``bound <= cost``, before it is returned.

    Raises
    ------
    ValueError
        For invalid points or radius, or an unknown method name (listing the valid ones).
    MethodError
        When the method's result fails those checks.
    """
    pts = as_points(points, "points", min_rows=1, copy=False)  # a read-only view
    r = check_radius(radius, len(pts), "radius")
    check_scale(pts, float(np.min(r)))
    return COVER_METHODS.call(method, pts, r, **options)
