"""Grid covers: the paper's Algorithm 1 (FastCover+) and its one-disk-per-cell variant.

The plane is cut into square cells of side ``sqrt(2) r``; cell ``(i, j)`` holds
the points with ``floor(x / s) = i`` and ``floor(y / s) = j`` and its
circumscribing disk (the *grid disk*) has radius ``r``, so any point is covered
by the grid disk of its own cell.

References
----------
A. Ghosh, B. Hicks, R. Shevchenko, "Unit disk cover for massive point sets",
SEA 2019, LNCS 11544, pp. 142-157.

A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware Tour
Planning for a Mobile Robot", Algorithm 1 (COVER-POIs).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..geometry import coordinate_scale, coverage_tolerance
from ..results import CoverResult, Status
from .base import COVER_METHODS

__all__ = ["fastcover", "fastcover_plus", "fastcover_plus_reference", "cell_size"]

SQRT2 = math.sqrt(2.0)
# The 4 edge-neighbour cells, in the order Algorithm 1 lists them.
NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1))


def cell_size(radius: float) -> float:
    """Side ``sqrt(2) r`` of the grid cells whose circumscribing disks have radius ``r``."""
    return SQRT2 * radius


def _cells(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Cell indices ``(n, 2)`` of the points, and the squared covering limit."""
    s = cell_size(radius)
    ij = np.floor(points / s).astype(np.int64)
    lim = radius + coverage_tolerance(radius, coordinate_scale(points))
    return ij, s, lim * lim


