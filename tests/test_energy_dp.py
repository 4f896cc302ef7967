"""The exact battery TSP's label setting (formulations._energy_dp, issue 20 item 2): brute force
on the tiny cases, the incumbent's pruning, its bound when stopped, and the MILP where both finish.
"""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from formulations import energy_tsp
from formulations._energy_arcs import build_arcs, charge_order, tighten
from formulations._energy_dp import DP_MAX_POINTS, solve_dp
from tests.test_energy_exact_battery import FINISH, brute_orders, check_stopped, instances, tiny
from tourplan.deadline import Deadline

CASES = list(instances())
REF = [brute_orders(inst, locs) for inst, locs in CASES]


def arcs_of(inst, locs):
    points = np.vstack([inst.start, locs])
    return tighten(build_arcs(inst, points)), len(points)


def test_dp_equals_brute_force_without_an_incumbent():
    """No incumbent: the DP's route is the brute-force optimum, and it proves infeasibility."""
    for (inst, locs), ref in zip(CASES, REF, strict=True):
        arcs, p = arcs_of(inst, locs)
        res = solve_dp(arcs, p, np.inf, Deadline.of(None))
        assert res.finished and res.reason == "done"
        if np.isinf(ref):
            assert res.chosen is None
            continue
        assert res.cost == pytest.approx(ref, rel=1e-9)
        # the arcs chosen are a closed order over every point, charged as long
        order = [0, *arcs.head[res.chosen].tolist()]
        assert sorted(order[1:]) == list(range(p)) and order[-1] == 0
        assert arcs.tail[res.chosen].tolist() == order[:-1]
        got = charge_order(arcs, order)
        assert got is not None and got[0] == pytest.approx(ref, rel=1e-9)
        assert arcs.length[res.chosen].sum() == pytest.approx(res.cost, rel=1e-12)
        assert res.bound == pytest.approx(ref, rel=1e-9)


def test_dp_prunes_with_the_incumbent():
    """With the optimum as incumbent nothing shorter exists: no route, the bound within the
    tolerance; with a looser incumbent the optimum is found again."""
    checked = 0
    for (inst, locs), ref in zip(CASES, REF, strict=True):
        if np.isinf(ref):
            continue
        arcs, p = arcs_of(inst, locs)
        tight = solve_dp(arcs, p, ref, Deadline.of(None), opt_tol=1e-7)
        assert tight.finished and tight.chosen is None
        assert ref * (1 - 1e-7) <= tight.bound <= ref
        loose = solve_dp(arcs, p, 1.05 * ref, Deadline.of(None))
        assert loose.cost == pytest.approx(ref, rel=1e-9)
        assert tight.labels <= loose.labels
        checked += 1
    assert checked >= 5


@settings(max_examples=15, deadline=None)
@given(case=st.integers(0, len(CASES) - 1), k=st.integers(0, 12))
def test_dp_stopped_early_reports_a_valid_bound(case, k):
    """Cut off after k deadline checks, the DP's bound never exceeds the optimum."""
    (inst, locs), ref = CASES[case], REF[case]
    arcs, p = arcs_of(inst, locs)
    res = solve_dp(arcs, p, np.inf, Deadline.after_checks(k))
    if res.finished:
        assert res.chosen is None if np.isinf(ref) else res.cost == pytest.approx(ref, rel=1e-9)
    else:
        assert res.reason == "time" and res.chosen is None
        assert res.bound <= ref * (1 + 1e-9)


def test_dp_refuses_too_many_points():
    inst, locs = tiny(0, DP_MAX_POINTS, 3)
    arcs, p = arcs_of(inst, locs)
    with pytest.raises(ValueError, match="DP_MAX_POINTS"):
        solve_dp(arcs, p, np.inf, Deadline.of(1))


def test_dp_stops_when_a_layer_outgrows_its_label_limit():
    inst, locs = next((i, x) for (i, x), r in zip(CASES, REF, strict=True) if np.isfinite(r))
    ref = REF[[id(c[0]) for c in CASES].index(id(inst))]
    arcs, p = arcs_of(inst, locs)
    res = solve_dp(arcs, p, np.inf, Deadline.of(None), max_labels=1)
    assert not res.finished and res.reason == "labels"
    assert res.bound <= ref * (1 + 1e-9)


