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
from .base import COVER_METHODS, one_radius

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
    """The previous kernel, on cell ids precomputed by :func:`_dense_ids` or
    :func:`_sparse_ids` (kept as the yardstick of :func:`_fastcover_plus_arrays`)."""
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


def _fastcover_plus_arrays(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The previous FastCover+ path (cell ids and ``(n, 4)`` neighbour ids built in numpy,
    sorting in a sparse box): ``(centres, assignment)``.  Kept for the tests and
    ``benchmarks/cover_scale.py``, which check that :func:`fastcover_plus` gives the same."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    ij, s, lim2 = _cells(points, radius)
    own, nbr, ncells = _dense_ids(ij) or _sparse_ids(ij)
    return _fastcover_plus_kernel(points, ij, own, nbr, ncells, s, lim2)


# Placed disks are kept per tile of 4 x 4 cells (16 int32 disk ids: one cache line), so a
# cell's edge neighbours are mostly in its own tile.  Tiles sit in an array over the padded
# box when it is small, else in a pool indexed by an open-addressing hash table of tile
# keys (linear probing, load <= 1/2): memory O(n) whatever the box.
_MIX_I = np.uint64(0x9E3779B97F4A7C15)
_MIX_J = np.uint64(0xC2B2AE3D27D4EB4F)


@numba.njit(cache=True, inline="always")
def _slot(ti, tj, mask):
    h = np.uint64(ti) * _MIX_I + np.uint64(tj)
    h ^= h >> np.uint64(32)
    h *= _MIX_J
    h ^= h >> np.uint64(29)
    return np.int64(h & np.uint64(mask))


@numba.njit(cache=True, inline="always")
def _tile(table, mask, ti, tj):
    """Pool index of tile ``(ti, tj)``, or -1 if it holds no disk yet."""
    k = _slot(ti, tj, mask)
    while True:
        e = table[k, 2]
        if e < 0 or (table[k, 0] == ti and table[k, 1] == tj):
            return e
        k = (k + 1) & mask


@numba.njit(cache=True, inline="always")
def _probe(pool, ni, nj, px, py, s, lim2, ti, tj, tid, tlo, tjlo, wt):
    """Disk placed in cell ``(ni, nj)`` (a neighbour of a cell of tile ``tid``) if it covers
    ``(px, py)``, else -1 (dense mode)."""
    nti = ni >> 2
    ntj = nj >> 2
    ntid = tid if (nti == ti and ntj == tj) else (nti - tlo) * wt + (ntj - tjlo)
    d = pool[ntid * 16 + (ni & 3) * 4 + (nj & 3)]
    if d >= 0:
        dx = px - (ni + 0.5) * s  # the centre placed in cell (ni, nj)
        dy = py - (nj + 0.5) * s
        if dx * dx + dy * dy <= lim2:
            return d
    return -1


@numba.njit(cache=True)
def _centres(cells, m, s):
    centres = np.empty((m, 2), np.float64)
    for e in range(m):
        centres[e, 0] = (cells[e, 0] + 0.5) * s
        centres[e, 1] = (cells[e, 1] + 0.5) * s
    return centres


@numba.njit(cache=True)
def _fastcover_plus_dense(points, s, lim2, tlo, tjlo, wt, ntiles):
    """One pass of FastCover+ with the tiles in an array over the padded box."""
    n = points.shape[0]
    assignment = np.empty(n, np.int64)
    cells = np.empty((n, 2), np.int64)
    pool = np.full(ntiles * 16, -1, np.int32)
    m = 0
    for t in range(n):
        px = points[t, 0]
        py = points[t, 1]
        i = np.int64(np.floor(px / s))
        j = np.int64(np.floor(py / s))
        ti = i >> 2
        tj = j >> 2
        tid = (ti - tlo) * wt + (tj - tjlo)
        o = tid * 16 + (i & 3) * 4 + (j & 3)
        d = pool[o]
        # neighbours in the order left, right, below, above
        if d < 0:
            d = _probe(pool, i - 1, j, px, py, s, lim2, ti, tj, tid, tlo, tjlo, wt)
        if d < 0:
            d = _probe(pool, i + 1, j, px, py, s, lim2, ti, tj, tid, tlo, tjlo, wt)
        if d < 0:
            d = _probe(pool, i, j - 1, px, py, s, lim2, ti, tj, tid, tlo, tjlo, wt)
        if d < 0:
            d = _probe(pool, i, j + 1, px, py, s, lim2, ti, tj, tid, tlo, tjlo, wt)
        if d < 0:
            d = m
            pool[o] = m
            cells[m, 0] = i
            cells[m, 1] = j
            m += 1
        assignment[t] = d
    return _centres(cells, m, s), assignment


@numba.njit(cache=True)
def _scan(points, s):
    """Largest absolute coordinate (NaN if any is NaN) and the cell-index bounds."""
    n = points.shape[0]
    scale = 0.0
    ilo = jlo = np.int64(0)
    ihi = jhi = np.int64(-1)
    for t in range(n):
        x = points[t, 0]
        y = points[t, 1]
        ax = abs(x)
        ay = abs(y)
        if ax != ax or ay != ay:
            scale = np.nan
        elif scale == scale:
            if ax > scale:
                scale = ax
            if ay > scale:
                scale = ay
        i = np.int64(np.floor(x / s))
        j = np.int64(np.floor(y / s))
        if t == 0:
            ilo = ihi = i
            jlo = jhi = j
        else:
            ilo = min(ilo, i)
            ihi = max(ihi, i)
            jlo = min(jlo, j)
            jhi = max(jhi, j)
    return scale, ilo, ihi, jlo, jhi


@numba.njit(cache=True)
def _fastcover_plus_hashed(points, s, lim2):
    """One pass of FastCover+ with the tiles that hold a disk in a hash table."""
    n = points.shape[0]
    assignment = np.empty(n, np.int64)
    cap = 1024
    cells = np.empty((cap, 2), np.int64)
    pool = np.full((1024, 16), -1, np.int32)
    size = 2048
    mask = size - 1
    table = np.full((size, 3), -1, np.int64)
    used = 0  # tiles in the pool
    m = 0
    for t in range(n):
        px = points[t, 0]
        py = points[t, 1]
        i = np.int64(np.floor(px / s))
        j = np.int64(np.floor(py / s))
        ti = i >> 2
        tj = j >> 2
        tid = _tile(table, mask, ti, tj)
        if tid >= 0:
            d = pool[tid, (i & 3) * 4 + (j & 3)]
            if d >= 0:
                assignment[t] = d
                continue
        found = -1
        for q in range(4):
            ni = i - 1 if q == 0 else i + 1 if q == 1 else i
            nj = j - 1 if q == 2 else j + 1 if q == 3 else j
            nti = ni >> 2
            ntj = nj >> 2
            if nti == ti and ntj == tj:
                ntid = tid
            else:
                ntid = _tile(table, mask, nti, ntj)
            if ntid < 0:
                continue
            d = pool[ntid, (ni & 3) * 4 + (nj & 3)]
            if d >= 0:
                dx = px - (ni + 0.5) * s  # the centre placed in cell (ni, nj)
                dy = py - (nj + 0.5) * s
                if dx * dx + dy * dy <= lim2:
                    found = d
                    break
        if found >= 0:
            assignment[t] = found
            continue
        if tid < 0:  # a new tile
            if used == pool.shape[0]:
                grown = np.full((2 * used, 16), -1, np.int32)
                grown[:used] = pool
                pool = grown
            if 2 * (used + 1) > size:
                old = table
                size *= 2
                mask = size - 1
                table = np.full((size, 3), -1, np.int64)
                for e in range(old.shape[0]):
                    if old[e, 2] >= 0:
                        k = _slot(old[e, 0], old[e, 1], mask)
                        while table[k, 2] >= 0:
                            k = (k + 1) & mask
                        table[k, 0] = old[e, 0]
                        table[k, 1] = old[e, 1]
                        table[k, 2] = old[e, 2]
            k = _slot(ti, tj, mask)
            while table[k, 2] >= 0:
                k = (k + 1) & mask
            table[k, 0] = ti
            table[k, 1] = tj
            table[k, 2] = used
            tid = used
            used += 1
        if m == cap:
            cap *= 2
            grown_cells = np.empty((cap, 2), np.int64)
            grown_cells[:m] = cells
            cells = grown_cells
        pool[tid, (i & 3) * 4 + (j & 3)] = m
        cells[m, 0] = i
        cells[m, 1] = j
        assignment[t] = m
        m += 1
    return _centres(cells, m, s), assignment


_EMPTY = np.int32(-(2**31))


@numba.njit(cache=True, inline="always")
def _row(table, mask, ti, tj):
    """Row of tile ``(ti, tj)`` in the int32 table, or of the empty row where it would go."""
    k = _slot(ti, tj, mask)
    while True:
        if table[k, 0] == _EMPTY or (table[k, 0] == ti and table[k, 1] == tj):
            return k
        k = (k + 1) & mask


@numba.njit(cache=True)
def _fastcover_plus_hashed32(points, s, lim2):
    """:func:`_fastcover_plus_hashed` with each tile's 16 disk ids inside its hash-table row
    (int32 rows ``[ti, tj, ids...]``: one memory access per tile), for tile indices that
    fit in int32."""
    n = points.shape[0]
    assignment = np.empty(n, np.int64)
    cap = 1024
    cells = np.empty((cap, 2), np.int64)
    size = 2048
    mask = size - 1
    table = np.full((size, 18), -1, np.int32)
    table[:, 0] = _EMPTY
    used = 0
    m = 0
    for t in range(n):
        px = points[t, 0]
        py = points[t, 1]
        i = np.int64(np.floor(px / s))
        j = np.int64(np.floor(py / s))
        ti = i >> 2
        tj = j >> 2
        k = _row(table, mask, ti, tj)
        d = table[k, 2 + (i & 3) * 4 + (j & 3)]
        if d >= 0:
            assignment[t] = d
            continue
        found = -1
        for q in range(4):
            ni = i - 1 if q == 0 else i + 1 if q == 1 else i
            nj = j - 1 if q == 2 else j + 1 if q == 3 else j
            nti = ni >> 2
            ntj = nj >> 2
            nk = k if (nti == ti and ntj == tj) else _row(table, mask, nti, ntj)
            d = table[nk, 2 + (ni & 3) * 4 + (nj & 3)]
            if d >= 0:
                dx = px - (ni + 0.5) * s  # the centre placed in cell (ni, nj)
                dy = py - (nj + 0.5) * s
                if dx * dx + dy * dy <= lim2:
                    found = d
                    break
        if found >= 0:
            assignment[t] = found
            continue
        if table[k, 0] == _EMPTY:  # a new tile
            if 2 * (used + 1) > size:
                old = table
                size *= 2
                mask = size - 1
                table = np.full((size, 18), -1, np.int32)
                table[:, 0] = _EMPTY
                for e in range(old.shape[0]):
                    if old[e, 0] != _EMPTY:
                        r = _row(table, mask, np.int64(old[e, 0]), np.int64(old[e, 1]))
                        table[r] = old[e]
                k = _row(table, mask, ti, tj)
            table[k, 0] = ti
            table[k, 1] = tj
            used += 1
        if m == cap:
            cap *= 2
            grown_cells = np.empty((cap, 2), np.int64)
            grown_cells[:m] = cells
            cells = grown_cells
        table[k, 2 + (i & 3) * 4 + (j & 3)] = m
        cells[m, 0] = i
        cells[m, 1] = j
        assignment[t] = m
        m += 1
    return _centres(cells, m, s), assignment


def _fastcover_plus_points(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """``(centres, assignment)`` of FastCover+: one scan for the scale and the cell bounds,
    then one pass, with the tiles of the padded cell box in an array when the box has at
    most ``max(8 n, 2^16)`` cells, else in a hash table of the tiles that hold a disk."""
    n = len(points)
    if n == 0:
        return np.empty((0, 2)), np.empty(0, np.int64)
    if n >= 2**31 - 1:  # disk ids are int32 in the tiles
        return _fastcover_plus_arrays(points, radius)
    s = cell_size(radius)
    scale, ilo, ihi, jlo, jhi = _scan(points, s)
    lim = radius + coverage_tolerance(radius, float(scale))
    lim2 = lim * lim
    tlo, thi = (int(ilo) - 1) >> 2, (int(ihi) + 1) >> 2
    tjlo, tjhi = (int(jlo) - 1) >> 2, (int(jhi) + 1) >> 2
    wt = tjhi - tjlo + 1
    ntiles = (thi - tlo + 1) * wt
    if 16 * ntiles <= max(8 * n, 1 << 16):
        return _fastcover_plus_dense(points, s, lim2, tlo, tjlo, wt, ntiles)
    if -(2**31) < min(tlo, tjlo) and max(thi, tjhi) < 2**31 - 1:
        return _fastcover_plus_hashed32(points, s, lim2)
    return _fastcover_plus_hashed(points, s, lim2)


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

    Runs in expected O(n) time and O(n) memory whatever the bounding box: one
    compiled scan for the coordinate scale and the cell bounds, then one
    compiled pass over the points, with the placed disks kept per tile of
    4 x 4 cells (one cache line), the tiles in an array over the padded cell
    box when it has at most ``max(8 n, 2^16)`` cells, else in a hash table of
    the tiles that hold a disk (no sorting, no per-point neighbour arrays).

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
    radius = one_radius(radius, "fastcover+")
    points = np.ascontiguousarray(points, dtype=np.float64)
    centres, assignment = _fastcover_plus_points(points, radius)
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
    radius = one_radius(radius, "fastcover")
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
