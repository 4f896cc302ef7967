"""The battery model's multigraph of non-dominated station paths, and fixed-order charging.

Between two tour points ``u, v`` a battery-feasible route either flies straight
or passes a non-empty sequence of charging points.  Only its first charging
point ``a`` and its last ``b`` matter for the energy: the robot needs
``d(u, a)`` on departure and arrives at ``v`` having spent ``d(b, v)`` since
its last charge; in between every stop refills the battery, so a shortest
``a -> b`` path in the graph of charging points with hops ``<= Q`` is as good
as any.  Of the ``(a, b)`` pairs only the Pareto-minimal ones in (energy on
departure, length, energy on arrival) are kept: a dominated path can be
swapped for its dominator without breaking the rest of the route, since
arriving with more charge never hurts.

``Q`` is the usable budget ``(1 - reserve) B``; the charging points are the
stations, plus ``s`` when ``inst.depot_charges``.

References
----------
C. Andelmin, E. Bartolini, "An exact algorithm for the green vehicle routing
problem", Transportation Science 51(4), 2017 (the multigraph of
non-dominated station paths).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from tourplan.deadline import Deadline
from tourplan.energy.base import station_graph
from tourplan.models import BATTERY
from tourplan.route import Kind, Route
from tourplan.zones import travel

__all__ = ["Arcs", "build_arcs", "tighten", "charge_order", "route_of", "station_bounds",
           "ENERGY_TOL"]

ENERGY_TOL = 1e-10
"""Relative slack (of ``Q``) on every energy comparison: far below the simulator's 1e-9."""


@dataclass(frozen=True, eq=False)
class Arcs:
    """The multigraph: one direct arc per pair within reach, plus the station arcs.

    Attributes
    ----------
    tail, head
        Tour-point indices of each arc.
    station
        True for an arc through charging points.
    length
        Arc length.
    dep
        Energy the arc needs on departure before its first charge (its
        length for a direct arc).
    arr
        Energy spent since the last charge on arrival (station arcs; for a
        direct arc it is the departure energy plus the length).
    stops
        Number of charging stops on the arc (0 for a direct arc).
    first, last
        First and last charging point of a station arc (-1 for direct).
    reach
        ``(p,)`` distance from each tour point to its nearest charging point or
        ``s`` (0 for ``s``): the least energy spent since the last charge on
        arrival there, and the least still needed after it.
    Q
        Usable budget.
    arr_lo, dep_need
        Set by :func:`tighten` (None before): the least energy spent since the
        last charge on arrival at the head over each arc, and the least energy
        each arc needs on departure until the next charge (its own stretch
        and what the cheapest compatible continuation still needs).
    station_ids
        The instance's index of each charging point other than ``s`` (the
        multigraph may be built on some of the stations only: ``build_arcs``'s
        ``stations``).
    """

    tail: np.ndarray
    head: np.ndarray
    station: np.ndarray
    length: np.ndarray
    dep: np.ndarray
    arr: np.ndarray
    stops: np.ndarray
    first: np.ndarray
    last: np.ndarray
    reach: np.ndarray
    Q: float
    points: np.ndarray
    charge_xy: np.ndarray
    depot_index: int
    graph: object
    by_pair: dict
    arr_lo: np.ndarray | None = None
    dep_need: np.ndarray | None = None
    station_ids: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.tail)

    def charge_points(self, a: int, b: int) -> list[int]:
        """Charging points on the station arc from ``a`` to ``b`` (a shortest path)."""
        return self.graph.path(int(a), int(b))


def _pareto(dep, length, arr):
    """Indices of the Pareto-minimal triples (ties: the first of equal triples)."""
    order = np.lexsort((arr, dep, length))
    keep = []
    for i in order.tolist():
        dominated = False
        for j in keep:
            if dep[j] <= dep[i] and arr[j] <= arr[i]:
                dominated = True
                break
        if not dominated:
            keep.append(i)
    return keep


