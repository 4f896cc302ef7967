"""tourplan.checks (one place for each rule), plans refused on load, and what `check` verifies."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import tourplan as tp
from tourplan import checks

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def trusted():
    return tp.load(EXAMPLES / "instance.json")


@pytest.fixture(scope="module")
def good(trusted):
    return tp.plan(trusted, tour="local-search", preset="paper")


@pytest.fixture(scope="module")
def plan_dict(good):
    return json.loads(good.to_json())


# ----------------------------------------------------------------------- the rules
@given(st.integers(1, 30), st.randoms(use_true_random=False))
def test_closed_orders(n, rnd):
    rest = list(range(1, n))
    rnd.shuffle(rest)
    order = [0, *rest, 0]
    assert checks.is_closed_order(order, n)
    assert checks.is_closed_order(np.array(order), n, integer=True)
    assert not checks.is_closed_order(order[:-1], n)          # open
    assert not checks.is_closed_order(order, n + 1)           # a location missing
    assert not checks.is_closed_order([1, *order[1:-1], 1], n) if n > 1 else True
    if n > 2:
        dup = [0, rest[0], rest[0], *rest[2:], 0]
        assert not checks.is_closed_order(dup, n)             # a location twice
    assert not checks.is_closed_order(np.array(order, dtype=float) + 0.25, n, integer=True)
    assert not checks.is_closed_order(np.array([order]), n)   # 2-D


def test_coverage_tolerance_comes_from_the_given_scale():
    pts = np.array([[0.0, 0.0], [3.0, 0.0]])
    centres = np.array([[1.01, 0.0], [3.0, 0.0], [9e11, 0.0]])
    bad, dist = checks.uncovered(pts, centres, 1.0, scale=3.0)
    assert bad.tolist() == [0] and dist[0] == pytest.approx(1.01)
    bad, _ = checks.uncovered(pts, centres, 1.0, scale=3.0, assignment=[0, 1])
    assert bad.tolist() == [0]
    # only a scale given by the caller widens it (here: as if 9e11 were trusted)
    assert checks.uncovered(pts, centres, 1.0, scale=9e11)[0].tolist() == []
    assert checks.uncovered(pts, np.empty((0, 2)), 1.0, scale=3.0)[0].tolist() == [0, 1]


def test_numbers():
    for x in (1, 2.5, np.float64(1), np.int8(3)):
        assert checks.is_number(x)
    for x in (True, np.bool_(False), "1", None, [1]):
        assert not checks.is_number(x)
    assert checks.is_finite_number(3) and checks.is_finite_number("nan") is False
    for x in (float("nan"), float("inf"), True, None, "2", 10**400):
        assert not checks.is_finite_number(x)
    assert checks.non_number([[0.0, 1], [2, True]]) == "[1][1] = True"
    assert checks.non_number([[0.0, None]]) == "[0][1] = None"
    assert checks.non_number([[1, 2.0]]) is None
    assert checks.booleans_among_numbers({"a": [1, [0, True, 2]]}) == "a[1]"
    assert checks.booleans_among_numbers({"flag": True, "xs": [1, 2]}) is None


def test_a_far_centre_does_not_widen_the_cover_check():
    pts = np.array([[0.0, 0.0], [3.0, 0.0]])

    def forged(points, radius):
        # point 0 assigned to a centre 1.01 r away; an unused centre at 9e11 widened the
        # old tolerance (scaled with the centres) to 0.013 r
        centres = np.array([[1.01, 0.0], [3.0, 0.0], [9e11, 0.0]])
        return tp.CoverResult(cost=3, centres=centres, assignment=np.array([0, 1]))

    with pytest.raises(tp.MethodError, match="left point 0"):
        tp.cover(pts, 1.0, forged)


# ----------------------------------------------------------------------- plans on load
def _load(d):
    return tp.Plan.from_dict(copy.deepcopy(d))


def test_a_duplicate_stage_entry_is_refused(plan_dict):
    d = copy.deepcopy(plan_dict)
    energy = next(e for e in d["stages"] if e["stage"] == "energy")
    forged = copy.deepcopy(energy)
    forged["result"]["cost"] = 1.0  # old code: the second silently replaced the first
    d["stages"].append(forged)
    with pytest.raises(tp.FormatError, match=r"stages\[3\]: a second 'energy' stage"):
        _load(d)


@pytest.mark.parametrize("entry, match", [
    ({"stage": "bogus", "result": {}}, "must name a stage among"),
    ({"stage": "relocate"}, "'result' is missing"),
    ("energy", "must name a stage"),
])
def test_unknown_or_malformed_stage_entries_are_refused(plan_dict, entry, match):
    d = copy.deepcopy(plan_dict)
    d["stages"].append(entry)
    with pytest.raises(tp.FormatError, match=match):
        _load(d)


def test_extra_keys_in_a_stage_entry_are_refused(plan_dict):
    d = copy.deepcopy(plan_dict)
    d["stages"][0]["note"] = "trust me"
    with pytest.raises(tp.FormatError, match=r"stages\[0\].*'note'"):
        _load(d)


def _stage_fields(plan_dict):
    for t, entry in enumerate(plan_dict["stages"]):
        for name in entry["result"]:
            if name not in ("format", "version"):
                yield t, entry["stage"], name


def test_null_is_refused_for_every_required_field(plan_dict, trusted):
    """The root cause of the flaky mutation test: a null energy cost (or tour cost, legs,
    centres...) loaded, and simulate then raised TypeError."""
    optional = {"bound", "order"}  # None is a value of their type (no bound; the order given)
    for t, stage, name in _stage_fields(plan_dict):
        d = copy.deepcopy(plan_dict)
        d["stages"][t]["result"][name] = None
        if name in optional and not (stage == "tour" and name == "order"):
            p = _load(d)
            sim = tp.simulate(p, instance=trusted)  # never a crash
            assert sim.feasible == (name == "bound" or stage != "energy" or
                                    plan_dict["stages"][t]["result"]["order"] is None)
            continue
        with pytest.raises(tp.FormatError, match=f"stages\\[{t}\\]: field '{name}'"):
            _load(d)


def test_every_required_field_must_be_present(plan_dict):
    for t, stage, name in _stage_fields(plan_dict):
        if name in ("bound", "order", "runtime", "method", "status", "radius") \
                and not (stage == "tour" and name == "order"):
            continue
        d = copy.deepcopy(plan_dict)
        del d["stages"][t]["result"][name]
        # a route may be null without a solution: a missing one is a null route here
        with pytest.raises(tp.FormatError, match=f"(missing field.*|field )'{name}'"):
            _load(d)


def test_a_cost_may_be_null_only_without_a_solution():
    res = tp.EnergyResult(cost=None, status=tp.Status.INFEASIBLE, model="battery")
    back = tp.EnergyResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back.cost is None and back.route is None
    data = res.to_dict() | {"status": "feasible"}
    with pytest.raises(tp.FormatError, match="'cost' is null, but status 'feasible'"):
        tp.EnergyResult.from_dict(data)


def test_a_plan_stage_must_have_a_solution(plan_dict):
    d = copy.deepcopy(plan_dict)
    d["stages"][1]["result"]["status"] = "no_solution"
    with pytest.raises(tp.FormatError, match="every stage of a plan has a solution"):
        _load(d)


def test_an_unknown_energy_model_is_refused_on_load(plan_dict):
    d = copy.deepcopy(plan_dict)
    d["stages"][-1]["result"]["model"] = "1.5"  # old code: loaded, then simulate raised
    with pytest.raises(tp.FormatError, match="unknown energy model '1.5'"):
        _load(d)


def test_booleans_among_numbers_are_refused_by_the_plan_reader(plan_dict):
    d = copy.deepcopy(plan_dict)
    d["state"]["assignment"][0] = True  # numpy reads [true, 3, ...] as [1, 3, ...]
    with pytest.raises(tp.FormatError, match="assignment must hold numbers only"):
        _load(d)


def test_every_null_or_bad_value_is_refused_or_flagged(plan_dict, trusted, tmp_path):
    """Deterministic sweep behind the property test: one leaf of each kind, every bad value."""
    from test_trust import _leaves

    kinds = {}
    for path, value in _leaves(plan_dict):
        key = tuple(k if isinstance(k, str) else min(k, 1) for k in path)
        kinds.setdefault(key, (path, value))
    for path, value in kinds.values():
        for bad in (None, "1.5", True, [], {}):
            if bad == value and type(bad) is type(value):
                continue
            d = copy.deepcopy(plan_dict)
            obj = d
            for k in path[:-1]:
                obj = obj[k]
            obj[path[-1]] = bad
            f = tmp_path / "m.json"
            f.write_text(json.dumps(d))
            try:
                p = tp.load(f)
            except tp.FormatError:
                continue
            sim = tp.simulate(p, instance=trusted)
            assert path[-1] == "bound" and bad is None or not sim.feasible, (path, bad)


# ----------------------------------------------------------------------- bounds and check
def _relabelled(p):
    res = {k: dataclasses.replace(r, status=tp.Status.OPTIMAL, bound=r.cost)
           for k, r in p.results.items()}
    return dataclasses.replace(p, results=res)


def test_relabelled_heuristic_claims_are_not_believed(trusted):
    # FastCover+ and Christofides, claimed optimal
    p = _relabelled(tp.plan(trusted, preset="paper"))
    assert tp.simulate(p, instance=trusted).feasible  # the route is fine: only claims changed
    checks = {(c.stage, c.claim.split()[0].rstrip(",")): c for c in tp.check_bounds(p)}
    assert checks["cover", "bound"].verdict == "REFUTED"
    assert checks["cover", "optimal"].verdict == "REFUTED"
    assert checks["tour", "optimal"].verdict == "REFUTED"
    assert checks["cover", "bound"].upper < p.cover.cost
    # no cheap feasible energy route: the energy claims are neither proven nor refuted
    assert checks["energy", "optimal"].verdict == "not verified"


def test_proven_claims_are_verified():
    inst = tp.Instance(pois=[[3.0, 0.0]], radius=1.0, budget=20.0)
    p = tp.plan(inst, mode="exact")
    checks = tp.check_bounds(p)
    assert checks and all(c.verdict == "verified" for c in checks), checks
    # a heuristic plan claims no bound and no optimum but where it is trivially exact
    inst = tp.Instance.paper(n=30, seed=2)
    assert tp.check_bounds(tp.plan(inst, preset="paper")) == []


def test_check_says_what_it_verified_and_what_it_only_read(good, trusted, tmp_path, capsys):
    from tourplan.cli import main

    tp.save(trusted, tmp_path / "inst.json")
    tp.save(_relabelled(good), tmp_path / "p.json")
    assert main(["check", str(tmp_path / "p.json"), "--instance", str(tmp_path / "inst.json")]) \
        == 0
    out = capsys.readouterr().out
    for row in ("coverage (POIs within r)", "route structure", "length", "legs (each)",
                "energy, leg model (the plan's)"):
        assert any(line.startswith(row) and "verified" in line for line in out.splitlines()), row
    assert "cover: status optimal, bound" in out and "read, not verified" in out
    assert main(["check", str(tmp_path / "p.json"), "--bounds"]) == 3
    out = capsys.readouterr().out
    assert "cover: optimal, cost" in out and "REFUTED" in out
    assert "instance                        read, not verified" in out or \
        "read, not verified (give --instance)" in out
