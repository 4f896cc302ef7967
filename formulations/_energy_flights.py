r"""The battery model's exact TSP as a set partitioning over flights (issue 20, item 2).

At a budget close to the least one a route splits into short *flights*
between consecutive charges: a flight leaves a charging point (or ``s``,
which the robot leaves full), serves a chain of locations over direct
segments and lands at a charging point (or back at ``s``), within the usable
budget ``Q``.  Between flights the robot hops from charging point to
charging point (hops ``<= Q``).  A route is then an Eulerian walk through
``s`` over its flights and hops: every charging point has even degree (it
is entered as often as it is left), ``s`` has degree 2 unless it charges
mid-route (``inst.depot_charges``; then it is a charging point like the
others), and the multigraph is connected.  Conversely every connected,
even multigraph through ``s`` holding one flight over each location is a
route: an Euler walk from ``s`` flies every flight from a full battery.

*Columns.*  Per (start end, last end, set of locations) only the shortest
chain is kept (any other order of the same set between the same ends is
interchangeable with it); flights are undirected (distances are symmetric),
so an unordered pair of ends.  The chains are grown one location at a time
from every end point, a chain ``(set, last)`` kept only at its least length
and only while it can still land: ``length + d(last, w) + rho(w) <= Q``
with ``rho(w)`` the distance from ``w`` to its nearest end.  Hops are
integer columns in ``{0, 1, 2}`` on the pairs of end points within ``Q``
(an optimum never repeats a hop three times: dropping two copies keeps
every degree even and the walk connected).

*Rows.*  Each location in exactly one flight; the degree of each charging
point equals ``2 z_c`` (``z_c`` integer), that of ``s`` 2 when it does not
charge.  Connectivity: on the graph of end points and locations in which a
flight is its chain of segments, every set ``S`` not holding ``s`` but
holding a location is crossed at least twice,
``sum_f cross_f(S) x_f + sum_h cross_h(S) y_h >= 2``, separated by maximum
flow on the LP relaxation in rounds, then from the disconnected integer
solutions of the MIP (HiGHS, stopped at the first such incumbent, the cut
added, resumed), as :class:`formulations._energy_battery.BatteryMILP` does.

Its LP bound is that of a set partitioning model (as for vehicle routing):
far tighter than the arc formulation's when flights hold few locations.
The enumeration stops past ``max_flights`` columns (the caller goes on with
the arc formulation).  The recharge rule is the multigraph's
(:class:`~formulations._energy_arcs.Arcs`: charge nodes, ``Q``, the
station graph): an integer solution's order is charged again by
:func:`~formulations._energy_arcs.charge_order`, never longer than the
flights (each stretch is one of the multigraph's arcs or dominated by one).
"""

from __future__ import annotations

from dataclasses import dataclass

import highspy
import numpy as np
from scipy.sparse import csc_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components

from tourplan.deadline import Deadline
from tourplan.models import BATTERY
from tourplan.zones import travel

from ._energy_arcs import ENERGY_TOL, Arcs, charge_nodes
from ._energy_battery import add_rows, cut_rounds, sink_sides
from ._highs import new_highs
from ._scip import DeadlineStop, optimize, verdict

__all__ = ["Flights", "enumerate_flights", "FlightMILP", "scip_search", "MAX_FLIGHTS",
           "MAX_LOCATIONS"]

MAX_FLIGHTS = 50_000
"""Most flight columns enumerated; beyond, :func:`enumerate_flights` gives up (None)."""
MAX_LOCATIONS = 62
"""Most locations (a flight's set is one int64 bit mask)."""
_CUT_TOL = 1e-4
_INF = highspy.kHighsInf


@dataclass(frozen=True, eq=False)
class Flights:
    """The flights and hops over the end points ``0`` (``s``), ``1..k`` (the stations).

    Attributes
    ----------
    a, b
        End points of each flight (``a <= b``).
    mask
        Set of locations of each flight (bit ``v - 1`` for tour point ``v``).
    length
        Its length.
    chains
        Per flight, the tour points of its chain in order from ``a`` to ``b``.
    hop_a, hop_b, hop_len
        The hops: pairs of end points within ``Q`` and their lengths.
    charging
        ``(1 + k,)`` True where the robot recharges (the stations; ``s`` when
        ``depot_charges``).
    m
        Number of locations.
    """

    a: np.ndarray
    b: np.ndarray
    mask: np.ndarray
    length: np.ndarray
    chains: list
    hop_a: np.ndarray
    hop_b: np.ndarray
    hop_len: np.ndarray
    charging: np.ndarray
    m: int

    def __len__(self) -> int:
        return len(self.a)


