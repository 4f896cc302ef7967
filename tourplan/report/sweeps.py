"""Gap sweeps: every heuristic of a stage beside that stage's exact model and bounds.

A sweep runs, for every instance and every chosen stage, one *task*: the
stage's heuristics, its exact model and its lower bounds on the same input,
and returns one :class:`Row` per (instance, stage, model, method).  A row's
``ratio`` is its cost over the best proven reference of that instance, stage
and energy model: the largest lower bound any exact model or bound of the
task proved (an optimum when the exact model proved one).  Since the
reference is a proven lower bound, every ratio is ``>= 1`` up to rounding.

The stages, all on the paper's pipeline:

``cover``
    POIs -> disk centres.  Heuristics :data:`COVER_HEURISTICS`; exact
    ``ilp`` (``formulations.disk_cover``, a registered cover method); bounds
    ``disk_cover.lower_bound`` with ``"lp"`` and ``"packing"``.
``tour``
    The start and the FastCover+ centres (the paper's cover) -> closed tour.
    Heuristics :data:`TOUR_HEURISTICS`; exact ``exact`` (``formulations.tsp``,
    a registered tour method); bound ``tsp.lower_bound(X, "held-karp")``.
``energy``
    The same locations -> routed tour.  Heuristics: each energy method of
    ``ENERGY_HEURISTICS`` and ``battery-search`` that is registered, on the
    Christofides (the paper's) and local-search orders (method
    ``"christofides+leg"``, ...); exact: the registered energy method
    ``exact-<model>`` (``formulations.energy_tsp``) for each model, warm-started
    from the local-search order (without it the energy rows carry no
    reference and the sweep says so once).

**Every number is checked.**  Each heuristic and exact call goes through its
stage's contract (:func:`tourplan.cover`, :func:`tourplan.tour`,
``ENERGY_METHODS.call``: finite numbers, bound <= cost, every POI covered,
one Hamiltonian cycle of the claimed length, a route the simulator accepts
in its model); each lower bound through :func:`check_bound`; and each
task's rows through :func:`~tourplan.report.rows.row_problems` and
:func:`~tourplan.report.rows.bound_problems` (no bound above a checked cost
of the same instance, stage and model).  A result that fails becomes an
``error`` row without numbers.  Rows read back by a resumed sweep pass the
same row checks, or their task is run again (:mod:`tourplan.report.folder`).

**One time limit per task.**  ``time_limit`` is the time of one task (one
instance and stage): the task makes one :class:`~tourplan.deadline.Deadline`
and hands it to every call, heuristics, exact model and bounds alike, so a
task ends near its limit whatever it runs.

Runs are independent: ``jobs > 1`` runs them with joblib, ``backend="dask"``
on a dask distributed cluster.  Rows are appended to ``runs.csv`` as tasks
finish (with a line per finished task in ``runs.done``), so an interrupted
sweep resumes where it stopped; at the end ``runs.csv`` is rewritten in the
sweep's fixed order, so the same arguments give the same file, times aside
(exact models that hit their time limit may prove different bounds from one
run to the next: that is in the numbers' nature, not the report's).  A sweep
holds its folder's lock (``sweep.lock``) while it runs; a second sweep into
the same folder is refused.
"""

from __future__ import annotations

import dataclasses
import json
import numbers
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ..deadline import Deadline, time_limit_of
from ..errors import InfeasibleError, MethodError, TourplanError
from ..models import MODELS
from ..registry import check_result_numbers
from ..results import BoundResult, Result, Status
from .families import InstanceSpec, instances
from .folder import SweepLock, load_done
from .rows import (
    DEFAULT_STAGES,
    FIELDS,
    STAGES,
    Row,
    bound_problems,
    read_rows,
    row_problems,
    with_ratios,
    write_rows,
)

__all__ = ["Row", "sweep", "read_rows", "write_rows", "FIELDS", "STAGES", "COVER_HEURISTICS",
           "TOUR_HEURISTICS", "ENERGY_HEURISTICS", "EXACT_METHODS", "ENERGY_EXACT_MISSING",
           "run_task", "check_bound", "exact_energy_method", "expected_methods"]