def charge_nodes(inst, stations=None) -> tuple[np.ndarray, int, np.ndarray]:
    """``(xy, depot_index, station_ids)``: the battery model's charging points restricted to
    the stations ``stations`` (indices into ``inst.stations``; None: all), then ``s`` when
    ``inst.depot_charges`` (``depot_index`` its row, else -1), and the instance's index of
    each row before it."""
    cxy = BATTERY.charge_nodes(inst)
    k = inst.k
    ids = np.arange(k) if stations is None else np.asarray(stations, dtype=np.intp).ravel()
    if len(ids) and (ids.min() < 0 or ids.max() >= k or len(np.unique(ids)) < len(ids)):
        raise ValueError(f"stations must be distinct indices into the {k} stations, got "
                         f"{ids.tolist()!r}")
    depot = len(cxy) > k
    rows = np.concatenate([ids, [k]]) if depot else ids
    return cxy[rows], (len(ids) if depot else -1), ids


def build_arcs(inst, points: np.ndarray, deadline: Deadline | None = None,
               stations=None) -> Arcs:
    """The multigraph of the battery model over ``points`` (row 0 the start ``s``).

    ``deadline`` (a :class:`~tourplan.deadline.Deadline`) is checked once per
    charging point while counting stops and once per tour point while
    building the arcs; past it :class:`~tourplan.deadline.DeadlineExpired` is
    raised (a partial multigraph would lose routes).  ``stations`` (indices into
    ``inst.stations``, None: all) restricts the charging points to those stations (and
    ``s`` when ``inst.depot_charges``): with the stations no optimal route uses left out
    (:func:`station_bounds`) the multigraph still holds an optimal route.
    """
    check = (lambda: None) if deadline is None else deadline.check
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    p = len(points)
    Q = BATTERY.usable(inst)
    tol = ENERGY_TOL * Q
    cxy, depot_index, station_ids = charge_nodes(inst, stations)  # stations, then s
    kc = len(cxy)
    D = travel(inst, points)
    reach = np.zeros(p)
    if p > 1:
        near = D[1:, 0].copy()
        if kc:
            near = np.minimum(near, travel(inst, points[1:], cxy).min(axis=1))
        reach[1:] = near
    graph = station_graph(cxy, Q, inst=inst)
    dPC = travel(inst, points, cxy) if kc else np.empty((p, 0))
    SP = graph.dist
    cols = {k: [] for k in ("tail", "head", "station", "length", "dep", "arr", "stops",
                            "first", "last")}
    by_pair: dict[tuple[int, int], list[int]] = {}

    def add(u, v, station, length, dep, arr, stops, a, b):
        by_pair.setdefault((u, v), []).append(len(cols["tail"]))
        for key, val in zip(cols, (u, v, station, length, dep, arr, stops, a, b), strict=True):
            cols[key].append(val)

    hops = None
    if kc:
        # number of stops on each shortest path between charging points
        hops = np.full((kc, kc), -1, np.int64)
        for a in range(kc):
            check()
            for b in range(kc):
                if np.isfinite(SP[a, b]):
                    hops[a, b] = len(graph.path(a, b))
    for u in range(p):
        check()
        for v in range(p):
            if u == v:
                continue
            duv = D[u, v]
            if reach[u] + duv + reach[v] <= Q + tol:
                add(u, v, False, duv, duv, np.nan, 0, -1, -1)
            if not kc:
                continue
            ok_a = reach[u] + dPC[u] <= Q + tol
            ok_b = dPC[v] + reach[v] <= Q + tol
            if depot_index >= 0:
                # leaving s through s (or arriving at s through s) is no stop at all
                ok_a[depot_index] &= u != 0
                ok_b[depot_index] &= v != 0
            A, Bs = np.flatnonzero(ok_a), np.flatnonzero(ok_b)
            if not len(A) or not len(Bs):
                continue
            sub = SP[np.ix_(A, Bs)]
            ia, ib = np.nonzero(np.isfinite(sub))
            if not len(ia):
                continue
            dep = dPC[u, A[ia]]
            arr = dPC[v, Bs[ib]]
            length = dep + sub[ia, ib] + arr
            for t in _pareto(dep, length, arr):
                a, b = int(A[ia[t]]), int(Bs[ib[t]])
                add(u, v, True, float(length[t]), float(dep[t]), float(arr[t]),
                    int(hops[a, b]), a, b)
    arr_ = {key: np.array(val) for key, val in cols.items()}
    return Arcs(tail=arr_["tail"].astype(np.intp), head=arr_["head"].astype(np.intp),
                station=arr_["station"].astype(bool), length=arr_["length"].astype(float),
                dep=arr_["dep"].astype(float), arr=arr_["arr"].astype(float),
                stops=arr_["stops"].astype(np.intp), first=arr_["first"].astype(np.intp),
                last=arr_["last"].astype(np.intp), reach=reach, Q=Q, points=points,
                charge_xy=cxy, depot_index=depot_index, graph=graph, by_pair=by_pair,
                station_ids=station_ids)