def _end_of(arcs: Arcs, c: int) -> int:
    """End-point index of the multigraph's charging node ``c`` (s is end 0)."""
    return 0 if c == arcs.depot_index else c + 1


def enumerate_flights(inst, points: np.ndarray, deadline: Deadline | None = None,
                      max_flights: int = MAX_FLIGHTS, stations=None) -> Flights | None:
    """Every non-dominated flight over ``points`` (row 0 ``s``); None past ``max_flights``
    columns or beyond :data:`MAX_LOCATIONS` locations.

    The charging points and ``Q`` are the battery model's
    (:data:`tourplan.models.BATTERY`), as in
    :func:`~formulations._energy_arcs.build_arcs`.  ``deadline`` is checked once per
    layer and start; past it :class:`~tourplan.deadline.DeadlineExpired` is raised.
    ``stations`` (indices into ``inst.stations``, None: all) restricts the end points as
    ``build_arcs``'s does (station ``stations[i]`` is end ``i + 1``).
    """
    check = (lambda: None) if deadline is None else deadline.check
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    p = len(pts)
    m = p - 1
    if m > MAX_LOCATIONS or m < 1:
        return None
    Q = BATTERY.usable(inst)
    tol = ENERGY_TOL * Q
    # the end points: s, then the charge nodes other than s (s charges when depot_charges)
    cxy, depot_index, ids = charge_nodes(inst, stations)
    ends = np.vstack([pts[:1], cxy[:len(ids)]])
    ne = len(ends)
    charging = np.ones(ne, dtype=bool)
    charging[0] = depot_index >= 0
    D = travel(inst, pts[1:])  # between locations (0-based)
    DE = travel(inst, pts[1:], ends)  # (m, ne)
    rho = DE.min(axis=1)
    bit = np.int64(1) << np.arange(m, dtype=np.int64)
    # the flights found: ends, set, length, and (layer, index) of the chain until rebuilt
    fa, fb, fmask, flen, fchain = [], [], [], [], []
    total = 0
    for e in range(ne):
        check()
        first_of_start = len(fchain)
        # layer 1: chains e -> v
        v = np.flatnonzero(DE[:, e] + rho <= Q + tol)
        masks = bit[v]
        last = v.astype(np.int64)
        length = DE[v, e]
        parent = np.full(len(v), -1, np.int64)
        layers = []
        while len(last):
            check()
            layers.append((masks, last, length, parent))
            # close: land at every end b >= e within reach
            land = length[:, None] + DE[last] <= Q + tol  # (n, ne)
            land[:, :e] = False
            ii, bb = np.nonzero(land)
            if len(ii):
                L = length[ii] + DE[last[ii], bb]
                # keep the shortest per (b, mask)
                order = np.lexsort((L, masks[ii], bb))
                ii, bb, L = ii[order], bb[order], L[order]
                mk = masks[ii]
                first = np.ones(len(ii), dtype=bool)
                first[1:] = (bb[1:] != bb[:-1]) | (mk[1:] != mk[:-1])
                ii, bb, L = ii[first], bb[first], L[first]
                total += len(ii)
                if total > max_flights:
                    return None
                depth = len(layers) - 1
                for i, b_, l_ in zip(ii.tolist(), bb.tolist(), L.tolist(), strict=True):
                    fa.append(e)
                    fb.append(b_)
                    fmask.append(int(masks[i]))
                    flen.append(l_)
                    fchain.append((depth, i))
            # extend
            ext = (length[:, None] + D[last] + rho[None, :] <= Q + tol) & \
                ((masks[:, None] & bit[None, :]) == 0)
            ii, ww = np.nonzero(ext)
            if not len(ii):
                break
            nm = masks[ii] | bit[ww]
            nl = length[ii] + D[last[ii], ww]
            order = np.lexsort((nl, ww, nm))
            ii, ww, nm, nl = ii[order], ww[order], nm[order], nl[order]
            first = np.ones(len(ii), dtype=bool)
            first[1:] = (nm[1:] != nm[:-1]) | (ww[1:] != ww[:-1])
            masks, last, length, parent = nm[first], ww[first].astype(np.int64), nl[first], \
                ii[first]
            if len(masks) > 4 * max_flights:
                return None
        # the chains of this start's flights, from the layers' parent pointers
        for t in range(first_of_start, len(fchain)):
            depth, i = fchain[t]
            seq = []
            while depth >= 0:
                _, lst, _, par = layers[depth]
                seq.append(int(lst[i]) + 1)  # tour point
                i = par[i]
                depth -= 1
            fchain[t] = seq[::-1]
    a = np.array(fa, dtype=np.intp)
    b = np.array(fb, dtype=np.intp)
    mask = np.array(fmask, dtype=np.int64)
    length = np.array(flen, dtype=float)
    # undirected: each (a <= b, mask) was closed from a only; sort, keep the shortest
    order = np.lexsort((length, mask, b, a))
    a, b, mask, length = a[order], b[order], mask[order], length[order]
    fchain = [fchain[i] for i in order.tolist()]
    first = np.ones(len(a), dtype=bool)
    first[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1]) | (mask[1:] != mask[:-1])
    keep = np.flatnonzero(first)
    a, b, mask, length = a[keep], b[keep], mask[keep], length[keep]
    fchain = [fchain[i] for i in keep.tolist()]
    # hops between end points within Q (never s -> s)
    DD = travel(inst, ends)
    ha, hb = np.nonzero(np.triu(DD <= Q + tol, 1))
    return Flights(a=a, b=b, mask=mask, length=length, chains=fchain, hop_a=ha, hop_b=hb,
                   hop_len=DD[ha, hb], charging=charging, m=m)


