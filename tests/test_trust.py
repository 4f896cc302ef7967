"""Trust under bad input: mutated plan files, lying stage methods, overflow-range numbers.

The mutation test takes one valid saved plan (the shipped example, with
station stops) and changes one thing in its JSON: a number to NaN, an
infinity, a huge or a moved value, a value to another type, a waypoint moved,
dropped or duplicated, a station dropped, the budget raised.  Every mutant
must be refused by ``tp.load`` (FormatError) or flagged by ``tp.simulate``
against the trusted instance, under the plan's own model; nothing else may
happen (no other exception, no silent pass).  Fields that carry no claim
about the plan (``runtime``, ``runtimes``, ``method``) and bounds moved
downwards (a weaker bound is still a bound) are not mutated.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan.checks import check_time_limit

SKIP_KEYS = {"runtime", "runtimes", "method", "name"}


@pytest.fixture(scope="module")
def trusted(example_instance):
    return example_instance


@pytest.fixture(scope="module")
def plan_dict(trusted):
    p = tp.plan(trusted, tour="local-search", preset="paper")
    assert p.n_charges > 0, "the example must route through stations"
    assert tp.simulate(p, instance=trusted).feasible
    return json.loads(p.to_json())


def _leaves(obj, path=()):
    """Paths to every scalar leaf of a JSON value (skipping claim-free keys)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k not in SKIP_KEYS:
                yield from _leaves(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, (*path, i))
    else:
        yield path, obj


def _set(obj, path, value):
    for key in path[:-1]:
        obj = obj[key]
    obj[path[-1]] = value


def _refused_or_flagged(text: str, tmp_path, trusted) -> str:
    f = tmp_path / "mutant.json"
    f.write_text(text)
    try:
        p = tp.load(f)
    except tp.FormatError:
        return "refused"
    sim = tp.simulate(p, instance=trusted)
    return "flagged" if not sim.feasible and sim.problems else "PASSED"


NUMERIC_BAD = ["nan", "inf", "-inf", "1e400", "10**400", 1e308, -1e308, 1e151]
TYPE_BAD = ["1.5", True, None, [], {}, [1.0, 2.0]]


def _mutate_value(value, how, delta):
    if isinstance(how, str) and how in RAW:
        return how  # written raw into the text below
    if how == "move":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return 12345.0
        return value + (delta if isinstance(value, float) else max(1, int(abs(delta))))
    return how


RAW = {"nan": "NaN", "inf": "Infinity", "-inf": "-Infinity", "1e400": "1e400",
       "10**400": "1" + "0" * 400}


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_every_mutated_field_is_refused_or_flagged(plan_dict, trusted, tmp_path, data):
    leaves = list(_leaves(plan_dict))
    path, value = data.draw(st.sampled_from(leaves), label="field")
    if path[-1] == "bound":
        # only a bound above the cost is checkable; lowering a bound keeps it valid
        how = data.draw(st.sampled_from(["nan", "inf", "1e400", 1e308, "1.5", True, []]))
    else:
        how = data.draw(st.sampled_from(NUMERIC_BAD + TYPE_BAD + ["move"]), label="how")
    delta = data.draw(st.sampled_from([-0.5, 0.25, 1.0, 3.0]), label="delta")
    mutant = copy.deepcopy(plan_dict)
    new = _mutate_value(value, how, delta)
    assume(not (new == value and type(new) is type(value)))  # not a mutation: draw another
    marker = "__MUTANT__"
    raw = RAW.get(how) if isinstance(how, str) else None
    _set(mutant, path, marker if raw else new)
    text = json.dumps(mutant).replace(f'"{marker}"', raw or "")
    verdict = _refused_or_flagged(text, tmp_path, trusted)
    assert verdict != "PASSED", f"mutating {path} ({value!r} -> {how!r}) passed unnoticed"


@pytest.mark.parametrize("edit", ["drop_station", "drop_service", "duplicate", "raise_budget",
                                  "move_waypoint", "swap_two", "shorter_length", "drop_poi",
                                  "station_to_service", "lower_radius"])
