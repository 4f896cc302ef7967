"""The battery model's optimal charging stops (energy="battery"), against brute force."""

from collections import Counter
from functools import cache
from itertools import permutations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan.energy.battery import BatteryContext, battery_cost, route_battery
from tourplan.energy.leg import route_legs
from tourplan.flights import split_flights

SLACK = 1e-9  # the simulator's relative slack


def charge_nodes(inst):
    nodes = [tuple(c) for c in inst.stations]
    if inst.depot_charges:
        nodes.append(tuple(inst.start))
    return np.array(nodes, dtype=float).reshape(-1, 2)


def leg_options(u, v, nodes, U):
    """Every way to fly u -> v: straight, or through any simple sequence of charge nodes
    whose inner hops and last hop fit one charge.  (first hop, length, charge on arrival
    or None for straight)."""
    d = lambda a, b: float(np.hypot(*(np.asarray(a) - np.asarray(b))))  # noqa: E731
    out = [(d(u, v), d(u, v), None)]
    lim = U * (1 + SLACK)
    for r in range(1, len(nodes) + 1):
        for seq in permutations(range(len(nodes)), r):
            hops = [d(nodes[a], nodes[b]) for a, b in zip(seq[:-1], seq[1:], strict=True)]
            last = d(nodes[seq[-1]], v)
            if all(h <= lim for h in hops) and last <= lim:
                first = d(u, nodes[seq[0]])
                out.append((first, first + sum(hops) + last, U - last))
    return out


def brute_cost(inst, points, order):
    """Shortest charging plan of ``order`` by exhaustive search over every leg's options
    (memoised on the exact state (leg, charge), which determines the rest)."""
    U = inst.usable_budget
    nodes = charge_nodes(inst)
    opts = [leg_options(points[a], points[b], nodes, U)
            for a, b in zip(order[:-1], order[1:], strict=True)]

    @cache
    def rest(t, e):
        if t == len(opts):
            return 0.0
        best = np.inf
        for first, length, arrive in opts[t]:
            if first <= e + SLACK * U:
                left = e - length if arrive is None else arrive
                best = min(best, length + rest(t + 1, left))
        return best

    return rest(0, U)


def order_budget(inst, pts, order, steps: int = 20) -> float:
    """The smallest budget (to about 1e-6 of the tour) at which ``order`` has a battery
    plan, by bisection: feasibility only grows with the budget, and one flight through
    everything (the closed tour, plus the reserve) always fits."""
    tour = float(np.hypot(*np.diff(pts[order], axis=0).T).sum())
    lo, hi = 0.0, max(tour, 1e-6) / (1 - inst.reserve) * (1 + 1e-9)
    for _ in range(steps):
        mid = (lo + hi) / 2
        if np.isfinite(battery_cost(BatteryContext(inst.replace(budget=mid), pts), order)):
            hi = mid
        else:
            lo = mid
    return hi


def budget_scale(rng) -> float:
    """A budget as a multiple of the order's smallest one: at least 1 (a plan exists) but in
    one case in ten (the absolute budgets drawn before gave 72 % without a plan).  Drawn
    from the case's own generator: hypothesis would favour the boundary values."""
    return rng.uniform(0.5, 0.99) if rng.random() < 0.1 else rng.uniform(1.0, 2.5)


@st.composite
def tiny(draw, max_locs=5, max_stations=4, depot=None):
    seed = draw(st.integers(0, 10**6))
    rng = np.random.default_rng(seed)
    m = draw(st.integers(1, max_locs))
    k = draw(st.integers(0, max_stations))
    pts = rng.uniform(0, 10, size=(m + 1, 2))
    inst = tp.Instance(pois=pts[1:], radius=0.5, budget=1.0,
                       stations=rng.uniform(0, 10, size=(k, 2)), start=pts[0],
                       reserve=draw(st.sampled_from([0.0, 0.0, 0.1, 0.3])),
                       depot_charges=draw(st.booleans()) if depot is None else depot)
    order = np.r_[0, rng.permutation(np.arange(1, m + 1)), 0]
    inst = inst.replace(budget=budget_scale(rng) * order_budget(inst, pts, order))
    return inst, pts, order


def check_counts(seen: Counter, least: float = 0.6) -> None:
    """A property test that branches must have checked its main claim (a plan exists) on
    ``least`` of its examples, else it passed by asserting little (about 85 % expected)."""
    total = seen["feasible"] + seen["infeasible"]
    assert total and seen["feasible"] >= least * total, seen


