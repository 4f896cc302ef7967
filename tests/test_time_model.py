"""The time model (issue 17, item 4): flight, service and charging times, mission duration in
the simulator, the flights, the summary and the exports, and battery-search minimising it."""

from __future__ import annotations

import csv
import io
import itertools
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import tourplan as tp
from tourplan.cli import main
from tourplan.energy import ENERGY_METHODS
from tourplan.errors import InfeasibleError
from tourplan.flights import split_flights
from tourplan.models import BATTERY, MODELS, TIME, TimeModel
from tourplan.simulate import simulate_route

# s (0, 0) -> A (4, 0) -> station C (4, 3) -> B (0, 3) -> s: segments 4, 3, 4, 3 (14 m)
ROUTE = tp.Route.from_waypoints([("start", 0, 0.0, 0.0), ("service", 0, 4.0, 0.0),
                                 ("station", 0, 4.0, 3.0), ("service", 1, 0.0, 3.0),
                                 ("start", 0, 0.0, 0.0)])
LOCS = np.array([[4.0, 0.0], [0.0, 3.0]])
ORDER = [0, 1, 2, 0]


def square(**kw):
    # B = 20 energy units at 1.5 per metre: 13.3 m per charge, so the 14 m need the station
    return tp.Instance(pois=LOCS, radius=0.1, budget=20.0, stations=[[4.0, 3.0]], **kw)


def test_hand_computed_duration_with_a_charge_rate():
    model = TimeModel(speed=2, energy_per_metre=1.5, charge_rate=3, service_time=5)
    sim = simulate_route(square(), LOCS, ORDER, ROUTE, length=14.0, model=model)
    # flight 14 m / 2 m/s = 7 s; service 2 x 5 s; at C 7 m x 1.5 = 10.5 refilled at 3 /s
    assert sim.feasible and sim.model == "time"
    assert sim.duration == pytest.approx(7 + 10 + 3.5)
    np.testing.assert_allclose(sim.soc, [20, 14, 9.5, 14, 9.5])  # energy units, not metres
    f1, f2 = split_flights(square(), ROUTE, model)
    # take off 0, A at 2 s, leave it at 7 s, land on C at 8.5 s, charge 3.5 s
    assert (f1.start_time, f1.end_time, f1.charge_time) == pytest.approx((0, 8.5, 3.5))
    assert (f1.travel_time, f1.service_time, f1.duration) == pytest.approx((3.5, 5, 8.5))
    assert (f2.start_time, f2.end_time, f2.charge_time) == pytest.approx((12, 20.5, 0))
    assert f1.energy == pytest.approx(10.5) and f1.charge_left == pytest.approx(9.5)
    clock = model.timing(square(), ROUTE)
    np.testing.assert_allclose(clock.arrive, [0, 2, 8.5, 14, 20.5])
    np.testing.assert_allclose(clock.depart, [0, 7, 12, 19, 20.5])


def test_hand_computed_duration_with_swaps_and_with_both():
    swap = TimeModel(speed=2, energy_per_metre=1.5, swap_time=30, service_time=5)
    assert simulate_route(square(), LOCS, ORDER, ROUTE, model=swap).duration == \
        pytest.approx(7 + 10 + 30)
    both = swap.configure(charge_rate=3)  # dock 30 s, then charge at 3 /s
    assert simulate_route(square(), LOCS, ORDER, ROUTE, model=both).duration == \
        pytest.approx(7 + 10 + 30 + 3.5)
    # the reserve holds half of B: 10.5 > 10 usable before C
    tight = simulate_route(square(reserve=0.5), LOCS, ORDER, ROUTE, model=both)
    assert not tight.feasible and any("runs out" in p for p in tight.problems)


def test_a_charge_at_s_mid_route_takes_time_and_the_ends_do_not():
    inst = tp.Instance(pois=[[4.0, 0.0], [-4.0, 0.0]], radius=0.1, budget=9.0,
                       depot_charges=True)
    route = tp.Route.from_waypoints([("start", 0, 0.0, 0.0), ("service", 0, 4.0, 0.0),
                                     ("start", 0, 0.0, 0.0), ("service", 1, -4.0, 0.0),
                                     ("start", 0, 0.0, 0.0)])
    model = TimeModel(speed=1, charge_rate=2, swap_time=1)
    clock = model.timing(inst, route)
    np.testing.assert_allclose(clock.charge, [0, 0, 1 + 8 / 2, 0, 0])
    assert clock.duration == pytest.approx(16 + 5)


