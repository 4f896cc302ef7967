"""energy="battery-search": order and charging together, against the fixed-order DP and
brute force over all orders."""

import dataclasses
from itertools import permutations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan.deadline import Deadline
from tourplan.energy.battery import BatteryContext, route_battery
from tourplan.energy.battery_search import (
    BatterySearch,
    _evaluate,
    _oropt_seq,
    _reverse_seq,
    battery_search,
)
from tourplan.energy.budget import diagnose
from tourplan.route import Kind

FAST = dict(max_rounds=3)


def fake_plan(inst, pts, res):
    """What simulate() reads, from an energy result alone."""

    class P:
        pass

    p = P()
    p.instance, p.locations, p.route, p.length, p.energy_model = (
        inst, pts[1:], res.route, res.cost, "battery")
    return p


def flown_order(route):
    """The closed order of service visits along a route (0 = the start)."""
    svc = route.indices[route.mask(Kind.SERVICE)] + 1
    return np.r_[0, svc, 0]


def check_plan(inst, pts, res, status=tp.Status.FEASIBLE):
    sim = tp.simulate(fake_plan(inst, pts, res), "battery")
    assert sim.feasible, sim.problems
    assert res.model == "battery" and res.status is status
    order = np.asarray(res.order)
    m = len(pts) - 1
    assert order[0] == 0 and order[-1] == 0 and sorted(order[1:-1]) == list(range(1, m + 1))
    assert np.array_equal(flown_order(res.route), order)
    assert res.cost == pytest.approx(res.route.length, rel=1e-9)
    assert res.cost == pytest.approx(BatteryContext(inst, pts).cost(order), rel=1e-9)


def random_order(m, rng):
    return np.r_[0, rng.permutation(np.arange(1, m + 1)), 0]


def brute_best(inst, pts):
    ctx = BatteryContext(inst, pts)
    m = len(pts) - 1
    return min(ctx.cost(np.r_[0, p, 0]) for p in permutations(range(1, m + 1)))


def tiny_instance(rng, m, k, budget, reserve=0.0, depot=False):
    pts = rng.uniform(0, 10, size=(m + 1, 2))
    inst = tp.Instance(pois=pts[1:], radius=0.1, budget=budget,
                       stations=rng.uniform(0, 10, size=(k, 2)), start=pts[0],
                       reserve=reserve, depot_charges=depot)
    return inst, pts


# --- the incremental evaluation is the DP on the moved order ----------------------------

@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), m=st.integers(3, 14), k=st.integers(1, 6),
       budget=st.floats(5.0, 16.0), reserve=st.sampled_from([0.0, 0.2]),
       depot=st.booleans(), relaxed=st.booleans())
def test_window_evaluation_equals_full_dp(seed, m, k, budget, reserve, depot, relaxed):
    rng = np.random.default_rng(seed)
    inst, pts = tiny_instance(rng, m, k, budget, reserve, depot)
    ctx = BatteryContext(inst, pts)
    search = BatterySearch(ctx)
    order = random_order(m, rng)
    W = 3.0 if relaxed else np.inf
    cost = search.load(order, W)
    if not relaxed:
        assert cost == pytest.approx(ctx.cost(order), rel=1e-12) or cost == ctx.cost(order)
    L = m + 1
    seq = np.empty(L + 1, np.int64)
    for _ in range(6):
        if rng.random() < 0.5:
            lo, hi = sorted(rng.choice(np.arange(1, L), 2, replace=False))
            ns = _reverse_seq(search.tour, lo, hi, seq)
            a, b = lo - 1, hi + 1
            run = (0, 0, 0)
        else:
            s = int(rng.integers(1, min(3, m - 1) + 1))
            p = int(rng.integers(1, L - s + 1))
            qs = [q for q in range(0, L) if not (p - 1 <= q <= p + s - 1)]
            q = int(rng.choice(qs))
            a, b, ns = _oropt_seq(search.tour, p, s, q, bool(rng.integers(2)), seq)
            # the shifted run of the current order, where the evaluation may jump
            run = (0, q - p - s + 1, p + s) if q >= p + s else (s, s + p - 1 - q, q + 1)
        new = np.r_[search.tour[:a + 1], seq[:ns], search.tour[b:]]
        assert sorted(new[1:-1]) == list(range(1, m + 1))
        win = float(np.hypot(*np.diff(pts[new[a:a + ns + 2]], axis=0).T).sum())
        got = _evaluate(search.tour, a, seq, ns, b, search.P, *search.args, W, search.FC,
                        search.FE, search.FN, search.GT, search.GV, search.GN, search.E, win,
                        np.inf, *run)
        want = (ctx.cost(new) if not relaxed else BatterySearch(ctx).load(new, W))
        assert got == pytest.approx(want, rel=1e-9) or (got == want == np.inf)


