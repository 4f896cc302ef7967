import networkx as nx
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import tourplan as tp
from tourplan.energy.leg import route_legs, route_legs_astar
from tourplan.geometry import distance_matrix


def tour_points(inst, method="christofides"):
    cov = tp.cover(inst.pois, inst.radius)
    pts = np.vstack([inst.start, cov.centres])
    return pts, tp.tour(pts, method=method).order


def networkx_leg(inst, u, v):
    """Shortest u-v path length in G_e, built with networkx (a third, independent check)."""
    xy = np.vstack([u, v, inst.stations])
    D = distance_matrix(xy)
    G = nx.Graph()
    G.add_nodes_from(range(len(xy)))
    i, j = np.nonzero(np.triu(D <= inst.budget, 1))
    G.add_weighted_edges_from(zip(i.tolist(), j.tolist(), D[i, j].tolist(), strict=True))
    try:
        return nx.dijkstra_path_length(G, 0, 1)
    except nx.NetworkXNoPath:
        return np.inf


@pytest.mark.parametrize("budget, stations", [(8, 5), (8, 7), (10, 5), (10, 7)])
def test_fast_and_astar_agree_leg_by_leg_on_paper_instances(budget, stations):
    checked = 0
    for seed in range(80):  # at B = 8 %, C = 5 % only about 1 seed in 20 is routable
        if checked == 2:
            break
        inst = tp.Instance.paper(n=150, budget_pct=budget, stations_pct=stations, seed=seed)
        pts, order = tour_points(inst)
        try:
            fast = route_legs(inst, pts, order)
        except tp.InfeasibleError:
            with pytest.raises(tp.InfeasibleError):
                route_legs_astar(inst, pts, order)
            continue
        ref = route_legs_astar(inst, pts, order)
        np.testing.assert_allclose(fast.legs, ref.legs, rtol=1e-12)
        assert fast.cost == pytest.approx(ref.cost, rel=1e-12)
        long = np.flatnonzero(fast.legs > np.hypot(*(pts[order[:-1]] - pts[order[1:]]).T) + 1e-12)
        for t in long[:5]:
            assert fast.legs[t] == pytest.approx(networkx_leg(inst, pts[order[t]],
                                                              pts[order[t + 1]]), rel=1e-12)
        checked += 1
    assert checked == 2


@st.composite
def small_instances(draw):
    seed = draw(st.integers(0, 10**6))
    rng = np.random.default_rng(seed)
    k = draw(st.integers(0, 25))
    stations = rng.uniform(0, 20, size=(k, 2))
    if k >= 2 and draw(st.booleans()):
        stations[1] = stations[0]  # coincident stations
    pois = rng.uniform(0, 20, size=(draw(st.integers(1, 25)), 2))
    budget = draw(st.floats(2.0, 12.0))
    return tp.Instance(pois=pois, radius=1.0, budget=budget, stations=stations,
                       start=rng.uniform(0, 20, size=2))


@given(small_instances())
def test_fast_astar_and_networkx_agree_on_random_instances(inst):
    pts, order = tour_points(inst, method="nearest-neighbour")
    try:
        fast = route_legs(inst, pts, order)
    except tp.InfeasibleError as err:
        with pytest.raises(tp.InfeasibleError):
            route_legs_astar(inst, pts, order)
        u, v = err.details["leg"]
        assert networkx_leg(inst, pts[u], pts[v]) == np.inf
        return
    ref = route_legs_astar(inst, pts, order)
    np.testing.assert_allclose(fast.legs, ref.legs, rtol=1e-12)
    for t in range(min(len(order) - 1, 6)):
        assert fast.legs[t] == pytest.approx(networkx_leg(inst, pts[order[t]], pts[order[t + 1]]),
                                             rel=1e-12)
    # every segment of the route is <= B, and the route length is the sum of the legs
    assert fast.route.segments().max() <= inst.budget * (1 + 1e-12)
    assert fast.route.length == pytest.approx(fast.cost, rel=1e-12)


def test_infeasible_leg_names_locations_and_distances():
    inst = tp.Instance(pois=[[0.0, 0.0], [20.0, 0.0]], radius=0.5, budget=5.0,
                       stations=[[4.0, 0.0], [16.0, 0.0]], start=(0.0, 0.0))
    with pytest.raises(tp.InfeasibleError) as err:
        tp.plan(inst, preset="paper")
    msg = str(err.value)
    assert "cannot route the leg" in msg and "B = 5" in msg
    assert "no chain of stations" in msg and "(20" in msg
    assert err.value.details["budget"] == 5.0


def test_no_stations_and_short_legs_need_no_charging():
    inst = tp.Instance(pois=[[1.0, 0.0], [3.0, 0.0]], radius=0.5, budget=5.0)
    p = tp.plan(inst, preset="paper")
    assert p.n_charges == 0 and tp.simulate(p, "leg").feasible
    with pytest.raises(tp.InfeasibleError, match="no charging stations"):
        tp.plan(inst.replace(budget=1.0), preset="paper")


def test_unknown_energy_method():
    with pytest.raises(ValueError, match="unknown energy method 'x'; valid: .*battery.*leg") as e:
        tp.plan(tp.Instance.paper(n=10), energy="x", preset="paper")
    assert all(name in str(e.value) for name in tp.ENERGY_METHODS.names())


@pytest.mark.parametrize("method", ["leg", "leg-astar"])
def test_energy_methods_reject_unknown_options(method):
    with pytest.raises(TypeError, match=f"energy method '{method}' takes no option"):
        tp.plan(tp.Instance.paper(n=20, seed=0), energy=method, energy_options={"budget": 3},
                preset="paper")