class FlightMILP:
    """The set partitioning MILP over :class:`Flights` on HiGHS, connectivity cut in rounds."""

    def __init__(self, fl: Flights, log=None):
        self.fl = fl
        self.log = log or (lambda msg: None)
        m = fl.m
        nf, nh = len(fl), len(fl.hop_a)
        ne = len(fl.charging)
        nz = int(fl.charging.sum())
        self.nf, self.nh, self.nz = nf, nh, nz
        self.ncol = nf + nh + nz
        h = self.h = new_highs()
        h.setOptionValue("random_seed", 0)
        h.setOptionValue("mip_rel_gap", 1e-9)
        h.setOptionValue("mip_abs_gap", 1e-9)
        zub = float(m + 2 * nh + 1)
        lo = np.zeros(self.ncol)
        hi = np.concatenate([np.ones(nf), np.full(nh, 2.0), np.full(nz, zub)])
        zs = np.flatnonzero(fl.charging)
        if fl.charging[0]:
            lo[nf + nh] = 1.0  # s, a charging point, is on the route
        h.addVars(self.ncol, lo, hi)
        h.changeColsCost(nf + nh, np.arange(nf + nh, dtype=np.int32),
                         np.concatenate([fl.length, fl.hop_len]))
        self._integer(True)
        rows = []
        # cover: every location in exactly one flight
        bits = ((fl.mask[:, None] >> np.arange(m, dtype=np.int64)[None, :]) & 1).astype(bool)
        for v in range(m):
            rows.append((1.0, 1.0, np.flatnonzero(bits[:, v]), None))
        # degree
        zcol = {int(c): nf + nh + i for i, c in enumerate(zs.tolist())}
        for c in range(ne):
            idx, val = [], []
            for side in (fl.a, fl.b):
                got = np.flatnonzero(side == c)
                idx.append(got)
                val.append(np.ones(len(got)))
            for side in (fl.hop_a, fl.hop_b):
                got = np.flatnonzero(side == c)
                idx.append(nf + got)
                val.append(np.ones(len(got)))
            # a loop (a == b) counts twice: it appears in both lists (merged: HiGHS refuses
            # a row holding an index twice)
            idx, inv = np.unique(np.concatenate(idx), return_inverse=True)
            val = np.bincount(inv, weights=np.concatenate(val))
            if c in zcol:
                rows.append((0.0, 0.0, np.concatenate([idx, [zcol[c]]]),
                             np.concatenate([val, [-2.0]])))
            else:
                rows.append((2.0, 2.0, idx, val))
        self._add_rows(rows)
        # the chain edges of each flight, for the cuts: node ids 0..ne-1 ends, ne + v - 1 locs
        self.nn = ne + m
        ea, eb, ef = [], [], []
        for f, (a, b, ch) in enumerate(zip(fl.a.tolist(), fl.b.tolist(), fl.chains,
                                           strict=True)):
            nodes = [a, *[ne + v - 1 for v in ch], b]
            ea.extend(nodes[:-1])
            eb.extend(nodes[1:])
            ef.extend([f] * (len(nodes) - 1))
        self.ea = np.array(ea + fl.hop_a.tolist(), dtype=np.intp)
        self.eb = np.array(eb + fl.hop_b.tolist(), dtype=np.intp)
        self.ecol = np.array(ef + (nf + np.arange(nh)).tolist(), dtype=np.intp)
        self.cuts: set[bytes] = set()
        self.first_lp_seconds = 0.0

    def _integer(self, on: bool):
        n = self.ncol
        kind = highspy.HighsVarType.kInteger if on else highspy.HighsVarType.kContinuous
        self.h.changeColsIntegrality(n, np.arange(n, dtype=np.int32),
                                     np.full(n, kind, dtype=np.uint8))

    def _add_rows(self, rows):
        add_rows(self.h, rows)

    def add_cut(self, side: np.ndarray) -> bool:
        """``sum cross(S) >= 2`` for the node set ``side`` (not holding s, holding a location)."""
        key = np.packbits(side).tobytes()
        if key in self.cuts or side[0]:
            return False
        self.cuts.add(key)
        cross = side[self.ea] != side[self.eb]
        cols, cnt = np.unique(self.ecol[cross], return_counts=True)
        self._add_rows([(2.0, _INF, cols, cnt.astype(float))])
        return True

    def _capacity(self, x: np.ndarray):
        w = x[self.ecol]
        g = np.zeros((self.nn, self.nn))
        np.add.at(g, (self.ea, self.eb), w)
        return g + g.T

    def _violated_lp(self, x: np.ndarray) -> list[np.ndarray]:
        """Node sets holding a location that the LP solution ``x`` crosses less than twice."""
        return sink_sides(self._capacity(x), range(len(self.fl.charging), self.nn), 2.0)

    def components(self, x: np.ndarray) -> list[np.ndarray]:
        """Node sets of the used multigraph's components not holding s (with a location)."""
        g = self._capacity(x) > 0.5
        _, lab = connected_components(csr_matrix(g), directed=False)
        ne = len(self.fl.charging)
        out = []
        for c in np.unique(lab[ne:]).tolist():
            if c != lab[0]:
                out.append(lab == c)
        return out

    def lp_rounds(self, deadline: Deadline, max_rounds: int = 200) -> float:
        """Cut the LP relaxation until no connectivity cut is violated; its bound."""
        self._integer(False)
        try:
            bound, self.first_lp_seconds = cut_rounds(
                self.h, deadline, lambda x: sum(self.add_cut(s) for s in self._violated_lp(x)),
                self.log, "flight LP", max_rounds)
        finally:
            self._integer(True)
        return bound

    def order_of(self, x: np.ndarray) -> np.ndarray | None:
        """The closed order of tour points of an Euler walk from s over a connected integer
        solution ``x`` (None when it is not connected)."""
        if self.components(x):
            return None
        fl, nf, nh = self.fl, self.nf, self.nh
        adj: dict[int, list] = {}
        eid = 0
        for f in np.flatnonzero(x[:nf] > 0.5).tolist():
            a, b = int(fl.a[f]), int(fl.b[f])
            adj.setdefault(a, []).append((b, eid, f, True))
            adj.setdefault(b, []).append((a, eid, f, False))
            eid += 1
        for j in range(nh):
            for _ in range(int(round(x[nf + j]))):
                a, b = int(fl.hop_a[j]), int(fl.hop_b[j])
                adj.setdefault(a, []).append((b, eid, -1, True))
                adj.setdefault(b, []).append((a, eid, -1, False))
                eid += 1
        used = np.zeros(eid, dtype=bool)
        # Hierholzer: a stack of (node, edge taken into it)
        stack = [(0, None)]
        walk = []
        ptr = {u: 0 for u in adj}
        while stack:
            u, via = stack[-1]
            lst = adj.get(u, [])
            while ptr.get(u, 0) < len(lst) and used[lst[ptr[u]][1]]:
                ptr[u] += 1
            if ptr.get(u, 0) < len(lst):
                w, e, f, fwd = lst[ptr[u]]
                used[e] = True
                stack.append((w, (f, fwd)))
            else:
                stack.pop()
                walk.append(via)
        walk = walk[::-1][1:]  # the edges in walk order from s (the first entry is None)
        order = [0]
        for f, fwd in walk:
            if f >= 0:
                ch = fl.chains[f]
                order.extend(ch if fwd else ch[::-1])
        order.append(0)
        return np.array(order, dtype=np.intp)

    def columns_of(self, arcs: Arcs, chosen) -> np.ndarray | None:
        """The integer solution of a route given by its multigraph arcs ``chosen`` (in order
        from s): its flights, hops and halved degrees; None when a flight is missing."""
        fl, nf, nh = self.fl, self.nf, self.nh
        if not hasattr(self, "_index"):
            self._index = {(int(a), int(b), int(mk)): f for f, (a, b, mk) in enumerate(
                zip(fl.a.tolist(), fl.b.tolist(), fl.mask.tolist(), strict=True))}
            self._hop = {(int(a), int(b)): j for j, (a, b) in enumerate(
                zip(fl.hop_a.tolist(), fl.hop_b.tolist(), strict=True))}
        x = np.zeros(self.ncol)
        deg = np.zeros(len(fl.charging))
        state = {"start": 0, "mask": 0}

        def close(end):
            a, b = sorted((state["start"], end))
            f = self._index.get((a, b, state["mask"]))
            if f is None:
                return False
            x[f] += 1
            deg[a] += 1
            deg[b] += 1
            return True

        def hop(u, w):
            if u == w:
                return True
            j = self._hop.get(tuple(sorted((u, w))))
            if j is None:
                return False
            x[nf + j] += 1
            deg[u] += 1
            deg[w] += 1
            return True

        for a in np.asarray(chosen).tolist():
            v = int(arcs.head[a])
            if arcs.station[a]:
                path = [_end_of(arcs, c) for c in arcs.charge_points(arcs.first[a], arcs.last[a])]
                if state["mask"]:
                    if not close(path[0]):
                        return None
                elif not hop(state["start"], path[0]):
                    return None
                for u, w in zip(path[:-1], path[1:], strict=True):
                    if not hop(u, w):
                        return None
                state["start"], state["mask"] = path[-1], 0
                if v == 0:
                    if not hop(path[-1], 0):
                        return None
                    continue
            if v == 0:
                if not close(0):
                    return None
                continue
            state["mask"] |= 1 << (v - 1)
        if (x[:nf] > 1).any() or (x[nf:nf + nh] > 2).any():
            return None
        x[nf + nh:] = deg[fl.charging] / 2
        return x