def station_bounds(inst, points: np.ndarray, dist: np.ndarray, bound: float,
                   deadline: Deadline | None = None) -> np.ndarray:
    r"""``(k,)``: a lower bound on the length of every route through ``points`` that stops at
    each station (inf: no route reaches it).

    ``dist`` is a ``(p, p)`` matrix between the tour points that no stretch of a route
    between them undercuts, and ``bound`` a lower bound on every Hamiltonian cycle of
    ``dist``: the relaxed leg model's legs (hops ``<= Q`` through the charging points)
    and its 1-tree or TSP bound.  Let ``L(u, c)`` be the shortest path from ``u`` to
    station ``c`` with hops ``<= Q`` through charging points.  A route is a closed walk;
    between two charges it flies at most ``Q``, so between any two places it passes, it
    flies at least their ``L`` (or ``dist``; every stretch between two charges is also a
    hop ``<= Q`` by the triangle inequality).  A route stopping at ``c`` visits the tour
    points and ``c`` in some order (first visits), with ``c`` between ``u`` and ``v``; the
    cycle of the tour points with ``c`` cut out costs at least ``bound`` under ``dist``, so
    the route is at least

    .. math:: \text{bound} + \min_{u \ne v} L(u, c) + L(c, v) - \text{dist}(u, v).

    A pair with ``dist(u, v)`` infinite gives no bound (minus infinity).  A station
    ``L(s, c)`` cannot reach is never on a route (inf).  A station whose bound exceeds
    the length of a known route is on no optimal route, so the search may leave it out.
    ``deadline`` is asked once per tour point.
    """
    check = (lambda: None) if deadline is None else deadline.check
    k = inst.k
    if k == 0:
        return np.empty(0)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    p = len(points)
    Q = BATTERY.usable(inst)
    tol = ENERGY_TOL * Q
    cxy, _, _ = charge_nodes(inst)
    SP = station_graph(cxy, Q, inst=inst).dist
    dPC = travel(inst, points, cxy)
    L = np.full((p, k), np.inf)  # tour point -> station, through charging points
    for u in range(p):
        check()
        A = np.flatnonzero(dPC[u] <= Q + tol)
        if len(A):
            L[u] = (dPC[u, A][:, None] + SP[np.ix_(A, np.arange(k))]).min(axis=0)
    dist = np.asarray(dist, dtype=float)
    off = ~np.eye(p, dtype=bool)
    out = np.full(k, np.inf)
    for lo in range(0, k, 256):
        check()
        Lc = L[:, lo:lo + 256]  # (p, b)
        both = Lc[:, None, :] + Lc[None, :, :]  # (p, p, b)
        with np.errstate(invalid="ignore"):
            term = np.where(np.isfinite(dist)[:, :, None], both - dist[:, :, None],
                            np.where(np.isfinite(both), -np.inf, np.inf))
        term[~off] = np.inf
        out[lo:lo + 256] = bound + term.reshape(p * p, -1).min(axis=0)
    out[~np.isfinite(L[0])] = np.inf
    return out


