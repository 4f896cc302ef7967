"""Christofides at scale (issue 19, item 2): the Delaunay spanning tree, the sparse matching,
and the same tours as the dense path where it runs."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import tourplan as tp
from tourplan.distances import distances
from tourplan.geometry import distance_matrix
from tourplan.tour import christofides as C


def weight(D, edges):
    return float(D[edges[:, 0], edges[:, 1]].sum())


def is_spanning_tree(m, edges):
    if len(edges) != m - 1:
        return False
    parent = list(range(m))

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a
    for a, b in edges.tolist():
        ra, rb = root(a), root(b)
        if ra == rb:
            return False
        parent[ra] = rb
    return True


def is_tour(order, m):
    return order[0] == order[-1] == 0 and sorted(order[:-1].tolist()) == list(range(m))


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("m", [10, 200, 900])
def test_delaunay_tree_is_the_dense_prim_tree(seed, m):
    pts = np.random.default_rng(seed).uniform(-50, 50, (m, 2))
    D = distance_matrix(pts)
    dense = C.spanning_tree(D)
    for tree in (C.delaunay_spanning_tree(pts, D), C.delaunay_spanning_tree(pts)):
        assert np.array_equal(tree, dense)  # all distances differ: the same edges, same order


@settings(max_examples=40, deadline=None)
@given(arrays(np.int64, st.tuples(st.integers(3, 60), st.just(2)), elements=st.integers(-6, 6)),
       st.sampled_from(["euclidean", "tsplib"]))
def test_delaunay_tree_weight_on_grids_ties_and_duplicates(grid_pts, metric):
    pts = grid_pts.astype(float) * 3.0
    D, _ = distances(pts, metric)
    tree = C.delaunay_spanning_tree(pts, D)
    if tree is None:  # collinear (or qhull refuses): the caller's dense fallback
        return
    assert is_spanning_tree(len(pts), tree)
    assert weight(D, tree) == pytest.approx(weight(D, C.spanning_tree(D)), rel=1e-12, abs=1e-9)


def test_degenerate_triangulations_fall_back_to_the_dense_path():
    line = np.stack([np.arange(30.0), 2 * np.arange(30.0)], axis=1)
    assert C.delaunay_spanning_tree(line) is None
    assert C.delaunay_spanning_tree(line[:2]) is None
    res = C.christofides(None, points=line)
    dense = C.christofides(distance_matrix(line))
    assert np.array_equal(res.order, dense.order) and res.cost == pytest.approx(dense.cost)


@pytest.mark.parametrize("seed", range(4))
def test_tour_equals_the_dense_path(seed, monkeypatch):
    pts = np.random.default_rng(seed).uniform(0, 100, (400, 2))
    D = distance_matrix(pts)
    before = C.christofides(D)  # the dense path as it always was (no points)
    assert np.array_equal(C.christofides(D, points=pts).order, before.order)
    no_matrix = C.christofides(None, points=pts)
    assert np.array_equal(no_matrix.order, before.order)
    assert no_matrix.cost == pytest.approx(before.cost, rel=1e-12)
    monkeypatch.setattr(C, "DENSE_LIMIT", 0)  # the Delaunay tree with D's own values
    assert np.array_equal(C.christofides(D, points=pts).order, before.order)


def test_sparse_matching_is_perfect_and_exact_on_the_complete_graph():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 10, (60, 2))
    odd = np.sort(rng.choice(60, 40, replace=False))
    D = distance_matrix(pts)
    exact = C.min_weight_perfect_matching(D, odd)
    full = C.sparse_perfect_matching(pts, odd, k=39)  # the complete graph: a minimum one
    assert weight(D, full) == pytest.approx(weight(D, exact), rel=1e-9)
    for k, block in [(1, 2000), (3, 8), (12, 10), (2, 2)]:
        pairs = C.sparse_perfect_matching(pts, odd, k=k, block=block)
        assert sorted(pairs.ravel().tolist()) == odd.tolist()
        assert weight(D, pairs) >= weight(D, exact) - 1e-9


def test_sparse_matching_rejects_an_odd_count():
    with pytest.raises(ValueError, match="even count"):
        C.sparse_perfect_matching(np.zeros((3, 2)), np.arange(3))


def test_sparse_christofides_tour_is_valid_and_bounded():
    pts = np.random.default_rng(9).uniform(0, 100, (3000, 2))
    res = C.christofides(None, points=pts)  # 3000 points: > EXACT_MATCHING_LIMIT odd vertices
    assert is_tour(res.order, len(pts))
    tree = C.delaunay_spanning_tree(pts)
    lengths = np.hypot(*(pts[tree[:, 0]] - pts[tree[:, 1]]).T).sum()
    assert lengths < res.cost <= 2 * 1.5 * lengths  # a crude sanity band
    forced = C.christofides(None, points=pts[:300], matching="sparse")
    assert is_tour(forced.order, 300)


def test_matching_option_through_tp_tour():
    pts = np.random.default_rng(1).uniform(0, 10, (50, 2))
    a = tp.tour(pts, method="christofides")
    b = tp.tour(pts, method="christofides", matching="exact")
    assert np.array_equal(a.order, b.order)
    assert tp.tour(pts, method="christofides", matching="sparse").cost >= a.cost * 0.5
    with pytest.raises(ValueError, match="matching must be"):
        tp.tour(pts, method="christofides", matching="greedy")
    with pytest.raises(ValueError, match="needs points"):
        C.christofides(distance_matrix(pts), matching="sparse")
