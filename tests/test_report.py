"""tourplan.report: gap sweeps, their reports, and the paper's experiment."""

from __future__ import annotations

import csv
import dataclasses
import functools
import importlib
import re
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tourplan as tp
from formulations import tsp
from tourplan import report
from tourplan.report import commands, families
from tourplan.report.rendering import PLOTS

# the module of sweep(), whose internals some tests drive directly
sweep_mod = importlib.import_module("tourplan.report.sweeps")

# one time limit per task, far above what these tiny tasks take even on a loaded machine, so
# that no number depends on the clock
TL = 60.0
TINY = dict(n=[12], seeds=2, stages=("cover", "tour", "energy"), time_limit=TL, progress=False)
CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium"
                                        if Path("/usr/bin/chromium").exists() else None)


def numbers(rows):
    """Every field but the runtime (the same arguments must give the same numbers)."""
    return [tuple(v for k, v in dataclasses.asdict(r).items() if k != "runtime") for r in rows]


@pytest.fixture(scope="module")
def small_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("gap")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rows = report.sweep(["paper", "clustered"], out=out, **TINY)
    missing = sweep_mod.exact_energy_method("leg") is None
    assert any("energy_tsp" in str(w.message) for w in caught) == missing
    files = report.render(rows, out, {"family": "paper clustered", "budget": 10})
    return out, rows, files


def test_small_sweep_writes_csv_html_and_plots(small_report):
    out, rows, files = small_report
    assert set(files) == {"runs.csv", "report.md", "report.html", *PLOTS}
    with open(out / "runs.csv", newline="") as fh:
        recs = list(csv.DictReader(fh))
    assert len(recs) == len(rows)
    assert set(report.FIELDS) >= {"family", "n", "seed", "stage", "model", "method", "cost",
                                  "bound", "status", "runtime", "ratio"}
    assert tuple(recs[0]) == report.FIELDS
    # 2 families x 2 seeds, every cover heuristic, exact ILP and two bounds per instance
    cover = [r for r in rows if r.stage == "cover"]
    assert len(cover) == 4 * (len(sweep_mod.COVER_HEURISTICS) + 3)
    assert {r.family for r in rows} == {"paper", "clustered"}
    for name in ("ratio_distribution.png", "ratio_vs_n.png", "runtime_vs_n.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (out / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == 3
    # self-contained: nothing is fetched (base64 data may spell "http" by chance: drop it first)
    bare = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page)
    assert "http" not in bare and "<script" not in bare
    md = (out / "report.md").read_text()
    assert "| cover |  | fastcover+ | heuristic | 4 | 4 |" in md
    assert "status counts" in md and "budget" in md


def test_rows_read_back_equal(small_report):
    out, rows, _ = small_report
    assert report.read_rows(out / "runs.csv") == rows


def test_ratios_against_proven_optima_and_bounds(small_report):
    _, rows, _ = small_report
    with_ratio = [r for r in rows if r.ratio is not None]
    assert {r.stage for r in with_ratio} >= {"cover", "tour"}
    for r in with_ratio:
        assert r.ratio >= 1 - 1e-9, r
        assert "below proven bound" not in r.note
    for r in rows:
        if r.kind == "exact" and r.status == "optimal":
            assert r.ratio == pytest.approx(1.0, abs=1e-9)
        if r.kind == "heuristic" and r.stage in ("cover", "tour"):
            assert r.ratio is not None
        if r.kind == "bound":
            assert r.cost is None and r.ratio is None
    # the paper's FastCover+ at n = 12 against the proven optimum, cross-checked here
    for r in rows:
        if r.stage == "cover" and r.method == "fastcover+":
            inst = next(s.instance for s in families.instances(r.family, [r.n], [r.seed]))
            opt = tp.cover(inst.pois, inst.radius, method="ilp").cost
            assert r.ratio == pytest.approx(tp.cover(inst.pois, 1.0, "fastcover+").cost / opt)


def test_energy_rows_pass_the_simulator(small_report):
    _, rows, _ = small_report
    energy = [r for r in rows if r.stage == "energy"]
    # a method that raised has no result to say its model, unless it declares one
    assert energy and all(r.model in ("leg", "battery") for r in energy if r.cost is not None)
    assert all(r.model in ("leg", "battery", "") for r in energy)
    assert all(r.status != "error" for r in energy)  # the contract (simulator) accepted all
    assert {r.status for r in energy} <= {"feasible", "infeasible", "optimal", "time_limit",
                                         "no_solution"}


