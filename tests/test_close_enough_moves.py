"""The close-enough search's chain Or-opt, and stops that replace station detours."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan.deadline import Deadline
from tourplan.energy.leg import hop_limit, route_legs
from tourplan.relocation import close_enough as ce


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(20, 60), st.floats(0.3, 1.5))
def test_a_chain_or_opt_never_lengthens_the_tour_and_keeps_every_disk_met(seed, n, r):
    rng = np.random.default_rng(seed)
    C = rng.random((n, 2)) * 20
    R = np.full(n, r)
    dep = np.array([10.0, 10.0])
    neigh = ce._neighbours(C, ce._NEIGH)
    s = ce._perturb(ce._initial(C, R, dep, seed, Deadline.of(None)), C, R, dep, neigh, rng)
    before, disks = ce._length(s.P, s.k, dep), sorted(s.seq[:s.k])
    s.mark[:] = True
    ce._segment_or_opt(s.seq, s.k, s.P, C, R, s.active, dep, neigh, s.hint, s.mark, 3)
    assert ce._length(s.P, s.k, dep) <= before * (1 + 1e-12)
    assert sorted(s.seq[:s.k]) == disks  # the same turn points, reordered
    assert len(ce._unmet(s.seq, s.k, s.P, C, R, s.active, dep, s.hint)) == 0


def test_a_chain_or_opt_moves_a_misplaced_pair_reversed_into_place():
    # the tour goes out along y = 0 and back along y = 4; the pair of disks at (10, 4) and
    # (10.5, 4) sits in the way out: it belongs, reversed, between x = 12 and 9 on the way back
    xs = [0, 3, 6, 9, 12, 15, 18]
    C = np.array([*[(x, 0.0) for x in xs], *[(x, 4.0) for x in xs[::-1]],
                  (10.0, 4.0), (10.5, 4.0)])
    R = np.full(len(C), 0.1)
    dep = np.array([0.0, 2.0])
    seq = np.array([0, 1, 2, 3, 14, 15, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13], dtype=np.int64)
    P = C[seq].copy()
    mark = np.ones(len(C), dtype=np.bool_)
    active = np.ones(len(C), dtype=np.bool_)
    hint = np.full(len(C), -1, dtype=np.int64)
    before = ce._length(P, len(seq), dep)
    moved = ce._segment_or_opt(seq, len(seq), P, C, R, active, dep, ce._neighbours(C, 4), hint,
                               mark, 3)
    assert moved and ce._length(P, len(seq), dep) < before - 4.0
    assert "9,15,14,10" in ",".join(map(str, seq))


def _detoured():
    # the leg from the start to (5, 0) is longer than B = 4 and flies through the station
    # at (2.5, -3) (7.81 for 5); the POI at (2.5, 2.6) has its own location off the way
    # (served only by it): a stop in its disk on the way, and the tour past its old location
    pois = np.array([[5.0, 0.0], [2.5, 2.6], [4.0, 2.5], [1.5, 2.5]])
    inst = tp.Instance(pois=pois, radius=1.0, budget=4.0, start=np.zeros(2),
                       stations=np.array([[2.5, -3.0]]))
    X = pois.copy()
    return inst, X, np.arange(4), np.array([0, 1, 2, 3, 4, 0])


def test_a_stop_in_a_poi_disk_replaces_a_detour_through_a_station():
    inst, X, a, o = _detoured()
    hop = hop_limit(inst)
    before = route_legs(inst, np.vstack([inst.start, X]), o)
    assert before.cost > 18.3  # the detour
    Y, b, p = ce.detour_stops(inst, X, a, o, hop)
    after = route_legs(inst, np.vstack([inst.start, Y]), p)
    pts = np.vstack([inst.start, Y])[p]
    direct = np.hypot(*np.diff(pts, axis=0).T)
    assert direct.max() <= hop and after.cost == pytest.approx(direct.sum())  # no detour
    assert after.cost < before.cost - 4.0
    assert len(Y) == len(X)  # one stop in, the POI's own location out
    assert (np.hypot(*(Y[b] - inst.pois).T) <= inst.radius).all()
    assert set(b.tolist()) == set(range(len(Y)))  # every location serves a POI


def test_detour_stops_keep_the_input_where_nothing_is_shorter():
    inst, X, a, o = _detoured()
    alone = inst.replace(stations=np.empty((0, 2)))
    Y, b, p = ce.detour_stops(alone, X, a, o, hop_limit(alone))  # no stations: no detours
    assert np.array_equal(Y, X) and np.array_equal(p, o)
    # a station near the way (the leg routes 5.004 for 5), and the location of (2.5, 2.6)
    # serves (2.5, 3) too, so it stays: every stop would add more than the detour
    pois = np.vstack([inst.pois, [[2.5, 3.0]]])
    near = inst.replace(pois=pois, stations=np.array([[2.5, -0.1]]))
    a = np.r_[a, 1]
    Y, b, p = ce.detour_stops(near, X, a, o, hop_limit(near))
    assert np.array_equal(Y, X) and np.array_equal(p, o) and np.array_equal(b, a)


def test_an_untimed_relocation_gives_its_socp_steps_no_wall_clock_cap(monkeypatch):
    # the SOCP steps had a 5 s wall-clock cap even without a time limit: on a loaded
    # machine an untimed call stopped one early and returned another plan (seed 539789
    # of the paper's n = 200: 402.52, then 402.49 in the same process)
    import tourplan.relocation as relocation

    inst, X, a, o = _detoured()
    inst = inst.replace(stations=np.array([[2.5, -3.0], [6.0, 2.0], [0.5, 3.5]]))
    limits = []
    real = relocation.socp

    def spy(*args, time_limit=None, **kwargs):
        limits.append(time_limit)
        return real(*args, time_limit=time_limit, **kwargs)

    monkeypatch.setattr(relocation, "socp", spy)
    ce.cetsp(inst, X, a, o, model="leg", iterations=20)
    assert limits and all(t is None for t in limits)
    limits.clear()
    ce.cetsp(inst, X, a, o, model="leg", iterations=20, time_limit=60)
    assert limits and all(t is not None for t in limits)  # a limited call keeps its cap
