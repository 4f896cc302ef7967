"""Tests of the exact energy-constrained TSP (formulations.energy_tsp), both energy models."""

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from formulations import energy_tsp
from tests.test_energy_exact_battery import FINISH
from tourplan.energy.leg import _astar

SIDE = 10.0


def tiny(seed, m=5, k=4, budget=0.45, reachable=True, **kw):
    """Stations uniform in a square, then locations (the POIs too).

    With ``reachable`` every location lies within ``0.45 Q`` of a station or
    ``s``, so that it can be served in the battery model on its own (the
    instance may still be infeasible as a whole).
    """
    rng = np.random.default_rng(seed)
    st = rng.uniform(0, SIDE, (k, 2))
    start = np.array([SIDE / 2, SIDE / 2])
    charge = np.vstack([st, start])
    Q = budget * SIDE * (1 - kw.get("reserve", 0.0))
    locs = []
    while len(locs) < m:
        x = rng.uniform(0, SIDE, 2)
        if not reachable or np.hypot(*(charge - x).T).min() <= 0.45 * Q:
            locs.append(x)
    locs = np.array(locs)
    inst = tp.Instance(pois=locs, radius=0.01 * SIDE, budget=budget * SIDE, stations=st,
                       start=start, **kw)
    return inst, locs


# ---------------------------------------------------------------------------
# brute force references, independent of the solver's arcs, matrices and MILP


def brute_leg(inst, locs):
    """Shortest leg-model route over all orders; legs by the paper's A* (plain Python)."""
    pts = np.vstack([inst.start, locs])
    p = len(pts)
    L = np.full((p, p), np.inf)
    for u in range(p):
        for v in range(p):
            if u != v:
                got = _astar(np.vstack([pts[u], pts[v], inst.stations]), inst.budget)
                if got is not None:
                    L[u, v] = got[0]
    best = np.inf
    for perm in itertools.permutations(range(1, p)):
        o = (0, *perm, 0)
        best = min(best, sum(L[a, b] for a, b in zip(o[:-1], o[1:], strict=True)))
    return best


def brute_battery(inst, locs):
    """Shortest battery route over all orders and all simple charging sequences per leg.

    For each order, a pass along the legs keeps every (energy spent, length)
    label that no other label beats in both (less spent and shorter is never
    worse); each leg is flown direct or through any sequence of distinct
    charging points with every hop within the usable budget.
    """
    Q = inst.usable_budget * (1 + 1e-12)
    pts = np.vstack([inst.start, locs])
    p = len(pts)
    cps = [tuple(c) for c in inst.stations] + ([tuple(inst.start)] if inst.depot_charges else [])
    seqs = [seq for j in range(1, len(cps) + 1)
            for seq in itertools.permutations(range(len(cps)), j)]
    d = lambda a, b: float(np.hypot(a[0] - b[0], a[1] - b[1]))  # noqa: E731
    options = {}
    for u in range(p):
        for v in range(p):
            if u == v:
                continue
            opts = []
            if d(pts[u], pts[v]) <= Q:
                opts.append(("direct", d(pts[u], pts[v])))
            for seq in seqs:
                hops = [d(cps[a], cps[b]) for a, b in zip(seq[:-1], seq[1:], strict=True)]
                if all(h <= Q for h in hops):
                    dep, arr = d(pts[u], cps[seq[0]]), d(cps[seq[-1]], pts[v])
                    if arr <= Q:
                        opts.append(("station", dep, dep + sum(hops) + arr, arr))
            options[u, v] = opts
    best = np.inf
    for perm in itertools.permutations(range(1, p)):
        o = (0, *perm, 0)
        labels = [(0.0, 0.0)]
        for u, v in zip(o[:-1], o[1:], strict=True):
            new = []
            for e, length in labels:
                for opt in options[u, v]:
                    if opt[0] == "direct":
                        if e + opt[1] <= Q:
                            new.append((e + opt[1], length + opt[1]))
                    elif e + opt[1] <= Q:
                        new.append((opt[3], length + opt[2]))
            labels = [a for a in new if not any(b[0] <= a[0] and b[1] < a[1] for b in new)]
            if not labels:
                break
        if labels:
            best = min(best, min(length for _, length in labels))
    return best


def as_plan(inst, locs, res):
    return SimpleNamespace(instance=inst, locations=locs, route=res.route, length=res.cost,
                           energy_model=res.model)