def test_resume_adds_no_duplicate_rows(tmp_path):
    kw = dict(stages=("cover", "tour"), time_limit=TL, progress=False)
    first = report.sweep("paper", n=[10], seeds=1, out=tmp_path, **kw)
    # interrupt the next sweep by hand: a finished task, and one cut off mid-line
    grown = report.sweep("paper", n=[10], seeds=2, out=tmp_path, **kw)
    csv_path, done_path = tmp_path / "runs.csv", tmp_path / "runs.done"
    text = csv_path.read_text()
    csv_path.write_text(text[: len(text) - 40])
    done_path.write_text("".join(done_path.read_text().splitlines(keepends=True)[:-1]) + '{"ke')
    again = report.sweep("paper", n=[10], seeds=2, out=tmp_path, **kw)
    keys = [(r.instance, r.stage, r.model, r.method) for r in again]
    assert len(keys) == len(set(keys))
    assert numbers(again) == numbers(grown)
    assert report.read_rows(csv_path) == again
    assert numbers(again[: len(first)]) == numbers(first)
    # a resume with other settings is refused rather than mixed in
    with pytest.raises(tp.TourplanError, match="time_limit"):
        report.sweep("paper", n=[10], seeds=2, out=tmp_path, **{**kw, "time_limit": TL + 1})


def test_same_arguments_same_numbers_and_jobs():
    kw = dict(n=[10, 14], seeds=2, stages=("cover", "tour"), time_limit=TL, progress=False)
    one = report.sweep("clustered", **kw)
    two = report.sweep("clustered", jobs=2, **kw)
    assert numbers(one) == numbers(two)


@settings(max_examples=8)
@given(pts=st.lists(st.tuples(st.floats(-4, 4), st.floats(-4, 4)), min_size=2, max_size=9),
       seed=st.integers(0, 3))
def test_ratio_property_cover_and_tour(pts, seed):
    inst = tp.Instance(pois=np.array(pts), radius=1.0, budget=30.0,
                       stations=np.zeros((0, 2)))
    spec = families.InstanceSpec("file", "h", inst.n, seed, inst)
    cfg = sweep_mod._config(("cover", "tour"), 5.0, None)
    for stage in ("cover", "tour"):
        _, rows = sweep_mod.run_task(spec, stage, cfg)
        ref = max(r.bound for r in rows if r.kind in ("exact", "bound"))
        exact = next(r for r in rows if r.kind == "exact")
        assert exact.status == "optimal"  # tiny: proven
        assert ref == pytest.approx(exact.cost, rel=1e-9)
        for r in rows:
            if r.cost is not None:
                assert r.ratio >= 1 - 1e-9
                assert r.ratio == pytest.approx(r.cost / ref)


def test_energy_exact_reference_when_available(monkeypatch):
    """With an exact energy method the energy rows get ratios; here a stand-in, called through
    the energy registry like the real ones, whose bound is the Held-Karp bound of the
    straight-line tour (a valid bound in both models)."""

    def stand_in(inst, points, order, *, time_limit=None, seed=0, model="leg"):
        return tp.EnergyResult(cost=None, bound=float(tsp.lower_bound(points)), model=model,
                               status=tp.Status.NO_SOLUTION, method="exact")

    monkeypatch.setattr(sweep_mod, "exact_energy_method",
                        lambda model: functools.partial(stand_in, model=model))
    rows = report.sweep("paper", n=[25], seeds=[0, 1], stages=("energy",), time_limit=TL,
                        progress=False)
    exact = [r for r in rows if r.kind == "exact"]
    assert {r.model for r in exact} == {"leg", "battery"}
    leg = [r for r in rows if r.kind == "heuristic" and r.model == "leg" and r.cost is not None]
    assert leg and all(r.ratio is not None and r.ratio >= 1 - 1e-9 for r in leg)


