"""Christofides' algorithm (the paper's Algorithm 2).

Minimum spanning tree (Prim, straight from the distance matrix), a
minimum-weight perfect matching on its odd-degree vertices (rustworkx's
blossom algorithm, on integer-scaled weights), an Euler circuit of the union
(Hierholzer) and shortcutting of repeated vertices.

References
----------
N. Christofides, "Worst-case analysis of a new heuristic for the travelling
salesman problem", Report 388, GSIA, Carnegie-Mellon University, 1976.
J. Edmonds, "Paths, trees, and flowers", Canad. J. Math. 17, 1965.
"""

from __future__ import annotations

import numba
import numpy as np
import rustworkx as rx

from .base import TOUR_METHODS, make_result

__all__ = ["christofides", "spanning_tree", "min_weight_perfect_matching", "euler_circuit"]

# Matching weights are integers: distances are scaled so the largest is this.
_WEIGHT_SCALE = 1 << 40


@numba.njit(cache=True)
def _prim(D):
    m = D.shape[0]
    in_tree = np.zeros(m, np.bool_)
    best = np.full(m, np.inf)
    parent = np.full(m, -1, np.int64)
    edges = np.empty((max(m - 1, 0), 2), np.int64)
    best[0] = 0.0
    for t in range(m):
        u = -1
        bu = np.inf
        for v in range(m):
            if not in_tree[v] and (u < 0 or best[v] < bu):
                u = v
                bu = best[v]
        in_tree[u] = True
        if t > 0:
            edges[t - 1, 0] = parent[u]
            edges[t - 1, 1] = u
        for v in range(m):
            if not in_tree[v] and D[u, v] < best[v]:
                best[v] = D[u, v]
                parent[v] = u
    return edges


def spanning_tree(D: np.ndarray) -> np.ndarray:
    """Edges ``(m - 1, 2)`` of a minimum spanning tree of the complete graph ``D``.

    Prim's algorithm on the dense matrix, O(m^2), compiled (scipy's sparse
    MST would first turn the complete graph into an edge list).
    """
    return _prim(np.ascontiguousarray(D, dtype=np.float64)).astype(np.intp)


def min_weight_perfect_matching(D: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """A minimum-weight perfect matching of ``vertices`` (even count) under ``D``.

    Solved as a maximum-cardinality maximum-weight matching with weights
    ``scale * (max - d)`` rounded to integers (rustworkx requires integer
    weights); the rounding changes the matching's weight by at most
    ``len(vertices) * max(D) / 2**40``.

    Returns
    -------
    ndarray
        ``(len(vertices) / 2, 2)`` vertex pairs.
    """
    k = len(vertices)
    if k == 0:
        return np.empty((0, 2), dtype=np.intp)
    sub = D[np.ix_(vertices, vertices)]
    top = float(sub.max()) or 1.0
    # integer-valued float weights >= 1 (exact up to 2**53); 0 marks "no edge"
    W = np.rint((top - sub) * (_WEIGHT_SCALE / top)) + 1.0
    np.fill_diagonal(W, 0.0)
    g = rx.PyGraph.from_adjacency_matrix(W, null_value=0.0)
    pairs = rx.max_weight_matching(g, max_cardinality=True, weight_fn=int)
    pairs = np.array(sorted(pairs), dtype=np.intp).reshape(-1, 2)
    if len(pairs) * 2 != k:
        raise RuntimeError("matching is not perfect")
    return vertices[pairs]


def euler_circuit(m: int, edges: np.ndarray, start: int = 0) -> list[int]:
    """Vertex sequence of an Euler circuit of the connected multigraph ``edges`` (Hierholzer)."""
    adj: list[list[tuple[int, int]]] = [[] for _ in range(m)]
    for e, (a, b) in enumerate(edges.tolist()):
        adj[a].append((b, e))
        adj[b].append((a, e))
    used = [False] * len(edges)
    ptr = [0] * m
    stack, circuit = [start], []
    while stack:
        v = stack[-1]
        nbrs = adj[v]
        while ptr[v] < len(nbrs) and used[nbrs[ptr[v]][1]]:
            ptr[v] += 1
        if ptr[v] == len(nbrs):
            circuit.append(stack.pop())
        else:
            u, e = nbrs[ptr[v]]
            used[e] = True
            stack.append(u)
    return circuit[::-1]


@TOUR_METHODS.register("christofides")
def christofides(D: np.ndarray, *, points=None):
    """Christofides' 1.5-approximation (the paper's Algorithm 2).

    Minimum spanning tree, minimum-weight perfect matching on its odd-degree
    vertices, Euler circuit of the union from vertex 0, shortcut to the first
    visit of each vertex.  O(m^3) for the matching, near O(m^2) otherwise.

    Guarantee: at most 1.5 x optimal for metric distances.
    """
    m = len(D)
    tree = spanning_tree(D)
    deg = np.bincount(tree.ravel(), minlength=m)
    odd = np.flatnonzero(deg % 2 == 1)
    matching = min_weight_perfect_matching(D, odd)
    circuit = euler_circuit(m, np.vstack([tree, matching]), start=0)
    seen = np.zeros(m, dtype=bool)
    order = []
    for v in circuit:
        if not seen[v]:
            seen[v] = True
            order.append(v)
    order.append(0)
    return make_result(D, order, "christofides")