def check_plan(inst, locs, res):
    """``tp.simulate`` in the result's model, with the usable budget as B.

    Mid-route stops at ``s`` (``depot_charges``) are replayed as a station
    placed at ``s``, which is what they are; the battery replay runs with
    ``B = usable_budget`` so that the reserve is checked too.
    """
    route = res.route
    trusted = inst
    if res.model == "battery":
        trusted = inst.replace(budget=inst.usable_budget, reserve=0.0)
    kinds = route.kinds()
    mid = [t for t in range(1, len(route) - 1) if kinds[t] is tp.route.Kind.START]
    if mid:
        assert inst.depot_charges, "the route stops at s mid-tour without depot_charges"
        k = inst.k
        trusted = trusted.replace(stations=np.vstack([inst.stations, inst.start]))
        wps = [tuple(w) for w in route]
        for t in mid:
            wps[t] = (tp.route.Kind.STATION, k, *wps[t][2:])
        route = tp.route.Route.from_waypoints(wps)
    sim = tp.simulate(SimpleNamespace(instance=trusted, locations=locs, route=route,
                                      length=res.cost, energy_model=res.model), res.model)
    assert sim.feasible, sim.problems
    return sim


def solved(inst, locs, model, time_limit=FINISH, **kw):
    res = energy_tsp.solve(inst, locs, model, time_limit, **kw)
    assert res.method == f"exact-{model}" and res.model == model
    if res.status is tp.Status.INFEASIBLE:
        assert res.route is None and res.cost is None
    else:
        assert res.status is tp.Status.OPTIMAL, res.summary()
        assert res.bound == pytest.approx(res.cost, rel=1e-7) and res.bound <= res.cost
        o = np.asarray(res.order)
        assert o[0] == 0 and o[-1] == 0 and sorted(o[:-1]) == list(range(len(locs) + 1))
        assert len(res.legs) == len(locs) + 1
        assert res.legs.sum() == pytest.approx(res.cost, rel=1e-9)
        check_plan(inst, locs, res)
    return res


# ---------------------------------------------------------------------------
# exactness against brute force

# (seed, m, k, budget fraction of the side, reserve, depot_charges)
LEG_CASES = [(s, 4 + s % 3, 2 + s % 3, 0.3 + 0.05 * (s % 4), 0.0, False) for s in range(14)]
BATTERY_CASES = [(s, 5 + s % 2, 3 + s % 2, 0.5 + 0.05 * (s % 3), 0.1 * (s % 2), s % 4 == 0)
                 for s in range(24)]


@pytest.mark.parametrize("model, cases", [("leg", LEG_CASES), ("battery", BATTERY_CASES)])
def test_optimum_equals_brute_force(model, cases):
    brute = brute_leg if model == "leg" else brute_battery
    statuses = []
    for seed, m, k, budget, reserve, depot in cases:
        inst, locs = tiny(seed, m=m, k=k, budget=budget, reserve=reserve, depot_charges=depot,
                          reachable=model == "battery")
        ref = brute(inst, locs)
        res = solved(inst, locs, model)
        statuses.append(res.status)
        if np.isinf(ref):
            assert res.status is tp.Status.INFEASIBLE, (seed, res.summary())
        else:
            assert res.cost == pytest.approx(ref, rel=1e-9), (seed, res.summary(), ref)
    # the seeded set holds both outcomes, so neither branch above is vacuous
    assert tp.Status.OPTIMAL in statuses and tp.Status.INFEASIBLE in statuses


def test_battery_optimum_at_most_every_fixed_order_charging():
    """The fixed-order DP over random orders never beats the exact optimum; the leg
    model with hops <= Q over the same charging points never exceeds it."""
    from formulations._energy_arcs import build_arcs, charge_order

    rng = np.random.default_rng(5)
    checked = 0
    for seed in range(30, 40):
        inst, locs = tiny(seed, m=7, k=4, budget=0.6)
        res = solved(inst, locs, "battery")
        if res.status is not tp.Status.OPTIMAL:
            continue
        relaxed = inst.replace(budget=inst.usable_budget)
        leg = solved(relaxed, locs, "leg")
        assert leg.cost <= res.cost * (1 + 1e-9)
        arcs = build_arcs(inst, np.vstack([inst.start, locs]))
        for _ in range(30):
            order = np.array([0, *rng.permutation(np.arange(1, 8)), 0])
            got = charge_order(arcs, order)
            if got is not None:
                checked += 1
                assert got[0] >= res.cost * (1 - 1e-9)
    assert checked > 10


