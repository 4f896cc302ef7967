"""Tours on coordinates (issue 19): no dense matrix beyond DENSE_TOUR_LIMIT, the same tours as
the dense path where both run, Hamiltonian cycles always, TSPLIB optima within 1 %."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan.deadline import Deadline
from tourplan.results import Status
from tourplan.tour import TOUR_METHODS, distances, tour
from tourplan.tour import local_search as L
from tourplan.tour.base import check_tour, tour_cost
from tourplan.tour.construct import greedy
from tourplan.tsplib import read_tsplib

T = sys.modules["tourplan.tour"]  # (tourplan.tour, the attribute, is the function)
DATA = Path(__file__).parent / "data" / "tsplib"
OPTIMA = json.loads((DATA / "OPTIMA.json").read_text())


def uniform(m, seed, side=10.0):
    return np.random.default_rng(seed).uniform(0, side, size=(m, 2))


def clustered(m, seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 1000, size=(max(1, m // 40), 2))
    return centres[rng.integers(0, len(centres), m)] + rng.normal(0, 2, size=(m, 2))


@pytest.fixture
def no_matrix(monkeypatch):
    """tour() with a small DENSE_TOUR_LIMIT, and building the m x m matrix an error."""
    monkeypatch.setattr(T, "DENSE_TOUR_LIMIT", 50)

    def refuse(*a, **k):
        raise AssertionError("a dense distance matrix was built")

    monkeypatch.setattr(T, "distances", refuse)


@pytest.mark.parametrize("method,opts", [("local-search", {"kicks": 3000, "seed": 4}),
                                         ("local-search", {"kicks": 500, "seed": 9,
                                                           "start": "christofides"}),
                                         ("2-opt", {}), ("or-opt", {"kicks": 200})])
def test_sparse_and_dense_paths_give_the_same_tour(method, opts):
    # the coordinate kernels compute scipy cdist's floats, and the candidate lists and the
    # greedy start come from the coordinates in both paths: the same moves, the same tour
    for pts in (uniform(400, 1), clustered(300, 2)):
        D, _ = distances(pts)
        dense = TOUR_METHODS.call(method, D, pts, **opts)
        sparse = TOUR_METHODS.call(method, None, pts, **opts)
        assert np.array_equal(dense.order, sparse.order)
        assert sparse.cost == pytest.approx(dense.cost, rel=1e-12)


def test_tour_beyond_the_limit_builds_no_matrix(no_matrix):
    pts = clustered(400, 3)
    for method in ("local-search", "2-opt", "or-opt", "greedy", "christofides"):
        res = tour(pts, method)
        check_tour(res.order, 400, method)
        assert res.cost == pytest.approx(tour_cost(None, pts, res.order), rel=1e-12)
    # the same result as the registry call without a matrix
    assert np.array_equal(tour(pts, "local-search", seed=2).order,
                          TOUR_METHODS.call("local-search", None, pts, seed=2).order)


@pytest.mark.parametrize("method", ["ortools", "nearest-neighbour", "exact"])
def test_matrix_methods_refuse_beyond_the_limit(no_matrix, method):
    with pytest.raises(ValueError, match=r"DENSE_TOUR_LIMIT = 50.*'local-search'"):
        tour(uniform(60, 0), method)


def test_plan_tour_stage_builds_no_matrix(monkeypatch):
    inst = tp.Instance.paper(n=300, seed=3)
    monkeypatch.setattr(T, "DENSE_TOUR_LIMIT", 50)
    built = []
    real = T.distances
    monkeypatch.setattr(T, "distances", lambda *a, **k: built.append(1) or real(*a, **k))
    res = tp.plan(inst, cover="fastcover+", tour="local-search", energy="leg",
                  tour_options={"kicks": 300}, preset="paper")
    assert not built
    pts = np.vstack([inst.start, tp.cover(inst.pois, inst.radius, "fastcover+").centres])
    alone = TOUR_METHODS.call("local-search", None, pts, kicks=300)
    assert res.tour.cost == pytest.approx(alone.cost)


def test_real_limit_and_time_limit():
    pts = uniform(T.DENSE_TOUR_LIMIT + 500, 5, side=100.0)
    d = Deadline.after_checks(1)  # two batches of kicks at most
    res = tour(pts, "local-search", kicks=10**6, time_limit=d)
    check_tour(res.order, len(pts))
    assert res.status is Status.TIME_LIMIT and d.checks == 2
    # a random uniform tour near the Beardwood-Halton-Hammersley estimate 0.7124 sqrt(m A)
    est = 0.7124 * np.sqrt(len(pts) * 100.0 ** 2)
    assert 0.95 * est < res.cost < 1.15 * est


@settings(max_examples=40, deadline=None)
@given(st.integers(4, 120), st.integers(0, 2**32 - 1),
       st.sampled_from(["uniform", "clustered", "duplicates", "line", "grid"]),
       st.sampled_from(["2-opt", "or-opt", "or-3opt", "2-opt+or-opt+or-3opt"]),
       st.integers(0, 400), st.integers(1, 12), st.integers(3, 8))
def test_every_result_is_a_hamiltonian_cycle(m, seed, kind, moves, kicks, k, depth):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        pts = uniform(m, seed)
    elif kind == "clustered":
        pts = clustered(m, seed)
    elif kind == "duplicates":
        pts = np.repeat(uniform((m + 2) // 3, seed), 3, axis=0)[:m]
    elif kind == "line":
        pts = np.c_[rng.uniform(0, 10, m), np.zeros(m)]
    else:
        g = int(np.ceil(np.sqrt(m)))
        pts = np.argwhere(np.ones((g, g)))[:m].astype(float)
    start = rng.permutation(m)
    order = L.improve(None, start, points=pts, moves=moves, kicks=kicks, seed=seed,
                      neighbours=k, segment=int(rng.integers(1, 60)), depth=depth)
    check_tour(order, m)
    assert tour_cost(None, pts, order) <= tour_cost(None, pts, np.append(start, start[0])) + 1e-9
    check_tour(L.rotate_to_zero(L.start_tour(None, "greedy", pts)), m)


@settings(max_examples=30, deadline=None)
@given(st.integers(6, 80), st.integers(0, 2**32 - 1), st.booleans(), st.integers(3, 8))
def test_claimed_gains_are_the_real_ones(m, seed, dense, depth):
    """The descent's and the kicks' bookkeeping (or-3opt gains; kicks undone from the
    reversal log) agree with the recomputed length."""
    rng = np.random.default_rng(seed)
    pts = uniform(m, seed)
    cand = L.candidate_lists(pts, 8)
    D = distances(pts)[0] if dense else None
    DD, PP = L._dist_args(D, pts)
    t = rng.permutation(m).astype(np.int64)
    before = tour_cost(None, pts, np.append(t, t[0]))
    gain = L._improve(DD, PP, cand, t, True, True, True, 1e-12, depth)
    mid = tour_cost(None, pts, np.append(t, t[0]))
    assert before - mid == pytest.approx(gain, abs=1e-7)
    if m >= 8:
        rand = rng.integers(0, 2**62, size=(300, 4), dtype=np.int64)
        pos = np.argsort(t).astype(np.int64)
        change, accepted = L._kicks(DD, PP, cand, t, pos, rand, min(20, (m - 2) // 2), 0.0,
                                    True, True, True, 1e-12, depth, t.copy(), np.zeros(1),
                                    np.ones(1, np.int64), np.empty((4 * m + 4096, 2), np.int64))
        check_tour(L.rotate_to_zero(t), m)
        assert tour_cost(None, pts, np.append(t, t[0])) - mid == pytest.approx(change, abs=1e-7)
        assert change <= 1e-9 and 0 <= accepted <= 300


def test_greedy_on_candidates_is_the_greedy_tour_when_the_lists_are_complete():
    pts = uniform(70, 8)
    full = np.argsort(distances(pts)[0], axis=1, kind="stable")[:, 1:].astype(np.int64)
    cyc = L.greedy_cycle(pts, cand=full)
    assert np.array_equal(L.rotate_to_zero(cyc), greedy(distances(pts)[0]).order)
    big = clustered(3000, 1)  # fragments joined on k-nearest ends, then on all pairs
    res = greedy(None, points=big)
    check_tour(res.order, 3000)
    assert res.cost < 1.35 * TOUR_METHODS.call("local-search", None, big, kicks=0).cost


def test_candidate_lists_have_quadrant_neighbours():
    # two far clusters: the nearest 4 of a point are all in its own cluster, but the
    # quadrant neighbours reach the other one
    rng = np.random.default_rng(0)
    pts = np.vstack([rng.uniform(0, 1, (30, 2)), rng.uniform(0, 1, (30, 2)) + [100, 0]])
    cand = L.candidate_lists(pts, 4, quadrant=1)
    assert cand.shape == (60, 8)
    assert all((row[row >= 0] < 30).all() for row in L.candidate_lists(pts, 4, 0)[:30])
    for i in range(60):
        row = cand[i][cand[i] >= 0]
        assert i not in row and len(set(row)) == len(row)
        d = np.hypot(*(pts[row] - pts[i]).T)
        assert np.all(np.diff(d) >= 0)  # nearest first
    with pytest.raises(ValueError, match="moves"):
        L.improve(None, "greedy", points=pts, moves="3-opt")
    with pytest.raises(ValueError, match="needs a distance matrix"):
        L.improve(None, "nearest-neighbour", points=pts)


@pytest.mark.parametrize("name", ["eil51", "berlin52", "st70", "eil76", "kroA100"])
def test_tsplib_within_one_percent(name):
    points, _, _ = read_tsplib(DATA / f"{name}.tsp")
    res = tour(points, "local-search", metric="tsplib")
    assert OPTIMA[name] <= res.cost <= 1.01 * OPTIMA[name]
