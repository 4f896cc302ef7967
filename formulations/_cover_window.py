"""Window re-optimisation of a set cover of disks: re-solve one square exactly, the rest fixed.

:func:`reoptimise` slides a square window over a component and, in each
position, keeps the cover's disks whose centres lie outside the window (the
*fixed* ones), and re-solves exactly (SCIP, :func:`formulations.disk_cover._run_scip`)
the smallest set of candidates covering the POIs that the fixed disks leave
uncovered; when that set is smaller than the disks it replaces (those whose
centres lie inside the window), the cover shrinks.  Each result is a cover
(the fixed disks cover the rest), checked before it is kept.  A large
neighbourhood search in the sense of Shaw (1998): the row-weighting local
search (:mod:`formulations.cover_search`) moves one disk at a time and can stop
one disk above the optimum where several disks have to move together.

References
----------
P. Shaw, "Using constraint programming and local search methods to solve vehicle routing
problems", CP 1998, LNCS 1520, pp. 417-431.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from tourplan.deadline import Deadline

__all__ = ["reoptimise", "windows"]

WINDOW = 6.0
"""Side of the window, in disk radii."""
STRIDE = 3.0
"""Step between two window positions, in disk radii (half the side: each point lies in up to
four windows)."""
WINDOW_CPU = 2.0
"""SCIP CPU seconds at most per window."""


def windows(points: np.ndarray, side: float, stride: float) -> list[tuple[float, float]]:
    """Lower-left corners of the ``side x side`` windows, ``stride`` apart, that cover the
    bounding box of ``points`` (radius units)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    xs = np.arange(lo[0], max(hi[0] - side, lo[0]) + stride, stride)
    ys = np.arange(lo[1], max(hi[1] - side, lo[1]) + stride, stride)
    return [(float(x), float(y)) for x in xs for y in ys]


def reoptimise(ptr: np.ndarray, ind: np.ndarray, n: int, centres: np.ndarray,
               points: np.ndarray, cover: np.ndarray, radius: float, *,
               deadline: Deadline, target: int = 0, side: float = WINDOW,
               stride: float = STRIDE, passes: int = 2) -> np.ndarray:
    """A cover no larger than ``cover``, by exact re-optimisation of sliding windows.

    Parameters
    ----------
    ptr, ind
        CSR of the candidates (columns) over the ``n`` POIs (rows).
    n
        Number of POIs.
    centres, points
        ``(m, 2)`` candidate centres and ``(n, 2)`` POIs.
    cover
        Columns of a cover.
    radius
        The disk radius (the window's side and stride are in its units).
    deadline
        Checked before every window.
    target
        Stop once the cover has at most this many columns (a lower bound).
    side, stride
        The window, see :data:`WINDOW` and :data:`STRIDE`.
    passes
        Sweeps over all windows at most; a sweep that shrinks nothing ends the search.

    Returns
    -------
    numpy.ndarray
        Sorted columns of a cover of at most ``len(cover)`` columns.
    """
    from tourplan.cover.candidates import csr_rows, transpose

    from .disk_cover import _covers, _run_scip

    best = np.unique(np.asarray(cover, dtype=np.int64))
    tptr, tind = transpose(ptr, ind, n)
    corners = windows(points / radius, side, stride)
    cen = centres / radius
    for _ in range(passes):
        shrunk = False
        for x0, y0 in corners:
            if len(best) <= target or deadline.expired():
                return best
            c = cen[best]
            inside = ((c[:, 0] >= x0) & (c[:, 0] < x0 + side)
                      & (c[:, 1] >= y0) & (c[:, 1] < y0 + side))
            free, fixed = best[inside], best[~inside]
            if len(free) < 2:
                continue
            covered = np.zeros(n, dtype=bool)
            covered[ind[csr_rows(ptr, fixed)[1]]] = True
            rows = np.flatnonzero(~covered)
            # the columns covering some open row, renumbered, over the open rows only
            _, pos = csr_rows(tptr, rows)
            cols = np.unique(tind[pos])
            k, pos = csr_rows(ptr, cols)
            keep = ~covered[ind[pos]]
            local = np.full(n, -1, dtype=np.int64)
            local[rows] = np.arange(len(rows))
            sub_ind = local[ind[pos][keep]]
            sub_ptr = np.zeros(len(cols) + 1, dtype=np.int64)
            np.cumsum(np.bincount(k[keep], minlength=len(cols)), out=sub_ptr[1:])
            start = np.searchsorted(cols, free)
            res = _run_scip(sub_ptr, sub_ind, len(rows), WINDOW_CPU, start=start,
                            deadline=deadline, proof=True)
            if res["sol"] is None or len(res["sol"]) >= len(free):
                continue
            found = np.unique(np.concatenate([fixed, cols[np.asarray(res["sol"])]]))
            if len(found) < len(best) and _covers(ptr, ind, n, found):
                best, shrunk = found, True
        if not shrunk:
            break
    return best