def test_plan_summary_simulate_and_flights_agree_on_the_duration():
    inst = tp.Instance.paper(n=40, budget_pct=30, stations_pct=7, seed=1)
    model = TimeModel(speed=5, charge_rate=2, swap_time=10, service_time=3)
    p = tp.plan(inst, cover="fastcover+", tour="local-search", energy="battery", model=model)
    assert p.model.spec == model.spec and p.energy_model == model.spec
    sim = tp.simulate(p)
    assert sim.feasible and sim.duration == pytest.approx(p.duration)
    flights = p.flights()
    assert flights[-1].end_time == pytest.approx(p.duration)
    assert sum(f.duration + f.charge_time for f in flights) == pytest.approx(p.duration)
    clock = p.timing()
    assert clock.travel_time == pytest.approx(p.length / 5)
    assert clock.service_time == pytest.approx(3 * len(p.locations))
    assert clock.charge_time == pytest.approx(
        10 * p.n_charges + sum(f.energy for f in flights[:-1]) / 2)
    assert f"mission duration {p.duration:.1f} s" in p.summary()
    assert "time model" in p.summary()
    # the battery model replays the same route without a clock
    assert tp.simulate(p, "battery").duration is None and tp.plan(
        inst, cover="fastcover+", tour="local-search", energy="battery").duration is None


def test_the_duration_dp_is_never_slower_than_the_length_dp():
    inst = tp.Instance.paper(n=60, budget_pct=25, stations_pct=7, seed=3)
    cov = tp.cover(inst.pois, inst.radius, method="fastcover+")
    points = np.vstack([inst.start, cov.centres])
    order = np.r_[0, np.arange(1, len(points)), 0]
    for model in (TimeModel(speed=4, charge_rate=0.5), TimeModel(speed=4, swap_time=60),
                  TimeModel(speed=4, energy_per_metre=0.8, charge_rate=1, swap_time=20)):
        fast = ENERGY_METHODS.call("battery", inst, points, order, model=model)
        short = ENERGY_METHODS.call("battery", inst, points, order, model=model,
                                    objective="length")
        assert fast.status is tp.Status.FEASIBLE and fast.bound is None
        assert short.status is tp.Status.OPTIMAL and fast.cost >= short.cost - 1e-9
        t_fast = model.timing(inst, fast.route).duration
        assert t_fast <= model.timing(inst, short.route).duration + 1e-9


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), rate=st.sampled_from([None, 0.3, 2.0]),
       swap=st.sampled_from([0.0, 5.0, 40.0]))
def test_the_duration_dp_is_at_most_every_single_station_plan(seed, rate, swap):
    # 3 locations, 3 stations: every leg flown straight or through one station
    rng = np.random.default_rng(seed)
    pts = np.vstack([[0.0, 0.0], rng.uniform(-4, 4, (3, 2))])
    inst = tp.Instance(pois=pts[1:], radius=0.01, budget=7.0, stations=rng.uniform(-4, 4, (3, 2)))
    model = TimeModel(speed=2, charge_rate=rate, swap_time=swap)
    order = [0, 1, 2, 3, 0]
    best = np.inf
    for via in itertools.product([None, 0, 1, 2], repeat=4):
        wps = [("start", 0, 0.0, 0.0)]
        for t, v in enumerate(order[1:]):
            if via[t] is not None:
                wps.append(("station", via[t], *inst.stations[via[t]]))
            wps.append(("start", 0, 0.0, 0.0) if v == 0 else ("service", v - 1, *pts[v]))
        route = tp.Route.from_waypoints(wps)
        if model.replay(inst, route).feasible:
            best = min(best, model.timing(inst, route).duration)
    try:
        res = ENERGY_METHODS.call("battery", inst, pts, order, model=model)
    except InfeasibleError:
        assert best == np.inf
        return
    # simulated mission seconds of the time model (computed from the route, not a wall clock)
    assert model.timing(inst, res.route).duration <= best + 1e-9


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), rate=st.sampled_from([None, 0.5, 3.0]),
       swap=st.sampled_from([0.0, 30.0]), service=st.sampled_from([0.0, 4.0]))
