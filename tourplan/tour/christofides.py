"""Christofides' algorithm (the paper's Algorithm 2).

Minimum spanning tree, a minimum-weight perfect matching on its odd-degree
vertices (rustworkx's blossom algorithm, on integer-scaled weights), an Euler
circuit of the union (Hierholzer) and shortcutting of repeated vertices.

At the paper's scale (a distance matrix of at most :data:`DENSE_LIMIT`
locations and at most :data:`EXACT_MATCHING_LIMIT` odd-degree vertices) this
is the textbook algorithm on the dense matrix: Prim straight from the matrix
and an exact matching on the complete graph of the odd vertices.  On larger
inputs with coordinates, the tree comes from the Delaunay triangulation (the
Euclidean MST is one of its subgraphs: the same tree weight in
O(m log m)) and, beyond :data:`EXACT_MATCHING_LIMIT` odd vertices, the
matching is solved on a sparse candidate graph (each odd vertex's ``k``
nearest odd neighbours, KD-tree) in blocks of at most
:data:`MATCHING_BLOCK` vertices: a heuristic, so the 1.5 bound no longer holds.

References
----------
N. Christofides, "Worst-case analysis of a new heuristic for the travelling
salesman problem", Report 388, GSIA, Carnegie-Mellon University, 1976.
J. Edmonds, "Paths, trees, and flowers", Canad. J. Math. 17, 1965.
"""

from __future__ import annotations

import heapq

import numba
import numpy as np
import rustworkx as rx
from scipy.spatial import Delaunay, QhullError, cKDTree

from ..geometry import distance_matrix
from ..results import Status, TourResult
from .base import TOUR_METHODS, make_result

__all__ = ["christofides", "spanning_tree", "delaunay_spanning_tree",
           "min_weight_perfect_matching", "sparse_perfect_matching", "euler_circuit",
           "DENSE_LIMIT", "EXACT_MATCHING_LIMIT", "MATCHING_BLOCK"]

# Matching weights are integers: distances are scaled so the largest is this.
_WEIGHT_SCALE = 1 << 40
#: Largest distance matrix (locations) on which the tree is Prim's on the matrix.
DENSE_LIMIT = 2000
#: Most odd-degree vertices matched exactly on their complete graph ("auto").
EXACT_MATCHING_LIMIT = 1000
#: Most odd vertices per block of the sparse matching (blocks split at the median).
MATCHING_BLOCK = 2000
#: Candidate neighbours per odd vertex in the sparse matching (grown if none is perfect).
MATCHING_NEIGHBOURS = 12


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


def _edge_lengths(points: np.ndarray, edges: np.ndarray, D: np.ndarray | None) -> np.ndarray:
    """Lengths of ``edges``: from ``D`` when given (its own values), else Euclidean."""
    if D is not None:
        return np.asarray(D)[edges[:, 0], edges[:, 1]].astype(np.float64)
    diff = points[edges[:, 0]] - points[edges[:, 1]]
    return np.sqrt(diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1])