COVER_HEURISTICS = ("fastcover+", "fastcover", "fastcover++", "greedy", "liu-lu")
TOUR_HEURISTICS = ("christofides", "local-search", "greedy", "nearest-neighbour")
ENERGY_ORDERS = ("christofides", "local-search")
ENERGY_HEURISTICS = ("leg", "battery")
EXACT_METHODS = {"cover": "ilp", "tour": "exact", "energy": "exact"}
PAPER_COVER = "fastcover+"
ENERGY_EXACT_MISSING = ("energy stage: no exact energy method (exact-leg, exact-battery from "
                        "formulations.energy_tsp) is registered, so the energy rows have no exact "
                        "reference (ratio empty); the heuristics still run")


# ---------------------------------------------------------------- the stage contract
def _call(stage: str, method, *args, **options):
    """Run one method of ``stage`` through that stage's contract.

    Returns ``(result, None, 0)``, or ``(None, exception, seconds until it was raised)``;
    a result carries its ``runtime``, the method's time as the contract measured it.

    Every exact and heuristic number of a row comes from here: the cover and
    tour calls go through :func:`tourplan.cover` / :func:`tourplan.tour`
    (:data:`~tourplan.cover.COVER_METHODS` / :data:`~tourplan.tour.TOUR_METHODS`), the
    energy calls through :data:`~tourplan.energy.ENERGY_METHODS`, so each
    result passed :func:`~tourplan.registry.check_result_numbers` and its
    stage's own check (every POI covered; one Hamiltonian cycle of the claimed
    length; a route the simulator accepts in the result's model) before it
    becomes a row.  A failing method, or a result that fails its checks,
    becomes a row with status ``error`` (``infeasible`` for an
    :class:`InfeasibleError`), not a dead sweep.
    """
    from ..cover import cover
    from ..energy import ENERGY_METHODS
    from ..tour import tour

    t0 = time.perf_counter()
    try:
        if stage == "energy":
            return ENERGY_METHODS.call(method, *args, **options), None, 0.0
        return {"cover": cover, "tour": tour}[stage](*args, method=method, **options), None, 0.0
    except Exception as exc:  # noqa: BLE001  (recorded in the row's status and note)
        return None, exc, time.perf_counter() - t0


def check_bound(res, who: str) -> BoundResult:
    """The check of a lower bound, as the stage contract checks a result's bound.

    A :class:`~tourplan.results.BoundResult` with a :class:`~tourplan.results.Status`
    (OPTIMAL, or TIME_LIMIT when a limit stopped the bounding) and a finite
    value; whether it is at most every checked cost of its task is checked
    with the task's rows (:func:`~tourplan.report.rows.bound_problems`).

    Raises
    ------
    MethodError
        Naming ``who`` and what is wrong.
    """
    if not isinstance(res, BoundResult):
        raise MethodError(f"{who} returned {type(res).__name__}, not BoundResult")
    if res.status not in (Status.OPTIMAL, Status.TIME_LIMIT):
        raise MethodError(f"{who} returned status {res.status!r}; a bound is optimal or "
                          f"time_limit")
    if not isinstance(res.value, numbers.Real) or isinstance(res.value, bool):
        raise MethodError(f"{who} returned bound {res.value!r}; a bound must be a finite number")
    check_result_numbers(Result(cost=None, bound=res.value, status=Status.NO_SOLUTION), who)
    return res


def _bound(fn, *args, who: str, deadline: Deadline, **options):
    """Run a lower bound and check it: ``(BoundResult or None, exception, seconds)``.

    A bound that takes no time limit is not started once the task's deadline
    has passed (None, None): the row says so."""
    if "time_limit" not in options and deadline.expired():
        return None, None, 0.0
    t0 = time.perf_counter()
    try:
        res = check_bound(fn(*args, **options), who)
    except Exception as exc:  # noqa: BLE001  (recorded in the row's status and note)
        return None, exc, time.perf_counter() - t0
    return res, None, res.runtime


def _f(x) -> float | None:
    return None if x is None else float(x)


def _base(spec: InstanceSpec, stage: str) -> dict:
    return dict(family=spec.family, instance=spec.label, n=spec.n, seed=spec.seed, stage=stage)


