"""FastCover++: FastCover+ followed by merging neighbouring disks whose points fit in one disk.

References
----------
A. Ghosh, B. Hicks, R. Shevchenko, "Unit disk cover for massive point sets",
SEA 2019, LNCS 11544, pp. 142-157 (FastCover++).

E. Welzl, "Smallest enclosing disks (balls and ellipsoids)", New Results and
New Trends in Computer Science, LNCS 555, 1991, pp. 359-370.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.spatial import cKDTree

from ..results import CoverResult, Status
from ..unionfind import find
from .base import COVER_METHODS, one_radius
from .candidates import pois_tolerance
from .grid import fastcover_plus

__all__ = ["fastcover_plus_plus", "enclosing_circle"]


@numba.njit(cache=True)
def _circle2(ax, ay, bx, by):
    cx = 0.5 * (ax + bx)
    cy = 0.5 * (ay + by)
    return cx, cy, 0.5 * np.hypot(ax - bx, ay - by)


@numba.njit(cache=True)
def _circle3(ax, ay, bx, by, cx, cy):
    bxr, byr = bx - ax, by - ay
    cxr, cyr = cx - ax, cy - ay
    d = 2.0 * (bxr * cyr - byr * cxr)
    if d == 0.0:
        # collinear (rounding): the circle on the farthest pair
        x1, y1, r1 = _circle2(ax, ay, bx, by)
        x2, y2, r2 = _circle2(ax, ay, cx, cy)
        x3, y3, r3 = _circle2(bx, by, cx, cy)
        if r1 >= r2 and r1 >= r3:
            return x1, y1, r1
        if r2 >= r3:
            return x2, y2, r2
        return x3, y3, r3
    b2 = bxr * bxr + byr * byr
    c2 = cxr * cxr + cyr * cyr
    ux = (cyr * b2 - byr * c2) / d
    uy = (bxr * c2 - cxr * b2) / d
    return ax + ux, ay + uy, np.hypot(ux, uy)


@numba.njit(cache=True)
def _inside(x, y, cx, cy, r):
    return np.hypot(x - cx, y - cy) <= r * (1.0 + 1e-12)


@numba.njit(cache=True)
def _mec(xs, ys, k):
    """Smallest circle enclosing ``(xs[:k], ys[:k])``: Welzl's incremental form (no shuffle:
    the groups are small, the cubic worst case is irrelevant and the result deterministic)."""
    cx, cy, r = xs[0], ys[0], 0.0
    for i in range(1, k):
        if _inside(xs[i], ys[i], cx, cy, r):
            continue
        cx, cy, r = xs[i], ys[i], 0.0
        for j in range(i):
            if _inside(xs[j], ys[j], cx, cy, r):
                continue
            cx, cy, r = _circle2(xs[i], ys[i], xs[j], ys[j])
            for q in range(j):
                if not _inside(xs[q], ys[q], cx, cy, r):
                    cx, cy, r = _circle3(xs[i], ys[i], xs[j], ys[j], xs[q], ys[q])
    return cx, cy, r


def enclosing_circle(points: np.ndarray) -> tuple[float, float, float]:
    """Centre ``(x, y)`` and radius of the smallest circle enclosing ``points`` (``k >= 1``)."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    return _mec(p[:, 0].copy(), p[:, 1].copy(), len(p))


