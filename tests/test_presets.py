"""Presets (issue 18): the paper's pipeline by name, a default that flies, exact never worse."""

import inspect

import numpy as np
import pytest

import tourplan as tp
from tourplan.cli import main
from tourplan.deadline import Deadline
from tourplan.presets import DEFAULT_PRESET, PRESETS, Preset, get_preset, register_preset


def _paper_by_hand(inst):
    """Algorithm 4 from the stage functions themselves (not from plan()'s defaults)."""
    cov = tp.cover(inst.pois, inst.radius, method="fastcover+")
    pts = np.vstack([inst.start, cov.centres])
    order = tp.tour(pts, method="christofides").order
    return tp.ENERGY_METHODS.call("leg", inst, pts, order)


def test_the_paper_preset_reproduces_algorithm_4_on_ten_seeds():
    done = 0
    for seed in range(10):
        inst = tp.Instance.paper(n=80, budget_pct=15, stations_pct=7, seed=seed)
        try:
            p = tp.plan(inst, preset="paper")
        except tp.InfeasibleError:
            with pytest.raises(tp.InfeasibleError):
                _paper_by_hand(inst)
            continue
        ref = _paper_by_hand(inst)
        assert p.length == ref.cost  # identical, not close
        assert [r.method for r in p.results.values()] == ["fastcover+", "christofides", "leg"]
        done += 1
    assert done >= 8


def test_the_default_is_a_battery_plan_with_relocation_and_the_tour_default():
    d = PRESETS[DEFAULT_PRESET]
    assert d.tour == inspect.signature(tp.tour).parameters["method"].default  # tp.tour agrees
    inst = tp.Instance.paper(n=25, budget_pct=30, stations_pct=10, seed=1)
    p = tp.plan(inst, seed=0)
    assert list(p.results) == ["cover", "tour", "relocate", "energy"]
    assert p.cover.method == "auto" and p.tour.method == d.tour
    assert p.energy_model == "battery" and tp.simulate(p, "battery").feasible


@pytest.mark.parametrize("seed", range(2))
def test_the_default_plan_flies_with_the_reserve(seed):
    inst = tp.Instance.paper(n=20, budget_pct=35, stations_pct=10, seed=seed).replace(
        reserve=0.1)
    p = tp.plan(inst, seed=0)
    sim = tp.simulate(p, "battery")
    assert sim.feasible, sim.problems
    assert all(f.charge_left >= -1e-9 for f in p.flights())


def test_explicit_arguments_override_the_preset():
    inst = tp.Instance.paper(n=40, budget_pct=30, stations_pct=10, seed=1)
    p = tp.plan(inst, cover="greedy", relocate=False, model="leg")
    assert [r.method for r in p.results.values()] == ["greedy", "local-search", "leg"]
    q = tp.plan(inst, preset="paper", relocate=True, tour="local-search")
    assert q.relocate is not None and q.cover.method == "fastcover+"
    # the preset's options go to its own methods only: fastcover+ takes no time_limit
    r = tp.plan(inst, cover="fastcover+", cover_options={}, model="leg", relocate=False)
    assert r.cover.method == "fastcover+"


def test_presets_are_a_table_a_user_can_extend():
    with pytest.raises(ValueError, match="unknown preset 'nope'; valid: .*paper"):
        tp.plan(tp.Instance.paper(n=5), preset="nope")
    mine = Preset("mine-test", "greedy and 2-opt, leg model", cover="greedy", tour="2-opt",
                  model="leg")
    register_preset(mine)
    try:
        with pytest.raises(ValueError, match="already registered"):
            register_preset(mine)
        p = tp.plan(tp.Instance.paper(n=30, budget_pct=30, seed=0), preset="mine-test")
        assert [r.method for r in p.results.values()] == ["greedy", "2-opt", "leg"]
        assert get_preset(mine) is mine
    finally:
        PRESETS.pop("mine-test")


def test_no_battery_plan_says_so_and_names_the_paper_preset():
    inst = tp.Instance.paper(n=60, seed=2)  # locations out of reach in the battery model
    with pytest.raises(tp.InfeasibleError) as err:
        tp.plan(inst, seed=0)
    msg = str(err.value)
    assert "no plan in the battery model at B = " in msg and "preset='paper'" in msg
    assert err.value.locations


def test_auto_cover_is_the_ilp_where_it_fits():
    inst = tp.Instance.paper(n=100, seed=0)
    auto = tp.cover(inst.pois, inst.radius, method="auto")
    ilp = tp.cover(inst.pois, inst.radius, method="ilp")
    assert auto.cost == ilp.cost and auto.status is tp.Status.OPTIMAL
    # with no time at all: still a cover (the fewest of the fallback and greedy), not optimal
    cut = tp.cover(inst.pois, inst.radius, method="auto", time_limit=Deadline.after_checks(0))
    greedy = tp.cover(inst.pois, inst.radius, method="greedy")
    assert cut.cost <= greedy.cost


