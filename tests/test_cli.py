"""The command line: every command, its --out read back by tp.load, exit codes, bad input,
Ctrl-C and closed pipes (the last two through a real subprocess)."""

import json
import os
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

# `tourplan plan` as it ran before presets: the paper's pipeline
PAPER_PLAN = ["plan", "--preset", "paper"]

ROOT = Path(__file__).resolve().parent.parent


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _cli(*args, cwd, **kw):
    return subprocess.run([sys.executable, "-m", "tourplan.cli", *args], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=120, **kw)


@pytest.fixture
def ex(examples):  # a copy of examples/, the working directory (conftest.py)
    return examples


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
    assert main([*PAPER_PLAN, "instance.json", "--out", "p.json"]) == 0
    assert main(["instance", "p.json", "--out", "again.json"]) == 0
    assert tp.load("again.json") == tp.load("instance.json")


def test_plan_from_csv_with_options_seed_and_time_limit(ex, capsys):
    argv = [*PAPER_PLAN, "pois.csv", "--stations", "stations.csv", "--radius", "1",
            "--budget", "4.5", "--start", "0,0", "--tour", "local-search", "--tour-option",
            "kicks=50", "--seed", "3",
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
    assert main([*PAPER_PLAN, "instance.json", "--tour", "local-search", "--out", "p.json"]) == 0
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
        ([*PAPER_PLAN, "--paper", "n=x"], 1, "n must be int"),
        ([*PAPER_PLAN, "--paper", "colour=3"], 1, "expected key=value"),
        (["plan"], 1, "give an instance file"),
        ([*PAPER_PLAN, "pts.csv", "--radius", "1"], 1, "give --budget"),
        ([*PAPER_PLAN, "instance.json", "--tour", "nope"], 1, "unknown tour method 'nope'"),
        ([*PAPER_PLAN, "instance.json", "--tour-option", "bogus=1"], 1, "takes no option(s) bogus"),
        ([*PAPER_PLAN, "instance.json", "--out", "nodir/p.json"], 1, "does not exist"),
        ([*PAPER_PLAN, "instance.json", "--plot", "."], 1, "is a directory"),
        ([*PAPER_PLAN, "p.json"], 1, "is a saved plan, not an instance"),
        ([*PAPER_PLAN, "pts.csv", "--radius", "1", "--budget", "4", "--stations", "instance.json"],
         1, "is JSON, not a CSV"),
        ([*PAPER_PLAN, "pts.csv", "--radius", "1", "--budget", "1e20"], 1, "rescale"),
        (["check", "instance.json"], 1, "is an instance, not a plan"),
        ([*PAPER_PLAN, "instance.json", "--budget", "2"], 3, "cannot route the leg"),
        ([*PAPER_PLAN, "instance.json", "--tour", "ortools", "--tour-option", "time_limit=1e-9"],
         None, ""),
    ],
)
def test_errors_are_one_line_with_their_exit_code(ex, capsys, argv, code, words):
    Path("pts.csv").write_text("0,0\n1,1\n")
    Path("bad.json").write_text("{oops")
    main([*PAPER_PLAN, "instance.json", "--out", "p.json"])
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
    assert main([*PAPER_PLAN, "--bogus"]) == 2
    assert main(["cover", "x.csv", "--time-limit", "nan"]) == 2
    assert main(["cover", "x.csv", "--time-limit", "-1"]) == 2
    assert main([*PAPER_PLAN, "x.csv", "--start", "1"]) == 2
    err = capsys.readouterr().err
    assert "time-limit" in err and err.count("\n") == 4  # one line each


