"""The pipeline (a preset of stage methods, :mod:`tourplan.presets`) and the Plan it returns."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .deadline import Deadline
from .errors import FormatError, InfeasibleError, NoSolutionError
from .flights import split_flights
from .instance import Instance
from .models import BATTERY, LEG, MODELS, EnergyModel
from .pipeline import PIPELINE, STAGES, State, run_stage
from .presets import DEFAULT_PRESET, PRESETS, Preset, get_preset
from .progress import note, step
from .results import CoverResult, EnergyResult, RelocateResult, Result, Stopwatch, TourResult
from .route import Kind, Route
from .serial import FORMAT_VERSION, check_header, decode_array, number, to_jsonable
from .tour import DEFAULT_TOUR

__all__ = ["Plan", "plan", "PLAN_FORMAT", "MODES"]

PLAN_FORMAT = "tourplan.plan"
DEFAULT_RELOCATE = "socp"
MODES = ("heuristic", "exact")
RELOCATE_LIMIT = 5000
"""Most POIs for which a preset's own relocation stage runs (the default preset's
``"cetsp"`` tours the POIs' disks on a dense ``n x n`` matrix: 0.2 GB here, 80 GB at
10^5).  Beyond it that stage is skipped, the cover's locations are kept, and a progress
line says so (``docs/scale.md``); an explicit ``relocate=`` runs at any size."""
_RESULT_TYPES = {"cover": CoverResult, "tour": TourResult, "relocate": RelocateResult,
                 "energy": EnergyResult}


@dataclass(frozen=True, eq=False, repr=False)
class Plan:
    """A complete coverage tour: the instance, the final pipeline state and the stage results.

    Attributes
    ----------
    instance
        The instance planned for.
    state
        The final :class:`~tourplan.pipeline.State`: locations, assignment,
        order and route, which always agree (:func:`~tourplan.simulate` checks it).
    results
        The stage results in the order the stages ran, by stage name.
    runtimes
        Seconds per stage and ``"total"``.

    The state's fields are also attributes: ``locations`` (``(m, 2)`` service
    locations), ``assignment``, ``order`` (the order flown: closed over ``0..m``,
    0 the start, ``i >= 1`` the location ``i - 1``), ``route`` (every waypoint
    in travel order, stations included) and ``length``; so are the stage
    results (``cover``, ``tour``, ``relocate``, ``energy``; None for a stage
    that did not run).
    """

    instance: Instance
    state: State
    results: dict = field(default_factory=dict)
    runtimes: dict = field(default_factory=dict)

    # ------------------------------------------------------------ the state
    @property
    def locations(self) -> np.ndarray:
        return self.state.locations

    @property
    def assignment(self) -> np.ndarray:
        return self.state.assignment

    @property
    def order(self) -> np.ndarray:
        return self.state.order

    @property
    def route(self) -> Route:
        return self.state.route

    @property
    def length(self) -> float:
        return self.state.length

    @property
    def cover(self) -> CoverResult | None:
        return self.results.get("cover")

    @property
    def tour(self) -> TourResult | None:
        return self.results.get("tour")

    @property
    def relocate(self) -> RelocateResult | None:
        return self.results.get("relocate")

    @property
    def energy(self) -> EnergyResult | None:
        return self.results.get("energy")

    @property
    def energy_model(self) -> str:
        """The model the route was planned for, as a name (``"leg"``, ``"battery"``) or, for
        a model with parameters, its spec (``"time(speed=5.0)"``)."""
        return self.energy.model

    @property
    def model(self) -> EnergyModel:
        """The energy model the route was planned for (:data:`tourplan.models.MODELS`)."""
        return MODELS.get(self.energy.model)

    @property
    def points(self) -> np.ndarray:
        """``(m + 1, 2)``: the start followed by the locations (what ``order`` indexes)."""
        return self.state.points(self.instance)

    @property
    def n_charges(self) -> int:
        """Number of station waypoints on the route."""
        return int(self.route.mask(Kind.STATION).sum())

    def with_state(self, **changes) -> Plan:
        """A copy whose state has some fields changed (the results are kept as they were)."""
        return Plan(instance=self.instance, state=self.state.replace(**changes),
                    results=dict(self.results), runtimes=dict(self.runtimes))

    def flights(self) -> list:
        """The route split where its model recharges (:func:`tourplan.flights.split_flights`)."""
        return split_flights(self.instance, self.route, self.model)

    def timing(self):
        """The route's clock under its model (:class:`tourplan.models.Timing`), None for a
        model without time."""
        return self.model.timing(self.instance, self.route)

    @property
    def duration(self) -> float | None:
        """Seconds of the mission (flight, service, charging) under a model with time."""
        clock = self.timing()
        return None if clock is None else clock.duration

    # ------------------------------------------------------------ reading
    def __repr__(self) -> str:
        name = f"{self.instance.name!r}, " if self.instance.name else ""
        return (f"Plan({name}{len(self.locations)} locations, length {self.length:.6g}, "
                f"{self.n_charges} station stops, {self.energy_model} model, stages "
                f"{'/'.join(r.method for r in self.results.values())})")

    def summary_rows(self) -> list[tuple[str, str, str, str, str, str, str]]:
        """``(stage, method, result, status, bound, gap, seconds)`` rows for a summary table."""
        rows = []
        for stage, res in self.results.items():
            if stage == "cover":
                what = f"{res.cost} locations"
            elif stage == "energy":
                what = f"length {res.cost:.2f}, {self.n_charges} station stops"
            else:
                what = f"length {res.cost:.2f}"
            bound = "-" if res.bound is None else f"{res.bound:.6g}"
            gap = "-" if res.gap is None else f"{100 * res.gap:.2f}%"
            rows.append((stage, res.method, what, res.status.value, bound, gap,
                         f"{self.runtimes.get(stage, res.runtime):.3f}"))
        rows.append(("total", "", f"{self.model.name} model", "", "", "",
                     f"{self.runtimes.get('total', 0):.3f}"))
        return rows

    def plot(self, ax=None, **options):
        """Draw the plan (:func:`tourplan.plot.plot_plan`, its options); returns the axes."""
        return _front_end().plot_plan(self, ax, **options)

    def _repr_html_(self) -> str:
        """A notebook's view: the summary table and the plot (inline SVG)."""
        return _front_end().plan_html(self)

    def summary(self) -> str:
        """A short table of the stages (method, result, status, bound, gap, time)."""
        rows = [tuple(map(str, r)) for r in self.summary_rows()]
        header = ("stage", "method", "result", "status", "bound", "gap", "time (s)")
        widths = [max(len(x) for x in col) for col in zip(header, *rows, strict=True)]

        def line(r):
            return "  ".join(x.ljust(w) for x, w in zip(r, widths, strict=True)).rstrip()

        flights = self.flights()
        tail = ""
        if flights:
            longest = max(f.length for f in flights)
            least = min(f.charge_left for f in flights)
            if abs(least) <= 1e-9 * self.instance.budget:
                least = 0.0  # rounding of a flight that uses the whole budget
            tail = (f"\n{len(flights)} flight(s) between charges: longest {longest:.4g} "
                    f"(= {longest / self.instance.budget:.2f} B), least charge on landing "
                    f"{least:.4g}")
        clock = self.timing()
        if clock is not None:
            tail += (f"\nmission duration {clock.duration:.1f} s: flight {clock.travel_time:.1f} "
                     f"s, service {clock.service_time:.1f} s, charging {clock.charge_time:.1f} s")
        return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)]) + tail

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """JSON-ready form (see :meth:`from_dict`)."""
        st = self.state
        return to_jsonable({
            "format": PLAN_FORMAT,
            "version": FORMAT_VERSION,
            "instance": self.instance.to_dict(),
            "state": {"locations": st.locations, "assignment": st.assignment,
                      "order": st.order, "route": st.route.to_dict()["waypoints"],
                      "length": st.length},
            "stages": [{"stage": name, "result": res.to_dict()}
                       for name, res in self.results.items()],
            "runtimes": self.runtimes,
            # derived, for readers of the file; a per-segment model's flights are its segments
            **({} if self.model.per_segment else
               {"flights": [f.to_dict() for f in self.flights()]}),
        })

    def to_json(self, indent: int | None = 1) -> str:
        """The plan as a JSON string; ``Plan.from_json`` reads it back exactly."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> Plan:
        """Read a plan written by :meth:`to_json`."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise FormatError(f"plan: invalid JSON at line {exc.lineno} column {exc.colno}: "
                              f"{exc.msg}") from exc
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data, where: str = "plan") -> Plan:
        """Inverse of :meth:`to_dict`, with errors that say what is wrong where."""
        check_header(data, PLAN_FORMAT, where)
        missing = [k for k in ("instance", "state", "stages") if k not in data]
        if missing:
            raise FormatError(f"{where}: missing field(s) {', '.join(map(repr, missing))}")
        # "flights" is derived from the route (written for readers of the file), not read back
        unknown = sorted(set(data) - {"format", "version", "instance", "state", "stages",
                                      "runtimes", "flights"})
        if unknown:
            raise FormatError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}")
        inst = Instance.from_dict(data["instance"], where=f"{where}: instance")
        st = data["state"]
        if not isinstance(st, dict) or set(st) != {"locations", "assignment", "order", "route",
                                                   "length"}:
            raise FormatError(f"{where}: state must hold locations, assignment, order, route "
                              f"and length")
        try:
            state = State(locations=_field(st, "locations").reshape(-1, 2),
                          assignment=_field(st, "assignment", integer=True),
                          order=_field(st, "order", integer=True),
                          route=Route.from_json(st["route"]),
                          length=number(st["length"], "state: length"))
        except (TypeError, ValueError) as exc:
            if isinstance(exc, FormatError):
                raise FormatError(f"{where}: {exc}") from None
            raise FormatError(f"{where}: state: {exc}") from None
        stages = data["stages"]
        if not isinstance(stages, list):
            raise FormatError(f"{where}: stages must be a list")
        results: dict[str, Result] = {}
        first: dict[str, int] = {}
        for t, entry in enumerate(stages):
            at = f"{where}: stages[{t}]"
            if not isinstance(entry, dict) or entry.get("stage") not in _RESULT_TYPES:
                got = entry.get("stage") if isinstance(entry, dict) else entry
                raise FormatError(f"{at} must name a stage among {', '.join(_RESULT_TYPES)}, "
                                  f"got {got!r:.60}")
            name = entry["stage"]
            if name in first:
                # a second entry would silently replace the first: which one was checked?
                raise FormatError(f"{at}: a second {name!r} stage (the first is "
                                  f"stages[{first[name]}]); a plan holds one result per stage")
            first[name] = t
            extra = sorted(set(entry) - {"stage", "result"})
            if extra or "result" not in entry:
                raise FormatError(f"{at} must hold 'stage' and 'result' only"
                                  + (f", got {', '.join(map(repr, extra))}" if extra else
                                     ", 'result' is missing"))
            res = _RESULT_TYPES[name].from_dict(entry["result"], where=at)
            if not res.status.has_solution:
                raise FormatError(f"{at}: the {name} stage's status is {res.status.value!r}; "
                                  f"every stage of a plan has a solution")
            results[name] = res
        if "energy" not in results:
            raise FormatError(f"{where}: no energy stage result")
        if results["energy"].model not in MODELS:
            raise FormatError(f"{where}: stages[{first['energy']}]: unknown energy model "
                              f"{results['energy'].model!r}; valid: {', '.join(MODELS.names())}")
        runtimes = data.get("runtimes", {})
        if not isinstance(runtimes, dict):
            raise FormatError(f"{where}: runtimes must be an object")
        runtimes = {str(k): number(v, f"{where}: runtimes[{k!r}]") for k, v in runtimes.items()}
        plan = cls(instance=inst, state=state, results=results, runtimes=runtimes)
        if "flights" in data:
            # derived from the route: a file whose flights disagree with its route was edited
            try:
                ours = to_jsonable([f.to_dict() for f in plan.flights()])
            except (TypeError, ValueError, IndexError) as exc:
                raise FormatError(f"{where}: the route cannot be split into flights: "
                                  f"{exc}") from None
            if ours != data["flights"]:
                raise FormatError(f"{where}: 'flights' does not match the route (the file was "
                                  f"edited); remove the field to have it recomputed")
        return plan