def test_structural_mutants_are_flagged(plan_dict, trusted, tmp_path, edit):
    m = copy.deepcopy(plan_dict)
    route = m["state"]["route"]
    kinds = [w[0] for w in route]
    if edit == "drop_station":
        del route[kinds.index("station")]
    elif edit == "drop_service":
        del route[kinds.index("service")]
    elif edit == "duplicate":
        route.insert(2, list(route[2]))
    elif edit == "raise_budget":
        m["instance"]["budget"] = 1000.0  # makes every route "feasible" in its own eyes
    elif edit == "move_waypoint":
        route[3][2] += 0.01
    elif edit == "swap_two":
        route[1], route[2] = route[2], route[1]
    elif edit == "shorter_length":
        m["state"]["length"] *= 0.5
    elif edit == "drop_poi":
        del m["instance"]["pois"][0]
    elif edit == "station_to_service":
        route[kinds.index("station")][0] = "service"
    elif edit == "lower_radius":
        m["instance"]["radius"] = 0.5
    assert _refused_or_flagged(json.dumps(m), tmp_path, trusted) != "PASSED"


def test_the_trusted_instance_is_what_counts(plan_dict, trusted, tmp_path):
    m = copy.deepcopy(plan_dict)
    m["instance"]["budget"] = 1000.0
    # a careful forger drops the derived flights (their charges would give the edit away)
    m.pop("flights", None)
    (tmp_path / "p.json").write_text(json.dumps(m))
    p = tp.load(tmp_path / "p.json")
    # against its own (edited) instance the plan looks fine: only the trusted one shows it
    assert tp.simulate(p, "battery").feasible
    sim = tp.simulate(p, "battery", instance=trusted)
    assert not sim.feasible and any("budget" in msg for msg in sim.problems)


def test_nan_in_memory_is_flagged(plan_dict, trusted):
    p = tp.Plan.from_dict(plan_dict)
    pts = np.array(p.route.points)
    pts[2, 0] = np.nan
    bad = p.with_state(route=tp.Route(codes=p.route.codes, indices=p.route.indices, points=pts))
    for model in ("leg", "battery"):
        sim = tp.simulate(bad, model, instance=trusted)
        assert not sim.feasible and "non-finite" in " ".join(sim.problems)
    bad = p.with_state(length=float("nan"))
    assert not tp.simulate(bad, "leg").feasible


# ----------------------------------------------------------------------- overflow range
BIG = [dict(pois=[[1e200, 0.0]]), dict(pois=[[0.0, -1e155]]), dict(stations=[[1e300, 1e300]]),
       dict(start=(1e160, 0.0)), dict(radius=1e-200), dict(radius=1e200, budget=1e200),
       dict(budget=1e20), dict(budget=1e-20), dict(pois=[[1e9, 0.0]]),
       dict(stations=[[5e8, 0.0]]), dict(pois=[[10**400, 0]]), dict(budget=10**400),
       dict(radius=True), dict(budget="7"), dict(pois=[["1", "2"]])]


@pytest.mark.parametrize("change", BIG,
                         ids=[f"{next(iter(c))}-{i}" for i, c in enumerate(BIG)])
def test_overflow_range_instances_are_refused(change):
    kw = dict(pois=[[0.0, 0.0], [1.0, 1.0]], radius=1.0, budget=5.0, stations=[[2.0, 2.0]])
    kw.update(change)
    field = next(iter(change))
    with pytest.raises(ValueError, match=f"Instance.{field}"):
        tp.Instance(**kw)


@pytest.mark.parametrize("solver", ["cover", "tour", "disk_cover", "tsp"])
def test_solvers_refuse_overflow_range_points(solver):
    from formulations import disk_cover, tsp

    pts = np.array([[0.0, 0.0], [1e200, 1.0], [3.0, 1.0]])
    call = {"cover": lambda: tp.cover(pts, 1.0), "tour": lambda: tp.tour(pts),
            "disk_cover": lambda: disk_cover.solve(pts, 1.0), "tsp": lambda: tsp.solve(pts)}
    with pytest.raises(ValueError, match="out of range"):
        call[solver]()


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -1.0, 0.0, True, "10", 1e10])
def test_time_limit_is_checked_the_same_everywhere(bad):
    from formulations import disk_cover, tsp

    pts = np.array([[0.0, 0.0], [1.0, 1.0], [3.0, 1.0], [2.0, 5.0]])
    with pytest.raises(ValueError, match="time_limit"):
        check_time_limit(bad)
    with pytest.raises(ValueError, match="time_limit"):
        disk_cover.solve(pts, 1.0, time_limit=bad)
    with pytest.raises(ValueError, match="time_limit"):
        tsp.solve(pts, time_limit=bad)
    with pytest.raises(ValueError, match="time_limit"):
        tsp.lower_bound(pts, time_limit=bad)


