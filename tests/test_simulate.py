import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import tourplan as tp
from tourplan.route import Kind, Route


@pytest.fixture(scope="module")
def paper_plan():
    return tp.plan(tp.Instance.paper(n=200, budget_pct=10, stations_pct=7, seed=0), preset="paper")


@given(st.integers(0, 10**6), st.integers(1, 120), st.sampled_from([8, 10]),
       st.sampled_from([5, 7]), st.sampled_from(["christofides", "greedy", "nearest-neighbour"]))
def test_simulate_accepts_every_leg_plan(seed, n, budget, stations, tour):
    inst = tp.Instance.paper(n=n, budget_pct=budget, stations_pct=stations, seed=seed)
    try:
        p = tp.plan(inst, tour=tour, preset="paper")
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
    return tp.plan(inst, cover=at_pois, preset="paper")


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
    p = tp.plan(inst, cover=at_pois, preset="paper")
    # s -> (3,0) -> (-3,0) -> s: all legs <= B, no station stop, 12 without a charge
    sim = tp.simulate(p, "battery")
    assert p.n_charges == 0 and not sim.feasible
    assert sim.max_between_charges == pytest.approx(12.0) and sim.deficit == pytest.approx(5.0)


def test_unknown_model(paper_plan):
    with pytest.raises(ValueError, match="unknown energy model 'x'; valid: leg, battery"):
        tp.simulate(paper_plan, "x")


# ----------------------------------------------------------------------- claims that cannot fool it
def small_plan():
    # s = (0, 0), two POIs, a custom cover at the POIs: a feasible leg-model plan
    inst = tp.Instance(pois=[[3.0, 0.0], [0.0, 3.0]], radius=1.0, budget=20.0,
                       stations=[[1.0, 1.0]])
    cover = lambda pts, r: tp.CoverResult(cost=len(pts), centres=pts,  # noqa: E731
                                          assignment=np.arange(len(pts)), radius=r)
    return inst, tp.plan(inst, cover=cover, preset="paper")


def moved(plan, dx, far=None):
    """The plan with location 0 (and its waypoint) moved by ``dx``, optionally with an extra
    ``start`` waypoint at ``far`` after s (the attack: a far coordinate widens a tolerance
    that scales with the plan's own coordinates)."""
    locs = np.array(plan.locations)
    locs[0, 0] += dx
    wps = [(w.kind, w.index, w.x + (dx if (w.kind is Kind.SERVICE and w.index == 0) else 0.0),
            w.y) for w in plan.route]
    if far is not None:
        wps.insert(1, (Kind.START, 0, far, 0.0))
    route = Route.from_waypoints(wps)
    return plan.with_state(locations=locs, route=route, length=route.length)


def test_a_far_waypoint_does_not_widen_the_coverage_tolerance():
    inst, p = small_plan()
    assert tp.simulate(p, instance=inst).feasible  # the same plan without the attack passes
    for far in (9e11, None):
        sim = tp.simulate(moved(p, 1.01, far), instance=inst)
        # old code: with the 9e11 waypoint the tolerance was 64 eps 9e11 = 0.013 r, and the
        # POI 1.01 r from its location was not reported
        assert any("not within r" in msg for msg in sim.problems), (far, sim.problems)
        assert any("assigned to location 0" in msg for msg in sim.problems), far
        assert sim.verified["coverage"] is False
    # a move inside the tolerance of the instance is no problem
    assert tp.simulate(moved(p, 1e-12), instance=inst).verified["coverage"]


def test_a_far_waypoint_does_not_widen_the_waypoint_tolerance():
    inst, p = small_plan()
    wps = [tuple(w) for w in p.route]
    kind, idx, x, y = wps[1]
    # the service waypoint 0.005 away from its location, and a far waypoint elsewhere
    wps[1] = (kind, idx, x + 0.005, y)
    wps.insert(2, (Kind.START, 0, 9e11, 0.0))
    route = Route.from_waypoints(wps)
    sim = tp.simulate(p.with_state(route=route, length=route.length), instance=inst)
    assert any("claims to be service location" in msg for msg in sim.problems)


def test_each_leg_is_checked(paper_plan):
    legs = np.array(paper_plan.energy.legs)
    assert len(legs) >= 3
    # another split of the same sum: the total (and the length) still agree
    legs[0] += 0.25
    legs[1] -= 0.25
    energy = dataclasses.replace(paper_plan.energy, legs=legs)
    forged = dataclasses.replace(paper_plan, results={**paper_plan.results, "energy": energy})
    sim = tp.simulate(forged)
    assert not sim.feasible and sim.verified["legs"] is False
    assert any("leg 0 is claimed" in msg or "leg 1 is claimed" in msg for msg in sim.problems)
    assert tp.simulate(paper_plan).verified["legs"]


def test_the_energy_stage_checks_each_leg():
    from tourplan.energy.leg import route_legs

    def reshuffled(inst, points, order):
        res = route_legs(inst, points, order)
        legs = np.array(res.legs)
        legs[0], legs[-1] = legs[0] + 0.5, legs[-1] - 0.5
        return dataclasses.replace(res, legs=legs)

    reshuffled.model = "leg"
    inst = tp.Instance.paper(n=40, budget_pct=10, stations_pct=7, seed=1)
    with pytest.raises(tp.MethodError, match="leg length"):
        tp.plan(inst, energy=reshuffled, preset="paper")


def test_flown_legs_follow_the_service_visits():
    from tourplan.simulate import flown_legs

    p = line_plan(budget=6.0)  # s -> c -> v -> c -> s: two legs of 10
    np.testing.assert_allclose(flown_legs(p.route), [10.0, 10.0])
    np.testing.assert_allclose(flown_legs(p.route).sum(), p.length)