def test_battery_search_for_duration_is_never_slower_than_for_length(seed, rate, swap, service):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(4, 13))
    pts = np.vstack([[0.0, 0.0], rng.uniform(-8, 8, (m, 2))])
    inst = tp.Instance(pois=pts[1:], radius=0.01, budget=9.0,
                       stations=rng.uniform(-8, 8, (8, 2)), depot_charges=bool(seed % 2))
    model = TimeModel(speed=3, energy_per_metre=0.9, charge_rate=rate, swap_time=swap,
                      service_time=service)
    order = np.r_[0, rng.permutation(np.arange(1, m + 1)), 0]
    kw = dict(model=model, seed=0, max_rounds=3)
    try:
        short = ENERGY_METHODS.call("battery-search", inst, pts, order, objective="length", **kw)
    except InfeasibleError:
        assume(False)
    fast = ENERGY_METHODS.call("battery-search", inst, pts, order, **kw)  # the model's objective
    assert fast.model == model.spec
    # simulated mission seconds of the time model (computed from the routes, not a wall clock)
    t_short = model.timing(inst, short.route).duration
    t_fast = model.timing(inst, fast.route).duration
    assert t_fast <= t_short * (1 + 1e-9)
    for res in (short, fast):
        sim = simulate_route(inst, pts[1:], res.order, res.route, length=res.cost, model=model,
                             legs=res.legs)
        assert sim.feasible, sim.problems


def test_swaps_make_battery_search_trade_length_for_fewer_stops():
    inst = tp.Instance.paper(n=50, budget_pct=25, stations_pct=4, seed=1)
    model = TimeModel(speed=5, swap_time=600)  # ten minutes per swap: stops dominate
    fast = tp.plan(inst, cover="fastcover+", tour="local-search", model=model)
    short = tp.plan(inst, cover="fastcover+", tour="local-search", energy="battery-search",
                    energy_options={"model": model, "objective": "length"})
    assert fast.energy.method == "battery-search"
    # (measured: 19 stops and 11462 s against 22 stops and 13258 s)
    assert fast.duration < short.duration  # simulated mission seconds, not a wall clock
    assert fast.n_charges < short.n_charges and fast.length >= short.length - 1e-9


def test_the_model_through_plan_files(tmp_path):
    inst = tp.Instance.paper(n=20, budget_pct=30, stations_pct=4, seed=2)
    model = TimeModel(speed=4.5, energy_per_metre=1.25, charge_rate=0.75, swap_time=12,
                      service_time=2.5)
    p = tp.plan(inst.replace(budget=inst.budget * 1.25), cover="fastcover+",
                tour="local-search", model=model, energy_options={"max_rounds": 5})
    path = tmp_path / "plan.json"
    tp.save(p, path)
    data = json.loads(path.read_text())
    assert {"start_time", "end_time", "charge_time"} <= set(data["flights"][0])
    q = tp.load(path)
    assert q.model.params() == model.params() and q.duration == p.duration
    assert tp.simulate(q).duration == pytest.approx(p.duration)
    assert MODELS.get(model.spec).spec == model.spec and model.spec in MODELS
    # an edited flight time is caught like any other edit of the derived flights
    data["flights"][0]["end_time"] += 1
    with pytest.raises(tp.FormatError, match="'flights' does not match"):
        tp.Plan.from_dict(data)


