"""The strip algorithm of Liu and Lu: disk centres restricted to parallel lines (25/6).

The plane is cut into vertical strips of width ``sqrt(3) r``; the disks
covering a strip's points are centred on the strip's middle line.  A point at
horizontal distance ``dx <= sqrt(3) r / 2`` from that line is covered by a
centre ``(x_line, t)`` exactly when ``|t - y| <= sqrt(r^2 - dx^2)`` (at least
``r / 2``), so covering a strip is stabbing these vertical intervals with the
fewest points, solved exactly by the classic greedy (sort by upper end, stab
the upper end of the first interval not yet stabbed).  This is repeated for
six strip partitions shifted by ``sqrt(3) r / 6`` and the smallest cover is
kept.

References
----------
P. Liu, D. Lu, "A fast 25/6-approximation for the minimum unit disk cover
problem", arXiv:1406.3838, 2014.

A. Ghosh, B. Hicks, R. Shevchenko, "Unit disk cover for massive point sets",
SEA 2019, LNCS 11544, pp. 142-157 (experimental comparison; its public code
``UnitDiskCoverAlgorithms/LL2014.h`` uses the same six shifts).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..results import CoverResult, Status
from .base import COVER_METHODS, one_radius

__all__ = ["liu_lu", "SHIFTS"]

SQRT3 = math.sqrt(3.0)
SHIFTS = 6
"""Number of shifted strip partitions tried (offsets ``k sqrt(3) r / 6``, k = 0..5)."""


@numba.njit(cache=True)
def _stab(order, strip, lo, hi, xline):
    """Minimum stabbing of the intervals ``[lo, hi]`` in each strip; ``order`` sorts them by
    (strip, hi).  Returns the centres and, per point, the index of its centre."""
    n = len(order)
    centres = np.empty((n, 2), np.float64)
    assignment = np.empty(n, np.int64)
    m = 0
    cur_strip = np.int64(-(2 ** 62))
    cur = -np.inf
    for t in range(n):
        i = order[t]
        if strip[i] != cur_strip or lo[i] > cur:
            cur_strip = strip[i]
            cur = hi[i]
            centres[m, 0] = xline[i]
            centres[m, 1] = cur
            m += 1
        assignment[i] = m - 1
    return centres[:m].copy(), assignment


def _one_shift(points: np.ndarray, radius: float, x0: float) -> tuple[np.ndarray, np.ndarray]:
    w = SQRT3 * radius
    strip = np.floor((points[:, 0] - x0) / w).astype(np.int64)
    xline = x0 + (strip + 0.5) * w
    dx = points[:, 0] - xline
    half = np.sqrt(np.maximum(radius * radius - dx * dx, 0.0))
    lo = points[:, 1] - half
    hi = points[:, 1] + half
    order = np.lexsort((hi, strip))
    return _stab(order, strip, lo, hi, xline)


@COVER_METHODS.register("liu-lu")
def liu_lu(points: np.ndarray, radius: float) -> CoverResult:
    """Liu and Lu's strip algorithm: best of six shifted strip partitions, each solved exactly.

    For shift ``k = 0..5`` the strips are ``[x0 + j w, x0 + (j + 1) w)`` with
    ``w = sqrt(3) r`` and ``x0 = min x - k w / 6``.  Inside each strip the
    points are covered with the fewest disks centred on the strip's middle
    line (interval stabbing, exact).  The shift with the fewest disks is
    returned (the first on ties); each point is assigned to the disk that
    stabbed its interval.

    Guarantee: at most ``25/6`` times the optimum (Liu and Lu 2014, Euclidean
    norm); ``O(n log n)`` time, ``O(n)`` space.

    Returns
    -------
    CoverResult
        Status FEASIBLE, no bound.

    Notes
    -----
    Implemented from the paper's abstract (centres restricted to parallel
    lines, ``O(n log n)``) and the six-shift structure of the SEA 2019
    authors' public implementation; the strip width ``sqrt(3) r`` is the one
    for which the middle line's disks cover the whole strip in steps of
    ``r``.  The 25/6 proof itself was not re-derived here.

    References
    ----------
    P. Liu, D. Lu, arXiv:1406.3838, 2014.
    """
    radius = one_radius(radius, "liu-lu")
    points = np.ascontiguousarray(points, dtype=np.float64)
    w = SQRT3 * radius
    xmin = float(points[:, 0].min())
    best = None
    for k in range(SHIFTS):
        centres, assignment = _one_shift(points, radius, xmin - k * w / SHIFTS)
        if best is None or len(centres) < len(best[0]):
            best = (centres, assignment)
    centres, assignment = best
    return CoverResult(cost=len(centres), centres=centres, assignment=assignment, radius=radius,
                       method="liu-lu", status=Status.FEASIBLE)
