"""local-search's iterated local search: Metropolis acceptance, the best tour kept, kicks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tourplan.energy.budget import held_karp_cycle
from tourplan.tour import distances, tour, tour_length
from tourplan.tour.base import check_tour
from tourplan.tour.local_search import LS_TEMPERATURE, improve


def random_points(m, seed):
    return np.random.default_rng(seed).uniform(0, 10, size=(m, 2))


@settings(max_examples=15, deadline=None)
@given(st.integers(4, 50), st.integers(0, 2**32 - 1), st.sampled_from([0.0, 0.03, 0.5, 5.0]))
def test_tour_is_a_permutation_no_longer_than_its_descent(m, seed, temperature):
    """Whatever the temperature (5.0 accepts nearly every kick), the tour returned is a
    Hamiltonian cycle whose cost is its recomputed length and which is never longer than
    the plain descent (kicks=0) nor the greedy start: the best tour seen is kept."""
    pts = random_points(m, seed)
    D, _ = distances(pts)
    res = tour(pts, "local-search", seed=seed, temperature=temperature, kicks=10 * m)
    check_tour(res.order, m, "local-search")
    assert res.cost == pytest.approx(tour_length(D, res.order), rel=1e-12)
    descent = tour(pts, "local-search", kicks=0)
    assert res.cost <= descent.cost + 1e-9
    assert res.cost <= tour(pts, "greedy").cost + 1e-9


def test_hot_walk_returns_the_best_tour():
    """At a high temperature the walk ends far above its best; the best is returned."""
    pts = random_points(100, 11)
    D, _ = distances(pts)
    cold = improve(D, "greedy", points=pts, moves="2-opt+or-3opt", kicks=1000, seed=4)
    hot = improve(D, "greedy", points=pts, moves="2-opt+or-3opt", kicks=1000, seed=4,
                  temperature=20.0)
    descent = improve(D, "greedy", points=pts, moves="2-opt+or-3opt")
    assert tour_length(D, hot) <= tour_length(D, descent) + 1e-9
    assert tour_length(D, cold) <= tour_length(D, descent) + 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_small_instances_reach_the_held_karp_optimum(seed):
    """On 9-12 locations the default local search finds the optimum (Held-Karp DP)."""
    m = 9 + seed % 4
    pts = random_points(m, 100 + seed)
    D, _ = distances(pts)
    res = tour(pts, "local-search", seed=seed)
    assert res.cost == pytest.approx(held_karp_cycle(D), rel=1e-9)


@pytest.mark.parametrize("temperature", [0.0, LS_TEMPERATURE, 1.0])
def test_dense_and_coordinate_paths_identical_with_temperature(temperature):
    pts = random_points(200, 8)
    D, _ = distances(pts)
    opts = dict(moves="2-opt+or-3opt", kicks=1500, seed=5, neighbours=8, segment=200,
                temperature=temperature)
    dense = improve(D, "greedy", points=pts, **opts)
    coords = improve(None, "greedy", points=pts, **opts)
    assert np.array_equal(dense, coords)
    again = improve(None, "greedy", points=pts, **opts)
    assert np.array_equal(coords, again)  # deterministic for a seed


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_temperature_is_checked(bad):
    with pytest.raises(ValueError, match="temperature"):
        tour(random_points(20, 1), "local-search", temperature=bad)
