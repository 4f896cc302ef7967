"""Optimal charging stops for a fixed visiting order (the ``battery`` model).

The battery model (``docs/battery.md``): the robot leaves ``s`` full, the
charge drains by the distance travelled, it is refilled to ``B`` at a
charging station (and at ``s`` mid-route when ``inst.depot_charges``), and
it never drops below ``reserve * B``.  Only the usable part
``U = (1 - reserve) * B`` matters, so the charge is counted as the usable
energy ``e`` in ``[0, U]``.

For a given closed order ``0 = o_0, o_1, ..., o_m, o_{m+1} = 0`` every leg
``o_i -> o_{i+1}`` is flown either straight, or as ``o_i -> a ~> b ->
o_{i+1}`` where ``a ~> b`` is a shortest path in the graph on the charge
nodes whose edges are ``<= U`` (the robot charges at every node of it, so a
hop between two of them is feasible exactly when it is ``<= U``; ``a = b``
is one stop).  Any other route of the leg is dominated: between two charges
the robot flies straight, and between the first and the last charge of the
leg its charge on leaving is full whatever it did before, so the shortest
chain is optimal.

The dynamic programme runs over (position in the order, charge on arrival)
with labels ``(length so far, charge)``.  A label ``(c1, e1)`` dominates
``(c2, e2)`` when ``c1 <= c2`` and ``e1 >= e2``: every continuation open
from ``e2`` is open from ``e1`` (each move only asks ``e >= distance``) at
the same cost, so dropping dominated labels keeps an optimum.  After the
station move the charge on arrival at ``v`` is ``U - d(b, v)``, which
depends only on ``b``, so a position holds at most (stations within ``U``
of it) + (labels carried straight from the previous position) labels.

References
----------
A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware Tour
Planning for a Mobile Robot" (the per-leg model this one replaces).
A. Froger, J. E. Mendoza, O. Jabali, G. Laporte, "Improved formulations and
algorithmic components for the electric vehicle routing problem with
nonlinear charging functions", Computers & Operations Research 104, 2019
(the fixed-route vehicle charging problem, ``frvcpy``).
M. Desrochers, F. Soumis, "A generalized permanent labelling algorithm for
the shortest path problem with time windows", INFOR 26(3), 1988 (label
setting with dominance).
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import InfeasibleError
from ..geometry import distance_matrix
from ..models import BATTERY, planned_model
from ..results import EnergyResult, Status
from ..route import Kind, Route
from ..simulate import flown_legs
from ..zones import travel
from .base import (
    ENERGY_METHODS,
    SparseStationGraph,
    StationGraph,
    _astar_many,
    dense_stations,
    heap_pop,
    heap_push,
    sparse_station_graph,
    station_graph,
)

__all__ = ["BatteryContext", "battery_cost", "battery_plan", "route_battery", "TOL",
           "chain_length", "CHAIN_RADIUS"]

TOL = 1e-11
"""Relative tolerance (of ``U``) on every energy comparison; far inside the
simulator's ``1e-9 B``, and only there so that plans exactly at a budget
computed by :func:`~tourplan.energy.budget.min_budget` stay feasible."""


class BatteryContext:
    """What the battery DP needs about an instance and its points, computed once.

    Build one per ``(inst, points)`` and call :meth:`cost` or :meth:`solve`
    for as many orders as wanted (a local search over orders does this).

    Parameters
    ----------
    inst
        The instance: stations, ``budget``, ``reserve``, ``depot_charges``.
    points
        ``(m + 1, 2)``: the start, then the service locations.
    model
        The battery model or a kind of it (the time model): its recharge rule, and
        the distance one charge flies (:meth:`~tourplan.models.EnergyModel.distance_instance`).
    objective
        ``"length"`` (default) or ``"duration"`` (a model with time): the DP's cost is
        then the mission's duration (:meth:`~tourplan.models.TimeModel.weights`).

    Attributes
    ----------
    usable
        ``U = (1 - reserve) * B``.
    nodes
        ``(K, 2)`` charge nodes: the stations, then ``s`` when ``depot_charges``.
    graph
        :class:`~tourplan.energy.base.StationGraph` of the charge nodes with
        edges ``<= U``.
    to_nodes
        ``(m + 1, K)`` distance from every point to every charge node.
    """

    def __init__(self, inst, points: np.ndarray, model=BATTERY, objective: str = "length"):
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        self.model, self.objective = planned_model(model, objective, "battery")
        # the duration's price of a charging stop and of charge left at the end (metres)
        self.stop, self.leftover = (self.model.weights() if self.objective == "duration"
                                    else (0.0, 0.0))
        inst = self.model.distance_instance(inst)
        self.inst = inst
        self.points = points
        self.usable = self.model.usable(inst)
        self.tol = TOL * self.usable
        # the model's charge nodes: the stations, then s when depot_charges
        self.nodes = np.ascontiguousarray(self.model.charge_nodes(inst), dtype=float)
        self.k = inst.k
        K = len(self.nodes)
        # a duration's stop price lives in the dense chain lengths: priced searches stay dense
        # and no-fly zones' travel distances too
        self.dense = dense_stations(K) or self.stop > 0 or getattr(inst, "zones", None) is not None
        self._sp = self._to_nodes = self._chains = None
        # the travel matrix between the points around no-fly zones (None without zones:
        # legs are straight and computed from the points)
        self.travel = None if getattr(inst, "zones", None) is None else travel(inst, points)
        if self.dense:
            self.graph: StationGraph | SparseStationGraph = station_graph(
                self.nodes, self.usable + self.tol, self.stop, inst)
            # a chain a ~> b of j hops makes j + 1 stops: its price holds the first one too
            self._sp = np.ascontiguousarray(self.graph.dist + self.stop if K
                                            else np.zeros((0, 0)))
            self._to_nodes = (travel(inst, points, self.nodes) if K
                              else np.zeros((len(points), 0)))
            # per point, the charge nodes within U sorted by distance (the only ones a
            # straight hop can reach), padded with -1
            near = np.where(self.to_nodes <= self.usable + self.tol, self.to_nodes, np.inf)
            srt = np.argsort(near, axis=1, kind="stable")
            cnt = np.isfinite(near).sum(axis=1)
            width = max(int(cnt.max()) if len(cnt) else 0, 1)
            idx = np.full((len(points), width), -1, np.int64)
            dist = np.full((len(points), width), np.inf)
            if K:
                idx[:, :min(width, K)] = srt[:, :width]
                dist[:, :min(width, K)] = np.take_along_axis(near, srt[:, :width], axis=1)
            idx[~np.isfinite(dist)] = -1
        else:
            # beyond DENSE_STATIONS: a KD-tree gives the near nodes, and each order's chain
            # lengths are searched on the sparse graph (_chain_blocks), no K x K matrix
            self.graph = sparse_station_graph(self.nodes, self.usable + self.tol)
            ptr, nidx, ndist = self.graph.near(points, self.usable + self.tol)
            cnt = np.diff(ptr)
            width = max(int(cnt.max()) if len(cnt) else 0, 1)
            idx = np.full((len(points), width), -1, np.int64)
            dist = np.full((len(points), width), np.inf)
            col = np.arange(len(nidx)) - np.repeat(ptr[:-1], cnt)
            row = np.repeat(np.arange(len(points)), cnt)
            idx[row, col], dist[row, col] = nidx, ndist
        self.near_idx = np.ascontiguousarray(idx)
        self.near_dist = np.ascontiguousarray(dist)
        self.near_cnt = cnt.astype(np.int64)

    @property
    def sp(self) -> np.ndarray:
        """``(K, K)`` shortest chain lengths between the charge nodes (computed on first use
        beyond :data:`~tourplan.energy.base.DENSE_STATIONS`, for the searches that need all
        pairs)."""
        if self._sp is None:
            self._sp = np.ascontiguousarray(station_graph(self.nodes, self.usable + self.tol,
                                                          self.stop).dist + self.stop)
        return self._sp

    @property
    def to_nodes(self) -> np.ndarray:
        """``(m + 1, K)`` distance from every point to every charge node (on first use
        beyond :data:`~tourplan.energy.base.DENSE_STATIONS`)."""
        if self._to_nodes is None:
            self._to_nodes = distance_matrix(self.points, self.nodes)
        return self._to_nodes

    def chains(self):
        """The chain lengths ``SP(a, b)`` between charge nodes as the order searches read
        them (:func:`chain_length`): the ``(K, K)`` matrix :attr:`sp` on the dense path;
        beyond :data:`~tourplan.energy.base.DENSE_STATIONS`, per node ``a`` the lengths to
        every node within :data:`CHAIN_RADIUS` ``x U`` along the graph (Dijkstra from
        ``a`` stopped there), any other pair searched when asked (A*, kept in a cache),
        and nodes of two components never searched.  Built once per context."""
        if self._chains is None:
            if self.dense:
                none = np.empty(0, np.int64)
                self._chains = (self.sp, none, none, np.empty(0), none, none, none,
                                np.empty(0), np.empty((0, 2)), none, np.empty(0),
                                np.zeros(1))
            else:
                g = self.graph
                radius = CHAIN_RADIUS * (self.usable + self.tol)
                tptr, tb, td = _ball(g.indptr, g.indices, g.weights, g.k, radius)
                ncomp, comp = connected_components(
                    csr_matrix((g.weights, g.indices, g.indptr), shape=(g.k, g.k)),
                    directed=False)
                self._chains = (np.zeros((0, 0)), tptr, tb, td, comp.astype(np.int64),
                                g.indptr, g.indices, g.weights, g.xy,
                                np.full(CHAIN_CACHE, -1, np.int64), np.empty(CHAIN_CACHE),
                                np.array([radius]))
        return self._chains

    def _run(self, order, reconstruct: bool):
        order = np.asarray(order, dtype=np.int64)
        P = self.points[order]
        legs = (np.hypot(*np.diff(P, axis=0).T) if self.travel is None
                else self.travel[order[:-1], order[1:]])
        nidx, ncnt = self.near_idx[order], self.near_cnt[order]
        if self.dense:
            sp, boff, tb, blk = (self._sp, np.empty(0, np.int64), np.empty(0, np.int64),
                                 np.empty(0))
        else:
            sp = np.zeros((0, 0))
            boff, tb, blk = _chain_tables(self.graph, nidx, ncnt)
        return _dp(legs, nidx, self.near_dist[order], ncnt, sp, self.usable, self.tol,
                   reconstruct, boff, tb, blk, self.leftover)

    def cost(self, order) -> float:
        """Length of the best charging plan for the closed ``order``, or ``inf``.

        Parameters
        ----------
        order
            Closed tour over ``0..m`` starting and ending at 0.
        """
        return float(self._run(order, False)[0])

    def solve(self, order):
        """Best plan for ``order``: ``(length, stops, leg_lengths, failed_at)``.

        ``stops[t]`` is ``(a, b)`` (leg ``t`` flies via the chain ``a ~> b``)
        or ``None`` (straight); ``failed_at`` is the first leg with no label,
        -1 when feasible (then length is ``inf`` and stops empty).
        """
        best, la, lb, leglen, fail = self._run(order, True)
        if not np.isfinite(best):
            return float("inf"), [], np.empty(0), int(fail)
        stops = [None if a < 0 else (int(a), int(b)) for a, b in zip(la, lb, strict=True)]
        return float(best), stops, leglen, -1


def battery_cost(ctx: BatteryContext, order) -> float:
    """Length of ``order`` with optimal charging stops, ``inf`` when none is feasible.

    The fast cost function for searches over orders: ``ctx`` is a
    :class:`BatteryContext` built once for ``(inst, points)``.  About 10 us
    per leg at the paper's density (see ``benchmarks/battery.py``).
    """
    return ctx.cost(order)


def _chain_tables(graph: SparseStationGraph, nidx: np.ndarray, ncnt: np.ndarray):
    """The chain lengths an order's DP asks for, without a ``K x K`` matrix: for each node
    ``a`` near some position ``i``, ``SP(a, b)`` to every node ``b`` near position ``i + 1``
    (one Dijkstra from ``a`` on the sparse graph, stopped once those ``b`` are settled),
    as a CSR table ``(tptr, tb, td)`` sorted by ``b`` (inf for ``b`` in another component)."""
    return _settle(graph.indptr, graph.indices, graph.weights, graph.k, nidx, ncnt)


@numba.njit(cache=True, inline="always")
def _room(tb, td, at, more):
    """The chain table's arrays ``tb`` (nodes), ``td`` (lengths) with room for ``more`` rows
    after the first ``at`` (doubled, keeping those rows, when they are too short)."""
    if at + more <= len(tb):
        return tb, td
    grow = max(2 * len(tb), at + more)
    tb2 = np.empty(grow, np.int64)
    td2 = np.empty(grow)
    tb2[:at] = tb[:at]
    td2[:at] = td[:at]
    return tb2, td2


@numba.njit(cache=True)
def _settle(indptr, indices, weights, k, nidx, ncnt):
    L = len(ncnt) - 1
    # the positions i < L whose near nodes hold a, per node a (CSR)
    cnt = np.zeros(k + 1, np.int64)
    for i in range(L):
        for p in range(ncnt[i]):
            cnt[nidx[i, p] + 1] += 1
    pptr = np.cumsum(cnt)
    fill = pptr[:-1].copy()
    pos = np.empty(pptr[-1], np.int64)
    for i in range(L):
        for p in range(ncnt[i]):
            a = nidx[i, p]
            pos[fill[a]] = i
            fill[a] += 1
    tptr = np.zeros(k + 1, np.int64)
    tb = np.empty(1024, np.int64)
    td = np.empty(1024)
    g = np.full(k, np.inf)
    done = np.zeros(k, np.bool_)
    want = np.zeros(k, np.bool_)
    touched = np.empty(k, np.int64)
    tl = np.empty(k, np.int64)
    hf = np.empty(len(indices) + 16)
    hn = np.empty(len(indices) + 16, np.int64)
    for a in range(k):
        nb = 0
        for t in range(pptr[a], pptr[a + 1]):
            i = pos[t]
            for j in range(ncnt[i + 1]):
                b = nidx[i + 1, j]
                if not want[b]:
                    want[b] = True
                    tl[nb] = b
                    nb += 1
        need = nb
        if nb:
            nt = 1
            touched[0] = a
            g[a] = 0.0
            size = 1
            hf[0] = 0.0
            hn[0] = a
            while size > 0 and need > 0:
                x = hn[0]
                size = heap_pop(hf, hn, size)
                if done[x]:
                    continue
                done[x] = True
                if want[x]:
                    need -= 1
                gx = g[x]
                for e in range(indptr[x], indptr[x + 1]):
                    y = indices[e]
                    if done[y]:
                        continue
                    val = gx + weights[e]
                    if val < g[y]:
                        if g[y] == np.inf:
                            touched[nt] = y
                            nt += 1
                        g[y] = val
                        hf, hn, size = heap_push(hf, hn, size, val, y)
            srt = np.sort(tl[:nb])
            at = tptr[a]
            tb, td = _room(tb, td, at, nb)
            for t in range(nb):
                b = srt[t]
                tb[at + t] = b
                td[at + t] = g[b] if done[b] else np.inf
                want[b] = False
            for t in range(nt):
                y = touched[t]
                g[y] = np.inf
                done[y] = False
        tptr[a + 1] = tptr[a] + nb
    return tptr, tb[:tptr[k]].copy(), td[:tptr[k]].copy()


CHAIN_RADIUS = 2.0
"""Beyond :data:`~tourplan.energy.base.DENSE_STATIONS` the order searches
(``battery-search``) keep, per charge node, its chain lengths to the nodes within this
many ``U`` along the station graph (about 45 nodes each at the paper's density); a
longer chain is searched only when it may still be the shortest (:func:`chain_length`)."""

CHAIN_CACHE = 1 << 18
"""Slots of the cache of chain lengths searched beyond :data:`CHAIN_RADIUS` (direct
mapped: a new pair replaces the one in its slot)."""


@numba.njit(cache=True)
def _ball(indptr, indices, weights, k, radius):
    """Per node ``a``, ``SP(a, b)`` for every ``b`` with ``SP(a, b) <= radius`` (one
    Dijkstra from ``a``, stopped past ``radius``; lengths summed from ``a`` as scipy's
    Dijkstra sums them), as a CSR table ``(tptr, tb, td)`` sorted by ``b``."""
    tptr = np.zeros(k + 1, np.int64)
    cap = 16 * k + 16
    tb = np.empty(cap, np.int64)
    td = np.empty(cap)
    g = np.full(k, np.inf)
    done = np.zeros(k, np.bool_)
    touched = np.empty(k, np.int64)
    got = np.empty(k, np.int64)
    hf = np.empty(len(indices) + 16)
    hn = np.empty(len(indices) + 16, np.int64)
    for a in range(k):
        nt = 1
        touched[0] = a
        g[a] = 0.0
        size = 1
        hf[0] = 0.0
        hn[0] = a
        ng = 0
        while size > 0:
            x = hn[0]
            fx = hf[0]
            size = heap_pop(hf, hn, size)
            if fx > radius:
                break
            if done[x]:
                continue
            done[x] = True
            got[ng] = x
            ng += 1
            gx = g[x]
            for e in range(indptr[x], indptr[x + 1]):
                y = indices[e]
                if done[y]:
                    continue
                val = gx + weights[e]
                if val < g[y] and val <= radius:
                    if g[y] == np.inf:
                        touched[nt] = y
                        nt += 1
                    g[y] = val
                    hf, hn, size = heap_push(hf, hn, size, val, y)
        at = tptr[a]
        tb, td = _room(tb, td, at, ng)
        srt = np.sort(got[:ng])
        for t in range(ng):
            tb[at + t] = srt[t]
            td[at + t] = g[srt[t]]
        tptr[a + 1] = at + ng
        for t in range(nt):
            y = touched[t]
            g[y] = np.inf
            done[y] = False
    return tptr, tb[:tptr[k]].copy(), td[:tptr[k]].copy()


@numba.njit(cache=True)
def chain_length(ch, a, b, cap=np.inf):
    """``SP(a, b)`` from :meth:`BatteryContext.chains` where it is below ``cap`` (a value
    ``>= cap`` otherwise): the matrix entry on the dense path; else the ball table of
    ``a``, ``inf`` across components, ``inf`` when the ball's radius is already ``>= cap``
    (the chain is longer), or the cache, or one A* search (stored in the cache).  Every
    value below ``cap`` equals the dense path's (both sum the hops from ``a``, as scipy's
    Dijkstra does), so a minimum over chains is the dense path's."""
    sp, tptr, tb, td, comp, gptr, gidx, gw, xy, ckey, cval, radius = ch
    if len(tptr) == 0:
        return sp[a, b]
    if comp[a] != comp[b]:
        return np.inf
    lo = tptr[a]
    hi = tptr[a + 1]
    end = hi
    while lo < hi:
        mid = (lo + hi) // 2
        if tb[mid] < b:
            lo = mid + 1
        else:
            hi = mid
    if lo < end and tb[lo] == b:
        return td[lo]
    if cap <= radius[0]:
        return np.inf  # SP(a, b) > radius >= cap
    key = a * len(comp) + b
    slot = ((key * 0x5851F42D4C957F2D) >> 20) & (len(ckey) - 1)
    if ckey[slot] == key:
        return cval[slot]
    one = np.array([0, 1], np.int64)
    zero = np.zeros(1)
    _, length, _ = _astar_many(gptr, gidx, gw, xy, one, np.array([a], np.int64), zero, one,
                               np.array([b], np.int64), zero, xy[b:b + 1])
    ckey[slot] = key
    cval[slot] = length[0]
    return length[0]


