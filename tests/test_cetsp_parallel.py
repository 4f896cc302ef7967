"""Independent searches of the close-enough TSP heuristic: workers (threads) and chains."""

import numpy as np
import pytest

import tourplan as tp
from tourplan import cores
from tourplan.deadline import Deadline
from tourplan.relocation import close_enough as ce
from tourplan.relocation.close_enough import WORKER_SEED_STRIDE, solve_cetsp


def _random(n, seed, box=20.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, box, (n, 2)), 1.0, np.zeros(2)


def _meets(C, r, s, Q):
    pts = np.vstack([s, Q, s])
    a, b = pts[:-1], pts[1:]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    for c in C:
        t = np.clip(np.einsum("ij,ij->i", c - a, ab) / L2, 0, 1)
        if np.hypot(*(a + t[:, None] * ab - c).T).min() > r:
            return False
    return True


@pytest.mark.parametrize("seed", [0, 5])
def test_two_workers_give_the_shorter_of_the_two_seeds_searches(seed):
    # worker w runs the single search on seed + w * WORKER_SEED_STRIDE (no clock: exact)
    C, r, s = _random(40, seed)
    kw = dict(iterations=60, polish=False, chains=1)
    both = solve_cetsp(C, r, s, seed=seed, workers=2, **kw)
    one = [solve_cetsp(C, r, s, seed=seed + w * WORKER_SEED_STRIDE, workers=1, **kw)
           for w in range(2)]
    assert both.length == min(t.length for t in one)
    assert _meets(C, r, s, both.points)
    again = solve_cetsp(C, r, s, seed=seed, workers=2, **kw)
    assert np.array_equal(again.sequence, both.sequence) and again.length == both.length


def test_chains_split_the_perturbations_and_keep_the_shortest():
    C, r, s = _random(40, 2)
    both = solve_cetsp(C, r, s, seed=3, workers=1, chains=2, iterations=80, polish=False)
    one = [solve_cetsp(C, r, s, seed=3 + j * WORKER_SEED_STRIDE, workers=1, chains=1,
                       iterations=40, polish=False) for j in range(2)]
    assert both.length == min(t.length for t in one)


def test_defaults_run_parallel_only_under_a_finite_time_limit(monkeypatch):
    monkeypatch.setattr(cores.os, "sched_getaffinity", lambda _: {0, 1, 2, 3}, raising=False)
    assert ce._workers(None, Deadline(3.0), 200) == ce.WORKERS
    assert ce._workers(None, Deadline(None), 200) == 1  # deterministic without a limit
    assert ce._workers(None, Deadline(3.0), ce.PARALLEL_MIN_N - 1) == 1
    assert ce._chains(None) == ce.CHAINS
    monkeypatch.setattr(cores.os, "sched_getaffinity", lambda _: {0}, raising=False)
    assert ce._workers(None, Deadline(3.0), 200) == 1  # one core: one search at a time


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_bad_workers_and_chains_name_the_option(bad):
    C, r, s = _random(5, 0)
    with pytest.raises(ValueError, match="workers"):
        solve_cetsp(C, r, s, workers=bad, iterations=2)
    with pytest.raises(ValueError, match="chains"):
        solve_cetsp(C, r, s, chains=bad, iterations=2)


@pytest.mark.parametrize("k", [0, 2, 7, 40])
def test_parallel_searches_stopped_at_any_check_give_a_flyable_plan(k):
    # both workers share one deadline; whichever check ends it, every disk is met
    C, r, s = _random(40, 9)
    inst = tp.Instance(pois=C, radius=r, budget=1e6, start=s)
    cov = tp.plan(inst, cover="fastcover+", tour="greedy", energy="leg", preset="paper")
    res = tp.relocation.RELOCATE_METHODS.call(
        "cetsp", inst, cov.locations, cov.cover.assignment, cov.order, workers=2, chains=2,
        time_limit=Deadline.after_checks(k))
    assert (np.hypot(*(res.locations[res.assignment] - C).T) <= r * (1 + 1e-9)).all()
