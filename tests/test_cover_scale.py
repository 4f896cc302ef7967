"""FastCover+ at scale (issue 19, item 4): the one-pass tiled kernel (an array of tiles in a
small box, a hash table of tiles in a large one) gives exactly what the previous path
(cells sorted with ``np.unique``, ``(n, 4)`` neighbour ids) and the plain-Python reference
give: the same centres in the same order and the same assignment."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tourplan.cover import grid
from tourplan.cover.grid import (
    _fastcover_plus_arrays,
    _fastcover_plus_hashed,
    _fastcover_plus_hashed32,
    cell_size,
    fastcover_plus,
    fastcover_plus_reference,
)
from tourplan.geometry import coordinate_scale, coverage_tolerance


def assert_same(points, radius, centres, assignment):
    old_c, old_a = _fastcover_plus_arrays(points, radius)
    assert np.array_equal(centres, old_c)
    assert np.array_equal(assignment, old_a)
    assert centres.dtype == old_c.dtype and assignment.dtype == old_a.dtype


def hashed(points, radius, kernel=_fastcover_plus_hashed):
    s = cell_size(radius)
    lim = radius + coverage_tolerance(radius, coordinate_scale(points))
    return kernel(np.ascontiguousarray(points, float), s, lim * lim)


def boxes(rng, n, radius):
    """Dense, sparse (clusters over a huge box), negative, and on-cell-boundary points."""
    s = cell_size(radius)
    dense = rng.uniform(-20 * radius, 30 * radius, (n, 2))
    hubs = rng.uniform(-1e6, 1e6, (max(1, n // 50), 2)) * radius
    sparse = hubs[rng.integers(0, len(hubs), n)] + rng.uniform(-3, 3, (n, 2)) * radius
    lattice = rng.integers(-40, 40, (n, 2)) * s  # on cell corners
    edges = dense.copy()
    edges[:, 0] = np.round(edges[:, 0] / s) * s  # on vertical cell edges
    mixed = np.concatenate([dense[: n // 2], sparse[: n // 2]])
    return {"dense": dense, "sparse": sparse, "lattice": lattice, "edges": edges,
            "mixed": mixed, "duplicates": dense[np.arange(n) % 7]}


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("radius", [1.0, 0.37, 2.5e3])
def test_new_path_equals_previous_path(seed, radius):
    rng = np.random.default_rng(seed)
    for pts in boxes(rng, 3000, radius).values():
        res = fastcover_plus(pts, radius)
        assert_same(pts, radius, res.centres, res.assignment)
        # the hash-table kernels too, whatever the box (they serve large boxes only)
        assert_same(pts, radius, *hashed(pts, radius))
        assert_same(pts, radius, *hashed(pts, radius, _fastcover_plus_hashed32))


def test_both_kernels_are_used(monkeypatch):
    calls = []
    rng = np.random.default_rng(5)
    dense, sparse = boxes(rng, 2000, 1.0)["dense"], boxes(rng, 2000, 1.0)["sparse"]
    def spying(name):
        original = getattr(grid, name)

        def spy(*args):
            calls.append(name)
            return original(*args)
        return spy

    for kernel in ("_fastcover_plus_dense", "_fastcover_plus_hashed", "_fastcover_plus_hashed32"):
        monkeypatch.setattr(grid, kernel, spying(kernel))
    fastcover_plus(dense, 1.0)
    fastcover_plus(sparse, 1.0)
    huge = np.array([[0.0, 0.0], [1e12, -1e12], [3.0, 1.0]])  # tile indices beyond int32
    fastcover_plus(huge, 1.0)
    assert_same(huge, 1.0, *grid._fastcover_plus_points(huge, 1.0))
    assert calls == ["_fastcover_plus_dense", "_fastcover_plus_hashed32",
                     "_fastcover_plus_hashed", "_fastcover_plus_hashed"]


def test_hash_table_grows_past_many_tiles():
    # isolated points: one tile per point, far past the initial table and pool sizes
    rng = np.random.default_rng(2)
    pts = rng.permutation(np.arange(20_000)[:, None] * np.array([[97.0, -13.0]]))
    for kernel in (_fastcover_plus_hashed, _fastcover_plus_hashed32):
        centres, assignment = hashed(pts, 1.0, kernel)
        assert len(centres) == len(pts) and np.array_equal(assignment, np.arange(len(pts)))
        assert_same(pts, 1.0, centres, assignment)


def test_empty_and_single_point():
    c, a = grid._fastcover_plus_points(np.empty((0, 2)), 1.0)
    assert c.shape == (0, 2) and a.shape == (0,)
    res = fastcover_plus(np.array([[-1e9, 3e9]]), 1.0)
    assert_same(np.array([[-1e9, 3e9]]), 1.0, res.centres, res.assignment)


coords = st.floats(-1e4, 1e4, allow_nan=False, allow_subnormal=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coords, coords), min_size=1, max_size=80),
       st.sampled_from([0.5, 1.0, 3.0]), st.sampled_from([1.0, 1e5]))
def test_matches_reference_on_any_box(raw, radius, spread):
    # spread 1e5 puts the points in a box of ~10^18 cells: the hashed kernel
    pts = np.array(raw) * np.array([[spread, 1.0]])
    res = fastcover_plus(pts, radius)
    centres, assignment = fastcover_plus_reference(pts, radius)
    assert np.array_equal(res.centres, np.array(centres).reshape(-1, 2))
    assert res.assignment.tolist() == assignment
    assert_same(pts, radius, *hashed(pts, radius))
    assert_same(pts, radius, *hashed(pts, radius, _fastcover_plus_hashed32))
