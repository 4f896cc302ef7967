"""Blossom separation for the exact TSP (:mod:`formulations.tsp`), by candidate handles.

For a handle ``H`` (a set of locations) and an odd set ``F`` of edges leaving
it, every tour satisfies the blossom inequality

    x(E(H)) + x(F) <= |H| + (|F| - 1) / 2

(half the degree equations of ``H`` plus ``x_e <= 1`` on ``F``, rounded down:
a Chvatal-Gomory cut, valid whether or not the edges of ``F`` share ends; with
pairwise disjoint edges it is the comb with two-location teeth, a facet).  By
the degree equations its violation is half of ``1 - x(delta(H) \\ F) - sum_F
(1 - x_e)``,
so for a given handle the best ``F`` takes the crossing edges with
``x_e > 1/2``, and when that number is even, flips the crossing edge with
``x_e`` nearest to 1/2 (Padberg and Rao's observation, used by the exact
separation of Letchford, Reinelt and Theis).  :func:`blossoms` evaluates that
on many candidate handles, cheaply:

- the connected components of the fractional edges ``0 < x_e < 1`` (the
  handles of Padberg and Hong's fast heuristic, which also insists on teeth
  at 1 and disjoint);
- the components of the edges with ``0 < x_e < t`` for thresholds ``t``
  from 1/2 up (handles whose teeth are near 1 rather than at 1);
- the components of the edges with ``x_e >= t`` for a few thresholds ``t``
  strictly below 1 (nested handles, joined through near-integral edges);
- each of those grown or shrunk by one location at a time, greedily, while
  the violation increases (Grotschel and Holland's improvement step).

Only the violated inequalities are returned, each once.

References
----------
M. W. Padberg, M. R. Rao, "Odd minimum cut-sets and b-matchings", Math.
Oper. Res. 7(1), 1982.
M. W. Padberg, S. Hong, "On the symmetric travelling salesman problem: a
computational study", Math. Program. Study 12, 1980.
M. Grotschel, O. Holland, "Solution of large-scale symmetric travelling
salesman problems", Math. Program. 51, 1991.
A. N. Letchford, G. Reinelt, D. O. Theis, "Odd minimum cut sets and
b-matchings revisited", SIAM J. Discrete Math. 22(4), 2008.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["blossoms", "blossom_violation"]

_THRESHOLDS = (0.3, 0.5, 0.7, 0.9)


def blossom_violation(H: np.ndarray, ei, ej, x) -> tuple[float, np.ndarray]:
    """The largest violation of a blossom with handle ``H`` and its edge set ``F``.

    Returns ``(violation, F)``: ``F`` the indices (into ``ei, ej, x``) of an odd
    set of edges leaving ``H``, and ``violation = (1 - x(delta(H) \\ F) - sum_F
    (1 - x_e)) / 2``, which is ``x(E(H)) + x(F) - |H| - (|F| - 1) / 2`` when ``x``
    meets the degree equations (positive when ``x`` violates the inequality).
    With no edge leaving ``H`` the violation is ``-inf``.
    """
    cross = np.flatnonzero(H[ei] != H[ej])
    if len(cross) == 0:
        return -np.inf, cross
    xc = x[cross]
    big = xc > 0.5
    cost = np.where(big, 1.0 - xc, xc)
    if big.sum() % 2 == 0:
        flip = int(np.argmin(np.abs(1.0 - 2.0 * xc)))
        big[flip] = ~big[flip]
        cost[flip] = 1.0 - cost[flip]
    return 0.5 * float(1.0 - cost.sum()), cross[big]


@numba.njit(cache=True)
def _value(H, ei, ej, x):
    """:func:`blossom_violation`'s value, compiled (no edge set)."""
    total = 0.0
    nbig = 0
    nearest = np.inf
    crossing = False
    for k in range(len(ei)):
        if H[ei[k]] != H[ej[k]]:
            crossing = True
            xk = x[k]
            if xk > 0.5:
                total += 1.0 - xk
                nbig += 1
            else:
                total += xk
            d = abs(1.0 - 2.0 * xk)
            if d < nearest:
                nearest = d
    if not crossing:
        return -np.inf
    if nbig % 2 == 0:  # flip the edge nearest to 1/2: its cost rises by |1 - 2 x_e|
        total += nearest
    return 0.5 * (1.0 - total)


@numba.njit(cache=True)
def _grow(H, ei, ej, x, best, rounds):
    """Move single locations across the border of ``H`` (in place) while the violation
    increases; returns the violation reached."""
    m = len(H)
    size = 0
    for v in range(m):
        size += H[v]
    border = np.zeros(m, np.bool_)
    for _ in range(rounds):
        border[:] = False
        for k in range(len(ei)):
            if H[ei[k]] != H[ej[k]]:
                border[ei[k]] = True
                border[ej[k]] = True
        improved = False
        for v in range(m):
            if not border[v]:
                continue
            new = size - 1 if H[v] else size + 1
            if new < 3 or new > m - 3:
                continue
            H[v] = not H[v]
            value = _value(H, ei, ej, x)
            if value > best + 1e-9:
                best = value
                size = new
                improved = True
            else:
                H[v] = not H[v]
        if not improved:
            break
    return best


def blossoms(m: int, ei, ej, x, *, tol: float = 1e-6,
             limit: int = 200) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Violated blossom inequalities for the LP solution ``x`` on the edges ``(ei, ej)``.

    Returns up to ``limit`` triples ``(H, F, violation)``, most violated first:
    ``H`` a boolean mask of the handle (3 <= ``|H|`` <= m - 3), ``F`` the
    indices of the odd edge set; the inequality is ``x(E(H)) + x(F) <= |H| +
    (|F| - 1) / 2`` and ``violation > tol``.
    """
    ei = np.asarray(ei)
    ej = np.asarray(ej)
    x = np.asarray(x, dtype=float)
    keep = x > tol
    ei, ej, x, index = ei[keep], ej[keep], x[keep], np.flatnonzero(keep)
    masks = []
    frac = x < 1 - tol
    bands = [frac] + [x < t for t in _THRESHOLDS if t >= 0.5]
    for sel in bands + [x >= t for t in _THRESHOLDS]:
        if not sel.any():
            continue
        g = csr_matrix((np.ones(int(sel.sum())), (ei[sel], ej[sel])), shape=(m, m))
        ncomp, labels = connected_components(g, directed=False)
        touched = np.zeros(m, dtype=bool)
        touched[ei[sel]] = touched[ej[sel]] = True
        for c in np.unique(labels[touched]).tolist():
            H = labels == c
            if 3 <= H.sum() <= m - 3:
                masks.append(H)
    seen: set[bytes] = set()
    found: dict[bytes, tuple[np.ndarray, np.ndarray, float]] = {}
    for H in masks:
        key = np.packbits(H).tobytes()
        if key in seen:
            continue
        seen.add(key)
        value = _value(H, ei, ej, x)
        if value > -0.25:  # a handle far from violated is not worth the greedy moves
            H = H.copy()
            value = _grow(H, ei, ej, x, value, 8)
        if value <= tol:
            continue
        if H.sum() * 2 > m:  # the same inequality on the smaller side (same crossing edges)
            H = ~H
        key = np.packbits(H).tobytes()
        if key in found:
            continue
        _, F = blossom_violation(H, ei, ej, x)
        found[key] = (H, index[F], value)
    out = sorted(found.values(), key=lambda t: -t[2])
    return out[:limit]