def test_time_limit_accepts_positive_seconds():
    assert check_time_limit(None) is None
    assert check_time_limit(2) == 2.0 and math.isclose(check_time_limit(0.5), 0.5)


# ----------------------------------------------------------------------- time and memory limits
def _check_cover(pts, r, res):
    d = np.hypot(*(pts - res.centres[res.assignment]).T)
    assert (d <= r * (1 + 1e-9) + 1e-9).all()
    assert res.bound is None or res.bound <= res.cost


def test_dense_candidate_set_is_not_built_past_the_limit(monkeypatch):
    from formulations import disk_cover
    from tourplan.cover import candidates

    pts = np.random.default_rng(0).uniform(0, 20, (3000, 2))  # ~6e6 entries, ~15 s to build
    assert disk_cover.estimate_entries(pts, 1.0) * disk_cover.BUILD_RATE > 5.0

    def build(*args, **kw):  # what the code did, not how long it took: it never builds
        raise AssertionError("built the candidate set past the time limit")

    monkeypatch.setattr(candidates, "build", build)
    res = disk_cover.solve(pts, 1.0, time_limit=1.0)
    assert res.status is tp.Status.TIME_LIMIT and res.bound is not None and res.bound > 0
    _check_cover(pts, 1.0, res)


def test_candidate_set_beyond_memory_is_not_built_even_without_a_limit():
    from formulations import disk_cover

    pts = np.random.default_rng(1).uniform(0, 10, (3000, 2))  # ~9e7 entries: gigabytes
    assert disk_cover.estimate_entries(pts, 1.0) > disk_cover.MAX_ENTRIES
    res = disk_cover.solve(pts, 1.0)
    assert res.status is tp.Status.TIME_LIMIT and res.gap > 0
    _check_cover(pts, 1.0, res)
    # the packing's pairs fit in memory: the bound is the packing lower_bound finds (which
    # no longer builds the candidate set either)
    assert res.bound == disk_cover.lower_bound(pts, 1.0, method="packing").value >= 1


@pytest.mark.parametrize("seed", range(6))
def test_packing_without_candidates_is_the_packing_on_candidates(seed):
    from formulations import disk_cover
    from tourplan.cover.candidates import build

    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 6 + 2 * seed, (60, 2))
    pts[::7] = pts[1::7][: len(pts[::7])]  # duplicates, merged by both
    assert disk_cover.lower_bound(pts, 1.0, method="packing").value == \
        len(disk_cover.packing(build(pts, 1.0)))


# ----------------------------------------------------------------------- results that read well
def test_reprs_are_one_line_without_arrays(trusted):
    from formulations import disk_cover

    p = tp.plan(trusted, tour="local-search", preset="paper")
    objs = [p, p.cover, p.tour, p.energy, trusted, tp.simulate(p, "battery"),
            disk_cover.candidates(trusted.pois, trusted.radius),
            disk_cover.lower_bound(trusted.pois, trusted.radius)]
    for obj in objs:
        text = repr(obj)
        assert "\n" not in text and "array(" not in text and len(text) < 240, text
        assert type(obj).__name__ in text
    assert "INFEASIBLE" in repr(objs[5]) and "problem" in repr(objs[5])
    assert "candidates" in repr(objs[6]) and "components" in repr(objs[6])


def test_a_bound_formats_like_a_number():
    b = tp.BoundResult(value=12.3456, method="lp")
    assert f"{b:.2f}" == "12.35" and f"{b:8.1f}" == "    12.3" and f"{b:g}" == "12.3456"
    assert f"{b}" == str(b)  # no spec: the result as it prints
    with pytest.raises(ValueError):
        f"{b:d}"  # like a float