def _model_name(model) -> str:
    """The name of an energy model given as a :class:`~tourplan.models.EnergyModel` or a name
    (a method declares one, a result carries one); ``""`` for None."""
    return "" if model is None else getattr(model, "name", model)


def _failed_row(base, model, method, kind, exc, dt, m) -> Row:
    """The row of a call that raised: ``infeasible`` for InfeasibleError, else ``error``."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if isinstance(exc, InfeasibleError):
        status = "infeasible"
    else:
        status, text = "error", f"{type(exc).__name__}: {text}"
    return Row(**base, model=model, method=method, kind=kind, cost=None, bound=None,
               status=status, runtime=dt, locations=m, note=text[:200])


def _result_row(base, model, method, kind, res, exc, dt, m, inst=None) -> Row:
    if res is None:
        return _failed_row(base, model, method, kind, exc, dt, m)
    clock = None
    if inst is not None and res.status.has_solution and model in MODELS:
        clock = MODELS.get(model).timing(inst, res.route)  # None for a model without time
    return Row(**base, model=model, method=method, kind=kind,
               cost=_f(res.cost) if res.status.has_solution else None, bound=_f(res.bound),
               status=res.status.value, runtime=res.runtime, locations=m,
               duration=None if clock is None else clock.duration)


def _bound_row(base, method, res, exc, dt, m) -> Row:
    if exc is not None:
        return _failed_row(base, "", method, "bound", exc, dt, m)
    if res is None:
        return Row(**base, model="", method=method, kind="bound", cost=None, bound=None,
                   status="no_solution", runtime=0.0, locations=m,
                   note="not run: the task's time limit had passed")
    return Row(**base, model="", method=method, kind="bound", cost=None, bound=float(res),
               status=res.status.value, runtime=dt, locations=m)


def _run_cover(spec: InstanceSpec, cfg: dict, deadline: Deadline) -> list[Row]:
    from formulations import disk_cover

    inst = spec.instance
    base = _base(spec, "cover")
    rows = []

    def size(res):
        return None if res is None else int(res.cost)

    for m in cfg["cover_methods"]:
        res, exc, dt = _call("cover", m, inst.pois, inst.radius, seed=spec.seed,
                             time_limit=deadline)
        rows.append(_result_row(base, "", m, "heuristic", res, exc, dt, size(res)))
    if cfg["exact"]:
        ilp = EXACT_METHODS["cover"]
        res, exc, dt = _call("cover", ilp, inst.pois, inst.radius, threads=1,
                             time_limit=deadline)
        rows.append(_result_row(base, "", ilp, "exact", res, exc, dt, size(res)))
    for b in cfg["cover_bounds"]:
        res, exc, dt = _bound(disk_cover.lower_bound, inst.pois, inst.radius, method=b,
                              who=f"cover bound {b!r}", deadline=deadline)
        rows.append(_bound_row(base, b, res, exc, dt, None))
    return rows


def _tour_points(inst, deadline: Deadline) -> np.ndarray:
    res, exc, _ = _call("cover", PAPER_COVER, inst.pois, inst.radius,
                        time_limit=deadline)
    if exc is not None:
        raise exc
    return np.vstack([inst.start, res.centres])


def _run_tour(spec: InstanceSpec, cfg: dict, deadline: Deadline) -> list[Row]:
    from formulations import tsp

    X = _tour_points(spec.instance, deadline)
    m = len(X) - 1
    base = _base(spec, "tour")
    rows = []
    for name in cfg["tour_methods"]:
        res, exc, dt = _call("tour", name, X, seed=spec.seed,
                             time_limit=deadline)
        rows.append(_result_row(base, "", name, "heuristic", res, exc, dt, m))
    if cfg["exact"]:
        exact = EXACT_METHODS["tour"]
        res, exc, dt = _call("tour", exact, X, seed=spec.seed,
                             time_limit=deadline)
        rows.append(_result_row(base, "", exact, "exact", res, exc, dt, m))
    for b in cfg["tour_bounds"]:
        res, exc, dt = _bound(tsp.lower_bound, X, method=b, who=f"tour bound {b!r}",
                              deadline=deadline,
                              time_limit=deadline)
        rows.append(_bound_row(base, b, res, exc, dt, m))
    return rows


def exact_energy_method(model: str) -> str | None:
    """The exact energy method ``model`` names (:attr:`~tourplan.models.EnergyModel.exact`)
    when it is registered, else None."""
    from ..energy import ENERGY_METHODS

    name = MODELS[model].exact
    return name if name and name in ENERGY_METHODS else None


def _run_energy(spec: InstanceSpec, cfg: dict, deadline: Deadline) -> list[Row]:
    from ..energy import ENERGY_METHODS

    inst = spec.instance
    X = _tour_points(inst, deadline)
    m = len(X) - 1
    base = _base(spec, "energy")
    rows = []
    orders = {}
    for name in ENERGY_ORDERS:
        res, exc, _ = _call("tour", name, X, seed=spec.seed,
                            time_limit=deadline)
        if exc is not None:
            raise exc
        orders[name] = res.order
    for en in cfg["energy_methods"]:
        if en not in ENERGY_METHODS:
            continue
        _, fn = ENERGY_METHODS.resolve(en)
        declared = _model_name(getattr(fn, "model", None))
        for tname, order in orders.items():
            res, exc, dt = _call("energy", en, inst, X, order, seed=spec.seed,
                                 time_limit=deadline)
            model = declared or (_model_name(res.model) if res is not None else "")
            rows.append(_result_row(base, model, f"{tname}+{en}", "heuristic", res, exc, dt, m))
    for model in cfg["energy_models"]:
        if not MODELS.get(model).timed:
            continue
        # a model with time (a TimeModel spec): the energy methods taking it plan for its
        # duration on each order, and the row carries the mission's duration
        timed = MODELS.get(model).spec
        for en in cfg["energy_methods"]:
            if en not in ENERGY_METHODS or "model" not in (
                    ENERGY_METHODS.options(ENERGY_METHODS.resolve(en)[1]) or ()):
                continue
            for tname, order in orders.items():
                res, exc, dt = _call("energy", en, inst, X, order, seed=spec.seed,
                                     time_limit=deadline, model=timed)
                rows.append(_result_row(base, timed, f"{tname}+{en}", "heuristic", res, exc, dt,
                                        m, inst))
    if cfg["exact"]:
        for model in cfg["energy_models"]:
            exact = exact_energy_method(model)
            if exact is None:
                continue
            # the local-search order is the exact model's warm start
            res, exc, dt = _call("energy", exact, inst, X, orders["local-search"], seed=spec.seed,
                                 time_limit=deadline)
            model = _model_name(res.model) if res is not None else model
            rows.append(_result_row(base, model, "exact", "exact", res, exc, dt, m))
    return rows


PLAN_RUNS = (("leg", "paper", "heuristic"), ("leg", "default", "heuristic"),
             ("battery", "default", "heuristic"), ("battery", "default", "exact"))
"""The whole plans of the ``"plan"`` stage: ``(model, preset, mode)``."""
PLAN_BOUND = "whole-plan"


def _plan_method(preset: str, mode: str) -> str:
    return f"preset:{preset}" if mode == "heuristic" else f"exact:{preset}"


def _run_plan(spec: InstanceSpec, cfg: dict, deadline: Deadline) -> list[Row]:
    """Whole plans (the presets, and exact mode started from the default), and a bound on any
    plan (:func:`tourplan.bounds.whole_plan_bound`), so that a ratio is plan length / bound.

    An exact plan's row has no bound (its energy bound holds for its own locations only, not
    for every plan); its status is ``time_limit`` when a limit cut the exact search, and its
    note says so."""
    from ..bounds import whole_plan_bound
    from ..plan import plan

    inst = spec.instance
    base = _base(spec, "plan")
    rows = []
    for model, preset, mode in PLAN_RUNS:
        if model not in cfg["energy_models"]:
            continue
        method = _plan_method(preset, mode)
        t0 = time.perf_counter()
        try:
            p = plan(inst, preset=preset, model=model, mode=mode, seed=spec.seed,
                     time_limit=deadline)
        except Exception as exc:  # noqa: BLE001  (recorded in the row's status and note)
            rows.append(_failed_row(base, model, method, mode, exc, time.perf_counter() - t0,
                                    None))
            continue
        cut = [name for name, res in p.results.items() if res.status is Status.TIME_LIMIT]
        rows.append(Row(**base, model=p.energy_model, method=method, kind=mode,
                        cost=float(p.length), bound=None,
                        status=(Status.TIME_LIMIT if cut else p.energy.status).value,
                        runtime=p.runtimes["total"], locations=len(p.locations),
                        note=f"a time limit cut the search: {', '.join(cut)}" if cut else ""))
    for model in sorted({r.model for r in rows if r.model}):
        t0 = time.perf_counter()
        try:
            value, _ = whole_plan_bound(inst, model, deadline)
        except Exception as exc:  # noqa: BLE001
            rows.append(_failed_row(base, model, PLAN_BOUND, "bound", exc,
                                    time.perf_counter() - t0, None))
            continue
        rows.append(Row(**base, model=model, method=PLAN_BOUND, kind="bound", cost=None,
                        bound=float(value), status=Status.FEASIBLE.value,
                        runtime=time.perf_counter() - t0, locations=None))
    return rows


_RUNNERS = {"cover": _run_cover, "tour": _run_tour, "energy": _run_energy, "plan": _run_plan}


def expected_methods(cfg: dict) -> set[tuple[str, str, str]]:
    """The ``(stage, kind, method)`` of every row the settings ``cfg`` can give."""
    out = {("cover", "heuristic", m) for m in cfg["cover_methods"]}
    out |= {("tour", "heuristic", m) for m in cfg["tour_methods"]}
    out |= {("cover", "bound", b) for b in cfg["cover_bounds"]}
    out |= {("tour", "bound", b) for b in cfg["tour_bounds"]}
    out |= {("energy", "heuristic", f"{t}+{en}") for t in ENERGY_ORDERS
            for en in cfg["energy_methods"]}
    if cfg["exact"]:
        out |= {(stage, "exact", name) for stage, name in EXACT_METHODS.items()}
    out |= {("plan", mode, _plan_method(preset, mode)) for _, preset, mode in PLAN_RUNS}
    out.add(("plan", "bound", PLAN_BOUND))
    return out


def _checked(rows: list[Row], methods: set) -> list[Row]:
    """The task's rows after the row checks (:mod:`.rows`): a row that fails them, or a bound
    above a checked cost of the task, becomes an ``error`` row without numbers; then ratios."""
    bad = bound_problems(rows)
    for i, r in enumerate(rows):
        why = row_problems(r, methods)
        if i in bad or why:
            rows[i] = dataclasses.replace(
                r, cost=None, bound=None, status="error",
                note=f"MethodError: {(why or [bad.get(i)])[0]}"[:200])
    return with_ratios(rows)


_WARM: set[str] = set()


def _warm(stage: str, cfg: dict) -> None:
    """Run the stage once on a tiny instance in this process, so that numba's
    compilation (or loading its cache) is not timed as the first run's runtime."""
    if stage in _WARM:
        return
    _WARM.add(stage)
    from ..instance import Instance

    tiny = Instance.paper(12, 10, 7, 0)
    _RUNNERS[stage](InstanceSpec("warm-up", tiny.name, tiny.n, 0, tiny), cfg, Deadline.of(1.0))