def _stage_line(name: str, method, inst: Instance, state: State) -> str:
    """What a stage's progress line says: ``"tour: local-search on 60842 locations"``."""
    label = method if isinstance(method, str) else getattr(method, "__name__", "a callable")
    if state.locations is None:
        return f"{name}: {label} on {inst.n} POIs"
    return f"{name}: {label} on {len(state.locations)} locations"


def _front_end():
    """:mod:`tourplan.plot`, loaded on first use (it imports matplotlib, as ``tp.plot``)."""
    import importlib

    return importlib.import_module("tourplan.plot")


def _field(state: dict, name: str, integer: bool = False) -> np.ndarray:
    try:
        return decode_array(state[name], integer=integer)
    except ValueError as exc:
        raise ValueError(f"{name} {exc}") from None


def plan(
    inst: Instance,
    cover: str | Callable | None = None,
    tour: str | Callable | None = None,
    energy: str | Callable | None = None,
    *,
    preset: str | Preset | None = None,
    relocate: bool | str | Callable | None = None,
    mode: str = "heuristic",
    model: str | EnergyModel | None = None,
    time_limit: float | Deadline | None = None,
    seed: int | None = None,
    cover_options: dict | None = None,
    tour_options: dict | None = None,
    relocate_options: dict | None = None,
    energy_options: dict | None = None,
    stages: dict | None = None,
) -> Plan:
    """Plan a coverage tour: cover the POIs, order the locations, relocate them, route the tour.

    The stages run in order (:data:`~tourplan.pipeline.PIPELINE`), each through
    the stage contract (:class:`~tourplan.registry.Registry`), which checks
    options and results, and each updates one pipeline state
    (:mod:`tourplan.pipeline`).  Which method each stage runs comes from a
    preset (:data:`tourplan.presets.PRESETS`); explicit arguments override it.

    Parameters
    ----------
    inst
        The instance.
    cover, tour, energy
        Method names (see :data:`COVER_METHODS`, :data:`TOUR_METHODS`,
        :data:`ENERGY_METHODS`) or callables, overriding the preset's.
    preset
        A name in :data:`tourplan.presets.PRESETS` (or a
        :class:`~tourplan.presets.Preset`).  ``"default"`` (when None): the
        best flyable plan the heuristics find in a few seconds: the ``"auto"``
        cover (the ILP when its candidate set fits 2 s, else the fewest disks of
        it and greedy), a local-search tour (the default of
        :func:`~tourplan.tour.tour`), relocation (``"socp"``) and
        battery-search in the battery model, which keeps the instance's
        ``reserve``.  ``"paper"``: the paper's Algorithm 4 exactly
        (FastCover+, Christofides, per-leg shortest paths in the leg model, no
        relocation), which reproduces the plans ``plan(inst)`` gave before
        presets existed.
    relocate
        Run the relocation stage after the tour: True for its default method,
        a method name or callable, False for none; None: the preset's.
    mode
        ``"heuristic"`` (default): the preset's methods.  ``"exact"``: the
        preset's heuristic plan first, then the exact energy TSP of ``model``
        (its ``exact`` method, ``"exact-battery"`` by default, or
        ``"exact-leg"``; ``energy`` overrides) over that plan's locations,
        started from its order (the warm start), keeping the better of the
        two, so an exact plan is never longer than the heuristic one; the
        energy result's status says whether the search was proved optimal
        (for those locations) or stopped by the time limit.  When the
        heuristic finds no plan, the exact pipeline runs on its own: the ILP
        cover (``cover`` overrides), a local-search order as the warm start and
        the exact energy TSP, which proves infeasibility where there is no
        plan.  Stage-wise exactness is not joint optimality: the fewest
        locations do not always give the shortest tour.
    model
        An energy model of :data:`tourplan.models.MODELS` or its name: its
        heuristic method (``mode="exact"``: its exact method) runs unless
        ``energy`` is given; default the preset's (the battery model for
        ``"default"``, the leg model for ``"paper"``).
    time_limit
        Seconds for the *whole* call (or a :class:`~tourplan.deadline.Deadline`):
        one deadline is created when the call starts and handed to every stage
        whose method takes ``time_limit``, so the stages share the limit
        instead of each getting all of it.  A stage's own ``time_limit``
        option (in its ``*_options``, or the preset's) gives it at most that
        many seconds from when it starts, and never past the call's deadline.
        When the deadline has passed before a later stage, that stage still
        runs and returns what it can produce cheaply (a heuristic cover, a
        descent without kicks, the relocation's input placement, the
        fixed-order charging DP of the exact energy methods), with status
        TIME_LIMIT; a stage left with no solution raises NoSolutionError (the
        status rules of :func:`~tourplan.pipeline.run_stage`).  Stages whose
        methods take no ``time_limit`` (most heuristics) always run to the end.
    seed
        Common option given to every stage whose method takes it (an explicit
        entry in a stage's options wins).
    cover_options, tour_options, relocate_options, energy_options
        Keyword options for each stage's method, over the preset's options
        for that stage (which apply only while the stage runs the preset's own
        method); an option the method does not take is a TypeError listing the
        valid ones.
    stages
        Methods of further registered stages, ``{name: method}`` or
        ``{name: (method, options)}`` (see :func:`tourplan.pipeline.register_stage`).

    Returns
    -------
    Plan

    Raises
    ------
    InfeasibleError
        When a stage proves that no plan exists (the error names what cannot be
        routed and carries the stage result).  With a preset's own battery-model
        energy method, the message says that no battery-model plan was found at
        ``B`` and names ``preset="paper"``.
    NoSolutionError
        When a stage ends without a solution (e.g. its time limit was too short).
    MethodError
        When a method returns a result that fails its stage's check.
    ValueError
        For an unknown method name (listing the valid ones), preset or mode.

    References
    ----------
    A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware Tour
    Planning for a Mobile Robot", Algorithm 4 (``preset="paper"``).
    """
    if not isinstance(inst, Instance):
        raise TypeError(f"plan() needs a tourplan.Instance, got {type(inst).__name__}")
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; valid: {', '.join(MODES)}")
    chosen_preset = get_preset(DEFAULT_PRESET if preset is None else preset)
    energy_model = None if model is None else MODELS.get(model)
    # one deadline for the whole call, created once and shared by every stage
    deadline = None if time_limit is None else Deadline.of(time_limit)
    args = dict(cover=cover, tour=tour, relocate=relocate, seed=seed,
                cover_options=cover_options, tour_options=tour_options,
                relocate_options=relocate_options, stages=stages)
    if mode == "exact":
        return _exact(inst, chosen_preset, energy, energy_model, energy_options, deadline, args)
    calls = _calls(inst, chosen_preset, energy=energy, energy_model=energy_model,
                   energy_options=energy_options, deadline=deadline, **args)
    return _run(inst, calls, deadline, chosen_preset, own_energy=energy is None)