def test_exports_carry_times_and_the_models_speed(tmp_path):
    from tests.test_mission import POIS, START, STATIONS

    inst = tp.Instance.from_lonlat(POIS, STATIONS, START, radius=60, budget=900 * 2.0,
                                   depot_charges=True)
    model = TimeModel(speed=7.5, energy_per_metre=2.0, charge_rate=4.0, service_time=10)
    p = tp.plan(inst, cover="fastcover+", tour="local-search", model=model)
    (g,) = tp.export(p, tmp_path / "m.geojson")
    data = json.loads(g.read_text())
    flights = [f["properties"] for f in data["features"] if f["properties"]["what"] == "flight"]
    assert len(flights) == len(p.flights()) >= 2
    assert flights[-1]["end_time"] == pytest.approx(data["duration"])
    assert data["duration"] == pytest.approx(p.duration)
    assert all(f["duration"] == pytest.approx(f["end_time"] - f["start_time"]) for f in flights)
    assert flights[0]["charge_time"] > 0
    (q,) = tp.export(p, tmp_path / "m.plan")
    mission = json.loads(q.read_text())["mission"]
    assert mission["cruiseSpeed"] == mission["hoverSpeed"] == 7.5
    (q2,) = tp.export(p, tmp_path / "m2.plan", speed=3.0)  # an explicit speed wins
    assert json.loads(q2.read_text())["mission"]["cruiseSpeed"] == 3.0
    (c,) = tp.export(p, tmp_path / "m.csv")
    rows = list(csv.DictReader(io.StringIO(c.read_text())))
    assert float(rows[-1]["arrive"]) == pytest.approx(p.duration)
    assert tp.load(c).length == pytest.approx(p.length)  # still read back as a route
    assert "then charging" in tp.export(p, tmp_path / "m.kml")[0].read_text()


