
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

import tourplan as tp
from tourplan.geometry import coordinate_scale, coverage_tolerance
from tourplan.models import TimeModel
from tourplan.relocation import place, relocate, serviceability


def coverage_limit(inst, X):
    scale = coordinate_scale(inst.pois, X, inst.stations, inst.start[None, :])
    return inst.radius + coverage_tolerance(inst.radius, scale)


def euclid_tour(inst, X, order):
    pts = np.vstack([inst.start, X])
    return float(np.hypot(*np.diff(pts[order], axis=0).T).sum())


def paper_case(n, budget, stations, seed, tour="local-search"):
    inst = tp.Instance.paper(n=n, budget_pct=budget, stations_pct=stations, seed=seed)
    try:
        p = tp.plan(inst, cover="fastcover+", tour=tour, preset="paper")
    except tp.InfeasibleError:
        return inst, None
    return inst, p


def relocated_plan(p, res):
    """A Plan with the relocated locations and the leg-model route (what the stage will do)."""
    results = {"cover": p.cover, "tour": p.tour, "relocate": res, "energy": res.energy}
    state = tp.State(locations=res.locations, assignment=res.assignment, order=res.order,
                     route=res.energy.route, length=res.energy.cost)
    return tp.Plan(instance=p.instance, state=state, results=results)


cases = st.tuples(st.integers(1, 60), st.sampled_from([8, 10]), st.sampled_from([5, 7]),
                  st.integers(0, 10**6))


@settings(max_examples=12)
@given(cases, st.sampled_from(["leg", "euclidean", "battery"]), st.booleans())
def test_every_poi_stays_within_r_and_the_tour_never_grows(case, model, drop):
    inst, p = paper_case(*case)
    assume(p is not None)
    res = relocate(inst, p.locations, p.cover.assignment, p.order, model=model, drop=drop)
    X = res.locations
    assert len(X) <= len(p.locations) and (drop or len(X) == len(p.locations))
    d = np.hypot(*(X[res.assignment] - inst.pois).T)
    d_in = np.hypot(*(p.locations[p.cover.assignment] - inst.pois).T)
    assert d.max() <= max(inst.radius, d_in.max())  # never beyond r, nor beyond the input
    assert res.order[0] == res.order[-1] == 0
    assert np.array_equal(np.sort(res.order[:-1]), np.arange(len(X) + 1))
    assert res.cost == pytest.approx(euclid_tour(inst, X, res.order) if model != "leg"
                                     else res.energy.cost)
    if model == "euclidean":
        assert res.cost <= euclid_tour(inst, p.locations, p.order) * (1 + 1e-12)
    if model == "leg":
        assert res.cost <= p.length * (1 + 1e-12)
        assert res.input_cost == pytest.approx(p.length)


@settings(max_examples=10)
@given(cases)
def test_relocated_leg_plans_pass_the_simulator(case):
    inst, p = paper_case(*case, tour="christofides")
    assume(p is not None)
    res = relocate(inst, p.locations, p.cover.assignment, p.order, model="leg", max_iter=3)
    q = relocated_plan(p, res)
    sim = tp.simulate(q, "leg")
    assert sim.feasible, sim.problems
    assert sim.length <= p.length * (1 + 1e-12)


def test_paper_instance_gets_shorter_and_passes_the_simulator():
    inst, p = paper_case(200, 10, 7, 0)
    res = relocate(p.instance, p)  # a Plan is accepted in place of the three arrays
    assert res.cost < 0.9 * p.length  # grid centres leave much to gain
    assert res.status is tp.Status.FEASIBLE and res.method == "socp"
    assert tp.simulate(relocated_plan(p, res), "leg").feasible


def test_ilp_centres_on_disk_boundaries_stay_covered_for_the_simulator():
    # ILP centres have POIs exactly at distance r; relocation must not creep past the
    # simulator's tolerance (seed 6 once ended 1.0000000010 r away, rejected; since issue 19's
    # local search its tour has a leg the per-leg model cannot route, so seed 9: also 1 - 1e-7;
    # the depth-24 or-3opt move gave seed 9 such a leg too, so seed 11: 1 - 9e-8)
    inst = tp.Instance.paper(n=200, budget_pct=8, stations_pct=5, seed=11)
    p = tp.plan(inst, cover="ilp", tour="local-search", preset="paper")
    res = relocate(inst, p)
    d = np.hypot(*(res.locations[res.assignment] - inst.pois).T)
    assert d.max() <= inst.radius
    sim = tp.simulate(relocated_plan(p, res), "leg")
    assert sim.feasible, sim.problems


