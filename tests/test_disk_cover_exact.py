"""The dense-cover levers of the exact ILP: local search, LP reduced-cost fixing, SCIP backend."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.sparse import csc_matrix

import tourplan as tp
from formulations import cover_search, disk_cover
from tourplan.cover import check_cover
from tourplan.cover.greedy import greedy_cover
from tourplan.deadline import Deadline


# ----------------------------------------------------------------------------- helpers
def _random_cover_instance(seed, n_rows=9, n_cols=14):
    """A random set-cover instance (CSR of columns) in which every row has a column."""
    rng = np.random.default_rng(seed)
    cols = [np.flatnonzero(rng.random(n_rows) < rng.uniform(0.15, 0.5)) for _ in range(n_cols)]
    for p in range(n_rows):  # every row coverable (one column drawn: replacing a column by
        if not any(p in c for c in cols):  # another plus p could uncover an earlier row)
            j = int(rng.integers(n_cols))
            cols[j] = np.union1d(cols[j], [p])
    assert all(any(p in c for c in cols) for p in range(n_rows))
    cols = [np.unique(c) for c in cols]
    ptr = np.concatenate([[0], np.cumsum([len(c) for c in cols])]).astype(np.int64)
    ind = np.concatenate(cols).astype(np.int64) if cols else np.empty(0, np.int64)
    return ptr, ind, n_rows


def _is_cover(ptr, ind, n, chosen):
    cov = np.zeros(n, bool)
    for c in chosen:
        cov[ind[ptr[c]:ptr[c + 1]]] = True
    return bool(cov.all())


def _brute_min(ptr, ind, n, cols=None):
    """Fewest columns (from ``cols``, default all) covering every row; None when none does."""
    cols = range(len(ptr) - 1) if cols is None else list(cols)
    for k in range(0, len(cols) + 1):
        for combo in itertools.combinations(cols, k):
            if _is_cover(ptr, ind, n, combo):
                return k
    return None


def _lp_value(ptr, ind, n):
    a = csc_matrix((np.ones(len(ind)), ind, ptr), shape=(n, len(ptr) - 1))
    res = linprog(np.ones(a.shape[1]), A_ub=-a, b_ub=-np.ones(n), bounds=(0, None),
                  method="highs")
    return res.fun


# ----------------------------------------------------------------------------- LP and fixing
@pytest.mark.parametrize("seed", range(25))
def test_lp_dual_is_a_bound_and_fixing_keeps_every_smaller_cover(seed):
    ptr, ind, n = _random_cover_instance(seed)
    opt = _brute_min(ptr, ind, n)
    lb, d = disk_cover.lp_dual(ptr, ind, n)
    assert lb <= _lp_value(ptr, ind, n) + 1e-7 <= opt + 1e-7
    assert (d >= -1e-12).all()
    # weak duality: every cover x has |x| >= lb + sum d_c x_c
    m = len(ptr) - 1
    for k in range(1, 5):
        for combo in itertools.combinations(range(m), k):
            if _is_cover(ptr, ind, n, combo):
                assert k >= lb + d[list(combo)].sum() - 1e-9
    # fixing for an incumbent of opt + 1 keeps a cover of size opt; for opt it keeps
    # no cover smaller than opt (none exists)
    for ub in (opt + 1, opt + 2):
        kept = np.flatnonzero(disk_cover.fix_by_reduced_cost(d, lb, ub))
        assert _brute_min(ptr, ind, n, kept) == opt
    kept = np.flatnonzero(disk_cover.fix_by_reduced_cost(d, lb, opt))
    best = _brute_min(ptr, ind, n, kept)
    assert best is None or best >= opt


# ----------------------------------------------------------------------------- SCIP
@pytest.mark.parametrize("proof", [False, True])
@pytest.mark.parametrize("seed", range(8))
def test_scip_finds_a_cover_smaller_than_its_start(seed, proof):
    # a start one or two above the optimum: SCIP must find the optimum and prove it (an
    # objective limit one too tight would report "infeasible" and prove the start instead);
    # with either settings (proof: no cuts, depth first)
    ptr, ind, n = _random_cover_instance(seed, n_rows=10, n_cols=16)
    opt = _brute_min(ptr, ind, n)
    start = list(range(len(ptr) - 1))  # every column: a cover
    for size in (opt + 1, opt + 2):
        some = next(c for k in [size] for c in itertools.combinations(range(len(ptr) - 1), k)
                    if _is_cover(ptr, ind, n, c))
        res = disk_cover._run_scip(ptr, ind, n, None, start=list(some), proof=proof)
        assert res["optimal"] and not res["infeasible"]
        assert len(res["sol"]) == opt and _is_cover(ptr, ind, n, res["sol"])
        assert res["bound"] == pytest.approx(opt)
    # an optimal start: "infeasible" (nothing smaller), which proves it
    best = next(c for c in itertools.combinations(range(len(start)), opt)
                if _is_cover(ptr, ind, n, c))
    res = disk_cover._run_scip(ptr, ind, n, None, start=list(best), proof=proof)
    assert res["infeasible"] and res["optimal"] and res["sol"] is None
    assert res["bound"] == opt


def test_scip_and_highs_prove_the_same_optima():
    rng = np.random.default_rng(7)
    for side, n in ((3.5, 40), (4.5, 70)):
        pts = rng.uniform(0, side, (n, 2))
        a = disk_cover.solve(pts, 1.0, solver="scip")
        b = disk_cover.solve(pts, 1.0, solver="highs")
        assert a.status is b.status is tp.Status.OPTIMAL
        assert a.cost == b.cost == a.bound == b.bound
        check_cover(a, pts, 1.0, name="ilp")


def test_scip_takes_per_poi_radii():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 5, (70, 2))
    radii = rng.uniform(0.6, 1.4, 70)
    a = tp.cover(pts, radii, method="ilp", solver="scip")  # checks coverage per radius
    b = tp.cover(pts, radii, method="ilp", solver="highs")
    assert a.status is b.status is tp.Status.OPTIMAL and a.cost == b.cost


def test_solver_is_validated():
    with pytest.raises(ValueError, match="solver.*'cplex'"):
        disk_cover.solve([[0, 0]], 1.0, solver="cplex")


# ----------------------------------------------------------------------------- time limits
def test_time_limit_at_every_check_returns_a_cover_and_a_bound():
    # a dense instance (not provable by the LP alone) and a deadline expiring at its k-th
    # check: during the candidate build, before the LP, before SCIP, or never
    pts = tp.Instance.paper(n=90, seed=4, side=5.0).pois
    opt = disk_cover.solve(pts, 1.0, solver="highs")
    statuses = set()
    for k in range(4, 10):
        res = tp.cover(pts, 1.0, method="ilp", time_limit=Deadline.after_checks(k))
        assert res.bound <= opt.cost <= res.cost
        assert (res.status is tp.Status.OPTIMAL) == (res.bound == res.cost)
        statuses.add(res.status)
    assert statuses == {tp.Status.OPTIMAL, tp.Status.TIME_LIMIT}


# ----------------------------------------------------------------------------- local search
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 3000))
def test_local_search_returns_a_cover_no_larger(seed, steps):
    ptr, ind, n = _random_cover_instance(seed, n_rows=12, n_cols=20)
    start = greedy_cover(ptr, ind, n)
    out = cover_search.improve(ptr, ind, n, start, steps=steps, seed=seed)
    assert _is_cover(ptr, ind, n, out)
    assert len(out) <= len(set(start.tolist()))
    assert len(out) >= _brute_min(ptr, ind, n)
    assert np.array_equal(out, cover_search.improve(ptr, ind, n, start, steps=steps, seed=seed))


def test_local_search_beats_greedy_on_a_dense_instance():
    from tourplan.cover.candidates import build

    pts = tp.Instance.paper(n=300, seed=9, side=12.0).pois
    cs = build(pts, 1.0)
    g = cs.comp_points()
    k = int(np.argmax([len(x) for x in g]))
    ptr, ind = cs.submatrix(k, g[k])
    start = greedy_cover(ptr, ind, len(g[k]))
    out = cover_search.improve(ptr, ind, len(g[k]), start, steps=50_000)
    assert _is_cover(ptr, ind, len(g[k]), out)
    assert len(out) < len(start)


def test_drop_redundant():
    # rows 0..3; column 2 = {0, 1, 2, 3} makes columns 0 = {0, 1} and 1 = {2} redundant
    ptr = np.array([0, 2, 3, 7])
    ind = np.array([0, 1, 2, 0, 1, 2, 3])
    assert cover_search.drop_redundant(ptr, ind, 4, [0, 1, 2]).tolist() == [2]


def test_a_scip_optimum_that_is_no_cover_proves_nothing(monkeypatch):
    # SCIP "proves" a one-column optimum that covers nothing useful: the recheck drops it,
    # and the incumbent must not be reported proven on SCIP's word
    pts = tp.Instance.paper(n=500, seed=202, side=15.0).pois  # LP bound 54.8, best found 57
    lie = {"sol": [0], "bound": 1.0, "optimal": True, "infeasible": False}
    monkeypatch.setattr(disk_cover, "_run_scip", lambda *a, **k: lie)
    res = disk_cover.solve(pts, 1.0)
    assert res.bound == 55 < res.cost
    assert res.status is tp.Status.TIME_LIMIT


def test_local_search_restarts_from_its_best_cover():
    # 500 POIs in 15 x 15 (seed 1014): the first round stops at 58 disks, a restart with a
    # fresh seed from that cover finds 57, the optimum (proven by SCIP)
    from tourplan.cover.candidates import build

    pts = tp.Instance.paper(n=500, seed=1014, side=15.0).pois
    cs = build(pts, 1.0)
    (g,) = cs.comp_points()
    ptr, ind = cs.submatrix(0, g)
    best = [np.sort(greedy_cover(ptr, ind, len(g)))]
    disk_cover._improve(0, ptr, ind, len(g), best, np.array([56]), Deadline.of(None))
    assert _is_cover(ptr, ind, len(g), best[0])
    assert len(best[0]) == 57


def test_scip_stops_at_a_deadline_on_any_clock():
    # SCIP's own limit counts CPU seconds; the deadline (here one that expires after a few
    # checks, whatever the clock) is checked after every LP and stops SCIP without raising
    from tourplan.cover.candidates import build

    pts = tp.Instance.paper(n=500, seed=1002, side=15.0).pois  # SCIP needs many LPs here
    cs = build(pts, 1.0)
    (g,) = cs.comp_points()
    ptr, ind = cs.submatrix(0, g)
    deadline = Deadline.after_checks(3)
    res = disk_cover._run_scip(ptr, ind, len(g), None, deadline=deadline, proof=True)
    # stopped at the first expired check (the 4th), or a few LPs later: where a CPU slice
    # ends in the search depends on the machine's speed, so the count may not be exact
    assert not res["optimal"] and 4 <= deadline.checks <= 8
    assert res["bound"] is None or res["bound"] <= 56  # the optimum


def test_scip_settings_follow_the_gap(monkeypatch):
    # the proof settings where the incumbent is within _PROOF_GAP of the LP bound, SCIP's
    # cuts and best-first search where the gap is larger
    pts = tp.Instance.paper(n=500, seed=1002, side=15.0).pois  # LP 54.5, optimum 56
    seen = []
    real = disk_cover._run_scip

    def spy(*args, **kwargs):
        seen.append(kwargs["proof"])
        return real(*args, **kwargs)

    monkeypatch.setattr(disk_cover, "_run_scip", spy)
    res = disk_cover.solve(pts, 1.0)
    assert seen == [True] and res.status is tp.Status.OPTIMAL and res.cost == 56
    monkeypatch.setattr(disk_cover, "_PROOF_GAP", 1.0)
    seen.clear()
    real = lambda *args, **kwargs: {"sol": None, "bound": None, "optimal": False,  # noqa: E731
                                    "infeasible": False}
    res = disk_cover.solve(pts, 1.0)
    assert seen == [False] and res.bound == 55 < res.cost == 56


def test_large_components_get_more_local_search():
    # 2,000 dense POIs: 400,000 steps with a patience of 150,000 stopped at 218 disks (seed
    # 45310, 30 x 30), four times as many found 216: steps and patience scale with n above 500,
    # less where a step costs more (3,000 POIs in 20 x 20: column size x row degree 4,365)
    assert disk_cover._search_steps(500, None) == disk_cover.SEARCH_STEPS
    assert disk_cover._search_steps(100, None) == 100_000  # 1000 n below that
    assert disk_cover._scale(2000, 43083, 4579) == 4.0  # dense 2,000 (9.4 x 21.5)
    assert disk_cover._scale(500, 10285, 1115) == 1.0
    assert disk_cover._scale(3000, 502803, 19305) == 1.0
    assert disk_cover._scale(4000, 2000, 1000) == 8.0  # sparse: more steps, each cheap
    assert disk_cover._search_steps(2000, None, 4.0) == 4 * disk_cover.SEARCH_STEPS
    assert disk_cover._search_steps(2000, 1.0, 4.0) == int(disk_cover._SEARCH_SHARE
                                                           / disk_cover._STEP_SECONDS)


def test_a_wide_gap_searches_on_until_its_share_of_the_time(monkeypatch):
    # the incumbent more than _PROOF_GAP above the LP bound under a time limit: rounds from
    # fresh seeds go on (improving or not) until 1 - _WIDE_SEARCH_SHARE of the time is left,
    # then SCIP; the cover stays a cover and SCIP's bound phase runs
    pts = tp.Instance.paper(n=500, seed=1002, side=15.0).pois  # LP 54.5, optimum 56
    now = [0.0]
    seeds, proofs = [], []
    real_improve = cover_search.improve

    def spy(*args, seed=0, **kwargs):
        seeds.append(seed)
        now[0] += 5.0  # each round takes 5 s of the fake clock
        if seed >= disk_cover.SEARCH_ROUNDS:  # the wide rounds: one real, the others keep
            if seed > disk_cover.SEARCH_ROUNDS:  # their start (fast)
                return np.asarray(args[3])
        return real_improve(*args, seed=seed, **kwargs)

    def no_scip(*args, **kwargs):
        proofs.append(kwargs["proof"])
        return {"sol": None, "bound": None, "optimal": False, "infeasible": False}

    monkeypatch.setattr(cover_search, "improve", spy)
    monkeypatch.setattr(disk_cover, "_run_scip", no_scip)
    monkeypatch.setattr(disk_cover, "_PROOF_GAP", 0.5)
    res = disk_cover.solve(pts, 1.0, time_limit=Deadline(100.0, clock=lambda: now[0]))
    first = [s for s in seeds if s < disk_cover.SEARCH_ROUNDS]
    wide = seeds[len(first):]
    # the wide phase starts with about 100 - 5 len(first) s left and stops at 30 % of that
    left = 100.0 - 5.0 * len(first)
    assert wide == list(range(disk_cover.SEARCH_ROUNDS, disk_cover.SEARCH_ROUNDS + len(wide)))
    assert len(wide) == int(np.ceil(disk_cover._WIDE_SEARCH_SHARE * left / 5.0))
    assert proofs == [False]
    assert res.cost >= 56 and res.bound == 55
    check_cover(res, pts, 1.0)


def test_scip_runs_in_slices_without_a_deadline_too(monkeypatch):
    # SoPlex does not see a Ctrl-C inside an LP solve (a 3,000-POI root LP ran on for minutes
    # after one) but stops at a slice's CPU limit: the cover's SCIP search, like the others,
    # goes through formulations._scip.optimize, in slices, with or without a deadline
    from formulations import _scip

    seen = []
    real = _scip.optimize

    def spy(model, deadline, *args, **kwargs):
        seen.append(deadline.limit())
        status = real(model, deadline, *args, **kwargs)
        seen.append(model.getParam("limits/time") <= model.getSolvingTime() + _scip.SLICE)
        return status

    monkeypatch.setattr(_scip, "optimize", spy)
    ptr, ind, n = _random_cover_instance(3)
    res = disk_cover._run_scip(ptr, ind, n, None)
    assert seen == [None, True]
    assert res["optimal"] and len(res["sol"]) == _brute_min(ptr, ind, n)


def test_a_ctrl_c_in_the_cover_search_raises_keyboard_interrupt(monkeypatch):
    # SIGINT at SCIP's first LP, no deadline: SCIP stops and the caller sees KeyboardInterrupt
    import os
    import signal

    from pyscipopt import SCIP_EVENTTYPE, Eventhdlr

    from formulations import _scip

    class CtrlC(Eventhdlr):
        def eventinit(self):
            self.model.catchEvent(SCIP_EVENTTYPE.LPSOLVED, self)

        def eventexec(self, event):
            os.kill(os.getpid(), signal.SIGINT)

    real = _scip.optimize

    def optimize(model, *args, **kwargs):
        model.includeEventhdlr(CtrlC(), "ctrl-c", "sends SIGINT at the first LP")
        return real(model, *args, **kwargs)

    monkeypatch.setattr(_scip, "optimize", optimize)
    pts = tp.Instance.paper(n=500, seed=1002, side=15.0).pois  # SCIP needs many LPs here
    from tourplan.cover.candidates import build

    cs = build(pts, 1.0)
    (g,) = cs.comp_points()
    ptr, ind = cs.submatrix(0, g)
    with pytest.raises(KeyboardInterrupt):
        disk_cover._run_scip(ptr, ind, len(g), None, proof=True)