def delaunay_spanning_tree(points: np.ndarray, D: np.ndarray | None = None) -> np.ndarray | None:
    """Edges ``(m - 1, 2)`` of a Euclidean minimum spanning tree from the Delaunay graph.

    Prim's algorithm (a heap, vertex 0 first, ties to the lower index) on the
    Delaunay edges, whose lengths are taken from ``D`` when given (any
    nondecreasing function of the Euclidean distance, e.g. TSPLIB's ``nint``,
    has the Euclidean MST as a minimum spanning tree) or computed.  When all
    distances differ the edges come out in the order :func:`spanning_tree`
    gives them on the dense matrix.  O(m log m) time and O(m) memory.

    Returns
    -------
    ndarray or None
        None when the triangulation fails or does not reach every point
        (fewer than 3 points, all collinear, or duplicates qhull leaves out of
        the triangulation that are not exact copies): use :func:`spanning_tree`.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    m = len(points)
    if m < 3:
        return None
    try:
        tri = Delaunay(points)
    except (QhullError, ValueError):
        return None
    s = tri.simplices
    edges = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [2, 0]]])
    if len(tri.coplanar):  # points left out (duplicates): joined to their nearest vertex
        edges = np.concatenate([edges, tri.coplanar[:, [0, 2]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0).astype(np.int64)
    w = _edge_lengths(points, edges, D)
    order = np.argsort(np.concatenate([edges[:, 0], edges[:, 1]]), kind="stable")
    heads = np.concatenate([edges[:, 1], edges[:, 0]])[order]
    weights = np.concatenate([w, w])[order]
    start = np.searchsorted(np.concatenate([edges[:, 0], edges[:, 1]])[order],
                            np.arange(m + 1))
    tree, spans = _heap_prim(m, start.astype(np.int64), heads.astype(np.int64),
                             weights.astype(np.float64))
    return tree.astype(np.intp) if spans else None


@numba.njit(cache=True)
def _heap_prim(m, start, heads, weights):
    """Prim with a heap on an adjacency list (CSR); None if the graph is disconnected.

    Keys are ``(best[v], v)``: the vertex added next is the one of least
    ``best`` and then least index, as in the dense :func:`_prim`, and a
    vertex's parent is the first tree vertex (in order of addition) that
    attains its ``best`` (strict improvement only).
    """
    in_tree = np.zeros(m, np.bool_)
    best = np.full(m, np.inf)
    parent = np.full(m, -1, np.int64)
    best[0] = 0.0
    heap = [(0.0, np.int64(0))]
    edges = np.empty((max(m - 1, 0), 2), np.int64)
    ne = 0
    while len(heap):
        b, u = heapq.heappop(heap)
        if in_tree[u] or b > best[u]:
            continue
        in_tree[u] = True
        if parent[u] >= 0:
            edges[ne, 0] = parent[u]
            edges[ne, 1] = u
            ne += 1
        for e in range(start[u], start[u + 1]):
            v = heads[e]
            if not in_tree[v] and weights[e] < best[v]:
                best[v] = weights[e]
                parent[v] = u
                heapq.heappush(heap, (weights[e], v))
    return edges, ne == m - 1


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


def _matching_graph_weights(lengths: np.ndarray) -> np.ndarray:
    top = float(lengths.max()) if len(lengths) else 1.0
    top = top or 1.0
    return np.rint((top - lengths) * (_WEIGHT_SCALE / top)) + 1.0


def _match_block(points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Blossom matching on the ``k``-nearest-neighbour graph of ``points`` (max cardinality,
    then least length): ``(pairs, unmatched)`` as local indices."""
    b = len(points)
    if b == 0:
        return np.empty((0, 2), np.intp), np.empty(0, np.intp)
    kk = min(k + 1, b)
    _, nb = cKDTree(points).query(points, kk)
    nb = np.asarray(nb).reshape(b, kk)
    edges = np.stack([np.repeat(np.arange(b), kk - 1), nb[:, 1:].ravel()], axis=1)
    edges = edges[edges[:, 1] < b]  # (query pads with b when there are fewer points)
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    edges = edges[edges[:, 0] != edges[:, 1]]
    diff = points[edges[:, 0]] - points[edges[:, 1]]
    W = _matching_graph_weights(np.hypot(diff[:, 0], diff[:, 1]))
    g = rx.PyGraph()
    g.add_nodes_from(range(b))
    g.add_edges_from(list(zip(edges[:, 0].tolist(), edges[:, 1].tolist(),
                              W.astype(np.int64).tolist(), strict=True)))
    pairs = rx.max_weight_matching(g, max_cardinality=True, weight_fn=int)
    pairs = np.array(sorted(tuple(sorted(p)) for p in pairs), dtype=np.intp).reshape(-1, 2)
    matched = np.zeros(b, bool)
    matched[pairs.ravel()] = True
    return pairs, np.flatnonzero(~matched)


def _sparse_match(points: np.ndarray, ids: np.ndarray, k: int, block: int) -> np.ndarray:
    """Pairs of ``ids`` (even count): split at the median of the longer side into halves
    of even size while more than ``block``, else :func:`_match_block` with ``k`` grown
    (x2, up to 8 times) on the vertices left unmatched, then greedy nearest pairs."""
    if len(ids) > block:
        p = points[ids]
        axis = int(np.ptp(p[:, 0]) < np.ptp(p[:, 1]))
        half = len(ids) // 2
        half += half % 2
        idx = np.argsort(p[:, axis], kind="stable")
        return np.concatenate([_sparse_match(points, ids[idx[:half]], k, block),
                               _sparse_match(points, ids[idx[half:]], k, block)])
    out = []
    left = ids
    for _ in range(8):
        if len(left) == 0:
            break
        pairs, rest = _match_block(points[left], k)
        out.append(left[pairs])
        left = left[rest]
        k *= 2
    while len(left):  # greedy: the first left vertex with its nearest left vertex
        d = np.hypot(*(points[left[1:]] - points[left[0]]).T)
        j = 1 + int(np.argmin(d))
        out.append(np.array([[left[0], left[j]]], dtype=np.intp))
        left = np.delete(left, [0, j])
    return np.concatenate(out) if out else np.empty((0, 2), np.intp)


