"""The exact battery TSP over flights between charges (formulations._energy_flights, issue 20
item 2): the enumeration against brute force, the set partitioning search against brute force
over orders and against the label-setting DP (hypothesis), warm starts, deadlines, fallback.
"""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from formulations import energy_tsp
from formulations._energy_arcs import ENERGY_TOL, build_arcs, charge_order, tighten
from formulations._energy_dp import solve_dp
from formulations._energy_flights import FlightMILP, enumerate_flights, scip_search
from tests.test_energy_exact_battery import FINISH, brute_orders, check_stopped, instances, tiny
from tourplan.deadline import Deadline
from tourplan.models import BATTERY

CASES = list(instances())
REF = [brute_orders(inst, locs) for inst, locs in CASES]


def flight_optimum(inst, locs, start=None, deadline=None):
    """``(kind, charged length or None, x, fm, arcs)`` of the flights' search alone."""
    points = np.vstack([inst.start, locs])
    arcs = tighten(build_arcs(inst, points))
    fl = enumerate_flights(inst, points)
    fm = FlightMILP(fl)
    deadline = deadline or Deadline.of(60)
    lp = fm.lp_rounds(deadline)
    if lp == np.inf:
        return "infeasible", None, None, fm, arcs
    kind, x, _ = scip_search(fm, deadline, start)
    if x is None:
        return kind, None, None, fm, arcs
    order = fm.order_of(x)
    got = charge_order(arcs, order)
    return kind, got[0], x, fm, arcs


def objective(fm, x):
    return float(np.concatenate([fm.fl.length, fm.fl.hop_len]) @ x[: fm.nf + fm.nh])


def brute_flights(inst, points):
    """Per (end a <= end b, set): the shortest chain from a through the set to b within Q."""
    Q = BATTERY.usable(inst)
    ends = np.vstack([points[:1], BATTERY.charge_nodes(inst)[: inst.k]])
    m = len(points) - 1
    best = {}
    for size in range(1, m + 1):
        for perm in itertools.permutations(range(1, m + 1), size):
            inner = sum(np.hypot(*(points[u] - points[v]))
                        for u, v in zip(perm[:-1], perm[1:], strict=True))
            mask = sum(1 << (v - 1) for v in perm)
            L = (np.hypot(*(ends - points[perm[0]]).T)[:, None] + inner
                 + np.hypot(*(ends - points[perm[-1]]).T)[None, :])
            for a, b in zip(*np.nonzero(np.triu(L <= Q * (1 + ENERGY_TOL))), strict=True):
                key = (int(a), int(b), mask)
                best[key] = min(best.get(key, np.inf), float(L[a, b]))
    return best


def test_enumeration_equals_brute_force():
    """Every flight, and only the shortest chain per (ends, set): the brute force over chains."""
    for inst, locs in [c for c in CASES if len(c[1]) <= 6][:8]:
        points = np.vstack([inst.start, locs])
        fl = enumerate_flights(inst, points)
        got = {(int(a), int(b), int(mk)): L for a, b, mk, L in
               zip(fl.a, fl.b, fl.mask, fl.length, strict=True)}
        ref = brute_flights(inst, points)
        assert got.keys() == ref.keys()
        for key, L in ref.items():
            assert got[key] == pytest.approx(L, rel=1e-12)
        # each chain is its flight: its ends, its set, its length
        for f, ch in enumerate(fl.chains):
            assert sum(1 << (v - 1) for v in ch) == fl.mask[f] and len(set(ch)) == len(ch)


def test_flight_search_equals_brute_force_over_orders():
    """Optimal or infeasible as brute force says (reserve and depot charging included), and the
    set partitioning's objective is the length its order charges to on the multigraph."""
    outcomes = set()
    for (inst, locs), ref in zip(CASES, REF, strict=True):
        kind, cost, x, fm, _ = flight_optimum(inst, locs)
        outcomes.add(kind)
        if np.isinf(ref):
            assert kind == "infeasible"
            continue
        assert kind == "optimal"
        assert cost == pytest.approx(ref, rel=1e-9)
        assert objective(fm, x) == pytest.approx(ref, rel=1e-9)
    assert outcomes == {"optimal", "infeasible"}


