"""Stage 1: choose service locations (disk centres) that cover every POI.

Methods are registered in :data:`COVER_METHODS` and chosen by name in
:func:`cover`; see ``docs/methods.md``.  The exact ``"ilp"`` comes from
``formulations`` through the registry's plugin entry point.
"""

from __future__ import annotations

from collections.abc import Callable

from ..geometry import as_points, check_positive, check_scale
from ..results import CoverResult
from . import greedy, grid, liu_lu, merge  # noqa: F401  (register the methods)
from .base import COVER_METHODS, check_cover

__all__ = ["cover", "COVER_METHODS", "check_cover"]

DEFAULT_COVER = "fastcover+"


def cover(points, radius: float, method: str | Callable = DEFAULT_COVER, **options) -> CoverResult:
    """Cover ``points`` with disks of radius ``radius``.

    Parameters
    ----------
    points
        ``(n, 2)`` finite points, ``n >= 1``.
    radius
        Disk radius ``r > 0``.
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
    pts = as_points(points, "points", min_rows=1)
    r = check_positive(radius, "radius")
    check_scale(pts, r)
    return COVER_METHODS.call(method, pts, r, **options)
