"""The battery model's exact MILP on HiGHS (see :mod:`formulations.energy_tsp` for the model).

Columns: ``x_a`` (binary, arc ``a`` of the multigraph is flown) and ``g_a``
(continuous, energy spent since the last charge when the robot leaves the
tail of ``a``; zero when ``x_a = 0``).  Rows: in- and out-degree 1 at every
tour point, the energy bounds and conservation of ``g``, the compatibility
rows of consecutive arcs (their ``arr_lo`` and ``dep_need``, set by
:func:`~formulations._energy_arcs.tighten`), the aggregate cut
``length <= Q (1 + stops)``, 2-cycle cuts, and connectivity cuts
``x(delta^-(S)) >= 1`` separated in rounds, first on the LP relaxation by
maximum flow, then on the integer solutions by their cycles (HiGHS, restarted
after cuts) or lazily inside one SCIP search (:func:`scip_search`).
"""

from __future__ import annotations

import time

import highspy
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_flow

from tourplan.deadline import Deadline

from ._energy_arcs import Arcs, compatible
from ._highs import new_highs, set_time_left
from ._scip import DeadlineStop, optimize, verdict

__all__ = ["BatteryMILP", "scip_search", "add_rows", "sink_sides", "cut_rounds"]

_CUT_TOL = 1e-4
_FLOW_SCALE = 1 << 20
_INF = highspy.kHighsInf


def _pick_row(a: int, others: np.ndarray, ok: np.ndarray):
    """``x_a <= x(others[ok])``, or the same as ``x_a + x(others[~ok]) <= 1`` (``others``
    sum to 1 by the degree rows) when that is the shorter row."""
    if ok.sum() <= len(ok) // 2:
        got = others[ok]
        return (-_INF, 0.0, np.concatenate([[a], got]), np.concatenate([[1.0], -np.ones(len(got))]))
    return (-_INF, 1.0, np.concatenate([[a], others[~ok]]), None)


def add_rows(h, rows) -> None:
    """Add ``rows`` (``(lo, hi, indices, values or None for ones)``) to the HiGHS model ``h``
    in one call; a row HiGHS refuses (e.g. an index twice) is a RuntimeError."""
    if not rows:
        return
    lo = np.array([r[0] for r in rows], dtype=float)
    hi = np.array([r[1] for r in rows], dtype=float)
    idx = [np.asarray(r[2], dtype=np.int32) for r in rows]
    val = [np.ones(len(i)) if r[3] is None else np.asarray(r[3], float)
           for r, i in zip(rows, idx, strict=True)]
    starts = np.cumsum([0] + [len(i) for i in idx])[:-1].astype(np.int32)
    st = h.addRows(len(rows), lo, hi, int(sum(len(i) for i in idx)), starts,
                   np.concatenate(idx), np.concatenate(val))
    if st == highspy.HighsStatus.kError:  # a warning (tiny values dropped) is no error
        raise RuntimeError(f"HiGHS refused {len(rows)} rows ({st})")


def sink_sides(y: np.ndarray, targets, need: float) -> list[np.ndarray]:
    """Node sets ``S`` not holding node 0 with capacity into ``S`` below ``need``.

    ``y`` is the dense capacity matrix (``y[i, j]`` from ``i`` to ``j``); for each
    target ``v`` not yet inside a set found, a maximum flow from 0 to ``v`` below
    ``need (1 - 1e-4)`` gives the sink side of its minimum cut (the nodes that can
    still reach ``v`` in the residual graph).
    """
    g = csr_matrix(np.rint(y * _FLOW_SCALE).astype(np.int32))
    p = len(y)
    sides = []
    covered = np.zeros(p, dtype=bool)
    for v in targets:
        if covered[v]:
            continue
        res = maximum_flow(g, 0, v, method="dinic")
        if res.flow_value >= need * (1 - _CUT_TOL) * _FLOW_SCALE:
            continue
        residual = (g - res.flow).toarray()
        side = np.zeros(p, dtype=bool)
        side[v] = True
        stack = [v]
        while stack:
            w = stack.pop()
            for z in np.flatnonzero((residual[:, w] > 0) & ~side).tolist():
                side[z] = True
                stack.append(z)
        if side[0]:
            continue
        covered |= side
        sides.append(side)
    return sides


