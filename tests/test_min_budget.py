"""min_budget is tight in both models, checked by brute force over orders and charging."""

from itertools import permutations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_battery import brute_cost

import tourplan as tp
from tourplan.energy.budget import MinBudgetUnproven, diagnose, min_budget
from tourplan.geometry import distance_matrix


def orders(m):
    for p in permutations(range(1, m + 1)):
        if m < 2 or p[0] < p[-1]:  # a tour and its reverse are the same plan
            yield np.r_[0, p, 0]


def battery_feasible(inst, locs):
    pts = np.vstack([inst.start, locs])
    return any(np.isfinite(brute_cost(inst, pts, o)) for o in orders(len(locs)))


def leg_routable(inst, a, b):
    """Is there a path a -> b over stations only with every hop <= B (plain BFS)?"""
    B = inst.budget * (1 + 1e-9)
    xy = np.vstack([a, b, inst.stations])
    D = distance_matrix(xy)
    seen, todo = {0}, [0]
    while todo:
        u = todo.pop()
        if u == 1:
            return True
        for v in range(len(xy)):
            if v not in seen and D[u, v] <= B and (v >= 2 or v == 1):
                seen.add(v)
                todo.append(v)
    return False


def leg_feasible(inst, locs):
    pts = np.vstack([inst.start, locs])
    ok = {}
    for o in orders(len(locs)):
        good = True
        for u, v in zip(o[:-1], o[1:], strict=True):
            key = (min(u, v), max(u, v))
            if key not in ok:
                ok[key] = leg_routable(inst, pts[u], pts[v])
            if not ok[key]:
                good = False
                break
        if good:
            return True
    return False


@st.composite
def tiny(draw, max_locs=4, max_stations=3):
    rng = np.random.default_rng(draw(st.integers(0, 10**6)))
    m = draw(st.integers(1, max_locs))
    k = draw(st.integers(0, max_stations))
    locs = rng.uniform(0, 10, size=(m, 2))
    inst = tp.Instance(pois=locs, radius=0.5, budget=1.0,
                       stations=rng.uniform(0, 10, size=(k, 2)), start=rng.uniform(0, 10, 2),
                       reserve=draw(st.sampled_from([0.0, 0.0, 0.2])),
                       depot_charges=draw(st.booleans()))
    return inst, locs


@settings(max_examples=60)
@given(tiny())
def test_battery_min_budget_is_tight(case):
    inst, locs = case
    b = min_budget(inst, locs, "battery")
    assert 0 < b < np.inf
    assert battery_feasible(inst.replace(budget=b), locs)
    assert not battery_feasible(inst.replace(budget=0.999 * b), locs)


@settings(max_examples=60)
@given(tiny(max_locs=5, max_stations=4))
def test_leg_min_budget_is_tight(case):
    inst, locs = case
    b = min_budget(inst, locs, "leg")
    assert 0 < b < np.inf
    assert leg_feasible(inst.replace(budget=b), locs)
    assert not leg_feasible(inst.replace(budget=0.999 * b), locs)


def test_first_and_last_flights_share_locations_near_s():
    # two locations near s, far from the only station: one goes out on the first flight, the
    # other comes back on the last; one flight through both, or a round trip, is longer
    inst = tp.Instance(pois=[[0.0, 1.0]], radius=0.5, budget=1.0, stations=[[3.0, 0.0]],
                       start=(0.0, 0.0))
    locs = np.array([[-1.0, 3.0], [-1.0, -3.0]])
    b = min_budget(inst, locs, "battery")
    d = np.hypot(1, 3) + 5  # s -> v -> station, and back the same way for the other
    assert d < 2 * 5 and d < 2 * np.hypot(1, 3) + 6  # a middle round trip, one flight: longer
    assert b == pytest.approx(d)
    assert battery_feasible(inst.replace(budget=b), locs)
    assert not battery_feasible(inst.replace(budget=0.999 * b), locs)
    # with reserve the budget scales by 1 / (1 - reserve)
    assert min_budget(inst.replace(reserve=0.25), locs, "battery") == pytest.approx(b / 0.75)


def test_depot_charging_min_budget_is_the_worst_round_trip():
    inst = tp.Instance(pois=[[0.0, 1.0]], radius=0.5, budget=1.0, start=(0.0, 0.0),
                       depot_charges=True)
    locs = np.array([[3.0, 0.0], [0.0, -4.0]])
    assert min_budget(inst, locs, "battery") == pytest.approx(8.0)
    # without depot charging both are on one flight: the triangle s -> (3,0) -> (0,-4) -> s
    assert min_budget(inst.replace(depot_charges=False), locs, "battery") == pytest.approx(12.0)


def test_default_locations_are_the_cover():
    inst = tp.Instance.paper(n=60, budget_pct=10, stations_pct=7, seed=3)
    cov = tp.cover(inst.pois, inst.radius, method="fastcover+")
    assert min_budget(inst) == min_budget(inst, cov.centres, "battery")
    assert min_budget(inst, model="leg") == min_budget(inst, cov.centres, "leg")


def test_paper_instance_min_budget_makes_a_plan(paper_instance, paper_plan):
    inst = paper_instance
    cov = tp.cover(inst.pois, inst.radius)
    b = min_budget(inst, cov.centres, "battery")
    # at B the instance is infeasible, so the error carries the same figure
    bad = diagnose(inst, cov.centres, "battery")
    assert bad and b > inst.budget
    assert b >= max(d["round_trip"] for d in bad) / (1 - inst.reserve) - 1e-9
    # the paper's pipeline finds a leg plan at B, so the leg model's B* is at most B
    assert tp.simulate(paper_plan, "leg").feasible
    assert 0 < min_budget(inst, cov.centres, "leg") <= inst.budget


def test_unproven_raises_with_bounds():
    # no stations and many locations: only the one-flight TSP is left, too large to solve
    rng = np.random.default_rng(1)
    locs = rng.uniform(0, 10, size=(30, 2))
    inst = tp.Instance(pois=locs, radius=0.5, budget=1.0, start=(5.0, 5.0))
    with pytest.raises(MinBudgetUnproven) as info:
        min_budget(inst, locs, "battery")
    assert info.value.lower > 0 and info.value.upper == np.inf


def test_bad_model_is_named():
    inst = tp.Instance(pois=[[0.0, 1.0]], radius=0.5, budget=1.0)
    with pytest.raises(ValueError, match="unknown energy model 'x'"):
        min_budget(inst, [[1.0, 1.0]], "x")
