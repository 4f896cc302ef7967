"""The paper's per-leg energy model (Algorithm 3, COMPUTE-ETOUR).

Between consecutive tour locations ``u, v`` the robot follows a shortest path
in the graph ``G_e`` on ``{u, v}`` and the charging stations, whose edges join
points at distance ``<= B``.  Every straight segment is then ``<= B``; the
energy spent between two charges is *not* bounded (see ``docs/models.md``).

Two methods compute the same leg lengths:

- ``"leg"`` (default): the station graph's all-pairs shortest paths once
  (scipy), then for every tour point ``u`` the best distance to every station
  through the stations within ``B`` of ``u`` (a compiled min-plus pass), and
  every leg as one vectorised minimum over its last station.  O(k^2 log k +
  m k a) for ``m`` tour points, ``k`` stations, ``a`` stations within ``B``.
  Beyond :data:`~tourplan.energy.base.DENSE_STATIONS` stations no ``k x k``
  or ``m x k`` matrix is built: the stations within ``B`` of each leg's ends
  come from a KD-tree and each leg longer than ``B`` is one A* search on the
  sparse station graph (:func:`~tourplan.energy.base.sparse_station_graph`),
  its length summed as the dense path sums it (same lengths, same routes up
  to ties between equally short paths).
- ``"leg-astar"``: the paper's method, A* with the Euclidean heuristic on
  ``G_e`` for every leg, by ``networkx.astar_path`` (the reference).

References
----------
A. Ghosh, A. Dutta, B. Sotolongo, Algorithm 3.
P. E. Hart, N. J. Nilsson, B. Raphael, "A formal basis for the heuristic
determination of minimum cost paths", IEEE Trans. SSC 4(2), 1968.
"""

from __future__ import annotations

import networkx as nx
import numba
import numpy as np

from ..errors import InfeasibleError
from ..geometry import distance_matrix
from ..models import LEG
from ..results import EnergyResult, Status
from ..route import Route
from ..zones import travel, travel_pairs
from .base import ENERGY_METHODS, dense_stations, sparse_station_graph, station_graph

__all__ = ["route_legs", "route_legs_astar"]


LEG_TOL = 1e-11
"""Relative slack on ``segment <= B``: on the paper's grid a leg of five cell diagonals is
exactly ``B = 10 %`` of the diagonal, and rounding must not decide it (the simulator allows
``1e-9 B``; the battery DP uses the same ``1e-11``)."""


def hop_limit(inst) -> float:
    """The longest straight segment the leg model allows: ``B (1 + LEG_TOL)``."""
    return inst.budget * (1.0 + LEG_TOL)


@numba.njit(cache=True)
def _reach(dTC, SP, budget):
    """Best distance from each tour point to each station, and the first station used."""
    p, k = dTC.shape
    reach = np.full((p, k), np.inf)
    first = np.full((p, k), -1, np.int64)
    for u in range(p):
        for a in range(k):
            da = dTC[u, a]
            if da <= budget:
                for b in range(k):
                    val = da + SP[a, b]
                    if val < reach[u, b]:
                        reach[u, b] = val
                        first[u, b] = a
    return reach, first


def _build(inst, points, order, legs_stations, legs_len) -> EnergyResult:
    """Assemble the route from per-leg station lists (arrays, no per-waypoint objects)."""
    order = np.asarray(order, dtype=np.intp)
    n_st = np.fromiter((len(c) for c in legs_stations), np.intp, len(legs_stations))
    tour_pos = np.arange(len(order)) + np.r_[0, np.cumsum(n_st)]
    total = len(order) + int(n_st.sum())
    codes = np.full(total, 2, np.int8)  # stations, but where the tour points go
    indices = np.empty(total, np.intp)
    xy = np.empty((total, 2))
    codes[tour_pos] = np.where(order == 0, 0, 1)
    indices[tour_pos] = np.maximum(order - 1, 0)
    xy[tour_pos] = points[order]
    if n_st.sum():
        st = np.concatenate([np.asarray(c, np.intp) for c in legs_stations if len(c)])
        at = np.ones(total, bool)
        at[tour_pos] = False
        indices[at] = st
        xy[at] = inst.stations[st]
    route = Route(codes=codes, indices=indices, points=xy)
    return EnergyResult(cost=float(np.sum(legs_len)), route=route, legs=legs_len, model=LEG.name,
                        status=Status.FEASIBLE)


def _name(i: int, points) -> str:
    x, y = points[i]
    return f"start ({x:.6g}, {y:.6g})" if i == 0 else f"location {i - 1} ({x:.6g}, {y:.6g})"