def run_task(spec: InstanceSpec, stage: str, cfg: dict, deadline: Deadline | None = None
             ) -> tuple[tuple, list[Row]]:
    """All runs of one stage on one instance, with their ratios (the unit of parallel work).

    The task has one time limit, ``cfg["time_limit"]``: one :class:`Deadline`
    is made for it (or ``deadline`` is used) and handed to every call it makes
    (heuristics, exact model, bounds), so the whole task ends near it.

    Returns the task's key ``(family, instance, stage)`` and its rows."""
    _warm(stage, cfg)
    if deadline is None:
        deadline = Deadline.of(cfg["time_limit"])
    rows = _RUNNERS[stage](spec, cfg, deadline)
    return (spec.family, spec.label, stage), _checked(rows, expected_methods(cfg))


# --------------------------------------------------------------------- the sweep
def _config(stages, time_limit, methods) -> dict:
    methods = dict(methods or {})
    unknown = set(methods) - {"cover", "tour", "energy", "cover_bounds", "tour_bounds",
                              "energy_models"}
    if unknown:
        raise ValueError(f"methods: unknown key(s) {', '.join(sorted(unknown))}; valid: cover, "
                         f"tour, energy, cover_bounds, tour_bounds, energy_models")
    cfg = {
        "stages": list(stages),
        "time_limit": time_limit_of(time_limit),
        "exact": True,
        "cover_methods": list(methods.get("cover", COVER_HEURISTICS)),
        "cover_bounds": list(methods.get("cover_bounds", ("lp", "packing"))),
        "tour_methods": list(methods.get("tour", TOUR_HEURISTICS)),
        "tour_bounds": list(methods.get("tour_bounds", ("held-karp",))),
        "energy_methods": list(methods.get("energy", (*ENERGY_HEURISTICS, "battery-search"))),
        # by default the models with an exact method (the time model's have none)
        "energy_models": list(methods.get("energy_models",
                                          [m for m in MODELS.names() if MODELS[m].exact])),
    }
    from ..cover import COVER_METHODS
    from ..tour import TOUR_METHODS

    for m in cfg["cover_methods"]:
        COVER_METHODS.resolve(m)
    for m in cfg["tour_methods"]:
        TOUR_METHODS.resolve(m)
    bad = [s for s in cfg["stages"] if s not in STAGES]
    if bad or not cfg["stages"]:
        raise ValueError(f"stages: unknown stage(s) {bad!r}; valid: {', '.join(STAGES)}")
    bad = [m for m in cfg["energy_models"] if m not in MODELS]
    if bad:
        raise ValueError(f"energy_models: unknown model(s) {bad!r}; valid: {', '.join(MODELS)}")
    return cfg