def test_deterministic_for_a_seed():
    inst, p = paper_case(80, 10, 7, 3)
    assert p is not None
    runs = [relocate(inst, p, model=model, seed=4) for model in ("leg", "leg", "battery",
                                                                  "battery")]
    for a, b in (runs[:2], runs[2:]):
        assert np.array_equal(a.locations, b.locations)
        assert np.array_equal(a.order, b.order) and np.array_equal(a.assignment, b.assignment)
        assert a.cost == b.cost


def tiny_instance(seed):
    """Three groups of POIs far apart (regions disjoint, so no two locations meet)."""
    rng = np.random.default_rng(seed)
    centres = np.array([[6.0, 1.0], [2.0, 7.0], [-5.0, 4.0]]) + rng.uniform(-1, 1, (3, 2))
    pois, assign = [], []
    for i, c in enumerate(centres):
        k = int(rng.integers(1, 4))
        pois.append(c + rng.uniform(-0.6, 0.6, (k, 2)))
        assign += [i] * k
    pois = np.vstack(pois)
    inst = tp.Instance(pois=pois, radius=1.0, budget=100.0)
    # start from the POI centroids, which are inside every region
    X = np.array([pois[np.array(assign) == i].mean(axis=0) for i in range(3)])
    return inst, X, np.array(assign)


def scipy_placement(inst, X0, assign, order):
    """The same problem in smooth epigraph form, x and t with t_k^2 >= |segment_k|^2, by SLSQP."""
    m = len(X0)
    legs = list(zip(order[:-1], order[1:], strict=True))

    def unpack(z):
        return np.vstack([inst.start, z[:2 * m].reshape(m, 2)]), z[2 * m:]

    def seg_cons(z):
        pts, t = unpack(z)
        return np.array([t[k] ** 2 - np.sum((pts[a] - pts[b]) ** 2)
                         for k, (a, b) in enumerate(legs)])

    def cover_cons(z):
        pts, _ = unpack(z)
        return inst.radius ** 2 - np.sum((pts[assign + 1] - inst.pois) ** 2, axis=1)

    pts0 = np.vstack([inst.start, X0])
    t0 = np.array([np.hypot(*(pts0[a] - pts0[b])) for a, b in legs]) + 0.1
    z0 = np.concatenate([X0.ravel(), t0])
    bounds = [(None, None)] * (2 * m) + [(0, None)] * len(legs)
    out = minimize(lambda z: z[2 * m:].sum(), z0, method="SLSQP", bounds=bounds,
                   constraints=[{"type": "ineq", "fun": seg_cons},
                                {"type": "ineq", "fun": cover_cons}],
                   options={"ftol": 1e-12, "maxiter": 500})
    assert out.success, out.message
    return out.fun


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("order", [[0, 1, 2, 3, 0], [0, 2, 1, 3, 0]])
def test_socp_optimum_matches_scipy(seed, order):
    inst, X0, assign = tiny_instance(seed)
    order = np.array(order)
    X, length = place(inst, X0, assign, order)
    assert length == pytest.approx(scipy_placement(inst, X0, assign, order), rel=1e-6)
    assert length < euclid_tour(inst, X0, order)


def test_placement_on_a_line_by_hand():
    # s = (0, 0); one POI at (5, 0) with r = 1: the best location is (4, 0), tour 8
    inst = tp.Instance(pois=[[5.0, 0.0]], radius=1.0, budget=100.0)
    X, length = place(inst, [[5.0, 0.0]], [0], [0, 1, 0])
    assert length == pytest.approx(8.0, rel=1e-6)
    np.testing.assert_allclose(X, [[4.0, 0.0]], atol=1e-6)
    assert np.hypot(*(X[0] - inst.pois[0])) <= coverage_limit(inst, X)


def test_leg_model_keeps_detours_within_budget():
    # s=(0,0), station (5,0), POI (10,0), B = 6: s -> c -> v -> c -> s; v may move to (9, 0)
    inst = tp.Instance(pois=[[10.0, 0.0]], radius=1.0, budget=6.0, stations=[[5.0, 0.0]])
    res = relocate(inst, [[10.0, 0.0]], [0], [0, 1, 0], model="leg")
    assert res.input_cost == pytest.approx(20.0)
    assert res.cost == pytest.approx(18.0, rel=1e-6)
    assert res.energy.route.segments().max() <= inst.budget