def _infeasible_leg(inst, points, u, v, dTC, reach_u) -> InfeasibleError:
    """An error naming the leg, its coordinates and the nearest stations (``dTC`` the
    point-to-station distances, or a function of a point index giving its nearest)."""
    B = inst.budget
    duv = float(travel_pairs(inst, points[u], points[v])[0])
    parts = [f"cannot route the leg from {_name(u, points)} to {_name(v, points)}: "
             f"they are {duv:.6g} apart, more than B = {B:.6g}"]
    near = {}
    for w in (u, v):
        if inst.k == 0:
            parts.append("and there are no charging stations")
            break
        d = float(dTC(w) if callable(dTC) else dTC[w].min())
        near[_name(w, points)] = d
        state = "within" if d <= B else "beyond"
        parts.append(f"nearest station to {_name(w, points)} is {d:.6g} away ({state} B)")
    if inst.k and all(d <= B for d in near.values()):
        parts.append("but no chain of stations with hops <= B joins them")
    return InfeasibleError("; ".join(parts), leg=(int(u), int(v)), distance=duv,
                           nearest_station=near, budget=B)


@ENERGY_METHODS.register("leg", model=LEG.name)
def route_legs(inst, points: np.ndarray, order: np.ndarray) -> EnergyResult:
    """Route every leg along a shortest path of ``G_e`` (Algorithm 3), vectorised.

    Parameters
    ----------
    inst
        The instance (stations and budget ``B``).
    points
        ``(m + 1, 2)``: the start, then the service locations.
    order
        Closed tour over ``0..m``, starting at 0.

    Returns
    -------
    EnergyResult
        Route, leg lengths and total length under the ``"leg"`` model.

    Raises
    ------
    InfeasibleError
        When a leg cannot be routed with segments ``<= B``; names the leg.
    """
    order = np.asarray(order, dtype=np.intp)
    B = hop_limit(inst)
    U, V = order[:-1], order[1:]
    direct = travel_pairs(inst, points[U], points[V])
    long_legs = np.flatnonzero(direct > B)
    stations_of = [()] * len(U)  # replaced per long leg (an empty tuple is shared safely)
    legs_len = direct.copy()
    if len(long_legs):
        if inst.k == 0:
            t = int(long_legs[0])
            raise _infeasible_leg(inst, points, U[t], V[t], np.empty((len(points), 0)), None)
        if not dense_stations(inst.k) and getattr(inst, "zones", None) is None:
            return _route_sparse(inst, points, order, U, V, long_legs, legs_len, B)
        graph = station_graph(inst.stations, B, inst=inst)
        dTC = travel(inst, points, inst.stations)
        reach, first = _reach(dTC, graph.dist, B)
        lu, lv = U[long_legs], V[long_legs]
        last_hop = np.where(dTC[lv] <= B, dTC[lv], np.inf)
        total = reach[lu] + last_hop
        best = np.argmin(total, axis=1)
        best_len = total[np.arange(len(long_legs)), best]
        for t, u, v, b, length in zip(long_legs, lu, lv, best, best_len, strict=True):
            if not np.isfinite(length):
                raise _infeasible_leg(inst, points, u, v, dTC, reach[u])
            stations_of[t] = graph.path(int(first[u, b]), int(b))
            legs_len[t] = length
    return _build(inst, points, order, stations_of, legs_len)


def _route_sparse(inst, points, order, U, V, long_legs, legs_len, B) -> EnergyResult:
    """:func:`route_legs`'s long legs on the sparse station graph: one A* per leg, from the
    stations within ``B`` of ``u`` to those within ``B`` of ``v``, each length summed as the
    dense path sums it (``d(u, a) + SP(a, b) + d(b, v)``)."""
    from .base import _astar_many

    graph = sparse_station_graph(inst.stations, B)
    ends, slot = np.unique(np.concatenate([U[long_legs], V[long_legs]]), return_inverse=True)
    eptr, eidx, edist = graph.near(points[ends], ordered=False)
    su, sv = slot[:len(long_legs)], slot[len(long_legs):]

    def csr(sel):
        counts = eptr[sel + 1] - eptr[sel]
        ptr = np.zeros(len(sel) + 1, np.int64)
        np.cumsum(counts, out=ptr[1:])
        take = np.repeat(eptr[sel] - ptr[:-1], counts) + np.arange(ptr[-1])
        return ptr, eidx[take], edist[take]

    sptr, src, src_g = csr(su)
    tptr, tgt, tgt_w = csr(sv)
    pptr, lengths, paths = _astar_many(graph.indptr, graph.indices, graph.weights, graph.xy,
                                       sptr, src, src_g, tptr, tgt, tgt_w,
                                       np.ascontiguousarray(points[V[long_legs]]))
    bad = np.flatnonzero(~np.isfinite(lengths))
    if len(bad):
        t = long_legs[bad[0]]

        def nearest(w):
            return graph.tree.query(points[w])[0]
        raise _infeasible_leg(inst, points, int(U[t]), int(V[t]), nearest, None)
    legs_len[long_legs] = lengths
    stations_of = [()] * len(U)
    for t, path in zip(long_legs.tolist(), np.split(paths, pptr[1:-1]), strict=True):
        stations_of[t] = path
    return _build(inst, points, order, stations_of, legs_len)


