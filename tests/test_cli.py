"""The command line: every command, its --out read back by tp.load, exit codes, bad input,
Ctrl-C and closed pipes (the last two through a real subprocess)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import tourplan as tp
from tourplan.cli import main
from tourplan.io import read_route_csv

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _cli(*args, cwd, **kw):
    return subprocess.run([sys.executable, "-m", "tourplan.cli", *args], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=120, **kw)


@pytest.fixture
def ex(tmp_path, monkeypatch):
    for f in EXAMPLES.iterdir():
        shutil.copy(f, tmp_path / f.name)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_help_lists_commands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for word in ("demo", "instance", "cover", "plan", "check", "export", "fastcover+",
                 "christofides", "130 interrupted"):
        assert word in out


def test_demo_plans_and_plots(tmp_path, capsys):
    png, out = tmp_path / "demo.png", tmp_path / "demo.json"
    assert main(["demo", "--plot", str(png), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "paper n=200 B=10% C=7% seed=0" in text and "christofides" in text
    assert "leg model: feasible" in text and "status" in text and "bound" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert isinstance(tp.load(out), tp.Plan)


def test_instance_from_csv_files_round_trips(ex, capsys):
    assert main(["instance", "pois.csv", "--stations", "stations.csv", "--radius", "1",
                 "--budget", "4.5", "--start", "0,0", "--name", "example yard",
                 "--out", "inst.json"]) == 0
    assert tp.load("inst.json") == tp.load("instance.json")
    # a plan's instance can be written out too
    assert main(["plan", "instance.json", "--out", "p.json"]) == 0
    assert main(["instance", "p.json", "--out", "again.json"]) == 0
    assert tp.load("again.json") == tp.load("instance.json")


def test_plan_from_csv_with_options_seed_and_time_limit(ex, capsys):
    argv = ["plan", "pois.csv", "--stations", "stations.csv", "--radius", "1", "--budget", "4.5",
            "--start", "0,0", "--tour", "local-search", "--tour-option", "kicks=50", "--seed", "3",
            "--time-limit", "20", "--out", "p.json", "--plot", "p.png"]
    assert main(argv) == 0
    p = tp.load("p.json")
    assert isinstance(p, tp.Plan) and p.tour.method == "local-search" and p.instance.n == 30
    assert tp.simulate(p, instance=tp.load("instance.json").replace(name="pois")).feasible
    out = capsys.readouterr().out
    for word in ("stage", "status", "bound", "gap", "feasible"):
        assert word in out
    assert Path("p.png").read_bytes()[:4] == b"\x89PNG"


def test_cover_out_and_options(ex, capsys):
    assert main(["cover", "pois.csv", "--radius", "1", "--method", "ilp", "--time-limit", "30",
                 "--option", "threads=1", "--out", "c.json"]) == 0
    c = tp.load("c.json")
    assert isinstance(c, tp.CoverResult) and c.status is tp.Status.OPTIMAL and c.bound == c.cost
    assert main(["cover", "instance.json", "--method", "fastcover", "--plot", "c.png"]) == 0
    assert "30 points" in capsys.readouterr().out


def test_verbose_shows_exact_progress(ex, capsys):
    assert main(["cover", "pois.csv", "--radius", "1", "--method", "ilp", "--verbose"]) == 0
    assert "[disk_cover.solve" in capsys.readouterr().err


def test_check_and_export(ex, capsys):
    assert main(["plan", "instance.json", "--tour", "local-search", "--out", "p.json"]) == 0
    assert main(["check", "p.json", "--instance", "instance.json"]) == 0
    out = capsys.readouterr().out
    assert "verdict: feasible in the leg model" in out and "battery model: INFEASIBLE" in out
    assert main(["check", "p.json", "--model", "battery"]) == 3
    # a plan edited to claim a larger budget is caught against the trusted instance
    data = json.loads(Path("p.json").read_text())
    data["instance"]["budget"] = 100.0
    Path("edited.json").write_text(json.dumps(data))
    assert main(["check", "edited.json", "--model", "battery"]) == 0  # its own eyes
    assert main(["check", "edited.json", "--instance", "instance.json"]) == 3
    assert "budget" in capsys.readouterr().out
    p = tp.load("p.json")
    assert main(["export", "p.json", "--format", "csv", "--out", "route.csv"]) == 0
    assert np.array_equal(read_route_csv("route.csv").points, p.route.points)
    assert np.array_equal(tp.load("route.csv").indices, p.route.indices)
    assert main(["export", "p.json", "--out", "route.geojson"]) == 0
    back = tp.load("route.geojson")
    assert isinstance(back, tp.Route) and np.array_equal(back.codes, p.route.codes)
    gj = json.loads(Path("route.geojson").read_text())
    assert gj["type"] == "FeatureCollection" and gj["features"][0]["geometry"]["type"] == \
        "LineString"


@pytest.mark.parametrize(
    "argv, code, words",
    [
        (["cover", "missing.json"], 1, "missing.json: no such file"),
        (["cover", "pts.csv"], 1, "give --radius"),
        (["cover", "bad.json"], 1, "invalid JSON at line 1"),
        (["cover", "pts.csv", "--radius", "1", "--method", "nope"], 1, "unknown cover method"),
        (["plan", "--paper", "n=x"], 1, "n must be int"),
        (["plan", "--paper", "colour=3"], 1, "expected key=value"),
        (["plan"], 1, "give an instance file"),
        (["plan", "pts.csv", "--radius", "1"], 1, "give --budget"),
        (["plan", "instance.json", "--tour", "nope"], 1, "unknown tour method 'nope'"),
        (["plan", "instance.json", "--tour-option", "bogus=1"], 1, "takes no option(s) bogus"),
        (["plan", "instance.json", "--out", "nodir/p.json"], 1, "does not exist"),
        (["plan", "instance.json", "--plot", "."], 1, "is a directory"),
        (["plan", "p.json"], 1, "is a saved plan, not an instance"),
        (["plan", "pts.csv", "--radius", "1", "--budget", "4", "--stations", "instance.json"],
         1, "is JSON, not a CSV"),
        (["plan", "pts.csv", "--radius", "1", "--budget", "1e20"], 1, "rescale"),
        (["check", "instance.json"], 1, "is an instance, not a plan"),
        (["plan", "instance.json", "--budget", "2"], 3, "cannot route the leg"),
        (["plan", "instance.json", "--tour", "ortools", "--tour-option", "time_limit=1e-9"],
         None, ""),
    ],
)
def test_errors_are_one_line_with_their_exit_code(ex, capsys, argv, code, words):
    Path("pts.csv").write_text("0,0\n1,1\n")
    Path("bad.json").write_text("{oops")
    main(["plan", "instance.json", "--out", "p.json"])
    capsys.readouterr()
    got = main(argv)
    err = capsys.readouterr().err
    if code is None:  # may or may not find a tour: either a plan or one line, never a traceback
        assert got in (0, 1, 4) and "Traceback" not in err and err.count("\n") <= 1
        return
    assert got == code, err
    assert err.startswith("tourplan: "), err
    assert words in err and "Traceback" not in err and err.count("\n") == 1


def test_usage_errors_exit_2(capsys):
    assert main(["plan", "--bogus"]) == 2
    assert main(["cover", "x.csv", "--time-limit", "nan"]) == 2
    assert main(["cover", "x.csv", "--time-limit", "-1"]) == 2
    assert main(["plan", "x.csv", "--start", "1"]) == 2
    assert "time-limit" in capsys.readouterr().err


# ----------------------------------------------------------------------- real processes
def test_closed_pipe_is_quiet(tmp_path):
    proc = subprocess.run(f"{sys.executable} -m tourplan.cli demo --plot d.png | head -1",
                          shell=True, cwd=tmp_path, env=_env(), capture_output=True, text=True,
                          timeout=120, executable="/bin/bash")
    assert proc.returncode == 0
    assert proc.stdout.startswith("instance: paper") and proc.stdout.count("\n") == 1
    assert proc.stderr == ""
    # and the command itself, not only head, ended with 0
    proc = subprocess.run(f"set -o pipefail; {sys.executable} -m tourplan.cli plan "
                          f"--paper n=50 | head -1", shell=True, cwd=tmp_path, env=_env(),
                          capture_output=True, text=True, timeout=120, executable="/bin/bash")
    assert proc.returncode == 0 and proc.stderr == ""


def test_ctrl_c_on_a_long_exact_solve_exits_130_at_once(tmp_path):
    pts = np.random.default_rng(0).uniform(0, 20, (3000, 2))  # building candidates: > 10 s
    np.savetxt(tmp_path / "dense.csv", pts, delimiter=",")
    proc = subprocess.Popen([sys.executable, "-m", "tourplan.cli", "cover", "dense.csv",
                             "--radius", "1", "--method", "ilp"], cwd=tmp_path, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)  # imports done, deep in the candidate build (C and numba code)
    assert proc.poll() is None, proc.communicate()
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    waited = time.monotonic() - t0
    assert proc.returncode == 130
    assert err == "tourplan: interrupted\n"
    assert waited < 3.0, f"took {waited:.1f} s to stop"  # the requirement, not a benchmark


@pytest.mark.parametrize("how, code, words", [
    ("no_solution", 4, "tourplan: no solution: "), ("infeasible", 3, "tourplan: infeasible: "),
    ("crash", 1, "tourplan: internal error: ZeroDivisionError"),
    ("memory", 1, "tourplan: error: out of memory"), ("lie", 1, "tourplan: error: ")])
def test_stage_outcomes_map_to_exit_codes(ex, capsys, monkeypatch, how, code, words):
    import dataclasses

    from tourplan.tour import TOUR_METHODS
    from tourplan.tour.base import make_result

    def method(D, *, points=None):
        res = make_result(D, np.r_[np.arange(len(D)), 0], "test")
        if how == "no_solution":
            return dataclasses.replace(res, status=tp.Status.NO_SOLUTION)
        if how == "infeasible":
            return dataclasses.replace(res, status=tp.Status.INFEASIBLE)
        if how == "crash":
            return 1 / 0
        if how == "memory":
            raise MemoryError
        return dataclasses.replace(res, cost=res.cost / 2)

    monkeypatch.setitem(TOUR_METHODS._methods, "test-outcome", method)
    assert main(["plan", "instance.json", "--tour", "test-outcome"]) == code
    err = capsys.readouterr().err
    assert err.startswith(words) and err.count("\n") == 1 and "Traceback" not in err, err


def test_diagnose_lists_unservable_locations_and_min_budget(ex, capsys):
    assert main(["diagnose", "instance.json"]) == 3  # some locations cannot be served
    out = capsys.readouterr().out
    assert "battery model:" in out and "smallest budget with a plan B* =" in out
    b_star = float(out.split("battery model:")[1].split("B* = ")[1].split()[0])
    inst = tp.load("instance.json")
    assert b_star == pytest.approx(tp.min_budget(inst, model="battery"))


def test_demo_shows_a_battery_feasible_plan(ex, capsys):
    assert main(["demo", "--plot", "demo.png"]) == 0
    out = capsys.readouterr().out
    assert "smallest budget with a plan over these locations is B* =" in out
    assert "simulation, battery model: feasible" in out
