"""The stage contract: options, result checks, statuses, serialisation and import direction."""

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

import tourplan as tp
from formulations import disk_cover, tsp
from tourplan.energy import ENERGY_METHODS
from tourplan.energy.leg import route_legs
from tourplan.tour.base import make_result

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def inst():
    return tp.Instance.paper(n=60, budget_pct=10, stations_pct=7, seed=0)


@pytest.fixture(scope="module")
def good(inst):
    return tp.plan(inst, tour="local-search", preset="paper")


# ----------------------------------------------------------------- lying methods

def cover_liar(lie):
    def fn(points, radius):
        res = tp.cover(points, radius, "fastcover+")
        return {
            "cost": lambda: dataclasses.replace(res, cost=res.cost - 1),
            "bound": lambda: dataclasses.replace(res, bound=res.cost + 1.0),
            "nan": lambda: dataclasses.replace(res, centres=np.full_like(res.centres, np.nan)),
            "uncovered": lambda: dataclasses.replace(res, centres=res.centres + 3 * radius),
            "none": lambda: dataclasses.replace(res, status=tp.Status.NO_SOLUTION, cost=None),
        }[lie]()
    return fn


def tour_liar(lie):
    def fn(D, *, points=None):
        order = np.r_[np.arange(len(D)), 0]
        res = make_result(D, order, "liar")
        return {
            "cost": lambda: dataclasses.replace(res, cost=res.cost * 0.5),
            "bound": lambda: dataclasses.replace(res, bound=res.cost * 2),
            "nan": lambda: dataclasses.replace(res, cost=float("nan")),
            "cycle": lambda: dataclasses.replace(res, order=np.r_[order[:-2], 0]),
            "none": lambda: dataclasses.replace(res, status=tp.Status.NO_SOLUTION, cost=None),
        }[lie]()
    return fn


def energy_liar(lie):
    def fn(inst, points, order):
        res = route_legs(inst, points, order)
        swapped = order.copy()
        swapped[[1, 2]] = swapped[[2, 1]]
        return {
            "cost": lambda: dataclasses.replace(res, cost=res.cost - 1, legs=res.legs - 1 / (
                len(res.legs))),
            "bound": lambda: dataclasses.replace(res, bound=res.cost + 5),
            "nan": lambda: dataclasses.replace(res, cost=float("nan")),
            "order": lambda: dataclasses.replace(res, order=swapped),
            "route": lambda: dataclasses.replace(res, route=None),
            "none": lambda: dataclasses.replace(res, status=tp.Status.NO_SOLUTION, cost=None,
                                                route=None),
        }[lie]()
    return fn


@pytest.mark.parametrize("lie", ["cost", "bound", "nan", "uncovered"])
def test_cover_liars_are_refused(inst, lie):
    with pytest.raises(tp.MethodError, match="cover method"):
        tp.plan(inst, cover=cover_liar(lie), preset="paper")


@pytest.mark.parametrize("lie", ["cost", "bound", "nan", "cycle"])
def test_tour_liars_are_refused(inst, lie):
    with pytest.raises(tp.MethodError, match="tour method"):
        tp.plan(inst, tour=tour_liar(lie), preset="paper")


@pytest.mark.parametrize("lie", ["cost", "bound", "nan", "order", "route"])
def test_energy_liars_are_refused(inst, lie):
    with pytest.raises(tp.MethodError, match="energy method"):
        tp.plan(inst, tour="local-search", energy=energy_liar(lie), preset="paper")


@pytest.mark.parametrize("stage,liar", [("cover", cover_liar), ("tour", tour_liar),
                                        ("energy", energy_liar)])
def test_no_solution_is_never_an_empty_plan(inst, stage, liar):
    with pytest.raises(tp.NoSolutionError, match="without a solution") as err:
        tp.plan(inst, **{stage: liar("none")}, preset="paper")
    assert err.value.result.status is tp.Status.NO_SOLUTION


