"""The deep Lin-Kernighan-style or-3opt move (issue 19, item 1): depth up to MAX_DEPTH,
Hamiltonian cycles and exact gain bookkeeping at every depth, one default for the moves,
TSPLIB optima, and the quality beside LKH on 600-location instances."""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tourplan.tour import distances, tour
from tourplan.tour import local_search as L
from tourplan.tour.base import check_tour, tour_cost
from tourplan.tsplib import read_tsplib

DATA = Path(__file__).parent / "data" / "tsplib"
OPTIMA = json.loads((DATA / "OPTIMA.json").read_text())


def uniform(m, seed, side=10.0):
    return np.random.default_rng(seed).uniform(0, side, size=(m, 2))


@settings(max_examples=30, deadline=None)
@given(st.integers(4, 150), st.integers(0, 2**32 - 1), st.integers(3, L.MAX_DEPTH),
       st.booleans(), st.integers(0, 300), st.sampled_from(["uniform", "clustered", "grid"]))
def test_deep_moves_give_a_hamiltonian_cycle_never_longer_than_the_start(m, seed, depth, dense,
                                                                         kicks, kind):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        pts = uniform(m, seed)
    elif kind == "clustered":  # ties and near-ties: many equal gains
        pts = np.round(uniform(m, seed), 0)
    else:
        g = int(np.ceil(np.sqrt(m)))
        pts = np.argwhere(np.ones((g, g)))[:m].astype(float)
    start = rng.permutation(m)
    D = distances(pts)[0] if dense else None
    order = L.improve(D, start, points=pts, kicks=kicks, seed=seed, depth=depth,
                      neighbours=int(rng.integers(2, 12)), temperature=0.03)
    check_tour(order, m)
    assert tour_cost(None, pts, order) <= tour_cost(None, pts, np.append(start, start[0])) + 1e-9


@settings(max_examples=25, deadline=None)
@given(st.integers(8, 120), st.integers(0, 2**32 - 1), st.integers(9, L.MAX_DEPTH))
def test_deep_gains_are_the_real_ones(m, seed, depth):
    """The descent's claimed gain and the kicks' claimed change (flips undone from the log,
    tentative deep flips kept out of it) agree with the recomputed length."""
    rng = np.random.default_rng(seed)
    pts = uniform(m, seed)
    cand = L.candidate_lists(pts, 8)
    DD, PP = L._dist_args(None, pts)
    t = rng.permutation(m).astype(np.int64)
    before = tour_cost(None, pts, np.append(t, t[0]))
    gain = L._improve(DD, PP, cand, t, True, False, True, 1e-12, depth)
    mid = tour_cost(None, pts, np.append(t, t[0]))
    assert before - mid == pytest.approx(gain, abs=1e-7)
    rand = rng.integers(0, 2**62, size=(300, 4), dtype=np.int64)
    pos = np.argsort(t).astype(np.int64)
    change, _ = L._kicks(DD, PP, cand, t, pos, rand, min(20, (m - 2) // 2), 0.0, True, False,
                         True, 1e-12, depth, t.copy(), np.zeros(1), np.ones(1, np.int64),
                         np.empty((4 * m + 4096, 2), np.int64))
    check_tour(L.rotate_to_zero(t), m)
    assert tour_cost(None, pts, np.append(t, t[0])) - mid == pytest.approx(change, abs=1e-7)
    assert change <= 1e-9


def test_one_default_for_the_moves_and_the_depth():
    """improve() and "local-search" default to the same moves and depth (DEFAULT_MOVES,
    DEFAULT_DEPTH): improve() used to default to "2-opt+or-opt"."""
    for fn in (L.improve, L.local_search):
        params = inspect.signature(fn).parameters
        assert params["moves"].default == L.DEFAULT_MOVES
        assert params["depth"].default == L.DEFAULT_DEPTH
    pts = uniform(150, 3)
    D, _ = distances(pts)
    assert np.array_equal(L.improve(D, "greedy", points=pts),
                          L.improve(D, "greedy", points=pts, moves=L.DEFAULT_MOVES))


@pytest.mark.parametrize("bad", [2, L.MAX_DEPTH + 1, 4.5, "5"])
def test_depth_is_checked(bad):
    with pytest.raises(ValueError, match="depth"):
        L.improve(None, "greedy", points=uniform(20, 1), depth=bad)


def test_the_deep_move_is_a_local_optimum_of_the_plain_moves():
    """Cross-check with the existing moves: after the default descent, neither a 2-opt nor
    a depth-5 or-3opt descent on the same candidate lists shortens the tour, and on ten
    instances the deep descent is shorter on average than the depth-5 one."""
    deep, shallow = [], []
    for seed in range(10):
        pts = uniform(300, 50 + seed)
        D, _ = distances(pts)
        order = L.improve(D, "greedy", points=pts, neighbours=L.LS_NEIGHBOURS)
        length = tour_cost(D, None, order)
        for moves, depth in (("2-opt", 3), ("2-opt+or-3opt", 5)):
            again = L.improve(D, order, points=pts, moves=moves, depth=depth,
                              neighbours=L.LS_NEIGHBOURS)
            assert tour_cost(D, None, again) == pytest.approx(length, rel=1e-12)
        deep.append(length)
        shallow.append(tour_cost(D, None, L.improve(D, "greedy", points=pts, depth=5,
                                                    neighbours=L.LS_NEIGHBOURS)))
    assert np.mean(deep) < np.mean(shallow)


@pytest.mark.parametrize("name", ["eil51", "berlin52", "st70", "eil76", "kroA100"])
def test_tsplib_optima(name):
    points, _, meta = read_tsplib(DATA / f"{name}.tsp")
    res = tour(points, "local-search", metric=meta["metric"], seed=0)
    assert res.cost == pytest.approx(OPTIMA[name], rel=1e-9)


#: LKH-2's tours (elkai, RUNS = 1, default trials) through 600 uniform points in [0, 40]^2,
#: ``np.random.default_rng(1900 + seed)``; the depth-5 move of the last session was
#: 1.00173, 1.00521 and 1.00594 x these (mean 1.0043).
LKH_600 = {2: 738.3517721756824, 3: 718.5415001829431, 6: 716.457196275702}


def test_beside_lkh_on_600_locations():
    ratios = []
    for seed, lkh in LKH_600.items():
        pts = np.random.default_rng(1900 + seed).uniform(0, 40, size=(600, 2))
        res = tour(pts, "local-search", seed=0)
        check_tour(res.order, 600)
        ratios.append(res.cost / lkh)
    assert np.mean(ratios) <= 1.002 and max(ratios) <= 1.004


def test_long_flips_end_the_deep_move_and_the_gains_stay_exact():
    """Beyond 2 * DEEP_FLIP locations deep levels stop at long flips (a random start has
    many): the tour is still a Hamiltonian cycle and the claimed gain the real one."""
    m = 2 * L.DEEP_FLIP + 500
    pts = uniform(m, 7, side=100.0)
    t = np.random.default_rng(7).permutation(m).astype(np.int64)
    DD, PP = L._dist_args(None, pts)
    before = tour_cost(None, pts, np.append(t, t[0]))
    gain = L._improve(DD, PP, L.candidate_lists(pts, 8), t, True, False, True, 1e-12,
                      L.DEFAULT_DEPTH)
    check_tour(L.rotate_to_zero(t), m)
    assert before - tour_cost(None, pts, np.append(t, t[0])) == pytest.approx(gain, rel=1e-9)
