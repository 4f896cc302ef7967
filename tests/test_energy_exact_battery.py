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
from formulations._energy_arcs import build_arcs, charge_order, station_bounds, tighten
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
        kind, chosen, bound = scip_search(milp, Deadline.of(None))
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


# ------------------------------------------------------------ stations on no optimal route
def many_stations():
    """Few locations among many stations, tight budgets (most stations on no short route)."""
    for seed in range(12):
        yield tiny(100 + seed, 4 + seed % 3, 30, budget=3.0 + 0.5 * (seed % 3),
                   reserve=0.1 * (seed % 2), depot_charges=seed % 4 == 0)


def _routes(inst, points):
    """Every order charged on the multigraph of all stations: ``(length, stations stopped
    at)`` of each route (the optimal ones among them)."""
    arcs = tighten(build_arcs(inst, points))
    for perm in itertools.permutations(range(1, len(points))):
        got = charge_order(arcs, [0, *perm, 0])
        if got is None:
            continue
        used = {c for a in got[1] if arcs.station[a]
                for c in arcs.charge_points(arcs.first[a], arcs.last[a]) if c != arcs.depot_index}
        yield got[0], used


def _station_lbs(inst, points, bounds=station_bounds):
    _, L = energy_tsp._relaxed_legs(inst, points)
    return bounds(inst, points, L.dist,
                  energy_tsp._one_tree(L.dist, energy_tsp._nearest_neighbour(L.dist)))


def _no_subtraction(inst, points, dist, bound, deadline=None):
    """A wrong station bound: the insertion's cost without the leg it replaces."""
    return station_bounds(inst, points, np.zeros_like(dist), bound)


def test_station_bounds_hold_on_every_route():
    """No route stopping at a station is shorter than that station's bound; a wrong bound
    (the replaced leg not subtracted) fails this on these instances."""
    stops = wrong = 0
    for inst, locs in many_stations():
        points = np.vstack([inst.start, locs])
        lb, bad = _station_lbs(inst, points), _station_lbs(inst, points, _no_subtraction)
        for length, used in _routes(inst, points):
            for c in used:
                assert lb[c] <= length * (1 + 1e-9), (inst, c, lb[c], length)
                wrong += bad[c] > length * (1 + 1e-9)
                stops += 1
    assert stops > 100 and wrong > 0


def _spy_stations(monkeypatch, most=None):
    """The numbers of stations the multigraphs are built on (None: all), per call; with
    ``most``, a build on more fails at once (not after minutes of search)."""
    seen = []
    real = energy_tsp.build_arcs

    def spy(inst, points, deadline=None, stations=None):
        if most is not None:
            assert stations is not None and len(stations) <= most, stations
        seen.append(None if stations is None else len(stations))
        return real(inst, points, deadline=deadline, stations=stations)

    monkeypatch.setattr(energy_tsp, "build_arcs", spy)
    return seen


def test_leaving_out_stations_keeps_the_optimum(monkeypatch):
    """Few locations among 30 stations: the search leaves stations out on most instances and
    still equals brute force (over every order, all stations, the battery DP)."""
    seen = _spy_stations(monkeypatch)
    left_out = 0
    for inst, locs in many_stations():
        ref = brute_orders(inst, locs)
        seen.clear()
        res = energy_tsp.solve(inst, locs, "battery", FINISH)
        if np.isinf(ref):
            assert res.status is tp.Status.INFEASIBLE, res.summary()
            continue
        assert res.status is tp.Status.OPTIMAL, res.summary()
        assert res.cost == pytest.approx(ref, rel=1e-9), (inst, res.summary(), ref)
        assert tp.simulate_route(inst, locs, None, res.route, res.cost, "battery").feasible
        left_out += seen[-1] is not None and seen[-1] < inst.k
    assert left_out >= 6


def test_a_wrong_station_bound_loses_the_optimum(monkeypatch):
    """The brute-force comparison above catches a wrong elimination: with the wrong bound some
    optimum is lost (a longer route, or none)."""
    monkeypatch.setattr(energy_tsp, "station_bounds", _no_subtraction)
    lost = 0
    for inst, locs in many_stations():
        ref = brute_orders(inst, locs)
        if np.isinf(ref):
            continue
        res = energy_tsp.solve(inst, locs, "battery", FINISH)
        lost += res.cost is None or res.cost > ref * (1 + 1e-9)
    assert lost >= 3


def test_few_locations_among_200_stations_search_few_of_them(monkeypatch):
    """The report's plan stage on paper n = 4 with 200 stations took 38 s and 375 s (issue 20):
    the flights' SCIP search over every station.  The stations on no route as short as the
    warm start are left out first; the optimum is the label setting's over all stations."""
    inst = tp.Instance.paper(n=4, budget_pct=35, stations_pct=8, seed=3)
    assert inst.k == 200
    seen = _spy_stations(monkeypatch, most=40)
    res = energy_tsp.solve(inst, inst.pois, "battery", Deadline.of(None))
    assert res.status is tp.Status.OPTIMAL and seen
    monkeypatch.undo()
    monkeypatch.setattr(energy_tsp, "_STATIONS", False)
    monkeypatch.setattr(energy_tsp, "_FLIGHTS", False)
    ref = energy_tsp.solve(inst, inst.pois, "battery", Deadline.of(None))
    assert ref.status is tp.Status.OPTIMAL
    assert res.cost == pytest.approx(ref.cost, rel=1e-9)
    assert tp.simulate_route(inst, inst.pois, None, res.route, res.cost, "battery").feasible
