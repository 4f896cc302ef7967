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

