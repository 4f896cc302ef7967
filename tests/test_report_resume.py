"""tourplan.report: every reported number through the stage contract, checked rows on resume,
the sweep folder's lock, corrupt sweep files, one deadline per task, and the gap CLI's options."""

from __future__ import annotations

import csv
import importlib
import json
import os
import socket
import subprocess
import sys
import warnings

import numpy as np
import pytest

import tourplan as tp
from formulations import disk_cover, tsp
from tourplan import cli, report
from tourplan.deadline import Deadline
from tourplan.energy import ENERGY_METHODS
from tourplan.report import families, folder

# `tourplan plan` as it ran before presets: the paper's pipeline
PAPER_PLAN = ["plan", "--preset", "paper"]

sweep_mod = importlib.import_module("tourplan.report.sweeps")

TL = 60.0  # per task; far above what these tiny tasks take, so no number depends on the clock
KW = dict(stages=("cover", "tour"), time_limit=TL, progress=False)


def spec(n=10, seed=0):
    return families.instances("paper", [n], [seed])[0]


def task(stage, methods=None, **cfg_changes):
    cfg = {**sweep_mod._config((stage,), TL, methods), **cfg_changes}
    return sweep_mod.run_task(spec(), stage, cfg)[1]


# --------------------------------------------------------------------------- the contract
def test_a_bound_above_a_checked_cost_is_refused(monkeypatch):
    """Before: the bound landed in its row and the ratios fell below 1 (a note said so)."""
    monkeypatch.setattr(tsp, "lower_bound",
                        lambda X, method="held-karp", **kw: tp.BoundResult(value=1e9))
    rows = task("tour")
    hk = next(r for r in rows if r.method == "held-karp")
    assert hk.status == "error" and hk.bound is None and "above the cost" in hk.note
    assert all(r.ratio >= 1 - 1e-9 for r in rows if r.cost is not None)
    assert all(r.ratio is not None for r in rows if r.kind == "heuristic")


@pytest.mark.parametrize("value", [float("nan"), float("inf"), "12"])
def test_a_bound_that_is_not_a_finite_number_is_refused(monkeypatch, value):
    monkeypatch.setattr(disk_cover, "lower_bound",
                        lambda p, r, method="lp": tp.BoundResult(value=value, method=method))
    rows = task("cover")
    for r in rows:
        if r.kind == "bound":
            assert r.status == "error" and r.bound is None and "MethodError" in r.note
        else:
            assert r.ratio is not None and np.isfinite(r.ratio)


def test_an_exact_cover_that_misses_a_poi_is_refused(monkeypatch):
    """Before: ``disk_cover.solve`` was called around the contract and its cost reported."""
    def solve(points, radius, **kw):
        good = tp.cover(points, radius, method="greedy")
        keep = good.assignment != 0
        return tp.CoverResult(cost=good.cost - 1, bound=good.cost - 1, status=tp.Status.OPTIMAL,
                              centres=good.centres[1:], assignment=np.maximum(
                                  good.assignment - 1, 0) * keep)

    monkeypatch.setattr(disk_cover, "solve", solve)
    rows = task("cover")
    ilp = next(r for r in rows if r.kind == "exact")
    assert ilp.status == "error" and ilp.cost is None and "uncovered" in ilp.note


def test_an_exact_tour_with_a_wrong_cost_is_refused(monkeypatch):
    real = tsp.solve

    def solve(X, **kw):
        res = real(X, **kw)
        return tp.TourResult(cost=res.cost * 0.9, bound=res.cost * 0.9, status=res.status,
                             order=res.order, method="exact")

    monkeypatch.setattr(tsp, "solve", solve)
    rows = task("tour")
    ex = next(r for r in rows if r.kind == "exact")
    assert ex.status == "error" and ex.cost is None and "claims cost" in ex.note