@pytest.mark.parametrize("seed", [1, 5])
def test_dp_agrees_with_the_milp(monkeypatch, seed):
    """On 8 locations and 4 stations (4-5 charges) both finish: the same optimum (the MILP
    without the DP)."""
    inst, locs = tiny(seed, 8, 4, budget=6.5)
    monkeypatch.setattr(energy_tsp, "_FLIGHTS", False)  # the DP, not the flights' search
    with_dp = energy_tsp.solve(inst, locs, "battery", FINISH)
    monkeypatch.setattr(energy_tsp, "_DP", False)
    milp = energy_tsp.solve(inst, locs, "battery", FINISH)
    assert milp.status is tp.Status.OPTIMAL and with_dp.status is tp.Status.OPTIMAL
    assert with_dp.cost == pytest.approx(milp.cost, rel=1e-7)
    assert tp.simulate_route(inst, locs, None, with_dp.route, with_dp.cost, "battery").feasible


def test_exact_battery_through_the_dp_stops_at_its_deadline(monkeypatch):
    """The whole solve cut off by checks: a route (the warm start's) and a bound below it."""
    monkeypatch.setattr(energy_tsp, "_FLIGHTS", False)  # the DP, not the flights' search
    for (inst, locs), ref in itertools.islice(zip(CASES, REF, strict=True), 6):
        check_stopped(energy_tsp.solve(inst, locs, "battery", Deadline.after_checks(40)), ref,
                      inst, locs)


def test_dp_with_the_lp_reduced_costs_equals_brute_force():
    """The LP bound (no symmetry row) and its reduced costs prune: the optimum stays."""
    from formulations._energy_battery import BatteryMILP

    checked = 0
    for (inst, locs), ref in zip(CASES, REF, strict=True):
        if np.isinf(ref):
            continue
        arcs, p = arcs_of(inst, locs)
        milp = BatteryMILP(arcs, p, symmetry=False)
        lp = milp.lp_rounds(Deadline.of(None))
        assert lp <= ref * (1 + 1e-9) and milp.lp_reduced is not None
        free = solve_dp(arcs, p, 1.05 * ref, Deadline.of(None))
        res = solve_dp(arcs, p, 1.05 * ref, Deadline.of(None), reduced=milp.lp_reduced)
        assert res.finished and res.cost == pytest.approx(ref, rel=1e-9)
        assert res.labels <= free.labels
        checked += 1
    assert checked >= 5


def test_beam_search_finds_feasible_routes_and_proves_nothing():
    for (inst, locs), ref in zip(CASES, REF, strict=True):
        arcs, p = arcs_of(inst, locs)
        res = solve_dp(arcs, p, np.inf, Deadline.of(None), beam=3)
        assert not res.finished and res.reason == "beam" and res.bound == -np.inf
        if res.chosen is not None:
            assert res.cost >= ref * (1 - 1e-9)
            order = [0, *arcs.head[res.chosen].tolist()]
            assert charge_order(arcs, order)[0] <= res.cost * (1 + 1e-12)


def test_dp_handing_over_to_the_milp_keeps_the_optimum(monkeypatch):
    """A DP stopped by its label limit: the MILP (symmetry row added then) finishes."""
    monkeypatch.setattr(energy_tsp, "_FLIGHTS", False)
    monkeypatch.setattr(energy_tsp, "_DP_LABELS", 1)
    monkeypatch.setattr(energy_tsp, "_BEAMS", ())
    for (inst, locs), ref in itertools.islice(zip(CASES, REF, strict=True), 8):
        res = energy_tsp.solve(inst, locs, "battery", FINISH)
        if np.isinf(ref):
            assert res.status is tp.Status.INFEASIBLE
        else:
            assert res.status is tp.Status.OPTIMAL
            assert res.cost == pytest.approx(ref, rel=1e-9)
