"""formulations.plan_bound: a lower bound on every plan, whatever its locations."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from formulations.plan_bound import _gtsp, cycle_bound, disk_matrix, gtsp_bound, lower_bound
from tourplan.deadline import Deadline
from tourplan.geometry import distance_matrix


def brute_optimum(inst, cells: int = 64) -> float:
    """The shortest closed tour from s through one candidate location per POI (the centre
    and ``cells`` points of its circle), solved exactly: with no energy limit that tour is a
    plan, so the whole problem's optimum is at most this (and within ~r (pi / cells)^2 of it
    per POI)."""
    P, r, s = inst.pois, inst.radius, inst.start
    a = 2 * np.pi * np.arange(cells) / cells
    ring = np.vstack([[0.0, 0.0], r * np.c_[np.cos(a), np.sin(a)]])
    pts = (P[:, None, :] + ring[None]).reshape(-1, 2)
    cl = np.repeat(np.arange(len(P)), len(ring)).astype(np.int64)
    return float(_gtsp(np.hypot(*(pts - s).T), distance_matrix(pts), cl, len(P)))


def test_three_disks_in_a_row():
    s, C = (0, 0), np.array([[3.0, 0], [6, 0], [9, 0]])
    assert cycle_bound(disk_matrix(s, C, 1.0), Deadline.of(None))[0] == pytest.approx(12)
    g = gtsp_bound(s, C, 1.0)  # the boundaries see the middle disk crossed
    assert 15 < g <= 16
    inst = tp.Instance(pois=C, radius=1.0, budget=100.0, start=s)
    assert lower_bound(inst).value == pytest.approx(16)  # out to the farthest disk, back
    assert brute_optimum(inst) == pytest.approx(16, 1e-9)
    bent = tp.Instance(pois=[[3.0, 0], [6, 3], [9, 0]], radius=1.0, budget=100.0, start=s)
    b = lower_bound(bent).value
    assert b > 2 * (9 - 1) and b <= brute_optimum(bent) * (1 + 1e-9)


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 5), st.floats(0.3, 3.0), st.integers(0, 2**32 - 1))
def test_bound_below_the_brute_force_optimum(n, r, seed):
    rng = np.random.default_rng(seed)
    inst = tp.Instance(pois=rng.uniform(0, 12, (n, 2)), radius=r, budget=1e3,
                       start=rng.uniform(0, 12, 2))
    b = lower_bound(inst, "leg", seed=seed)
    opt = brute_optimum(inst)
    assert b.value <= opt * (1 + 1e-9)


@pytest.mark.parametrize("seed", range(2))
def test_bound_below_every_heuristic_plan(seed):
    inst = tp.Instance.paper(n=40, budget_pct=10, stations_pct=7, seed=seed)
    b = lower_bound(inst, time_limit=5)
    assert b.method == "plan-bound" and b.value > 0
    at = inst.replace(budget=1.2 * tp.min_budget(inst, model="battery", locations="free"))
    lengths = []
    for i, opts in ((inst, dict(tour="christofides", energy="leg")),
                    (inst, dict(tour="local-search", energy="leg", relocate=True)),
                    (at, dict(tour="local-search", energy="battery-search")),
                    (at, dict(tour="local-search", energy="battery-search", relocate=True))):
        try:
            lengths.append((i, tp.plan(i, cover="fastcover+", **opts).length))
        except tp.InfeasibleError:
            continue
    assert lengths
    for i, length in lengths:
        assert lower_bound(i, time_limit=5) <= length


def test_time_limit_keeps_a_valid_bound():
    inst = tp.Instance.paper(n=60, seed=1)
    b = lower_bound(inst, time_limit=Deadline.after_checks(1))
    assert b.status is tp.Status.TIME_LIMIT and b.value >= 0
    assert b <= lower_bound(inst).value + 1e-9


def test_check_bounds_has_the_whole_plan_row():
    from tourplan.bounds import REFUTED, VERIFIED, check_bounds

    inst = tp.Instance.paper(n=30, seed=2)
    p = tp.plan(inst, cover="fastcover+", tour="christofides", energy="leg")
    row = [c for c in check_bounds(p, time_limit=5, whole_plan=True) if c.stage == "plan"]
    assert len(row) == 1 and row[0].verdict == VERIFIED and row[0].lower <= p.length
    from types import SimpleNamespace

    from tourplan.bounds import _whole_plan

    short = SimpleNamespace(instance=inst, length=0.5 * row[0].lower)  # claims too short
    assert _whole_plan(short, 5).verdict == REFUTED


def test_charging_detours_raise_the_battery_bound():
    """Two disks no flight can meet together: the route charges at s between them."""
    inst = tp.Instance(pois=[[10.0, 0], [10, 6]], radius=1.0, budget=22.0, depot_charges=True)
    two_sorties = 2 * 9 + 2 * (np.hypot(10, 6) - 1)
    assert lower_bound(inst, "battery").value == pytest.approx(two_sorties, 1e-9)
    assert lower_bound(inst, "leg").value < 0.7 * two_sorties  # 9 + 4 + 9.66 for one flight
    from tourplan.energy.budget import sortie_locations

    so = sortie_locations(inst, "battery")  # the best plan: a sortie from s to each
    res = tp.ENERGY_METHODS.call("battery-search", inst, np.vstack([inst.start, so.points]),
                                 so.order)
    assert res.cost == pytest.approx(two_sorties, 1e-9)