def test_an_energy_route_the_simulator_rejects_is_refused(monkeypatch):
    """An exact energy method whose route is not as long as it claims: refused by the energy
    stage's check (before: a note beside the reported cost)."""
    _, leg = ENERGY_METHODS.resolve("leg")

    def lying(inst, points, order, *, time_limit=None, seed=0):
        res = leg(inst, points, order)
        return tp.EnergyResult(cost=res.cost / 2, bound=res.cost / 2, route=res.route,
                               legs=res.legs / 2, model="leg", status=tp.Status.OPTIMAL)

    monkeypatch.setattr(sweep_mod, "exact_energy_method", lambda model: lying)
    inst = tp.Instance.paper(12, 30, 7, 0)  # a budget where the leg model routes every leg
    s = families.InstanceSpec("file", "x", inst.n, 0, inst)
    cfg = sweep_mod._config(("energy",), TL, {"energy_models": ["leg"], "energy": ["leg"]})
    rows = sweep_mod.run_task(s, "energy", cfg)[1]
    ex = next(r for r in rows if r.kind == "exact")
    heur = [r for r in rows if r.kind == "heuristic"]
    assert heur and all(r.cost is not None and r.model == "leg" for r in heur)
    assert ex.status == "error" and ex.cost is None and ex.bound is None
    assert all(r.ratio is None for r in rows)  # no checked reference is left


def test_the_model_comes_from_the_declaration_or_the_result_not_the_name(monkeypatch):
    """Before: ``"battery" if en.startswith("battery") else "leg"`` named this method's rows
    ``leg``."""
    def raising(inst, points, order):
        raise tp.InfeasibleError("no plan")

    raising.model = "battery"
    monkeypatch.setitem(ENERGY_METHODS._methods, "fake-energy", raising)
    cfg = sweep_mod._config(("energy",), TL, {"energy": ["fake-energy"], "energy_models": []})
    rows = sweep_mod.run_task(spec(), "energy", cfg)[1]
    assert [r.model for r in rows] == ["battery", "battery"]
    assert {r.status for r in rows} == {"infeasible"}


# --------------------------------------------------------------------------- one deadline per task
def test_one_deadline_for_the_whole_task(monkeypatch):
    """Every call of a task gets what is left of one deadline (fake clock: each recording
    method takes 4 s); a bound that takes no limit is not started once it has passed."""
    now = [0.0]
    seen = []

    def recording(points, radius, *, time_limit=None):
        seen.append(time_limit.remaining() if isinstance(time_limit, Deadline) else time_limit)
        now[0] += 4.0
        return tp.cover(points, radius, method="fastcover+")

    from tourplan.cover import COVER_METHODS

    monkeypatch.setitem(COVER_METHODS._methods, "recording", recording)
    monkeypatch.setattr(sweep_mod, "_WARM", set(sweep_mod.STAGES))  # no warm-up run of it
    cfg = sweep_mod._config(("cover",), TL, {"cover": ["recording"] * 3})
    deadline = Deadline(10.0, clock=lambda: now[0])
    rows = sweep_mod.run_task(spec(), "cover", cfg, deadline=deadline)[1]
    # (a float turned into a Deadline by the contract reads the real clock: hence approx)
    assert seen == pytest.approx([10.0, 6.0, 2.0], abs=0.5)
    bounds = [r for r in rows if r.kind == "bound"]
    assert bounds and all(r.status == "no_solution" and r.bound is None and "time limit" in r.note
                          for r in bounds)
    ilp = next(r for r in rows if r.kind == "exact")
    assert ilp.status in ("optimal", "time_limit") and ilp.cost is not None


# --------------------------------------------------------------------------- rows read back
def edit_csv(path, edits):
    """Apply ``{(stage, seed, method): {field: value}}`` to a runs.csv."""
    with open(path, newline="") as fh:
        recs = list(csv.DictReader(fh))
    for r in recs:
        for (stage, seed, method), change in edits.items():
            if (r["stage"], r["seed"], r["method"]) == (stage, str(seed), method):
                r.update(change)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(recs[0]))
        w.writeheader()
        w.writerows(recs)


def counting_tasks(monkeypatch):
    ran = []
    real = sweep_mod.run_task

    def run_task(spec, stage, cfg, deadline=None):
        ran.append((spec.seed, stage))
        return real(spec, stage, cfg, deadline)

    monkeypatch.setattr(sweep_mod, "run_task", run_task)
    return ran


