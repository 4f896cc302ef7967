"""The cover-method registry and the cover stage's result check."""

from __future__ import annotations

import numpy as np

from ..checks import uncovered
from ..errors import MethodError
from ..geometry import coordinate_scale
from ..registry import Registry
from ..results import CoverResult

__all__ = ["COVER_METHODS", "check_cover"]


def check_cover(result: CoverResult, points: np.ndarray, radius: float, *, name: str = "") -> None:
    """Raise MethodError unless the centres are finite, ``cost`` is their number and
    every point lies within ``radius`` (plus the coverage tolerance) of its assigned centre."""
    who = f"cover method {name!r}"
    c = result.centres
    if not np.isfinite(c).all():
        raise MethodError(f"{who} returned non-finite centres")
    a = result.assignment
    if a.shape != (len(points),) or (len(a) and (a.min() < 0 or a.max() >= len(c))):
        raise MethodError(f"{who} returned an invalid assignment")
    if result.cost != len(c):
        raise MethodError(f"{who}: cost {result.cost} != {len(c)} centres")
    # the tolerance at the points' scale (trusted), not at the centres' (the method's output)
    bad, dist = uncovered(points, c, radius, scale=coordinate_scale(points), assignment=a)
    if len(bad):
        i = int(bad[0])
        raise MethodError(
            f"{who} left point {i} {tuple(points[i])} uncovered: "
            f"{float(dist[i]):.12g} from its centre, radius {radius!r}"
        )


COVER_METHODS = Registry("cover method", stage_args=("points", "radius"),
                         result_type=CoverResult, check=check_cover, group="tourplan.cover")
"""Cover methods by name.  Each is ``fn(points, radius, *, option=...) -> CoverResult``
where ``points`` is a validated ``(n, 2)`` float array and ``radius > 0``; every
option is a named keyword parameter (the contract validates them)."""