def sparse_perfect_matching(points: np.ndarray, vertices: np.ndarray, *,
                            k: int = MATCHING_NEIGHBOURS,
                            block: int = MATCHING_BLOCK) -> np.ndarray:
    """A perfect matching of ``vertices`` (even count), short but not minimum in general.

    The vertices are split at the median of the longer side of their bounding
    box into halves of even size until at most ``block`` remain; each block is
    matched exactly (maximum cardinality, then least total Euclidean length)
    on the graph of each vertex's ``k`` nearest neighbours in the block
    (scipy's cKDTree); the vertices that graph leaves unmatched are matched
    the same way with ``k`` doubled, and any still left greedily (each with
    its nearest remaining one).  Near-linear time: O(block^2 k) per block.

    Returns
    -------
    ndarray
        ``(len(vertices) / 2, 2)`` vertex pairs, sorted.
    """
    vertices = np.asarray(vertices, dtype=np.intp)
    if len(vertices) % 2:
        raise ValueError(f"vertices: an even count is needed, got {len(vertices)}")
    pairs = _sparse_match(np.asarray(points, dtype=np.float64), vertices, k, block)
    pairs = np.sort(pairs, axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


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


@TOUR_METHODS.register("christofides", coordinates=True)
def christofides(D: np.ndarray | None, *, points=None, matching: str = "auto") -> TourResult:
    """Christofides' 1.5-approximation (the paper's Algorithm 2).

    Minimum spanning tree, minimum-weight perfect matching on its odd-degree
    vertices, Euler circuit of the union from vertex 0, shortcut to the first
    visit of each vertex.

    The tree is Prim's on the matrix ``D`` when there are no ``points`` or at
    most :data:`DENSE_LIMIT` locations, else it comes from the Delaunay
    triangulation of ``points`` (:func:`delaunay_spanning_tree`: the same
    weight, O(m log m); the dense path again if the triangulation fails,
    e.g. all points collinear).  The matching is exact on the complete graph
    of the odd vertices (:func:`min_weight_perfect_matching`, O(k^3)) with
    ``matching="exact"``, or with ``"auto"`` when there are at most
    :data:`EXACT_MATCHING_LIMIT` odd vertices or no points; else it is
    :func:`sparse_perfect_matching` (k nearest odd neighbours, blocks of at
    most :data:`MATCHING_BLOCK`).  At the paper's scale (about 600 locations)
    everything is the dense, exact path: the same tour as ever.

    Parameters
    ----------
    D
        ``(m, m)`` distances; may be None when ``points`` are given (the
        Euclidean lengths are then used and no matrix is built, except on the
        fallback for degenerate triangulations).
    points
        ``(m, 2)`` coordinates behind ``D`` (Euclidean or a nondecreasing
        function of it, such as TSPLIB's ``nint``).
    matching
        ``"auto"`` (default), ``"exact"`` or ``"sparse"`` (needs ``points``).

    Guarantee: at most 1.5 x optimal for metric distances when the matching
    is exact (``"exact"``, or ``"auto"`` up to :data:`EXACT_MATCHING_LIMIT`
    odd vertices); with the sparse matching it is a heuristic with no bound
    (the tree is still a minimum spanning tree, so the tour is at most the
    tree's weight plus the matching's).
    """
    if matching not in ("auto", "exact", "sparse"):
        raise ValueError(f"matching must be 'auto', 'exact' or 'sparse', got {matching!r}")
    if points is not None:
        points = np.ascontiguousarray(points, dtype=np.float64)
    if D is None and points is None:
        raise ValueError("christofides needs a distance matrix D or points")
    if matching == "sparse" and points is None:
        raise ValueError("matching='sparse' needs points")
    m = len(D) if D is not None else len(points)
    tree = None
    if points is not None and (D is None or m > DENSE_LIMIT):
        tree = delaunay_spanning_tree(points, D)
    if tree is None:
        if D is None:
            D = distance_matrix(points)
        tree = spanning_tree(D)
    deg = np.bincount(tree.ravel(), minlength=m)
    odd = np.flatnonzero(deg % 2 == 1)
    exact = matching == "exact" or points is None or (
        matching == "auto" and len(odd) <= EXACT_MATCHING_LIMIT)
    if exact and D is None:  # the odd vertices' own matrix only (the same values)
        matched = odd[min_weight_perfect_matching(distance_matrix(points[odd]),
                                                  np.arange(len(odd)))]
    elif exact:
        matched = min_weight_perfect_matching(D, odd)
    else:
        matched = sparse_perfect_matching(points, odd)
    circuit = euler_circuit(m, np.vstack([tree, matched]), start=0)
    seen = np.zeros(m, dtype=bool)
    order = []
    for v in circuit:
        if not seen[v]:
            seen[v] = True
            order.append(v)
    order.append(0)
    if D is not None:
        return make_result(D, order, "christofides")
    order = np.asarray(order, dtype=np.intp)
    diff = points[order[1:]] - points[order[:-1]]
    return TourResult(cost=float(np.sqrt((diff * diff).sum(axis=1)).sum()), order=order,
                      bound=None, status=Status.FEASIBLE, method="christofides")