def _bounds(ij: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column min and max (column by column: numpy's axis-0 reduction of an
    ``(n, 2)`` array is several times slower)."""
    lo = np.array([ij[:, 0].min(), ij[:, 1].min()])
    hi = np.array([ij[:, 0].max(), ij[:, 1].max()])
    return lo, hi


def _dense_ids(ij: np.ndarray) -> tuple[np.ndarray, np.ndarray, int] | None:
    """Cell ids in a padded bounding box, or None if the box is much larger than n."""
    lo, hi = _bounds(ij)
    lo = lo - 1
    span = hi - lo + 2
    ncells = int(span[0]) * int(span[1])
    if ncells > max(8 * len(ij), 1 << 16):
        return None
    own = (ij[:, 0] - lo[0]) * span[1] + (ij[:, 1] - lo[1])
    w = int(span[1])
    nbr = own[:, None] + np.array([-w, w, -1, 1], dtype=np.int64)[None, :]
    return own, nbr, ncells


def _sparse_ids(ij: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Cell ids over the occupied cells only (sorting), -1 for empty neighbours."""
    lo, hi = _bounds(ij)
    lo = lo - 1
    w = int(hi[1] - lo[1] + 2)
    keys = (ij[:, 0] - lo[0]) * w + (ij[:, 1] - lo[1])
    uniq, own = np.unique(keys, return_inverse=True)
    nkeys = keys[:, None] + np.array([-w, w, -1, 1], dtype=np.int64)[None, :]
    pos = np.searchsorted(uniq, nkeys)
    pos_c = np.minimum(pos, len(uniq) - 1)
    nbr = np.where(uniq[pos_c] == nkeys, pos_c, -1)
    return own.astype(np.int64), nbr, len(uniq)


@numba.njit(cache=True)
def _fastcover_plus_kernel(points, ij, own, nbr, ncells, s, lim2):
    n = points.shape[0]
    disk_of_cell = np.full(ncells, -1, np.int64)
    assignment = np.empty(n, np.int64)
    centres = np.empty((n, 2), np.float64)
    m = 0
    for t in range(n):
        c = own[t]
        if disk_of_cell[c] >= 0:
            assignment[t] = disk_of_cell[c]
            continue
        px = points[t, 0]
        py = points[t, 1]
        found = -1
        for q in range(4):
            nc = nbr[t, q]
            if nc >= 0:
                d = disk_of_cell[nc]
                if d >= 0:
                    dx = px - centres[d, 0]
                    dy = py - centres[d, 1]
                    if dx * dx + dy * dy <= lim2:
                        found = d
                        break
        if found >= 0:
            assignment[t] = found
            continue
        centres[m, 0] = (ij[t, 0] + 0.5) * s
        centres[m, 1] = (ij[t, 1] + 0.5) * s
        disk_of_cell[c] = m
        assignment[t] = m
        m += 1
    return centres[:m].copy(), assignment


@COVER_METHODS.register("fastcover+")
def fastcover_plus(points: np.ndarray, radius: float) -> CoverResult:
    """The paper's Algorithm 1: grid disks, skipping points a placed neighbour covers.

    Points are taken in input order.  A point is skipped when the grid disk of
    its own cell is already placed, or when an already placed grid disk of one
    of its 4 edge-neighbour cells covers it (within
    :func:`~tourplan.geometry.coverage_tolerance`); otherwise the grid disk of
    its cell is placed.  Centres come out in placement order.  A point is
    assigned to its own cell's disk if placed, else to the first covering
    neighbour in the order left, right, below, above.

    Runs in expected O(n) time: one pass over the points in a compiled loop,
    with cells indexed in a dense array (or, for sparse point sets spread over
    a large box, over the sorted occupied cells).

    Parameters
    ----------
    points
        ``(n, 2)`` finite points.
    radius
        Disk radius ``r > 0``.

    Returns
    -------
    CoverResult
        Status FEASIBLE, no bound.

    References
    ----------
    A. Ghosh, B. Hicks, R. Shevchenko, SEA 2019 (FastCover+); Ghosh, Dutta,
    Sotolongo, Algorithm 1.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    ij, s, lim2 = _cells(points, radius)
    ids = _dense_ids(ij) or _sparse_ids(ij)
    own, nbr, ncells = ids
    centres, assignment = _fastcover_plus_kernel(points, ij, own, nbr, ncells, s, lim2)
    return CoverResult(cost=len(centres), centres=centres, assignment=assignment,
                       radius=radius, method="fastcover+", status=Status.FEASIBLE)


@COVER_METHODS.register("fastcover")
def fastcover(points: np.ndarray, radius: float) -> CoverResult:
    """One grid disk per occupied cell (FastCover), in order of first occupation.

    Every point is assigned to its own cell's disk.  Never fewer disks than
    :func:`fastcover_plus`, which places a subset of these.

    References
    ----------
    A. Ghosh, B. Hicks, R. Shevchenko, SEA 2019 (FastCover).
    """
    points = np.asarray(points, dtype=np.float64)
    ij, s, _ = _cells(points, radius)
    lo, hi = _bounds(ij)
    w = int(hi[1] - lo[1] + 1)
    keys = (ij[:, 0] - lo[0]) * w + (ij[:, 1] - lo[1])
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    order = np.sort(first)
    centres = (ij[order] + 0.5) * s
    return CoverResult(cost=len(centres), centres=centres, assignment=rank[inverse],
                       radius=radius, method="fastcover", status=Status.FEASIBLE)


def fastcover_plus_reference(points, radius: float) -> tuple[list[tuple[float, float]], list[int]]:
    """Plain-Python, dict-based FastCover+ (the yardstick for tests and benchmarks).

    The same algorithm and the same floating-point formulas as
    :func:`fastcover_plus`, one point at a time with a ``dict`` of placed cells.

    Returns
    -------
    centres, assignment
        Lists: centres in placement order, index of the serving centre per point.
    """
    s = cell_size(radius)
    pts = [(float(x), float(y)) for x, y in points]
    scale = max((max(abs(x), abs(y)) for x, y in pts), default=0.0)
    lim = radius + coverage_tolerance(radius, scale)
    lim2 = lim * lim
    placed: dict[tuple[int, int], int] = {}
    centres: list[tuple[float, float]] = []
    assignment: list[int] = []
    for x, y in pts:
        i, j = math.floor(x / s), math.floor(y / s)
        d = placed.get((i, j))
        if d is None:
            for di, dj in NEIGHBOURS:
                e = placed.get((i + di, j + dj))
                if e is not None:
                    cx, cy = centres[e]
                    if (x - cx) * (x - cx) + (y - cy) * (y - cy) <= lim2:
                        d = e
                        break
        if d is None:
            d = placed[(i, j)] = len(centres)
            centres.append(((i + 0.5) * s, (j + 0.5) * s))
        assignment.append(d)
    return centres, assignment
