"""The exact battery TSP's search (issue 20): energy bounds on the arcs, compatibility rows,
SCIP branch and cut with lazy connectivity cuts, each against brute force on tiny instances.

The brute force here is independent of the multigraph: every order, charged by the battery
model's own fixed-order DP (:class:`tourplan.energy.battery.BatteryContext`).
"""

import itertools

import numpy as np
import pytest

import tourplan as tp
from formulations import energy_tsp
from formulations._energy_arcs import build_arcs, charge_order, tighten
from formulations._energy_battery import BatteryMILP, scip_search
from tourplan.deadline import Deadline
from tourplan.energy.battery import BatteryContext


def tiny(seed, m, k, side=10.0, budget=6.0, **kw):
    """Stations uniform in a square, locations uniform within 0.45 B of a charge point."""
    rng = np.random.default_rng(seed)
    stations = rng.uniform(0, side, (k, 2))
    start = np.array([side / 2, side / 2])
    charge = np.vstack([stations, start])
    locs = []
    while len(locs) < m:
        x = rng.uniform(0, side, 2)
        if np.hypot(*(charge - x).T).min() <= 0.45 * budget:
            locs.append(x)
    locs = np.array(locs)
    inst = tp.Instance(pois=locs, radius=0.05, budget=budget, stations=stations, start=start,
                       **kw)
    return inst, locs


def check_stopped(res, ref, inst, locs) -> None:
    """A solve cut off by its deadline: any route flies and is no shorter than the optimum
    ``ref`` (inf: infeasible), any bound no higher."""
    if res.status is tp.Status.INFEASIBLE:
        assert np.isinf(ref)
        return
    if res.bound is not None:
        assert res.bound <= ref * (1 + 1e-9)
    if res.cost is not None:
        assert res.cost >= ref * (1 - 1e-9)
        assert tp.simulate_route(inst, locs, None, res.route, res.cost, "battery").feasible


FINISH = 600.0
"""The time limit of a solve that a test expects to finish (proven optimal or infeasible).

These tiny instances prove in well under a second once compiled, but numba compiles inside
the first call: on a fresh clone under load that took 67 s of a 30 s limit, and the test saw
TIME_LIMIT.  A limit that is never reached keeps the outcome independent of the load."""


def brute_orders(inst, locs):
    """The shortest battery route over all orders, each charged by the battery DP."""
    points = np.vstack([inst.start, locs])
    ctx = BatteryContext(inst, points)
    best = np.inf
    for perm in itertools.permutations(range(1, len(points))):
        total, _, _, failed = ctx.solve(np.array([0, *perm, 0]))
        if failed < 0:
            best = min(best, total)
    return best


# (seed, m, k, budget, reserve, depot_charges): budgets tight enough that most routes charge
CASES = [(s, 5 + s % 3, 3 + s % 3, 5.0 + 0.5 * (s % 4), 0.1 * (s % 2), s % 5 == 0)
         for s in range(16)]


def instances():
    for seed, m, k, budget, reserve, depot in CASES:
        yield tiny(seed, m, k, budget=budget, reserve=reserve, depot_charges=depot)


def test_exact_battery_equals_brute_force_over_orders():
    outcomes = set()
    for inst, locs in instances():
        ref = brute_orders(inst, locs)
        res = energy_tsp.solve(inst, locs, "battery", FINISH)
        outcomes.add(res.status)
        if np.isinf(ref):
            assert res.status is tp.Status.INFEASIBLE, res.summary()
        else:
            assert res.status is tp.Status.OPTIMAL, res.summary()
            assert res.cost == pytest.approx(ref, rel=1e-9), (inst, res.summary(), ref)
            assert res.bound <= res.cost
    assert outcomes == {tp.Status.OPTIMAL, tp.Status.INFEASIBLE}


def test_tighten_keeps_every_order_charging():
    """Dropping the arcs without a compatible neighbour changes no order's optimal charging
    (so no optimum), and the bounds are at least the nearest-charge ones."""
    for inst, locs in itertools.islice(instances(), 8):
        points = np.vstack([inst.start, locs])
        full = build_arcs(inst, points)
        tight = tighten(full)
        direct = ~tight.station
        plain = tight.length + tight.reach[tight.head]
        assert (tight.dep_need[direct] >= plain[direct] - 1e-12).all()
        assert (tight.arr_lo <= tight.Q * (1 + 1e-9)).all()
        assert (tight.dep_need <= tight.Q * (1 + 1e-9)).all()
        for perm in itertools.permutations(range(1, len(points))):
            order = [0, *perm, 0]
            a, b = charge_order(full, order), charge_order(tight, order)
            assert (a is None) == (b is None), order
            if a is not None:
                assert b[0] == pytest.approx(a[0], rel=1e-12)


def test_energy_bounds_hold_on_optimal_routes():
    """On every optimal route the energies flown respect each arc's arr_lo and dep_need."""
    checked = 0
    for inst, locs in instances():
        res = energy_tsp.solve(inst, locs, "battery", FINISH)
        if res.status is not tp.Status.OPTIMAL:
            continue
        points = np.vstack([inst.start, locs])
        arcs = tighten(build_arcs(inst, points))
        got = charge_order(arcs, res.order)
        assert got is not None and got[0] == pytest.approx(res.cost, rel=1e-9)
        e, tol = 0.0, 1e-9 * arcs.Q
        for a in got[1]:
            assert e + arcs.dep_need[a] <= arcs.Q + tol
            e = arcs.arr[a] if arcs.station[a] else e + arcs.length[a]
            assert e >= arcs.arr_lo[a] - tol
        checked += 1
    assert checked >= 5


def test_scip_search_without_lp_cuts_separates_connectivity_lazily():
    """Without the LP rounds only the lazy cuts keep subtours out: the SCIP optimum is still
    one cycle through s, as long as the brute-force optimum."""
    lazy = 0
    for inst, locs in itertools.islice(instances(), 8):
        ref = brute_orders(inst, locs)
        if np.isinf(ref):
            continue
        points = np.vstack([inst.start, locs])
        arcs = tighten(build_arcs(inst, points))
        milp = BatteryMILP(arcs, len(points))
        kind, chosen, bound = scip_search(milp, Deadline.of(30))
        assert kind == "optimal"
        assert len(milp.cycles(chosen)) == 1
        assert arcs.length[chosen].sum() == pytest.approx(ref, rel=1e-9)
        assert bound == pytest.approx(ref, rel=1e-7)
        lazy += len(milp.cuts)
    assert lazy > 0


def test_scip_search_stops_at_its_deadline():
    inst, locs = next((i, x) for i, x in instances() if np.isfinite(brute_orders(i, x)))
    points = np.vstack([inst.start, locs])
    milp = BatteryMILP(tighten(build_arcs(inst, points)), len(points))
    kind, chosen, bound = scip_search(milp, Deadline.after_checks(2))
    assert kind == "time"
    if chosen is not None:  # found before the first callback: a route, above the bound
        assert len(milp.cycles(chosen)) == 1
        assert bound <= milp.arcs.length[chosen].sum() * (1 + 1e-9)