def _map(todo, cfg, jobs, backend, scheduler):
    """Yield each task's rows as it finishes (in any order)."""
    if backend not in ("joblib", "dask"):
        raise ValueError(f"backend must be 'joblib' or 'dask', got {backend!r}")
    if backend == "dask":
        try:
            from distributed import Client, LocalCluster, as_completed
        except ImportError:
            raise TourplanError("backend 'dask' needs dask's distributed scheduler: "
                                "pip install 'dask[distributed]' (tourplan's 'cluster' extra)"
                                ) from None
        cluster = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=max(1, jobs), threads_per_worker=1,
                                   dashboard_address=None)
            client = Client(cluster)
        elif isinstance(scheduler, Client):
            client = scheduler
        else:
            client = Client(scheduler)
        try:
            futures = client.map(run_task, [s for s, _ in todo], [st for _, st in todo],
                                 [cfg] * len(todo), pure=False)
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            if client is not scheduler:
                client.close()
            if cluster is not None:
                cluster.close()
        return
    if jobs == 1:
        for spec, stage in todo:
            yield run_task(spec, stage, cfg)
        return
    from joblib import Parallel, delayed

    yield from Parallel(n_jobs=jobs, return_as="generator_unordered")(
        delayed(run_task)(spec, stage, cfg) for spec, stage in todo)