def test_infeasible_status_raises_with_the_result(inst):
    def proves_infeasible(inst, points, order):
        return tp.EnergyResult(cost=None, bound=123.0, status=tp.Status.INFEASIBLE, route=None)

    with pytest.raises(tp.InfeasibleError) as err:
        tp.plan(inst, energy=proves_infeasible, preset="paper")
    assert err.value.result.status is tp.Status.INFEASIBLE and err.value.result.bound == 123.0


def test_relocation_liar_is_refused(inst, good):
    def moves_away(inst, locations, assignment, order):
        return tp.RelocateResult(locations=np.asarray(locations) + 5.0, assignment=assignment,
                                 order=order, cost=1.0)

    with pytest.raises(tp.MethodError, match="relocate method"):
        tp.plan(inst, relocate=moves_away, preset="paper")


def test_an_energy_stage_that_reorders_sets_the_plan_order(inst):
    def reverse(inst, points, order):
        flown = order[::-1].copy()
        res = route_legs(inst, points, flown)
        return dataclasses.replace(res, order=flown)

    p = tp.plan(inst, tour="local-search", energy=reverse, preset="paper")
    assert np.array_equal(p.order, p.tour.order[::-1])
    assert tp.simulate(p).feasible


# ----------------------------------------------------------------- options

@pytest.mark.parametrize("n", [1, 2, 3, 40])
def test_unknown_options_are_refused_for_every_size(n):
    pts = np.random.default_rng(n).uniform(0, 5, size=(n, 2))
    with pytest.raises(TypeError, match="takes no option.*kick.*valid:.*kicks"):
        tp.tour(pts, "local-search", kick=5)
    with pytest.raises(TypeError, match="takes no option"):
        tp.cover(pts, 1.0, "fastcover+", bogus=1)
    inst = tp.Instance(pois=pts, radius=1.0, budget=50.0)
    with pytest.raises(TypeError, match="energy method 'leg' takes no option"):
        tp.plan(inst, energy_options={"bogus": 1}, preset="paper")


def test_common_options_reach_the_methods_that_take_them(inst):
    p = tp.plan(inst, tour="local-search", seed=3, time_limit=5, preset="paper")
    q = tp.plan(inst, tour="local-search", seed=3, time_limit=5, preset="paper")
    assert np.array_equal(p.order, q.order)


def test_unknown_options_fail_before_any_work(inst):
    calls = []

    def counting(points, radius):
        calls.append(1)
        return tp.cover(points, radius)

    with pytest.raises(TypeError):
        tp.plan(inst, cover=counting, tour_options={"nope": 1}, preset="paper")
    assert calls == []


# ----------------------------------------------------------------- the plan's state

def test_simulate_checks_that_order_and_route_agree(good):
    order = good.order.copy()
    order[[1, 2]] = order[[2, 1]]
    sim = tp.simulate(good.with_state(order=order))
    assert not sim.feasible and any("another order" in p for p in sim.problems)
    assert tp.simulate(good).feasible


def test_simulate_checks_the_assignment(good):
    a = good.assignment.copy()
    a[0] = (a[0] + 1) % len(good.locations)
    far = np.hypot(*(good.instance.pois[0] - good.locations[a[0]]))
    sim = tp.simulate(good.with_state(assignment=a))
    assert (not sim.feasible) == (far > good.instance.radius * (1 + 1e-9))


def test_simulate_against_a_trusted_instance(good):
    bigger = good.instance.replace(budget=good.instance.budget * 10)
    forged = tp.Plan(instance=bigger, state=good.state, results=good.results)
    sim = tp.simulate(forged, "battery", instance=good.instance)
    assert any("budget" in p for p in sim.problems) and not sim.feasible


# ----------------------------------------------------------------- serialisation

