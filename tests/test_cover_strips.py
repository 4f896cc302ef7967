"""The strip (Lagrangian-decomposition) lower bound of the exact disk cover: never above the
optimum, never below the LP bound, and used by the wide-gap phase of ``disk_cover.solve``."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from formulations import _cover_strips, disk_cover
from tests.test_disk_cover_exact import _brute_min, _random_cover_instance
from tourplan.cover import check_cover
from tourplan.cover.candidates import build
from tourplan.deadline import Deadline


def _instance(seed, n_rows, n_cols):
    """A random set cover (``_random_cover_instance``: CSR of columns, every row coverable)
    with a random x per row."""
    ptr, ind, n = _random_cover_instance(seed, n_rows, n_cols)
    rng = np.random.default_rng([seed, 1])
    pts = np.column_stack([rng.uniform(0, 10, n), np.zeros(n)])
    return ptr, ind, n, pts


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), n_rows=st.integers(2, 10), n_cols=st.integers(2, 12),
       width=st.sampled_from([1.5, 2.5, 4.0, 20.0]))
def test_the_strip_bound_is_at_most_the_optimum_and_at_least_the_lp(seed, n_rows, n_cols, width):
    # any partition of the rows into strips gives a valid bound (the proof in the module's
    # docstring): against brute force on random set covers, every strip solved exactly
    ptr, ind, n, pts = _instance(seed, n_rows, n_cols)
    y, d = disk_cover._lp_duals(ptr, ind, n)
    w = _cover_strips.natural_split(ptr, ind, _cover_strips.strips_of(pts, width), y, d)
    assert np.all(w >= 0) and np.all(w.sum(axis=1) <= 1 + 1e-12)
    bound = _cover_strips.strip_bound(ptr, ind, pts, y, d, deadline=Deadline.of(None),
                                      width=width)
    opt = _brute_min(ptr, ind, n)
    assert y.sum() - 1e-4 <= bound <= opt + 1e-9


def test_a_split_above_the_cost_is_caught():
    # the check above can fail: giving every strip a disk's full cost (no split) "bounds"
    # above the brute-force optimum on some of these instances
    wrong = 0
    for seed in range(40):
        ptr, ind, n, pts = _instance(seed, 8, 10)
        strip = _cover_strips.strips_of(pts, 2.5)
        m = len(ptr) - 1
        touch = np.zeros((m, strip.max() + 1))
        np.add.at(touch, (np.repeat(np.arange(m), np.diff(ptr)), strip[ind]), 1.0)
        full = sum(_cover_strips._strip_scip(ptr, ind, strip == j, (touch[:, j] > 0) * 1.0,
                                             None, Deadline.of(None))
                   for j in range(touch.shape[1]))
        wrong += full > _brute_min(ptr, ind, n) + 1e-9
    assert wrong > 0


def test_the_strip_bound_of_a_dense_instance_lies_between_lp_and_optimum():
    # 500 POIs in 15 x 15 (seed 1002: LP 54.5, optimum 56, proven by SCIP), strips 5 wide
    pts = tp.Instance.paper(n=500, seed=1002, side=15.0).pois
    cs = build(pts, 1.0)
    g = cs.comp_points()[0]
    assert len(g) == len(cs.points)
    ptr, ind = cs.submatrix(0, g)
    y, d = disk_cover._lp_duals(ptr, ind, len(g))
    bound = _cover_strips.strip_bound(ptr, ind, cs.points[g], y, d, width=5.0,
                                      deadline=Deadline.of(None))
    assert y.sum() - 1e-4 <= bound <= 56


def test_strips_of_cuts_equal_widths():
    pts = np.column_stack([np.linspace(0, 30, 61), np.zeros(61)])
    strip = _cover_strips.strips_of(pts, 8.0)  # 30 / 8 rounds to 4 strips of 7.5
    assert strip.min() == 0 and strip.max() == 3
    assert np.array_equal(np.bincount(strip), [15, 15, 15, 16])
    assert np.all(_cover_strips.strips_of(pts[:1], 8.0) == 0)


@pytest.mark.parametrize("strips, threads", [(True, 1), (True, 2), (False, 1), (False, 2)])
def test_a_wide_gap_on_a_wide_component_runs_the_strip_bound(monkeypatch, strips, threads):
    # the wide-gap phase (gap above _PROOF_GAP, a time limit) runs the strip bound on a
    # component at least _STRIP_MIN strips wide; its rounded bound enters the result.  With
    # two threads the strips run off the main thread (beside the local search), with one on it
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 1, (300, 2)) * [20.0, 5.0]
    calls = []
    real = _cover_strips.strip_bound

    def spy(*args, **kwargs):
        calls.append(kwargs["until"])
        assert (threading.current_thread() is threading.main_thread()) == (threads == 1)
        assert (kwargs.get("halt") is None) == (threads == 1)
        return real(*args, **kwargs)

    monkeypatch.setattr(disk_cover, "strip_bound", spy)
    monkeypatch.setattr(disk_cover, "_PROOF_GAP", 0.0)
    monkeypatch.setattr(disk_cover, "_run_scip", lambda *a, **k: {
        "sol": None, "bound": None, "optimal": False, "infeasible": False})
    if not strips:
        monkeypatch.setattr(disk_cover, "_STRIP_MIN", 4)  # 20 < 4 x 6: too narrow
    res = disk_cover.solve(pts, 1.0, time_limit=Deadline(30.0, clock=lambda: 0.0),
                           threads=threads)
    check_cover(res, pts, 1.0)
    lp = disk_cover.lower_bound(pts, 1.0).value
    assert len(calls) == (1 if strips else 0)
    if strips:
        assert calls[0] == pytest.approx((1 - disk_cover._STRIP_SHARE) * 30.0)
    assert lp <= res.bound <= res.cost


def test_the_strips_off_the_main_thread_give_the_same_bound():
    # SCIP without the GIL on its wall clock, in a thread, solves every strip as on the main
    # thread (no limit: each to optimality); with the halt set no strip runs and each counts
    # its share of the LP bound
    pts = tp.Instance.paper(n=250, seed=3, side=10.6).pois  # LP 28.75, strips 28.93
    cs = build(pts, 1.0)
    g = cs.comp_points()[0]
    assert len(g) == len(cs.points)
    ptr, ind = cs.submatrix(0, g)
    y, d = disk_cover._lp_duals(ptr, ind, len(g))
    args = (ptr, ind, cs.points[g], y, d)
    main = _cover_strips.strip_bound(*args, width=5.0, deadline=Deadline.of(None))
    halt = threading.Event()
    out = {}
    worker = threading.Thread(target=lambda: out.update(b=_cover_strips.strip_bound(
        *args, width=5.0, deadline=Deadline.of(None), halt=halt)))
    worker.start()
    worker.join()
    assert out["b"] == pytest.approx(main, abs=1e-6)
    assert main > y.sum() + 0.1  # the strips' integrality gaps count
    halt.set()
    stopped = _cover_strips.strip_bound(*args, width=5.0, deadline=Deadline.of(None), halt=halt)
    assert stopped == pytest.approx(y.sum(), abs=1e-4)


def test_a_ctrl_c_in_the_local_search_stops_the_strips(monkeypatch):
    # KeyboardInterrupt in the main thread's search sets the halt: the strip thread ends
    # within a slice of SCIP and the interrupt reaches the caller
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 1, (300, 2)) * [20.0, 5.0]
    seen = []
    real = _cover_strips.strip_bound

    def spy(*args, **kwargs):
        seen.append(kwargs["halt"])
        return real(*args, **kwargs)

    def interrupted(*args, until=None, **kwargs):
        if until is not None:
            raise KeyboardInterrupt

    monkeypatch.setattr(disk_cover, "strip_bound", spy)
    monkeypatch.setattr(disk_cover, "_improve", interrupted)
    monkeypatch.setattr(disk_cover, "_PROOF_GAP", 0.0)
    before = threading.active_count()
    with pytest.raises(KeyboardInterrupt):
        disk_cover.solve(pts, 1.0, time_limit=Deadline(30.0, clock=lambda: 0.0), threads=2)
    assert len(seen) == 1 and seen[0].is_set()
    assert threading.active_count() == before