def sweep(family="paper", n=(30,), seeds=1, budget: float = 10.0, stations: float = 7.0,
          stages=DEFAULT_STAGES, time_limit: float | None = 20.0, jobs: int = 1, out=None,
          backend: str = "joblib", scheduler=None, progress: bool = True,
          methods: dict | None = None) -> list[Row]:
    """Run every chosen stage's heuristics, exact model and bounds on a family of instances.

    Parameters
    ----------
    family
        A family name (``"paper"``, ``"clustered"``, ``"tsplib"``), an instance
        file path, or a list of them (see :mod:`tourplan.report.families`).
    n
        POI counts (an int or a list).
    seeds
        Number of seeds (``0..seeds-1``) or a list of seeds.  The seed draws the
        instance and seeds the randomised heuristics.
    budget, stations
        Budget in % of the diagonal and stations in % of the area.
    stages
        Any of ``"cover"``, ``"tour"``, ``"energy"``.
    time_limit
        Seconds per task, one instance and stage (None: none): the task's
        heuristics, exact model and bounds share one deadline.
    jobs
        Parallel workers (joblib processes, or the local dask cluster's workers).
    out
        Directory: rows go to ``out/runs.csv`` as tasks finish, and a sweep
        started again on the same directory runs only the tasks not yet there.
        None keeps everything in memory.
    backend
        ``"joblib"`` or ``"dask"``.
    scheduler
        With ``backend="dask"``: a scheduler address (``"tcp://host:8786"``) or a
        ``distributed.Client``; None starts a local cluster of ``jobs`` workers.
    progress
        A tqdm progress bar over tasks on stderr.
    methods
        Overrides of the method lists: keys ``cover``, ``tour``, ``energy``,
        ``cover_bounds``, ``tour_bounds``, ``energy_models``.

    Returns
    -------
    list[Row]
        Every row (earlier ones from ``out`` included) in the sweep's fixed
        order: instance by instance, stage by stage, method by method.

    Raises
    ------
    FormatError
        For a family that is neither a known name nor a readable instance file.
        Also for a corrupt ``out/sweep.json`` or ``out/runs.csv`` (naming the file).
    TourplanError
        When ``out`` holds a sweep with other time limit or methods, or another
        sweep is running there (its lock, ``out/sweep.lock``, names it).

    Warns
    -----
    UserWarning
        When rows of ``out/runs.csv`` fail their checks (their tasks run again),
        when a stale lock is taken over, when no exact energy method is registered.
    """
    cfg = _config(stages, time_limit, methods)
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    specs = instances(family, n, seeds, budget, stations)
    tasks = [(spec, stage) for spec in specs for stage in STAGES if stage in cfg["stages"]]
    if "energy" in cfg["stages"] and any(exact_energy_method(m) is None
                                         for m in cfg["energy_models"]
                                         if not MODELS.get(m).timed):
        warnings.warn(ENERGY_EXACT_MISSING, stacklevel=2)
    if out is None:
        return _run(tasks, cfg, {}, None, int(jobs), backend, scheduler, progress)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    with SweepLock(out_dir):
        by_key = {(s.family, s.label, st): s for s, st in tasks}
        done, rejected = load_done(out_dir, cfg, by_key, expected_methods(cfg))
        for line in rejected[:5]:
            warnings.warn(f"{out_dir / 'runs.csv'}: {line}", stacklevel=2)
        if len(rejected) > 5:
            warnings.warn(f"{out_dir / 'runs.csv'}: {len(rejected) - 5} more task(s) with rows "
                          f"that fail their checks", stacklevel=2)
        for rows in done.values():
            with_ratios(rows)  # derived numbers are recomputed, never read back
        # start the files again from the complete tasks only, so a cut-off line never stays
        write_rows([r for rows in done.values() for r in rows], out_dir / "runs.csv")
        (out_dir / "runs.done").write_text("".join(
            json.dumps({"key": list(k), "rows": len(v)}) + "\n" for k, v in done.items()))
        (out_dir / "sweep.json").write_text(json.dumps(cfg, indent=1) + "\n")
        return _run(tasks, cfg, done, out_dir, int(jobs), backend, scheduler, progress)


