"""The close-enough search's restarts (tourplan.relocation.close_enough, issue 18 item 6)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan.relocation import close_enough as ce
from tourplan.relocation.close_enough import solve_cetsp


def _field(seed, n=40, r=1.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 20, (n, 2)), r, np.array([10.0, 10.0])


def _meets_every_disk(points, pois, r, start):
    pts = np.vstack([start, points, start])
    A, AB = pts[:-1], np.diff(pts, axis=0)
    L2 = np.maximum((AB ** 2).sum(1), 1e-300)
    for p in pois:
        t = np.clip(np.einsum("ij,ij->i", p - A, AB) / L2, 0, 1)
        if np.hypot(*(A + t[:, None] * AB - p).T).min() > r:
            return False
    return True


@pytest.fixture
def runs(monkeypatch):
    """Every search of one solve_cetsp call: (its start's length, its best, perturbations)."""
    out = []
    ils = ce._ils

    def spy(cur, *args, **kwargs):
        res = ils(cur, *args, **kwargs)
        best, used = res if isinstance(res, tuple) else (res, 0)
        out.append((cur.length, best.length, used))
        return res

    monkeypatch.setattr(ce, "_ils", spy)
    monkeypatch.setattr(ce, "STALL", 15, raising=False)
    return out


def test_a_stalled_search_restarts_from_a_ruined_best_and_keeps_the_best(runs):
    # before: one search spent every perturbation in the same local optimum (no restarts
    # without a clock; under one, the best of two starts was continued and never gained)
    C, r, s = _field(0)
    tour = solve_cetsp(C, r, s, seed=0, iterations=300)
    assert len(runs) > 2  # it restarted
    assert sum(u for *_, u in runs) <= 300  # the perturbations are shared, not per search
    best = min(b for _, b, _ in runs)
    assert tour.length <= best + 1e-9  # the best search's tour (polished), never a later one
    # a restart starts from the best so far, ruined: not from a fresh tour of the centres
    assert all(start >= b0 - 1e-9 for (start, _, _), b0 in
               zip(runs[1:], np.minimum.accumulate([b for _, b, _ in runs])[:-1], strict=True))
    assert _meets_every_disk(tour.points, C, r, s)


def test_restarts_one_is_a_single_search(runs):
    C, r, s = _field(1)
    solve_cetsp(C, r, s, seed=0, iterations=100, restarts=1)
    assert len(runs) == 1


def test_the_search_with_restarts_is_deterministic_for_a_seed():
    C, r, s = _field(2)
    a = solve_cetsp(C, r, s, seed=3, iterations=250)
    b = solve_cetsp(C, r, s, seed=3, iterations=250)
    assert np.array_equal(a.sequence, b.sequence) and np.array_equal(a.points, b.points)
    assert a.length == b.length


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(3, 30), r=st.floats(0.3, 3.0))
def test_restarted_tours_meet_every_disk(seed, n, r):
    C, _, s = _field(seed, n, r)
    old = ce.STALL
    try:
        ce.STALL = 5
        tour = solve_cetsp(C, r, s, seed=seed, iterations=40)
    finally:
        ce.STALL = old
    assert _meets_every_disk(tour.points, C, r, s)


@pytest.mark.parametrize("seed", [0])
def test_relocated_plans_serve_every_poi_and_are_never_longer(seed):
    inst = tp.Instance.paper(60, 10, 7, seed)
    try:
        plain = tp.plan(inst, preset="paper", cover="ilp", tour="local-search")
    except tp.InfeasibleError:
        pytest.skip("the instance does not route in the leg model")
    moved = tp.plan(inst, preset="paper", cover="ilp", tour="local-search", relocate="cetsp",
                    relocate_options={"iterations": 200}, seed=0)
    assert tp.simulate(moved, "leg").feasible  # every POI within r of a stop, legs <= B
    assert moved.length <= plain.length * (1 + 1e-9)


def test_detours_on_the_chosen_tour_are_shortened_by_relocating_its_locations():
    # before: the leg model's detours to stations on the close-enough tour were kept as
    # routed, though moving the tour's own locations (the SOCP relocation: detour stations
    # fixed, every segment capped at B) routes it shorter
    from tourplan.relocation import socp

    inst = tp.Instance.paper(40, 10, 7, 4)  # its close-enough tour needs long detours
    p = tp.plan(inst, preset="paper", cover="ilp", tour="local-search")
    res = ce.cetsp(inst, p.locations, p.cover.assignment, p.order, model="leg", seed=0,
                   iterations=100, fallback=False)
    again = socp(inst, res.locations, res.assignment, res.order, model="leg", seed=0)
    assert res.cost <= again.cost * (1 + 1e-3)
    assert tp.simulate(tp.plan(inst, preset="paper", cover="ilp", tour="local-search",
                               relocate="cetsp", relocate_options={"iterations": 100},
                               seed=0), "leg").feasible