class PresetSeconds(float):
    """A stage's time limit that comes from its preset: the seconds it takes when the call
    has no time limit; under one, its share of the time left (see :func:`_stage_limit`)."""


def _with(preset_options, explicit) -> dict:
    merged = {**(preset_options or {}), **(explicit or {})}
    if "time_limit" in (preset_options or {}) and "time_limit" not in (explicit or {}):
        merged["time_limit"] = PresetSeconds(merged["time_limit"])
    return merged


def _takes_time(name: str, method) -> bool:
    registry = STAGES[name].registry
    accepted = registry.options(registry.resolve(method)[1])
    return accepted is None or "time_limit" in accepted


def _stage_limit(calls, t: int, deadline: Deadline):
    """The time limit of stage ``calls[t]`` under the call's ``deadline``.

    A preset's seconds (:class:`PresetSeconds`) become the stage's share of the time
    left, in proportion to them among this and the later stages that have them and
    take a time limit, so ``tp.plan(inst, time_limit=30)`` spends the 30 s as the
    preset weighs its stages; other own limits start now.  Never past ``deadline``.
    """
    own = calls[t][2]["time_limit"]
    left = deadline.remaining()
    if isinstance(own, PresetSeconds) and np.isfinite(left):
        weights = sum(float(o) for name, method, opts in calls[t:]
                      if isinstance(o := opts.get("time_limit"), PresetSeconds)
                      and _takes_time(name, method))
        if weights > 0:
            return deadline.child(max(left * float(own) / weights, 1e-6))
    return deadline.child(float(own))


