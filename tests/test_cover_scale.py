"""The grid covers at scale (issue 19, item 4): one compiled pass (a bitmap and an id array in
a small box, a hash table of occupied cells in a large one, wide keys in a box of more than
2^62 cells, prefetching or not) gives exactly what the previous paths (cells sorted with
``np.unique``) and the plain-Python reference give: the same centres in the same order and
the same assignment, for FastCover+ and FastCover."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tourplan.cover import grid
from tourplan.cover.grid import (
    _fastcover_arrays,
    _fastcover_plus_arrays,
    _grid_points,
    cell_size,
    fastcover,
    fastcover_plus,
    fastcover_plus_reference,
)

MODES = ["bitmap", "table", "wide"]


def assert_same(got, want):
    for g, w in zip(got, want, strict=True):
        g, w = np.asarray(g), np.asarray(w)
        assert np.array_equal(g, w.reshape(g.shape) if w.size == g.size else w)
    assert got[0].dtype == np.float64 and got[1].dtype == np.int64


def yardstick(points, radius, plus):
    return (_fastcover_plus_arrays if plus else _fastcover_arrays)(points, radius)


def boxes(rng, n, radius):
    """Dense, sparse (clusters over a huge box), negative, on-cell-boundary, far-offset and
    duplicated points."""
    s = cell_size(radius)
    dense = rng.uniform(-20 * radius, 30 * radius, (n, 2))
    hubs = rng.uniform(-1e6, 1e6, (max(1, n // 50), 2)) * radius
    sparse = hubs[rng.integers(0, len(hubs), n)] + rng.uniform(-3, 3, (n, 2)) * radius
    lattice = rng.integers(-40, 40, (n, 2)) * s  # on cell corners
    edges = dense.copy()
    edges[:, 0] = np.round(edges[:, 0] / s) * s  # on vertical cell edges
    mixed = np.concatenate([dense[: n // 2], sparse[: n // 2]])
    return {"dense": dense, "sparse": sparse, "lattice": lattice, "edges": edges,
            "mixed": mixed, "offset": dense + 1e7 * radius, "negative": lattice - 1e7 * radius,
            "duplicates": dense[np.arange(n) % 7]}


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("radius", [1.0, 0.37, 2.5e3])
def test_one_pass_equals_previous_paths(seed, radius):
    rng = np.random.default_rng(seed)
    for name, pts in boxes(rng, 3000, radius).items():
        for plus in (True, False):
            want = yardstick(pts, radius, plus)
            res = (fastcover_plus if plus else fastcover)(pts, radius)
            assert_same((res.centres, res.assignment), want)
            for mode in MODES if name not in ("sparse", "mixed") else MODES[1:]:
                for ahead in (0, 1, 16):
                    assert_same(_grid_points(pts, radius, plus, ahead, mode), want)


def test_layout_follows_the_box(monkeypatch):
    seen = []
    bitmap, table = grid._decide_bitmap, grid._decide_table

    def spy_bitmap(*args):
        seen.append("bitmap")
        return bitmap(*args)

    def spy_table(*args):
        seen.append("wide" if args[7].shape[1] == 2 else "table")
        return table(*args)

    monkeypatch.setattr(grid, "_decide_bitmap", spy_bitmap)
    monkeypatch.setattr(grid, "_decide_table", spy_table)
    rng = np.random.default_rng(5)
    fastcover_plus(boxes(rng, 2000, 1.0)["dense"], 1.0)
    fastcover(boxes(rng, 2000, 1.0)["sparse"], 1.0)
    huge = np.array([[0.0, 0.0], [1e12, -1e12], [3.0, 1.0]])  # 10^24 cells: wide keys
    res = fastcover_plus(huge, 1.0)
    centres, assignment = fastcover_plus_reference(huge, 1.0)
    assert_same((res.centres, res.assignment), (centres, assignment))
    assert seen == ["bitmap", "table", "wide"]


def test_fastcover_distinct_cells_in_a_huge_box():
    # cells (0, 0) and (2^32, 0) in a box 2^32 cells high: the previous FastCover's int64
    # cell keys wrapped around and gave both one disk (a point left 6e9 away from its centre)
    s = cell_size(1.0)
    pts = np.array([[0.5, 0.5], [(2**32 + 0.5) * s, 0.5], [0.5, (2**32 - 0.5) * s]])
    res = fastcover(pts, 1.0)
    assert res.cost == 3 and res.assignment.tolist() == [0, 1, 2]
    cells = np.floor(pts / s)
    assert np.array_equal(res.centres, (cells + 0.5) * s)


def test_hash_table_probes_wrap_and_collide():
    # isolated points, one cell each, more than the smallest table's rows: long probe runs
    # that wrap past the table's end; and a dense block of cells, 16 per tile, in the table
    rng = np.random.default_rng(2)
    line = rng.permutation(np.arange(5000)[:, None] * np.array([[97.0, -13.0]]))
    block = rng.uniform(0, 60, (4000, 2))
    for pts in (line, block, np.concatenate([line, block])):
        for plus in (True, False):
            want = yardstick(pts, 1.0, plus)
            for mode in ("table", "wide"):
                assert_same(_grid_points(pts, 1.0, plus, 16, mode), want)
    centres, assignment = _grid_points(line, 1.0, True, 16, "table")
    assert len(centres) == len(line) and np.array_equal(assignment, np.arange(len(line)))


def test_empty_and_single_point():
    c, a = grid._fastcover_plus_points(np.empty((0, 2)), 1.0)
    assert c.shape == (0, 2) and a.shape == (0,)
    one = np.array([[-1e9, 3e9]])
    for plus in (True, False):
        res = (fastcover_plus if plus else fastcover)(one, 1.0)
        assert_same((res.centres, res.assignment), yardstick(one, 1.0, plus))


coords = st.floats(-1e4, 1e4, allow_nan=False, allow_subnormal=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coords, coords), min_size=1, max_size=80),
       st.sampled_from([0.5, 1.0, 3.0]), st.sampled_from([1.0, 1e5, 1e9]))
def test_matches_reference_on_any_box(raw, radius, spread):
    # spread 1e5 puts the points in a box of ~10^18 cells (the hash table), 1e9 in one of
    # ~10^26 (wide keys)
    pts = np.array(raw) * np.array([[spread, 1.0]])
    want = fastcover_plus_reference(pts, radius)
    res = fastcover_plus(pts, radius)
    assert_same((res.centres, res.assignment), want)
    for mode in ("table", "wide"):
        assert_same(_grid_points(pts, radius, True, 16, mode), want)
    # FastCover: a disk per occupied cell, in order of first occupation
    s = cell_size(radius)
    cells = [(int(np.floor(x / s)), int(np.floor(y / s))) for x, y in pts]
    order = list(dict.fromkeys(cells))
    got = fastcover(pts, radius)
    assert got.assignment.tolist() == [order.index(c) for c in cells]
    assert np.array_equal(got.centres, (np.array(order, dtype=float) + 0.5) * s)