@numba.njit(cache=True)
def _chain(tptr, tb, td, a, b):
    """``SP(a, b)`` from the table of :func:`_chain_tables` (binary search in ``a``'s row)."""
    lo = tptr[a]
    hi = tptr[a + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        if tb[mid] < b:
            lo = mid + 1
        else:
            hi = mid
    return td[lo]


@numba.njit(cache=True)
def _prune(cc, ee, pp, aa, bb, n):
    """Pareto front (less cost, more charge) of n candidate labels, by charge ascending."""
    # sort by charge descending, cost ascending; keep labels strictly cheaper than
    # every label with at least as much charge
    keys = np.empty(n)
    for t in range(n):
        keys[t] = -ee[t]
    o = np.argsort(keys, kind="mergesort")
    keep = np.empty(n, np.int64)
    nk = 0
    best = np.inf
    t = 0
    while t < n:
        # a run of equal charges: the cheapest of it only
        u = t
        j = o[t]
        while u + 1 < n and ee[o[u + 1]] == ee[j]:
            u += 1
            if cc[o[u]] < cc[j]:
                j = o[u]
        if cc[j] < best:
            best = cc[j]
            keep[nk] = j
            nk += 1
        t = u + 1
    return keep[:nk][::-1]


@numba.njit(cache=True)
def _dp(legs, nidx, ndist, ncnt, sp, U, tol, reconstruct, tptr, tb, td, lam=0.0):
    # chain lengths from sp[a, b], or (sparse) from the order's table (_chain_tables);
    # lam > 0 (duration): a label's cost is the cost so far plus lam times its charge,
    # so flying straight costs (1 - lam) per metre and a charge's price falls with the
    # charge it is reached with (see TimeModel.weights)
    sparse = len(tptr) > 0
    L = len(legs)
    sf = 1.0 - lam
    cap = 64
    lc = np.empty(cap)
    le = np.empty(cap)
    lp = np.empty(cap, np.int64)
    la = np.empty(cap, np.int64)
    lb = np.empty(cap, np.int64)
    lc[0] = 0.0
    le[0] = U
    lp[0] = -1
    la[0] = -1
    lb[0] = -1
    s0, s1 = 0, 1
    W = nidx.shape[1]
    M = np.empty(W)
    Marg = np.empty(W, np.int64)
    best = np.empty(W)
    bestlab = np.empty(W, np.int64)
    besta = np.empty(W, np.int64)
    for i in range(L):
        d = legs[i]
        nu = ncnt[i]
        nv = ncnt[i + 1]
        nl = s1 - s0
        ncand = nl + nv
        cc = np.empty(ncand)
        ee = np.empty(ncand)
        pp = np.empty(ncand, np.int64)
        aa = np.empty(ncand, np.int64)
        bb = np.empty(ncand, np.int64)
        n = 0
        # straight
        for q in range(s0, s1):
            if d <= le[q] + tol:
                cc[n] = lc[q] + sf * d
                ee[n] = le[q] - d
                pp[n] = q
                aa[n] = -1
                bb[n] = -1
                n += 1
        # via a chain of charge nodes; labels come in increasing charge, so the
        # set of first nodes they reach only grows
        if nu > 0 and nv > 0:
            for j in range(nv):
                M[j] = np.inf
                Marg[j] = -1
                best[j] = np.inf
                bestlab[j] = -1
                besta[j] = -1
            p = 0
            for q in range(s0, s1):
                while p < nu and ndist[i, p] <= le[q] + tol:
                    a = nidx[i, p]
                    da = ndist[i, p]
                    for j in range(nv):
                        if sparse:
                            val = da + _chain(tptr, tb, td, a, nidx[i + 1, j])
                        else:
                            val = da + sp[a, nidx[i + 1, j]]
                        if val < M[j]:
                            M[j] = val
                            Marg[j] = a
                    p += 1
                if p == 0:
                    continue
                c = lc[q] - lam * le[q]
                for j in range(nv):
                    v = c + M[j]
                    if v < best[j]:
                        best[j] = v
                        bestlab[j] = q
                        besta[j] = Marg[j]
                if p == nu and lam == 0.0:
                    # every later label is dearer and reaches no more nodes
                    break
            for j in range(nv):
                if best[j] < np.inf:
                    dv = ndist[i + 1, j]
                    cc[n] = best[j] + sf * dv + lam * U
                    ee[n] = U - dv
                    pp[n] = bestlab[j]
                    aa[n] = besta[j]
                    bb[n] = nidx[i + 1, j]
                    n += 1
        if n == 0:
            return np.inf, la[:0], lb[:0], lc[:0], i
        keep = _prune(cc, ee, pp, aa, bb, n)
        nk = len(keep)
        if s1 + nk > cap:
            while s1 + nk > cap:
                cap *= 2
            lc2 = np.empty(cap)
            le2 = np.empty(cap)
            lp2 = np.empty(cap, np.int64)
            la2 = np.empty(cap, np.int64)
            lb2 = np.empty(cap, np.int64)
            lc2[:s1] = lc[:s1]
            le2[:s1] = le[:s1]
            lp2[:s1] = lp[:s1]
            la2[:s1] = la[:s1]
            lb2[:s1] = lb[:s1]
            lc, le, lp, la, lb = lc2, le2, lp2, la2, lb2
        for t in range(nk):
            j = keep[t]
            lc[s1 + t] = cc[j]
            le[s1 + t] = ee[j]
            lp[s1 + t] = pp[j]
            la[s1 + t] = aa[j]
            lb[s1 + t] = bb[j]
        s0, s1 = s1, s1 + nk
    # labels are sorted by charge ascending, so cost ascending: the first is best
    q = s0
    total = lc[q]
    outa = np.empty(L, np.int64)
    outb = np.empty(L, np.int64)
    outl = np.empty(L)
    if reconstruct:
        for i in range(L - 1, -1, -1):
            outa[i] = la[q]
            outb[i] = lb[q]
            outl[i] = lc[q] - lc[lp[q]]
            q = lp[q]
    return total, outa, outb, outl, -1


def _waypoint(ctx: BatteryContext, node: int):
    """The waypoint of charge node ``node`` (a station, or ``s`` when it charges)."""
    if node >= ctx.k:
        return (Kind.START, 0, *ctx.inst.start)
    return (Kind.STATION, node, *ctx.inst.stations[node])


def _point(points, i: int):
    return (Kind.START, 0, *points[0]) if i == 0 else (Kind.SERVICE, i - 1, *points[i])


def _route(ctx: BatteryContext, order, stops) -> Route:
    wps = [_point(ctx.points, int(order[0]))]
    depot = ctx.k  # the charge node of s, when depot_charges
    for t, v in enumerate(order[1:]):
        if stops[t] is not None:
            path = ctx.graph.path(*stops[t])
            # charging at s on leaving or on reaching it is no stop at all
            if order[t] == 0 and path[0] == depot:
                path = path[1:]
            if v == 0 and path and path[-1] == depot:
                path = path[:-1]
            wps.extend(_waypoint(ctx, c) for c in path)
        wps.append(_point(ctx.points, int(v)))
    return Route.from_waypoints(wps)


@ENERGY_METHODS.register("battery", model=BATTERY.name)
def route_battery(inst, points: np.ndarray, order: np.ndarray, *, model=BATTERY,
                  objective: str | None = None) -> EnergyResult:
    """Optimal charging stops for the given order in the battery model (exact DP).

    Parameters
    ----------
    inst
        The instance (stations, ``budget``, ``reserve``, ``depot_charges``).
    points
        ``(m + 1, 2)``: the start, then the service locations.
    order
        Closed tour over ``0..m``, starting and ending at 0.
    model
        The battery model (default) or a kind of it, as an object or its spec:
        ``tp.TimeModel(speed=..., charge_rate=...)`` plans in energy units with
        its clock.
    objective
        ``"length"`` or ``"duration"`` (a model with time); default the model's
        own (:attr:`~tourplan.models.EnergyModel.objective`).  With ``"duration"``
        the stops are the fastest for the order (status FEASIBLE, no bound: the
        cost is still the length).

    Returns
    -------
    EnergyResult
        ``model="battery"`` (the model's spec), ``legs`` the routed length of each leg (charging
        detours included), ``cost`` their sum.  ``status`` is
        ``Status.OPTIMAL`` with ``bound = cost``: the labels enumerate every
        non-dominated charging plan of this order, so no shorter plan of the
        same order exists (the optimum is over charging stops for the given
        order, not over orders).

    Raises
    ------
    InfeasibleError
        When no charging plan exists for this order.  ``err.locations`` lists
        every location that cannot be served at all
        (:func:`~tourplan.energy.budget.diagnose`), ``err.min_budget`` the
        smallest budget with a plan over these locations in any order (None
        when it cannot be proven, see :func:`~tourplan.energy.budget.min_budget`),
        ``err.details["leg"]`` the first leg of the order no plan gets past.

    Notes
    -----
    O(sum over legs of (labels x near stations)) after the all-pairs shortest
    paths of the charge-node graph (scipy, O(K^2 log K)).
    """
    model, objective = planned_model(model, objective, "battery")
    return battery_plan(BatteryContext(inst, points, model, objective), order)


def battery_plan(ctx: BatteryContext, order) -> EnergyResult:
    """:func:`route_battery` on a context already built (a search pricing many orders
    builds it once); raises the same :class:`InfeasibleError`."""
    order = np.asarray(order, dtype=np.intp)
    total, stops, leglen, failed = ctx.solve(order)
    if failed >= 0:
        raise _infeasible(ctx.inst, ctx.points, order, failed)
    route = _route(ctx, order, stops)
    if ctx.objective != "length":
        # the DP's cost was the duration: the result's cost is the length flown
        leglen = flown_legs(route)
        return EnergyResult(cost=float(leglen.sum()), bound=None, route=route, legs=leglen,
                            model=ctx.model.spec, status=Status.FEASIBLE)
    return EnergyResult(cost=total, bound=total, route=route, legs=leglen, model=ctx.model.spec,
                        status=Status.OPTIMAL)


def _infeasible(inst, points, order, failed: int) -> InfeasibleError:
    from .budget import explain, round_up

    locs = points[1:]
    bad, need = explain(inst, locs, "battery")
    u, v = int(order[failed]), int(order[failed + 1])
    U = inst.usable_budget
    what = (f"{len(bad)} of {len(locs)} location(s) cannot be served at all "
            f"(usable budget {U:.6g}): " + "; ".join(
                f"location {d['index']} ({d['x']:.6g}, {d['y']:.6g}) needs a round trip "
                f"of {d['round_trip']:.6g} ({d['excess']:.6g} over)" for d in bad[:5])
            + ("; ..." if len(bad) > 5 else "")) if bad else (
        f"every location can be served on its own, but this order cannot: no charging plan "
        f"gets past the leg {u} -> {v} (position {failed})")
    msg = f"battery model infeasible: {what}"
    if need is not None:
        msg += (f"; the smallest budget with a plan over these locations is "
                f"{round_up(need):.6g}")
    return InfeasibleError(msg, locations=bad, min_budget=need, leg=(u, v), position=failed,
                           budget=inst.budget, usable_budget=U)