def _calls(inst, preset: Preset, *, cover, tour, energy, energy_model, relocate, seed, deadline,
           cover_options, tour_options, energy_options, relocate_options, stages,
           exact_cover: bool = False) -> list:
    """``(stage, method, options)`` per stage to run, every name resolved and option checked."""
    own = preset.options

    def pick(stage, given, default, options):
        if given is not None:
            return given, dict(options or {})
        return default, _with(own.get(stage), options)

    chosen = {
        "cover": (cover, dict(cover_options or {})) if cover is not None else
        ("ilp", dict(cover_options or {})) if exact_cover else
        pick("cover", None, preset.cover, cover_options),
        "tour": pick("tour", tour, preset.tour, tour_options),
    }
    if energy is not None:
        chosen["energy"] = (energy, dict(energy_options or {}))
    else:
        default = energy_model.heuristic if energy_model is not None else (
            preset.energy or MODELS.get(preset.model or LEG.name).heuristic)
        chosen["energy"] = (default, _with(own.get("energy"), energy_options))
    if energy_model is not None:
        # the energy method plans for the model's parameters (a TimeModel's) when it takes them
        method, options = chosen["energy"]
        takes = STAGES["energy"].registry.options(STAGES["energy"].registry.resolve(method)[1])
        if takes is not None and "model" in takes:
            chosen["energy"] = (method, {"model": energy_model, **options})
    if relocate is None and preset.relocate is not None and inst.n > RELOCATE_LIMIT:
        note(f"relocate: the preset's {preset.relocate!r} skipped at {inst.n} POIs (more than "
             f"RELOCATE_LIMIT = {RELOCATE_LIMIT}); the cover's locations are kept")
    elif relocate is None and preset.relocate is not None:
        chosen["relocate"] = (preset.relocate, _with(own.get("relocate"), relocate_options))
    elif relocate not in (None, False):
        method = DEFAULT_RELOCATE if relocate is True else relocate
        inherit = own.get("relocate") if method == preset.relocate else None
        chosen["relocate"] = (method, _with(inherit, relocate_options))
    if "relocate" in chosen:
        method, options = chosen["relocate"]
        # relocate for the model the energy method declares it plans for
        declared = getattr(STAGES["energy"].registry.resolve(chosen["energy"][0])[1], "model",
                           None)
        reloc = STAGES["relocate"].registry
        takes = reloc.options(reloc.resolve(method)[1])
        if declared is not None and (takes is None or "model" in takes):
            options.setdefault("model", declared)
    for name, spec in (stages or {}).items():
        chosen[name] = spec if isinstance(spec, tuple) else (spec, None)
    unknown = sorted(set(chosen) - set(STAGES))
    if unknown:
        raise ValueError(f"unknown stage(s) {', '.join(unknown)}; registered: "
                         f"{', '.join(PIPELINE)}")
    common = {k: v for k, v in (("time_limit", deadline), ("seed", seed)) if v is not None}
    # resolve every name and check every option first, so a typo fails before any work
    calls = []
    for name in PIPELINE:
        if name not in chosen:
            continue
        method, options = chosen[name]
        options = {**common, **(options or {})}
        registry = STAGES[name].registry
        key, fn = registry.resolve(method)
        registry.check_options(key, fn, options)
        calls.append((name, method, options))
    return calls