# --- never longer than battery on the start order; plans fly --------------------------

@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(20, 80), budget=st.sampled_from([15, 20, 25]),
       stations=st.sampled_from([5, 7]), seed=st.integers(0, 10**4))
def test_never_longer_than_battery_on_paper_instances(n, budget, stations, seed):
    inst = tp.Instance.paper(n, budget, stations, seed)
    cov = tp.cover(inst.pois, inst.radius)
    pts = np.vstack([inst.start, cov.centres])
    start = tp.tour(pts, method="local-search").order
    try:
        ref = route_battery(inst, pts, start)
    except tp.InfeasibleError:
        if diagnose(inst, pts[1:], "battery"):
            with pytest.raises(tp.InfeasibleError):
                battery_search(inst, pts, start, **FAST)
        return
    res = battery_search(inst, pts, start, **FAST)
    assert res.cost <= ref.cost * (1 + 1e-12)
    check_plan(inst, pts, res)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), m=st.integers(2, 12), k=st.integers(1, 6),
       budget=st.floats(6.0, 16.0), reserve=st.sampled_from([0.0, 0.1, 0.3]),
       depot=st.booleans())
def test_plans_fly_with_reserve_and_depot_charges(seed, m, k, budget, reserve, depot):
    rng = np.random.default_rng(seed)
    inst, pts = tiny_instance(rng, m, k, budget, reserve, depot)
    start = random_order(m, rng)
    try:
        ref = route_battery(inst, pts, start)
    except tp.InfeasibleError:
        ref = None
    try:
        res = battery_search(inst, pts, start, **FAST)
    except tp.InfeasibleError:
        assert ref is None
        return
    check_plan(inst, pts, res)
    if ref is not None:
        assert res.cost <= ref.cost * (1 + 1e-12)


def test_plan_pipeline_with_battery_search():
    inst = dataclasses.replace(tp.Instance.paper(40, 20, 7, 1), reserve=0.1, depot_charges=True)
    plan = tp.plan(inst, tour="local-search", energy="battery-search",
                   energy_options=dict(max_rounds=2), preset="paper")
    assert tp.simulate(plan, "battery").feasible
    ref = tp.plan(inst, tour="local-search", energy="battery", preset="paper")
    assert plan.length <= ref.length * (1 + 1e-12)
    assert np.array_equal(flown_order(plan.route), plan.energy.order)


# --- against brute force over all orders ------------------------------------------------

