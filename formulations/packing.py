"""The greedy packing lower bound of the disk cover (a set of POIs no disk covers two of).

The heap is tourplan's numba heap (:mod:`tourplan.cover.greedy`): the
min-degree rule needs decrease-key, which scipy and networkx do not offer
compiled.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.sparse import csr_matrix

from tourplan.cover.greedy import heap_pop, heap_push

__all__ = ["greedy_packing"]


@numba.njit(cache=True)
def _packing_kernel(adjptr, adj, u):
    """Min-degree greedy independent set of the graph ``(adjptr, adj)`` on ``u`` vertices."""
    deg = np.empty(u, np.int64)
    for v in range(u):
        deg[v] = adjptr[v + 1] - adjptr[v]
    alive = np.ones(u, np.bool_)
    chosen = np.zeros(u, np.bool_)
    heap = np.empty(u + len(adj) + 1, np.int64)
    size = 0
    for v in range(u):
        size = heap_push(heap, size, deg[v] * u + v)
    while size > 0:
        key, size = heap_pop(heap, size)
        v = key % u
        if not alive[v]:
            continue
        if key // u != deg[v]:
            size = heap_push(heap, size, deg[v] * u + v)
            continue
        chosen[v] = True
        alive[v] = False
        for t in range(adjptr[v], adjptr[v + 1]):
            w = adj[t]
            if alive[w]:
                alive[w] = False
                for s in range(adjptr[w], adjptr[w + 1]):
                    x = adj[s]
                    if alive[x]:
                        deg[x] -= 1
                        size = heap_push(heap, size, deg[x] * u + x)
    return chosen


def greedy_packing(pairs: np.ndarray, u: int) -> np.ndarray:
    """Vertices of a maximal independent set of the graph on ``0..u-1`` with edges ``pairs``.

    Min-degree greedy: repeatedly take a vertex of least current degree
    (lowest index on ties) and delete it and its neighbours.  On the graph
    joining POIs at most ``2 (r + tol)`` apart this is a packing: no disk
    covers two of the chosen POIs, so their number bounds the optimum below.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    ones = np.ones(len(pairs), dtype=np.int8)
    adj = csr_matrix((ones, (pairs[:, 0], pairs[:, 1])), shape=(u, u))
    adj = (adj + adj.T).tocsr()
    adj.sort_indices()
    return np.flatnonzero(_packing_kernel(adj.indptr.astype(np.int64),
                                          adj.indices.astype(np.int64), u))