@pytest.mark.parametrize("argv, words", [
    ([*PAPER_PLAN, "instance.json", "--tour", "local-search", "--tour-option", "kicks=-5"],
     "--tour-option kicks=-5: expected an integer >= 0"),
    ([*PAPER_PLAN, "instance.json", "--tour", "local-search", "--tour-option", "kicks=abc"],
     "--tour-option kicks=abc: expected an integer >= 0"),
    ([*PAPER_PLAN, "instance.json", "--tour", "2-opt", "--tour-option", "kicks=2.5"],
     "--tour-option kicks=2.5: expected an integer >= 0"),
    ([*PAPER_PLAN, "instance.json", "--tour", "local-search", "--tour-option", "kicks=true"],
     "--tour-option kicks=true: expected an integer"),
    ([*PAPER_PLAN, "instance.json", "--tour", "ortools", "--tour-option", "first_solution=5"],
     "--tour-option first_solution=5: expected text"),
    ([*PAPER_PLAN, "instance.json", "--tour", "local-search", "--tour-option", "time_limit=-1"],
     "--tour-option time_limit must be finite and > 0"),
    ([*PAPER_PLAN, "instance.json", "--tour", "christofides", "--tour-option", "time_limit=0"],
     "--tour-option time_limit must be finite and > 0"),  # a method that takes no limit
    ([*PAPER_PLAN, "instance.json", "--energy", "battery-search", "--energy-option",
      "max_rounds=-1"], "--energy-option max_rounds=-1: expected an integer >= 0"),
    (["cover", "instance.json", "--method", "ilp", "--option", "threads=-3"],
     "--option threads=-3: expected an integer >= 0"),
    (["cover", "instance.json", "--method", "ilp", "--option", "threads=abc"],
     "--option threads=abc: expected an integer >= 0 or null"),
    (["cover", "instance.json", "--method", "ilp", "--option", "verbose=1"],
     "--option verbose=1: expected true or false"),
    (["diagnose", "instance.json", "--show", "-1"], "argument --show: expected an integer >= 0"),
    ([*PAPER_PLAN, "instance.json", "--seed", "-1"], "argument --seed: expected an integer >= 0"),
])
def test_bad_option_values_are_usage_errors_naming_option_and_value(ex, capsys, argv, words):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""  # refused before any work
    assert err.startswith(f"tourplan {argv[0]}: error: ") and err.count("\n") == 1, err
    assert words in err and "Traceback" not in err, err


def test_good_option_values_still_pass(ex, capsys):
    assert main([*PAPER_PLAN, "instance.json", "--tour", "local-search", "--tour-option", "kicks=0",
                 "--tour-option", "kicks=null", "--tour-option", "neighbours=5"]) == 0
    assert main(["cover", "instance.json", "--method", "ilp", "--option", "threads=null",
                 "--option", "verbose=false", "--option", "time_limit=30"]) == 0


@pytest.mark.parametrize("argv", [
    [*PAPER_PLAN, "instance.json", "--out", "instance.json"],
    [*PAPER_PLAN, "instance.json", "--out", "./sub/../instance.json"],
    [*PAPER_PLAN, "instance.json", "--out", "link.json"],  # a hard link to instance.json
    [*PAPER_PLAN, "instance.json", "--plot", "instance.json"],
    [*PAPER_PLAN, "pois.csv", "--stations", "stations.csv", "--radius", "1", "--budget", "4.5",
     "--out", "stations.csv"],
    ["instance", "pois.csv", "--radius", "1", "--budget", "4.5", "--out", "pois.csv"],
    ["instance", "instance.json", "--out", "instance.json"],
    ["cover", "instance.json", "--out", "instance.json"],
    ["export", "p.json", "--out", "p.json", "--format", "geojson"],
])
def test_out_never_overwrites_an_input(ex, capsys, argv):
    main([*PAPER_PLAN, "instance.json", "--out", "p.json"])
    Path("sub").mkdir()
    os.link("instance.json", "link.json")
    before = {f: Path(f).read_bytes() for f in ("instance.json", "pois.csv", "stations.csv",
                                                "p.json")}
    capsys.readouterr()
    assert main(argv) == 1
    out, err = capsys.readouterr()
    assert "is an input of this command" in err and err.count("\n") == 1, err
    assert out == ""  # before any work
    assert {f: Path(f).read_bytes() for f in before} == before


