"""The energy-method registry and the charging-station graph shared by the energy methods."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numba
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path
from scipy.spatial import cKDTree

from ..errors import MethodError
from ..geometry import distance_matrix
from ..models import MODELS
from ..registry import Registry
from ..results import EnergyResult
from ..route import Route
from ..simulate import simulate_route
from ..zones import expand_route, travel

__all__ = ["ENERGY_METHODS", "StationGraph", "station_graph", "check_energy",
           "DENSE_STATIONS", "dense_stations", "SparseStationGraph", "sparse_station_graph",
           "euclid"]

DENSE_STATIONS = 3000
"""Up to this many stations (charge nodes) the energy methods compute the station graph's
all-pairs shortest paths (:func:`station_graph`: ``k x k`` matrices, 72 MB at 3000) and the
point-to-station distance matrix; beyond it they search the sparse graph
(:func:`sparse_station_graph`: a KD-tree, the edges ``<= B`` only, one A* or Dijkstra per
leg), in memory linear in the stations and the points.  Both give the same lengths (tests
force each path)."""


def dense_stations(k: int) -> bool:
    """Whether ``k`` stations take the dense path (:data:`DENSE_STATIONS`)."""
    return k <= DENSE_STATIONS


def euclid(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise distances ``|a_i - b_i|`` computed as ``scipy.spatial.distance.cdist`` does
    (``sqrt(dx^2 + dy^2)``), so the sparse and the dense paths add the same numbers."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])



def check_energy(result: EnergyResult, inst, points: np.ndarray, order: np.ndarray, *,
                 name: str = "") -> None:
    """The energy stage's check, by the independent simulator (:func:`simulate_route`).

    The route must start and end at ``s``, visit every location of ``points``
    once in the order flown (``result.order``, or ``order`` when the method kept
    it), stop only at real stations, be ``cost`` long, each of its ``legs`` the
    distance flown between the two visits it joins, and satisfy the result's
    energy model; otherwise MethodError lists what is wrong.
    """
    who = f"energy method {name!r}"
    if result.model not in MODELS:
        raise MethodError(f"{who} returned model {result.model!r}; valid: "
                          f"{', '.join(MODELS.names())}")
    if not isinstance(result.route, Route):
        raise MethodError(f"{who} claims a solution ({result.status.value}) but returned no route")
    flown = order if result.order is None else result.order
    legs = np.asarray(result.legs, dtype=float)
    if len(legs) != len(flown) - 1:
        raise MethodError(f"{who}: it returned {len(legs)} leg lengths for the "
                          f"{len(flown) - 1} legs of its order")
    sim = simulate_route(inst, np.asarray(points)[1:], flown, result.route, length=result.cost,
                         model=result.model, legs=legs)
    if not sim.feasible:
        raise MethodError(f"{who} returned a route the {result.model} model rejects: "
                          + "; ".join(sim.problems))


class _EnergyRegistry(Registry):
    """The energy registry: before the check, a route of an instance with no-fly zones is
    expanded into the polylines flown (:func:`tourplan.zones.expand_route`), so every
    method plans hops and the route it returns is flyable as straight segments."""

    def accept(self, name, result, runtime, *args):
        inst = args[0] if args else None
        if getattr(inst, "zones", None) is not None and isinstance(result.route, Route):
            result = dataclasses.replace(result, route=expand_route(inst, result.route))
        return super().accept(name, result, runtime, *args)


ENERGY_METHODS = _EnergyRegistry("energy method", stage_args=("inst", "points", "order"),
                          result_type=EnergyResult, check=check_energy, group="tourplan.energy")
"""Energy methods by name.  Each is ``fn(instance, points, order, *, option=...) ->
EnergyResult`` and declares the model it plans for (``register(name, model=...)``, a
name of :data:`tourplan.models.MODELS`; the contract refuses a result of another
model).  ``points`` is ``(m + 1, 2)``, the start followed by the service
locations, and ``order`` a closed tour over its indices starting at 0.  The
method routes every leg and returns the full route (and ``order`` when it chose
its own), a result with status INFEASIBLE, or raises
:class:`~tourplan.errors.InfeasibleError`."""


@dataclass(frozen=True)
class StationGraph:
    """All-pairs shortest paths of the graph on the stations with edges of length <= B.

    Attributes
    ----------
    dist
        ``(k, k)`` shortest-path lengths (``inf`` between components).
    pred
        ``(k, k)`` predecessor matrix from scipy (``-9999`` for none).
    budget
        The edge-length limit ``B``.
    """

    dist: np.ndarray
    pred: np.ndarray
    budget: float

    def path(self, a: int, b: int) -> list[int]:
        """Stations on a shortest path from ``a`` to ``b``, both included."""
        out = [b]
        while out[-1] != a:
            p = int(self.pred[a, out[-1]])
            if p < 0:
                raise ValueError(f"stations {a} and {b} are not connected")
            out.append(p)
        return out[::-1]


def station_graph(stations: np.ndarray, budget: float, penalty: float = 0.0,
                  inst=None) -> StationGraph:
    """The station graph of edges ``<= budget`` and its all-pairs shortest paths (Dijkstra);
    each edge weighs its length plus ``penalty`` (a charging stop's price, 0: lengths);
    lengths are ``inst``'s travel distances (:meth:`~tourplan.instance.Instance.travel`,
    around its zones) when given, else straight."""
    k = len(stations)
    if k == 0:
        return StationGraph(np.empty((0, 0)), np.empty((0, 0), dtype=np.int32), budget)
    D = distance_matrix(stations) if inst is None else travel(inst, stations)
    rows, cols = np.nonzero((D <= budget) & ~np.eye(k, dtype=bool))
    # csgraph drops explicit zeros: coincident stations get the smallest positive length
    w = np.maximum(D[rows, cols] + penalty, np.finfo(float).tiny)
    graph = csr_matrix((w, (rows, cols)), shape=(k, k))
    dist, pred = shortest_path(graph, method="D", directed=False, return_predecessors=True)
    return StationGraph(dist, pred, budget)


# --------------------------------------------------------------------------- sparse graph
_RADIUS_SLACK = 1e-9
"""The KD-tree is asked for pairs within ``budget (1 + slack)``; the exact test ``<= budget``
is then made on :func:`euclid` distances (the tree rounds its own way)."""


@dataclass(frozen=True, eq=False)
class SparseStationGraph:
    """The graph on the stations with edges ``<= budget``, as compressed adjacency lists.

    Built by :func:`sparse_station_graph` from a KD-tree (``query_pairs``); memory is
    linear in the stations and edges.  Shortest paths are searched per query
    (:meth:`search`, A* with the Euclidean heuristic), never all pairs.

    Attributes
    ----------
    xy
        ``(k, 2)`` station coordinates.
    budget
        The edge-length limit.
    tree
        ``scipy.spatial.cKDTree`` of ``xy``.
    indptr, indices, weights
        CSR adjacency: the neighbours of station ``a`` are
        ``indices[indptr[a]:indptr[a + 1]]`` at ``weights[...]``.
    """

    xy: np.ndarray
    budget: float
    tree: cKDTree
    indptr: np.ndarray
    indices: np.ndarray
    weights: np.ndarray

    @property
    def k(self) -> int:
        """Number of stations."""
        return len(self.xy)

    def near(self, points: np.ndarray, radius: float | None = None, ordered: bool = True):
        """Stations within ``radius`` (default the budget) of each point, nearest first
        (ties by index; in no particular order when not ``ordered``).

        Returns ``(indptr, idx, dist)``: the stations of point ``i`` are
        ``idx[indptr[i]:indptr[i + 1]]`` at distances ``dist[...]`` (:func:`euclid`).
        """
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        r = self.budget if radius is None else radius
        if self.k == 0 or len(points) == 0:
            return (np.zeros(len(points) + 1, np.int64), np.empty(0, np.int64),
                    np.empty(0))
        pairs = cKDTree(points).sparse_distance_matrix(self.tree, r * (1 + _RADIUS_SLACK),
                                                       output_type="ndarray")
        owner, idx = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
        dist = euclid(points[owner], self.xy[idx])
        keep = dist <= r
        owner, idx, dist = owner[keep], idx[keep], dist[keep]
        srt = (np.lexsort((idx, dist, owner)) if ordered  # nearest first, ties by index
               else np.argsort(owner, kind="stable"))
        owner, idx, dist = owner[srt], idx[srt], dist[srt]
        indptr = np.zeros(len(points) + 1, np.int64)
        np.cumsum(np.bincount(owner, minlength=len(points)), out=indptr[1:])
        return indptr, idx, dist

    def search(self, src: np.ndarray, src_g: np.ndarray, tgt: np.ndarray,
               tgt_w: np.ndarray, goal: np.ndarray):
        """Shortest path from a virtual source to a virtual target (A*).

        The source reaches station ``src[i]`` at cost ``src_g[i]``; station
        ``tgt[j]`` reaches the target at cost ``tgt_w[j]``; ``goal`` is the target's
        position (the heuristic is the straight-line distance to it).

        Returns ``(length, stations)``, the stations of the path in order, or
        ``(inf, [])`` when the target cannot be reached.
        """
        _, length, path = _astar_many(
            self.indptr, self.indices, self.weights, self.xy,
            np.array([0, len(src)], np.int64), np.asarray(src, np.int64),
            np.asarray(src_g, float), np.array([0, len(tgt)], np.int64),
            np.asarray(tgt, np.int64), np.asarray(tgt_w, float),
            np.asarray(goal, float).reshape(1, 2))
        return float(length[0]), path.tolist()

    def path(self, a: int, b: int) -> list[int]:
        """Stations on a shortest path from ``a`` to ``b``, both included."""
        if a == b:
            return [int(a)]
        length, path = self.search(np.array([a]), np.zeros(1), np.array([b]), np.zeros(1),
                                   self.xy[b])
        if not np.isfinite(length):
            raise ValueError(f"stations {a} and {b} are not connected")
        return path

    def path_length(self, path) -> float:
        """The length of a station path summed from its first station, as scipy's Dijkstra
        sums it (so the sparse path's lengths equal the dense path's)."""
        total = 0.0
        for x, y in zip(path[:-1], path[1:], strict=True):
            total += max(float(euclid(self.xy[x], self.xy[y])), np.finfo(float).tiny)
        return total


def sparse_station_graph(stations: np.ndarray, budget: float) -> SparseStationGraph:
    """The station graph of edges ``<= budget`` without any ``k x k`` matrix (KD-tree pairs)."""
    xy = np.ascontiguousarray(np.asarray(stations, dtype=float).reshape(-1, 2))
    k = len(xy)
    tree = cKDTree(xy)
    pairs = (tree.query_pairs(budget * (1 + _RADIUS_SLACK), output_type="ndarray")
             if k else np.empty((0, 2), np.int64))
    w = euclid(xy[pairs[:, 0]], xy[pairs[:, 1]]) if len(pairs) else np.empty(0)
    keep = w <= budget
    pairs, w = pairs[keep], np.maximum(w[keep], np.finfo(float).tiny)
    rows = np.concatenate([pairs[:, 0], pairs[:, 1]]).astype(np.int64)
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]]).astype(np.int64)
    ww = np.concatenate([w, w])
    srt = np.argsort(rows * max(k, 1) + cols)  # by station, then neighbour (unique keys)
    indptr = np.zeros(k + 1, np.int64)
    np.cumsum(np.bincount(rows, minlength=k), out=indptr[1:])
    return SparseStationGraph(xy, float(budget), tree, indptr, np.ascontiguousarray(cols[srt]),
                              np.ascontiguousarray(ww[srt]))


_H_SHRINK = 1.0 - 1e-9
"""The A* heuristic is the straight-line distance times this: rounding can never make it
overestimate, so every search is exact."""


@numba.njit(cache=True, inline="always")
def heap_push(hf, hn, size, f, x):
    """Push ``(f, x)`` on the binary min-heap ``hf[:size]`` (keys), ``hn[:size]`` (items),
    doubling both arrays when full; returns ``(hf, hn, size)``.  The one heap of the
    station-graph kernels (A* here, the Dijkstra balls and chain tables of the battery
    model)."""
    if size >= len(hf):
        hf2 = np.empty(2 * len(hf))
        hn2 = np.empty(2 * len(hf), np.int64)
        hf2[:size] = hf[:size]
        hn2[:size] = hn[:size]
        hf = hf2
        hn = hn2
    pos = size
    size += 1
    while pos > 0 and hf[(pos - 1) // 2] > f:
        hf[pos] = hf[(pos - 1) // 2]
        hn[pos] = hn[(pos - 1) // 2]
        pos = (pos - 1) // 2
    hf[pos] = f
    hn[pos] = x
    return hf, hn, size


@numba.njit(cache=True, inline="always")
def heap_pop(hf, hn, size):
    """Remove the heap's root (read ``hf[0]`` and ``hn[0]`` first); returns the new size."""
    size -= 1
    lf = hf[size]
    ln = hn[size]
    pos = 0
    while True:
        c = 2 * pos + 1
        if c >= size:
            break
        if c + 1 < size and hf[c + 1] < hf[c]:
            c += 1
        if hf[c] >= lf:
            break
        hf[pos] = hf[c]
        hn[pos] = hn[c]
        pos = c
    if size > 0:
        hf[pos] = lf
        hn[pos] = ln
    return size