def test_battery_pulls_locations_within_reach_and_reports_the_rest():
    # anchors: station (0, 0) and s = (-30, 0); usable B / 2 = 2.5
    pois = [[3.0, 0.0], [12.0, 0.0]]
    inst = tp.Instance(pois=pois, radius=1.0, budget=5.0, stations=[[0.0, 0.0]],
                       start=(-30.0, 0.0))
    dist0, _ = serviceability(inst, pois)
    assert (dist0 > 2.5).all()  # both unservable at the POIs themselves
    res = relocate(inst, pois, [0, 1], [0, 1, 2, 0], model="battery", drop=False)
    dist, _ = serviceability(inst, res.locations)
    assert dist[0] <= 2.5 and res.pulled == 1
    assert res.status is tp.Status.INFEASIBLE
    [bad] = res.unservable
    assert bad["index"] == 1
    assert bad["round_trip"] == pytest.approx(22.0, rel=1e-6)  # (11, 0) is the best spot
    assert bad["excess"] == pytest.approx(17.0, rel=1e-6)
    d = np.hypot(*(res.locations[res.assignment] - inst.pois).T)
    assert d.max() <= coverage_limit(inst, res.locations)


@settings(max_examples=8)
@given(cases)
def test_battery_serviceability_never_gets_worse(case):
    inst, p = paper_case(*case)
    assume(p is not None)
    before, _ = serviceability(inst, p.locations)
    res = relocate(inst, p, model="battery", drop=False)
    after, _ = serviceability(inst, res.locations)
    half = inst.usable_budget / 2
    assert (after <= np.maximum(before, half) * (1 + 1e-9)).all()
    assert len(res.unservable) == int((after > half).sum())
    assert len(res.unservable) <= int((before > half).sum())
    assert (res.status is tp.Status.INFEASIBLE) == bool(res.unservable)
    if not (before > half).any():
        assert res.cost <= euclid_tour(inst, p.locations, p.order) * (1 + 1e-12)


def test_redundant_location_is_dropped():
    # location 1 serves a POI that location 0 also covers: it goes, its POI moves to 0
    inst = tp.Instance(pois=[[0.0, 5.0], [0.0, 5.5], [6.0, 0.0]], radius=1.0, budget=100.0)
    X = [[0.0, 5.0], [0.0, 5.5], [6.0, 0.0]]
    res = relocate(inst, X, [0, 1, 2], [0, 1, 2, 3, 0], model="euclidean")
    assert res.dropped == 1 and len(res.locations) == 2
    d = np.hypot(*(res.locations[res.assignment] - inst.pois).T)
    assert d.max() <= coverage_limit(inst, res.locations)
    assert res.cost <= euclid_tour(inst, np.array(X), np.array([0, 1, 2, 3, 0]))
    kept = relocate(inst, X, [0, 1, 2], [0, 1, 2, 3, 0], model="euclidean", drop=False)
    assert kept.dropped == 0 and len(kept.locations) == 3 and res.cost < kept.cost


def test_errors_name_the_field():
    inst = tp.Instance(pois=[[0.0, 0.0], [3.0, 0.0]], radius=1.0, budget=10.0)
    X, a, o = [[0.0, 0.0], [3.0, 0.0]], [0, 1], [0, 1, 2, 0]
    with pytest.raises(ValueError, match="unknown relocation model 'x'"):
        relocate(inst, X, a, o, model="x")
    with pytest.raises(ValueError, match=r"assignment\[1\] = 5"):
        relocate(inst, X, [0, 5], o)
    with pytest.raises(ValueError, match="order must be a closed tour over 0..2"):
        relocate(inst, X, a, [0, 1, 1, 0])
    with pytest.raises(ValueError, match="POI 1 .* from its location 1"):
        relocate(inst, [[0.0, 0.0], [4.5, 0.0]], a, o)
    with pytest.raises(ValueError, match="max_iter must be an integer >= 1, got 0"):
        relocate(inst, X, a, o, max_iter=0)
    with pytest.raises(ValueError, match="unknown tour method 'nope'"):
        relocate(inst, X, a, o, tour="nope")


