import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import tourplan as tp
from tourplan.route import Kind, Route


@pytest.fixture(scope="module")
def paper_plan():
    return tp.plan(tp.Instance.paper(n=200, budget_pct=10, stations_pct=7, seed=0))


@given(st.integers(0, 10**6), st.integers(1, 120), st.sampled_from([8, 10]),
       st.sampled_from([5, 7]), st.sampled_from(["christofides", "greedy", "nearest-neighbour"]))
def test_simulate_accepts_every_leg_plan(seed, n, budget, stations, tour):
    inst = tp.Instance.paper(n=n, budget_pct=budget, stations_pct=stations, seed=seed)
    try:
        p = tp.plan(inst, tour=tour)
    except tp.InfeasibleError:
        assume(False)
    sim = tp.simulate(p, "leg")
    assert sim.feasible, sim.problems
    assert sim.deficit == 0.0 and sim.max_segment <= inst.budget * (1 + 1e-9)
    assert sim.length == pytest.approx(p.length)
    battery = tp.simulate(p, "battery")
    assert battery.max_between_charges >= sim.max_segment
    assert battery.feasible == (battery.deficit == 0.0)


def with_route(plan, waypoints):
    route = Route.from_waypoints(waypoints)
    return plan.with_state(route=route, length=route.length)


def test_rejects_missing_location(paper_plan):
    wps = [tuple(w) for w in paper_plan.route]
    t = next(i for i, w in enumerate(wps) if w[0] is Kind.SERVICE)
    sim = tp.simulate(with_route(paper_plan, wps[:t] + wps[t + 1:]), "leg")
    assert not sim.feasible
    assert any("never visited" in p for p in sim.problems)


def test_rejects_segment_longer_than_budget(paper_plan):
    longest = tp.simulate(paper_plan, "leg").max_segment
    broken = dataclasses.replace(paper_plan,
                                 instance=paper_plan.instance.replace(budget=0.9 * longest))
    sim = tp.simulate(broken, "leg")
    assert not sim.feasible and sim.deficit == pytest.approx(0.1 * longest)
    assert any("more than B" in p for p in sim.problems)


def test_rejects_uncovered_poi(paper_plan):
    inst = paper_plan.instance
    far = inst.replace(pois=np.vstack([inst.pois, [[24.9, -24.9]]]))
    sim = tp.simulate(dataclasses.replace(paper_plan, instance=far), "leg")
    assert any("not within r" in p for p in sim.problems) and not sim.feasible


def test_rejects_fake_station_and_open_route(paper_plan):
    wps = [tuple(w) for w in paper_plan.route]
    t = next(i for i, w in enumerate(wps) if w[0] is Kind.STATION)
    kind, idx, x, y = wps[t]
    fake = wps[:t] + [(kind, idx, x + 0.5, y)] + wps[t + 1:]
    sim = tp.simulate(with_route(paper_plan, fake), "leg")
    assert any(f"claims to be station {idx}" in p for p in sim.problems)
    sim = tp.simulate(with_route(paper_plan, wps[:-1]), "leg")
    assert any("must end at s" in p for p in sim.problems)


def test_rejects_wrong_claimed_length(paper_plan):
    sim = tp.simulate(paper_plan.with_state(length=paper_plan.length - 1), "leg")
    assert any("claims length" in p for p in sim.problems)


def at_pois(points, radius, **options):
    """A custom cover method: one disk centred on every POI."""
    return tp.CoverResult(cost=len(points), centres=points, assignment=np.arange(len(points)))


def line_plan(budget):
    # s=(0,0), station at (5,0), one location at (10,0): s -> c -> v -> c -> s
    inst = tp.Instance(pois=[[10.0, 0.0]], radius=1.0, budget=budget, stations=[[5.0, 0.0]])
    return tp.plan(inst, cover=at_pois)


def test_battery_replay_by_hand():
    p = line_plan(budget=6.0)
    assert [w.kind for w in p.route] == [Kind.START, Kind.STATION, Kind.SERVICE, Kind.STATION,
                                         Kind.START]
    sim = tp.simulate(p, "battery")
    # 5 to the station (recharge), then 5 + 5 before the next charge: 10 > B = 6
    assert not sim.feasible and sim.max_between_charges == pytest.approx(10.0)
    assert sim.deficit == pytest.approx(4.0)
    np.testing.assert_allclose(sim.soc, [6, 1, 1, -4, 1])
    assert tp.simulate(p, "leg").feasible
    ok = tp.simulate(dataclasses.replace(p, instance=p.instance.replace(budget=10.0)), "battery")
    assert ok.feasible and ok.deficit == 0.0


def test_battery_counts_from_the_last_station():
    inst = tp.Instance(pois=[[3.0, 0.0], [-3.0, 0.0]], radius=0.5, budget=7.0,
                       stations=[[0.0, 0.0]])
    p = tp.plan(inst, cover=at_pois)
    # s -> (3,0) -> (-3,0) -> s: all legs <= B, no station stop, 12 without a charge
    sim = tp.simulate(p, "battery")
    assert p.n_charges == 0 and not sim.feasible
    assert sim.max_between_charges == pytest.approx(12.0) and sim.deficit == pytest.approx(5.0)


def test_unknown_model(paper_plan):
    with pytest.raises(ValueError, match="unknown energy model 'x'; valid: leg, battery"):
        tp.simulate(paper_plan, "x")