def _astar(xy: np.ndarray, budget: float, inst=None) -> tuple[float, list[int]] | None:
    """``networkx.astar_path`` from node 0 to node 1 on the graph of ``xy`` with edges
    ``<= budget`` and the Euclidean heuristic (the paper's Algorithm 3 as written); edges
    are ``inst``'s travel distances when given (the heuristic stays admissible)."""
    D = distance_matrix(xy) if inst is None else travel(inst, xy)
    rows, cols = np.nonzero(np.triu(D <= budget, 1))
    G = nx.Graph()
    G.add_nodes_from(range(len(xy)))
    G.add_weighted_edges_from(zip(rows.tolist(), cols.tolist(), D[rows, cols].tolist(),
                                  strict=True))
    goal = xy[1]
    try:
        path = nx.astar_path(G, 0, 1, heuristic=lambda u, _v: float(np.hypot(*(xy[u] - goal))),
                             weight="weight")
    except nx.NetworkXNoPath:
        return None
    return float(sum(D[a, b] for a, b in zip(path[:-1], path[1:], strict=True))), path


@ENERGY_METHODS.register("leg-astar", model=LEG.name)
def route_legs_astar(inst, points: np.ndarray, order: np.ndarray) -> EnergyResult:
    """The paper's Algorithm 3 as written: A* with the Euclidean heuristic per leg.

    For each leg ``u, v`` a graph on ``{u, v}`` and the stations with edges
    ``<= B`` is searched from ``u`` to ``v``.  Same leg lengths as
    :func:`route_legs`, much slower; kept as the reference.
    """
    order = np.asarray(order, dtype=np.intp)
    B = hop_limit(inst)
    stations_of, legs_len = [], []
    for u, v in zip(order[:-1], order[1:], strict=True):
        xy = np.vstack([points[u], points[v], inst.stations])
        found = _astar(xy, B, inst)
        if found is None:
            dTC = travel(inst, points, inst.stations) if inst.k else np.empty((len(points), 0))
            raise _infeasible_leg(inst, points, u, v, dTC, None)
        length, path = found
        stations_of.append([c - 2 for c in path[1:-1]])
        legs_len.append(length)
    return _build(inst, points, order, stations_of, np.array(legs_len))


@numba.njit(cache=True)
def _all_legs(reach, first, dTC, direct, budget):
    """Shortest leg between every pair of tour points, with its first and last station."""
    p, k = reach.shape
    dist = np.full((p, p), np.inf)
    fst = np.full((p, p), -1, np.int64)
    lst = np.full((p, p), -1, np.int64)
    for u in range(p):
        dist[u, u] = 0.0
        for v in range(u + 1, p):
            if direct[u, v] <= budget:
                dist[u, v] = direct[u, v]
                dist[v, u] = direct[u, v]
                continue
            best = np.inf
            bb = -1
            for b in range(k):
                if dTC[v, b] <= budget:
                    val = reach[u, b] + dTC[v, b]
                    if val < best:
                        best = val
                        bb = b
            if bb >= 0:
                # one path serves both directions, so the matrix is exactly symmetric
                dist[u, v] = best
                dist[v, u] = best
                fst[u, v] = first[u, bb]
                lst[u, v] = bb
                fst[v, u] = bb
                lst[v, u] = first[u, bb]
    return dist, fst, lst


class LegMatrix:
    """All-pairs shortest feasible leg lengths of the ``"leg"`` model (see :func:`leg_matrix`).

    Attributes
    ----------
    dist
        ``(p, p)`` symmetric leg lengths between the tour points, ``inf`` where
        no path with segments ``<= B`` exists.
    first, last
        ``(p, p)`` first and last station of the leg ``u -> v`` (``-1`` for a
        direct leg or none).
    graph
        The station graph the legs were routed on.
    """

    def __init__(self, dist, first, last, graph):
        self.dist, self.first, self.last, self.graph = dist, first, last, graph

    def stations(self, u: int, v: int) -> list[int]:
        """Stations passed on the leg ``u -> v``, in travel order (empty for a direct leg)."""
        a = int(self.first[u, v])
        if a < 0:
            return []
        return self.graph.path(a, int(self.last[u, v]))


def leg_matrix(inst, points: np.ndarray) -> LegMatrix:
    """Per-leg shortest feasible path lengths between all pairs of tour points.

    The same legs :func:`route_legs` routes, for every pair at once: a leg is
    direct when its length is ``<= B`` (a straight segment is the shortest
    path), else the shortest ``u -> a -> ... -> b -> v`` over stations ``a, b``
    within ``B`` of ``u, v`` joined in the station graph.  O(p k a + p^2 k)
    for ``p`` points and ``k`` stations.

    Parameters
    ----------
    inst
        The instance (stations and ``B``).
    points
        ``(p, 2)`` tour points (the start, then the service locations).

    Returns
    -------
    LegMatrix
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    B = hop_limit(inst)
    direct = travel(inst, points)
    graph = station_graph(inst.stations, B, inst=inst)
    if inst.k == 0:
        dist = np.where(direct <= B, direct, np.inf)
        neg = np.full(dist.shape, -1, np.int64)
        return LegMatrix(dist, neg, neg.copy(), graph)
    dTC = travel(inst, points, inst.stations)
    reach, first = _reach(dTC, graph.dist, B)
    dist, fst, lst = _all_legs(reach, first, dTC, direct, B)
    return LegMatrix(dist, fst, lst, graph)