def _arcs_by_point(arcs: Arcs, p: int):
    ins = [np.flatnonzero(arcs.head == u) for u in range(p)]
    outs = [np.flatnonzero(arcs.tail == u) for u in range(p)]
    return ins, outs


def compatible(arcs: Arcs, a_in: np.ndarray, b_out: np.ndarray) -> np.ndarray:
    """``(len(a_in), len(b_out))``: may the arc ``a`` be followed by ``b`` (their energies)?"""
    tol = ENERGY_TOL * arcs.Q
    return arcs.arr_lo[a_in][:, None] + arcs.dep_need[b_out][None, :] <= arcs.Q + tol


def tighten(arcs: Arcs, max_rounds: int = 50, deadline: Deadline | None = None) -> Arcs:
    """The arcs that some feasible route can fly, with their energy bounds ``arr_lo``, ``dep_need``.

    Two bounds per arc, raised to a fixed point: ``arr_lo(a)``, the least
    energy spent on arrival over ``a`` (``arr`` for a station arc; for a
    direct arc from ``w`` its length plus the least ``arr_lo`` of an arc into
    ``w`` that may precede it, 0 from ``s``), and ``dep_need(a)``, the least
    energy ``a`` needs on departure (``dep`` for a station arc; for a direct
    arc into ``v`` its length plus the least ``dep_need`` of an arc out of
    ``v`` that may follow it, nothing more into ``s``).  Arc ``a`` may be
    followed by ``b`` only when ``arr_lo(a) + dep_need(b) <= Q``.  On a
    feasible route the true energies are at least these bounds (by induction
    along the route), so every arc of a feasible route keeps a compatible
    predecessor and successor: the arcs left without one are dropped.  Exact.
    """
    check = (lambda: None) if deadline is None else deadline.check
    p = len(arcs.points)
    Q = arcs.Q
    tol = ENERGY_TOL * Q
    tail, head, st, ln = arcs.tail, arcs.head, arcs.station, arcs.length
    rho = arcs.reach
    arr_lo = np.where(st, arcs.arr, np.where(tail == 0, 0.0, rho[tail]) + ln)
    dep_need = np.where(st, arcs.dep, ln + rho[head])
    alive = np.ones(len(tail), dtype=bool)
    ins, outs = _arcs_by_point(arcs, p)
    for _ in range(max_rounds):
        check()
        changed = False
        for u in range(1, p):
            a_in = ins[u][alive[ins[u]]]
            b_out = outs[u][alive[outs[u]]]
            ok = arr_lo[a_in][:, None] + dep_need[b_out][None, :] <= Q + tol
            dead_in = ~ok.any(axis=1)
            dead_out = ~ok.any(axis=0)
            if dead_in.any() or dead_out.any():
                alive[a_in[dead_in]] = False
                alive[b_out[dead_out]] = False
                changed = True
                keep_i, keep_o = ~dead_in, ~dead_out
                a_in, b_out, ok = a_in[keep_i], b_out[keep_o], ok[np.ix_(keep_i, keep_o)]
            if not len(a_in) or not len(b_out):
                continue
            # direct arcs into u: their need grows by the cheapest compatible continuation
            nd = np.where(ok, dep_need[b_out][None, :], np.inf).min(axis=1)
            di = ~st[a_in]
            new = ln[a_in[di]] + nd[di]
            grow = new > dep_need[a_in[di]] + tol
            if grow.any():
                dep_need[a_in[di][grow]] = new[grow]
                changed = True
            # direct arcs out of u: their arrival energy grows by the cheapest compatible entry
            ok = arr_lo[a_in][:, None] + dep_need[b_out][None, :] <= Q + tol
            na = np.where(ok, arr_lo[a_in][:, None], np.inf).min(axis=0)
            do = ~st[b_out]
            new = ln[b_out[do]] + na[do]
            grow = new > arr_lo[b_out[do]] + tol
            if grow.any():
                arr_lo[b_out[do][grow]] = new[grow]
                changed = True
        # an arc whose own bounds exceed Q cannot be flown
        bad = alive & ((dep_need > Q + tol) | (arr_lo > Q + tol))
        if bad.any():
            alive[bad] = False
            changed = True
        if not changed:
            break
    keep = np.flatnonzero(alive)
    new_index = np.full(len(tail), -1)
    new_index[keep] = np.arange(len(keep))
    by_pair: dict[tuple[int, int], list[int]] = {}
    for pair, idx in arcs.by_pair.items():
        got = [int(new_index[i]) for i in idx if alive[i]]
        if got:
            by_pair[pair] = got
    return dataclasses.replace(
        arcs, tail=tail[keep], head=head[keep], station=st[keep], length=ln[keep],
        dep=arcs.dep[keep], arr=arcs.arr[keep], stops=arcs.stops[keep], first=arcs.first[keep],
        last=arcs.last[keep], by_pair=by_pair, arr_lo=arr_lo[keep], dep_need=dep_need[keep])