@numba.njit(cache=True)
def _merge_kernel(points, head, nxt, tail, centres, pairs, radius, lim):
    """Greedy merging over ``pairs`` (in order).  Groups are linked lists of points
    (``head``/``nxt``/``tail``); a merge is accepted when all points of both groups lie within
    ``lim`` of one centre: the bounding-box centre if the box diagonal is at most ``2 r``, else
    the smallest enclosing circle's centre."""
    m = len(head)
    parent = np.arange(m)
    bufx = np.empty(len(points), np.float64)
    bufy = np.empty(len(points), np.float64)
    lim2 = lim * lim
    for t in range(len(pairs)):
        a = find(parent, pairs[t, 0])
        b = find(parent, pairs[t, 1])
        if a == b:
            continue
        k = 0
        xmin = ymin = np.inf
        xmax = ymax = -np.inf
        for g in (a, b):
            p = head[g]
            while p >= 0:
                x, y = points[p, 0], points[p, 1]
                bufx[k] = x
                bufy[k] = y
                k += 1
                xmin, xmax = min(xmin, x), max(xmax, x)
                ymin, ymax = min(ymin, y), max(ymax, y)
                p = nxt[p]
        wx, wy = xmax - xmin, ymax - ymin
        if wx > 2.0 * lim or wy > 2.0 * lim:
            continue
        if wx * wx + wy * wy <= 4.0 * radius * radius:
            cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        else:
            cx, cy, rr = _mec(bufx, bufy, k)
            if rr > lim:
                continue
        ok = True
        for q in range(k):
            dx, dy = bufx[q] - cx, bufy[q] - cy
            if dx * dx + dy * dy > lim2:
                ok = False
                break
        if not ok:
            continue
        # merge b into a (keep the lower index as the root: output order follows it)
        if b < a:
            a, b = b, a
        parent[b] = a
        nxt[tail[a]] = head[b]
        tail[a] = tail[b]
        head[b] = -1
        centres[a, 0] = cx
        centres[a, 1] = cy
    return parent


@COVER_METHODS.register("fastcover++")
def fastcover_plus_plus(points: np.ndarray, radius: float) -> CoverResult:
    """FastCover+ followed by merging neighbouring disks whose points fit in one disk.

    Starts from :func:`~tourplan.cover.grid.fastcover_plus`.  Then, for every
    pair of its disks whose centres are less than ``4 r`` apart (the only
    pairs whose points can fit in one disk), in order of increasing centre
    distance, the two current groups of points are merged into one disk when
    they fit in one: centred at their bounding box's centre if its diagonal is
    at most ``2 r`` (the SEA 2019 test), else at their smallest enclosing
    circle's centre (Welzl) if that circle's radius is at most ``r``.  Merged
    groups can merge again.  Every accepted centre is checked against all its
    points with the coverage tolerance of :mod:`tourplan.geometry`.

    Guarantee: never more disks than FastCover+, hence FastCover+'s worst-case
    factor; no better factor is claimed for the merging ("2.7 in practice"
    in the paper is an observation, not a bound).

    Returns
    -------
    CoverResult
        Status FEASIBLE, no bound.  Centres in order of their first
        FastCover+ disk.

    References
    ----------
    A. Ghosh, B. Hicks, R. Shevchenko, SEA 2019 (FastCover++, which merges on
    the bounding-box test only and with the 8 neighbouring cells); E. Welzl,
    LNCS 555, 1991 (smallest enclosing circle).
    """
    radius = one_radius(radius, "fastcover++")
    points = np.ascontiguousarray(points, dtype=np.float64)
    base = fastcover_plus(points, radius)
    m = len(base.centres)
    a = np.asarray(base.assignment, dtype=np.int64)
    n = len(points)
    # linked list of points per disk, in input order (every FastCover+ disk has a point)
    order = np.argsort(a, kind="stable")
    cuts = np.searchsorted(a[order], np.arange(m + 1))
    head = order[cuts[:-1]]
    tail = order[cuts[1:] - 1]
    nxt = np.full(n, -1, dtype=np.int64)
    nxt[order[:-1]] = order[1:]
    nxt[tail] = -1
    centres = np.array(base.centres, dtype=np.float64)
    tol = pois_tolerance(points, radius)
    # candidate pairs (i < j), nearest first, ties by index
    pairs = cKDTree(centres).query_pairs(4.0 * (radius + tol), output_type="ndarray")
    pairs = pairs.astype(np.int64).reshape(-1, 2)
    d = np.hypot(*(centres[pairs[:, 0]] - centres[pairs[:, 1]]).T)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0], d))]
    parent = _merge_kernel(points, head, nxt, tail, centres, pairs, radius, radius + tol)
    # path-compressed parents may be stale: resolve every disk to its root (pointer jumping)
    root_of = parent.copy()
    while not np.array_equal(root_of, root_of[root_of]):
        root_of = root_of[root_of]
    roots = np.flatnonzero(root_of == np.arange(m))
    rank = np.full(m, -1, dtype=np.int64)
    rank[roots] = np.arange(len(roots))
    return CoverResult(cost=len(roots), centres=centres[roots], assignment=rank[root_of[a]],
                       radius=radius, method="fastcover++", status=Status.FEASIBLE)