@pytest.mark.parametrize("argv, words", [
    ([*PAPER_PLAN, "--paper", "n=50", "--out", "p.png", "--plot", "p.png"],
     "also the file of --out"),
    ([*PAPER_PLAN, "--paper", "n=50", "--plot", "p.txt"], "give a file name ending in .png"),
    ([*PAPER_PLAN, "--paper", "n=50", "--plot", "p"], "give a file name ending in .png"),
    (["instance", "--paper", "n=50", "--plot", "p.json"], "give a file name ending in .png"),
    ([*PAPER_PLAN, "--paper", "n=50", "--out", "instance.json/p.json"], "is not a directory"),
    (["demo", "--out", "tourplan-demo.png"], "also the file of --out"),
    (["demo", "--out", "tourplan-demo-battery.png"], "also the file of --out"),
])
def test_output_paths_are_checked_before_any_work(ex, capsys, argv, words):
    assert main(argv) == 1
    out, err = capsys.readouterr()
    assert out == "" and words in err and err.count("\n") == 1, err
    assert not any(Path(f).exists() for f in ("p.png", "p.txt", "p", "p.json"))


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
                          f"--preset paper --paper n=50 | head -1", shell=True, cwd=tmp_path,
                          env=_env(), capture_output=True, text=True, timeout=120,
                          executable="/bin/bash")
    assert proc.returncode == 0 and proc.stderr == ""


def _read_until(proc, text: str, guard: float = 300.0) -> str:
    """Read the child's stderr until a line holding ``text`` (a readiness signal, not a
    sleep); ``guard`` only stops a hung child from hanging the suite."""
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    seen = []
    end = time.monotonic() + guard
    while time.monotonic() < end:
        if sel.select(timeout=1.0):
            line = proc.stderr.readline()
            assert line, f"the child ended before {text!r}: {''.join(seen)}"
            seen.append(line)
            if text in line:
                return "".join(seen)
    raise AssertionError(f"no {text!r} line within {guard} s: {''.join(seen)}")


def _kill_group(proc) -> None:
    """Kill every process of the child's session: the launcher forks a worker into a process
    group of its own, so killing the launcher, or its group, left the worker solving on (an
    orphan that loaded the machine for 40 minutes).  The child was started in a new session,
    so its session id is its pid, and the worker keeps it."""
    pids = [proc.pid]
    if os.path.isdir("/proc"):
        for name in os.listdir("/proc"):
            try:
                if name.isdigit() and int(name) != proc.pid and os.getsid(int(name)) == proc.pid:
                    pids.append(int(name))
            except OSError:
                continue  # gone meanwhile, or not ours to ask
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    proc.wait()


def _dense(tmp_path):
    pts = np.random.default_rng(0).uniform(0, 20, (3000, 2))  # minutes of exact cover
    np.savetxt(tmp_path / "dense.csv", pts, delimiter=",")
    return ["cover", "dense.csv", "--radius", "1", "--method", "ilp"]