def _run(inst, calls, deadline, preset: Preset | None = None, own_energy: bool = False,
         state: State | None = None, results: dict | None = None) -> Plan:
    """Run the stages of ``calls`` from ``state`` and return the plan."""
    state = State() if state is None else state
    results = dict(results or {})
    runtimes: dict[str, float] = {name: res.runtime for name, res in results.items()}
    with Stopwatch() as total:
        for t, (name, method, options) in enumerate(calls):
            own = options.get("time_limit")
            if deadline is not None and own is not None and not isinstance(own, Deadline):
                options = {**options, "time_limit": _stage_limit(calls, t, deadline)}
            try:
                with step(_stage_line(name, method, inst, state)):
                    res, state = run_stage(name, inst, state, method, options)
            except InfeasibleError as exc:
                if preset is not None and own_energy and preset is not PRESETS.get("paper"):
                    flown = (_fly_anyway(inst, calls, state, results, deadline)
                             if name in ("relocate", "energy") else None)
                    if flown is not None:
                        return flown
                    raise no_plan_error(inst, preset, calls, exc, stage=name) from exc
                raise
            results[name] = res
            runtimes[name] = res.runtime
    runtimes["total"] = total.elapsed
    return Plan(instance=inst, state=state, results=results, runtimes=runtimes)