def cut_rounds(h, deadline: Deadline, separate, log, name: str, max_rounds: int = 200,
               on_optimum=None) -> tuple[float, float]:
    """Solve the LP of ``h``, add the cuts ``separate(x)`` finds (it returns how many), again
    until it finds none: ``(bound, seconds of the first solve)``, the bound ``inf`` when the
    LP is infeasible, ``-inf`` when no solve finished.  ``on_optimum(bound, solution)`` sees
    every optimal LP solution."""
    bound, first = -np.inf, 0.0
    for rnd in range(max_rounds):
        if deadline.expired():
            break
        set_time_left(h, deadline.limit())
        t0 = time.perf_counter()
        h.run()
        if rnd == 0:
            first = time.perf_counter() - t0
        st = h.getModelStatus()
        if st != highspy.HighsModelStatus.kOptimal:
            if st == highspy.HighsModelStatus.kInfeasible:
                return np.inf, first
            break
        bound = float(h.getInfo().objective_function_value)
        sol = h.getSolution()
        if on_optimum is not None:
            on_optimum(bound, sol)
        added = separate(np.asarray(sol.col_value))
        log(f"{name} round {rnd}: bound {bound:.6g}, {added} cut(s)")
        if not added:
            break
    return bound, first


class BatteryMILP:
    """The MILP over an arc set; ``run`` returns the best arcs found and the bound."""

    def __init__(self, arcs: Arcs, p: int, log=None, symmetry: bool = True,
                 deadline: Deadline | None = None):
        check = (lambda: None) if deadline is None else deadline.check
        check()  # building the rows of a large multigraph takes a while: check between groups
        self.arcs, self.p = arcs, p
        self.log = log or (lambda msg: None)
        n = len(arcs)
        self.n = n
        h = self.h = new_highs()
        h.setOptionValue("random_seed", 0)
        h.setOptionValue("mip_rel_gap", 1e-9)
        h.setOptionValue("mip_abs_gap", 1e-9)
        Q = arcs.Q
        tail, head = arcs.tail, arcs.head
        # columns 0..n-1: x; n..2n-1: g
        ub_g = np.where(tail == 0, 0.0, Q)
        h.addVars(2 * n, np.zeros(2 * n), np.concatenate([np.ones(n), ub_g]))
        h.changeColsCost(n, np.arange(n, dtype=np.int32), arcs.length)
        h.changeColsIntegrality(n, np.arange(n, dtype=np.int32),
                                np.full(n, highspy.HighsVarType.kInteger, dtype=np.uint8))
        rows = []  # (lo, hi, idx, val)
        for u in range(p):
            rows.append((1.0, 1.0, np.flatnonzero(tail == u), None))
            rows.append((1.0, 1.0, np.flatnonzero(head == u), None))
        xs = np.arange(n)
        lo_g, cap = self._energy_bounds(arcs, p)
        # g_a >= lo_a x_a: the robot reached the tail having spent at least that much
        for a in np.flatnonzero((tail != 0) & (lo_g > 0)).tolist():
            rows.append((0.0, _INF, np.array([n + a, a]), np.array([1.0, -lo_g[a]])))
        check()
        # g_a <= cap_a x_a: enough charge left for what the arc needs until the next charge
        for a in np.flatnonzero(tail != 0).tolist():
            rows.append((-_INF, 0.0, np.array([n + a, a]), np.array([1.0, -cap[a]])))
        check()
        if arcs.arr_lo is not None:
            rows.extend(self._compatibility_rows(arcs, p, check))
        # conservation at every location: leave with what was spent on arrival
        for v in range(1, p):
            out = np.flatnonzero(tail == v)
            ind = np.flatnonzero((head == v) & ~arcs.station)
            ins = np.flatnonzero((head == v) & arcs.station)
            idx = np.concatenate([n + out, n + ind, ind, ins])
            val = np.concatenate([np.ones(len(out)), -np.ones(len(ind)), -arcs.length[ind],
                                  -arcs.arr[ins]])
            rows.append((0.0, 0.0, idx, val))
        check()
        # every stretch between charges is <= Q: length <= Q (1 + number of stops)
        rows.append((-_INF, Q, xs, arcs.length - Q * arcs.stops))
        if p >= 3:
            for u in range(1, p):
                for v in range(u + 1, p):
                    idx = arcs.by_pair.get((u, v), []) + arcs.by_pair.get((v, u), [])
                    if idx:
                        rows.append((-_INF, 1.0, np.array(idx), None))
        self.symmetric = False
        if symmetry and p >= 3:
            rows.append(self._symmetry_row())
            self.symmetric = True
        check()
        self._add_rows(rows)
        self.cuts: set[bytes] = set()
        self.first_lp_seconds = 0.0  # the first LP solve from scratch (lp_rounds)
        # (bound, reduced costs of x) of the last LP solved to optimality (lp_rounds): every
        # route z satisfying the rows then has length >= bound + sum of d_a > 0 over its arcs
        self.lp_reduced: tuple[float, np.ndarray] | None = None

    def _symmetry_row(self):
        """A route flown backwards is as feasible and as long (the multigraph is
        mirror-symmetric): keep the direction whose first location has the smaller index."""
        tail, head = self.arcs.tail, self.arcs.head
        out0, in0 = np.flatnonzero(tail == 0), np.flatnonzero(head == 0)
        return (-_INF, -1.0, np.concatenate([out0, in0]),
                np.concatenate([head[out0], -tail[in0]]).astype(float))

    def add_symmetry(self) -> None:
        """Add the symmetry row now (after an LP whose bound must hold both ways)."""
        if not self.symmetric and self.p >= 3:
            self._add_rows([self._symmetry_row()])
            self.symmetric = True

    @staticmethod
    def _energy_bounds(arcs: Arcs, p: int):
        """Per arc: the least and the most energy spent when leaving its tail."""
        Q, tail, head = arcs.Q, arcs.tail, arcs.head
        if arcs.arr_lo is None:
            lo = arcs.reach[tail].copy()
            cap = np.where(arcs.station, Q - arcs.dep, Q - arcs.length - arcs.reach[head])
        else:
            lo = np.zeros(len(tail))
            for u in range(1, p):
                a_in, b_out = np.flatnonzero(head == u), np.flatnonzero(tail == u)
                if len(a_in) and len(b_out):
                    ok = compatible(arcs, a_in, b_out)
                    lo[b_out] = np.where(ok, arcs.arr_lo[a_in][:, None], np.inf).min(axis=0)
            lo = np.where(np.isfinite(lo), lo, 0.0)
            cap = Q - arcs.dep_need
        lo[tail == 0] = 0.0
        return lo, np.maximum(cap, 0.0)

    @staticmethod
    def _compatibility_rows(arcs: Arcs, p: int, check):
        """``x_a <= x(b out of head(a) that may follow a)`` and the same backwards.

        At a location ``u`` an arc ``a`` in may be followed only by an arc
        ``b`` out with ``arr_lo(a) + dep_need(b) <= Q``; with in- and
        out-degree 1 these rows say so for the LP too (the energy rows alone
        let fractional routes pour the spare charge into station arcs).
        """
        rows = []
        for u in range(1, p):
            check()
            a_in, b_out = np.flatnonzero(arcs.head == u), np.flatnonzero(arcs.tail == u)
            if not len(a_in) or not len(b_out):
                continue
            ok = compatible(arcs, a_in, b_out)
            for i in np.flatnonzero(~ok.all(axis=1)).tolist():
                rows.append(_pick_row(a_in[i], b_out, ok[i]))
            for j in np.flatnonzero(~ok.all(axis=0)).tolist():
                rows.append(_pick_row(b_out[j], a_in, ok[:, j]))
        return rows

    def _add_rows(self, rows):
        add_rows(self.h, rows)

    def add_cut(self, side: np.ndarray) -> bool:
        """``x(delta^-(S)) >= 1`` for the set ``side`` (not holding 0); False if known."""
        key = np.packbits(side).tobytes()
        if key in self.cuts or side[0] or not side.any():
            return False
        self.cuts.add(key)
        a = self.arcs
        idx = np.flatnonzero(side[a.head] & ~side[a.tail])
        self._add_rows([(1.0, _INF, idx, None)])
        return True

    # ------------------------------------------------------------------ LP rounds
    def _violated_lp(self, x: np.ndarray) -> list[np.ndarray]:
        p, a = self.p, self.arcs
        y = np.zeros((p, p))
        np.add.at(y, (a.tail, a.head), x)
        return sink_sides(y, range(1, p), 1.0)

    def lp_rounds(self, deadline: Deadline, max_rounds: int = 200) -> float:
        """Cut the LP relaxation until no connectivity cut is violated; its bound."""
        h = self.h
        n = self.n
        h.changeColsIntegrality(n, np.arange(n, dtype=np.int32),
                                np.full(n, highspy.HighsVarType.kContinuous, dtype=np.uint8))

        def keep(bound, sol):
            self.lp_reduced = (bound, np.asarray(sol.col_dual, dtype=float)[:n].copy())

        try:
            bound, self.first_lp_seconds = cut_rounds(
                h, deadline, lambda x: sum(self.add_cut(s) for s in self._violated_lp(x[:n])),
                self.log, "LP", max_rounds, on_optimum=keep)
        finally:
            h.changeColsIntegrality(n, np.arange(n, dtype=np.int32),
                                    np.full(n, highspy.HighsVarType.kInteger, dtype=np.uint8))
        return bound

    # ----------------------------------------------------------------- MIP rounds
    def cycles(self, chosen: np.ndarray) -> list[np.ndarray]:
        """The cycles of the successor map of the arcs ``chosen`` (boolean sets)."""
        succ = np.full(self.p, -1)
        succ[self.arcs.tail[chosen]] = self.arcs.head[chosen]
        seen = np.zeros(self.p, dtype=bool)
        out = []
        for s in range(self.p):
            if seen[s]:
                continue
            side = np.zeros(self.p, dtype=bool)
            w = s
            while not side[w]:
                side[w] = True
                w = succ[w]
            seen |= side
            out.append(side)
        return out

    def hint(self, chosen, energy):
        """Start the MIP from the arcs ``chosen`` with departure energies ``energy``."""
        col = np.zeros(2 * self.n)
        col[chosen] = 1.0
        col[self.n + np.asarray(chosen, dtype=np.intp)] = energy
        self.h.setSolution(2 * self.n, np.arange(2 * self.n, dtype=np.int32), col)

    def mip(self, deadline: Deadline, interrupt: bool = False):
        """One MIP solve: ``(status, chosen arcs or None, dual bound, subtour sides seen)``.

        Every improving solution HiGHS finds is checked for subtours; their
        cycles come back as cuts for the next round.  With ``interrupt`` the
        solve stops at the first improving solution that is not one cycle.
        """
        h = self.h
        if deadline.expired():
            return "time", None, -np.inf, []
        set_time_left(h, deadline.limit())
        seen: list[np.ndarray] = []
        state = {"stop": False, "late": False}

        def on_solution(e):
            x = np.asarray(e.data_out.mip_solution)[: self.n]
            chosen = np.flatnonzero(x > 0.5)
            if len(chosen) != self.p:
                return
            cyc = self.cycles(chosen)
            if len(cyc) > 1:
                seen.extend(c for c in cyc if not c[0])
                state["stop"] = interrupt

        def on_interrupt(e):
            # HiGHS keeps the flag between solves: set it every time.  The deadline too:
            # HiGHS's own time limit is checked seldom under load (60 s over, measured)
            if not state["late"] and deadline.expired():  # one check past the deadline
                state["late"] = True
            e.interrupt(state["stop"] or state["late"])

        h.cbMipImprovingSolution.subscribe(on_solution)
        h.cbMipInterrupt.subscribe(on_interrupt)
        try:
            h.run()
        finally:
            h.cbMipImprovingSolution.unsubscribe(on_solution)
            h.cbMipInterrupt.unsubscribe(on_interrupt)
        st = h.getModelStatus()
        info = h.getInfo()
        bound = float(info.mip_dual_bound) if np.isfinite(info.mip_dual_bound) else -np.inf
        if st == highspy.HighsModelStatus.kInfeasible:
            return "infeasible", None, np.inf, seen
        chosen = None
        if info.primal_solution_status == 2:  # kSolutionStatusFeasible
            x = np.asarray(h.getSolution().col_value)[: self.n]
            chosen = np.flatnonzero(x > 0.5)
            if len(chosen) != self.p:
                chosen = None
        if st == highspy.HighsModelStatus.kOptimal:
            return "optimal", chosen, bound, seen
        if state["stop"] and not state["late"]:
            return "interrupted", chosen, bound, seen
        return "time", chosen, bound, seen


