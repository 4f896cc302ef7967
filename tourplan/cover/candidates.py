"""Exact candidate centres for the unit disk cover, shared by the ILP, the LP bound and greedy.

Some optimal cover of a point set ``P`` by disks of radius ``r`` uses only
disks that are centred on a point of ``P`` or have two points of ``P`` on
their boundary: any disk of an optimal cover can be translated, keeping the
points it covers, until two of them lie on its boundary (or, if it covers a
single point, be centred on it).  The *candidate centres* are therefore

* every point of ``P``, and
* for every pair ``p, q`` with ``|p - q| <= 2r``, the centres of the two
  radius-``r`` circles through ``p`` and ``q`` (one, the midpoint, when
  ``|p - q| = 2r``),

and the set-cover problem over them has the same optimum as the geometric
problem.

With per-POI radii (POI ``p_i`` served from within ``r_i``) the same holds
with the intersection points of the circles ``|x - p_i| = r_i`` and
``|x - p_j| = r_j`` as the pair candidates: the points a disk centre ``c``
serves, ``S``, are served from anywhere in the convex region
``R_S = {x : |x - p_i| <= r_i, i in S}``; its boundary is made of arcs of
those circles, so either it has a vertex, an intersection point of two of
them, or it is one whole disk ``|x - p_i| <= r_i``, which holds its centre
``p_i``.  Either way a candidate serves all of ``S``.  A pair whose circles do
not meet because one disk lies inside the other gives the smaller disk's
centre instead (already a candidate).  A POI repeated with different radii
keeps its smallest.

This module builds them and reduces the set cover:

* **duplicates**: repeated POIs are merged before anything else (their pair
  has no circle), and centres closer than a quarter of the coverage
  tolerance are merged, keeping the first (POI centres come first);
* **coverage**: candidate ``c`` covers POI ``p`` when
  ``hypot(p - c) <= r + coverage_tolerance(r, scale)`` with ``scale`` the
  largest absolute POI coordinate, the test and tolerance of
  :func:`tourplan.cover.check_cover` (see :mod:`tourplan.geometry`); the two
  POIs defining a candidate lie on its boundary up to rounding, which the
  tolerance absorbs;
* **domination**: a candidate whose covered set is a subset of another's is
  dropped (of equal sets the first is kept); this never changes the set-cover
  optimum nor its LP relaxation;
* **components**: POIs at distance ``<= 2 (r + tol)`` are joined (a
  ``cKDTree`` pair query); no disk covers POIs of two components, so each
  connected component is an independent set-cover problem.

References
----------
D. S. Hochbaum, W. Maass, "Approximation schemes for covering and packing
problems in image processing and VLSI", J. ACM 32(1), 1985, pp. 130-136.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..deadline import Deadline
from ..geometry import coordinate_scale, coverage_tolerance, radius_text

__all__ = ["CandidateSet", "build", "pair_centres", "close_pairs", "cover_lists",
           "distinct_points", "disk_pairs", "estimate_entries", "MAX_ENTRIES",
           "dominated", "pois_tolerance", "csr_rows", "transpose"]


def pois_tolerance(points: np.ndarray, radius: float | np.ndarray) -> float | np.ndarray:
    """The coverage tolerance used for ``points``: scale = their largest absolute coordinate.

    With per-POI radii (an ``(n,)`` array) it is one tolerance per POI.

    :func:`tourplan.cover.check_cover` takes the scale over the points *and* the
    chosen centres, so its tolerance is never smaller than this one: every
    candidate counted as covering a point here passes that check.
    """
    return coverage_tolerance(radius, coordinate_scale(points))


def close_pairs(points: np.ndarray, limit: float) -> np.ndarray:
    """``(p, 2)`` index pairs ``i < j`` with ``|points[i] - points[j]| <= limit``, sorted."""
    if len(points) < 2:
        return np.empty((0, 2), dtype=np.int64)
    pairs = cKDTree(points).query_pairs(limit, output_type="ndarray").astype(np.int64)
    if len(pairs) == 0:
        return np.empty((0, 2), dtype=np.int64)
    pairs.sort(axis=1)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order]


MAX_ENTRIES = 3e7
"""Candidate-cover entries above which the candidate set is not built (about 1 GB at peak)."""


def estimate_entries(points: np.ndarray, radius: float) -> float:
    """About how many (candidate, covered POI) entries the candidate set of ``points`` holds.

    ``n + 2 p2`` candidates (``p2`` pairs within ``2 r``), each covering about
    as many POIs as a POI has within ``r`` (``1 + 2 p1 / n``): two KD-tree pair
    counts, which take milliseconds even where building takes minutes.
    """
    n = len(points)
    tree = cKDTree(points)
    radius = float(np.max(radius))  # per-POI radii: an overestimate from the largest
    p2 = (float(tree.count_neighbors(tree, 2.0 * radius)) - n) / 2
    p1 = (float(tree.count_neighbors(tree, radius)) - n) / 2
    return (n + 2 * p2) * (1 + 2 * p1 / n)


def distinct_points(points: np.ndarray, radius: float | np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, float | np.ndarray]:
    """``(pts, inverse, radius)``: the distinct points in order of first appearance, the index
    into ``pts`` of every input point, and the radius of each distinct point.

    A point repeated with different per-POI radii keeps its smallest: a disk
    serving it must reach that far only.  One radius stays one number.
    """
    pts_all = np.ascontiguousarray(points, dtype=np.float64)
    uniq, first, inverse = np.unique(pts_all, axis=0, return_index=True, return_inverse=True)
    # keep the distinct POIs in order of first appearance: deterministic and input-ordered
    order = np.argsort(first, kind="stable")
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    pts = np.ascontiguousarray(uniq[order])
    inverse = rank[inverse.reshape(-1)]
    if np.ndim(radius):
        r_all = np.asarray(radius, dtype=float)
        radius = np.full(len(pts), np.inf)
        np.minimum.at(radius, inverse, r_all)
    return pts, inverse, radius


def disk_pairs(points: np.ndarray, radius: float | np.ndarray,
               tol: float | np.ndarray) -> np.ndarray:
    """The pairs ``i < j`` (sorted) of distinct points whose disks meet: ``|p_i - p_j| <=
    r_i + tol_i + r_j + tol_j`` (``2 (r + tol)`` for one radius), as :func:`close_pairs`."""
    lim = radius + tol
    pairs = close_pairs(points, 2.0 * float(np.max(lim)))
    if np.ndim(lim) and len(pairs):
        gap = np.hypot(*(points[pairs[:, 0]] - points[pairs[:, 1]]).T)
        pairs = pairs[gap <= lim[pairs[:, 0]] + lim[pairs[:, 1]]]
    return pairs


def pair_centres(points: np.ndarray, pairs: np.ndarray,
                 radius: float | np.ndarray) -> np.ndarray:
    """Centres of the radius-``radius`` circles through each pair: ``(2 p, 2)``.

    Row ``2 k`` and ``2 k + 1`` are the two centres of pair ``k`` (equal when
    the pair is ``2 r`` or more apart, where the midpoint is used).  The height
    ``h = sqrt(r^2 - (d/2)^2)`` is computed as ``sqrt((r - d/2)(r + d/2))``,
    which keeps the distance from the centre to both points within a few
    ulps of ``r`` even when ``h`` itself is ill-conditioned (``d`` close to
    ``2 r``).  Pairs of identical points must not be passed.

    With per-POI radii (``radius[i]`` for point ``i``) they are the two
    intersection points of the circles of radius ``r_i`` about ``p`` and
    ``r_j`` about ``q``: at ``a = (d^2 + r_i^2 - r_j^2) / (2 d)`` from ``p``
    along ``pq`` and ``h = sqrt((r_i - a)(r_i + a))`` off it (``a`` clipped to
    ``[-r_i, r_i]``, so circles just apart meet at one point).  When one circle
    lies inside the other they do not meet; both rows are then the centre of
    the smaller disk, which covers both points, so the set of candidates still
    holds an optimal cover (see :func:`build`).
    """
    p = points[pairs[:, 0]]
    q = points[pairs[:, 1]]
    diff = q - p
    d = np.hypot(diff[:, 0], diff[:, 1])
    if np.ndim(radius) == 0:
        mid = 0.5 * (p + q)
        half = 0.5 * d
        h = np.sqrt(np.maximum((radius - half) * (radius + half), 0.0))
    else:
        ri, rj = radius[pairs[:, 0]], radius[pairs[:, 1]]
        a = np.clip((d * d + (ri - rj) * (ri + rj)) / (2.0 * d), -ri, ri)
        mid = p + diff * (a / d)[:, None]
        h = np.sqrt(np.maximum((ri - a) * (ri + a), 0.0))
        inside = d <= np.abs(ri - rj)
        mid[inside] = np.where((ri < rj)[inside, None], p[inside], q[inside])
        h[inside] = 0.0
    # unit normal to pq, scaled by h
    nx = -diff[:, 1] / d * h
    ny = diff[:, 0] / d * h
    out = np.empty((2 * len(pairs), 2))
    out[0::2, 0] = mid[:, 0] + nx
    out[0::2, 1] = mid[:, 1] + ny
    out[1::2, 0] = mid[:, 0] - nx
    out[1::2, 1] = mid[:, 1] - ny
    return out


def _dedup_centres(centres: np.ndarray, quantum: float) -> np.ndarray:
    """Indices of the first centre in each cell of a ``quantum`` grid (in input order)."""
    keys = np.floor(centres / quantum).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def cover_lists(points: np.ndarray, centres: np.ndarray, radius: float | np.ndarray,
                tol: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CSR ``(indptr, indices)`` of the POIs each centre covers (sorted, within ``r + tol``).

    ``radius`` and ``tol`` are one number or one per point.  The KD-tree query
    is a superset; the final test is the exact expression of
    :func:`tourplan.cover.check_cover`, so both always agree.
    """
    m = len(centres)
    if m == 0:
        return np.zeros(1, dtype=np.int64), np.empty(0, dtype=np.int64)
    lim = radius + tol
    reach = float(np.max(lim))
    tc = cKDTree(centres)
    tp_ = cKDTree(points)
    sdm = tc.sparse_distance_matrix(tp_, reach * (1 + 1e-9) + float(np.max(tol)),
                                    output_type="ndarray")
    ci = sdm["i"].astype(np.int64)
    pj = sdm["j"].astype(np.int64)
    diff = points[pj] - centres[ci]
    keep = np.hypot(diff[:, 0], diff[:, 1]) <= (lim if np.ndim(lim) == 0 else lim[pj])
    ci, pj = ci[keep], pj[keep]
    order = np.lexsort((pj, ci))
    ci, pj = ci[order], pj[order]
    indptr = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(np.bincount(ci, minlength=m), out=indptr[1:])
    return indptr, pj