def test_reaches_brute_force_optimum_on_most_tiny_instances():
    rng = np.random.default_rng(2024)
    hits = total = 0
    while total < 30:
        m = int(rng.integers(3, 7))
        inst, pts = tiny_instance(rng, m, int(rng.integers(1, 5)), float(rng.uniform(6, 12)),
                                  reserve=float(rng.choice([0.0, 0.2])),
                                  depot=bool(rng.integers(2)))
        opt = brute_best(inst, pts)
        if not np.isfinite(opt):
            with pytest.raises(tp.InfeasibleError):
                battery_search(inst, pts, random_order(m, rng), **FAST)
            continue
        # the charging must matter: the optimum is longer than the shortest tour
        tsp = min(float(np.hypot(*np.diff(pts[np.r_[0, p, 0]], axis=0).T).sum())
                  for p in permutations(range(1, m + 1)))
        if opt <= tsp * (1 + 1e-9):
            continue
        total += 1
        try:
            res = battery_search(inst, pts, random_order(m, rng), max_rounds=10, seed=total)
        except tp.InfeasibleError:
            continue  # a miss: an order exists but the search did not find one
        assert res.cost >= opt * (1 - 1e-9)
        check_plan(inst, pts, res)
        hits += res.cost <= opt * (1 + 1e-9)
    assert hits >= 27, f"optimum reached on {hits} of {total}"


# --- determinism, infeasibility, options -----------------------------------------------

def test_deterministic_for_a_seed():
    inst = tp.Instance.paper(80, 20, 7, 3)
    cov = tp.cover(inst.pois, inst.radius)
    pts = np.vstack([inst.start, cov.centres])
    start = tp.tour(pts, method="christofides").order
    a = battery_search(inst, pts, start, seed=5, max_rounds=5)
    b = battery_search(inst, pts, start, seed=5, max_rounds=5)
    assert np.array_equal(a.order, b.order) and a.cost == b.cost
    assert a.cost <= route_battery(inst, pts, start).cost


def test_infeasible_location_raises_the_battery_error():
    # location 2 is 30 away from everything: no order serves it
    inst = tp.Instance(pois=[[1.0, 0.0], [2.0, 1.0], [40.0, 0.0]], radius=0.1, budget=10.0,
                       stations=[[3.0, 0.0]], start=(0.0, 0.0))
    pts = np.vstack([inst.start, inst.pois])
    with pytest.raises(tp.InfeasibleError) as info:
        battery_search(inst, pts, np.array([0, 1, 2, 3, 0]))
    assert [d["index"] for d in info.value.locations] == [2]
    assert info.value.min_budget is not None and info.value.min_budget > 10.0


def test_walks_from_an_infeasible_start_order_to_a_feasible_one():
    # from test_battery: location 1 is reachable only on a flight from s
    inst = tp.Instance(pois=[[-1.0, 0.0], [6.0, 2.0], [6.0, -2.0]], radius=0.1, budget=10.0,
                       stations=[[6.0, 0.0]], start=(0.0, 0.0))
    pts = np.vstack([inst.start, inst.pois])
    bad = np.array([0, 2, 1, 3, 0])
    with pytest.raises(tp.InfeasibleError):
        route_battery(inst, pts, bad)
    res = battery_search(inst, pts, bad)
    check_plan(inst, pts, res)
    assert res.cost == pytest.approx(brute_best(inst, pts))


def test_rejects_bad_options():
    inst = tp.Instance.paper(20, 25, 7, 0)
    pts = np.vstack([inst.start, tp.cover(inst.pois, inst.radius).centres])
    order = np.r_[0, np.arange(1, len(pts)), 0]
    with pytest.raises(ValueError, match="max_rounds"):
        battery_search(inst, pts, order, max_rounds=-1)
    with pytest.raises(TypeError):
        tp.plan(inst, energy="battery-search", energy_options=dict(rounds=3), preset="paper")


def test_time_limit_returns_a_plan_no_worse_than_battery():
    inst = tp.Instance.paper(80, 20, 7, 4)
    pts = np.vstack([inst.start, tp.cover(inst.pois, inst.radius).centres])
    start = tp.tour(pts, method="local-search").order
    ref = route_battery(inst, pts, start)
    # a deadline that expires at its third check stops the search (no timing involved)
    res = battery_search(inst, pts, start, time_limit=Deadline.after_checks(2), max_rounds=1000)
    check_plan(inst, pts, res, tp.Status.TIME_LIMIT)
    assert res.cost <= ref.cost * (1 + 1e-12)
