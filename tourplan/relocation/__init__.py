"""Stage: move service locations inside their coverage regions to shorten the tour.

:func:`relocate` (the SOCP alternation of :mod:`tourplan.relocation.socp`) is
usable on its own; as a pipeline stage it is the relocation method
``"socp"`` of :data:`RELOCATE_METHODS`, run between the tour and the energy
stage by ``tp.plan(..., relocate=True)``.
"""

from __future__ import annotations

import numpy as np

from ..checks import is_closed_order, uncovered
from ..deadline import Deadline
from ..distances import tour_length
from ..errors import InfeasibleError, MethodError
from ..geometry import instance_scale
from ..registry import Registry
from ..results import RelocateResult
from .socp import Relocation, place, relocate, serviceability

__all__ = ["relocate", "place", "serviceability", "Relocation", "RELOCATE_METHODS",
           "check_relocate"]


def check_relocate(result: RelocateResult, inst, locations, assignment, order, *,
                   name: str = "") -> None:
    """The relocation stage's check: finite locations that still serve every POI (within r
    plus the coverage tolerance) and a closed order over them."""
    who = f"relocate method {name!r}"
    X, a, o = result.locations, result.assignment, result.order
    if len(X) == 0 or not np.isfinite(X).all():
        raise MethodError(f"{who} returned no or non-finite locations")
    if a.shape != (inst.n,) or a.min() < 0 or a.max() >= len(X):
        raise MethodError(f"{who} returned an assignment that does not map the {inst.n} POIs "
                          f"to its {len(X)} locations")
    m = len(X)
    if not is_closed_order(o, m + 1):
        raise MethodError(f"{who} returned an order that is not a closed tour over its "
                          f"{m} locations")
    # the tolerance at the instance's scale, not at the moved locations' (the method's output)
    far, off = uncovered(inst.pois, X, inst.radius, scale=instance_scale(inst), assignment=a)
    if len(far):
        i = int(far[np.argmax(off[far])])
        raise MethodError(f"{who} moved location {int(a[i])} {off[i]:.6g} away from POI {i}, "
                          f"more than r = {inst.radii[i]:g}")


RELOCATE_METHODS = Registry("relocate method",
                            stage_args=("inst", "locations", "assignment", "order"),
                            result_type=RelocateResult, check=check_relocate,
                            group="tourplan.relocate")
"""Relocation methods by name: ``fn(inst, locations, assignment, order, *, option=...) ->
RelocateResult`` (moved locations, their assignment and an order through them)."""


@RELOCATE_METHODS.register("socp")
def socp(inst, locations, assignment, order, *, model: str = "leg", tour="local-search",
         max_iter: int = 10, tol: float = 1e-4, drop: bool = True, seed=0,
         time_limit: float | Deadline | None = None) -> RelocateResult:
    """The relocation stage's default: :func:`relocate` (exact SOCP placements alternated
    with a tour heuristic, then dropping redundant locations).

    In the ``"battery"`` model, locations that no move inside their region brings
    within reach of a station or the start raise :class:`InfeasibleError` listing them.
    ``time_limit`` (a Deadline from the contract, or seconds) stops the SOCP rounds and
    alternations: the best placement so far comes back with status TIME_LIMIT.
    """
    res = relocate(inst, locations, assignment, order, model=model, tour=tour,
                   max_iter=max_iter, tol=tol, drop=drop, seed=seed, time_limit=time_limit)
    if res.unservable:
        raise InfeasibleError(
            f"{len(res.unservable)} location(s) cannot be served in the battery model even "
            f"after relocation: no point of their coverage region has a station or the start "
            f"within half the usable budget {inst.usable_budget:.6g}",
            locations=res.unservable, result=res)
    points = np.vstack([inst.start, res.locations])
    # the routed length where the model routes legs (res.energy), else the tour's length
    cost = res.cost if res.energy is not None else tour_length(inst.travel(points), res.order)
    return RelocateResult(locations=res.locations, assignment=res.assignment, order=res.order,
                          cost=float(cost), status=res.status, method="socp")


# the close-enough TSP heuristic (tourplan.relocation.close_enough): the whole problem at once
from .close_enough import cetsp as _cetsp  # noqa: E402

RELOCATE_METHODS.register("cetsp")(_cetsp)
from . import sorties  # noqa: E402,F401  (registers "sorties")