@pytest.mark.parametrize("module", ["tourplan.cli", "tourplan_launcher"])
def test_ctrl_c_on_a_long_exact_solve_exits_130(tmp_path, module):
    # --verbose announces the candidate build (C and numba code, seconds) before it starts:
    # Ctrl-C is sent then, whatever the load, instead of after a guessed sleep
    proc = subprocess.Popen([sys.executable, "-m", module, *_dense(tmp_path),
                             "--verbose"], cwd=tmp_path, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _read_until(proc, "candidate-cover entries to build")
        proc.send_signal(signal.SIGINT)
        # a hang guard only (uninterrupted, the solve runs on for minutes): the exit took
        # at most 0.1 s after the signal at 0-60 s into the solve under load 10, but the
        # 120 s guard fired once under load 8-10, so it is generous; a pass never waits on it
        out, err = proc.communicate(timeout=600)
    finally:
        _kill_group(proc)
    assert proc.returncode == 130, err
    assert err.endswith("tourplan: interrupted\n") and err.count("interrupted") == 1, err
    assert out == "" and "Traceback" not in err  # killed: no cover was printed


@pytest.mark.parametrize("launcher", ["tourplan_launcher", "console script"])
def test_ctrl_c_during_start_up_exits_130_with_one_line(tmp_path, launcher):
    """While the library is imported (most of a second, seconds under load): one line, 130,
    never a KeyboardInterrupt traceback (the console script is tourplan_launcher:main)."""
    if launcher == "console script":
        code = "import sys; from tourplan_launcher import main; sys.exit(main())"
        argv = [sys.executable, "-c", code]
    else:
        argv = [sys.executable, "-m", "tourplan_launcher"]
    env = {**_env(), "TOURPLAN_STARTUP_LINE": "1"}
    proc = subprocess.Popen([*argv, *_dense(tmp_path)], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        assert _read_until(proc, "tourplan: starting") == "tourplan: starting\n"
        proc.send_signal(signal.SIGINT)  # at once: the heavy imports are still ahead
        out, err = proc.communicate(timeout=120)
    finally:
        _kill_group(proc)
    assert proc.returncode == 130, err
    assert err == "tourplan: interrupted\n" and out == ""


def test_console_script_is_the_launcher():
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["tourplan"] == "tourplan_launcher:main"
    # and the launcher imports nothing heavy before it handles Ctrl-C
    code = ("import sys, tourplan_launcher; "
            "print(sorted(m for m in ('numpy', 'scipy', 'tourplan') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True,
                          text=True, timeout=120)
    assert proc.stdout.strip() == "[]", proc.stderr


def test_a_signal_while_forking_waits_for_the_child_pid(monkeypatch):
    """supervised() installs its handler before fork; a signal that arrives before the pid
    is known is deferred (acted on at once after), never lost and never a traceback."""
    import types

    from tourplan import interrupt

    exits, lines = [], []
    fake_os = types.SimpleNamespace(getpid=os.getpid, _exit=exits.append,
                                    write=lambda fd, data: lines.append(data))
    monkeypatch.setattr(interrupt, "os", fake_os)  # this module's os only
    sup = interrupt._Supervisor()
    sup.phase = "forking"
    sup.on_signal(signal.SIGINT, None)
    assert sup.pending and exits == []
    sup.phase = "before"
    sup.on_signal(signal.SIGINT, None)
    assert exits == [130] and lines == [b"tourplan: interrupted\n"]

    # once the pid is known, the same signal kills the child's group and reaps it
    child = subprocess.Popen(["sleep", "600"], start_new_session=True)
    reaped = []
    fake_os.killpg, fake_os.kill = os.killpg, os.kill
    fake_os.waitpid = lambda pid, options: reaped.append(os.waitpid(pid, options))
    sup.child, sup.phase = child.pid, "running"
    sup.on_signal(signal.SIGINT, None)
    assert exits == [130, 130]
    assert [os.waitstatus_to_exitcode(st) for _, st in reaped] == [-signal.SIGKILL]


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
    assert main([*PAPER_PLAN, "instance.json", "--tour", "test-outcome"]) == code
    err = capsys.readouterr().err
    assert err.startswith(words) and err.count("\n") == 1 and "Traceback" not in err, err


def test_diagnose_lists_unservable_locations_and_min_budget(ex, capsys):
    assert main(["diagnose", "instance.json"]) == 3  # some locations cannot be served
    out = capsys.readouterr().out
    assert "battery model:" in out and "smallest budget with a plan B* =" in out
    b_star = float(out.split("battery model:")[1].split("B* = ")[1].split()[0])
    assert b_star == pytest.approx(tp.min_budget(tp.load("instance.json"), model="battery"))


def test_demo_shows_a_battery_feasible_plan(ex, capsys):
    assert main(["demo", "--plot", "demo.png"]) == 0
    out = capsys.readouterr().out
    assert "smallest budget with a plan over these locations is B* =" in out
    assert "simulation, battery model: feasible" in out