def test_a_route_maps_to_flights_and_back():
    """``columns_of`` of an optimal route's arcs is a solution of the rows no longer than it,
    and its Euler walk's order charges to the same length."""
    checked = 0
    for (inst, locs), ref in zip(CASES, REF, strict=True):
        if np.isinf(ref):
            continue
        res = energy_tsp.solve(inst, locs, "battery", FINISH)
        points = np.vstack([inst.start, locs])
        arcs = tighten(build_arcs(inst, points))
        got = charge_order(arcs, res.order)
        fm = FlightMILP(enumerate_flights(inst, points))
        x = fm.columns_of(arcs, got[1])
        assert x is not None
        assert objective(fm, x) <= got[0] * (1 + 1e-12)
        assert not fm.components(x)
        order = fm.order_of(x)
        assert charge_order(arcs, order)[0] == pytest.approx(ref, rel=1e-9)
        # started from it, the search proves it
        kind, cost, *_ = flight_optimum(inst, locs, start=x)
        assert kind == "optimal" and cost == pytest.approx(ref, rel=1e-9)
        checked += 1
    assert checked >= 6


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), m=st.integers(3, 9), k=st.integers(1, 5),
       budget=st.floats(4.5, 8.0), reserve=st.sampled_from([0.0, 0.1]),
       depot=st.booleans())
def test_flight_search_agrees_with_the_dp(seed, m, k, budget, reserve, depot):
    """The same optimum as the label-setting DP on the multigraph (or both infeasible)."""
    inst, locs = tiny(seed, m, k, budget=budget, reserve=reserve, depot_charges=depot)
    points = np.vstack([inst.start, locs])
    arcs = tighten(build_arcs(inst, points))
    dp = solve_dp(arcs, len(points), np.inf, Deadline.of(60))
    assert dp.finished
    kind, cost, *_ = flight_optimum(inst, locs)
    if dp.chosen is None:
        assert kind == "infeasible"
    else:
        assert kind == "optimal" and cost == pytest.approx(dp.cost, rel=1e-9)


def test_solve_takes_the_flights_path_and_proves(capsys):
    """``energy_tsp.solve`` enumerates the flights and proves through them; simulated."""
    for (inst, locs), ref in itertools.islice(zip(CASES, REF, strict=True), 6):
        res = energy_tsp.solve(inst, locs, "battery", FINISH, verbose=True)
        out = capsys.readouterr().out
        if np.isinf(ref):
            assert res.status is tp.Status.INFEASIBLE
            continue
        assert " flights" in out and "no flight search" not in out and "flight LP" in out
        assert res.status is tp.Status.OPTIMAL and res.cost == pytest.approx(ref, rel=1e-9)
        assert tp.simulate_route(inst, locs, None, res.route, res.cost, "battery").feasible


def test_too_many_flights_fall_back_to_the_dp(monkeypatch, capsys):
    """Past the cap the enumeration gives up and the DP / MILP path keeps the optimum."""
    inst, locs = CASES[1]
    assert enumerate_flights(inst, np.vstack([inst.start, locs]), max_flights=1) is None
    monkeypatch.setattr(energy_tsp, "_MAX_FLIGHTS", 1)
    for (inst, locs), ref in itertools.islice(zip(CASES, REF, strict=True), 5):
        res = energy_tsp.solve(inst, locs, "battery", FINISH, verbose=True)
        out = capsys.readouterr().out
        if np.isinf(ref):
            assert res.status is tp.Status.INFEASIBLE
        else:
            assert "no flight search" in out and "flight LP" not in out
            assert res.status is tp.Status.OPTIMAL and res.cost == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize("k", [1, 5, 20, 60])
def test_flights_path_stopped_by_its_deadline_keeps_valid_numbers(k):
    """Cut off after ``k`` checks: any route is no shorter than the optimum, any bound no
    higher."""
    for (inst, locs), ref in itertools.islice(zip(CASES, REF, strict=True), 6):
        check_stopped(energy_tsp.solve(inst, locs, "battery", Deadline.after_checks(k)), ref,
                      inst, locs)


def test_flight_search_with_a_spent_deadline_reports_time():
    inst, locs = CASES[1]
    points = np.vstack([inst.start, locs])
    fm = FlightMILP(enumerate_flights(inst, points))
    assert scip_search(fm, Deadline.after_checks(0)) == ("time", None, -np.inf)


def test_enumeration_refuses_too_many_locations():
    inst, locs = tiny(0, 63, 3, budget=30.0)
    assert enumerate_flights(inst, np.vstack([inst.start, locs])) is None