def scip_search(fm: FlightMILP, deadline: Deadline, start: np.ndarray | None = None, log=None,
                params: dict | None = None):
    """Branch and cut on SCIP: connectivity separated lazily (max flow on every LP solution,
    components on integral ones) in one search.  ``(status, x or None, dual bound)``.

    The model is :class:`FlightMILP`'s (its LP rounds' cuts included); ``start`` a
    solution of it (:meth:`FlightMILP.columns_of`) to start from; ``params`` more SCIP
    parameters (``{"name": value}``).  ``deadline`` is asked in every callback.
    """
    from pyscipopt import SCIP_RESULT as R
    from pyscipopt import Conshdlr, Model, quicksum

    log = log or (lambda msg: None)
    if deadline.expired():
        return "time", None, -np.inf
    model = Model("flights")
    model.hideOutput()
    model.setParam("limits/gap", 0.0)
    model.setParam("limits/absgap", 1e-9)
    model.setParam("randomization/randomseedshift", 0)
    model.setParam("misc/allowstrongdualreds", False)
    model.setParam("misc/allowweakdualreds", False)
    # probing took 2/3 of the search (23 of 35 s on a 25 + 10 instance), for nothing
    model.setParam("propagating/probing/maxprerounds", 0)
    model.setParams(params or {})
    h = fm.h
    lp = h.getLp()
    ncol = fm.ncol
    cost = np.asarray(lp.col_cost_)
    clo, chi = np.asarray(lp.col_lower_), np.asarray(lp.col_upper_)
    xs = []
    for j in range(ncol):
        vt = "B" if j < fm.nf else "I"
        xs.append(model.addVar(vtype=vt, lb=float(clo[j]), ub=float(chi[j]), obj=float(cost[j])))
    mat = lp.a_matrix_
    start_, index_, value_ = (np.asarray(mat.start_), np.asarray(mat.index_),
                              np.asarray(mat.value_))
    # HiGHS stores columns: rebuild the rows
    A = csc_matrix((value_, index_, start_), shape=(lp.num_row_, ncol)).tocsr()
    rlo, rhi = np.asarray(lp.row_lower_), np.asarray(lp.row_upper_)
    for i in range(lp.num_row_):
        row = A.getrow(i)
        expr = quicksum(float(v) * xs[j] for j, v in zip(row.indices.tolist(),
                                                         row.data.tolist(), strict=True))
        lo_, hi_ = float(rlo[i]), float(rhi[i])
        if lo_ == hi_:
            model.addCons(expr == lo_)
        elif np.isfinite(lo_) and np.isfinite(hi_):
            model.addCons(lo_ <= (expr <= hi_))
        elif np.isfinite(lo_):
            model.addCons(expr >= lo_)
        else:
            model.addCons(expr <= hi_)
    stats = {"cuts": 0}
    stop = DeadlineStop(deadline)

    def values(mdl, sol):
        return np.fromiter((mdl.getSolVal(sol, v) for v in xs), float, ncol)

    def add(mdl, side, sepa=None) -> bool:
        key = np.packbits(side).tobytes()
        if side[0] or key in fm.cuts:
            return False
        cross = side[fm.ea] != side[fm.eb]
        cols, cnt = np.unique(fm.ecol[cross], return_counts=True)
        if sepa is not None and float(cnt @ sepa[cols]) >= 2 - _CUT_TOL:
            return False
        fm.cuts.add(key)
        mdl.addCons(quicksum(float(c) * xs[j] for j, c in zip(cols.tolist(), cnt.tolist(),
                                                              strict=True)) >= 2.0,
                    removable=False)
        stats["cuts"] += 1
        return True

    def enforce(mdl):
        stop(mdl)
        x = values(mdl, None)
        comps = fm.components(x)
        if not comps:
            return {"result": R.FEASIBLE}
        added = sum(add(mdl, c) for c in comps)
        return {"result": R.CONSADDED if added else R.INFEASIBLE}

    class Handler(Conshdlr):
        def conscheck(self, constraints, solution, checkintegrality, checklprows, printreason,
                      completely):
            x = values(self.model, solution)
            return {"result": R.INFEASIBLE if fm.components(x) else R.FEASIBLE}

        def consenfolp(self, constraints, nusefulconss, solinfeasible):
            return enforce(self.model)

        def consenfops(self, constraints, nusefulconss, solinfeasible, objinfeasible):
            return enforce(self.model)

        def conssepalp(self, constraints, nusefulconss):
            stop(self.model)
            x = values(self.model, None)
            added = sum(add(self.model, s, sepa=x) for s in fm._violated_lp(x))
            return {"result": R.CONSADDED if added else R.DIDNOTFIND}

        def conslock(self, constraint, locktype, nlockspos, nlocksneg):
            pass

    handler = Handler()
    model.includeConshdlr(handler, "connectivity", "flights cross every cut twice",
                          sepapriority=1000, enfopriority=-1, chckpriority=-1, sepafreq=1,
                          propfreq=-1, eagerfreq=-1, maxprerounds=0, delaysepa=False,
                          needscons=False)
    if start is not None:
        sol = model.createSol()
        for j in np.flatnonzero(start).tolist():
            model.setSolVal(sol, xs[j], float(start[j]))
        model.addSol(sol, free=True)
    status, dual = verdict(model, optimize(model, deadline, stop))
    best = None
    if model.getNSols() > 0:
        x = values(model, model.getBestSol())
        if not fm.components(x):
            best = np.rint(x)
    log(f"SCIP {status}: {model.getNNodes()} nodes, {stats['cuts']} lazy cuts, "
        f"bound {dual:.6g}")
    return status, (None if status == "infeasible" else best), dual
