"""The close-enough TSP heuristic (relocate="cetsp") and the branch and bound (issue 21, 3-4)."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from formulations import cetsp_bnb
from tourplan.deadline import Deadline
from tourplan.relocation import RELOCATE_METHODS
from tourplan.relocation.close_enough import (
    CetspTour,
    bcd,
    best_point,
    locations_of,
    sequence_length,
    solve_cetsp,
)

DATA = Path(__file__).parent / "data" / "cetsp"


def _random(n, seed, per_poi=True):
    rng = np.random.default_rng(seed)
    C = rng.uniform(0, 10, (n, 2))
    r = rng.uniform(0.3, 1.2, n) if per_poi else 0.8
    return C, r, np.array([5.0, 5.0])


def _meets(C, r, start, pts):
    """Every disk within r of the closed polyline start, pts, start (tolerance 1e-7)."""
    P = np.vstack([start, pts, start])
    a, ab = P[:-1], np.diff(P, axis=0)
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    R = np.broadcast_to(r, (len(C),))
    for d in range(len(C)):
        t = np.clip(np.einsum("ij,ij->i", C[d] - a, ab) / L2, 0, 1)
        if np.hypot(*(a + t[:, None] * ab - C[d]).T).min() > R[d] + 1e-7:
            return False
    return True


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=6, max_size=6), st.floats(0.1, 5))
def test_best_point_is_the_least_sum_over_the_disk(xs, r):
    a, b, c = np.array(xs[:2]), np.array(xs[2:4]), np.array(xs[4:])
    q, val = best_point(a, b, c, r)
    assert np.hypot(*(q - c)) <= r * (1 + 1e-12) + 1e-12
    assert val == pytest.approx(np.hypot(*(q - a)) + np.hypot(*(b - q)), abs=1e-9)
    # no point of the disk (a fine polar grid, boundary included) does better
    th = np.linspace(0, 2 * np.pi, 721)
    rho = np.linspace(0, r, 41)
    g = c + (rho[:, None, None] * np.stack([np.cos(th), np.sin(th)], -1)[None]).reshape(-1, 2)
    sampled = (np.hypot(*(g - a).T) + np.hypot(*(g - b).T)).min()
    assert val <= sampled + 1e-9


@pytest.mark.parametrize("n, seed, per_poi", [(6, 1, True), (6, 2, False), (5, 3, True)])
def test_branch_and_bound_equals_brute_force_and_the_heuristic_is_close(n, seed, per_poi):
    C, r, s = _random(n, seed, per_poi)
    opt = cetsp_bnb.solve(C, r, s)  # no wall limit: a proof on <= 6 POIs, bounded
    assert opt.status == tp.Status.OPTIMAL
    brute = cetsp_bnb.brute_force(C, r, s)
    assert opt.length == pytest.approx(brute, rel=1e-6)
    assert opt.bound <= opt.length and opt.bound >= brute * (1 - 1e-5)
    assert _meets(C, r, s, opt.points)
    heur = solve_cetsp(C, r, s, seed=0, iterations=50)
    assert _meets(C, r, s, heur.points)
    assert heur.length >= brute * (1 - 1e-7)
    assert heur.length <= 1.01 * brute


def test_branch_and_bound_stopped_early_keeps_a_bound_below_the_optimum():
    C, r, s = _random(12, 7)
    full = cetsp_bnb.solve(C, r, s)  # no wall limit: the proof is asserted
    assert full.status == tp.Status.OPTIMAL
    for k in (0, 2, 5):
        part = cetsp_bnb.solve(C, r, s, time_limit=Deadline.after_checks(k))
        assert part.bound <= full.length * (1 + 1e-7)
        assert part.length >= full.length * (1 - 1e-7)
        assert part.bound <= part.length
    # every partial sequence's SOCP is a lower bound of the whole problem
    for seq in ([0], [3, 1], [0, 5, 9], list(full.sequence[:4])):
        lb, length, _ = cetsp_bnb.sequence_socp(C, r, s, seq)
        assert lb <= full.length * (1 + 1e-7) and lb <= length * (1 + 1e-7)


def test_whole_plan_is_never_shorter_than_the_proven_optimum():
    C, r, s = _random(9, 11, per_poi=False)
    inst = tp.Instance(pois=C, radius=float(r), budget=1e6, start=s)
    opt = cetsp_bnb.solve(C, r, s)  # no wall limit: the optimum is compared below
    p = tp.plan(inst, cover="fastcover+", tour="greedy", energy="leg", relocate="cetsp",
                relocate_options={"iterations": 30}, seed=0)
    assert tp.simulate(p).feasible
    d = np.hypot(*(p.locations[p.cover.assignment if p.relocate is None else
                               p.relocate.assignment] - C).T)
    assert (d <= r * (1 + 1e-9)).all()
    assert p.length >= opt.bound * (1 - 1e-9)
    assert p.length <= 1.01 * opt.length
    assert p.relocate.method == "cetsp"


def test_kroD100_at_overlap_30_reaches_the_proven_optimum():
    inst = tp.Instance.from_cetsp(DATA / "kroD100.txt", 1.5)
    p = tp.plan(inst, cover="fastcover+", tour="greedy", energy="leg", relocate="cetsp",
                relocate_options={"iterations": 20}, seed=0)
    assert tp.simulate(p).feasible
    # proven optimum 58.54 (Coutinho et al. 2016; BEST_KNOWN.json)
    assert 58.54 * (1 - 1e-4) <= p.length <= 58.54 * 1.0005


def test_expired_deadline_still_gives_a_tour_meeting_every_disk():
    C, r, s = _random(30, 5)
    t = solve_cetsp(C, r, s, seed=0, time_limit=Deadline.after_checks(0))
    assert _meets(C, r, s, t.points)
    assert t.length == pytest.approx(sequence_length(t.points, s))


def test_bcd_reaches_the_socp_optimum_of_a_fixed_sequence():
    C, r, s = _random(8, 4)
    seq = [0, 2, 4, 6, 1, 3, 5, 7]
    _, socp_len, _ = cetsp_bnb.sequence_socp(C, r, s, seq)
    _, length = bcd(C, r, s, seq)
    # an upper bound of the SOCP optimum (it can stall where consecutive turn points meet)
    assert socp_len * (1 - 1e-9) <= length <= socp_len * 1.02


def test_locations_serve_passive_disks_on_the_segments():
    # three POIs on a line: the tour turns at the far one and passes through the others
    pois = np.array([[2.0, 0.0], [4.0, 0.1], [10.0, 0.0]])
    inst = tp.Instance(pois=pois, radius=0.5, budget=1e6, start=np.array([0.0, 0.0]))
    tour = CetspTour([2], np.array([[9.5, 0.0]]), 19.0)
    X, a, o = locations_of(inst, tour)
    assert o[0] == 0 and o[-1] == 0 and sorted(o[1:-1]) == list(range(1, len(X) + 1))
    assert (np.hypot(*(X[a] - pois).T) <= 0.5).all()
    pts = np.vstack([inst.start, X])[o]
    assert np.hypot(*np.diff(pts, axis=0).T).sum() == pytest.approx(19.0)


@pytest.mark.parametrize("k", [0, 1, 3, 12])
def test_the_method_stopped_at_any_check_returns_a_plan_serving_every_poi(k):
    # a deadline that passes while the search splits its time (a child of 0 s was an error)
    C, r, s = _random(25, 8)
    inst = tp.Instance(pois=C, radius=0.8, budget=1e6, start=s)
    cov = tp.plan(inst, cover="fastcover+", tour="greedy", energy="leg", preset="paper")
    d = Deadline.after_checks(k)
    res = RELOCATE_METHODS.call("cetsp", inst, cov.locations, cov.cover.assignment, cov.order,
                                time_limit=d)
    assert (np.hypot(*(res.locations[res.assignment] - C).T) <= 0.8 * (1 + 1e-9)).all()
    assert res.status in (tp.Status.TIME_LIMIT, tp.Status.FEASIBLE)


def test_the_whole_plan_bound_uses_the_branch_and_bound_on_small_instances():
    from tourplan.bounds import whole_plan_bound

    rng = np.random.default_rng(3)
    P = rng.uniform(0, 10, (6, 2))
    inst = tp.Instance(pois=P, radius=0.8, budget=1e4)
    value, name = whole_plan_bound(inst, "leg", None)
    optimum = cetsp_bnb.brute_force(P, 0.8, inst.start)
    assert name == "close-enough TSP branch and bound"
    # the CETSP optimum bounds every plan; without an energy limit it is the plan optimum
    assert optimum * (1 - 2e-6) <= value <= optimum
    assert value <= tp.plan(inst, energy="leg").length
    # with stations and a binding budget it still bounds the plans
    tight = inst.replace(budget=9.0, stations=rng.uniform(0, 10, (4, 2)))
    v2, _ = whole_plan_bound(tight, "battery", None)
    assert v2 <= tp.plan(tight, energy="battery-search", relocate=False).length
