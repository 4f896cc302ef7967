"""The close-enough relocation in the leg model: service stops that split long legs."""

import numpy as np
import pytest

import tourplan as tp
from tourplan.energy.leg import hop_limit, route_legs
from tourplan.relocation.close_enough import (
    CetspTour,
    bridge_remote_legs,
    locations_of,
    split_long_legs,
)


def _corridor(budget=3.5):
    # a far POI at (10, 0) and pairs of POIs beside the line to it: the close-enough tour
    # goes out and back along the line, every pair's disk met by both legs
    pairs = [(x, y) for x, s in ((2.0, 1), (4.0, -1), (6.0, 1), (8.0, -1))
             for y in (0.9 * s, 0.85 * s)]
    pois = np.array([*pairs, (10.0, 0.0)])
    return tp.Instance(pois=pois, radius=1.0, budget=budget, start=np.zeros(2))


def _legs(inst, X, order):
    pts = np.vstack([inst.start, X])[order]
    return np.hypot(*np.diff(pts, axis=0).T)


def test_stops_on_long_legs_bring_every_leg_within_the_hop_limit():
    inst = _corridor()
    tour = CetspTour([8], np.array([[9.1, 0.0]]), 18.2)
    X, a, o = locations_of(inst, tour)
    assert set(a.tolist()) == set(range(len(X)))
    assert _legs(inst, X, o).max() > hop_limit(inst)  # the way back is one 9-long leg
    Y, b, p = split_long_legs(inst, X, a, o, hop_limit(inst))
    legs = _legs(inst, Y, p)
    assert legs.max() <= hop_limit(inst)
    # the stops are on the legs: no length added
    assert legs.sum() == pytest.approx(_legs(inst, X, o).sum(), rel=1e-12)
    assert (np.hypot(*(Y[b] - inst.pois).T) <= inst.radius).all()
    assert set(b.tolist()) == set(range(len(Y)))  # every location serves a POI


def test_a_leg_no_disk_can_split_is_left_to_the_stations():
    inst = _corridor()
    X = np.array([[9.0, 0.0]])
    a = np.full(inst.n, 0)
    o = np.array([0, 1, 0])
    far = inst.replace(pois=np.array([[10.0, 0.0]]))  # no POI beside the line
    Y, b, p = split_long_legs(far, X, a[:1], o, hop_limit(far))
    assert np.array_equal(Y, X) and np.array_equal(p, o)


def test_the_leg_model_plan_flies_the_close_enough_tour_out_and_back():
    # without the stops the close-enough tour cannot be routed (no stations): the relocation
    # fell back to the SOCP relocation of the cover's locations, a longer plan
    inst = _corridor()
    p = tp.plan(inst, cover="fastcover+", tour="greedy", energy="leg", relocate="cetsp",
                relocate_options={"iterations": 30}, seed=0)
    assert tp.simulate(p, "leg").feasible
    assert p.length <= 18.0 + 1e-6  # out to the disk of (10, 0) and back


def test_a_remote_location_gets_a_stop_with_a_station_within_reach():
    # (9, 0) has no station within B = 4, and the leg back to the start is 9 long: the
    # leg model cannot route it; a stop in the disk of one of the pair at (6, 2) (whose
    # location serves the other too) is within B of it and of the station at (3.5, 1)
    pois = np.array([[10.0, 0.0], [6.0, 2.0], [6.1, 2.0]])
    inst = tp.Instance(pois=pois, radius=1.0, budget=4.0, start=np.zeros(2),
                       stations=np.array([[0.0, 1.0], [3.5, 1.0]]))
    X = np.array([[6.05, 1.5], [9.0, 0.0]])
    a = np.array([1, 0, 0])
    o = np.array([0, 1, 2, 0])
    hop = hop_limit(inst)
    with pytest.raises(tp.InfeasibleError):
        route_legs(inst, np.vstack([inst.start, X]), o)
    Y, b, p = bridge_remote_legs(inst, X, a, o, hop)
    assert len(Y) == 3 and set(b.tolist()) == {0, 1, 2}
    assert (np.hypot(*(Y[b] - pois).T) <= inst.radius).all()
    routed = route_legs(inst, np.vstack([inst.start, Y]), p)
    assert np.isfinite(routed.cost)
    # without stations nothing can help: the input comes back
    alone = inst.replace(stations=np.empty((0, 2)))
    Z, c, q = bridge_remote_legs(alone, X, a, o, hop)
    assert np.array_equal(Z, X) and np.array_equal(q, o)
