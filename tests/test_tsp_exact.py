"""Exact TSP and Held-Karp bounds (formulations.tsp) on TSPLIB and random instances."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formulations import tsp
from tourplan.errors import FormatError
from tourplan.results import Status
from tourplan.tour import distances, tour, tour_length
from tourplan.tour.base import check_tour
from tourplan.tsplib import read_tsplib, read_tsplib_tour

DATA = Path(__file__).parent / "data" / "tsplib"
OPTIMA = json.loads((DATA / "OPTIMA.json").read_text())
SOLVED = ["eil51", "berlin52", "st70", "eil76", "kroA100"]


@pytest.fixture(scope="module", params=SOLVED)
def instance(request):
    name = request.param
    points, read_name, meta = read_tsplib(DATA / f"{name}.tsp")
    return name, points, meta


def brute_force(D: np.ndarray) -> float:
    m = len(D)
    best = np.inf
    for perm in itertools.permutations(range(1, m)):
        if perm[0] > perm[-1]:
            continue  # each cycle once per direction
        order = np.array((0, *perm, 0))
        best = min(best, tour_length(D, order))
    return best


def test_read_tsplib(instance):
    name, points, meta = instance
    assert points.shape == (meta["dimension"], 2)
    assert not points.flags.writeable
    assert meta["edge_weight_type"] == "EUC_2D"
    assert meta["metric"] == "tsplib"
    # the TSPLIB distance rule reproduces the published optimum on the optimal tour
    D, _ = distances(points, "tsplib")
    opt_tour = read_tsplib_tour(DATA / f"{name}.opt.tour")
    check_tour(np.append(np.roll(opt_tour[:-1], -int(np.argmin(opt_tour[:-1]))), 0),
               len(points))
    assert tour_length(D, opt_tour) == OPTIMA[name]


def test_read_tsplib_errors(tmp_path):
    bad = tmp_path / "bad.tour"
    bad.write_text("NAME : x\nTYPE : TOUR\n")
    with pytest.raises(FormatError):
        read_tsplib_tour(bad)


def test_exact_proves_tsplib_optimum(instance):
    name, points, _ = instance
    res = tsp.solve(points, metric="tsplib")  # no wall limit (kroA100: 2.4 s under load 10)
    assert res.status is Status.OPTIMAL
    assert res.cost == OPTIMA[name]
    assert res.bound == OPTIMA[name]
    assert res.gap == 0
    assert res.method == "exact"
    check_tour(res.order, len(points))
    D, _ = distances(points, "tsplib")
    assert tour_length(D, res.order) == OPTIMA[name]


def test_held_karp_bounds(instance):
    name, points, _ = instance
    opt = OPTIMA[name]
    hk = tsp.lower_bound(points, metric="tsplib")
    assert hk <= opt
    assert hk >= 0.98 * opt
    one = tsp.lower_bound(points, "one-tree", metric="tsplib")
    assert one <= opt
    assert one <= hk.value + 1e-9  # both are rounded up; the 1-tree bound never beats the LP
    assert one >= 0.97 * opt


def test_exact_on_matrix_and_registry():
    points, _, _ = read_tsplib(DATA / "eil51.tsp")
    D, _ = distances(points, "tsplib")
    by_matrix = tsp.solve(D)  # a square matrix with > 2 columns is read as distances
    assert by_matrix.status is Status.OPTIMAL and by_matrix.cost == 426
    via_registry = tour(points, "exact", metric="tsplib")
    assert via_registry.status is Status.OPTIMAL and via_registry.cost == 426
    assert via_registry.method == "exact"
    assert tsp.lower_bound(D, metric="precomputed") == 423  # 422.5 rounded up


def test_time_limit_returns_tour_and_bound():
    points, _, _ = read_tsplib(DATA / "kroA100.tsp")
    res = tsp.solve(points, metric="tsplib", time_limit=1e-3)
    assert res.status in (Status.TIME_LIMIT, Status.OPTIMAL)
    check_tour(res.order, len(points))
    assert res.cost >= OPTIMA["kroA100"]
    assert res.bound is None or res.bound <= OPTIMA["kroA100"]
    if res.status is Status.TIME_LIMIT:
        assert res.bound is None or res.bound < res.cost


def test_lower_bound_rejects_unknown_method():
    with pytest.raises(ValueError, match="held-karp"):
        tsp.lower_bound(np.eye(2), method="lp")


@pytest.mark.parametrize("m", [1, 2, 3])
def test_tiny_inputs(m):
    pts = np.arange(2 * m, dtype=float).reshape(m, 2) ** 1.5
    res = tsp.solve(pts)
    assert res.status is Status.OPTIMAL
    assert len(res.order) == m + 1 and res.order[0] == res.order[-1] == 0
    assert tsp.lower_bound(pts) == pytest.approx(res.cost)


@settings(max_examples=25, deadline=None)
@given(st.integers(4, 8), st.integers(0, 2**32 - 1), st.booleans())
def test_exact_matches_brute_force(m, seed, integral):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 100, size=(m, 2))
    metric = "tsplib" if integral else "euclidean"
    D, _ = distances(pts, metric)
    best = brute_force(D)
    res = tsp.solve(pts, metric=metric)
    assert res.status is Status.OPTIMAL
    assert res.cost == pytest.approx(best, rel=1e-9, abs=1e-9)
    for method in tsp.LOWER_BOUNDS:
        assert tsp.lower_bound(pts, method, metric=metric) <= best + 1e-7 * best


@settings(max_examples=15, deadline=None)
@given(st.integers(4, 8), st.integers(0, 2**32 - 1))
def test_exact_on_non_metric_matrices(m, seed):
    rng = np.random.default_rng(seed)
    W = np.triu(rng.integers(0, 50, size=(m, m)).astype(float), 1)
    W = W + W.T  # symmetric, zeros allowed, triangle inequality not required
    best = brute_force(W)
    res = tsp.solve(W, metric="precomputed")
    assert res.status is Status.OPTIMAL
    assert res.cost == best
    for method in tsp.LOWER_BOUNDS:
        assert tsp.lower_bound(W, method, metric="precomputed") <= best


@settings(max_examples=8, deadline=None)
@given(st.integers(10, 40), st.integers(0, 2**32 - 1))
def test_bound_le_exact_le_heuristic(m, seed):
    rng = np.random.default_rng(seed)
    # clustered points with duplicates: zero distances and ties
    pts = np.round(rng.normal(size=(m, 2)) * 3) + rng.integers(0, 3, size=(m, 1)) * 10
    res = tsp.solve(pts)  # no wall limit: at most 40 points, bounded and fast
    assert res.status is Status.OPTIMAL
    for method in tsp.LOWER_BOUNDS:
        assert tsp.lower_bound(pts, method) <= res.cost * (1 + 1e-7) + 1e-9
    for method in ("christofides", "local-search", "2-opt"):
        assert tour(pts, method).cost >= res.cost * (1 - 1e-9) - 1e-9


def held_karp_dp(D: np.ndarray) -> float:
    """The Held-Karp dynamic program over subsets (exact, O(2^m m^2))."""
    m = len(D)
    n = m - 1  # subsets of 1..m-1, bit i for location i + 1
    C = np.full((1 << n, n), np.inf)
    for i in range(n):
        C[1 << i, i] = D[0, i + 1]
    for S in range(1, 1 << n):
        for j in range(n):
            if not S >> j & 1 or not np.isfinite(C[S, j]):
                continue
            rest = np.array([k for k in range(n) if not S >> k & 1], dtype=int)
            if len(rest):
                T = S | (1 << rest)
                C[T, rest] = np.minimum(C[T, rest], C[S, j] + D[j + 1, rest + 1])
    return float(min(C[(1 << n) - 1, j] + D[j + 1, 0] for j in range(n)))


def all_edges_bac(D: np.ndarray, deadline=None):
    """Branch and cut alone: every edge, no starting cut, the identity tour as incumbent."""
    from tourplan.deadline import Deadline

    m = len(D)
    ei, ej = np.triu_indices(m, 1)
    order = np.arange(m + 1) % m
    return tsp._branch_and_cut(D, ei, ej, [], [], order, tour_length(D, order), -np.inf,
                               integral=False, deadline=Deadline.of(deadline),
                               log=lambda _: None)


@settings(max_examples=8, deadline=None)
@given(st.integers(5, 11), st.integers(0, 2**32 - 1), st.booleans())
def test_branch_and_cut_matches_held_karp_dp(m, seed, clustered):
    # the lazy subtour cuts alone (no LP cuts to start from) must reach the DP's optimum
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 100, size=(m, 2))
    if clustered:  # several separate clusters: the first LP solutions are many subtours
        pts = pts / 10 + rng.integers(0, 3, size=(m, 1)) * 50
    D, _ = distances(pts, "euclidean")
    best = held_karp_dp(D)
    order, cost, bound, proven = all_edges_bac(D)
    assert proven
    check_tour(order, m)
    assert cost == pytest.approx(best, rel=1e-9)
    assert tour_length(D, order) == pytest.approx(best, rel=1e-9)
    assert bound <= best * (1 + 1e-9)
    res = tsp.solve(pts)
    assert res.status is Status.OPTIMAL and res.cost == pytest.approx(best, rel=1e-9)


@settings(max_examples=10, deadline=None)
@given(st.integers(6, 11), st.integers(0, 2**32 - 1))
def test_blossom_lp_bound_is_valid(m, seed):
    # the LP with blossoms is a relaxation: never above the optimum, never below Held-Karp
    rng = np.random.default_rng(seed)
    D, _ = distances(rng.uniform(0, 100, size=(m, 2)), "euclidean")
    best = held_karp_dp(D)
    order = np.arange(m + 1) % m
    plain = tsp._SubtourLP(D, order)
    assert plain.run()
    strong = tsp._SubtourLP(D, order, blossoms=True)
    assert strong.run()
    assert plain.bound - 1e-7 <= strong.bound <= best * (1 + 1e-9)


def test_blossoms_raise_the_bound_on_a_known_instance():
    # eil51: the subtour bound is 422.5 (test_exact_on_matrix_and_registry); blossoms lift it
    points, _, _ = read_tsplib(DATA / "eil51.tsp")
    D, _ = distances(points, "tsplib")
    order = np.arange(len(D) + 1) % len(D)
    lp = tsp._SubtourLP(D, order, blossoms=True)
    assert lp.run()
    assert len(lp.rows) > len(lp.cuts)  # some blossom was added
    assert 422.5 + 1e-6 < lp.bound <= 426


@pytest.mark.parametrize("k", [0, 1, 3, 10, 40])
def test_branch_and_cut_time_limit_keeps_incumbent_and_bound(k):
    # a deadline that expires after k checks, inside the search: the best tour so far and a
    # bound no higher than the optimum, never an exception
    from tourplan.deadline import Deadline

    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 100, size=(11, 2))
    D, _ = distances(pts, "euclidean")
    best = held_karp_dp(D)
    order, cost, bound, proven = all_edges_bac(D, Deadline.after_checks(k))
    check_tour(order, len(D))
    assert tour_length(D, order) == pytest.approx(cost)
    assert cost >= best * (1 - 1e-9)
    assert bound <= best * (1 + 1e-9)
    if not proven:
        assert cost <= tour_length(D, np.arange(len(D) + 1) % len(D)) + 1e-9


@pytest.mark.parametrize("k", [2, 20, 200])
def test_solve_after_checks_returns_incumbent_and_valid_bound(k):
    from tourplan.deadline import Deadline

    points, _, _ = read_tsplib(DATA / "kroA100.tsp")
    res = tsp.solve(points, metric="tsplib", time_limit=Deadline.after_checks(k))
    check_tour(res.order, len(points))
    D, _ = distances(points, "tsplib")
    assert tour_length(D, res.order) == res.cost >= OPTIMA["kroA100"]
    assert res.bound is None or res.bound <= OPTIMA["kroA100"]
    assert res.status in (Status.TIME_LIMIT, Status.OPTIMAL)
    if res.status is Status.OPTIMAL:
        assert res.cost == OPTIMA["kroA100"]