# ------------------------------------------------------------------ exact mode
def _small(i):
    return tp.Instance.paper(n=4 + i % 5, budget_pct=30 + 2 * (i % 5), stations_pct=8,
                             seed=100 + i)


@pytest.mark.parametrize("i", range(20))
def test_exact_mode_is_never_longer_than_the_default_heuristic(i):
    inst = _small(i)
    try:
        heuristic = tp.plan(inst, seed=0)
    except tp.InfeasibleError:
        pytest.skip("no battery plan at this budget")
    # the exact energy stage cut after a few checks (no wall clock)
    d = Deadline.after_checks(3 * i)
    exact = tp.plan(inst, mode="exact", seed=0, energy_options={"time_limit": d})
    assert exact.length <= heuristic.length * (1 + 1e-12)
    assert tp.simulate(exact, "battery").feasible
    if exact.energy.method == "exact-battery" and exact.energy.status is tp.Status.TIME_LIMIT:
        assert any("time_limit" in "".join(r) for r in exact.summary_rows())


def test_exact_mode_without_a_heuristic_plan_runs_the_exact_pipeline():
    inst = tp.Instance.paper(n=60, seed=2)  # no battery plan: the exact stage proves it
    with pytest.raises(tp.InfeasibleError) as err:
        tp.plan(inst, mode="exact", time_limit=60)
    assert err.value.locations


# ------------------------------------------------------------------ what a user sees
def test_plan_and_instance_plot_and_notebook_html():
    inst = tp.Instance.paper(n=20, budget_pct=30, seed=0)
    p = tp.plan(inst, preset="paper")
    assert p.plot().has_data() and inst.plot().has_data()
    html = p._repr_html_()
    assert html.count("<table") == 1 and "<svg" in html and "fastcover+" in html
    cell = p.cover._repr_html_()
    assert "<table" in cell and "fastcover+" in cell


def test_cli_preset_and_relocate(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["plan", "--paper", "n=20,budget=30,stations=10,seed=0", "--preset", "paper",
                 "--relocate"]) == 0
    out = capsys.readouterr().out
    assert "fastcover+" in out and "relocate  socp" in out and "christofides" in out
    assert main(["plan", "--paper", "n=20,budget=30,stations=10,seed=0"]) == 0
    out = capsys.readouterr().out
    assert "battery-search" in out and "simulation, battery model: feasible" in out
    assert main(["plan", "--paper", "n=60,seed=2"]) == 3
    err = capsys.readouterr().err
    assert "--preset paper" in err and "battery model" in err


# ------------------------------------------------------------------ the report's plan stage
def _plan_rows(inst, deadline):
    from tourplan.report.families import InstanceSpec
    from tourplan.report.sweeps import _config, run_task

    cfg = _config(("plan",), 20.0, None)
    spec = InstanceSpec("paper", inst.name, inst.n, 0, inst)
    _, rows = run_task(spec, "plan", cfg, deadline)
    return rows


def test_the_report_plan_stage_gives_plan_over_whole_plan_bound():
    # 50 stations (2 %): with 200 (8 %) the exact battery stage took 38 s here and 375 s in
    # one CI run (the suite's slowest test by far)
    inst = tp.Instance.paper(n=4, budget_pct=35, stations_pct=2, seed=3)
    # no wall limit: under load a 30 s limit cut the whole-plan bound's row
    rows = _plan_rows(inst, Deadline.of(None))
    by = {(r.model, r.method): r for r in rows}
    assert {("leg", "preset:paper"), ("leg", "preset:default"), ("battery", "preset:default"),
            ("battery", "exact:default"), ("leg", "whole-plan"), ("battery", "whole-plan")} \
        <= set(by)
    for r in rows:
        assert r.status != "error", r.note
        if r.kind != "bound":
            assert r.ratio is not None and r.ratio >= 1.0  # plan length / whole-plan bound
            assert r.bound is None  # a stage bound is no bound on every plan
    # never longer (beyond the rounding of two sums of the same legs)
    assert by[("battery", "exact:default")].cost <= by[("battery", "preset:default")].cost * (
        1 + 1e-12)


def test_the_report_plan_stage_says_when_a_limit_cut_the_search():
    inst = tp.Instance.paper(n=4, budget_pct=35, stations_pct=2, seed=3)
    rows = _plan_rows(inst, Deadline.after_checks(2))
    cut = [r for r in rows if r.status == "time_limit"]
    assert cut and all("a time limit cut the search" in r.note for r in cut)