def test_simulate_route_is_simulate_without_a_plan(paper_plan):
    from tourplan.simulate import simulate_route

    p = paper_plan
    for model in ("leg", "battery"):
        a = tp.simulate(p, model)
        b = simulate_route(p.instance, p.locations, p.order, p.route, p.length, model=model,
                           assignment=p.assignment, legs=p.energy.legs)
        assert (a.feasible, a.length, a.deficit, a.problems) == \
            (b.feasible, b.length, b.deficit, b.problems)
        np.testing.assert_array_equal(a.soc, b.soc)
    # the claims it was not given are not checked
    bare = simulate_route(p.instance, p.locations, None, p.route)
    assert bare.feasible and "legs" not in bare.verified and "length" not in bare.verified
    wrong = np.array(p.locations)
    wrong[0] += 5.0
    assert not simulate_route(p.instance, wrong, p.order, p.route).feasible


def test_verified_names_every_claim_checked(paper_plan):
    from tourplan.simulate import CLAIMS

    sim = tp.simulate(paper_plan, instance=paper_plan.instance)
    assert set(sim.verified) == set(CLAIMS) and all(sim.verified.values())
    assert "instance" not in tp.simulate(paper_plan).verified
    nan = tp.simulate(paper_plan.with_state(length=float("nan")))
    assert nan.verified == {"numbers": False}


def test_the_far_waypoint_attack_end_to_end(tmp_path, capsys):
    """The attack of issue 16: a consistent plan file with an extra location at 9e11 (the
    budget is large enough to fly there) hides a POI 0.01 beyond r from its location, where
    the far waypoint would widen a tolerance taken from the plan's coordinates by 0.013; the
    old ``tourplan check plan.json --instance inst.json`` exited 0.  Checked in the battery
    model (r = 2 so that the budget can fly there and back): the leg model now rejects any
    stop that serves no POI."""
    from tourplan.cli import main
    from tourplan.energy.leg import route_legs
    from tourplan.pipeline import State

    inst = tp.Instance(pois=[[3.0, 0.0], [0.0, 3.0]], radius=2.0, budget=2e12)

    def forged(x):
        locs = np.array([[3.0 + x, 0.0], [0.0, 3.0], [9e11, 0.0]])
        pts = np.vstack([inst.start, locs])
        order = np.array([0, 3, 1, 2, 0])
        energy = route_legs(inst, pts, order)
        cover = tp.CoverResult(cost=3, centres=locs, assignment=np.array([0, 1]), radius=2.0,
                               method="forged")
        tour = tp.TourResult(cost=float(np.hypot(*np.diff(pts[order], axis=0).T).sum()),
                             order=order, method="forged")
        state = State(locations=locs, assignment=np.array([0, 1]), order=order,
                      route=energy.route, length=energy.cost)
        return tp.Plan(instance=inst, state=state,
                       results={"cover": cover, "tour": tour, "energy": energy})

    tp.save(inst, tmp_path / "inst.json")
    for x, code in ((0.0, 0), (2.01, 3)):
        tp.save(forged(x), tmp_path / "plan.json")
        assert main(["check", str(tmp_path / "plan.json"), "--instance",
                     str(tmp_path / "inst.json"), "--model", "battery"]) == code, x
        out = capsys.readouterr().out
        assert ("not within r" in out) == (code == 3)


@given(st.data())
def test_any_other_split_of_the_legs_is_flagged(paper_plan, data):
    legs = np.array(paper_plan.energy.legs)
    i, j = data.draw(st.lists(st.integers(0, len(legs) - 1), min_size=2, max_size=2,
                              unique=True))
    delta = data.draw(st.floats(1e-6, 1.0)) * min(legs[j], 1.0)
    legs[i] += delta
    legs[j] -= delta  # the same sum, to rounding
    energy = dataclasses.replace(paper_plan.energy, legs=legs)
    sim = tp.simulate(dataclasses.replace(paper_plan,
                                          results={**paper_plan.results, "energy": energy}))
    assert sim.verified["legs"] is False and not sim.feasible


@pytest.mark.parametrize("assigned", [False, True])
def test_leg_model_rejects_a_stop_that_serves_no_poi(assigned):
    # a service stop away from every POI splits the 20-long flight into segments <= 12: the
    # per-segment rule alone would accept it, a recharge for nothing
    inst = tp.Instance(pois=np.array([[0.0, 0.0], [20.0, 0.0]]), radius=1.0, budget=12.0,
                       start=np.array([10.0, 0.0]))
    locs = np.array([[1.0, 0.0], [19.0, 0.0], [10.0, -5.0]])
    route = Route.from_waypoints([(Kind.START, 0, 10, 0), (Kind.SERVICE, 0, 1, 0),
                                  (Kind.SERVICE, 2, 10, -5), (Kind.SERVICE, 1, 19, 0),
                                  (Kind.START, 0, 10, 0)])
    a = np.array([0, 1]) if assigned else None
    sim = tp.simulate_route(inst, locs, np.array([0, 1, 3, 2, 0]), route, model="leg",
                            assignment=a)
    assert not sim.feasible and sim.max_segment <= inst.budget
    assert any("serve no POI" in p and "location 2" in p for p in sim.problems)
    # inside a POI's disk (per-POI radii: 11.5 around (20, 0)) the same stop is allowed
    wide = inst.replace(radius=np.array([1.0, 11.5]))
    sim = tp.simulate_route(wide, locs, np.array([0, 1, 3, 2, 0]), route, model="leg",
                            assignment=a)
    assert sim.feasible, sim.problems