def test_battery_equals_brute_force():
    seen = Counter()

    @settings(max_examples=150)
    @given(tiny(max_locs=4, max_stations=3))
    def check(case):
        inst, pts, order = case
        ref = brute_cost(inst, pts, order)
        got = battery_cost(BatteryContext(inst, pts), order)
        if np.isinf(ref):
            assert np.isinf(got)
            with pytest.raises(tp.InfeasibleError):
                route_battery(inst, pts, order)
            seen["infeasible"] += 1
            return
        assert got == pytest.approx(ref, rel=1e-9)
        res = route_battery(inst, pts, order)
        assert res.cost == pytest.approx(ref, rel=1e-9)
        assert res.route.length == pytest.approx(res.cost, rel=1e-9)
        assert res.legs.sum() == pytest.approx(res.cost, rel=1e-9)
        assert res.model == "battery" and res.status is tp.Status.OPTIMAL and res.gap == 0
        seen["feasible"] += 1

    check()
    check_counts(seen)


@settings(max_examples=25)
@given(tiny(max_locs=6, max_stations=4))
def test_battery_equals_brute_force_six_locations_four_stations(case):
    inst, pts, order = case
    ref = brute_cost(inst, pts, order)
    got = battery_cost(BatteryContext(inst, pts), order)
    assert (np.isinf(ref) and np.isinf(got)) or got == pytest.approx(ref, rel=1e-9)


def test_brute_force_is_not_trivial():
    """The brute force must see both straight legs and multi-station detours win."""
    inst = tp.Instance(pois=[[10.0, 0.0]], radius=0.5, budget=4.0,
                       stations=[[3.0, 0.0], [6.0, 0.0], [9.0, 1.0]], start=(0.0, 0.0))
    pts = np.array([[0.0, 0.0], [10.0, 0.0]])
    order = np.array([0, 1, 0])
    # out: s -> 3 -> 6 -> 9,1 -> v (3 + 3 + sqrt10 + sqrt2), back the same way
    one_way = 3 + 3 + np.sqrt(10) + np.sqrt(2)
    assert brute_cost(inst, pts, order) == pytest.approx(2 * one_way)
    res = route_battery(inst, pts, order)
    assert res.cost == pytest.approx(2 * one_way)
    assert [w.kind for w in res.route].count(tp.Kind.STATION) == 6
    assert brute_cost(inst.replace(budget=3.0), pts, order) == np.inf


def instance_from(inst, seed):
    """A POI set around which the pipeline builds its own cover (for tp.plan)."""
    rng = np.random.default_rng(seed)
    return inst.replace(pois=rng.uniform(0, 10, size=(4, 2)), radius=1.2,
                        budget=1.5 * inst.budget)


def test_every_battery_plan_passes_the_simulator():
    seen = Counter()

    @settings(max_examples=40)
    @given(tiny(max_locs=2, max_stations=4), st.integers(0, 1000))
    def check(case, seed):
        inst = instance_from(case[0], seed)
        scale = budget_scale(np.random.default_rng(seed + 1))
        # the plan's own locations and order (budget-free), and a budget relative to them
        pts = np.vstack([inst.start, tp.cover(inst.pois, inst.radius).centres])
        order = tp.tour(pts, method="local-search").order
        inst = inst.replace(budget=scale * order_budget(inst, pts, order))
        try:
            plan = tp.plan(inst, tour="local-search", energy="battery", preset="paper")
        except tp.InfeasibleError:
            # the DP is exact, so the brute force must agree that the order is infeasible
            assert brute_cost(inst, pts, order) == np.inf
            seen["infeasible"] += 1
            return
        sim = tp.simulate(plan, "battery")
        assert sim.feasible, sim.problems
        assert sim.length == pytest.approx(plan.length, rel=1e-9)
        assert sim.max_between_charges <= inst.usable_budget * (1 + 1e-9)
        flights = split_flights(inst, plan.route)
        assert sum(f.energy for f in flights) == pytest.approx(plan.length, rel=1e-12)
        assert min(f.charge_left for f in flights) >= inst.reserve * inst.budget - 1e-9
        assert max(f.energy for f in flights) == pytest.approx(sim.max_between_charges,
                                                               rel=1e-12)
        assert flights[0].start == 0 and flights[-1].stop == len(plan.route) - 1
        assert all(a.stop == b.start for a, b in zip(flights[:-1], flights[1:], strict=True))
        # and a tampered plan is rejected: drop its charging stops
        stations = plan.route.mask(tp.Kind.STATION)
        if inst.depot_charges:
            stations[1:-1] |= plan.route.mask(tp.Kind.START)[1:-1]
        if stations.any():
            keep = ~stations
            stripped = tp.Route(plan.route.codes[keep], plan.route.indices[keep],
                                plan.route.points[keep])
            fake = _with_route(plan, stripped)
            assert not tp.simulate(fake, "battery").feasible
            seen["tampered"] += 1
        seen["feasible"] += 1

    check()
    check_counts(seen)
    assert seen["tampered"] >= 1, seen