def test_depot_charges_out_and_back():
    """Four locations 0.45 Q from s in four directions, no stations: one flight is too
    long, but with s a charger the optimum flies out and back four times."""
    Q = 10.0
    locs = 0.45 * Q * np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=float)
    inst = tp.Instance(pois=locs, radius=0.1, budget=Q, start=(0.0, 0.0))
    assert solved(inst, locs, "battery").status is tp.Status.INFEASIBLE
    res = solved(inst.replace(depot_charges=True), locs, "battery")
    assert res.cost == pytest.approx(4 * 0.9 * Q, rel=1e-9)
    assert brute_battery(inst.replace(depot_charges=True), locs) == pytest.approx(res.cost)
    # the reserve shrinks every stretch: 0.9 Q round trips no longer fit in 0.85 Q
    tight = inst.replace(depot_charges=True, reserve=0.15)
    assert solved(tight, locs, "battery").status is tp.Status.INFEASIBLE


# ---------------------------------------------------------------------------
# heuristics never beat a proven optimum


def at_locations(points, radius, **options):
    """A cover method that keeps one disk per POI (the POIs are the locations here)."""
    return tp.CoverResult(cost=len(points), centres=points, assignment=np.arange(len(points)),
                          radius=radius)


@pytest.mark.parametrize("seed", [1, 2])
def test_no_heuristic_leg_plan_beats_the_leg_optimum(seed):
    inst = tp.Instance.paper(n=40, budget_pct=10, stations_pct=7, seed=seed)
    best = None
    for tour in ("christofides", "greedy", "nearest-neighbour", "local-search"):
        plan = tp.plan(inst, tour=tour, energy="leg", preset="paper")
        if best is None:
            best = energy_tsp.solve(inst, plan.locations, "leg", FINISH)
            assert best.status is tp.Status.OPTIMAL
            check_plan(inst, plan.locations, best)
        assert plan.length >= best.cost * (1 - 1e-9), tour
    paper = tp.plan(inst, preset="paper")
    assert paper.length >= best.cost * (1 - 1e-9)
    warm = energy_tsp.exact_leg(inst, np.vstack([inst.start, paper.locations]), paper.order,
                                time_limit=FINISH)
    assert warm.cost == pytest.approx(best.cost, rel=1e-9) and warm.order is not None


def test_heuristic_plans_on_tiny_instances():
    compared = 0
    for seed in range(3, 12):
        inst, locs = tiny(seed, m=6, k=4, budget=0.6, reachable=False)
        res = solved(inst, locs, "leg")
        if res.status is not tp.Status.OPTIMAL:
            continue
        for tour in ("christofides", "nearest-neighbour", "local-search"):
            try:
                plan = tp.plan(inst, cover=at_locations, tour=tour, energy="leg", preset="paper")
            except tp.InfeasibleError:
                continue  # a heuristic order may hold a leg that cannot be routed
            compared += 1
            assert plan.length >= res.cost * (1 - 1e-9)
    assert compared >= 15


# ---------------------------------------------------------------------------
# infeasibility, time limits, validation, the stage adapters


def test_leg_infeasible_without_hamiltonian_cycle():
    """Two pairs joined only through s (a cut vertex): connected, every point has two
    legs, yet no tour exists; the penalty argument must prove it."""
    locs = np.array([[-1.0, 0.3], [-1.0, -0.3], [1.0, 0.3], [1.0, -0.3]])
    inst = tp.Instance(pois=locs, radius=0.05, budget=1.2, start=(0.0, 0.0))
    for model in ("leg", "battery"):
        res = energy_tsp.solve(inst, locs, model, FINISH)
        assert res.status is tp.Status.INFEASIBLE and res.route is None
    assert np.isinf(brute_leg(inst, locs)) and np.isinf(brute_battery(inst, locs))


def test_unreachable_location_is_infeasible_not_an_exception():
    inst, locs = tiny(2, m=5, k=3, budget=0.5)
    far = np.vstack([locs, [[SIDE * 3, SIDE * 3]]])
    inst = inst.replace(pois=far)
    for model in ("leg", "battery"):
        res = energy_tsp.solve(inst, far, model, FINISH)
        assert res.status is tp.Status.INFEASIBLE and res.route is None and res.cost is None