def test_every_result_and_the_plan_round_trip(tmp_path, inst, good):
    X = np.vstack([inst.start, good.locations[:20]])
    objects = [inst, good, *good.results.values(),
               disk_cover.lower_bound(inst.pois, inst.radius, "packing"),
               tsp.lower_bound(X, "one-tree"),
               tp.relocate(inst, good.locations, good.assignment, good.order)]
    for t, obj in enumerate(objects):
        path = tp.save(obj, tmp_path / f"{t}.json")
        back = tp.load(path)
        assert type(back).__name__ in (type(obj).__name__, "RelocateResult")
        if hasattr(obj, "to_dict") and type(back) is type(obj):
            assert back.to_dict() == obj.to_dict()
    assert tp.simulate(tp.load(tmp_path / "1.json")).feasible


# ----------------------------------------------------------------- imports

CORE = {"errors", "geometry", "serial", "results", "registry", "instance", "route",
        "distances", "unionfind", "tsplib", "simulate", "flights", "checks", "deadline", "cores",
        "models", "cetsp", "geo", "zones"}
STAGES = {"cover", "tour", "energy", "relocation"}


def _imports(path: Path, package: str) -> set[str]:
    """Modules of tourplan/formulations that a file imports (absolute names)."""
    tree = ast.parse(path.read_text())
    here = package.split(".")
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1] if path.name == "__init__.py" else \
                    here[:len(here) - node.level]
                mod = ".".join(base + ([node.module] if node.module else []))
                names = [f"{mod}.{a.name}" for a in node.names] + [mod]
            else:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            out |= set(names)
    return {m for m in out if m.split(".")[0] in ("tourplan", "formulations")}


def _module_graph():
    files = {}
    for top in ("tourplan", "formulations"):
        for path in (ROOT / top).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            files[".".join(parts)] = path
    graph = {}
    for mod, path in files.items():
        deps = set()
        for name in _imports(path, mod):
            while name and name not in files:
                name = name.rpartition(".")[0]
            if name and name != mod:
                deps.add(name)
        graph[mod] = deps
    return graph


def test_import_graph_runs_one_way():
    graph = _module_graph()
    for mod, deps in graph.items():
        parts = mod.split(".")
        # the core and the stages never import formulations (the front ends above both may)
        if mod.startswith("tourplan") and (len(parts) < 2 or parts[1] in CORE | STAGES
                                           | {"plan", "pipeline", "io"}):
            assert not any(d.startswith("formulations") for d in deps), (mod, deps)
        parts = mod.split(".")
        if len(parts) == 2 and parts[1] in CORE:
            bad = [d for d in deps if len(d.split(".")) > 1 and d.split(".")[1] in
                   STAGES | {"plan", "pipeline", "io", "cli", "report", "plot"}]
            assert not bad, f"core module {mod} imports {bad}"
    # no circles between modules, apart from a package and its own submodules
    def strip(m):
        return m

    seen, stack = {}, []

    def visit(m):
        seen[m] = 1
        stack.append(m)
        for d in graph.get(m, ()):
            if d.startswith(m + ".") or m.startswith(d + "."):
                continue  # a package importing its submodules (or one re-exported by it)
            if seen.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(d):]
                                                                     + [d]))
            if d not in seen:
                visit(d)
        stack.pop()
        seen[m] = 2

    for m in sorted(graph):
        if m not in seen:
            visit(m)


def test_exact_methods_are_plugins_listed_without_import():
    assert "ilp" in tp.COVER_METHODS.names() and "exact" in tp.TOUR_METHODS.names()
    assert ENERGY_METHODS.resolve("leg")[0] == "leg"


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 0, -1, "5", True])
def test_time_limit_is_checked_for_every_method(inst, bad):
    with pytest.raises(ValueError, match="time_limit"):
        tp.plan(inst, tour="local-search", time_limit=bad, preset="paper")
    with pytest.raises(ValueError, match="time_limit"):
        tp.tour(np.random.default_rng(0).uniform(size=(8, 2)), "christofides", time_limit=bad)
