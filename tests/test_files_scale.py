"""Issue 19, items 3 and 5: binary files for large objects, and the sparse station graph
(results identical to the dense path, forced by the threshold)."""

from __future__ import annotations

import enum
import json
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan import io as tio
from tourplan.energy import base
from tourplan.energy.battery import route_battery
from tourplan.energy.leg import route_legs
from tourplan.geo import _distinct_at_least


@pytest.fixture(scope="module")
def small_plan():
    inst = tp.Instance.paper(n=200, seed=3)
    return tp.plan(inst, cover="fastcover+", tour="nearest-neighbour", energy="leg")


def _old_to_jsonable(obj):
    """tourplan.serial.to_jsonable as it was before the binary files (the reference)."""
    if isinstance(obj, np.ndarray):
        return _old_to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, dict):
        return {str(k): _old_to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_old_to_jsonable(v) for v in obj]
    if isinstance(obj, enum.Enum):
        return obj.value
    if hasattr(obj, "to_dict"):
        return _old_to_jsonable(obj.to_dict())
    return obj


# --------------------------------------------------------------------------- files
def test_small_files_stay_todays_json_byte_for_byte(small_plan, tmp_path):
    for obj in (small_plan, small_plan.instance, small_plan.results["cover"]):
        path = tio.save(obj, tmp_path / "x.json")
        expected = json.dumps(_old_to_jsonable(obj.to_dict()), indent=1, allow_nan=False) + "\n"
        assert path.read_text() == expected
        assert not tio.sidecar_path(path).exists()


@pytest.mark.parametrize("name", ["plan.json", "plan.npz"])
def test_binary_files_load_back_exactly(small_plan, tmp_path, name):
    path = tio.save(small_plan, tmp_path / name, binary=True)
    if name.endswith(".json"):
        header = json.loads(path.read_text())
        assert header["$arrays"]["file"] == "plan.json.npz"
        assert tio.sidecar_path(path).exists()
        assert path.stat().st_size < 10_000  # the arrays are not in the header
    else:
        assert zipfile.is_zipfile(path)
    back = tp.load(path)
    assert back.to_dict() == small_plan.to_dict()
    assert np.array_equal(back.route.points, small_plan.route.points)
    for obj in (small_plan.instance, small_plan.results["cover"], small_plan.results["energy"]):
        assert tp.load(tio.save(obj, tmp_path / f"o_{name}", binary=True)).to_dict() \
            == obj.to_dict()


def test_size_threshold_chooses_the_binary_file(small_plan, tmp_path, monkeypatch):
    monkeypatch.setattr(tio, "BINARY_THRESHOLD", 1000)
    path = tio.save(small_plan, tmp_path / "plan.json")
    assert "$arrays" in json.loads(path.read_text())
    assert tp.load(path).to_dict() == small_plan.to_dict()
    monkeypatch.setattr(tio, "BINARY_THRESHOLD", 10**9)
    assert "$arrays" not in json.loads(tio.save(small_plan, tmp_path / "p2.json").read_text())


def _rewrite_sidecar(path, change):
    side = tio.sidecar_path(path)
    with np.load(side) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    with side.open("wb") as fh:
        np.savez(fh, **arrays)


def _key_of(path, field):
    """The sidecar key of the instance's ``field`` in a plan file."""
    return json.loads(path.read_text())["instance"][field]["$array"]


def test_binary_files_are_validated_like_json(small_plan, tmp_path):
    path = tio.save(small_plan, tmp_path / "plan.json", binary=True)
    key = _key_of(path, "pois")

    def with_nan(a):
        a[key] = a[key].copy()
        a[key][3, 1] = np.nan

    _rewrite_sidecar(path, with_nan)
    with pytest.raises(tp.FormatError, match="plan.json"):
        tp.load(path)
    path = tio.save(small_plan, tmp_path / "plan.json", binary=True)
    _rewrite_sidecar(path, lambda a: a.__setitem__(key, a[key] > 0))  # booleans for numbers
    with pytest.raises(tp.FormatError, match="pois must hold numbers only"):
        tp.load(path)
    path = tio.save(small_plan, tmp_path / "plan.json", binary=True)
    _rewrite_sidecar(path, lambda a: a.pop(key))
    with pytest.raises(tp.FormatError, match=f"instance.pois refers to the array '{key}'"):
        tp.load(path)


def test_a_missing_or_foreign_sidecar_is_refused(small_plan, tmp_path):
    a = tio.save(small_plan, tmp_path / "a.json", binary=True)
    b = tio.save(small_plan, tmp_path / "b.json", binary=True)
    tio.sidecar_path(b).replace(tio.sidecar_path(a))  # a's sidecar now holds b's save
    with pytest.raises(tp.FormatError, match="another save"):
        tp.load(a)
    with pytest.raises(tp.FormatError, match="missing"):
        tp.load(b)
    header = json.loads(a.read_text())
    header["$arrays"]["file"] = "../elsewhere.npz"
    a.write_text(json.dumps(header))
    with pytest.raises(tp.FormatError, match="a file name beside it"):
        tp.load(a)


def test_a_zip_that_is_not_a_tourplan_file_is_refused(tmp_path):
    path = tmp_path / "x.npz"
    np.savez(path, a=np.zeros(3))
    with pytest.raises(tp.FormatError, match="without a tourplan header"):
        tp.load(path)


