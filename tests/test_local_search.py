"""2-opt, Or-opt, local search and OR-Tools tour methods."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tourplan.deadline import Deadline
from tourplan.results import Status
from tourplan.tour import TOUR_METHODS, distances, tour, tour_length
from tourplan.tour.base import check_tour
from tourplan.tour.local_search import greedy_cycle, improve, neighbour_lists
from tourplan.tsplib import read_tsplib

DATA = Path(__file__).parent / "data" / "tsplib"
OPTIMA = json.loads((DATA / "OPTIMA.json").read_text())
HEURISTICS = ["2-opt", "or-opt", "local-search", "greedy", "nearest-neighbour", "christofides"]


def random_points(m, seed):
    return np.random.default_rng(seed).uniform(0, 10, size=(m, 2))


def two_opt_gain(D, order):
    """Largest gain of any 2-opt move on the closed ``order`` (brute force)."""
    t = order[:-1]
    m = len(t)
    best = 0.0
    for i in range(m - 1):
        a, b = t[i], t[i + 1]
        for j in range(i + 2, m if i > 0 else m - 1):
            c, d = t[j], t[(j + 1) % m]
            best = max(best, D[a, b] + D[c, d] - D[a, c] - D[b, d])
    return best


def or_opt_gain(D, order):
    """Largest gain of moving a segment of 1-3 locations elsewhere, either orientation.

    Restricted, as the neighbour-list search is, to moves where one of the two
    new edges at the segment is shorter than what removing the segment saves.
    """
    t = list(order[:-1])
    m = len(t)
    best = 0.0
    for k in (1, 2, 3):
        if k + 3 > m:
            break
        for i in range(m):
            seg = [t[(i + s) % m] for s in range(k)]
            rest = [t[(i + k + s) % m] for s in range(m - k)]  # rest[0] = n, rest[-1] = p
            p, n = rest[-1], rest[0]
            removed = D[p, seg[0]] + D[seg[-1], n] - D[p, n]
            for j in range(m - k - 1):
                u, w = rest[j], rest[j + 1]
                for s in (seg, seg[::-1]):
                    if min(D[u, s[0]], D[s[-1], w]) >= removed:
                        continue
                    added = D[u, s[0]] + D[s[-1], w] - D[u, w]
                    best = max(best, removed - added)
    return best


@pytest.mark.parametrize("method", HEURISTICS)
@pytest.mark.parametrize("name", ["eil51", "kroA100"])
def test_heuristics_return_hamiltonian_cycles_on_tsplib(method, name):
    points, _, _ = read_tsplib(DATA / f"{name}.tsp")
    res = tour(points, method, metric="tsplib")
    check_tour(res.order, len(points), method)
    assert res.status is Status.FEASIBLE
    D, _ = distances(points, "tsplib")
    assert res.cost == tour_length(D, res.order) >= OPTIMA[name]


@pytest.mark.parametrize("name", ["eil51", "berlin52", "st70", "eil76", "kroA100"])
def test_local_search_is_near_optimal_on_tsplib(name):
    points, _, _ = read_tsplib(DATA / f"{name}.tsp")
    res = tour(points, "local-search", metric="tsplib")
    assert res.cost <= 1.03 * OPTIMA[name]
    plain = tour(points, "local-search", metric="tsplib", kicks=0)
    assert res.cost <= plain.cost <= 1.10 * OPTIMA[name]


def test_ortools_peer():
    points, _, _ = read_tsplib(DATA / "eil51.tsp")
    descent = tour(points, "ortools", metric="tsplib")
    check_tour(descent.order, len(points))
    gls = tour(points, "ortools", metric="tsplib", time_limit=0.5)
    check_tour(gls.order, len(points))
    assert gls.cost <= descent.cost
    assert 426 <= gls.cost <= 1.05 * 426
    real = tour(random_points(30, 1), "ortools", time_limit=0.2)  # non-integral costs
    check_tour(real.order, 30)
    with pytest.raises(ValueError, match="christofides"):
        tour(points, "ortools", first_solution="nope")


def test_methods_registered():
    for name in ("2-opt", "or-opt", "local-search", "ortools", "exact"):
        assert name in TOUR_METHODS


@settings(max_examples=40, deadline=None)
@given(st.integers(4, 60), st.integers(0, 2**32 - 1),
       st.sampled_from(["2-opt", "or-opt", "local-search"]))
def test_never_longer_than_start(m, seed, method):
    rng = np.random.default_rng(seed)
    pts = random_points(m, seed)
    start = np.append(0, rng.permutation(np.arange(1, m)))
    D, _ = distances(pts)
    res = tour(pts, method, start=start, seed=seed)
    check_tour(res.order, m, method)
    assert res.cost <= tour_length(D, np.append(start, 0)) + 1e-9
    # the default start: with points, "greedy" is greedy_cycle (greedy on candidate edges),
    # which can be longer than the "greedy" method's tour on all m^2 edges (m=57, seed=494)
    gc = greedy_cycle(pts)
    assert tour(pts, method).cost <= tour_length(D, np.append(gc, gc[0])) + 1e-9


@settings(max_examples=25, deadline=None)
@given(st.integers(5, 40), st.integers(0, 2**32 - 1))
def test_full_neighbour_lists_give_local_optima(m, seed):
    pts = random_points(m, seed)
    D, _ = distances(pts)
    start = np.random.default_rng(seed).permutation(m)  # an open order
    two = improve(D, start, moves="2-opt", neighbours=m - 1)
    assert two_opt_gain(D, two) <= 1e-9
    orr = improve(D, start, moves="or-opt", neighbours=m - 1)
    assert or_opt_gain(D, orr) <= 1e-9
    both = improve(D, start, moves="2-opt+or-opt", neighbours=m - 1)
    assert two_opt_gain(D, both) <= 1e-9 and or_opt_gain(D, both) <= 1e-9


def test_duplicates_and_precomputed_matrices():
    pts = np.repeat(random_points(12, 3), 3, axis=0)  # every location three times
    for method in ("2-opt", "or-opt", "local-search"):
        res = tour(pts, method)
        check_tour(res.order, len(pts))
    # a symmetric non-metric matrix
    rng = np.random.default_rng(5)
    W = rng.uniform(1, 100, size=(25, 25))
    W = np.triu(W, 1) + np.triu(W, 1).T
    for method in ("2-opt", "or-opt", "local-search"):
        res = tour(W, method, metric="precomputed")
        check_tour(res.order, 25)
        assert res.cost <= tour(W, "greedy", metric="precomputed").cost + 1e-9


def test_deterministic_and_start_options():
    pts = random_points(80, 7)
    a = tour(pts, "local-search", seed=3)
    b = tour(pts, "local-search", seed=3)
    assert np.array_equal(a.order, b.order)
    for start in ("christofides", "greedy", "nearest-neighbour"):
        res = tour(pts, "2-opt", start=start)
        assert res.cost <= tour(pts, start).cost + 1e-9
    closed = tour(pts, "nearest-neighbour").order
    assert tour(pts, "or-opt", start=closed).cost <= tour(pts, "nearest-neighbour").cost + 1e-9
    with pytest.raises(ValueError, match="permutation"):
        tour(pts, "2-opt", start=[0, 1, 2])
    with pytest.raises(ValueError, match="moves"):
        improve(distances(pts)[0], "greedy", moves="3-opt")


def test_neighbour_lists():
    pts = random_points(30, 2)
    D, _ = distances(pts)
    nb = neighbour_lists(D, 5)
    assert nb.shape == (30, 5)
    for i in range(30):
        assert i not in nb[i]
        ref = np.argsort(np.where(np.arange(30) == i, np.inf, D[i]), kind="stable")[:5]
        assert np.allclose(D[i, nb[i]], D[i, ref])
    assert neighbour_lists(D, 100).shape == (30, 29)


def test_time_limit_cuts_kicks_only():
    pts = random_points(300, 4)
    tour(pts[:20], "local-search", kicks=10)  # compile first: a cold numba cache takes seconds
    deadline = Deadline.after_checks(5)  # expires at its sixth check: no clock involved
    res = tour(pts, "local-search", kicks=10**6, time_limit=deadline)
    check_tour(res.order, 300)
    assert res.status is Status.TIME_LIMIT
    assert deadline.checks <= 5 + 2  # it stopped at the expiry (kicks, not the descent)
    assert res.cost <= tour(pts, "local-search", kicks=0).cost + 1e-9