def _with_route(plan, route):

    return plan.with_state(route=route, length=route.length)


def test_depot_charging_route_recharges_at_s():
    # one station far away; s itself charges: the best plan comes home between the two far
    # locations, and the simulator accepts a mid-route start waypoint as a recharge
    inst = tp.Instance(pois=[[4.0, 0.0], [-4.0, 0.0]], radius=0.1, budget=9.0,
                       stations=[[50.0, 50.0]], start=(0.0, 0.0), depot_charges=True)
    pts = np.array([[0.0, 0.0], [4.0, 0.0], [-4.0, 0.0]])
    order = np.array([0, 1, 2, 0])
    res = route_battery(inst, pts, order)
    assert res.cost == pytest.approx(16.0)
    kinds = [w.kind for w in res.route]
    assert kinds == [tp.Kind.START, tp.Kind.SERVICE, tp.Kind.START, tp.Kind.SERVICE,
                     tp.Kind.START]
    with pytest.raises(tp.InfeasibleError):
        route_battery(inst.replace(depot_charges=False), pts, order)
    plan = tp.plan(inst, tour="local-search", energy="battery", preset="paper")
    assert tp.simulate(plan, "battery").feasible
    # the same route replayed without depot charging runs out
    assert not tp.simulate(_replan(plan, inst.replace(depot_charges=False)), "battery").feasible


def _replan(plan, inst):
    import dataclasses

    return dataclasses.replace(plan, instance=inst)


def test_reserve_is_honoured():
    # 5 out and 5 back fits B = 10 only without reserve
    inst = tp.Instance(pois=[[5.0, 0.0]], radius=0.1, budget=10.0, start=(0.0, 0.0))
    pts = np.array([[0.0, 0.0], [5.0, 0.0]])
    order = np.array([0, 1, 0])
    assert route_battery(inst, pts, order).cost == pytest.approx(10.0)
    with pytest.raises(tp.InfeasibleError):
        route_battery(inst.replace(reserve=0.05), pts, order)
    inst = inst.replace(budget=10.1)  # the grid cover's centre is 10.04 out and back
    plan = tp.plan(inst, energy="battery", preset="paper")
    assert tp.simulate(plan, "battery").feasible
    assert not tp.simulate(_replan(plan, inst.replace(reserve=0.05)), "battery").feasible


def test_battery_route_never_shorter_than_leg_route():
    seen = Counter()

    # the leg model may not pass through s, so compare without depot charging
    @settings(max_examples=40)
    @given(tiny(max_locs=6, max_stations=4, depot=False))
    def check(case):
        inst, pts, order = case
        try:
            bat = route_battery(inst, pts, order)
        except tp.InfeasibleError:
            seen["infeasible"] += 1
            return
        leg = route_legs(inst, pts, order)  # every battery leg is a leg-model path
        assert bat.cost >= leg.cost * (1 - 1e-12)
        assert np.all(bat.legs >= leg.legs * (1 - 1e-12))
        seen["feasible"] += 1

    check()
    check_counts(seen)


