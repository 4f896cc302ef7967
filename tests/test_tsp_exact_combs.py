"""Blossoms from candidate handles (formulations._tsp_combs) and the deadline stop of SCIP."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_tsp_exact import DATA

from formulations import _tsp_combs, tsp
from formulations._scip import DeadlineStop
from tourplan.deadline import Deadline
from tourplan.tour import distances
from tourplan.tsplib import read_tsplib


def _prism(inner: float):
    """Two triangles {0,1,2}, {3,4,5} with edges at ``inner``, joined by 0-3, 1-4, 2-5 at
    ``2 - 2 inner``: every degree is 2, every subtour constraint holds for inner <= 2/3, and
    the blossom with handle {0,1,2} and the three joining edges is violated by 2 - 3 inner."""
    ei = np.array([0, 0, 1, 3, 3, 4, 0, 1, 2])
    ej = np.array([1, 2, 2, 4, 5, 5, 3, 4, 5])
    x = np.array([inner] * 6 + [2 - 2 * inner] * 3)
    return ei, ej, x


def _lhs_rhs(H, F, ei, ej, x):
    lhs = x[H[ei] & H[ej]].sum() + x[F].sum()
    return lhs, H.sum() + (len(F) - 1) // 2


@pytest.mark.parametrize("inner", [0.5, 0.6])
def test_blossom_on_the_prism_with_teeth_below_one(inner):
    # at inner = 0.6 the joining edges are at 0.8: no edge is at 1, so Padberg and Hong's
    # heuristic (teeth at 1) finds nothing; the handle of the band 0 < x < 0.7 does
    ei, ej, x = _prism(inner)
    got = _tsp_combs.blossoms(6, ei, ej, x)
    assert got
    H, F, value = got[0]
    assert sorted(np.flatnonzero(H).tolist()) in ([0, 1, 2], [3, 4, 5])
    assert sorted(F.tolist()) == [6, 7, 8]
    lhs, rhs = _lhs_rhs(H, F, ei, ej, x)
    assert value == pytest.approx(lhs - rhs) == pytest.approx(2 - 3 * inner)


def test_no_blossom_on_a_tour():
    m = 8
    ei = np.arange(m)
    ej = (np.arange(m) + 1) % m
    assert _tsp_combs.blossoms(m, ei, ej, np.ones(m)) == []


def _tours(m):
    for perm in itertools.permutations(range(1, m)):
        if perm[0] < perm[-1]:
            yield (0, *perm)


@settings(max_examples=12, deadline=None)
@given(st.integers(7, 8), st.integers(0, 2**32 - 1))
def test_blossoms_are_violated_and_hold_for_every_tour(m, seed):
    # on the subtour LP's solution (damaged, so that blossoms are found more often): each
    # inequality returned is violated by the value reported, and no tour violates it
    rng = np.random.default_rng(seed)
    D, _ = distances(rng.uniform(0, 100, size=(m, 2)), "euclidean")
    lp = tsp._SubtourLP(D, np.append(np.arange(m), 0))
    assert lp.run()
    x = np.clip(lp.x + rng.uniform(-0.3, 0.3, len(lp.x)) * (lp.x > 0), 0, 1)
    ei, ej = lp.ei, lp.ej
    pos = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(ei, ej, strict=True))}
    got = _tsp_combs.blossoms(m, ei, ej, x)
    for H, F, value in got:
        assert 3 <= H.sum() <= m - 3 and len(F) % 2 == 1
        assert (H[ei[F]] != H[ej[F]]).all()
        # the damaged x misses the degree equations: the violation is in the cut form
        cross = H[ei] != H[ej]
        rest = x[cross].sum() - x[F].sum()
        assert value == pytest.approx((1 - rest - (1 - x[F]).sum()) / 2) and value > 0
    for t in _tours(m):
        xt = np.zeros(len(ei))
        for a, b in zip(t, (*t[1:], t[0]), strict=True):
            k = pos.get((min(a, b), max(a, b)))
            if k is None:
                break
            xt[k] = 1
        else:
            for H, F, _ in got:
                lhs, rhs = _lhs_rhs(H, F, ei, ej, xt)
                assert lhs <= rhs + 1e-9


def test_candidate_handles_raise_the_root_bound_on_eil51():
    # eil51 (optimum 426): blossoms from the candidate handles lift the root LP above the
    # Padberg-Hong blossoms' bound, and stay below the optimum
    points, _, _ = read_tsplib(DATA / "eil51.tsp")
    D, _ = distances(points, "tsplib")
    order = np.arange(len(D) + 1) % len(D)
    bounds = {}
    old = tsp._BLOSSOM_HANDLES
    try:
        for flag in (False, True):
            tsp._BLOSSOM_HANDLES = flag
            lp = tsp._SubtourLP(D, order, blossoms=True)
            assert lp.run()
            bounds[flag] = lp.bound
    finally:
        tsp._BLOSSOM_HANDLES = old
    assert bounds[False] + 1e-6 < bounds[True] <= 426


class _Model:
    def __init__(self):
        self.interrupts = 0

    def interruptSolve(self):  # noqa: N802 (pyscipopt's name)
        self.interrupts += 1


@pytest.mark.parametrize("k", [0, 1, 3])
def test_deadline_stop_interrupts_once_the_deadline_has_passed(k):
    stop = DeadlineStop(Deadline.after_checks(k))
    model = _Model()
    for _ in range(k):
        assert not stop(model)
    assert not stop.expired and model.interrupts == 0
    assert stop(model)
    assert stop.expired and model.interrupts == 1


def test_root_lp_time_limit_is_the_time_left_not_highs_total():
    # HiGHS's time_limit counts the run time summed over every run() of one instance: set to
    # the time left, the root LP stopped once its LPs had taken that long in all, long
    # before the deadline.  A deadline whose clock stands still (5 s always left): the
    # limit must be the run time so far plus those 5 s
    points, _, _ = read_tsplib(DATA / "kroA100.tsp")
    D, _ = distances(points, "tsplib")
    lp = tsp._SubtourLP(D, np.arange(len(D) + 1) % len(D), blossoms=True)
    deadline = Deadline(5.0, clock=lambda: 0.0)
    assert lp.run(deadline)
    before = lp.h.getRunTime()
    assert before > 0
    assert lp.solve_lp(deadline)
    assert lp.h.getOptionValue("time_limit")[1] == pytest.approx(before + 5.0)