def medium(seed=0, m=25, k=10):
    inst, locs = tiny(seed, m=m, k=k, budget=0.5)
    return inst, locs


def test_tiny_time_limit_returns_best_and_bound():
    inst, locs = medium()
    for model, limit in itertools.product(("battery", "leg"), (0.01, 0.05, 0.3)):
        res = energy_tsp.solve(inst, locs, model, limit)
        assert res.status in (tp.Status.TIME_LIMIT, tp.Status.NO_SOLUTION, tp.Status.OPTIMAL)
        if res.status is tp.Status.NO_SOLUTION:
            assert res.route is None and res.cost is None
        else:
            check_plan(inst, locs, res)
            if res.bound is not None:
                assert np.isfinite(res.bound) and res.bound <= res.cost * (1 + 1e-9)
            if res.status is tp.Status.TIME_LIMIT:
                assert res.bound is None or res.bound < res.cost


@pytest.mark.parametrize("bad", [0, -1.0, float("inf"), float("nan"), "soon", None, True])
def test_time_limit_is_validated(bad):
    inst, locs = tiny(1)
    with pytest.raises(ValueError, match="time_limit"):
        energy_tsp.solve(inst, locs, "leg", bad)


def test_model_and_warm_start_are_validated():
    inst, locs = tiny(1)
    with pytest.raises(ValueError, match="model"):
        energy_tsp.solve(inst, locs, "joules", 5)
    with pytest.raises(ValueError, match="warm_start"):
        energy_tsp.solve(inst, locs, "leg", 5, warm_start=[0, 1, 1, 0])


def test_adapters_have_the_stage_signature():
    import inspect

    inst, locs = tiny(4, m=6, k=4, budget=0.55)
    points = np.vstack([inst.start, locs])
    order = np.array([0, *range(1, 7), 0])
    for fn, model in ((energy_tsp.exact_leg, "leg"), (energy_tsp.exact_battery, "battery")):
        params = inspect.signature(fn).parameters
        assert not any(p.kind is p.VAR_KEYWORD for p in params.values())
        assert params["time_limit"].kind is inspect.Parameter.KEYWORD_ONLY
        res = fn(inst, points, order, time_limit=10.0)
        direct = energy_tsp.solve(inst, locs, model, 10)
        assert res.status is direct.status
        if res.status is tp.Status.OPTIMAL:
            assert res.order is not None and res.cost == pytest.approx(direct.cost, rel=1e-9)


def test_smallest_instances():
    """No location, one location, and a triangle: optima by hand."""
    one = np.array([[1.0, 0.0]])
    inst = tp.Instance(pois=one, radius=0.1, budget=2.5, start=(0.0, 0.0))
    for model in ("leg", "battery"):
        assert solved(inst, one, model).cost == pytest.approx(2.0)
        assert energy_tsp.solve(inst, np.empty((0, 2)), model, 5).cost == 0.0
    three = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    inst = tp.Instance(pois=three, radius=0.1, budget=2.5, start=(0.0, 0.0))
    assert solved(inst, three, "leg").cost == pytest.approx(4.0)
    assert solved(inst, three, "battery").status is tp.Status.INFEASIBLE  # 4 > B
    assert solved(inst.replace(budget=4.0), three, "battery").cost == pytest.approx(4.0)


@settings(max_examples=12)
@given(st.integers(0, 10**6), st.integers(2, 5), st.integers(0, 3),
       st.sampled_from([0.35, 0.5, 0.65]), st.sampled_from([0.0, 0.2]), st.booleans())
def test_property_battery_equals_brute_force(seed, m, k, budget, reserve, depot):
    inst, locs = tiny(seed, m=m, k=k, budget=budget, reserve=reserve, depot_charges=depot)
    ref = brute_battery(inst, locs)
    res = solved(inst, locs, "battery")
    if np.isinf(ref):
        assert res.status is tp.Status.INFEASIBLE
    else:
        assert res.cost == pytest.approx(ref, rel=1e-9)
        # the leg model with hops <= Q over the same chargers relaxes the battery model
        chargers = np.vstack([inst.stations, inst.start]) if depot else inst.stations
        relaxed = inst.replace(budget=inst.usable_budget, reserve=0.0, stations=chargers)
        leg = solved(relaxed, locs, "leg")
        assert leg.cost <= res.cost * (1 + 1e-9)
