"""The pipeline state and the stages that read and update it.

A plan is built by running stages in order (:data:`PIPELINE`): each stage
calls a method of its registry through the stage contract
(:meth:`tourplan.registry.Registry.call`) and returns its result and the new
:class:`State`.  Adding a stage is :func:`register_stage`, not editing
:func:`tourplan.plan.plan`.

State
-----
``locations`` and ``assignment`` (from the cover stage, updated by
relocation), ``order`` (from the tour stage, updated by an energy stage that
chooses its own order, or by relocation) and ``route`` with its ``length``
(from the energy stage).  A stage that changes the locations or the order
clears what was derived from them (the route), so the final state always
agrees with itself; :func:`tourplan.simulate` checks that it does.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .cover import COVER_METHODS
from .energy import ENERGY_METHODS
from .energy.budget import explain, free_budget_note, round_up
from .errors import InfeasibleError, NoSolutionError
from .models import MODELS
from .registry import Registry
from .relocation import RELOCATE_METHODS
from .results import Result, Status, _readonly
from .route import Route
from .tour import TOUR_METHODS
from .tour import tour as run_tour
from .zones import admissible_cover

__all__ = ["State", "Stage", "STAGES", "PIPELINE", "register_stage", "run_stage"]


@dataclass(frozen=True, eq=False)
class State:
    """What the stages have decided so far.

    Attributes
    ----------
    locations
        ``(m, 2)`` service locations (None before the cover stage).
    assignment
        ``(n,)`` index of the location serving each POI.
    order
        Closed order over ``0..m`` (0 the start, ``i`` the location ``i - 1``).
    route
        The routed path (a :class:`~tourplan.route.Route`), None before the energy stage.
    length
        The route's length as claimed by the energy stage.
    """

    locations: np.ndarray | None = None
    assignment: np.ndarray | None = None
    order: np.ndarray | None = None
    route: Route | None = None
    length: float | None = None

    def __post_init__(self):
        if self.locations is not None:
            object.__setattr__(self, "locations", _readonly(self.locations, float, (2,)))
        for name in ("assignment", "order"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _readonly(getattr(self, name), np.intp))

    def replace(self, **changes) -> State:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def points(self, inst) -> np.ndarray:
        """``(m + 1, 2)``: the start followed by the locations (what ``order`` indexes)."""
        return np.vstack([inst.start, self.locations])


@dataclass(frozen=True)
class Stage:
    """One pipeline stage.

    Attributes
    ----------
    name
        The stage's name (``"cover"``, ``"tour"``, ``"relocate"``, ``"energy"``).
    registry
        Its methods.
    apply
        ``apply(inst, state, method, options) -> (result, new_state)``: calls the
        method through ``registry`` (the stage contract) and updates the state.
    needs
        State fields that must be set before the stage can run.
    explain
        ``explain(inst, state, result, deadline) -> (locations, min_budget, why)``: what an
        :class:`InfeasibleError` for a result with ``Status.INFEASIBLE`` carries
        (``why`` is appended to its message); None for nothing more.
    """

    name: str
    registry: Registry
    apply: Callable
    needs: tuple[str, ...] = ()
    explain: Callable | None = None


STAGES: dict[str, Stage] = {}
"""Every registered stage by name."""

PIPELINE: list[str] = []
"""The order in which :func:`tourplan.plan` runs the stages (skipping those not asked for)."""


def register_stage(stage: Stage, *, after: str | None = None) -> Stage:
    """Add a stage to :data:`STAGES` and to :data:`PIPELINE` (at the end, or after ``after``)."""
    if stage.name in STAGES:
        raise ValueError(f"stage {stage.name!r} is already registered")
    STAGES[stage.name] = stage
    PIPELINE.insert(PIPELINE.index(after) + 1 if after else len(PIPELINE), stage.name)
    return stage


def run_stage(name: str, inst, state: State, method, options: dict) -> tuple[Result, State]:
    """Run stage ``name`` and apply the status rules.

    Raises
    ------
    InfeasibleError
        When the method proves the stage infeasible (``Status.INFEASIBLE``); the
        error carries the result.
    NoSolutionError
        When the method ends without a solution (e.g. its time limit was too short).
    """
    stage = STAGES[name]
    missing = [f for f in stage.needs if getattr(state, f) is None]
    if missing:
        raise ValueError(f"stage {name!r} needs {', '.join(missing)} from an earlier stage")
    try:
        result, new = stage.apply(inst, state, method, options)
    except InfeasibleError as exc:
        # a method that raised for a budget: add the smallest budget over all plans
        model = getattr(stage.registry.resolve(method)[1], "model", None)
        if stage.explain is not None and model in MODELS and len(exc.args) == 1:
            exc.args = (exc.args[0] + free_budget_note(inst, model,
                                                       time_limit=options.get("time_limit")),)
        raise
    if result.status is Status.INFEASIBLE:
        # the explanation runs on the stage's deadline too (min_budget stops at it)
        locations, min_budget, why = stage.explain(inst, state, result,
                                                   options.get("time_limit")) \
            if stage.explain else \
            ([], None, "")
        raise InfeasibleError(f"{name} method {result.method!r} proved that no solution exists"
                              + (f" (bound {result.bound:.6g})" if result.bound is not None
                                 else "") + why,
                              locations=locations, min_budget=min_budget, result=result)
    if not result.status.has_solution:
        raise NoSolutionError(f"{name} method {result.method!r} ended without a solution "
                              f"(status {result.status.value}); give it more time "
                              f"(time_limit) or choose another method", result=result)
    return result, new


# --------------------------------------------------------------------------- the stages

def _cover(inst, state, method, options):
    res = COVER_METHODS.call(method, inst.pois, inst.radius, **options)
    if inst.zones is not None:  # no service location inside a no-fly zone
        res = _admissible(res, inst)
    return res, State(locations=res.centres, assignment=res.assignment)


def _admissible(res, inst):
    """A cover result with its centres moved out of ``inst``'s zones
    (:func:`tourplan.zones.admissible_cover`); more centres than before lose optimality."""
    centres, assignment = admissible_cover(inst.zones, inst.pois, inst.radius, res.centres,
                                           res.assignment)
    if len(centres) == len(res.centres) and np.array_equal(centres, res.centres):
        return res
    status = res.status if len(centres) == len(res.centres) else Status.FEASIBLE
    return dataclasses.replace(res, centres=centres, assignment=assignment,
                               cost=float(len(centres)), status=status)


def _tour(inst, state, method, options):
    pts = state.points(inst)
    if inst.zones is not None:  # the tour of travel around the zones
        res = run_tour(inst.travel(pts), method=method, metric="precomputed", **options)
    else:
        res = run_tour(pts, method=method, **options)
    return res, state.replace(order=res.order, route=None, length=None)


def _relocate(inst, state, method, options):
    res = RELOCATE_METHODS.call(method, inst, state.locations, state.assignment, state.order,
                                **options)
    return res, State(locations=res.locations, assignment=res.assignment, order=res.order)


def _energy(inst, state, method, options):
    res = ENERGY_METHODS.call(method, inst, state.points(inst), state.order, **options)
    order = state.order if res.order is None else res.order
    return res, state.replace(order=order, route=res.route, length=res.cost)


register_stage(Stage("cover", COVER_METHODS, _cover))
register_stage(Stage("tour", TOUR_METHODS, _tour, needs=("locations",)))
register_stage(Stage("relocate", RELOCATE_METHODS, _relocate,
                     needs=("locations", "assignment", "order")))
def _explain_energy(inst, state, result, deadline=None):
    """Which locations cannot be served and what budget would do, in the result's model."""
    if result.model not in MODELS:
        return [], None, ""
    locations, need = explain(inst, state.locations, result.model, time_limit=deadline)
    why = (f"; {len(locations)} location(s) cannot be served on their own" if locations else "")
    if need is not None:
        why += (f"; the smallest budget with a plan over these locations is "
                f"{round_up(need):.6g} (B = {inst.budget:.6g})")
    why += free_budget_note(inst, result.model, time_limit=deadline)
    return locations, need, why


register_stage(Stage("energy", ENERGY_METHODS, _energy, needs=("locations", "order"),
                     explain=_explain_energy))