def _fly_anyway(inst, calls, state: State, results: dict, deadline) -> Plan | None:
    """A preset's plan when its own locations cannot fly: per-POI sorties (issue 18).

    The free-location budget's proof (:func:`tourplan.energy.budget.min_budget`,
    ``locations="free"``) builds a plan at any ``B >= B*``.  So
    first only the locations no plan can serve are replaced by their POIs' sortie
    locations (relocation method ``"sorties"``), the tour reordered and the energy
    stage run again; if that still finds no plan, all of the proof's locations in its
    order (the battery model's per-POI sorties, the leg model's chains built for
    ``B``), which the energy method starts from and which fly whenever ``B >= B*``;
    then the tour stage's order over those locations replaces the proof's where it
    flies and is shorter.  None when neither flies (``B < B*``, or no plan of the
    proof exists), and at once on a large site (more than
    :data:`~tourplan.energy.base.DENSE_STATIONS` POIs or stations, no no-fly zones: the
    proof is dense in the POIs).
    """
    from .energy.budget import _large
    from .energy.free_budget import MinBudgetUnproven

    if _large(inst, inst.n):
        note(f"no per-POI sorties at {inst.n} POIs and {inst.k} stations (their proof is "
             f"dense in the POIs: the large-site threshold, docs/scale.md)")
        return None
    energy = next((c for c in calls if c[0] == "energy"), None)
    tour = next((c for c in calls if c[0] == "tour"), None)
    if energy is None or state.locations is None or state.order is None:
        return None
    _, method, options = energy
    fn = STAGES["energy"].registry.resolve(method)[1]
    model = options.get("model") or getattr(fn, "model", None)
    if model is None:
        return None
    before = {k: v for k, v in results.items() if k != "energy"}
    for only_needed in (True, False):
        steps = [("relocate", "sorties", {"model": model, "only_needed": only_needed,
                                          **({"time_limit": deadline} if deadline else {})})]
        if only_needed and tour is not None:
            steps.append(tour)
        steps.append(energy)
        try:
            plan = _run(inst, steps, deadline, state=state, results=before)
        except (InfeasibleError, NoSolutionError, MinBudgetUnproven):
            continue
        if not only_needed and tour is not None:
            # then improve: the tour stage's order over the proof's locations, when it flies
            # and is shorter (the proof's own order is a depth-first walk or sorties)
            try:
                better = _run(inst, [tour, energy], deadline,
                              state=plan.state.replace(route=None, length=None),
                              results={k: v for k, v in plan.results.items() if k != "energy"})
            except (InfeasibleError, NoSolutionError):
                better = None
            if better is not None and better.length < plan.length:
                plan = better
        return plan
    return None