def test_bad_family_file_gives_one_clear_error(tmp_path, capsys):
    bad = tmp_path / "broken.json"
    bad.write_text('{"pois": [[0, 0]], "radius": -1, "budget": 1}')
    with pytest.raises(tp.FormatError, match="broken.json"):
        report.sweep(str(bad), progress=False)
    for family in (str(bad), str(tmp_path / "missing.json"), "nonsense"):
        code = commands.main(["gap", "--family", family, "--out", str(tmp_path / "o"),
                              "--no-progress"])
        err = capsys.readouterr().err
        assert code == 1
        assert err.count("\n") == 1 and err.startswith("tourplan: error:")
        assert Path(family).name in err
    garbage = tmp_path / "garbage.json"
    garbage.write_text("{not json")
    assert commands.main(["gap", "--family", str(garbage), "--out", str(tmp_path / "o"),
                          "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "garbage.json" in err and "line 1" in err and err.count("\n") == 1


def test_families_are_seeded_and_in_the_square():
    a, b = families.clustered(80, seed=3), families.clustered(80, seed=3)
    assert a == b and a != families.clustered(80, seed=4)
    assert np.abs(a.pois).max() <= 25 and a.k == 175
    specs = families.instances("tsplib", n=[30], seeds=[0])
    assert len(specs) == len(families.tsplib_files())
    for s in specs:
        assert s.instance.n == 30 and np.abs(s.instance.pois).max() <= 25 + 1e-9
        assert s.instance.budget == pytest.approx(0.1 * 50 * np.sqrt(2))
    full = families.tsplib(families.TSPLIB_DIR / "eil51.tsp")
    assert full.n == 51


def test_tsplib_family_sweep():
    rows = report.sweep("tsplib", n=[15], seeds=1, stages=("cover",), time_limit=TL,
                        progress=False, methods={"cover": ["fastcover+"]})
    assert {r.family for r in rows} == {"tsplib"}
    assert all(r.ratio >= 1 - 1e-9 for r in rows if r.cost is not None)


def test_dask_backend_on_a_local_cluster():
    distributed = pytest.importorskip("distributed", reason="dask[distributed] not installed")
    kw = dict(n=[10], seeds=2, stages=("cover", "tour"), time_limit=TL, progress=False)
    local = report.sweep("paper", **kw)
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                       dashboard_address=None)
    try:
        on_dask = report.sweep("paper", backend="dask", scheduler=cluster.scheduler_address,
                               **kw)
    finally:
        cluster.close()
    assert numbers(on_dask) == numbers(local)


def test_experiment_paper_small(tmp_path):
    files = report.paper_experiment(tmp_path, ns=[40], runs=1, max_seeds=3, progress=False,
                                    ilp_time_limit=TL)
    for name in ("fig4_cover.png", "fig5_runtime.png", "fig6_length.png"):
        assert files[name].read_bytes()[:4] == b"\x89PNG"
    md = files["experiment.md"].read_text()
    for paper_value in ("562.7", "529.9", "514.5", "513.5", "5.33"):
        assert paper_value in md
    with open(files["experiment.csv"], newline="") as fh:
        recs = list(csv.DictReader(fh))
    fig4 = [r for r in recs if r["figure"] == "4"]
    disks = {r["method"]: int(r["locations"]) for r in fig4}
    assert disks["ilp"] <= min(disks.values())  # the exact cover is never beaten


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium installed (apt-get install chromium)")
def test_report_opens_in_headless_chromium(small_report, tmp_path):
    out, _, _ = small_report
    shot = tmp_path / "report.png"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}",
           f"--screenshot={shot}", "--window-size=1200,2000", "--enable-logging=stderr",
           "--v=0", (out / "report.html").resolve().as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line]
    assert not console, console
    assert shot.exists() and shot.stat().st_size > 10_000


def test_commands_wire_into_a_parser(tmp_path, capsys):
    import argparse

    ap = argparse.ArgumentParser(prog="tourplan")
    commands.add_commands(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(["experiment", "paper", "--out", "x", "--quick"])
    assert args.func is commands.cmd_experiment_paper and args.quick
    args = ap.parse_args(["gap", "--family", "paper", "--n", "8,9", "--out", "y"])
    assert args.func is commands.cmd_gap and args.n == [8, 9]
    with pytest.raises(SystemExit):
        ap.parse_args(["gap", "--n", "0", "--out", "y"])
    capsys.readouterr()
    out = tmp_path / "cli"
    assert commands.main(["gap", "--family", "paper", "--n", "8", "--seeds", "1", "--stages",
                          "cover", "--time-limit", "2", "--out", str(out), "--no-progress"]) == 0
    assert "rows; wrote" in capsys.readouterr().out
    assert (out / "report.html").exists() and len(report.read_rows(out / "runs.csv")) == 8


def test_a_failing_method_becomes_an_error_row(monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("solver crashed\nsecond line")

    monkeypatch.setattr(tsp, "lower_bound", broken)
    rows = report.sweep("paper", n=[10], seeds=1, stages=("tour",), time_limit=TL,
                        progress=False)
    bad = [r for r in rows if r.method == "held-karp"]
    assert len(bad) == 1 and bad[0].status == "error"
    assert bad[0].note == "RuntimeError: solver crashed" and bad[0].bound is None
    # the other runs of the task still ran, and their ratios use the exact model alone
    assert all(r.ratio >= 1 - 1e-9 for r in rows if r.kind != "bound")