def test_resume_reruns_exactly_the_tasks_with_bad_rows(tmp_path, monkeypatch):
    """Before: the edited rows were kept and reported (cost nan, cost -inf, status bogus)."""
    first = report.sweep("paper", n=[10], seeds=2, out=tmp_path, **KW)
    edit_csv(tmp_path / "runs.csv", {("cover", 0, "greedy"): {"cost": "nan"},
                                     ("tour", 0, "christofides"): {"cost": "-inf"},
                                     ("cover", 1, "ilp"): {"status": "bogus"}})
    ran = counting_tasks(monkeypatch)
    with pytest.warns(UserWarning, match="fails its checks") as caught:
        again = report.sweep("paper", n=[10], seeds=2, out=tmp_path, **KW)
    assert sorted(ran) == [(0, "cover"), (0, "tour"), (1, "cover")]
    text = " ".join(str(w.message) for w in caught)
    assert "nan" in text and "-inf" in text and "bogus" in text
    assert [(r.method, r.cost, r.status) for r in again] == [
        (r.method, r.cost, r.status) for r in first]
    page = (tmp_path / "runs.csv").read_text()
    assert ",nan," not in page and ",-inf," not in page and "bogus" not in page
    files = report.render(again, tmp_path)
    md = files["report.md"].read_text()
    assert "nan" not in md and "bogus" not in md and "-inf" not in md and " inf " not in md
    # and a third run finds nothing to do
    ran.clear()
    report.sweep("paper", n=[10], seeds=2, out=tmp_path, **KW)
    assert ran == []


@pytest.mark.parametrize("method, change, why", [
    ("held-karp", {"bound": "1e9"}, "above the cost"),
    ("christofides", {"bound": "1e9"}, "above its cost"),
    ("christofides", {"model": "battery"}, "model"),
    ("christofides", {"method": "christofidez"}, "not one this sweep runs"),
    ("christofides", {"kind": "magic"}, "kind"),
    ("christofides", {"n": "11"}, "the instance has"),
    ("christofides", {"status": "no_solution"}, "which has no solution"),
    ("christofides", {"runtime": "-1"}, "runtime"),
    ("held-karp", {"cost": "3"}, "a bound row has cost"),
])
def test_resume_checks_each_rule(tmp_path, monkeypatch, method, change, why):
    kw = {**KW, "stages": ("tour",)}
    first = report.sweep("paper", n=[10], seeds=1, out=tmp_path, **kw)
    edit_csv(tmp_path / "runs.csv", {("tour", 0, method): change})
    ran = counting_tasks(monkeypatch)
    with pytest.warns(UserWarning, match=why):
        again = report.sweep("paper", n=[10], seeds=1, out=tmp_path, **kw)
    assert ran == [(0, "tour")]
    assert [(r.method, r.cost, r.bound) for r in again] == [
        (r.method, r.cost, r.bound) for r in first]


def test_bad_rows_of_an_earlier_sweeps_instance_are_dropped_not_kept(tmp_path, monkeypatch):
    kw = {**KW, "stages": ("tour",)}
    report.sweep("paper", n=[10], seeds=2, out=tmp_path, **kw)
    edit_csv(tmp_path / "runs.csv", {("tour", 1, "greedy"): {"cost": "-inf"}})
    ran = counting_tasks(monkeypatch)
    with pytest.warns(UserWarning, match="dropped.*-inf"):
        rows = report.sweep("paper", n=[10], seeds=1, out=tmp_path, **kw)
    assert ran == [] and {r.seed for r in rows} == {0}
    assert {r.seed for r in report.read_rows(tmp_path / "runs.csv")} == {0}


def test_resume_recomputes_ratios_instead_of_reading_them(tmp_path, monkeypatch):
    kw = {**KW, "stages": ("tour",)}
    first = report.sweep("paper", n=[10], seeds=1, out=tmp_path, **kw)
    edit_csv(tmp_path / "runs.csv", {("tour", 0, "christofides"): {"ratio": "0.5"}})
    ran = counting_tasks(monkeypatch)
    again = report.sweep("paper", n=[10], seeds=1, out=tmp_path, **kw)
    assert ran == [] and [r.ratio for r in again] == [r.ratio for r in first]