class _Connectivity:
    """The cuts ``x(delta^-(S)) >= 1`` separated lazily inside one SCIP search.

    A pyscipopt constraint handler without constraints of its own: integral
    solutions are checked and enforced by their cycles (one cut per cycle
    not through ``s``); the LP rounds on HiGHS have separated the root's
    fractional ones already.  Every cut is a global row.  ``deadline`` is
    asked in every callback; past it the search stops.
    """

    def __init__(self, milp: BatteryMILP, xs, deadline: Deadline):
        from pyscipopt import SCIP_RESULT as R
        from pyscipopt import Conshdlr, quicksum

        outer = self
        self.ncuts = 0
        arcs, p = milp.arcs, milp.p
        known = milp.cuts

        def values(model, sol):
            return np.fromiter((model.getSolVal(sol, v) for v in xs), float, len(xs))

        def add(model, side) -> bool:
            key = np.packbits(side).tobytes()
            if key in known or side[0] or not side.any():
                return False
            known.add(key)
            idx = np.flatnonzero(side[arcs.head] & ~side[arcs.tail])
            model.addCons(quicksum(xs[k] for k in idx.tolist()) >= 1.0,
                          name=f"conn{len(known)}", removable=False)
            outer.ncuts += 1
            return True

        def one_cycle(x) -> list[np.ndarray] | None:
            chosen = np.flatnonzero(x > 0.5)
            if len(chosen) != p:
                return []  # not a successor map (cannot happen with the degree rows)
            cyc = milp.cycles(chosen)
            return None if len(cyc) == 1 else cyc

        def enforce(model):
            stop(model)
            cyc = one_cycle(values(model, None))
            if cyc is None:
                return {"result": R.FEASIBLE}
            added = sum(add(model, c) for c in cyc if not c[0])
            # a known cut violated means SCIP dropped it from the LP: still infeasible
            return {"result": R.CONSADDED if added else R.INFEASIBLE}

        stop = self.stop = DeadlineStop(deadline)

        class Handler(Conshdlr):
            def conscheck(self, constraints, solution, checkintegrality, checklprows,
                          printreason, completely):
                cyc = one_cycle(values(self.model, solution))
                return {"result": R.FEASIBLE if cyc is None else R.INFEASIBLE}

            def consenfolp(self, constraints, nusefulconss, solinfeasible):
                return enforce(self.model)

            def consenfops(self, constraints, nusefulconss, solinfeasible, objinfeasible):
                return enforce(self.model)

            def conslock(self, constraint, locktype, nlockspos, nlocksneg):
                pass  # the degree equations lock every arc both ways

        self.handler = Handler()