def test_infeasible_error_names_the_unservable_locations():
    # stations near the origin; locations 1 and 3 are too far from any charge point
    stations = [[0.0, 2.0], [2.0, 0.0]]
    locs = np.array([[1.0, 1.0], [12.0, 0.0], [0.0, 3.0], [0.0, -11.0]])
    inst = tp.Instance(pois=locs, radius=0.1, budget=10.0, stations=stations, start=(0.0, 0.0))
    pts = np.vstack([inst.start, locs])
    order = np.array([0, 1, 2, 3, 4, 0])
    with pytest.raises(tp.InfeasibleError) as info:
        route_battery(inst, pts, order)
    err = info.value
    assert [d["index"] for d in err.locations] == [1, 3]
    # independent: the shortest charge point -> location -> charge point flight
    for d in err.locations:
        v = locs[d["index"]]
        starts = [inst.start, *inst.stations]
        ends = list(inst.stations) + [inst.start]
        trips = [np.hypot(*(v - a)) + np.hypot(*(v - b)) for a in starts for b in ends
                 if not (a is inst.start and b is inst.start)]
        assert d["round_trip"] == pytest.approx(min(trips))
        assert d["excess"] == pytest.approx(min(trips) - 10.0)
        assert (d["x"], d["y"]) == tuple(v)
    assert err.min_budget is not None and err.min_budget > 10.0
    assert "location 1 (12, 0)" in str(err)
    # at the minimum budget this order is not necessarily feasible, but some order is
    fixed = route_battery(inst.replace(budget=err.min_budget * 1.5), pts, order)
    assert fixed.cost > 0


def test_order_infeasible_but_locations_fine():
    # location 1 is reachable only on a flight from s (s -> v1 -> c is 8, c -> v1 -> c is 14):
    # flown first it works, in the middle of the order it cannot be served
    inst = tp.Instance(pois=[[-1.0, 0.0], [6.0, 2.0], [6.0, -2.0]], radius=0.1, budget=10.0,
                       stations=[[6.0, 0.0]], start=(0.0, 0.0))
    pts = np.vstack([inst.start, inst.pois])
    good = np.array([0, 1, 2, 3, 0])
    bad = np.array([0, 2, 1, 3, 0])
    res = route_battery(inst, pts, good)
    assert res.cost == pytest.approx(brute_cost(inst, pts, good))
    assert tp.simulate(_fake_plan(inst, pts, res.route), "battery").feasible
    assert brute_cost(inst, pts, bad) == np.inf
    with pytest.raises(tp.InfeasibleError) as info:
        route_battery(inst, pts, bad)
    err = info.value
    assert err.locations == []
    assert err.min_budget is not None and err.min_budget <= 10.0
    assert err.details["position"] == 2 and err.details["leg"] == (1, 3) and "cannot" in str(err)


def _fake_plan(inst, pts, route):
    class P:
        pass

    p = P()
    p.instance, p.locations, p.route, p.length, p.energy_model = (
        inst, pts[1:], route, route.length, "battery")
    return p


def test_paper_size_plan_is_feasible_and_flights_add_up():
    inst = tp.Instance.paper(n=1000, budget_pct=25, stations_pct=7, seed=0)
    plan = tp.plan(inst, tour="local-search", energy="battery", preset="paper")
    sim = tp.simulate(plan, "battery")
    assert sim.feasible and plan.energy.model == "battery"
    assert plan.length >= tp.plan(inst, tour="local-search", energy="leg", preset="paper").length
    flights = split_flights(inst, plan.route)
    assert sum(f.length for f in flights) == pytest.approx(plan.length, rel=1e-12)
    assert sum(f.energy for f in flights) == pytest.approx(plan.length, rel=1e-12)
    assert all(f.charge_left >= inst.reserve * inst.budget - 1e-9 for f in flights)
    assert max(f.energy for f in flights) == pytest.approx(sim.max_between_charges)


def test_flights_split_at_stations_and_at_s_when_it_charges():
    wps = [("start", 0, 0, 0), ("service", 0, 3, 0), ("station", 0, 3, 4), ("station", 1, 0, 4),
           ("start", 0, 0, 0), ("service", 1, 0, -2), ("start", 0, 0, 0)]
    route = tp.Route.from_waypoints(wps)
    inst = tp.Instance(pois=[[3.0, 0.0]], radius=1.0, budget=10.0, stations=[[3, 4], [0, 4]],
                       reserve=0.1)
    fl = split_flights(inst, route)
    assert [(f.start, f.stop) for f in fl] == [(0, 2), (2, 3), (3, 6)]
    assert [f.length for f in fl] == pytest.approx([7.0, 3.0, 8.0])
    assert [f.charge_left for f in fl] == pytest.approx([3.0, 7.0, 2.0])
    assert fl[2].services.tolist() == [1] and fl[0].to_kind is tp.Kind.STATION
    fl = split_flights(inst.replace(depot_charges=True), route)
    assert [(f.start, f.stop) for f in fl] == [(0, 2), (2, 3), (3, 4), (4, 6)]
    assert fl[-1].from_kind is tp.Kind.START and fl[-1].length == pytest.approx(4.0)
    assert split_flights(inst, tp.Route.from_waypoints(wps[:1])) == []