def no_plan_error(inst, preset: Preset, calls, exc: InfeasibleError,
                  stage: str = "energy") -> InfeasibleError:
    """The error of a preset's plan that does not exist at ``B``: what was tried, what to try.

    One place for the message.  The energy stage's own errors already carry the
    smallest budget over all plans (:func:`tourplan.pipeline.run_stage`); for an
    earlier stage's (relocation's) it is added here.
    """
    from .energy.budget import free_budget_note

    energy = next((m for name, m, _ in calls if name == "energy"), None)
    fn = STAGES["energy"].registry.resolve(energy)[1] if energy is not None else None
    model = MODELS.get(fn.model) if getattr(fn, "model", None) in MODELS else None
    where = f"in the {model.name} model " if model is not None else ""
    reserve = f" with reserve {inst.reserve:g}" if inst.reserve else ""
    if stage != "energy" and model is not None:
        exc = InfeasibleError(f"{exc}{free_budget_note(inst, model)}", locations=exc.locations,
                              min_budget=exc.min_budget, result=exc.result)
    msg = (f"{exc}; so the {preset.name!r} preset found no plan {where}at B = "
           f"{inst.budget:.6g}{reserve}; tp.plan(inst, preset='paper') (`--preset paper`) "
           f"gives the paper's per-leg plan (leg model), which need not fly in the battery model")
    return InfeasibleError(msg, locations=exc.locations, min_budget=exc.min_budget,
                           result=exc.result)