def scip_search(milp: BatteryMILP, deadline: Deadline, chosen=None, energy=None, log=None):
    """Branch and cut on SCIP over the model built (and cut) so far on HiGHS.

    The HiGHS model is handed over as an MPS file (every row, the LP rounds'
    cuts included); connectivity is separated lazily (:class:`_Connectivity`)
    inside the one search, and ``chosen`` / ``energy`` (an incumbent's arcs
    and departure energies) start it.  Returns ``(status, chosen arcs or None,
    dual bound)`` with status ``"optimal"``, ``"infeasible"`` or ``"time"``.
    """
    import os
    import tempfile

    from pyscipopt import Model

    log = log or (lambda msg: None)
    if deadline.expired():
        return "time", None, -np.inf
    n = milp.n
    h = milp.h
    model = Model("battery")
    model.hideOutput()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "battery.mps")
        h.writeModel(path)
        model.readProblem(path)
    model.setParam("misc/allowstrongdualreds", False)
    model.setParam("limits/gap", 0.0)
    model.setParam("limits/absgap", 1e-9)
    model.setParam("randomization/randomseedshift", 0)
    byname = {v.name: v for v in model.getVars()}
    cols = [byname[f"c{i}"] for i in range(2 * n)]
    xs = cols[:n]
    conn = _Connectivity(milp, xs, deadline)
    model.includeConshdlr(conn.handler, "connectivity", "x(delta^-(S)) >= 1",
                          sepapriority=1000, enfopriority=-1, chckpriority=-1, sepafreq=1,
                          propfreq=-1, eagerfreq=-1, maxprerounds=0, delaysepa=False,
                          needscons=False)
    if chosen is not None:
        sol = model.createSol()
        for a, e in zip(np.asarray(chosen).tolist(), np.asarray(energy).tolist(), strict=True):
            model.setSolVal(sol, xs[a], 1.0)
            model.setSolVal(sol, cols[n + a], float(e))
        model.addSol(sol, free=True)
    status, dual = verdict(model, optimize(model, deadline, conn.stop))
    best = None
    if model.getNSols() > 0:
        s = model.getBestSol()
        x = np.fromiter((model.getSolVal(s, v) for v in xs), float, n)
        got = np.flatnonzero(x > 0.5)
        if len(got) == milp.p and len(milp.cycles(got)) == 1:
            best = got
    log(f"SCIP {status}: {model.getNNodes()} nodes, {conn.ncuts} lazy cuts, bound {dual:.6g}")
    return status, (None if status == "infeasible" else best), dual
