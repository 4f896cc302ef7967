"""Exact unit disk cover (formulations.disk_cover) and its candidate centres."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from formulations import disk_cover
from tourplan.cover import candidates as cand
from tourplan.cover import check_cover
from tourplan.deadline import Deadline
from tourplan.geometry import coverage_tolerance

DATA = Path(__file__).parent / "data" / "known_cover.json"
KNOWN = json.loads(DATA.read_text())["cover"]


# ----------------------------------------------------------------------------- brute force
def _masks(points, centres, radius, tol=0.0):
    """Distinct non-empty bitmasks of the points each centre covers (|p - c| <= r + tol)."""
    out = set()
    for cx, cy in centres:
        m = 0
        for i, (x, y) in enumerate(points):
            if math.hypot(x - cx, y - cy) <= radius + tol:
                m |= 1 << i
        if m:
            out.add(m)
    return out


def _min_cover(masks, n):
    """Fewest masks whose union is all n points (DP over subsets); inf if impossible."""
    full = (1 << n) - 1
    best = [math.inf] * (full + 1)
    best[0] = 0
    for s in range(full + 1):
        if best[s] == math.inf:
            continue
        for m in masks:
            t = s | m
            if best[s] + 1 < best[t]:
                best[t] = best[s] + 1
    return best[full]


def _brute_candidates(points, radius):
    """Plain-Python candidate centres: the points, and both circles through every close pair."""
    out = [tuple(p) for p in points]
    for (ax, ay), (bx, by) in itertools.combinations(points, 2):
        d = math.hypot(bx - ax, by - ay)
        if d == 0 or d > 2 * radius:
            continue
        h = math.sqrt(max(radius * radius - d * d / 4, 0.0))
        mx, my = (ax + bx) / 2, (ay + by) / 2
        ux, uy = -(by - ay) / d, (bx - ax) / d
        out += [(mx + h * ux, my + h * uy), (mx - h * ux, my - h * uy)]
    return out


def _grid_min(points, radius, step, cover_radius):
    lo = points.min(axis=0) - radius
    hi = points.max(axis=0) + radius
    xs = np.arange(lo[0], hi[0] + step, step)
    ys = np.arange(lo[1], hi[1] + step, step)
    g = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    d = np.hypot(g[:, None, 0] - points[None, :, 0], g[:, None, 1] - points[None, :, 1])
    inside = d <= cover_radius
    weights = 1 << np.arange(len(points), dtype=np.int64)
    masks = set((inside * weights).sum(axis=1).tolist()) - {0}
    return _min_cover(masks, len(points))


def _covers(points, radius, res):
    check_cover(res, np.asarray(points, float), radius, name=res.method)


# ----------------------------------------------------------------------------- known optima
@pytest.mark.parametrize("case", KNOWN, ids=[f"known{i}" for i in range(len(KNOWN))])
def test_known_optima(case):
    pts, r, opt = np.array(case["points"]), case["radius"], case["optimum"]
    res = disk_cover.solve(pts, r)
    assert res.status is tp.Status.OPTIMAL
    assert res.cost == opt and res.bound == opt and res.gap == 0
    _covers(pts, r, res)
    lp = disk_cover.lower_bound(pts, r, method="lp")
    pk = disk_cover.lower_bound(pts, r, method="packing")
    assert pk <= lp <= opt


# ----------------------------------------------------------------------------- tiny instances
def _tiny(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 9))
    side = float(rng.uniform(1.0, 4.0))
    return np.round(rng.uniform(0, side, (n, 2)), 3), 1.0


@pytest.mark.parametrize("seed", range(40))
def test_tiny_equals_brute_force_over_candidates(seed):
    pts, r = _tiny(seed)
    res = disk_cover.solve(pts, r)
    tol = coverage_tolerance(r, float(np.abs(pts).max()))
    brute = _min_cover(_masks(pts.tolist(), _brute_candidates(pts.tolist(), r), r, tol), len(pts))
    assert res.status is tp.Status.OPTIMAL
    assert res.cost == brute == res.bound


def test_tiny_equals_fine_grid_minimum():
    """Grid centres (step s) sandwich the optimum: grid(r + s/sqrt2) <= OPT <= grid(r)."""
    step = 0.02
    pinned = 0
    for seed in range(30):
        pts, r = _tiny(1000 + seed)
        ilp = disk_cover.solve(pts, r).cost
        upper = _grid_min(pts, r, step, r)
        lower = _grid_min(pts, r, step, r + step / math.sqrt(2))
        assert lower <= ilp <= upper
        if lower == upper:
            pinned += 1
            assert ilp == upper
    assert pinned >= 20  # the comparison must be meaningful, not vacuous


# ----------------------------------------------------------------------------- boundaries
def test_points_exactly_on_boundaries():
    # two points exactly 2r apart share one disk (the midpoint candidate)
    assert disk_cover.solve([[0, 0], [2, 0]], 1.0).cost == 1
    assert disk_cover.solve([[0, 0], [2, 0], [4, 0]], 1.0).cost == 2
    # three points on one circle of radius r (an inscribed equilateral triangle)
    a = np.array([0, 2 * np.pi / 3, 4 * np.pi / 3]) + 0.3
    tri = np.c_[np.cos(a), np.sin(a)] * 2.5 + [7.0, -3.0]
    res = disk_cover.solve(tri, 2.5)
    assert res.cost == 1
    _covers(tri, 2.5, res)
    # a square of side sqrt(2) r: its four corners lie on one circle of radius r
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) * math.sqrt(2)
    assert disk_cover.solve(sq, 1.0).cost == 1
    # just beyond 2r (more than the tolerance) they are two
    assert disk_cover.solve([[0, 0], [2 + 1e-6, 0]], 1.0).cost == 2


def test_coverage_tolerance_is_the_documented_one():
    r = 1.0
    pts = np.array([[0.0, 0.0], [5.0, 0.0]])
    tol = cand.pois_tolerance(pts, r)
    assert tol == coverage_tolerance(r, 5.0)
    centres = np.array([[r + 0.5 * tol, 0.0], [r + 2 * tol, 0.0]])
    ptr, ind = cand.cover_lists(pts, centres, r, tol)
    assert ind[ptr[0]:ptr[1]].tolist() == [0]
    assert ind[ptr[1]:ptr[2]].tolist() == []


# ----------------------------------------------------------------------------- reductions
def test_domination_keeps_a_superset_of_every_candidate():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 6, (60, 2))
    full = cand.build(pts, 1.0, reduce=False)
    red = cand.build(pts, 1.0)
    assert len(red.centres) < len(full.centres)
    kept = [set(red.indices[red.indptr[c]:red.indptr[c + 1]]) for c in range(len(red.centres))]
    for c in range(len(full.centres)):
        s = set(full.indices[full.indptr[c]:full.indptr[c + 1]])
        assert any(s <= k for k in kept)
    # no kept set is contained in another kept set
    for i, j in itertools.permutations(range(len(kept)), 2):
        assert not kept[i] <= kept[j]


def test_components_are_independent():
    rng = np.random.default_rng(4)
    pts = np.concatenate([rng.uniform(0, 3, (20, 2)), rng.uniform(20, 23, (20, 2)),
                          [[50.0, 50.0]]])
    cs = cand.build(pts, 1.0)
    assert cs.n_components >= 3
    for c in range(len(cs.centres)):
        cov = cs.indices[cs.indptr[c]:cs.indptr[c + 1]]
        assert len(set(cs.labels[cov])) == 1
        k = cs.labels[cov[0]]
        assert cs.comp_cands[k] <= c < cs.comp_cands[k + 1]
    # the component graph joins exactly the pairs at most 2r apart
    d = np.hypot(*(cs.points[:, None] - cs.points[None]).transpose(2, 0, 1))
    same = cs.labels[:, None] == cs.labels[None]
    assert same[d <= 2.0].all()
    total = sum(disk_cover.solve(pts[cs.labels[cs.inverse] == k], 1.0).cost
                for k in range(cs.n_components))
    assert disk_cover.solve(pts, 1.0).cost == total


def test_duplicate_points():
    pts = np.array([[0, 0], [0, 0], [0.5, 0], [3, 3], [3, 3], [0, 0]], float)
    res = disk_cover.solve(pts, 1.0)
    assert res.cost == 2 and res.status is tp.Status.OPTIMAL
    assert res.assignment.shape == (6,)
    assert res.assignment[0] == res.assignment[1] == res.assignment[5]
    _covers(pts, 1.0, res)


# ----------------------------------------------------------------------------- invariance
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), angle=st.floats(0, 2 * np.pi),
       shift=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)))
def test_invariant_under_rotation_and_translation(seed, angle, shift):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-4, 4, (int(rng.integers(5, 60)), 2))
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved = pts @ rot.T + np.array(shift)
    a, b = disk_cover.solve(pts, 1.0), disk_cover.solve(moved, 1.0)
    assert a.status is b.status is tp.Status.OPTIMAL
    assert a.cost == b.cost
    _covers(moved, 1.0, b)


# ----------------------------------------------------------------------------- bounds
@pytest.mark.parametrize("seed", range(6))
def test_bounds_below_optimum(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 200))
    side = float(rng.uniform(5, 20))
    pts = rng.uniform(0, side, (n, 2))
    res = disk_cover.solve(pts, 1.0)
    assert res.status is tp.Status.OPTIMAL
    lp = disk_cover.lower_bound(pts, 1.0, method="lp")
    pk = disk_cover.lower_bound(pts, 1.0, method="packing")
    assert pk <= lp <= res.cost
    assert float(lp).is_integer() and float(pk).is_integer()


def test_packing_points_are_pairwise_far():
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 10, (300, 2))
    cs = cand.build(pts, 1.0)
    chosen = cs.points[disk_cover.packing(cs)]
    d = np.hypot(*(chosen[:, None] - chosen[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert d.min() > 2.0
    assert len(chosen) == disk_cover.lower_bound(pts, 1.0, method="packing")


# ----------------------------------------------------------------------------- time limit
@pytest.fixture
def compiled():
    """Compile (or load) the numba kernels first, so a cold cache does not eat the limits."""
    pts = np.random.default_rng(5).uniform(0, 6, (60, 2))
    disk_cover.solve(pts, 1.0, time_limit=5.0)
    disk_cover.lower_bound(pts, 1.0, method="packing")


def test_time_limit_returns_valid_cover_and_bound(compiled):
    rng = np.random.default_rng(0)
    pts = rng.uniform(-12, 12, (1300, 2))  # dense: not provable in a fraction of a second
    # a deadline that expires at its first, second or fourth check, and a short real one
    for limit in (Deadline.after_checks(0), Deadline.after_checks(1), Deadline.after_checks(3),
                  0.5):
        res = tp.cover(pts, 1.0, method="ilp", time_limit=limit)  # checks coverage too
        assert res.status is tp.Status.TIME_LIMIT
        assert 1 <= res.bound < res.cost
        assert res.gap > 0
        _covers(pts, 1.0, res)
    assert res.bound >= disk_cover.lower_bound(pts, 1.0, method="packing")


def test_time_limit_is_kept_even_where_highs_overruns(compiled, monkeypatch):
    # dense: HiGHS's root cut separation alone can outlast a short limit, so the worker is
    # killed at the deadline; here a worker that never answers stands in for it (no timing:
    # the worker must end by the kill, and the solve must still return a cover and a bound)
    import signal
    import subprocess

    made = []

    class Spy(subprocess.Popen):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(subprocess, "Popen", Spy)
    monkeypatch.setattr(disk_cover, "_WORKER_CMD",
                        "import signal, sys; sys.stdin.buffer.read(); signal.pause()")
    pts = tp.Instance.paper(n=2000, seed=1, side=30.0).pois
    # a clock that stands still until the worker starts: the candidate build, however slow
    # on a loaded machine, leaves the worker its 4 s (which the worker spends asleep)
    res = disk_cover.solve(pts, 1.0, time_limit=Deadline(4.0, clock=lambda: 0.0),
                           solver="highs")
    assert len(made) == 1 and made[0].returncode == -signal.SIGKILL
    assert res.status is tp.Status.TIME_LIMIT and res.bound < res.cost
    _covers(pts, 1.0, res)


def test_time_limited_solve_matches_unlimited():
    # the worker-process path (time limit) proves the same optimum as the in-process one
    pts = tp.Instance.paper(n=1000, seed=2).pois
    a = disk_cover.solve(pts, 1.0)
    b = disk_cover.solve(pts, 1.0, time_limit=60)
    assert a.status is b.status is tp.Status.OPTIMAL
    assert a.cost == b.cost == b.bound
    _covers(pts, 1.0, b)


def test_deterministic():
    rng = np.random.default_rng(11)
    pts = rng.uniform(0, 15, (300, 2))
    a, b = disk_cover.solve(pts, 1.0), disk_cover.solve(pts, 1.0)
    assert np.array_equal(a.centres, b.centres)
    assert np.array_equal(a.assignment, b.assignment)


# ----------------------------------------------------------------------------- API
def test_registered_and_validated():
    assert "ilp" in tp.COVER_METHODS
    res = tp.cover([[0, 0], [1, 1]], 1.0, method="ilp")
    assert res.method == "ilp" and res.cost == 1 and res.status is tp.Status.OPTIMAL
    for bad in ([[0, np.nan]], [], [[1, 2, 3]]):
        with pytest.raises(ValueError, match="points"):
            disk_cover.solve(bad, 1.0)
    with pytest.raises(ValueError, match="radius"):
        disk_cover.solve([[0, 0]], 0.0)
    with pytest.raises(ValueError, match="time_limit"):
        disk_cover.solve([[0, 0]], 1.0, time_limit=-1)
    with pytest.raises(ValueError, match="packing"):
        disk_cover.lower_bound([[0, 0]], 1.0, method="nope")
    with pytest.raises(ValueError, match="radius"):
        disk_cover.lower_bound([[0, 0]], -1.0)
    with pytest.raises(TypeError):
        disk_cover.solve([[0, 0]], 1.0, bogus=3)
    assert disk_cover.lower_bound([[0, 0]], 1.0) == 1.0