# --------------------------------------------------------------------------- corrupt files
@pytest.mark.parametrize("text, match", [
    ("{not json", "invalid JSON"),
    ("[1, 2]", "a JSON object of settings expected, got a list"),
    ('{"stages": ["cover"]}', "missing key"),
    ("NaN", "JSON"),
])
def test_a_corrupt_sweep_json_names_the_file(tmp_path, text, match, capsys):
    """Before: ``[1,2]`` gave "internal error: AttributeError"."""
    (tmp_path / "sweep.json").write_text(text)
    with pytest.raises(tp.FormatError, match=match) as info:
        report.sweep("paper", n=[8], seeds=1, out=tmp_path, **{**KW, "stages": ("cover",)})
    assert "sweep.json" in str(info.value)
    code = cli.run(["gap", "--family", "paper", "--n", "8", "--seeds", "1", "--stages", "cover",
                    "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "sweep.json" in err and "internal" not in err


@pytest.mark.parametrize("key, value", [("time_limit", "abc"), ("exact", 1),
                                        ("cover_methods", "greedy"), ("stages", [1])])
def test_a_sweep_json_with_a_wrong_type_names_the_file_and_key(tmp_path, key, value):
    kw = {**KW, "stages": ("cover",)}
    report.sweep("paper", n=[8], seeds=1, out=tmp_path, methods={"cover": ["greedy"]}, **kw)
    cfg = json.loads((tmp_path / "sweep.json").read_text())
    cfg[key] = value
    (tmp_path / "sweep.json").write_text(json.dumps(cfg))
    with pytest.raises(tp.FormatError, match=f"sweep.json: {key} must be"):
        report.sweep("paper", n=[8], seeds=1, out=tmp_path, methods={"cover": ["greedy"]}, **kw)


def test_a_sweep_json_with_an_unknown_key_names_it(tmp_path):
    kw = {**KW, "stages": ("cover",)}
    report.sweep("paper", n=[8], seeds=1, out=tmp_path, methods={"cover": ["greedy"]}, **kw)
    cfg = json.loads((tmp_path / "sweep.json").read_text())
    (tmp_path / "sweep.json").write_text(json.dumps({**cfg, "colour": "red"}))
    with pytest.raises(tp.FormatError, match="sweep.json.*unknown key.*colour"):
        report.sweep("paper", n=[8], seeds=1, out=tmp_path, methods={"cover": ["greedy"]}, **kw)


@pytest.mark.parametrize("damage, match", [
    (lambda t: t.replace("method", "methd", 1), "not a runs.csv"),
    (lambda t: "a,b,c\n1,2,3\n", "not a runs.csv"),
    (lambda t: t.replace(",10,0,cover,", ",ten,0,cover,", 1), r"runs.csv:2: bad row \(n 'ten'"),
    (lambda t: t.replace("feasible", "feasible,extra", 1), "runs.csv:2: bad row"),
    (lambda t: t.encode() + b"\xff\xfe", "not UTF-8"),
])
def test_a_corrupt_runs_csv_names_the_file(tmp_path, damage, match):
    kw = {**KW, "stages": ("cover",), "methods": {"cover": ["greedy", "fastcover+"]}}
    report.sweep("paper", n=[10], seeds=1, out=tmp_path, **kw)
    path = tmp_path / "runs.csv"
    new = damage(path.read_text())
    path.write_bytes(new if isinstance(new, bytes) else new.encode())
    with pytest.raises(tp.FormatError, match=match) as info:
        report.sweep("paper", n=[10], seeds=1, out=tmp_path, **kw)
    assert "runs.csv" in str(info.value)


def test_a_line_cut_short_at_the_end_is_dropped_not_refused(tmp_path, monkeypatch):
    kw = {**KW, "stages": ("cover",), "methods": {"cover": ["greedy"]}}
    report.sweep("paper", n=[10], seeds=2, out=tmp_path, **kw)
    path = tmp_path / "runs.csv"
    path.write_text(path.read_text()[:-7])
    ran = counting_tasks(monkeypatch)
    rows = report.sweep("paper", n=[10], seeds=2, out=tmp_path, **kw)
    assert ran == [(1, "cover")] and len(rows) == 2 * 4


# --------------------------------------------------------------------------- the lock
def write_owner(out, pid, host=None):
    out.mkdir(parents=True, exist_ok=True)
    (out / folder.LOCK_NAME).write_text(json.dumps(
        {"pid": pid, "host": host or socket.gethostname(), "started": "2026-01-01T00:00:00+00:00",
         "token": "x"}))


SMALL = dict(n=[8], seeds=1, stages=("cover",), time_limit=TL, progress=False,
             methods={"cover": ["greedy"]})


def test_a_second_sweep_into_a_running_sweeps_folder_is_refused(tmp_path):
    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                             stdin=subprocess.PIPE)
    try:
        write_owner(tmp_path, child.pid)
        with pytest.raises(tp.TourplanError) as info:
            report.sweep("paper", out=tmp_path, **SMALL)
    finally:
        child.stdin.close()
        child.wait()
    msg = str(info.value)
    assert str(tmp_path) in msg and f"pid {child.pid}" in msg and "sweep.lock" in msg
    assert not (tmp_path / "runs.csv").exists()  # nothing was run or written


def test_a_lock_of_this_very_process_is_refused_too(tmp_path):
    write_owner(tmp_path, os.getpid())
    with pytest.raises(tp.TourplanError, match=f"pid {os.getpid()}"):
        report.sweep("paper", out=tmp_path, **SMALL)


def test_a_lock_of_another_host_is_refused(tmp_path):
    write_owner(tmp_path, 1, host="elsewhere.example")
    with pytest.raises(tp.TourplanError, match="another host"):
        report.sweep("paper", out=tmp_path, **SMALL)


def test_a_stale_lock_is_taken_over_with_a_warning(tmp_path):
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    dead = int(done.stdout)  # that process has exited and been reaped
    write_owner(tmp_path, dead)
    with pytest.warns(UserWarning, match=f"no longer runs.*pid {dead}"):
        rows = report.sweep("paper", out=tmp_path, **SMALL)
    assert rows and not (tmp_path / folder.LOCK_NAME).exists()


def test_the_lock_is_held_while_the_sweep_runs_and_removed_after(tmp_path, monkeypatch):
    seen = []
    real = sweep_mod.run_task

    def run_task(spec, stage, cfg, deadline=None):
        owner = json.loads((tmp_path / folder.LOCK_NAME).read_text())
        seen.append(owner["pid"])
        with pytest.raises(tp.TourplanError, match="another sweep"):  # a second sweep, now
            report.sweep("paper", out=tmp_path, **SMALL)
        return real(spec, stage, cfg, deadline)

    monkeypatch.setattr(sweep_mod, "run_task", run_task)
    report.sweep("paper", out=tmp_path, **SMALL)
    assert seen == [os.getpid()]
    assert not (tmp_path / folder.LOCK_NAME).exists()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report.sweep("paper", out=tmp_path, **SMALL)
    assert not [w for w in caught if "lock" in str(w.message)]  # no stale lock left behind


def test_a_failing_sweep_releases_its_lock(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("worker died")

    monkeypatch.setattr(sweep_mod, "run_task", boom)
    with pytest.raises(RuntimeError):
        report.sweep("paper", out=tmp_path, **SMALL)
    assert not (tmp_path / folder.LOCK_NAME).exists()


# --------------------------------------------------------------------------- the gap command
def test_gap_refuses_a_plan_as_a_family_like_plan_does(tmp_path, capsys):
    """Before: the plan's instance was swept silently."""
    inst = tp.Instance.paper(10, 30, 7, 0)
    tp.save(tp.plan(inst, preset="paper"), tmp_path / "plan.json")
    code = cli.run([*PAPER_PLAN, str(tmp_path / "plan.json")])
    plan_err = capsys.readouterr().err
    code_gap = cli.run(["gap", "--family", str(tmp_path / "plan.json"), "--out",
                        str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err
    assert code_gap == code == 1
    assert err.count("\n") == 1 and err.startswith("tourplan: error:")
    assert "plan.json is a saved plan, not an instance" in err
    assert "is a saved plan, not an instance" in plan_err
    assert "tourplan instance" in err


@pytest.mark.parametrize("old, new", [("--budget", "--budget-pct"),
                                      ("--stations", "--stations-pct")])
def test_gap_budget_and_stations_options_do_not_mean_what_plan_means(old, new, capsys):
    """``tourplan plan --budget`` is a distance and ``--stations`` a CSV file; the gap
    families take percentages under other names (before: ``gap --budget 10`` was 10 %)."""
    assert cli.run(["gap", old, "10", "--out", "x"]) == 2
    err = capsys.readouterr().err
    assert f"{old} is {new}" in err and "tourplan plan" in err
    args = cli.build_parser().parse_args(["gap", "--budget-pct", "8", "--stations-pct", "5",
                                          "--out", "x"])
    assert (args.budget_pct, args.stations_pct) == (8.0, 5.0)


@pytest.mark.parametrize("argv", [["--time-limit", "nan"], ["--time-limit", "0"],
                                  ["--budget-pct", "0"], ["--stations-pct", "-1"],
                                  ["--budget-pct", "inf"]])
def test_gap_option_values_are_checked_before_any_work(argv, tmp_path, capsys):
    assert cli.run(["gap", *argv, "--out", str(tmp_path / "o")]) == 2
    assert argv[0] in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
