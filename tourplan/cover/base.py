"""The cover-method registry and the cover stage's result check."""

from __future__ import annotations

import numpy as np

from ..checks import uncovered
from ..errors import MethodError
from ..geometry import coordinate_scale, radii_of, radius_text
from ..registry import Registry
from ..results import CoverResult

__all__ = ["COVER_METHODS", "check_cover", "one_radius", "PER_POI_METHODS"]

PER_POI_METHODS = ("greedy", "ilp")
"""The cover methods that take per-POI radii (the exact candidate centres serve any radii)."""


def one_radius(radius, method: str) -> float:
    """``radius`` as one number, for a cover method built on one radius for every POI.

    Per-POI radii (an array) are a ValueError naming the method and the methods
    that take them (:data:`PER_POI_METHODS`).
    """
    if np.ndim(radius) == 0:
        return float(radius)
    raise ValueError(f"cover method {method!r} needs one radius for every POI; with per-POI "
                     f"radii ({radius_text(radius)}) use one of: {', '.join(PER_POI_METHODS)}")


def check_cover(result: CoverResult, points: np.ndarray, radius: float | np.ndarray, *,
                name: str = "") -> None:
    """Raise MethodError unless the centres are finite, ``cost`` is their number and
    every point lies within ``radius`` (plus the coverage tolerance) of its assigned centre
    (``radius[i]`` for point ``i`` with per-POI radii)."""
    who = f"cover method {name!r}"
    c = result.centres
    if not np.isfinite(c).all():
        raise MethodError(f"{who} returned non-finite centres")
    a = result.assignment
    if a.shape != (len(points),) or (len(a) and (a.min() < 0 or a.max() >= len(c))):
        raise MethodError(f"{who} returned an invalid assignment")
    if result.cost != len(c):
        raise MethodError(f"{who}: cost {result.cost} != {len(c)} centres")
    # the tolerance at the points' scale (trusted), not at the centres' (the method's output);
    # one check at that scale, writing no distances while every point is covered.  (A check
    # at scale 0 first, the smallest tolerance, saved the sweep of the points for their scale
    # but failed far from the origin, where FastCover+ serves points from a neighbour's disk
    # within the tolerance at the points' scale only, and then measured every distance.)
    bad, dist = uncovered(points, c, radius, scale=coordinate_scale(points), assignment=a,
                          distances=False)
    if len(bad):
        i = int(bad[0])
        raise MethodError(
            f"{who} left point {i} {tuple(points[i])} uncovered: "
            f"{float(dist[i]):.12g} from its centre, radius {radii_of(radius, len(points))[i]!r}"
        )


COVER_METHODS = Registry("cover method", stage_args=("points", "radius"),
                         result_type=CoverResult, check=check_cover, group="tourplan.cover")
"""Cover methods by name.  Each is ``fn(points, radius, *, option=...) -> CoverResult``
where ``points`` is a validated ``(n, 2)`` float array and ``radius > 0`` one number, or
one per point for the methods of :data:`PER_POI_METHODS` (the others call
:func:`one_radius`, which refuses per-POI radii by name); every option is a named
keyword parameter (the contract validates them)."""
