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
    ``formulations.disk_cover.solve`` (``ilp``); bounds ``disk_cover.lower_bound``
    with ``"lp"`` and ``"packing"``.
``tour``
    The start and the FastCover+ centres (the paper's cover) -> closed tour.
    Heuristics :data:`TOUR_HEURISTICS`; exact ``formulations.tsp.solve``
    (``exact``); bound ``tsp.lower_bound(X, "held-karp")``.
``energy``
    The same locations -> routed tour.  Heuristics: each energy method of
    :data:`ENERGY_HEURISTICS` that is registered, on the Christofides (the
    paper's) and local-search orders (method ``"christofides+leg"``, ...), and
    the order-choosing ``battery-search`` when registered; exact
    ``formulations.energy_tsp.solve(inst, locations, model=...)`` for both
    models when that module exists (otherwise the energy rows carry no
    reference and the sweep says so once).

Runs are independent: ``jobs > 1`` runs them with joblib, ``backend="dask"``
on a dask distributed cluster.  Rows are appended to ``runs.csv`` as tasks
finish (with a line per finished task in ``runs.done``), so an interrupted
sweep resumes where it stopped; at the end ``runs.csv`` is rewritten in the
sweep's fixed order, so the same arguments give the same file, times aside
(exact models that hit their time limit may prove different bounds from one
run to the next: that is in the numbers' nature, not the report's).
"""

from __future__ import annotations

import csv
import dataclasses
import inspect
import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InfeasibleError, TourplanError
from ..models import MODELS
from .families import InstanceSpec, instances

__all__ = ["Row", "sweep", "read_rows", "write_rows", "FIELDS", "STAGES", "COVER_HEURISTICS",
           "TOUR_HEURISTICS", "ENERGY_HEURISTICS", "EXACT_METHODS", "ENERGY_EXACT_MISSING"]

STAGES = ("cover", "tour", "energy")
COVER_HEURISTICS = ("fastcover+", "fastcover", "fastcover++", "greedy", "liu-lu")
TOUR_HEURISTICS = ("christofides", "local-search", "greedy", "nearest-neighbour")
ENERGY_ORDERS = ("christofides", "local-search")
ENERGY_HEURISTICS = ("leg", "battery")
EXACT_METHODS = {"cover": "ilp", "tour": "exact", "energy": "exact"}
PAPER_COVER = "fastcover+"
ENERGY_EXACT_MISSING = ("energy stage: formulations.energy_tsp is not available, so the energy "
                        "rows have no exact reference (ratio empty); the heuristics still run")
_RATIO_TOL = 1e-9


@dataclass
class Row:
    """One run: a method of one stage on one instance.

    Attributes
    ----------
    family, instance, n, seed
        Which instance (``instance`` is its generator label or file path).
    stage
        ``"cover"``, ``"tour"`` or ``"energy"``.
    model
        The energy model (``"leg"``, ``"battery"``) on the energy stage, else ``""``.
    method
        The method's name; energy heuristics are ``"<tour method>+<energy method>"``.
    kind
        ``"heuristic"``, ``"exact"`` or ``"bound"`` (a lower bound alone, no cost).
    cost, bound
        The result's cost and proven bound (None where there is none).
    status
        The :class:`~tourplan.results.Status` value, or ``"error"``.
    runtime
        Wall-clock seconds of the call.
    ratio
        ``cost`` over the best proven reference of its (instance, stage, model);
        None where there is no cost or no reference.
    locations
        Number of service locations the stage worked on (cover: the cost).
    note
        Why a run has no result, or what the simulator found wrong.
    """

    family: str
    instance: str
    n: int
    seed: int
    stage: str
    model: str
    method: str
    kind: str
    cost: float | None
    bound: float | None
    status: str
    runtime: float
    ratio: float | None = None
    locations: int | None = None
    note: str = ""

    @property
    def key(self) -> tuple:
        """The task this row belongs to: (family, instance, stage)."""
        return (self.family, self.instance, self.stage)


FIELDS = tuple(f.name for f in dataclasses.fields(Row))
_INT_FIELDS = {"n", "seed", "locations"}
_FLOAT_FIELDS = {"cost", "bound", "runtime", "ratio"}


# ------------------------------------------------------------------------- CSV
def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_rows(rows, path, *, mode: str = "w") -> None:
    """Write rows to a CSV with a header (``mode="a"`` appends, header only if new)."""
    path = Path(path)
    new = mode == "w" or not path.exists() or path.stat().st_size == 0
    with path.open(mode, newline="") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(FIELDS)
        lines = [[_cell(getattr(r, f)) for f in FIELDS] for r in rows]
        w.writerows(lines)
        fh.flush()


def _parse(rec: dict) -> Row:
    vals = {}
    for f in FIELDS:
        s = rec[f]
        if f in _INT_FIELDS:
            vals[f] = int(s) if s != "" else None
        elif f in _FLOAT_FIELDS:
            vals[f] = float(s) if s != "" else None
        else:
            vals[f] = s
    if vals["runtime"] is None:
        raise ValueError("runtime is empty")
    return Row(**vals)


def read_rows(path, *, strict: bool = True) -> list[Row]:
    """Read a ``runs.csv``.

    With ``strict=False`` rows that do not parse (a line cut short by an
    interrupted sweep) are skipped instead of raising.

    Raises
    ------
    FormatError
        (strict) naming the file and line of the first bad row or a wrong header.
    """
    from ..errors import FormatError

    path = Path(path)
    rows = []
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return rows
        if tuple(header) != FIELDS:
            raise FormatError(f"{path}: not a runs.csv of tourplan.report (header {header!r})")
        for lineno, cells in enumerate(reader, start=2):
            try:
                if len(cells) != len(FIELDS):
                    raise ValueError(f"{len(cells)} fields, expected {len(FIELDS)}")
                rows.append(_parse(dict(zip(FIELDS, cells, strict=True))))
            except ValueError as exc:
                if strict:
                    raise FormatError(f"{path}:{lineno}: bad row ({exc})") from None
    return rows


# ---------------------------------------------------------------- stage runners
def _kwargs(fn, **wanted) -> dict:
    """The options among ``wanted`` that ``fn`` declares (the stage contract
    validates options against the signature, so pass only those it names)."""
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return {}
    return {k: v for k, v in wanted.items() if k in params}


def _timed(fn, *args, **kwargs):
    """``(result, exception, seconds)``: a failing method becomes a row, not a dead sweep."""
    t0 = time.perf_counter()
    try:
        return fn(*args, **kwargs), None, time.perf_counter() - t0
    except Exception as exc:  # noqa: BLE001  (recorded in the row's status and note)
        return None, exc, time.perf_counter() - t0


def _status(res) -> str:
    return res.status.value


def _f(x) -> float | None:
    return None if x is None else float(x)


def _base(spec: InstanceSpec, stage: str) -> dict:
    return dict(family=spec.family, instance=spec.label, n=spec.n, seed=spec.seed, stage=stage)


def _failed_row(base, model, method, kind, exc, runtime, m) -> Row:
    """The row of a call that raised: ``infeasible`` for InfeasibleError, else ``error``."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if isinstance(exc, InfeasibleError):
        status = "infeasible"
    else:
        status, text = "error", f"{type(exc).__name__}: {text}"
    return Row(**base, model=model, method=method, kind=kind, cost=None, bound=None,
               status=status, runtime=runtime, locations=m, note=text[:200])


def _result_row(base, model, method, kind, res, exc, dt, m) -> Row:
    if res is None:
        return _failed_row(base, model, method, kind, exc, dt, m)
    return Row(**base, model=model, method=method, kind=kind, cost=_f(res.cost),
               bound=_f(res.bound), status=_status(res), runtime=dt, locations=m)


def _bound_row(base, method, value, exc, dt, m) -> Row:
    if exc is not None:
        return _failed_row(base, "", method, "bound", exc, dt, m)
    return Row(**base, model="", method=method, kind="bound", cost=None, bound=float(value),
               status="optimal", runtime=dt, locations=m)


def _run_cover(spec: InstanceSpec, cfg: dict) -> list[Row]:
    from formulations import disk_cover

    from ..cover import COVER_METHODS, cover

    inst = spec.instance
    base = _base(spec, "cover")
    rows = []
    for m in cfg["cover_methods"]:
        _, fn = COVER_METHODS.resolve(m)
        res, exc, dt = _timed(cover, inst.pois, inst.radius, method=m,
                              **_kwargs(fn, seed=spec.seed))
        rows.append(_result_row(base, "", m, "heuristic", res, exc, dt,
                                None if res is None else int(res.cost)))
    if cfg["exact"]:
        res, exc, dt = _timed(disk_cover.solve, inst.pois, inst.radius,
                              time_limit=cfg["time_limit"], threads=1)
        rows.append(_result_row(base, "", "ilp", "exact", res, exc, dt,
                                None if res is None else int(res.cost)))
    for b in cfg["cover_bounds"]:
        value, exc, dt = _timed(disk_cover.lower_bound, inst.pois, inst.radius, method=b)
        rows.append(_bound_row(base, b, value, exc, dt, None))
    return rows


def _tour_points(inst) -> np.ndarray:
    from ..cover import cover

    centres = cover(inst.pois, inst.radius, method=PAPER_COVER).centres
    return np.vstack([inst.start, centres])


def _run_tour(spec: InstanceSpec, cfg: dict) -> list[Row]:
    from formulations import tsp

    from ..tour import TOUR_METHODS, tour

    X = _tour_points(spec.instance)
    m = len(X) - 1
    base = _base(spec, "tour")
    rows = []
    for name in cfg["tour_methods"]:
        _, fn = TOUR_METHODS.resolve(name)
        res, exc, dt = _timed(tour, X, method=name, **_kwargs(fn, seed=spec.seed))
        rows.append(_result_row(base, "", name, "heuristic", res, exc, dt, m))
    if cfg["exact"]:
        res, exc, dt = _timed(tsp.solve, X, time_limit=cfg["time_limit"], seed=spec.seed)
        rows.append(_result_row(base, "", "exact", "exact", res, exc, dt, m))
    for b in cfg["tour_bounds"]:
        value, exc, dt = _timed(tsp.lower_bound, X, method=b, time_limit=cfg["time_limit"])
        rows.append(_bound_row(base, b, value, exc, dt, m))
    return rows


def energy_exact_module():
    """``formulations.energy_tsp`` when it exists, else None."""
    try:
        from formulations import energy_tsp
    except ImportError:
        return None
    return energy_tsp


def _simulate_note(inst, X, res) -> str:
    """Replay an energy result in its model; '' when the simulator accepts it."""
    from types import SimpleNamespace

    from ..simulate import simulate

    probe = SimpleNamespace(instance=inst, locations=X[1:], route=res.route,
                            length=float(res.cost), energy_model=res.model)
    try:
        sim = simulate(probe, res.model)
    except Exception as exc:  # the simulator is the judge: report, never hide
        return f"simulate failed: {exc}"
    return "" if sim.feasible else f"simulate: infeasible in the {res.model} model"


def _run_energy(spec: InstanceSpec, cfg: dict) -> list[Row]:
    from ..energy import ENERGY_METHODS
    from ..tour import TOUR_METHODS, tour

    inst = spec.instance
    X = _tour_points(inst)
    m = len(X) - 1
    base = _base(spec, "energy")
    rows = []
    orders = {}
    for name in ENERGY_ORDERS:
        _, fn = TOUR_METHODS.resolve(name)
        orders[name] = tour(X, method=name, **_kwargs(fn, seed=spec.seed)).order
    for en in cfg["energy_methods"]:
        if en not in ENERGY_METHODS:
            continue
        _, fn = ENERGY_METHODS.resolve(en)
        model = "battery" if en.startswith("battery") else "leg"
        for tname, order in orders.items():
            method = f"{tname}+{en}"
            res, exc, dt = _timed(fn, inst, X, order, **_kwargs(fn, seed=spec.seed))
            if res is None:
                rows.append(_failed_row(base, model, method, "heuristic", exc, dt, m))
                continue
            model = res.model
            note = _simulate_note(inst, X, res) if res.status.has_solution else ""
            rows.append(Row(**base, model=model, method=method, kind="heuristic",
                            cost=_f(res.cost), bound=_f(res.bound), status=_status(res),
                            runtime=dt, locations=m, note=note))
    if "battery-search" in ENERGY_METHODS and "battery-search" in cfg["energy_methods"]:
        _, fn = ENERGY_METHODS.resolve("battery-search")
        res, exc, dt = _timed(fn, inst, X, orders["local-search"],
                              **_kwargs(fn, seed=spec.seed, time_limit=cfg["time_limit"]))
        if res is None:
            rows.append(_failed_row(base, "battery", "battery-search", "heuristic", exc, dt,
                                        m))
        else:
            rows.append(Row(**base, model=res.model, method="battery-search", kind="heuristic",
                            cost=_f(res.cost), bound=_f(res.bound), status=_status(res),
                            runtime=dt, locations=m, note=_simulate_note(inst, X, res)))
    mod = energy_exact_module() if cfg["exact"] else None
    if mod is not None:
        for model in cfg["energy_models"]:
            res, exc, dt = _timed(mod.solve, inst, X[1:], model=model,
                                  time_limit=cfg["time_limit"])
            if res is None:
                rows.append(_failed_row(base, model, "exact", "exact", exc, dt, m))
                continue
            note = (_simulate_note(inst, X, res)
                    if res.status.has_solution and res.route is not None else "")
            rows.append(Row(**base, model=model, method="exact", kind="exact",
                            cost=_f(res.cost) if res.status.has_solution else None,
                            bound=_f(res.bound), status=_status(res), runtime=dt,
                            locations=m, note=note))
    return rows


_RUNNERS = {"cover": _run_cover, "tour": _run_tour, "energy": _run_energy}


def _with_ratios(rows: list[Row]) -> list[Row]:
    """Fill ``ratio`` from the best proven lower bound of each (stage, model) group."""
    ref: dict[tuple, float] = {}
    for r in rows:
        if r.kind in ("exact", "bound") and r.bound is not None and math.isfinite(r.bound):
            k = (r.stage, r.model)
            ref[k] = max(ref.get(k, -math.inf), r.bound)
    for r in rows:
        b = ref.get((r.stage, r.model))
        if r.cost is not None and b is not None and b > 0:
            r.ratio = r.cost / b
            if r.ratio < 1 - _RATIO_TOL:
                # a cost below a proven bound means a solver is wrong: say so in the row
                r.note = (r.note + "; " if r.note else "") + f"cost below proven bound {b!r}"
    return rows


_WARM: set[str] = set()


def _warm(stage: str, cfg: dict) -> None:
    """Run the stage once on a tiny instance in this process, so that numba's
    compilation (or loading its cache) is not timed as the first run's runtime."""
    if stage in _WARM:
        return
    _WARM.add(stage)
    from ..instance import Instance

    tiny = Instance.paper(12, 10, 7, 0)
    warm_cfg = dict(cfg, time_limit=1.0)
    _RUNNERS[stage](InstanceSpec("warm-up", tiny.name, tiny.n, 0, tiny), warm_cfg)


def run_task(spec: InstanceSpec, stage: str, cfg: dict) -> tuple[tuple, list[Row]]:
    """All runs of one stage on one instance, with their ratios (the unit of parallel work).

    Returns the task's key ``(family, instance, stage)`` and its rows."""
    _warm(stage, cfg)
    return (spec.family, spec.label, stage), _with_ratios(_RUNNERS[stage](spec, cfg))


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
        "time_limit": None if time_limit is None else float(time_limit),
        "exact": True,
        "cover_methods": list(methods.get("cover", COVER_HEURISTICS)),
        "cover_bounds": list(methods.get("cover_bounds", ("lp", "packing"))),
        "tour_methods": list(methods.get("tour", TOUR_HEURISTICS)),
        "tour_bounds": list(methods.get("tour_bounds", ("held-karp",))),
        "energy_methods": list(methods.get("energy", (*ENERGY_HEURISTICS, "battery-search"))),
        "energy_models": list(methods.get("energy_models", MODELS)),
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
    if cfg["time_limit"] is not None and not (cfg["time_limit"] > 0):
        raise ValueError(f"time_limit must be > 0, got {time_limit!r}")
    return cfg


def _load_done(out: Path, cfg: dict) -> dict[tuple, list[Row]]:
    """Completed tasks of an earlier run in ``out`` (key -> rows)."""
    csv_path, done_path, cfg_path = out / "runs.csv", out / "runs.done", out / "sweep.json"
    if cfg_path.exists():
        old = json.loads(cfg_path.read_text())
        same = {k: cfg[k] for k in cfg if k != "stages"}
        prev = {k: old.get(k) for k in same}
        if prev != same:
            diff = [k for k in same if prev[k] != same[k]]
            raise TourplanError(f"{out}: holds a sweep with other settings ({', '.join(diff)}); "
                                f"use a new --out directory")
    if not csv_path.exists():
        return {}
    counts = {}
    if done_path.exists():
        for line in done_path.read_text().splitlines():
            try:
                rec = json.loads(line)
                counts[tuple(rec["key"])] = int(rec["rows"])
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by the interruption
    by_key: dict[tuple, list[Row]] = {}
    for r in read_rows(csv_path, strict=False):
        by_key.setdefault(r.key, []).append(r)
    # a task counts as done only when all of its rows made it to disk
    return {k: v for k, v in by_key.items() if counts.get(k) == len(v)}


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
          stages=STAGES, time_limit: float | None = 20.0, jobs: int = 1, out=None,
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
        Seconds per exact model or bound call (None: none).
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
    TourplanError
        When ``out`` holds a sweep with other time limit or methods.
    """
    from tqdm.auto import tqdm

    cfg = _config(stages, time_limit, methods)
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    specs = instances(family, n, seeds, budget, stations)
    tasks = [(spec, stage) for spec in specs for stage in STAGES if stage in cfg["stages"]]
    if "energy" in cfg["stages"] and energy_exact_module() is None:
        warnings.warn(ENERGY_EXACT_MISSING, stacklevel=2)
    done: dict[tuple, list[Row]] = {}
    out_dir = None
    if out is not None:
        out_dir = Path(out)
        out_dir.mkdir(parents=True, exist_ok=True)
        done = _load_done(out_dir, cfg)
        # start the files again from the complete tasks only, so a cut-off line never stays
        write_rows([r for rows in done.values() for r in rows], out_dir / "runs.csv")
        (out_dir / "runs.done").write_text("".join(
            json.dumps({"key": list(k), "rows": len(v)}) + "\n" for k, v in done.items()))
        (out_dir / "sweep.json").write_text(json.dumps(cfg, indent=1) + "\n")
    keys = {(s.family, s.label, st) for s, st in tasks}
    todo = [(s, st) for s, st in tasks if (s.family, s.label, st) not in done]
    results = dict(done)
    bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc="gap sweep", unit="task",
               file=sys.stderr, disable=not progress, dynamic_ncols=True)
    try:
        for key, rows in _map(todo, cfg, int(jobs), backend, scheduler):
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
