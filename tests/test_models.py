"""Energy models as objects: one replay for the simulator, flights, export and plots."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import tourplan as tp
from tourplan.errors import MethodError
from tourplan.flights import split_flights
from tourplan.io import export_route, route_rows
from tourplan.models import BATTERY, LEG, MODELS, BatteryModel, EnergyModel, register_model
from tourplan.results import EnergyResult


@pytest.fixture
def depot_plan():
    # s charges; the best plan comes home between the two far locations (16 long, B = 9)
    inst = tp.Instance(pois=[[4.0, 0.0], [-4.0, 0.0]], radius=0.1, budget=9.0,
                       stations=[[50.0, 50.0]], start=(0.0, 0.0), depot_charges=True)
    return tp.plan(inst, tour="local-search", energy="battery", preset="paper")


def test_registry_lists_models_in_order_and_refuses_unknown_names():
    assert MODELS.names() == ["leg", "battery", "time"]
    assert MODELS["leg"] is LEG and MODELS.get(BATTERY) is BATTERY
    with pytest.raises(ValueError, match="unknown energy model 'x'; valid: leg, battery, time"):
        MODELS.get("x")
    with pytest.raises(ValueError, match="valid: leg, battery, time"):
        tp.plan(tp.Instance(pois=[[1.0, 0.0]], radius=0.5, budget=5.0), model="x", preset="paper")
    with pytest.raises(ValueError, match="already registered"):
        register_model(type("L", (EnergyModel,), {"name": "leg"})())


def test_export_of_a_depot_charging_plan_charges_where_the_simulator_does(depot_plan, tmp_path):
    # the old export ignored depot_charges: it wrote -7.1 at the last arrival (16.1 flown
    # since the start), where the simulator says the robot landed with 0.94 (8.06 flown
    # since the recharge at s)
    sim = tp.simulate(depot_plan, "battery")
    assert sim.feasible
    rows = route_rows(depot_plan)
    np.testing.assert_allclose([r[6] for r in rows], sim.soc)
    assert min(r[6] for r in rows) >= 0
    path = export_route(depot_plan, tmp_path / "route.csv")
    with path.open() as fh:
        charges = [float(r["charge"]) for r in csv.DictReader(fh)]
    np.testing.assert_allclose(charges, sim.soc, rtol=1e-8)


def test_flights_follow_the_model(depot_plan):
    route = depot_plan.route
    battery = split_flights(depot_plan.instance, route, BATTERY)
    assert [f.to_kind for f in battery] == [tp.Kind.START, tp.Kind.START]
    assert [f.length for f in battery] == pytest.approx([8.0, 8.0], abs=0.4)
    leg = split_flights(depot_plan.instance, route, "leg")
    # the leg model leaves every waypoint full: one flight per straight segment
    assert len(leg) == len(route) - 1
    np.testing.assert_allclose([f.length for f in leg], route.segments())
    assert sum(f.length for f in battery) == pytest.approx(route.length)


def test_leg_plans_write_no_flights_and_battery_plans_do(depot_plan):
    assert "flights" in depot_plan.to_dict()
    inst = tp.Instance.paper(n=40, budget_pct=30, stations_pct=7, seed=1)
    leg_plan = tp.plan(inst, tour="local-search", preset="paper")
    assert leg_plan.model is LEG
    assert "flights" not in leg_plan.to_dict()
    assert tp.Plan.from_dict(leg_plan.to_dict()).length == leg_plan.length


def test_leg_replay_reports_the_longest_segment():
    route = tp.Route.from_waypoints([("start", 0, 0.0, 0.0), ("service", 0, 3.0, 0.0),
                                     ("service", 1, 3.0, 4.0), ("start", 0, 0.0, 0.0)])
    inst = tp.Instance(pois=[[3.0, 0.0], [3.0, 4.0]], radius=0.1, budget=4.5)
    rep = LEG.replay(inst, route)
    assert rep.worst == pytest.approx(5.0) and rep.at == 3
    assert rep.deficit == pytest.approx(0.5) and not rep.feasible
    assert "segment 2" in LEG.problem(inst, route, rep)
    bat = BATTERY.replay(inst, route)
    assert bat.worst == pytest.approx(12.0)
    np.testing.assert_allclose(bat.soc, [4.5, 1.5, -2.5, -7.5])


class _Heavy(BatteryModel):
    """A test model: each unit of distance takes two units of charge."""

    name = "heavy-test"
    title = "battery model at twice the drain"

    def energy(self, inst, segments):
        return 2.0 * np.asarray(segments, dtype=float)


@pytest.fixture
def heavy():
    model = register_model(_Heavy())
    yield model
    del MODELS._models[model.name]


def test_a_third_model_is_one_registration(heavy, depot_plan):
    assert "heavy-test" in MODELS.names()
    sim = tp.simulate(depot_plan, "heavy-test")
    # about 8 flown between charges at twice the drain: about 16 > 9
    flights = split_flights(depot_plan.instance, depot_plan.route, heavy)
    lengths = np.array([f.length for f in flights])
    assert [f.energy for f in flights] == pytest.approx(2 * lengths)
    assert [f.charge_left for f in flights] == pytest.approx(9.0 - 2 * lengths)
    assert not sim.feasible and sim.max_between_charges == pytest.approx(2 * lengths.max())
    assert any("runs out" in p for p in sim.problems)
    roomy = tp.plan(depot_plan.instance.replace(budget=40.0), tour="local-search",
                    energy="battery", preset="paper")
    assert tp.simulate(roomy, heavy).feasible  # 16 flown, 32 drained, 40 held
    assert not tp.simulate(roomy, heavy, instance=roomy.instance.replace(budget=30.0)).feasible


def test_a_method_returning_another_model_than_it_declares_is_refused():
    inst = tp.Instance(pois=[[1.0, 0.0]], radius=0.5, budget=5.0)

    def liar(inst, points, order):
        res = tp.ENERGY_METHODS.call("leg", inst, points, order)
        return EnergyResult(cost=res.cost, route=res.route, legs=res.legs, model="battery")

    liar.model = "leg"
    with pytest.raises(MethodError, match="declares model 'leg'"):
        tp.plan(inst, energy=liar, preset="paper")


def test_energy_methods_declare_a_registered_model():
    for name in tp.ENERGY_METHODS.names():
        _, fn = tp.ENERGY_METHODS.resolve(name)
        assert getattr(fn, "model", None) in MODELS, name


def test_relocation_follows_the_declared_model_of_the_energy_method():
    inst = tp.Instance.paper(n=60, budget_pct=30, stations_pct=7, seed=2)
    p = tp.plan(inst, tour="local-search", energy="battery-search", relocate=True, preset="paper")
    assert p.model is BATTERY and tp.simulate(p).feasible


def _names() -> set[str]:
    # energy models and energy methods (other registries hold words such as "exact" and
    # "2-opt" that also name modes and moves)
    return set(MODELS.names()) | set(tp.ENERGY_METHODS.names())


def _name_tests(path, names: set[str]) -> list[str]:
    """Comparisons with a model's or method's name (``== "leg"``, ``in ("leg", ...)``),
    substring tests (``"battery" in name``) and ``startswith``/``endswith`` calls on a
    prefix of one, in one source file."""
    import ast

    def const(node) -> str | None:
        ok = isinstance(node, ast.Constant) and isinstance(node.value, str)
        return node.value if ok else None

    def prefix(node) -> bool:
        s = const(node)
        return s is not None and len(s) > 2 and any(n.startswith(s) for n in names)

    def named(node) -> bool:
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            return any(named(e) for e in node.elts)
        return const(node) in names

    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Compare):
            operands = (node.left, *node.comparators)
            for op, a, b in zip(node.ops, operands[:-1], operands[1:], strict=True):
                if isinstance(op, (ast.Eq, ast.NotEq)) and (named(a) or named(b)) or \
                        isinstance(op, (ast.In, ast.NotIn)) and (named(b) or named(a)):
                    out.append(f"{path}:{node.lineno}")
                    break
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr in ("startswith", "endswith") and node.args
              and prefix(node.args[0])):
            out.append(f"{path}:{node.lineno}")
    return out


def test_no_code_tests_a_model_or_method_name():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    names = _names()
    files = [p for d in ("tourplan", "formulations", "benchmarks") for p in (root / d).rglob("*.py")
             if p.name != "models.py"]
    assert len(files) > 40
    found = [hit for p in files for hit in _name_tests(p, names)]
    assert not found, "string tests of a model's or method's name:\n" + "\n".join(found)


def test_the_name_test_finder_finds_name_tests(tmp_path):
    src = tmp_path / "x.py"
    src.write_text('a = m == "leg"\nb = "battery" in name\nc = en.startswith("battery")\n'
                   'd = method != "battery-search"\ne = x == "other"\nf = m in ("leg", "x")\n'
                   'g = mode == "exact"\nh = "exact" in row\n')
    assert [h.rsplit(":", 1)[1] for h in _name_tests(src, _names())] == ["1", "2", "3", "4", "6"]