def test_cli_plans_checks_and_exports_with_the_time_model(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", "--paper", "n=25,budget=30,stations=4,seed=1", "--cover", "fastcover+",
                 "--tour", "local-search", "--model", "time", "--speed", "5",
                 "--charge-rate", "2", "--swap-time", "10", "--service-time", "3",
                 "--energy-option", "max_rounds=3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "mission duration" in text and "simulation, time model: feasible" in text
    p = tp.load(out)
    assert p.model.params() == TimeModel(speed=5, charge_rate=2, swap_time=10,
                                         service_time=3).params()
    assert main(["check", str(out)]) == 0
    assert f"duration {p.duration:.1f} s" in capsys.readouterr().out
    # the parameters alone imply the time model; check replays under the one given
    assert main(["check", str(out), "--speed", "1"]) == 0
    slow = TimeModel(speed=1).timing(p.instance, p.route).duration
    assert "simulation, time model: feasible" in (text := capsys.readouterr().out)
    assert f"duration {slow:.1f} s" in text and slow == pytest.approx(p.length)
    assert main(["export", str(out), "--format", "csv", "--out", "-"]) == 0
    assert capsys.readouterr().out.splitlines()[0].endswith(",arrive,depart")


def test_bad_parameters_are_errors_naming_them(capsys):
    with pytest.raises(ValueError, match=r"TimeModel.speed must be finite and > 0, got 0.0"):
        TimeModel(speed=0)
    with pytest.raises(ValueError, match=r"TimeModel.swap_time must be finite and >= 0, got -1"):
        TimeModel(swap_time=-1)
    with pytest.raises(ValueError, match=r"TimeModel.charge_rate must be finite and > 0"):
        TimeModel(charge_rate=-2)
    with pytest.raises(ValueError, match=r"TimeModel.energy_per_metre must be finite.*nan"):
        TimeModel(energy_per_metre=float("nan"))
    with pytest.raises(TypeError, match=r"TimeModel.service_time must be a number, got 'x'"):
        TimeModel(service_time="x")
    with pytest.raises(TypeError, match=r"TimeModel.speed must be a number, got True"):
        TimeModel(speed=True)
    with pytest.raises(ValueError, match=r"takes no parameter\(s\) warp; valid: speed"):
        MODELS.get("time(warp=9)")
    with pytest.raises(ValueError, match=r"'speed=fast' is not parameter=number"):
        MODELS.get("time(speed=fast)")
    with pytest.raises(ValueError, match=r"'battery' takes no parameters, got speed"):
        MODELS.get("battery(speed=1)")
    inst = square()
    pts = np.vstack([inst.start, LOCS])
    with pytest.raises(ValueError, match=r"objective 'duration' needs a model with time"):
        ENERGY_METHODS.call("battery-search", inst, pts, ORDER, objective="duration")
    with pytest.raises(ValueError, match=r"objective must be one of length, duration, got 'x'"):
        ENERGY_METHODS.call("battery", inst, pts, ORDER, model=TIME, objective="x")
    with pytest.raises(ValueError, match=r"plans for the battery model and its kinds "
                                         r"\(battery, time\), not model 'leg'"):
        ENERGY_METHODS.call("battery", inst, pts, ORDER, model="leg")
    with pytest.raises(ValueError, match=r"'time\(speed=2.0\)' has no exact energy method"):
        tp.plan(inst, mode="exact", model=TimeModel(speed=2))
    assert main(["plan", "--paper", "n=20,budget=30,stations=10,seed=1", "--model", "battery",
                 "--speed", "5"]) == 2
    assert "--speed: energy model 'battery' takes no parameters" in capsys.readouterr().err
    assert main(["plan", "--paper", "n=20,budget=30,stations=10,seed=1", "--swap-time",
                 "-3"]) == 2
    assert "TimeModel.swap_time must be finite and >= 0, got -3.0" in capsys.readouterr().err


def test_defaults_and_the_battery_model_unchanged():
    # the registered time model: 1 m/s, a metre per energy unit, instant charging
    assert TIME.spec == "time" and TIME.params()["charge_rate"] is None
    assert MODELS.derives(TIME, BATTERY) and not MODELS.derives(BATTERY, TIME)
    assert TimeModel(charge_rate=float("inf")).spec == "time"
    assert repr(TimeModel(speed=3)) .startswith("<energy model 'time(speed=3.0)'")


def test_the_gap_report_gives_the_mission_duration(tmp_path):
    import warnings

    from tourplan.report.rendering import _sections
    from tourplan.report.rows import FIELDS, read_rows, row_problems
    from tourplan.report.sweeps import sweep

    model = TimeModel(speed=5, charge_rate=2, service_time=3)  # no swap: one search per order
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a model with time has no exact method: no warning
        rows = sweep("paper", n=(15,), seeds=1, budget=30, stations=5, stages=("energy",),
                     methods={"energy": ["battery-search"], "energy_models": [model.spec]},
                     time_limit=60, out=tmp_path / "sweep", progress=False)
    timed = [r for r in rows if r.model == model.spec]
    assert timed and all(r.duration > r.cost / 5 and not row_problems(r) for r in timed)
    assert all(r.duration is None for r in rows if r.model != model.spec)
    back = read_rows(tmp_path / "sweep" / "runs.csv")
    assert [r.duration for r in back] == [r.duration for r in rows]
    (header, table), *_ = _sections(rows, {})
    assert header[-1] == "mean duration (s)"
    assert [t[-1] for t in table if t[1] == model.spec] == [r.duration for r in timed]
    # a runs.csv written before rows had a duration still reads, with none
    legacy = tmp_path / "old.csv"
    lines = (tmp_path / "sweep" / "runs.csv").read_text().splitlines()
    assert lines[0] == ",".join(FIELDS) and FIELDS[-1] == "duration"
    legacy.write_text("\n".join(x.rsplit(",", 1)[0] for x in lines) + "\n")
    assert [r.duration for r in read_rows(legacy)] == [None] * len(back)
    bad = timed[0]
    bad.model = "battery"
    assert any("no model with time" in p for p in row_problems(bad))


def test_cli_checks_energy_options_against_the_models_method(capsys):
    # the options were checked against the default method ('leg') whatever --model chose:
    # "energy method 'leg' takes no option(s) max_rounds"
    assert main(["plan", "--paper", "n=12,budget=30,stations=4,seed=1", "--cover", "fastcover+",
                 "--tour", "local-search", "--model", "battery", "--energy-option",
                 "max_rounds=2"]) == 0
    assert "battery-search" in capsys.readouterr().out


def test_min_budget_and_diagnose_read_the_budget_as_energy():
    # a metre takes 1.3 energy units: the smallest budget is 1.3 x the battery model's
    # (it was the battery model's, in metres), and a location is unservable at 1.3 x less
    inst = tp.Instance.paper(n=30, budget_pct=30, stations_pct=4, seed=1)
    locs = tp.cover(inst.pois, inst.radius, method="fastcover+").centres
    heavy = TimeModel(energy_per_metre=1.3)
    b = tp.min_budget(inst, locs, "battery")
    assert tp.min_budget(inst, locs, heavy) == pytest.approx(1.3 * b)
    assert tp.min_budget(inst, locs, TIME) == pytest.approx(b)
    assert not tp.diagnose(inst.replace(budget=1.3 * b), locs, heavy)
    assert tp.diagnose(inst.replace(budget=1.2 * b), locs, heavy) == tp.diagnose(
        inst.replace(budget=1.2 * b / 1.3), locs, "battery")