def _run(tasks, cfg, done, out_dir, jobs, backend, scheduler, progress) -> list[Row]:
    """Run the tasks not in ``done``, appending to ``out_dir`` as they finish; every row."""
    from tqdm.auto import tqdm

    keys = {(s.family, s.label, st) for s, st in tasks}
    todo = [(s, st) for s, st in tasks if (s.family, s.label, st) not in done]
    results = dict(done)
    bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc="gap sweep", unit="task",
               file=sys.stderr, disable=not progress, dynamic_ncols=True)
    try:
        for key, rows in _map(todo, cfg, jobs, backend, scheduler):
            results[key] = rows
            if out_dir is not None:
                write_rows(rows, out_dir / "runs.csv", mode="a")
                with (out_dir / "runs.done").open("a") as fh:
                    fh.write(json.dumps({"key": list(key), "rows": len(rows)}) + "\n")
                    fh.flush()
                    os.fsync(fh.fileno())
            bar.update(1)
    finally:
        bar.close()
    ordered = [r for s, st in tasks for r in results[(s.family, s.label, st)]]
    # rows of earlier sweeps on other instances stay in the directory, after this sweep's
    ordered += [r for k, rows in done.items() if k not in keys for r in rows]
    if out_dir is not None:
        tmp = out_dir / "runs.csv.tmp"
        write_rows(ordered, tmp)
        os.replace(tmp, out_dir / "runs.csv")
    return ordered
