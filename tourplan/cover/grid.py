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

import contextlib
import math

import numba
import numpy as np

from ..checks import prefetch as _prefetch
from ..geometry import coordinate_scale, coverage_tolerance
from ..results import CoverResult, Status, _own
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


def _fastcover_arrays(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The previous FastCover path (cells sorted with ``np.unique``): ``(centres,
    assignment)``, the yardstick of :func:`fastcover` in the tests."""
    points = np.asarray(points, dtype=np.float64)
    ij, s, _ = _cells(points, radius)
    lo, hi = _bounds(ij)
    w = int(hi[1] - lo[1] + 1)
    keys = (ij[:, 0] - lo[0]) * w + (ij[:, 1] - lo[1])
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    order = np.sort(first)
    return (ij[order] + 0.5) * s, rank[inverse]


# One compiled pass, in phases, serves every box (docs/cover.md, "FastCover+ at scale").  A
# cell (i, j) is addressed by (ri, rj) = (i - ilo, j - jlo) >= 0 over the cell box padded by
# one cell on each side.  In a small box (at most max(8 n, 2^16) cells) a bitmap of placed
# cells in tiles of 8 x 8 cells (one uint64 per tile: a cell and its edge neighbours are
# mostly in one word, and the bitmap is n / 8 bytes or less, so it stays in cache) says
# which cells hold a disk, and an int32 array over the box holds the disk ids other points
# need.  In a larger box an open-addressing hash table of the occupied cells (linear
# probing, load <= 2/3) gives each point's cell a slot first, in parallel, and the decision
# runs on a bitmap of slots; the hash keeps the 16 cells of a 4 x 4 tile in 16 consecutive
# slots.  A neighbour is looked up only when its cell's centre covers the point.  Keys are
# ri * W + rj + 1 (W the padded box's height in cells) when that fits in int64, else
# (ri + 1, rj) in two columns.
# Points ahead whose own cell's slot is prefetched.
_AHEAD = 16

_MIX_I = np.uint64(0x9E3779B97F4A7C15)
_MIX_J = np.uint64(0xC2B2AE3D27D4EB4F)


@numba.njit(cache=True, inline="always")
def _home(ri, rj, mask):
    """First slot probed for cell ``(ri, rj)``: its 4 x 4 tile hashed, then its place in the
    tile."""
    h = np.uint64(ri >> 2) * _MIX_I + np.uint64(rj >> 2)
    h ^= h >> np.uint64(32)
    h *= _MIX_J
    h ^= h >> np.uint64(29)
    return np.int64(((h << np.uint64(4)) | np.uint64((ri & 3) * 4 + (rj & 3))) & np.uint64(mask))


# Points per chunk of the parallel phases.  The sequential decision records the number of
# disks placed before each chunk, so each chunk numbers its disks and writes their centres
# on its own.
_CHUNK = 1 << 15


@numba.njit(cache=True, inline="always")
def _next(k, pmask):
    """The slot probed after slot ``k``: linear probing, wrapping within ``k``'s partition
    of ``pmask + 1`` slots."""
    return (k & ~pmask) | ((k + 1) & pmask)


@numba.njit(cache=True, inline="always")
def _find(ri, rj, table, wide, w, mask, pmask):
    """``(slot, present)`` of cell ``(ri, rj)`` in the hash table: the row it holds, or the
    empty row ending its probe sequence."""
    key = ri + 1 if wide else ri * w + rj + 1
    k = _home(ri, rj, mask)
    while True:
        e = table[k, 0]
        if e == 0:
            return k, False
        if e == key and (not wide or table[k, 1] == rj):
            return k, True
        k = _next(k, pmask)


@numba.njit(cache=True, inline="always")
def _placed(bits, k):
    return ((bits[k >> 6] >> np.uint64(k & 63)) & np.uint64(1)) != 0


@numba.njit(cache=True, inline="always")
def _place(bits, k):
    bits[k >> 6] |= np.uint64(1) << np.uint64(k & 63)


@numba.njit(cache=True, parallel=True)
def _insert_cells(points, s, ilo, jlo, w, table, cell, parts, ahead):
    """Phase 1 of the table layout: insert every point's cell into the hash table and write
    its slot to ``cell[t]``.  The table is cut into ``parts`` partitions of consecutive slots
    (a cell's partition: that of its home slot, its probes wrap within it), one thread each:
    every thread reads all the points and inserts those of its partition, in input order.
    Returns False when a partition filled up (only under a hash that sends most cells to one
    partition: the caller then retries with one)."""
    n = points.shape[0]
    size = table.shape[0]
    mask = size - 1
    wide = table.shape[1] == 2
    psize = size // parts
    pmask = psize - 1
    full = np.zeros(parts, np.bool_)
    for p in numba.prange(parts):
        base = p * psize
        count = 0
        for t in range(n):
            if ahead and t + ahead < n:  # a later point's home slot (random: a cache miss)
                fi = np.int64(np.floor(points[t + ahead, 0] / s)) - ilo
                fj = np.int64(np.floor(points[t + ahead, 1] / s)) - jlo
                h = _home(fi, fj, mask)
                if (h & ~pmask) == base:
                    _prefetch(table, h)
            ri = np.int64(np.floor(points[t, 0] / s)) - ilo
            rj = np.int64(np.floor(points[t, 1] / s)) - jlo
            k = _home(ri, rj, mask)
            if (k & ~pmask) != base:
                continue
            key = ri + 1 if wide else ri * w + rj + 1
            while True:
                e = table[k, 0]
                if e == 0:
                    table[k, 0] = key
                    if wide:
                        table[k, 1] = rj
                    count += 1
                    break
                if e == key and (not wide or table[k, 1] == rj):
                    break
                k = _next(k, pmask)
            cell[t] = k
            if count >= psize - 1:  # keep one empty slot: every probe sequence ends
                full[p] = True
                break
    return not full.any()


@numba.njit(cache=True, parallel=True)
def _neighbours(points, s, lim2, ilo, jlo, w, table, cell, codes, pmask, ahead):
    """Phase 2 of FastCover+ in the table layout: for each point, the first of its 4 edge
    neighbours (left, right, below, above) whose centre covers it and whose cell is occupied
    (only those can hold a disk): ``codes[t] = q + 1`` and its slot in the high 32 bits of
    ``cell[t]``, plus 8 when a later neighbour's centre covers it too (0: none)."""
    n = points.shape[0]
    mask = table.shape[0] - 1
    wide = table.shape[1] == 2
    for c in numba.prange((n + _CHUNK - 1) // _CHUNK):
        end = min(n, (c + 1) * _CHUNK)
        for t in range(c * _CHUNK, end):
            if ahead and t + ahead < end:  # the home slots a later point will look up
                fx = points[t + ahead, 0]
                fy = points[t + ahead, 1]
                fi = np.int64(np.floor(fx / s))
                fj = np.int64(np.floor(fy / s))
                for q in range(4):
                    ni = fi - 1 if q == 0 else fi + 1 if q == 1 else fi
                    nj = fj - 1 if q == 2 else fj + 1 if q == 3 else fj
                    dx = fx - (ni + 0.5) * s
                    dy = fy - (nj + 0.5) * s
                    if dx * dx + dy * dy <= lim2:
                        _prefetch(table, _home(ni - ilo, nj - jlo, mask))
            px = points[t, 0]
            py = points[t, 1]
            i = np.int64(np.floor(px / s))
            j = np.int64(np.floor(py / s))
            code = 0
            nb = np.int64(0)
            for q in range(4):
                ni = i - 1 if q == 0 else i + 1 if q == 1 else i
                nj = j - 1 if q == 2 else j + 1 if q == 3 else j
                dx = px - (ni + 0.5) * s  # the centre placed in cell (ni, nj)
                dy = py - (nj + 0.5) * s
                if dx * dx + dy * dy <= lim2:
                    if code:
                        code |= 8
                        break
                    k, present = _find(ni - ilo, nj - jlo, table, wide, w, mask, pmask)
                    if present:
                        code = q + 1
                        nb = k
            codes[t] = code
            if code:
                cell[t] |= nb << 32


@numba.njit(cache=True)
def _decide_table(points, s, lim2, plus, ilo, jlo, w, table, cell, codes, bits, need, mstart,
                  pmask, ahead):
    """The sequential decision in the table layout, over the slots found by the earlier
    phases (``cell[t]``: the point's slot, and the slot of its first covering occupied
    neighbour in the high bits): ``cell[t]`` becomes the slot of the disk serving point
    ``t``, or ``-1 - slot`` when the point places its own cell's disk; ``bits`` marks the
    slots holding a disk, ``need`` those serving a point beside the one that placed it (only
    their disk ids are looked up).  Returns the number of disks."""
    n = points.shape[0]
    mask = table.shape[0] - 1
    wide = table.shape[1] == 2
    low = np.int64(0xFFFFFFFF)
    m = 0
    for t in range(n):
        if t % _CHUNK == 0:
            mstart[t // _CHUNK] = m
        if ahead and t + ahead < n:  # the bits a later point will test (the bitmap is MBs)
            v = cell[t + ahead]
            _prefetch(bits, (v & low) >> 6)
            if plus and codes[t + ahead]:
                _prefetch(bits, v >> 38)
        v = cell[t]
        k = v & low
        if _placed(bits, k):
            _place(need, k)
            cell[t] = k
            continue
        if plus and codes[t]:
            code = codes[t]
            nb = v >> 32
            if _placed(bits, nb):
                _place(need, nb)
                cell[t] = nb
                continue
            if code & 8:  # a later covering neighbour (rare): look it up
                px = points[t, 0]
                py = points[t, 1]
                i = np.int64(np.floor(px / s))
                j = np.int64(np.floor(py / s))
                d = -1
                for q in range(code & 7, 4):
                    ni = i - 1 if q == 0 else i + 1 if q == 1 else i
                    nj = j - 1 if q == 2 else j + 1 if q == 3 else j
                    dx = px - (ni + 0.5) * s
                    dy = py - (nj + 0.5) * s
                    if dx * dx + dy * dy <= lim2:
                        slot, present = _find(ni - ilo, nj - jlo, table, wide, w, mask, pmask)
                        if present and _placed(bits, slot):
                            d = slot
                            break
                if d >= 0:
                    _place(need, d)
                    cell[t] = d
                    continue
        _place(bits, k)
        cell[t] = -1 - k
        m += 1
    return m


@numba.njit(cache=True)
def _decide_bitmap(points, s, lim2, plus, ilo, jlo, wt, bits, need, cell, mstart):
    """The sequential decision in the bitmap layout (tiles of 8 x 8 cells, ``wt`` tiles per
    tile row; a cell's index: its tile's times 64 plus its place in the tile): ``cell[t]``
    is the index of the cell whose disk serves point ``t``, or ``-1 - index`` when the point
    places its own cell's disk (``bits`` and ``need`` as in :func:`_decide_table`).  Returns
    the number of disks."""
    n = points.shape[0]
    m = 0
    for t in range(n):
        if t % _CHUNK == 0:
            mstart[t // _CHUNK] = m
        px = points[t, 0]
        py = points[t, 1]
        i = np.int64(np.floor(px / s))
        j = np.int64(np.floor(py / s))
        ri = i - ilo
        rj = j - jlo
        k = ((ri >> 3) * wt + (rj >> 3)) * 64 + (ri & 7) * 8 + (rj & 7)
        if _placed(bits, k):
            _place(need, k)
            cell[t] = k
            continue
        if plus:  # the neighbours left, right, below, above
            d = -1
            for q in range(4):
                ni = i - 1 if q == 0 else i + 1 if q == 1 else i
                nj = j - 1 if q == 2 else j + 1 if q == 3 else j
                dx = px - (ni + 0.5) * s  # the centre placed in cell (ni, nj)
                dy = py - (nj + 0.5) * s
                if dx * dx + dy * dy <= lim2:
                    fi = ni - ilo
                    fj = nj - jlo
                    nk = ((fi >> 3) * wt + (fj >> 3)) * 64 + (fi & 7) * 8 + (fj & 7)
                    if _placed(bits, nk):
                        d = nk
                        break
            if d >= 0:
                _place(need, d)
                cell[t] = d
                continue
        _place(bits, k)
        cell[t] = -1 - k
        m += 1
    return m


@numba.njit(cache=True, parallel=True)
def _number(points, s, cell, ids, need, mstart, centres):
    """Phase 4: number the disks in placement order and write their centres, each chunk of
    points from the count of disks placed before it: a placing point's ``cell[t]`` becomes
    ``-1 - disk id``, and ``ids[cell] = disk id`` where another point needs it."""
    n = points.shape[0]
    for c in numba.prange((n + _CHUNK - 1) // _CHUNK):
        m = mstart[c]
        for t in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            v = cell[t]
            if v < 0:
                if _placed(need, -1 - v):
                    ids[-1 - v] = m
                cell[t] = -1 - m
                centres[m, 0] = (np.int64(np.floor(points[t, 0] / s)) + 0.5) * s
                centres[m, 1] = (np.int64(np.floor(points[t, 1] / s)) + 0.5) * s
                m += 1


@numba.njit(cache=True, parallel=True)
def _assign(cell, ids):
    """Phase 5: the disk id serving each point (``cell`` becomes the assignment): looked up
    for the points another point's disk serves."""
    n = cell.shape[0]
    for c in numba.prange((n + _CHUNK - 1) // _CHUNK):
        for t in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            v = cell[t]
            cell[t] = ids[v] if v >= 0 else -1 - v


@numba.njit(cache=True, parallel=True)
def _scan(points, s):
    """Largest absolute coordinate (NaN if any is NaN) and the cell-index bounds, chunk by
    chunk in parallel."""
    n = points.shape[0]
    nc = (n + _CHUNK - 1) // _CHUNK
    scales = np.zeros(nc)
    bounds = np.zeros((nc, 4), np.int64)
    for c in numba.prange(nc):
        scale = 0.0
        ilo = jlo = np.int64(0)
        ihi = jhi = np.int64(-1)
        for t in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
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
            if t == c * _CHUNK:
                ilo = ihi = i
                jlo = jhi = j
            else:
                ilo = min(ilo, i)
                ihi = max(ihi, i)
                jlo = min(jlo, j)
                jhi = max(jhi, j)
        scales[c] = scale
        bounds[c, 0] = ilo
        bounds[c, 1] = ihi
        bounds[c, 2] = jlo
        bounds[c, 3] = jhi
    if nc == 0:
        return 0.0, np.int64(0), np.int64(-1), np.int64(0), np.int64(-1)
    scale = 0.0
    for c in range(nc):
        if scales[c] != scales[c]:
            scale = np.nan
            break
        scale = max(scale, scales[c])
    return (scale, bounds[:, 0].min(), bounds[:, 1].max(), bounds[:, 2].min(),
            bounds[:, 3].max())


# The bucketed table layout (FastCover+ in a large box, the default there): the hash table is
# cut into regions of _BUCKET_SLOTS consecutive slots (at most _MAX_BUCKETS, bucket ids are
# uint8), a cell's probes wrap within the region of its home slot, and the points are put in
# order of their cell's region once (a counting sort, stable: input order within a region),
# as 9-byte records (the cell, 8 bytes; its covering neighbours, 1) in the centres' buffer
# (unused until phase 5).  The insertions and the neighbour look-ups within a tile then stay
# in one region (512 KiB: a core's L2) at a time; only a neighbour across a tile edge (about
# 1 point in 7) is a random read of the table.  The records are gathered back in input order
# (in parallel, chunk by chunk) for the unchanged sequential decision.
_BUCKET_SLOTS = 1 << 16
_MAX_BUCKETS = 256
_LOW = np.int64(0xFFFFFFFF)
# Neighbour q's cell offset (q = 0..3: left, right, below, above; 4: the cell itself) and the
# first neighbour in a 4-bit set of them (4 for none).
_DI = np.array([-1, 1, 0, 0, 0], np.int64)
_DJ = np.array([0, 0, -1, 1, 0], np.int64)
_FIRST = np.array([4, 0, 1, 0, 2, 0, 1, 0, 3, 0, 1, 0, 2, 0, 1, 0], np.int64)


def _buckets(size: int) -> int:
    """Regions of the hash table in the bucketed layout: a power of two (the table's size is
    one), at most :data:`_MAX_BUCKETS`, of at least :data:`_BUCKET_SLOTS` slots where the
    table has them.  Depends on the table's size only (not on the threads)."""
    return max(1, min(_MAX_BUCKETS, size // _BUCKET_SLOTS))


@numba.njit(cache=True, parallel=True)
def _bucket_count(points, s, ilo, jlo, mask, shift, bucket, hist):
    """Each point's region (``bucket[t]``: its cell's home slot ``>> shift``) and, per chunk of
    points, how many points each region has (``hist[chunk, region]``)."""
    n = points.shape[0]
    for c in numba.prange((n + _CHUNK - 1) // _CHUNK):
        for t in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            ri = np.int64(np.floor(points[t, 0] / s)) - ilo
            rj = np.int64(np.floor(points[t, 1] / s)) - jlo
            b = _home(ri, rj, mask) >> shift
            bucket[t] = b
            hist[c, b] += 1


@numba.njit(cache=True)
def _bucket_offsets(hist, start):
    """Turn ``hist`` into each chunk's first record per region (regions in order, chunks in
    order within a region: a stable sort) and ``start[b]`` into region ``b``'s first."""
    nc, nb = hist.shape
    r = 0
    for b in range(nb):
        start[b] = r
        for c in range(nc):
            k = hist[c, b]
            hist[c, b] = r
            r += k
    start[nb] = r


@numba.njit(cache=True, parallel=True)
def _bucket_scatter(points, s, lim2, ilo, jlo, bucket, offsets, rec, covers):
    """Write each point's record at its region's next place ``r``: ``rec[r]`` its cell ``(ri,
    rj)`` as ``ri << 32 | rj``, ``covers[r]`` which of its 4 edge neighbours' centres cover
    it (left, right, below, above: bit ``q``)."""
    n = points.shape[0]
    for c in numba.prange((n + _CHUNK - 1) // _CHUNK):
        for t in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            px = points[t, 0]
            py = points[t, 1]
            i = np.int64(np.floor(px / s))
            j = np.int64(np.floor(py / s))
            bits = 0
            for q in range(4):
                dx = px - (i + _DI[q] + 0.5) * s  # the centre placed in cell (ni, nj)
                dy = py - (j + _DJ[q] + 0.5) * s
                bits |= np.int64(dx * dx + dy * dy <= lim2) << q
            b = bucket[t]
            r = offsets[c, b]
            offsets[c, b] = r + 1
            rec[r] = ((i - ilo) << 32) | (j - jlo)
            covers[r] = bits


@numba.njit(cache=True, parallel=True)
def _bucket_insert(rec, start, table, w, pmask, ahead):
    """Phase 1 of the bucketed layout, a region per task: insert each record's cell into the
    region (linear probing within it).  Returns False when a region filled up (the caller
    then takes the unbucketed table layout)."""
    nb = start.shape[0] - 1
    mask = table.shape[0] - 1
    psize = pmask + 1
    full = np.zeros(nb, np.bool_)
    for b in numba.prange(nb):
        count = 0
        end = start[b + 1]
        for r in range(start[b], end):
            if ahead and r + ahead < end:
                f = rec[r + ahead]
                _prefetch(table, _home(f >> 32, f & _LOW, mask))
            c = rec[r]
            ri = c >> 32
            rj = c & _LOW
            key = ri * w + rj + 1
            k = _home(ri, rj, mask)
            while True:
                e = table[k, 0]
                if e == 0:
                    table[k, 0] = key
                    count += 1
                    break
                if e == key:
                    break
                k = _next(k, pmask)
            if count >= psize - 1:  # keep one empty slot: every probe sequence ends
                full[b] = True
                break
    return not full.any()


@numba.njit(cache=True, parallel=True)
def _bucket_neighbours(rec, covers, start, table, w, pmask, ahead):
    """Phase 2 of the bucketed layout, a region per task: each record's own slot and the first
    of its covering edge neighbours whose cell is occupied, as :func:`_neighbours` finds it:
    ``rec[r]`` becomes ``own slot | that neighbour's slot << 32`` and ``covers[r]`` the code."""
    nb = start.shape[0] - 1
    mask = table.shape[0] - 1
    for b in numba.prange(nb):
        end = start[b + 1]
        for r in range(start[b], end):
            if ahead and r + ahead < end:
                # the home slot of a later record's first covering neighbour (its own if
                # none: no branch)
                fc = rec[r + ahead]
                q = _FIRST[covers[r + ahead]]
                _prefetch(table, _home((fc >> 32) + _DI[q], (fc & _LOW) + _DJ[q], mask))
            c = rec[r]
            ri = c >> 32
            rj = c & _LOW
            own, _ = _find(ri, rj, table, False, w, mask, pmask)
            bits = np.int64(covers[r])
            code = 0
            nb_slot = np.int64(0)
            while bits:  # the covering neighbours in order (bit q: neighbour q)
                if code:
                    code |= 8
                    break
                q = _FIRST[bits]
                bits &= bits - 1
                k, present = _find(ri + _DI[q], rj + _DJ[q], table, False, w, mask, pmask)
                if present:
                    code = q + 1
                    nb_slot = k
            rec[r] = own | (nb_slot << 32)
            covers[r] = code


@numba.njit(cache=True, parallel=True)
def _bucket_gather(rec, covers, bucket, offsets, cell):
    """Each point's record back in input order, chunk by chunk from the chunk's first record
    per region: ``cell[t]`` its slots (own, low 32 bits; neighbour's, high) and ``bucket[t]``
    (its region, no longer needed) its code: the input of :func:`_decide_table`."""
    n = cell.shape[0]
    for c in numba.prange((n + _CHUNK - 1) // _CHUNK):
        for t in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            b = bucket[t]
            r = offsets[c, b]
            offsets[c, b] = r + 1
            cell[t] = rec[r]
            bucket[t] = covers[r]


def _bucketed_plus(points, s, lim2, ilo, jlo, w, table, cell, centres, mstart, ahead):
    """FastCover+'s phases 1 to 4 in the bucketed layout: ``(disks, need)``, or None when a
    region filled up (``table`` is then cleared)."""
    n = len(points)
    size = table.shape[0]
    nb = _buckets(size)
    pmask = size // nb - 1
    bucket = np.empty(n, np.uint8)  # each point's region, then its code
    offsets = np.zeros(((n + _CHUNK - 1) // _CHUNK, nb), np.int64)
    start = np.empty(nb + 1, np.int64)
    _bucket_count(points, s, ilo, jlo, size - 1, pmask.bit_length(), bucket, offsets)
    _bucket_offsets(offsets, start)
    first = offsets.copy()  # (chunks x regions int64: 0.6 MiB at 10^7 points)
    # the records in the centres' buffer (unused until phase 5): 9 of its 16 bytes a point
    buf = centres.reshape(-1).view(np.uint8)
    rec, covers = buf[: 8 * n].view(np.int64), buf[8 * n: 9 * n]
    _bucket_scatter(points, s, lim2, ilo, jlo, bucket, offsets, rec, covers)
    if not _bucket_insert(rec, start, table, w, pmask, ahead):
        table[:] = 0
        return None
    _bucket_neighbours(rec, covers, start, table, w, pmask, ahead)
    _bucket_gather(rec, covers, bucket, first, cell)
    del rec, covers, buf, offsets, first
    bits, need = np.zeros(size >> 6, np.uint64), np.zeros(size >> 6, np.uint64)
    m = _decide_table(points, s, lim2, True, ilo, jlo, w, table, cell, bucket, bits, need,
                      mstart, pmask, ahead)
    return m, need


# Boxes of at most this many cells per point (or 2^16 cells) take the bitmap and id array.
DENSE_CELLS_PER_POINT = 8
# The hash table has the first power of two of at least 3 n / 2 slots (load at most 2/3:
# linear probing stays short; rows of 8 bytes, 8 to a cache line).


def _parts(size: int, parts: int | None) -> int:
    """Partitions of the hash table in phase 1: the largest power of two at most the number
    of numba threads (the slots a cell takes depend on it, the cover does not)."""
    if parts is None:
        parts = 1 << (max(1, numba.get_num_threads()).bit_length() - 1)
    return max(1, min(parts, size))


# Below this many points the pass runs on one thread: starting the parallel phases' threads
# costs more than they save (milliseconds on a loaded machine, for a 50-point cover).
PARALLEL_POINTS = 1 << 17


@contextlib.contextmanager
def _threads(n: int):
    """One numba thread (in this thread, restored after) for fewer than
    :data:`PARALLEL_POINTS` points."""
    before = numba.get_num_threads()
    if n < PARALLEL_POINTS and before > 1:
        numba.set_num_threads(1)
    try:
        yield
    finally:
        if numba.get_num_threads() != before:
            numba.set_num_threads(before)


def _grid_points(points: np.ndarray, radius: float, plus: bool, ahead: int = _AHEAD,
                 mode: str | None = None,
                 parts: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(centres, assignment)`` of FastCover+ (``plus``) or FastCover (see "FastCover+ at
    scale" in docs/cover.md): a parallel scan for the coordinate scale and the cell bounds;
    in the table layout, the cells' slots (phase 1, ``parts`` partitions: default one per
    thread) and for FastCover+ each point's first covering occupied neighbour (phase 2), in
    parallel; the sequential decision in input order (phase 3, on a bitmap of cells or of
    slots: a few MB); the disks numbered and their centres written, then every point's disk
    looked up, in parallel (phases 4 and 5).  ``ahead``: points ahead prefetched;
    ``mode``: ``"bitmap"``, ``"table"``, ``"wide"`` or (FastCover+) ``"buckets"`` forces
    that layout, for the tests; default the bitmap in a box of at most ``max(8 n, 2^16)``
    cells, the hash table else: for FastCover+ bucketed (phases 1 and 2 on the points put in
    order of their cell's region of the table, see :func:`_bucketed_plus`) in a box of
    fewer than 2^31 cells a side, wide keys where ``ri * W + rj`` would not fit in int64."""
    n = len(points)
    if n == 0:
        return np.empty((0, 2)), np.empty(0, np.int64)
    if n >= 2**30:  # slots and disk ids are int32
        return (_fastcover_plus_arrays if plus else _fastcover_arrays)(points, radius)
    with _threads(n):
        return _grid_layout(points, radius, plus, ahead, mode, parts)


def _grid_layout(points, radius, plus, ahead, mode, parts):
    """:func:`_grid_points` for ``n >= 1`` points, on the threads it was given."""
    points = points.view()
    points.setflags(write=False)  # the kernels are compiled for read-only points only
    n = len(points)
    s = cell_size(radius)
    scale, ilo, ihi, jlo, jhi = _scan(points, s)
    lim = radius + coverage_tolerance(radius, float(scale))
    lim2 = lim * lim
    ilo, jlo = int(ilo) - 1, int(jlo) - 1  # one empty cell of padding on each side
    h, w = int(ihi) - ilo + 2, int(jhi) - jlo + 2  # padded box, in cells
    ntiles, wt = ((h + 7) >> 3) * ((w + 7) >> 3), (w + 7) >> 3
    if mode is None:
        mode = "bitmap" if 64 * ntiles <= max(DENSE_CELLS_PER_POINT * n, 1 << 16) else "table"
        if mode == "table" and h * w >= 2**62:
            mode = "wide"
        elif mode == "table" and plus:
            mode = "buckets"
    if mode == "buckets" and max(h, w) >= 2**31:  # (ri, rj) in one int64: the table layout
        mode = "table"
    if mode == "buckets" and not plus:
        raise ValueError("mode 'buckets' is FastCover+'s")
    # every array in numpy (so large ones are backed by huge pages: page faults cost as
    # much as the pass), sized once (no growth)
    cell = np.empty(n, np.int64)  # slots, then the assignment
    centres = np.empty((n, 2), np.float64)
    mstart = np.empty((n + _CHUNK - 1) // _CHUNK, np.int64)
    if mode == "bitmap":
        bits, need = np.zeros(ntiles, np.uint64), np.zeros(ntiles, np.uint64)
        m = _decide_bitmap(points, s, lim2, plus, ilo, jlo, wt, bits, need, cell, mstart)
        del bits
        ids = np.empty(64 * ntiles, np.int32)
    else:
        size = 1 << max(12, ((3 * n + 1) // 2 - 1).bit_length())
        table = np.zeros((size, 2 if mode == "wide" else 1), np.int64)
        done = None
        if mode == "buckets":
            done = _bucketed_plus(points, s, lim2, ilo, jlo, w, table, cell, centres, mstart,
                                  ahead)
        if done is not None:
            m, need = done
        else:
            m, need = _table(points, s, lim2, plus, ilo, jlo, w, table, cell, mstart, ahead,
                             parts)
        ids = table[:, 0]  # the keys are no longer needed: the slots' disk ids
    _number(points, s, cell, ids, need, mstart, centres)
    _assign(cell, ids)
    del ids, need
    centres.resize((m, 2), refcheck=False)  # in place (the buffer is ours alone)
    return centres, cell


def _table(points, s, lim2, plus, ilo, jlo, w, table, cell, mstart, ahead, parts):
    """Phases 1 to 4 in the (unbucketed) table layout: ``(disks, need)``."""
    n = len(points)
    size = table.shape[0]
    p = _parts(size, parts)
    if not _insert_cells(points, s, ilo, jlo, w, table, cell, p, ahead):
        table[:] = 0
        p = 1
        _insert_cells(points, s, ilo, jlo, w, table, cell, p, ahead)
    pmask = size // p - 1
    codes = np.zeros(n if plus else 0, np.uint8)
    if plus:
        _neighbours(points, s, lim2, ilo, jlo, w, table, cell, codes, pmask, ahead)
    bits, need = np.zeros(size >> 6, np.uint64), np.zeros(size >> 6, np.uint64)
    m = _decide_table(points, s, lim2, plus, ilo, jlo, w, table, cell, codes, bits, need,
                      mstart, pmask, ahead)
    return m, need


def _fastcover_plus_points(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """``(centres, assignment)`` of FastCover+ (see :func:`_grid_points`)."""
    return _grid_points(points, radius, True)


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

    Runs in expected O(n) time and O(n) memory whatever the bounding box, in
    compiled phases (no comparison sort), all but the point-by-point decision in
    parallel on numba's threads from :data:`PARALLEL_POINTS` points: a scan for
    the coordinate scale and the cell bounds; in a box of more than
    ``max(8 n, 2^16)`` cells, every point's slot in an open-addressing hash
    table of the occupied cells (at least 3n/2 slots of 8 bytes) and its first
    covering occupied neighbour's, found with the points counting-sorted once
    by their cell's region of the table (up to 256 regions of 2^16 slots, so
    that the look-ups stay in a core's cache); the decision, on a bitmap of the
    placed cells (8 x 8-cell tiles, one uint64 each) or of the placed slots; then the
    disks numbered and the assignment filled in.  The result does not depend
    on the number of threads.  See docs/cover.md, "FastCover+ at scale".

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
    return CoverResult(cost=len(centres), centres=_own(centres), assignment=_own(assignment),
                       radius=radius, method="fastcover+", status=Status.FEASIBLE)


@COVER_METHODS.register("fastcover")
def fastcover(points: np.ndarray, radius: float) -> CoverResult:
    """One grid disk per occupied cell (FastCover), in order of first occupation.

    Every point is assigned to its own cell's disk.  Never fewer disks than
    :func:`fastcover_plus`, which places a subset of these.  The same compiled
    phases as :func:`fastcover_plus` without the neighbour test: O(n) whatever the box.

    References
    ----------
    A. Ghosh, B. Hicks, R. Shevchenko, SEA 2019 (FastCover).
    """
    radius = one_radius(radius, "fastcover")
    points = np.ascontiguousarray(points, dtype=np.float64)
    centres, assignment = _grid_points(points, radius, False)
    return CoverResult(cost=len(centres), centres=_own(centres), assignment=_own(assignment),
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
