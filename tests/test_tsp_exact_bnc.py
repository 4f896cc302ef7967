"""Branch and cut internals of formulations.tsp: the root rows in SCIP, the LP-guided tour."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_tsp_exact import DATA, OPTIMA, held_karp_dp

from formulations import tsp
from tourplan.deadline import Deadline
from tourplan.tour import distances, tour_length
from tourplan.tour.base import check_tour
from tourplan.tsplib import read_tsplib


def _quiet(_msg):
    pass


def _root(D):
    order = np.arange(len(D) + 1) % len(D)
    lp = tsp._SubtourLP(D, order, blossoms=True)
    assert lp.run()
    return lp, order


def test_root_rows_in_the_search_keep_the_optimum():
    # every root row (subtours and blossoms) starts in SCIP's model, after reduced-cost
    # fixing: a wrong row or a wrongly fixed edge would cut off eil51's optimal tour (426)
    points, _, _ = read_tsplib(DATA / "eil51.tsp")
    D, _ = distances(points, "tsplib")
    lp, _ = _root(D)
    assert len(lp.rows) > len(lp.cuts)  # blossoms among the rows
    m = len(D)
    order = tsp._heuristic(D, 0, None, None)
    got, cost, bound, proven = tsp._mip(D, lp, order, tour_length(D, order), integral=True,
                                        deadline=Deadline.of(None), log=_quiet)
    assert proven and cost == OPTIMA["eil51"]
    check_tour(got, m)
    assert lp.bound <= bound <= OPTIMA["eil51"]


@settings(max_examples=8, deadline=None)
@given(st.integers(6, 11), st.integers(0, 2**32 - 1), st.booleans())
def test_branch_and_cut_from_root_rows_matches_dp(m, seed, clustered):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 100, size=(m, 2))
    if clustered:
        pts = pts / 10 + rng.integers(0, 3, size=(m, 1)) * 50
    D, _ = distances(pts, "euclidean")
    best = held_karp_dp(D)
    lp, order = _root(D)
    ei, ej = np.triu_indices(m, 1)
    rows = list(zip(lp.rows, lp.rhs, strict=True))
    got, cost, bound, proven = tsp._branch_and_cut(
        D, ei, ej, lp.cuts, rows, order, tour_length(D, order), lp.bound, integral=False,
        deadline=Deadline.of(None), log=_quiet)
    assert proven and cost == pytest.approx(best, rel=1e-9)
    assert bound <= best * (1 + 1e-9)


@settings(max_examples=10, deadline=None)
@given(st.integers(8, 25), st.integers(0, 2**32 - 1))
def test_lp_tour_is_a_tour_no_longer_than_the_first(m, seed):
    rng = np.random.default_rng(seed)
    D, _ = distances(rng.uniform(0, 100, size=(m, 2)), "euclidean")
    lp, order = _root(D)
    got = tsp._lp_tour(D, lp, order, seed, integral=False, deadline=Deadline.of(None),
                       log=_quiet, restarts=2)
    check_tour(got, m)
    assert tour_length(D, got) <= tour_length(D, order) + 1e-9
    if m <= 11:
        assert tour_length(D, got) >= held_karp_dp(D) - 1e-9


@pytest.mark.parametrize("k", [0, 1, 2, 5, 30])
def test_lp_tour_deadline_returns_a_tour(k):
    rng = np.random.default_rng(3)
    D, _ = distances(rng.uniform(0, 100, size=(40, 2)), "euclidean")
    lp, order = _root(D)
    got = tsp._lp_tour(D, lp, order, 0, integral=False, deadline=Deadline.after_checks(k),
                       log=_quiet)
    check_tour(got, len(D))
    assert tour_length(D, got) <= tour_length(D, order) + 1e-9



def _brute_min_cut(W):
    n = len(W)
    best = np.inf
    for mask in range(1, 1 << (n - 1)):  # vertex n - 1 always outside: each cut once
        S = np.array([(mask >> i) & 1 for i in range(n)], dtype=bool)
        best = min(best, W[S][:, ~S].sum())
    return best


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 9), st.integers(0, 2**32 - 1), st.floats(0.1, 1.0))
def test_phase_cuts_find_the_minimum_cut(n, seed, density):
    # Stoer-Wagner: the smallest cut of a phase is a global minimum cut, and every cut
    # returned has the value reported (the separation then finds a violated subtour
    # constraint whenever one exists)
    rng = np.random.default_rng(seed)
    W = np.triu(rng.uniform(0, 1, (n, n)) * (rng.uniform(0, 1, (n, n)) < density), 1)
    W = W + W.T
    sides, values = tsp._phase_cuts(W.copy(), np.inf)
    assert len(sides) == n - 1
    for S, v in zip(sides, values, strict=True):
        assert 0 < S.sum() < n
        assert W[S][:, ~S].sum() == pytest.approx(v, abs=1e-9)
    assert values.min() == pytest.approx(_brute_min_cut(W), abs=1e-9)
    below = tsp._phase_cuts(W.copy(), float(np.median(values)))[1]
    assert (below < np.median(values)).all()


@settings(max_examples=20, deadline=None)
@given(st.integers(5, 30), st.integers(0, 2**32 - 1))
def test_min_cuts_violated_exactly_when_some_subtour_is(m, seed):
    # on the LP solution (and a damaged copy of it), _min_cuts returns only violated
    # subtour sets, and returns one whenever the global minimum cut is below 2
    rng = np.random.default_rng(seed)
    D, _ = distances(rng.uniform(0, 100, size=(m, 2)), "euclidean")
    lp = tsp._SubtourLP(D, np.append(np.arange(m), 0))
    assert lp.solve_lp(Deadline.of(None))
    x = lp.x * rng.uniform(0.6, 1.0, len(lp.x)) if seed % 2 else lp.x
    W = np.zeros((m, m))
    np.add.at(W, (lp.ei, lp.ej), x)
    W = W + W.T
    sides = tsp._min_cuts(m, lp.ei, lp.ej, x)
    for S in sides:
        assert x[S[lp.ei] != S[lp.ej]].sum() < 2
    if m <= 12:
        assert bool(sides) == (_brute_min_cut(W) < 2 - tsp._CUT_TOL)
    else:  # brute force too slow: compare with the phase cuts on the unshrunk graph
        assert bool(sides) == (tsp._phase_cuts(W, np.inf)[1].min() < 2 - tsp._CUT_TOL)


@settings(max_examples=8, deadline=None)
@given(st.integers(8, 11), st.integers(0, 2**32 - 1))
def test_lp_tour_heuristic_keeps_to_the_model_edges(m, seed):
    # a sparse edge set (4 nearest neighbours and the identity cycle), the identity cycle
    # as a poor incumbent, the LP-tour heuristic at every depth: the search must still
    # return the optimum over these edges (the heuristic's local search sees all of D,
    # so a tour through a dropped edge must never be offered)
    rng = np.random.default_rng(seed)
    D, _ = distances(rng.uniform(0, 100, size=(m, 2)), "euclidean")
    near = np.argsort(D, axis=1)[:, 1:5]
    a = np.concatenate([np.repeat(np.arange(m), 4), np.arange(m)])
    b = np.concatenate([near.ravel(), (np.arange(m) + 1) % m])
    key = np.unique(np.minimum(a, b) * m + np.maximum(a, b))
    ei, ej = key // m, key % m
    sparse = np.full_like(D, np.inf)
    sparse[ei, ej] = sparse[ej, ei] = D[ei, ej]
    np.fill_diagonal(sparse, 0)
    best = held_karp_dp(sparse)
    order = np.append(np.arange(m), 0)
    old = tsp._HEUR_FREQ
    tsp._HEUR_FREQ = 1
    try:
        got, cost, bound, proven = tsp._branch_and_cut(
            D, ei, ej, [], [], order, tour_length(D, order), -np.inf, integral=False,
            deadline=Deadline.of(None), log=_quiet, lp_tours=True)
    finally:
        tsp._HEUR_FREQ = old
    check_tour(got, m)
    assert proven and cost == pytest.approx(best, rel=1e-9)
    assert np.isfinite(tour_length(sparse, got))