def test_a_binary_route_is_checked(small_plan, tmp_path):
    path = tio.save(small_plan, tmp_path / "plan.json", binary=True)
    key = json.loads(path.read_text())["state"]["route"]["codes"]["$array"]
    _rewrite_sidecar(path, lambda a: a.__setitem__(key, a[key] + 7))
    with pytest.raises(tp.FormatError, match="route codes must be in"):
        tp.load(path)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0.0, -0.0, 1.0, 2.5]),
                          st.sampled_from([0.0, 1.0, -3.0])), min_size=1, max_size=8),
       st.integers(1, 4))
def test_distinct_count_agrees_with_unique(rows, k):
    pts = np.array(rows, dtype=float)
    assert _distinct_at_least(pts, k) == (len(np.unique(pts, axis=0)) >= k)


# --------------------------------------------------------------------------- sparse graph
def _tour(inst, seed=0, locations=300):
    """The start and cover locations, and a random order over them (its legs are long, so
    most pass stations)."""
    centres = tp.COVER_METHODS.call("fastcover+", inst.pois, inst.radius).centres[:locations]
    if inst.budget > 5:  # served: every location within B / 2 of a station
        near = np.hypot(*(centres[:, None] - inst.stations[None]).transpose(2, 0, 1)).min(1)
        centres = centres[near <= inst.budget / 2]
    rng = np.random.default_rng(seed)
    return np.vstack([inst.start, centres]), np.r_[0, rng.permutation(len(centres)) + 1, 0]


@pytest.fixture
def force_sparse(monkeypatch):
    def force(on: bool):
        monkeypatch.setattr(base, "DENSE_STATIONS", -1 if on else 10**9)
    return force


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_leg_sparse_path_equals_the_dense_path(seed, force_sparse):
    inst = tp.Instance.paper(n=1000, seed=seed, budget_pct=10, stations_pct=7)
    pts, order = _tour(inst, seed)
    force_sparse(False)
    dense = route_legs(inst, pts, order)
    force_sparse(True)
    sparse = route_legs(inst, pts, order)
    assert (dense.route.codes == 2).sum() > len(order)  # most legs pass stations
    assert np.array_equal(dense.legs, sparse.legs) and dense.cost == sparse.cost
    assert dense.route.to_dict() == sparse.route.to_dict()


def test_leg_sparse_path_names_the_same_infeasible_leg(force_sparse):
    inst = tp.Instance.paper(n=300, seed=4, budget_pct=4, stations_pct=2)
    pts, order = _tour(inst)
    errors = []
    for on in (False, True):
        force_sparse(on)
        with pytest.raises(tp.InfeasibleError) as err:
            route_legs(inst, pts, order)
        errors.append(str(err.value))
    assert errors[0] == errors[1]


@pytest.mark.parametrize("seed, depot", [(0, False), (1, True)])
def test_battery_sparse_path_equals_the_dense_path(seed, depot, force_sparse):
    inst = tp.Instance.paper(n=1000, seed=seed, budget_pct=30, stations_pct=7)
    if depot:
        inst = inst.replace(depot_charges=True, reserve=0.1)
    pts, order = _tour(inst, seed)
    force_sparse(False)
    dense = route_battery(inst, pts, order)
    force_sparse(True)
    sparse = route_battery(inst, pts, order)
    assert (dense.route.codes == 2).any()  # charging stops taken
    assert np.array_equal(dense.legs, sparse.legs) and dense.cost == sparse.cost
    assert dense.route.to_dict() == sparse.route.to_dict()


def test_sparse_graph_paths_match_all_pairs(force_sparse):
    rng = np.random.default_rng(5)
    S = rng.uniform(0, 60, (300, 2))
    dense = base.station_graph(S, 6.0)
    sparse = base.sparse_station_graph(S, 6.0)
    for a, b in rng.integers(0, 300, (100, 2)):
        if np.isfinite(dense.dist[a, b]):
            assert sparse.path_length(sparse.path(a, b)) == dense.dist[a, b]
        else:
            with pytest.raises(ValueError, match="not connected"):
                sparse.path(a, b)


# --------------------------------------------------------------------------- streamed exports
@settings(max_examples=30, deadline=None)
@given(st.dictionaries(st.sampled_from(["type", "name", "n"]),
                       st.one_of(st.integers(), st.text(max_size=5)), max_size=3),
       st.lists(st.dictionaries(st.text(max_size=3),
                                st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                                          st.lists(st.integers(), max_size=3)),
                                max_size=3), max_size=4))
def test_json_chunks_write_the_same_text_as_json_dumps(head, items):
    from tourplan.serial import json_chunks

    text = "".join(json_chunks(head, "features", iter(items)))
    assert text == json.dumps({**head, "features": items}, indent=1, allow_nan=False) + "\n"


def test_route_exports_are_streamed_and_unchanged(small_plan, tmp_path, monkeypatch):
    monkeypatch.setattr(tio, "CSV_BATCH", 50)
    rows = tio.route_rows(small_plan)
    csv_pieces = list(tio.route_chunks(small_plan, "csv"))
    assert len(csv_pieces) == -(-len(rows) // 50) > 1
    geo_pieces = list(tio.route_chunks(small_plan, "geojson"))
    assert len(geo_pieces) == len(rows) + 3  # head, the line, one per waypoint, the tail
    data = json.loads("".join(geo_pieces))
    assert len(data["features"]) == len(rows) + 1
    path = tio.export_route(small_plan, tmp_path / "r.csv")
    assert path.read_bytes() == "".join(csv_pieces).encode()
    assert tp.load(path).to_dict() == small_plan.route.to_dict()