def charge_order(arcs: Arcs, order) -> tuple[float, list[int]] | None:
    """Shortest battery-feasible choice of arcs for a fixed closed ``order``.

    A label-setting pass along the order: a label is (energy spent since the
    last charge, length so far); per tour point only the Pareto-minimal labels
    survive, since less energy spent and less length are never worse.  Exact
    over the multigraph's arcs.

    Returns
    -------
    ``(length, arc indices)`` or None when no choice is feasible.
    """
    Q = arcs.Q
    tol = ENERGY_TOL * Q
    order = [int(i) for i in order]
    # labels: (energy, length, parent label, arc)
    labels = [(0.0, 0.0, -1, -1)]
    history = [labels]
    for u, v in zip(order[:-1], order[1:], strict=True):
        cand = []
        lim_v = Q - arcs.reach[v] + tol
        for li, (e, L, _, _) in enumerate(labels):
            for a in arcs.by_pair.get((u, v), ()):
                if arcs.station[a]:
                    if e + arcs.dep[a] <= Q + tol:
                        cand.append((arcs.arr[a], L + arcs.length[a], li, a))
                else:
                    ne = e + arcs.length[a]
                    if ne <= lim_v:
                        cand.append((ne, L + arcs.length[a], li, a))
        if not cand:
            return None
        cand.sort()
        labels = []
        best_len = np.inf
        for lab in cand:
            if lab[1] < best_len - 1e-12 * max(1.0, abs(lab[1])):
                labels.append(lab)
                best_len = lab[1]
        history.append(labels)
    li = min(range(len(labels)), key=lambda i: labels[i][1])
    total = labels[li][1]
    chosen = []
    for t in range(len(history) - 1, 0, -1):
        _, _, parent, a = history[t][li]
        chosen.append(a)
        li = parent
    return float(total), chosen[::-1]


def route_of(arcs: Arcs, order, chosen) -> tuple[Route, np.ndarray]:
    """The route and per-leg lengths of the arcs ``chosen`` along ``order``."""
    pts = arcs.points
    wps = [(Kind.START, 0, *pts[0])]
    legs = []
    for v, a in zip(list(order)[1:], chosen, strict=True):
        if arcs.station[a]:
            for c in arcs.charge_points(arcs.first[a], arcs.last[a]):
                if c == arcs.depot_index:
                    # a mid-route recharge at s (depot_charges)
                    wps.append((Kind.START, 0, *arcs.charge_xy[c]))
                else:
                    sid = c if arcs.station_ids is None else int(arcs.station_ids[c])
                    wps.append((Kind.STATION, sid, *arcs.charge_xy[c]))
        v = int(v)
        wps.append((Kind.START, 0, *pts[0]) if v == 0 else (Kind.SERVICE, v - 1, *pts[v]))
        legs.append(arcs.length[a])
    return Route.from_waypoints(wps), np.array(legs, dtype=float)
