"""Issue 19, item 3: battery-search and the battery diagnosis without a k x k station matrix
(forced by the thresholds; the same results as the dense path on small instances)."""

from __future__ import annotations

import numpy as np
import pytest

import tourplan as tp
from tourplan.energy import base, budget
from tourplan.energy import battery as bt
from tourplan.energy import battery_search as bs


def _case(seed: int, n: int = 200, budget_pct: float = 30.0, depot: bool = False):
    inst = tp.Instance.paper(n=n, seed=seed, budget_pct=budget_pct, stations_pct=7)
    if depot:
        inst = inst.replace(depot_charges=True, reserve=0.1)
    cover = tp.cover(inst.pois, inst.radius, method="fastcover+")
    pts = np.vstack([inst.start, cover.centres])
    order = tp.tour(pts, method="nearest-neighbour").order
    return inst, pts, order


def _no_matrix(*args, **kwargs):
    raise AssertionError("a dense station or point matrix was built on the sparse path")


def _force_sparse(monkeypatch) -> None:
    """The sparse path, with every dense station matrix an error."""
    monkeypatch.setattr(base, "DENSE_STATIONS", -1)
    monkeypatch.setattr(bs, "DENSE_POINTS", -1)
    monkeypatch.setattr(bt, "station_graph", _no_matrix)
    monkeypatch.setattr(bt, "distance_matrix", _no_matrix)


@pytest.mark.parametrize("seed, depot", [(0, False), (1, True)])
def test_battery_search_sparse_path_equals_the_dense_path(seed, depot, monkeypatch):
    # 60 POIs among the paper's 175 stations: the stations are what the sparse path is
    # about (at n = 200 each search took about 20 CPU s, the suite's slowest test)
    inst, pts, order = _case(seed, n=60, depot=depot)
    dense = bs.battery_search(inst, pts, order, seed=seed, max_rounds=3)
    _force_sparse(monkeypatch)
    got = bs.battery_search(inst, pts, order, seed=seed, max_rounds=3)
    assert (dense.route.codes == 2).any()  # charging stops taken
    assert got.cost == dense.cost < bt.route_battery(inst, pts, order).cost
    assert np.array_equal(got.order, dense.order)
    assert got.route.to_dict() == dense.route.to_dict()


def test_chain_lengths_beyond_the_ball_are_searched_exactly(monkeypatch):
    """A small ball radius: most pairs come from the A* fallback (and its cache), all equal
    to the all-pairs matrix, inf across components."""
    inst, pts, _ = _case(2, budget_pct=6.0)
    dense = bt.BatteryContext(inst, pts)
    monkeypatch.setattr(base, "DENSE_STATIONS", -1)
    monkeypatch.setattr(bt, "CHAIN_RADIUS", 0.7)
    ctx = bt.BatteryContext(inst, pts)
    ch = ctx.chains()
    K = len(ctx.nodes)
    rows = np.diff(ch[1])
    assert rows.max() < K // 4  # the balls hold a few nodes each
    assert np.isinf(dense.sp).any()  # more than one component
    for _ in range(2):  # the second time from the cache
        got = np.array([[bt.chain_length(ch, a, b) for b in range(K)] for a in range(K)])
        assert np.array_equal(got, dense.sp)
    # below a cap at most the ball's radius, a pair outside the ball is not searched: inf,
    # and its true length is at least the cap
    cap = ch[-1][0]
    capped = np.array([[bt.chain_length(ch, a, b, cap) for b in range(K)] for a in range(K)])
    assert np.array_equal(capped[dense.sp <= cap], dense.sp[dense.sp <= cap])
    assert np.isinf(capped[dense.sp > cap]).all() and (dense.sp > cap).any()


def test_kd_neighbours_equal_the_dense_ones():
    inst, pts, _ = _case(3)
    ctx = bt.BatteryContext(inst, pts)
    dense = bs._neighbours(ctx, bs.DEFAULT_NEIGHBOURS)
    kd = bs._neighbours_kd(ctx, bs.DEFAULT_NEIGHBOURS)
    width = max((dense >= 0).sum(axis=1).max(), (kd >= 0).sum(axis=1).max())
    pad = lambda a: np.pad(a, ((0, 0), (0, width)), constant_values=-1)[:, :width]  # noqa: E731
    assert np.array_equal(pad(dense), pad(kd))


@pytest.mark.parametrize("seed", [4, 5])
def test_windowed_descent_keeps_exact_costs(seed, monkeypatch):
    """Windows of 12 positions on ~100 locations: every move inside one window, the costs
    the search reports are the battery DP's of its orders, and it never gets longer."""
    inst, pts, order = _case(seed, n=150)
    monkeypatch.setattr(bs, "WINDOW", 12)
    ctx = bt.BatteryContext(inst, pts)
    search = bs.BatterySearch(ctx)
    start = search.load(order)
    assert len(order) - 1 > 2 * bs.WINDOW and np.isfinite(start)
    assert search.descend(np.arange(1, len(order) - 1), None)
    assert search.cur[1] > 0  # moves were applied
    assert search.cost < start
    assert search.cost == pytest.approx(ctx.cost(search.tour), rel=1e-12)
    res = bs.battery_search(inst, pts, order, seed=seed, max_rounds=2)
    assert res.cost <= search.cost * (1 + 1e-12)
    assert tp.simulate_route(inst, pts[1:], res.order, res.route, model="battery").feasible


@pytest.mark.parametrize("model, pct", [("battery", 8), ("leg", 2.2)])
def test_diagnose_large_site_path_equals_the_dense_path(model, pct, monkeypatch):
    inst = tp.Instance.paper(n=400, seed=6, budget_pct=pct, stations_pct=3)
    locs = tp.cover(inst.pois, inst.radius, method="fastcover+").centres
    dense = budget.diagnose(inst, locs, model)
    assert dense  # some locations cannot be served
    monkeypatch.setattr(base, "DENSE_STATIONS", -1)
    monkeypatch.setattr(inst.__class__, "travel", _no_matrix)
    assert budget.diagnose(inst, locs, model) == dense


def test_explain_leaves_min_budget_out_on_a_large_site(monkeypatch):
    inst = tp.Instance.paper(n=300, seed=7, budget_pct=8, stations_pct=3)
    locs = tp.cover(inst.pois, inst.radius, method="fastcover+").centres
    bad, need = budget.explain(inst, locs, "battery")
    assert bad and need is not None
    monkeypatch.setattr(base, "DENSE_STATIONS", -1)
    monkeypatch.setattr(budget, "min_budget", _no_matrix)
    assert budget.explain(inst, locs, "battery") == (bad, None)


def test_free_budget_note_on_a_large_site_gives_a_sound_floor(monkeypatch):
    """Not computed beyond the threshold; the floor it gives is below the true B* (free)."""
    inst = tp.Instance.paper(n=60, seed=8, budget_pct=6, stations_pct=2)
    exact = budget.min_budget(inst, "free", "battery")
    monkeypatch.setattr(base, "DENSE_STATIONS", -1)
    monkeypatch.setattr(budget, "min_budget", _no_matrix)
    lower, poi, dist = budget._sortie_lower(inst, "battery")
    assert 0 < lower <= exact * (1 + 1e-12)
    note = budget.free_budget_note(inst.replace(budget=lower / 2), "battery")
    assert "not computed for 60 POIs" in note and f"no plan exists below B = {lower:.6g}" in note
