"""formulations._scip.optimize: SCIP against a deadline on any clock, in CPU slices, Ctrl-C
passed on."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import tourplan as tp
from formulations import _scip, energy_tsp
from formulations._energy_arcs import build_arcs, tighten
from tests.test_energy_exact_battery import FINISH, brute_orders, instances
from tourplan.deadline import Deadline

pyscipopt = pytest.importorskip("pyscipopt")


def knapsack(seed: int = 0, n: int = 50, k: int = 5):
    """A random 0-1 knapsack with ``k`` rows: SCIP takes a few hundred LPs (about 0.3 s)."""
    rng = np.random.default_rng(seed)
    weights = rng.integers(100, 1000, (k, n))
    value = rng.integers(100, 1000, n)
    m = pyscipopt.Model()
    m.hideOutput()
    m.setParam("randomization/randomseedshift", 0)
    x = [m.addVar(vtype="B", obj=-float(c)) for c in value]
    for row in weights:
        m.addCons(pyscipopt.quicksum(float(a) * xi for a, xi in zip(row, x, strict=True))
                  <= float(row.sum() // 2))
    return m


def test_an_unlimited_deadline_solves_to_the_optimum():
    m = knapsack()
    assert _scip.optimize(m, Deadline.of(None)) == "optimal"
    assert _scip.verdict(m, "optimal")[0] == "optimal"


def test_slices_reach_the_same_optimum(monkeypatch):
    """Stopped and resumed every 1 ms of CPU, SCIP ends at the optimum of one run."""
    one = knapsack(1)
    assert _scip.optimize(one, Deadline.of(None)) == "optimal"
    monkeypatch.setattr(_scip, "SLICE", 1e-3)
    sliced = knapsack(1)
    assert _scip.optimize(sliced, Deadline(3600.0)) == "optimal"
    assert sliced.getObjVal() == pytest.approx(one.getObjVal(), abs=1e-9)


@pytest.mark.parametrize("k", [1, 3])
def test_the_deadline_is_asked_between_slices(monkeypatch, k):
    """A deadline on a clock SCIP cannot see (counted checks) stops it after ``k`` slices."""
    monkeypatch.setattr(_scip, "SLICE", 1e-4)
    m = knapsack(2)
    deadline = Deadline.after_checks(k)
    status = _scip.optimize(m, deadline)
    assert status == "timelimit" and deadline.expired()
    verdict, bound = _scip.verdict(m, status)
    assert verdict == "time" and bound <= m.getPrimalbound() + 1e-9


def test_it_runs_in_slices_without_a_deadline_too():
    """So that a Ctrl-C is honoured at a slice's end even inside one long LP solve."""
    m = knapsack()
    assert _scip.optimize(m, Deadline.of(None)) == "optimal"
    assert m.getParam("limits/time") <= m.getSolvingTime() + _scip.SLICE


def test_a_cpu_cap_stops_it_without_a_deadline():
    m = knapsack(3)
    assert _scip.optimize(m, Deadline.of(None), cpu_limit=1e-3) == "timelimit"


def test_an_interrupt_that_is_not_the_deadline_raises_keyboard_interrupt():
    """SCIP interrupted by someone else (its Ctrl-C handler does the same) is passed on."""
    from pyscipopt import SCIP_EVENTTYPE, Eventhdlr

    class Interrupt(Eventhdlr):
        def eventinit(self):
            self.model.catchEvent(SCIP_EVENTTYPE.LPSOLVED, self)

        def eventexec(self, event):
            self.model.interruptSolve()

    for deadline in (Deadline.of(None), Deadline(3600.0)):
        m = knapsack(4)
        m.includeEventhdlr(Interrupt(), "interrupt", "interrupts at the first LP")
        with pytest.raises(KeyboardInterrupt):
            _scip.optimize(m, deadline, stop=_scip.DeadlineStop(deadline))


def test_an_interrupt_by_the_deadline_returns():
    deadline = Deadline.after_checks(0)
    stop = _scip.DeadlineStop(deadline)
    from pyscipopt import SCIP_EVENTTYPE, Eventhdlr

    class Stop(Eventhdlr):
        def eventinit(self):
            self.model.catchEvent(SCIP_EVENTTYPE.LPSOLVED, self)

        def eventexec(self, event):
            stop(self.model)

    m = knapsack(5)
    m.includeEventhdlr(Stop(), "stop", "the deadline's stop")
    assert _scip.optimize(m, Deadline.of(None), stop=stop) == "userinterrupt"
    assert stop.expired


def test_battery_searches_in_slices_keep_the_optimum(monkeypatch):
    """The lazy-cut searches (flights' and the battery MILP's) resumed every 1 ms of CPU."""
    monkeypatch.setattr(_scip, "SLICE", 1e-3)
    for inst, locs in itertools.islice(instances(), 8):
        ref = brute_orders(inst, locs)
        for flights in (True, False):
            monkeypatch.setattr(energy_tsp, "_FLIGHTS", flights)
            monkeypatch.setattr(energy_tsp, "_DP", flights)  # without flights: the MILP
            res = energy_tsp.solve(inst, locs, "battery", FINISH)
            if np.isinf(ref):
                assert res.status is tp.Status.INFEASIBLE
            else:
                assert res.status is tp.Status.OPTIMAL, res.summary()
                assert res.cost == pytest.approx(ref, rel=1e-9)


def test_a_real_ctrl_c_in_a_battery_search_raises_keyboard_interrupt(monkeypatch):
    """SIGINT while the battery MILP's SCIP search runs: SCIP stops on it, the caller sees
    KeyboardInterrupt (the search used to return as if stopped by its time limit)."""
    import os
    import signal

    from pyscipopt import SCIP_EVENTTYPE, Eventhdlr

    from formulations import _energy_battery

    class CtrlC(Eventhdlr):
        def eventinit(self):
            self.model.catchEvent(SCIP_EVENTTYPE.LPSOLVED, self)

        def eventexec(self, event):
            os.kill(os.getpid(), signal.SIGINT)

    def optimize(model, *args, **kw):
        model.includeEventhdlr(CtrlC(), "ctrl-c", "sends SIGINT at the first LP")
        return _scip.optimize(model, *args, **kw)

    monkeypatch.setattr(_energy_battery, "optimize", optimize)
    inst, locs = list(instances())[2]  # SCIP solves LPs on it (presolve decides cases 0, 1)
    points = np.vstack([inst.start, locs])
    milp = _energy_battery.BatteryMILP(tighten(build_arcs(inst, points)), len(points))
    with pytest.raises(KeyboardInterrupt):
        _energy_battery.scip_search(milp, Deadline(3600.0))


def test_one_run_without_slices_gets_the_time_left():
    m = knapsack()
    assert _scip.optimize(m, Deadline(3600.0), slices=False) == "optimal"
    assert m.getParam("limits/time") > 3000  # one limit, the deadline's, not a slice's
    capped = knapsack(3)
    assert _scip.optimize(capped, Deadline.of(None), cpu_limit=1e-3, slices=False) == "timelimit"