def _exact(inst, preset, energy, energy_model, energy_options, deadline, args) -> Plan:
    """``mode="exact"``: the heuristic plan, then the exact energy stage started from it."""
    method = energy if energy is not None else (energy_model or BATTERY).exact
    if not method:
        raise ValueError(f"energy model {energy_model.spec!r} has no exact energy method "
                         f"(mode='exact'); give energy=... or use mode='heuristic'")
    declared = getattr(STAGES["energy"].registry.resolve(method)[1], "model", None)
    heuristic_model = MODELS.get(declared) if declared in MODELS else energy_model
    options = {k: v for k, v in (("time_limit", deadline), ("seed", args["seed"]))
               if v is not None}
    options.update(energy_options or {})
    STAGES["energy"].registry.check_options(*STAGES["energy"].registry.resolve(method), options)
    try:
        calls = _calls(inst, preset, energy=None, energy_model=heuristic_model,
                       energy_options=None, deadline=deadline, **args)
        first = _run(inst, calls, deadline)
    except (InfeasibleError, NoSolutionError):
        first = None
    if first is None:
        # no heuristic plan: the exact pipeline on its own (it proves infeasibility)
        calls = _calls(inst, preset, energy=method, energy_model=None,
                       energy_options=energy_options, deadline=deadline,
                       **{**args, "tour": args["tour"] or DEFAULT_TOUR, "relocate": False},
                       exact_cover=True)
        return _run(inst, calls, deadline)
    # the exact stage over the heuristic plan's locations, its order the warm start
    state = first.state.replace(route=None, length=None)
    results = {k: v for k, v in first.results.items() if k != "energy"}
    try:
        better = _run(inst, [("energy", method, options)], deadline, state=state,
                      results=results)
    except NoSolutionError:
        return first
    if better.length <= first.length * (1 + 1e-12):  # not longer (beyond rounding)
        runtimes = {**better.runtimes, "heuristic": first.runtimes["total"],
                    "total": first.runtimes["total"] + better.runtimes["total"]}
        return Plan(instance=inst, state=better.state, results=better.results,
                    runtimes=runtimes)
    return first
