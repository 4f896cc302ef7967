"""One deadline per call: every long loop checks it, and on expiry a call returns its best.

Deadlines here never read a clock: ``Deadline.after_checks(k)`` expires at its
``k + 1``-th check, so each test stops an algorithm at an exact point (k = 0:
before anything; larger k: further in) and asserts what the call returns then:
a valid status, ``bound <= cost``, a solution that passes the stage contract
(which replays routes in the simulator) whenever one is claimed, and that the
call stopped (at most a few checks after the expiring one).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from formulations import disk_cover, energy_tsp, tsp
from tourplan.cover import COVER_METHODS
from tourplan.deadline import Deadline
from tourplan.distances import distances, tour_length
from tourplan.energy import ENERGY_METHODS
from tourplan.energy.budget import MinBudgetUnproven, min_budget
from tourplan.relocation import RELOCATE_METHODS, relocate
from tourplan.results import Status
from tourplan.tour import TOUR_METHODS
from tourplan.tour.local_search import improve

# `tourplan plan` as it ran before presets: the paper's pipeline
PAPER_PLAN = ["plan", "--preset", "paper"]

KS = (0, 1, 5, 20, 100)
AFTER = 8  # checks a call may still make after the one that expired (its loops unwinding)
VALID = (Status.OPTIMAL, Status.FEASIBLE, Status.TIME_LIMIT, Status.NO_SOLUTION)


def stopped(d: Deadline, k: int) -> None:
    """The call asked at most AFTER more times once its deadline had expired."""
    assert d.checks <= k + 1 + AFTER, f"{d.checks} checks for a deadline of {k}"


def sound(res) -> None:
    assert res.status in VALID or res.status is Status.INFEASIBLE
    if res.status.has_solution:
        assert res.cost is not None and math.isfinite(res.cost)
        if res.bound is not None:
            assert res.bound <= res.cost + 1e-9 * max(1.0, abs(res.cost))
    else:
        assert res.status is not Status.OPTIMAL


def battery_instance(seed=4, m=6, k=4):
    """Stations in a 10 x 10 square; locations each within reach of a charge (battery model)."""
    rng = np.random.default_rng(seed)
    st = rng.uniform(0, 10, (k, 2))
    start = np.array([5.0, 5.0])
    charge = np.vstack([st, start])
    locs = []
    while len(locs) < m:
        x = rng.uniform(0, 10, 2)
        if np.hypot(*(charge - x).T).min() <= 0.45 * 4.5:
            locs.append(x)
    locs = np.array(locs)
    inst = tp.Instance(pois=locs, radius=0.1, budget=4.5, stations=st, start=start)
    return inst, np.vstack([start, locs])


@pytest.fixture(scope="module")
def battery():
    inst, pts = battery_instance()
    order = tp.tour(pts, method="local-search").order
    return inst, pts, order


@pytest.fixture(scope="module")
def paper():
    return tp.Instance.paper(n=40, budget_pct=50, stations_pct=10, seed=2, side=12.0)


# ------------------------------------------------------------------ the Deadline itself
def test_after_checks_expires_at_its_k_plus_first_check_and_children_follow():
    d = Deadline.after_checks(2)
    c = d.child(10.0)
    assert [d.expired() for _ in range(3)] == [False, False, True]
    assert d.remaining() == 0.0 and d.limit() == pytest.approx(1e-3)
    assert [c.expired() for _ in range(3)] == [False, False, True]


def test_injected_clock():
    now = [0.0]
    d = Deadline(5, clock=lambda: now[0])
    assert not d.expired() and d.remaining() == 5
    now[0] = 5.0
    assert d.expired() and d.limit() == pytest.approx(1e-3)


# ------------------------------------------------------------------ formulations
@pytest.mark.parametrize("k", (0, 1, 3, 6, 12, 40, 400))
def test_exact_battery_stops_in_arc_building_and_search(battery, k):
    inst, pts, order = battery
    d = Deadline.after_checks(k)
    # through the stage contract: a claimed route is replayed by the simulator
    res = ENERGY_METHODS.call("exact-battery", inst, pts, order, time_limit=d)
    sound(res)
    assert res.status.has_solution  # the fixed-order DP of the warm start always charges here
    stopped(d, k)
    if k == 0:  # expired before the leg bound: fixed-order DP, no bound
        assert res.status is Status.TIME_LIMIT and res.bound is None
    if k == 1:  # expired in the leg bound (the DP's 1-tree on the legs needs no check)
        assert res.status is Status.TIME_LIMIT
    if 2 <= k <= 3:  # expired while building the arcs: the fixed-order DP and the leg bound
        assert res.status is Status.TIME_LIMIT and res.bound is not None


def test_build_arcs_raises_at_its_deadline(battery):
    from formulations._energy_arcs import build_arcs
    from tourplan.deadline import DeadlineExpired

    inst, pts, _ = battery
    d = Deadline.after_checks(2)
    with pytest.raises(DeadlineExpired):
        build_arcs(inst, pts, deadline=d)
    assert d.checks == 3
    full = build_arcs(inst, pts, deadline=Deadline.after_checks(10**6))
    assert len(full) == len(build_arcs(inst, pts))


@pytest.mark.parametrize("k", KS)
def test_exact_leg_stops(battery, k):
    inst, pts, order = battery
    d = Deadline.after_checks(k)
    res = ENERGY_METHODS.call("exact-leg", inst.replace(budget=6.0), pts, order, time_limit=d)
    sound(res)
    stopped(d, k)


@pytest.mark.parametrize("k", KS)
def test_tsp_solve_stops(k):
    pts = np.random.default_rng(5).uniform(0, 10, (40, 2))
    d = Deadline.after_checks(k)
    res = TOUR_METHODS.call("exact", distances(pts, "euclidean")[0], pts, time_limit=d)
    sound(res)
    assert res.status.has_solution
    stopped(d, k)
    if k == 0:
        assert res.status is Status.TIME_LIMIT
    b = tsp.lower_bound(pts, time_limit=Deadline.after_checks(k))
    assert b.value <= res.cost + 1e-9


@pytest.mark.parametrize("k", (0, 1, 3, 5, 6, 50))
def test_disk_cover_stops(k):
    pts = np.random.default_rng(1).uniform(0, 6, (120, 2))
    d = Deadline.after_checks(k)
    res = COVER_METHODS.call("ilp", pts, 0.7, time_limit=d)  # checked by the cover contract
    sound(res)
    assert res.status.has_solution
    stopped(d, k)
    if k < 5:  # expired while building the candidates: FastCover++ with the packing bound
        assert res.status is Status.TIME_LIMIT


@pytest.mark.parametrize("k", (0, 1, 3))
def test_local_search_stops_its_kicks(k):
    pts = np.random.default_rng(2).uniform(0, 10, (60, 2))
    D = distances(pts, "euclidean")[0]
    d = Deadline.after_checks(k)
    res = TOUR_METHODS.call("local-search", D, pts, time_limit=d, kicks=20000)
    sound(res)
    assert res.status is Status.TIME_LIMIT
    assert d.checks == k + 1  # one check per batch of kicks: it stopped at once
    full = improve(D, "greedy", kicks=20000)
    assert res.cost >= tour_length(D, full) - 1e-9  # fewer kicks, never a better claim


@pytest.mark.parametrize("k", (0, 1, 4, 30))
def test_battery_search_stops(battery, k):
    inst, pts, order = battery
    d = Deadline.after_checks(k)
    res = ENERGY_METHODS.call("battery-search", inst, pts, order, time_limit=d,
                              max_rounds=1000)
    sound(res)
    assert res.status is Status.TIME_LIMIT
    stopped(d, k)


# ------------------------------------------------------------------ relocation
@pytest.mark.parametrize("model", ("leg", "battery"))
@pytest.mark.parametrize("k", (0, 1, 3))
def test_relocation_stops_with_the_best_placement(paper, model, k):
    inst = paper
    cov = tp.cover(inst.pois, inst.radius)
    pts = np.vstack([inst.start, cov.centres])
    order = tp.tour(pts).order
    d = Deadline.after_checks(k)
    res = RELOCATE_METHODS.call("socp", inst, cov.centres, cov.assignment, order, model=model,
                                time_limit=d)  # checked by the relocation contract
    assert res.status is Status.TIME_LIMIT
    stopped(d, k)
    full = relocate(inst, cov.centres, cov.assignment, order, model=model)
    if model == "leg":
        assert full.cost <= res.cost + 1e-9 <= full.input_cost + 1e-9


def test_relocation_option_is_no_longer_dropped(paper):
    inst = paper
    cov = tp.cover(inst.pois, inst.radius)
    order = tp.tour(np.vstack([inst.start, cov.centres])).order
    assert "time_limit" in RELOCATE_METHODS.options(RELOCATE_METHODS.resolve("socp")[1])
    res = RELOCATE_METHODS.call("socp", inst, cov.centres, cov.assignment, order,
                                time_limit=Deadline.after_checks(0))
    assert res.status is Status.TIME_LIMIT


# ------------------------------------------------------------------ plan
def _plan_or_no_solution(inst, **kw):
    try:
        return tp.plan(inst, **kw, preset="paper")
    except tp.NoSolutionError as exc:
        assert exc.result.status is Status.NO_SOLUTION
        return None


@pytest.mark.parametrize("k", KS)
def test_plan_heuristic_with_relocation_shares_one_deadline(paper, k):
    d = Deadline.after_checks(k)
    p = tp.plan(paper, tour="local-search", relocate=True, time_limit=d, preset="paper")
    assert tp.simulate(p).feasible
    for res in p.results.values():
        sound(res)
    stopped(d, k)
    if k == 0:  # expired before the tour: the kicks and the relocation are skipped
        assert p.tour.status is Status.TIME_LIMIT and p.relocate.status is Status.TIME_LIMIT


@pytest.mark.parametrize("k", (0, 1, 5, 20, 60, 300))
def test_plan_exact_shares_one_deadline(k):
    inst, pts = battery_instance()
    d = Deadline.after_checks(k)
    p = _plan_or_no_solution(inst, mode="exact", model="battery", time_limit=d)
    stopped(d, k)
    if p is not None:
        assert tp.simulate(p).feasible
        for res in p.results.values():
            sound(res)


def test_plan_stage_limit_is_a_child_of_the_call_deadline(paper):
    seen = {}

    def probe(D, *, points=None, time_limit=None):
        seen["limit"] = time_limit
        return TOUR_METHODS.call("nearest-neighbour", D, points)

    tp.plan(paper, tour=probe, time_limit=100, tour_options={"time_limit": 500}, preset="paper")
    assert isinstance(seen["limit"], Deadline) and seen["limit"].time_limit <= 100
    tp.plan(paper, tour=probe, time_limit=100, preset="paper")
    first = seen["limit"]
    assert isinstance(first, Deadline) and first.time_limit == 100  # the call's own deadline


def test_registry_hands_methods_a_deadline():
    got = []

    def method(D, *, points=None, time_limit=None):
        got.append(time_limit)
        return TOUR_METHODS.call("nearest-neighbour", D, points)

    pts = np.random.default_rng(0).uniform(0, 1, (6, 2))
    tp.tour(pts, method=method, time_limit=3)
    d = Deadline(7)
    tp.tour(pts, method=method, time_limit=d)
    tp.tour(pts, method=method)
    assert isinstance(got[0], Deadline) and got[0].time_limit == 3
    assert got[1] is d and got[2] is None


# ------------------------------------------------------------------ min_budget / diagnose
def _b_star_within(inst, L, model, k):
    exact = min_budget(inst, L, model)
    d = Deadline.after_checks(k)
    try:
        got = min_budget(inst, L, model, time_limit=d)
    except MinBudgetUnproven as exc:
        assert exc.reason == "time limit"
        assert exc.lower <= exact * (1 + 1e-12) and exact <= exc.upper * (1 + 1e-12)
        got = None
    else:
        assert got == exact
    stopped(d, k)
    return got


@pytest.mark.parametrize("model", ("leg", "battery"))
@pytest.mark.parametrize("k", (0, 1, 2, 4, 8, 1000))
def test_min_budget_stops_with_bounds(model, k):
    rng = np.random.default_rng(11)
    inst = tp.Instance(pois=rng.uniform(0, 10, (8, 2)), radius=0.1, budget=3.0,
                       stations=rng.uniform(0, 10, (5, 2)), start=np.array([5.0, 5.0]))
    got = _b_star_within(inst, inst.pois, model, k)
    if k == 0:
        assert got is None
    if k == 1000:
        assert got is not None


def test_cli_diagnose_time_limit(monkeypatch, capsys):
    from tourplan import cli

    # no limit here: a wall-clock limit could run out on a loaded machine
    code = cli.main(["diagnose", "--paper", "n=30,seed=1", "--model", "battery"])
    assert code in (cli.EXIT_OK, cli.EXIT_INFEASIBLE)
    out = capsys.readouterr().out
    assert "B* = " in out and "unproven" not in out
    # a deadline that has expired by the time B* is asked for
    monkeypatch.setattr(cli, "time_limit_arg", lambda text: Deadline.after_checks(0))
    code = cli.main(["diagnose", "--paper", "n=30,seed=1", "--model", "battery",
                     "--time-limit", "1"])
    out = capsys.readouterr().out
    assert code in (cli.EXIT_OK, cli.EXIT_INFEASIBLE)
    assert "unproven" in out and "time limit" in out


# ------------------------------------------------------------------ refused limits
BAD = ("2", "soon", float("nan"), -1.0, 0, float("inf"), True)


@pytest.mark.parametrize("bad", BAD)
def test_bad_time_limits_are_refused_by_every_entry_point(battery, paper, bad):
    inst, pts, order = battery
    locs = pts[1:]
    D = distances(pts, "euclidean")[0]
    calls = [
        lambda: energy_tsp.solve(inst, locs, "battery", bad),
        lambda: energy_tsp.solve(inst, locs, "leg", time_limit=bad),
        lambda: energy_tsp.exact_battery(inst, pts, order, time_limit=bad),
        lambda: energy_tsp.exact_leg(inst, pts, order, time_limit=bad),
        lambda: tsp.solve(pts, time_limit=bad),
        lambda: tsp.lower_bound(pts, time_limit=bad),
        lambda: tsp.exact(D, time_limit=bad),
        lambda: disk_cover.solve(locs, 0.5, time_limit=bad),
        lambda: disk_cover.ilp(locs, 0.5, time_limit=bad),
        lambda: improve(D, "greedy", kicks=10, time_limit=bad),
        lambda: TOUR_METHODS.call("local-search", D, pts, time_limit=bad),
        lambda: TOUR_METHODS.call("ortools", D, pts, time_limit=bad),
        lambda: ENERGY_METHODS.call("battery-search", inst, pts, order, time_limit=bad),
        lambda: relocate(paper, tp.cover(paper.pois, paper.radius), time_limit=bad),
        lambda: min_budget(inst, locs, "battery", time_limit=bad),
        lambda: min_budget(inst, locs, "leg", time_limit=bad),
        lambda: tp.cover(locs, 0.5, method="ilp", time_limit=bad),
        lambda: tp.tour(pts, method="exact", time_limit=bad),
        lambda: tp.plan(paper, time_limit=bad, preset="paper"),
        lambda: tp.plan(paper, mode="exact", time_limit=bad),
    ]
    for i, call in enumerate(calls):
        with pytest.raises(ValueError, match="time_limit"):
            call()
        assert i >= 0


def test_energy_tsp_refuses_a_string_limit_it_used_to_accept(battery):
    inst, pts, _ = battery
    with pytest.raises(ValueError, match="time_limit"):
        energy_tsp.solve(inst, pts[1:], "battery", time_limit="2")
    assert not hasattr(energy_tsp, "_check_time_limit")  # one check, in tourplan.checks


def test_plan_explains_infeasibility_within_its_deadline():
    inst = tp.Instance.paper(n=60, seed=2)  # 4 locations out of reach in the battery model
    with pytest.raises(tp.InfeasibleError) as full:
        tp.plan(inst, mode="exact", model="battery")  # no wall-clock limit to race the load
    assert full.value.min_budget is not None and full.value.locations
    d = Deadline.after_checks(0)
    with pytest.raises(tp.InfeasibleError) as late:
        tp.plan(inst, mode="exact", model="battery", time_limit=d)
    # the proof stands; B* was not proven in time (min_budget stopped at the same deadline)
    assert late.value.min_budget is None and late.value.locations
    stopped(d, 0)


def test_cli_time_limit_is_one_deadline_for_the_whole_command(monkeypatch, capsys):
    from tourplan import cli

    made = []

    def one(text):
        made.append(Deadline.after_checks(0))
        return made[-1]

    monkeypatch.setattr(cli, "time_limit_arg", one)
    code = cli.main([*PAPER_PLAN, "--paper", "n=30,budget=40,seed=1", "--mode", "exact",
                     "--model", "leg", "--tour", "exact", "--time-limit", "5"])
    out = capsys.readouterr().out
    assert len(made) == 1 and made[0].checks >= 2  # the stages all asked the same deadline
    assert code == cli.EXIT_OK and "time_limit" in out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), m=st.integers(2, 9), k=st.integers(0, 30),
       model=st.sampled_from(["leg", "battery"]), depot=st.booleans())
def test_min_budget_bounds_hold_wherever_the_deadline_stops_it(seed, m, k, model, depot):
    rng = np.random.default_rng(seed)
    inst = tp.Instance(pois=rng.uniform(0, 10, (m, 2)), radius=0.1, budget=3.0,
                       stations=rng.uniform(0, 10, (int(rng.integers(1, 6)), 2)),
                       start=np.array([5.0, 5.0]), depot_charges=depot,
                       reserve=float(rng.choice([0.0, 0.2])))
    try:
        _b_star_within(inst, inst.pois, model, k)
    except MinBudgetUnproven as exc:  # unproven without a deadline too: nothing to compare
        assert exc.reason != "time limit"