def test_unroutable_leg_input_raises_infeasible():
    inst = tp.Instance(pois=[[20.0, 0.0]], radius=1.0, budget=5.0)
    with pytest.raises(tp.InfeasibleError, match="cannot route the leg"):
        relocate(inst, [[20.0, 0.0]], [0], [0, 1, 0], model="leg")


def test_draw_relocation_regions_contain_the_pois_distance(tmp_path):
    from matplotlib.collections import PatchCollection

    from tourplan import plot
    from tourplan.plot import _region_polygon

    inst, p = paper_case(60, 10, 7, 1)
    assert p is not None
    res = relocate(inst, p, drop=False)
    ax = plot.draw_relocation(None, inst, p.locations, res.locations, res.assignment,
                              order=res.order)
    [regions] = [c for c in ax.collections if isinstance(c, PatchCollection)]
    assert len(regions.get_paths()) == len(res.locations)
    # every vertex of a drawn region is within r of all that location's POIs, and on the
    # boundary of at least one of their disks
    for i, x in enumerate(res.locations[:10]):
        P = inst.pois[res.assignment == i]
        d = np.hypot(*(_region_polygon(x, P, inst.radius)[:, None, :] - P[None]).T)
        assert d.max() <= inst.radius * (1 + 1e-9)
        np.testing.assert_allclose(d.max(axis=0), inst.radius, rtol=1e-9)
    out = plot.save(ax, tmp_path / "relocation.png")
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_relocation_stage_in_the_battery_model_makes_plans_flyable():
    # at B = 20 % this instance has a location no station reaches; relocation pulls it in
    inst = tp.Instance.paper(n=100, budget_pct=20, stations_pct=7, seed=2)
    with pytest.raises(tp.InfeasibleError):
        tp.plan(inst, tour="local-search", energy="battery-search", preset="paper")
    p = tp.plan(inst, tour="local-search", energy="battery-search", relocate=True, preset="paper")
    assert p.relocate is not None and tp.simulate(p, "battery").feasible
    assert tp.simulate(p, "battery", instance=inst).feasible
    # and where a plan exists without relocation, the relocated one is shorter here
    inst = tp.Instance.paper(n=100, budget_pct=20, stations_pct=7, seed=0)
    plain = tp.plan(inst, tour="local-search", energy="battery-search", preset="paper")
    moved = tp.plan(inst, tour="local-search", energy="battery-search", relocate=True,
                    preset="paper")
    assert tp.simulate(moved, "battery").feasible and moved.length < plain.length


def test_a_location_that_serves_no_poi_keeps_its_place():
    """The SOCP has no disk for a location without POIs: moved freely, the relay at (10, -5)
    went to (10, 0), 10 from every POI, a stop the leg model would recharge at for nothing."""
    inst = tp.Instance(pois=np.array([[0.0, 0.0], [20.0, 0.0]]), radius=1.0, budget=12.0,
                       start=np.array([10.0, 0.0]))
    locs = np.array([[0.5, 0.0], [10.0, -5.0], [19.5, 0.0]])
    res = tp.relocate(inst, locs, np.array([0, 2]), np.array([0, 1, 2, 3, 0]), model="leg")
    assert np.array_equal(res.locations[1], locs[1])
    assert np.hypot(*(res.locations[[0, 2]] - inst.pois).T).max() <= 1.0


def test_the_time_model_relocates_in_metres_of_flight():
    """In the time model B is an energy: with 2 energy units per metre, B = 10 flies as far as
    the battery model's B = 5, so both relocate the same (B used as a distance pulled
    nothing: both POIs looked servable within a reach of 5 instead of 2.5)."""
    pois = [[3.0, 0.0], [12.0, 0.0]]
    kw = dict(pois=pois, radius=1.0, stations=[[0.0, 0.0]], start=(-30.0, 0.0))
    battery = relocate(tp.Instance(budget=5.0, **kw), pois, [0, 1], [0, 1, 2, 0],
                       model="battery", drop=False)
    timed = relocate(tp.Instance(budget=10.0, **kw), pois, [0, 1], [0, 1, 2, 0],
                     model=TimeModel(energy_per_metre=2.0), drop=False)
    assert battery.pulled == 1
    assert timed.pulled == battery.pulled
    np.testing.assert_allclose(timed.locations, battery.locations, atol=1e-9)
    assert [d["index"] for d in timed.unservable] == [d["index"] for d in battery.unservable]
