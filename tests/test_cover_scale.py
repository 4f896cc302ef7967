"""The grid covers at scale (issue 19, item 4): the compiled phases (a bitmap and an id array
in a small box, a hash table of occupied cells in a large one, wide keys in a box of more than
2^62 cells; any number of table partitions, one thread or two, prefetching or not) give
exactly what the previous paths (cells sorted with ``np.unique``) and the plain-Python
reference give: the same centres in the same order and the same assignment, for FastCover+
and FastCover; and ``tp.cover``'s validation and coverage check at scale (a read-only view,
compiled reductions) refuse and catch what they did."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan.checks import LARGE_CHECK, uncovered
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
from tourplan.geometry import LARGE_ARRAY, coordinate_scale, coverage_tolerance

MODES = ["bitmap", "table", "wide"]
PLUS_MODES = [*MODES, "buckets"]  # the bucketed table layout is FastCover+'s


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
            modes = PLUS_MODES if plus else MODES
            for mode in modes if name not in ("sparse", "mixed") else modes[1:]:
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
    for mode in ("table", "wide", "buckets"):
        assert_same(_grid_points(pts, radius, True, 16, mode), want)
    # FastCover: a disk per occupied cell, in order of first occupation
    s = cell_size(radius)
    cells = [(int(np.floor(x / s)), int(np.floor(y / s))) for x, y in pts]
    order = list(dict.fromkeys(cells))
    got = fastcover(pts, radius)
    assert got.assignment.tolist() == [order.index(c) for c in cells]
    assert np.array_equal(got.centres, (np.array(order, dtype=float) + 0.5) * s)


# --------------------------------------------------------------------------- the phases
@pytest.mark.parametrize("parts", [1, 2, 8, 1024])
def test_table_partitions_give_the_same_cover(parts, monkeypatch):
    # phase 1 cuts the hash table into `parts` partitions (one per thread; probes wrap
    # within a partition); 1024 partitions of the smallest table have 4 slots each, which
    # fill up: the pass then retries with one partition
    calls = []
    insert = grid._insert_cells

    def spy(*args):
        calls.append(args[7])
        return insert(*args)

    monkeypatch.setattr(grid, "_insert_cells", spy)
    rng = np.random.default_rng(parts % 97)
    b = boxes(rng, 3000, 1.0)
    for pts in (b["sparse"], b["dense"], b["mixed"], b["negative"]):
        for plus in (True, False):
            want = yardstick(pts, 1.0, plus)
            for mode in ("table", "wide"):
                calls.clear()
                assert_same(_grid_points(pts, 1.0, plus, 16, mode, parts), want)
                assert calls == ([parts] if parts < 1024 else [parts, 1])


def clustered(rng, n, radius, spread):
    """Clusters of about 50 points in 8 r x 8 r squares over a square of side ``spread``."""
    hubs = rng.uniform(-spread, spread, (max(1, n // 50), 2))
    return hubs[rng.integers(0, len(hubs), n)] + rng.uniform(0, 8 * radius, (n, 2))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 400), st.sampled_from([0.5, 1.0, 7.0]),
       st.sampled_from([10.0, 1e4, 1e7, 3e12]), st.sampled_from([1, 2, 4]))
def test_clustered_and_huge_boxes_match_numpy(seed, n, radius, spread, parts):
    # clusters in boxes of ~10^2 to ~10^25 cells (bitmap, table, wide keys), in any layout
    # and partitioning: the centres, their order and the assignment of the numpy path
    pts = clustered(np.random.default_rng(seed), n, radius, spread * radius)
    for plus in (True, False):
        want = yardstick(pts, radius, plus)
        res = (fastcover_plus if plus else fastcover)(pts, radius)
        assert_same((res.centres, res.assignment), want)
        for mode in ("table", "wide", "buckets") if plus else ("table", "wide"):
            assert_same(_grid_points(pts, radius, plus, 16, mode, parts), want)


def spy_on(monkeypatch, name):
    """The calls of the kernel ``grid.<name>`` (its arguments), recorded."""
    calls = []
    kernel = getattr(grid, name)

    def spy(*args):
        calls.append(args)
        return kernel(*args)

    monkeypatch.setattr(grid, name, spy)
    return calls


@pytest.mark.parametrize("slots", [16, 64, 256, 1 << 16])
def test_bucketed_regions_give_the_same_cover(slots, monkeypatch):
    # FastCover+ in a large box puts the points in order of their cell's region of the hash
    # table (regions of `slots` slots; at most 256); probes wrap within a region.  Many
    # regions at a small n here; regions of 16 slots fill up (16 cells of a 4 x 4 tile
    # share one): the pass then takes the unbucketed table layout
    monkeypatch.setattr(grid, "_BUCKET_SLOTS", slots)
    inserted = spy_on(monkeypatch, "_bucket_insert")
    fallback = spy_on(monkeypatch, "_insert_cells")
    rng = np.random.default_rng(slots)
    b = boxes(rng, 3000, 1.0)
    for name in ("sparse", "dense", "mixed", "negative", "duplicates"):
        pts = b[name]
        inserted.clear()
        fallback.clear()
        want = yardstick(pts, 1.0, True)
        for ahead in (0, 16):
            assert_same(_grid_points(pts, 1.0, True, ahead, "buckets"), want)
        regions = len(inserted[0][1]) - 1
        assert regions == max(1, min(256, 8192 // slots))  # 3000 points: 8192 slots
        if slots == 16 and name == "dense":
            assert len(fallback) == 2  # a region filled up: the table layout
        if slots >= 256:
            assert not fallback
    inserted.clear()
    fallback.clear()
    res = fastcover_plus(b["sparse"], 1.0)  # the default in a large box
    assert inserted and (slots < 256 or not fallback)
    assert_same((res.centres, res.assignment), yardstick(b["sparse"], 1.0, True))


def test_bucketed_layout_needs_a_box_under_2_31_cells_a_side(monkeypatch):
    # (ri, rj) share one int64 in a record: a box 2^32 cells high (but of fewer than 2^62
    # cells) takes the unbucketed table layout, with the same cover
    inserted = spy_on(monkeypatch, "_bucket_insert")
    s = cell_size(1.0)
    rng = np.random.default_rng(8)
    pts = np.column_stack([rng.integers(0, 2**32, 500) * s, rng.uniform(0, 5 * s, 500)])
    pts = np.concatenate([pts, pts[:50] + 0.3])
    res = fastcover_plus(pts, 1.0)
    assert not inserted
    assert_same((res.centres, res.assignment), fastcover_plus_reference(pts, 1.0))


def test_same_cover_on_one_thread_and_two():
    # enough points for the parallel phases (PARALLEL_POINTS): the table's slots depend on
    # the partitions (one per thread), the cover does not
    numba = pytest.importorskip("numba")
    rng = np.random.default_rng(11)
    n = grid.PARALLEL_POINTS + 5000
    sets = {"dense": rng.uniform(0, np.sqrt(n / 0.4), (n, 2)),
            "sparse": rng.uniform(0, 1e5, (n, 2)), "clustered": clustered(rng, n, 1.0, 1e6)}
    before = numba.get_num_threads()
    try:
        for pts in sets.values():
            want = yardstick(pts, 1.0, True)
            for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
                numba.set_num_threads(threads)
                res = fastcover_plus(pts, 1.0)
                assert_same((res.centres, res.assignment), want)
    finally:
        numba.set_num_threads(before)


# --------------------------------------------------------------------------- tp.cover's checks
def test_cover_takes_a_float_array_as_a_read_only_view():
    pts = np.random.default_rng(3).uniform(0, 50, (1000, 2))
    seen = []

    def spy(points, radius):
        seen.append(points)
        return fastcover_plus(points, radius)

    res = tp.cover(pts, 1.0, method=spy)
    assert np.shares_memory(seen[0], pts) and not seen[0].flags.writeable
    assert pts.flags.writeable  # the caller's array is untouched
    with pytest.raises(ValueError):
        seen[0][0, 0] = 1.0
    assert_same((res.centres, res.assignment), yardstick(pts, 1.0, True))
    # anything else is validated and copied as before
    res2 = tp.cover(pts.tolist(), 1.0, method=spy)
    assert not np.shares_memory(seen[1], pts)
    assert np.array_equal(res2.centres, res.centres)


@pytest.mark.parametrize("n", [10, grid.PARALLEL_POINTS + 10])
@pytest.mark.parametrize("bad, words", [
    (np.nan, r"points\[{i}\] is not finite: \(.*nan.*, .*1\.0.*\)"),
    (np.inf, r"points\[{i}\] is not finite: \(.*inf.*, .*1\.0.*\)"),
    (-np.inf, r"points\[{i}\] is not finite: \(.*-inf.*, .*1\.0.*\)"),
    (3e150, r"points\[{i}\] = \(3e\+150, 1\.0\) is out of range"),
    (1e9, r"points has coordinates up to 1e\+09, more than 7\.0\de\+07 x the radius 1\.0"),
])
def test_cover_still_refuses_bad_points(n, bad, words):
    # the read-only view path (a float64 array; the compiled max-abs for large ones) raises
    # the messages of the copying path, naming the field, the row and the value
    pts = np.random.default_rng(4).uniform(0, 50, (n, 2))
    i = n - 3
    pts[i] = (bad, 1.0)
    with pytest.raises(ValueError, match=words.format(i=i)):
        tp.cover(pts, 1.0, method="fastcover+")
    if n < 100:
        with pytest.raises(ValueError, match=words.format(i=i)):
            tp.cover(pts.tolist(), 1.0)


def test_coordinate_scale_of_large_arrays():
    rng = np.random.default_rng(5)
    a = rng.normal(0, 1e3, (LARGE_ARRAY, 2))
    assert coordinate_scale(a) == float(np.abs(a).max())
    a[77, 1] = -np.inf
    assert coordinate_scale(a) == np.inf
    a[99, 0] = np.nan
    assert np.isnan(coordinate_scale(a)) and np.isnan(float(np.abs(a).max()))


def test_uncovered_compiled_equals_numpy():
    rng = np.random.default_rng(6)
    n = LARGE_CHECK + 123
    pts = rng.uniform(-1e4, 1e4, (n, 2))
    c = pts[rng.integers(0, n, n // 3)] + rng.normal(0, 1, (n // 3, 2))
    a = rng.integers(0, len(c), n)
    for radius in (0.5, 1e3, 3e4):
        bad, dist = uncovered(pts, c, radius, scale=1e4, assignment=a)
        want = np.hypot(*(pts - c[a]).T)
        assert np.array_equal(dist, want)
        lim = radius + coverage_tolerance(radius, 1e4)
        assert np.array_equal(bad, np.flatnonzero(~(want <= lim)))
    a[-1] = len(c)  # out of range: numpy's IndexError, as before
    with pytest.raises(IndexError):
        uncovered(pts, c, 1.0, scale=1e4, assignment=a)


def test_check_still_catches_one_uncovered_point_in_many():
    pts = np.random.default_rng(7).uniform(0, 500, (LARGE_CHECK + 7, 2))

    def off_by_one(points, radius):
        res = fastcover_plus(points, radius)
        a = res.assignment.copy()
        far = int(np.argmax(np.hypot(*(res.centres[a[5]] - res.centres).T)))
        a[5] = far  # a centre across the box
        return tp.CoverResult(cost=res.cost, centres=res.centres, assignment=a)

    with pytest.raises(tp.MethodError, match=r"left point 5 \(.*\) uncovered"):
        tp.cover(pts, 1.0, method=off_by_one)


def test_results_keep_their_own_arrays_without_copies():
    pts = np.random.default_rng(8).uniform(0, 50, (500, 2))
    direct = fastcover_plus(pts, 1.0)
    res = tp.cover(pts, 1.0, method="fastcover+")
    assert not res.centres.flags.writeable and not res.assignment.flags.writeable
    # the registry's stamped copy of a method's result shares its arrays
    again = dataclasses.replace(direct, runtime=1.0)
    assert again.centres is direct.centres and again.assignment is direct.assignment
    # a caller's arrays are still copied (writing them later changes nothing)
    mine = np.array(direct.centres)
    frozen = np.array(direct.assignment)
    frozen.setflags(write=False)
    other = tp.CoverResult(cost=direct.cost, centres=mine, assignment=frozen)
    assert other.centres is not mine and other.assignment is not frozen
    mine[0] = (1e9, 1e9)
    assert np.array_equal(other.centres, direct.centres)


def test_uncovered_without_distances_decides_as_hypot_at_the_limit():
    # points on the limit circle of their centre and an ulp or two either side of it (decided
    # by hypot, numpy's formula), at their centre and far from it (by the squared distance)
    rng = np.random.default_rng(9)
    n = LARGE_CHECK + 77
    for radius, scale in ((1.0, 1e4), (3e-140, 1e-137), (1e140, 1e145)):
        lim = radius + coverage_tolerance(radius, scale)
        c = rng.uniform(-scale, scale, (n // 5, 2))
        a = rng.integers(0, len(c), n)
        angle = rng.uniform(0, 2 * np.pi, n)
        step = rng.integers(-2, 3, n)[:, None]
        pts = c[a] + lim * np.c_[np.cos(angle), np.sin(angle)]
        pts = np.nextafter(pts, pts + step * np.abs(pts))
        pts[step[:, 0] == 0] = c[a[step[:, 0] == 0]]
        c[0] = 0.0  # a third exactly on or an ulp or two off the limit, around the origin
        edge = rng.random(n) < 1 / 3
        a[edge] = 0
        on = lim * np.c_[np.cos(angle[edge]), np.sin(angle[edge])]
        pts[edge] = np.nextafter(on, on + step[edge] * np.abs(on))
        far = rng.random(n) < 0.1
        a[far] = rng.integers(0, len(c), far.sum())
        dist = np.hypot(*(pts - c[a]).T)
        want = np.flatnonzero(~(dist <= lim))
        assert 0 < len(want) < n
        bad, got = uncovered(pts, c, radius, scale=scale, assignment=a, distances=False)
        assert np.array_equal(bad, want) and np.array_equal(got, dist)  # all measured then
        ok = np.resize(np.flatnonzero(dist <= lim), n)  # the covered ones, n of them
        bad, got = uncovered(pts[ok], c, radius, scale=scale, assignment=a[ok],
                             distances=False)
        assert len(bad) == 0 and got is None  # every point covered: no distances written
        # one point among them just beyond the limit, by hypot but not by its rounded square
        q = ((pts - c[a]) ** 2).sum(axis=1)
        tricky = want[q[want] <= lim * lim]
        for w in (tricky if len(tricky) else want)[:3]:
            ok[5] = w
            bad, got = uncovered(pts[ok], c, radius, scale=scale, assignment=a[ok],
                                 distances=False)
            assert bad.tolist() == [5] and got[5] == dist[w]


def test_check_takes_the_points_scale_where_the_smallest_tolerance_fails():
    # check_cover checks at the points' scale (trusted), however small the tolerance at
    # scale 0: a point beyond r but within the tolerance at the points' scale is covered;
    # one beyond that is not
    rng = np.random.default_rng(10)
    pts = rng.uniform(0, 500, (LARGE_CHECK + 9, 2)) + 1e6
    tol = coverage_tolerance(1.0, coordinate_scale(pts))
    assert tol > 10 * coverage_tolerance(1.0, 0.0)

    def one_off(beyond):
        def method(points, radius):
            c = np.array(points, dtype=float)  # a centre on every point ...
            c[5, 0] -= 1.0 + beyond  # ... point 5's at r + beyond from it
            return tp.CoverResult(cost=len(c), centres=c, assignment=np.arange(len(c)))
        return method

    assert tp.cover(pts, 1.0, method=one_off(tol / 2)).cost == len(pts)
    with pytest.raises(tp.MethodError, match=r"left point 5 \(.*\) uncovered"):
        tp.cover(pts, 1.0, method=one_off(2 * tol))


def test_check_writes_no_distances_where_only_the_points_scale_covers(monkeypatch):
    # far from the origin FastCover+ serves some points from a neighbour's disk within the
    # tolerance at the points' scale only: check_cover checked at scale 0 first, failed, and
    # measured every distance there and again at the points' scale (0.6 s of CPU at 10^7
    # points in the clustered box); now it checks once at the points' scale, without
    # distances while every point is covered
    from tourplan.cover import base

    calls = []
    real = base.uncovered

    def spy(*args, **kw):
        out = real(*args, **kw)
        calls.append((kw["scale"], kw.get("distances", True), len(out[0]), out[1] is None))
        return out

    monkeypatch.setattr(base, "uncovered", spy)
    s = grid.cell_size(1.0)
    i0 = int(1e6 / s)
    tol = coverage_tolerance(1.0, (i0 + 1) * s)
    assert tol > 10 * coverage_tolerance(1.0, 0.0)
    k = LARGE_CHECK // 2 + 1
    j = 3 * np.arange(k)
    left = np.column_stack([np.full(k, (i0 - 0.5) * s), (j + 0.5) * s])  # its cell's centre
    beyond = left + [1.0 + tol / 2, 0.0]  # in cell i0, r + tol / 2 from the left centre
    pts = np.stack([left, beyond], axis=1).reshape(-1, 2)
    assert (np.floor(beyond[:, 0] / s) == i0).all()
    res = tp.cover(pts, 1.0, method="fastcover+")
    assert res.cost == k  # every second point served by its left neighbour's disk
    assert calls == [(coordinate_scale(pts), False, 0, True)]
    assert coverage_tolerance(1.0, 0.0) < tol / 2  # (not covered at scale 0)
