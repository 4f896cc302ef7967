"""Cheap construction heuristics: nearest neighbour and greedy edge.

References
----------
D. J. Rosenkrantz, R. E. Stearns, P. M. Lewis, "An analysis of several
heuristics for the traveling salesman problem", SIAM J. Comput. 6(3), 1977.
D. S. Johnson, L. A. McGeoch, "The traveling salesman problem: a case study in
local optimization", in Local Search in Combinatorial Optimization, 1997.
"""

from __future__ import annotations

import numba
import numpy as np

from ..distances import cycle_from_neighbours
from ..unionfind import find
from .base import TOUR_METHODS, make_result, rotate_to_zero

__all__ = ["nearest_neighbour", "greedy"]


@numba.njit(cache=True)
def _nearest_neighbour(D, start):
    m = D.shape[0]
    seen = np.zeros(m, np.bool_)
    order = np.empty(m + 1, np.int64)
    cur = start
    seen[cur] = True
    order[0] = cur
    for t in range(1, m):
        best = -1
        bd = np.inf
        for v in range(m):
            if not seen[v] and D[cur, v] < bd:
                bd = D[cur, v]
                best = v
        seen[best] = True
        order[t] = best
        cur = best
    order[m] = start
    return order


@TOUR_METHODS.register("nearest-neighbour")
def nearest_neighbour(D: np.ndarray, *, points=None):
    """Nearest-neighbour tour from vertex 0 (ties to the lowest index); O(m^2).

    Guarantee: at most ``(ceil(log2 m) + 1) / 2`` times optimal (Rosenkrantz et al. 1977).
    """
    return make_result(D, _nearest_neighbour(np.ascontiguousarray(D), 0), "nearest-neighbour")


@numba.njit(cache=True)
def _greedy_edges(D, iu, ju, order):
    m = D.shape[0]
    deg = np.zeros(m, np.int64)
    parent = np.arange(m)
    adj = np.full((m, 2), -1, np.int64)
    added = 0
    for t in range(order.shape[0]):
        e = order[t]
        a, b = iu[e], ju[e]
        if deg[a] >= 2 or deg[b] >= 2:
            continue
        ra, rb = find(parent, a), find(parent, b)
        if ra == rb:
            continue
        parent[ra] = rb
        adj[a, deg[a]] = b
        adj[b, deg[b]] = a
        deg[a] += 1
        deg[b] += 1
        added += 1
        if added == m - 1:
            break
    # close the Hamiltonian path: its two ends have degree 1
    ends = np.flatnonzero(deg == 1)
    a, b = ends[0], ends[1]
    adj[a, 1] = b
    adj[b, 1] = a
    return adj


@TOUR_METHODS.register("greedy", coordinates=True)
def greedy(D: np.ndarray | None, *, points=None):
    """Greedy edge tour: add edges shortest first unless they make a vertex of degree 3
    or close a cycle early; O(m^2 log m) on the matrix ``D``.  With ``D`` None and
    ``points``, the same rule on KD-tree candidate edges
    (:func:`tourplan.tour.local_search.greedy_cycle`, O(m log m), no ``m^2`` list).

    Guarantee: at most ``(log2 m) / 2 + 1`` times optimal (Ong and Moore 1984); in
    practice 15-20 % above optimal on random uniform instances (Johnson and McGeoch 1997).
    """
    if D is None:
        from .local_search import greedy_cycle

        cycle = greedy_cycle(points)
        return make_result(None, rotate_to_zero(cycle), "greedy", points=points)
    m = len(D)
    iu, ju = np.triu_indices(m, 1)
    order = np.argsort(D[iu, ju], kind="stable")
    adj = _greedy_edges(np.ascontiguousarray(D), iu, ju, order)
    return make_result(D, cycle_from_neighbours(adj), "greedy")