def csr_rows(indptr: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entries of the CSR rows ``rows``: ``(k, pos)``, entry ``indices[pos[t]]`` in ``rows[k[t]]``.

    Rows are taken in the given order, entries in stored order.
    """
    rows = np.asarray(rows, dtype=np.int64)
    sizes = np.diff(indptr)[rows]
    k = np.repeat(np.arange(len(rows)), sizes)
    ends = np.cumsum(sizes)
    pos = np.repeat(indptr[rows] - (ends - sizes), sizes) + np.arange(ends[-1] if len(ends) else 0)
    return k, pos


def transpose(indptr: np.ndarray, indices: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR transpose (scipy's): for each of the ``n`` POIs, the sorted candidates covering it."""
    m = len(indptr) - 1
    a = csr_matrix((np.ones(len(indices), dtype=np.int8), indices, indptr), shape=(m, n))
    t = a.T.tocsr()
    t.sort_indices()
    return t.indptr.astype(np.int64), t.indices.astype(np.int64)


@numba.njit(cache=True)
def _dominated_kernel(indptr, indices, tptr, tind):
    m = len(indptr) - 1
    out = np.zeros(m, np.bool_)
    for c in range(m):
        a0, a1 = indptr[c], indptr[c + 1]
        sc = a1 - a0
        if sc == 0:
            out[c] = True
            continue
        # any superset of S_c covers its rarest point: scan only that point's candidates
        best = indices[a0]
        bestn = tptr[best + 1] - tptr[best]
        for t in range(a0 + 1, a1):
            p = indices[t]
            k = tptr[p + 1] - tptr[p]
            if k < bestn:
                best, bestn = p, k
        for t in range(tptr[best], tptr[best + 1]):
            d = tind[t]
            if d == c:
                continue
            b0, b1 = indptr[d], indptr[d + 1]
            sd = b1 - b0
            if sd < sc or (sd == sc and d > c):
                continue
            # is S_c a subset of S_d?  both sorted
            i, j = a0, b0
            while i < a1 and j < b1:
                if indices[j] < indices[i]:
                    j += 1
                elif indices[j] == indices[i]:
                    i += 1
                    j += 1
                else:
                    break
            if i == a1:
                out[c] = True
                break
    return out


def dominated(indptr: np.ndarray, indices: np.ndarray, n: int) -> np.ndarray:
    """Boolean mask of candidates covering nothing, or a subset of another candidate's set.

    Of candidates with equal sets all but the first are marked.  The relation
    is a strict order, so every marked candidate's set lies inside some
    unmarked one: dropping the marked candidates keeps the set-cover optimum.
    """
    tptr, tind = transpose(indptr, indices, n)
    return _dominated_kernel(indptr, indices, tptr, tind)


@dataclass(frozen=True, eq=False)
class CandidateSet:
    """Reduced set-cover instance of a unit disk cover problem.

    Attributes
    ----------
    points
        ``(u, 2)`` distinct POIs (duplicates merged).
    inverse
        ``(n,)`` index into ``points`` of each input POI.
    radius, tol
        Disk radius and coverage tolerance (:func:`pois_tolerance`): numbers,
        or one per distinct POI with per-POI radii.
    centres
        ``(m, 2)`` kept candidate centres, grouped by component (ascending), in
        generation order inside a component: POI centres, then pair centres.
    indptr, indices
        CSR: ``indices[indptr[c]:indptr[c + 1]]`` are the (sorted) distinct POIs
        candidate ``c`` covers.
    labels
        ``(u,)`` component of each distinct POI; components are numbered by
        their smallest POI index.
    comp_cands
        ``(k + 1,)``: the candidates of component ``i`` are
        ``comp_cands[i]:comp_cands[i + 1]``.
    pairs
        ``(p, 2)`` POI pairs at distance ``<= 2 (r + tol)`` (the edges of the
        component graph).
    n_generated
        Candidates generated before deduplication and domination.
    """

    points: np.ndarray
    inverse: np.ndarray
    radius: float | np.ndarray
    tol: float | np.ndarray
    centres: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    labels: np.ndarray
    comp_cands: np.ndarray
    pairs: np.ndarray
    n_generated: int

    def __repr__(self) -> str:
        # one line: sizes, not arrays
        return (f"CandidateSet({len(self.inverse)} POIs ({len(self.points)} distinct), radius "
                f"{radius_text(self.radius)}, {len(self.centres)} candidates of {self.n_generated} "
                f"generated, {len(self.indices)} cover entries, {self.n_components} components)")

    @property
    def n_components(self) -> int:
        """Number of connected components."""
        return len(self.comp_cands) - 1

    def comp_points(self) -> list[np.ndarray]:
        """Distinct-POI indices of each component, ascending."""
        order = np.argsort(self.labels, kind="stable")
        cuts = np.cumsum(np.bincount(self.labels, minlength=self.n_components))[:-1]
        return np.split(order, cuts)

    def submatrix(self, comp: int, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CSR of component ``comp``'s candidates with POIs renumbered ``0..len(pts)-1``.

        ``pts`` are the component's distinct POIs, ascending (from :meth:`comp_points`).
        """
        c0, c1 = self.comp_cands[comp], self.comp_cands[comp + 1]
        a0, a1 = self.indptr[c0], self.indptr[c1]
        local = np.searchsorted(pts, self.indices[a0:a1])
        return self.indptr[c0:c1 + 1] - a0, local

    def assign(self, chosen: np.ndarray) -> np.ndarray:
        """For each *input* POI, the position in ``chosen`` of the nearest chosen covering centre.

        Raises RuntimeError if some POI is covered by no chosen candidate.
        """
        chosen = np.asarray(chosen, dtype=np.int64)
        k, pos = csr_rows(self.indptr, chosen)
        pts = self.indices[pos]
        diff = self.points[pts] - self.centres[chosen[k]]
        d = np.hypot(diff[:, 0], diff[:, 1])
        # per POI the nearest covering centre, the first chosen on ties
        order = np.lexsort((k, d, pts))
        head = np.ones(len(order), dtype=bool)
        head[1:] = pts[order][1:] != pts[order][:-1]
        best = np.full(len(self.points), -1, dtype=np.int64)
        best[pts[order][head]] = k[order][head]
        if (best < 0).any():
            i = int(np.flatnonzero(best < 0)[0])
            raise RuntimeError(f"chosen candidates leave point {tuple(self.points[i])} uncovered")
        return best[self.inverse]


def build(points: np.ndarray, radius: float, *, reduce: bool = True,
          deadline: Deadline | None = None) -> CandidateSet:
    """Candidate centres of ``points`` for radius ``radius``, deduplicated and reduced.

    Parameters
    ----------
    points
        ``(n, 2)`` validated finite points, ``n >= 1``.
    radius
        Disk radius ``r > 0``.
    reduce
        Drop dominated candidates (default).  Without it every deduplicated
        candidate covering at least one POI is kept (for tests and the LP over
        the unreduced set).
    deadline
        Optional :class:`~tourplan.deadline.Deadline`, checked between the
        phases (pairs, centres, cover lists, dominance, components).

    Returns
    -------
    CandidateSet

    Raises
    ------
    DeadlineExpired
        When ``deadline`` has passed at one of its checks (the caller falls back
        to a heuristic cover).
    """
    check = (lambda: None) if deadline is None else deadline.check
    pts, inverse, radius = distinct_points(points, radius)
    u = len(pts)
    tol = pois_tolerance(pts, radius)

    check()
    pairs = disk_pairs(pts, radius, tol)
    check()
    centres = np.concatenate([pts, pair_centres(pts, pairs, radius)]) if len(pairs) else pts.copy()
    n_generated = len(centres)
    keep = _dedup_centres(centres, float(np.min(tol)) / 4.0)
    centres = centres[keep]

    check()
    indptr, indices = cover_lists(pts, centres, radius, tol)
    check()
    if reduce:
        alive = ~dominated(indptr, indices, u)
    else:
        alive = np.diff(indptr) > 0
    check()

    if len(pairs):
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(u, u))
        _, raw = connected_components(graph, directed=False)
    else:
        raw = np.arange(u)
    # renumber components by smallest POI index
    _, firstp, labels = np.unique(raw, return_index=True, return_inverse=True)
    relabel = np.empty(len(firstp), dtype=np.int64)
    relabel[np.argsort(firstp, kind="stable")] = np.arange(len(firstp))
    labels = relabel[labels.reshape(-1)]

    cand = np.flatnonzero(alive)
    cand_comp = labels[indices[indptr[cand]]]
    cand = cand[np.argsort(cand_comp, kind="stable")]
    ncomp = len(firstp)
    comp_cands = np.zeros(ncomp + 1, dtype=np.int64)
    np.cumsum(np.bincount(cand_comp, minlength=ncomp), out=comp_cands[1:])

    new_ptr = np.zeros(len(cand) + 1, dtype=np.int64)
    np.cumsum(np.diff(indptr)[cand], out=new_ptr[1:])
    _, gather = csr_rows(indptr, cand)
    return CandidateSet(points=pts, inverse=inverse, radius=radius, tol=tol,
                        centres=centres[cand], indptr=new_ptr, indices=indices[gather],
                        labels=labels, comp_cands=comp_cands, pairs=pairs,
                        n_generated=n_generated)