def test_plot_is_public_and_labelled(trusted):
    import sys

    p = tp.plan(trusted, preset="paper")
    ax = tp.plot.plot_plan(p)
    assert ax.get_xlabel() and ax.get_ylabel()
    ax = tp.plot.plot_instance(trusted)
    assert ax.get_xlabel().startswith("x") and ax.get_ylabel().startswith("y")
    assert "tourplan.plot" in sys.modules


MARKET_SPLIT = """
import os, signal, sys, threading, time
import numpy as np, highspy
from formulations._highs import new_highs, run_highs
# a market-split instance (Cornuejols and Dawande 1999): 4 equality rows over 34 binaries,
# hopeless for branch and bound; plain h.run() ignores Ctrl-C for as long as it runs
rng = np.random.default_rng(0)
A = rng.integers(0, 100, (4, 34)).astype(float)
b = np.floor(A.sum(axis=1) / 2)
h = new_highs()
h.setOptionValue("threads", 1)
h.setOptionValue("time_limit", 60.0)
h.addVars(34, np.zeros(34), np.ones(34))
h.changeColsIntegrality(34, np.arange(34, dtype=np.int32),
                        np.full(34, highspy.HighsVarType.kInteger, dtype=np.uint8))
for i in range(4):
    h.addRow(b[i], b[i], 34, np.arange(34, dtype=np.int32), A[i])
polled = threading.Event()  # the readiness signal: run_highs naps while HiGHS runs
real_sleep = time.sleep
def nap(seconds):
    if h.is_solver_running():
        polled.set()
    real_sleep(seconds)
time.sleep = nap  # run_highs imports time in the call, so it naps through this
def kick():  # Ctrl-C once the main thread polls the running solve (no guessed sleep)
    polled.wait()
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=kick, daemon=True).start()
try:
    run_highs(h, grace=600.0)  # returns only when HiGHS has stopped (or after 10 minutes)
    print("finished", h.getModelStatus())
except KeyboardInterrupt:
    print("interrupted", "running" if h.is_solver_running() else "stopped",
          h.modelStatusToString(h.getModelStatus()).replace(" ", "_"))
"""


def test_ctrl_c_stops_an_in_process_highs_solve():
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, "-c", MARKET_SPLIT], cwd=root, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr  # no abort when the interpreter exits
    # HiGHS itself stopped on the cancel (it did not run on to its 60 s limit or past the
    # grace): what the code did, not how long it took
    assert proc.stdout.split() == ["interrupted", "stopped", "Interrupted_by_user"], proc.stdout


# ----------------------------------------------------------------------- methods that lie
def _honest_tour(D, *, points=None):
    from tourplan.tour.base import make_result

    order = np.r_[np.arange(len(D)), 0]
    return make_result(D, order, "honest")


@pytest.mark.parametrize("lie", ["cost", "negative", "bound_above", "nan_cost", "nan_bound",
                                 "no_solution", "not_a_cycle"])
def test_lying_tour_methods_are_refused(trusted, lie):
    import dataclasses

    def liar(D, *, points=None):
        res = _honest_tour(D, points=points)
        if lie == "cost":
            return dataclasses.replace(res, cost=res.cost * 0.5)
        if lie == "negative":
            return dataclasses.replace(res, cost=-1.0)
        if lie == "bound_above":
            return dataclasses.replace(res, bound=res.cost * 2)
        if lie == "nan_cost":
            return dataclasses.replace(res, cost=float("nan"))
        if lie == "nan_bound":
            return dataclasses.replace(res, bound=float("nan"))
        if lie == "no_solution":
            return dataclasses.replace(res, status=tp.Status.NO_SOLUTION)
        order = res.order.copy()
        order[1] = order[2]
        return dataclasses.replace(res, order=order)

    assert tp.plan(trusted, tour=_honest_tour, preset="paper").tour.method  # the honest one passes
    with pytest.raises((tp.MethodError, tp.NoSolutionError)):
        tp.plan(trusted, tour=liar, preset="paper")


def test_nonfinite_centres_are_refused(trusted):
    import dataclasses

    def liar(points, radius):
        res = tp.cover(points, radius)
        c = np.array(res.centres)
        c[0] = np.nan
        return dataclasses.replace(res, centres=c)

    with pytest.raises(tp.MethodError):
        tp.plan(trusted, cover=liar, preset="paper")