@numba.njit(cache=True)
def _astar_many(indptr, indices, weights, xy, sptr, src, src_g, tptr, tgt, tgt_w, goals):
    """One A* per query ``q``: from the stations ``src[sptr[q]:sptr[q+1]]`` (entered at cost
    ``src_g``) to a target entered from ``tgt[...]`` at cost ``tgt_w``; the heuristic is the
    distance to ``goals[q]``.  Returns per query its length (inf when unreachable; summed as
    scipy's Dijkstra sums it: the entry cost, the hops from the first station, the exit
    cost) and the stations of its path (CSR: ``pptr``, ``path``)."""
    k = len(xy)
    nq = len(sptr) - 1
    g = np.full(k, np.inf)
    pred = np.full(k, -1, np.int64)
    done = np.zeros(k, np.bool_)
    tw = np.full(k, np.inf)
    touched = np.empty(k, np.int64)
    cap = len(indices) + len(src) + 16
    hf = np.empty(cap)
    hn = np.empty(cap, np.int64)
    lengths = np.full(nq, np.inf)
    pptr = np.zeros(nq + 1, np.int64)
    out = np.empty(64, np.int64)
    for q in range(nq):
        gx, gy = goals[q, 0], goals[q, 1]
        nt = 0
        size = 0
        for j in range(tptr[q], tptr[q + 1]):
            b = tgt[j]
            if tgt_w[j] < tw[b]:
                tw[b] = tgt_w[j]
        for i in range(sptr[q], sptr[q + 1]):
            a = src[i]
            if src_g[i] < g[a]:
                if g[a] == np.inf:
                    touched[nt] = a
                    nt += 1
                g[a] = src_g[i]
                pred[a] = -1
                dx = xy[a, 0] - gx
                dy = xy[a, 1] - gy
                f = src_g[i] + np.sqrt(dx * dx + dy * dy) * 0.999999999
                hf, hn, size = heap_push(hf, hn, size, f, a)
        best = np.inf
        best_end = -1
        while size > 0:
            f = hf[0]
            x = hn[0]
            size = heap_pop(hf, hn, size)
            if f >= best:
                break
            if x < 0:
                continue
            if done[x]:
                continue
            done[x] = True
            gxv = g[x]
            if tw[x] < np.inf:
                val = gxv + tw[x]
                if val < best:
                    best = val
                    best_end = x
            for e in range(indptr[x], indptr[x + 1]):
                y = indices[e]
                if done[y]:
                    continue
                val = gxv + weights[e]
                if val < g[y]:
                    if g[y] == np.inf:
                        touched[nt] = y
                        nt += 1
                    g[y] = val
                    pred[y] = x
                    dx = xy[y, 0] - gx
                    dy = xy[y, 1] - gy
                    f2 = val + np.sqrt(dx * dx + dy * dy) * 0.999999999
                    hf, hn, size = heap_push(hf, hn, size, f2, y)
        cnt = 0
        x = best_end
        while x >= 0:
            cnt += 1
            x = pred[x]
        at = pptr[q]
        if at + cnt > len(out):
            out2 = np.empty(2 * (at + cnt), np.int64)
            out2[:at] = out[:at]
            out = out2
        x = best_end
        for t in range(cnt - 1, -1, -1):
            out[at + t] = x
            x = pred[x]
        pptr[q + 1] = at + cnt
        if best_end >= 0:
            # the length as the dense path sums it: d(s, a) + (hops summed from a) + d(b, t)
            a = out[at]
            da = np.inf
            for i in range(sptr[q], sptr[q + 1]):
                if src[i] == a and src_g[i] < da:
                    da = src_g[i]
            hops = 0.0
            for t in range(at, at + cnt - 1):
                dx = xy[out[t + 1], 0] - xy[out[t], 0]
                dy = xy[out[t + 1], 1] - xy[out[t], 1]
                hops += max(np.sqrt(dx * dx + dy * dy), 2.2250738585072014e-308)
            lengths[q] = (da + hops) + tw[best_end]
        for i in range(nt):
            y = touched[i]
            g[y] = np.inf
            pred[y] = -1
            done[y] = False
        for j in range(tptr[q], tptr[q + 1]):
            tw[tgt[j]] = np.inf
    return pptr, lengths, out[:pptr[nq]].copy()
