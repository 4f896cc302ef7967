"""The relocation method ``"sorties"``: the free budget's locations where a cover cannot fly.

The proof of the free-location budget (:func:`tourplan.energy.budget.min_budget`
with ``locations="free"``) builds a plan at every ``B >= B*``
(:func:`tourplan.energy.free_budget.sortie_locations`): in the battery model every POI
on its own sortie between charge points, from the point of its disk that makes that
sortie shortest; in the leg model chains of locations along a bottleneck spanning tree
of the stations and the disks.  This method swaps them in for the locations that
need them, so the default pipeline still flies where its cover cannot.
"""

from __future__ import annotations

import numpy as np

from ..deadline import Deadline
from ..distances import tour_length
from ..results import RelocateResult, Status
from . import RELOCATE_METHODS

__all__ = ["sorties"]


@RELOCATE_METHODS.register("sorties")
def sorties(inst, locations, assignment, order, *, model="battery", only_needed: bool = True,
            time_limit: float | Deadline | None = None) -> RelocateResult:
    """Replace service locations by the POIs' own sortie locations.

    Parameters
    ----------
    inst
        The instance.
    locations, assignment, order
        The current service locations, the location serving each POI and the closed
        order over the start (0) and the locations.
    model
        The energy model the sorties are for (``"battery"``, ``"leg"`` or a model object).
    only_needed
        True (default): only the locations that no plan can serve in ``model``
        (:func:`tourplan.energy.budget.diagnose`) are replaced, each by the sortie
        locations serving its POIs, appended to the order (the tour stage should then
        reorder them).  False: all of the proof's locations, in the order of
        :attr:`~tourplan.energy.free_budget.Sorties.order`, which flies at ``B``
        whenever ``B >= B*`` (the guarantee of the free budget's proof: per-POI
        sorties in the battery model, the chain plan built for ``B`` in the leg
        model).
    time_limit
        Bounds the sorties' budget computation (a Deadline from the contract).

    Returns
    -------
    RelocateResult
        Status FEASIBLE; ``cost`` the straight (or around-zones) tour length.

    Raises
    ------
    tourplan.energy.free_budget.MinBudgetUnproven
        When no per-POI sortie plan exists at all.
    """
    from ..energy.budget import diagnose
    from ..energy.free_budget import sortie_locations

    s = sortie_locations(inst, model, budget=inst.budget, time_limit=time_limit)
    X = np.asarray(locations, dtype=float).reshape(-1, 2)
    a = np.asarray(assignment, dtype=np.intp)
    o = np.asarray(order, dtype=np.intp)
    if only_needed:
        bad = np.array(sorted({int(d["index"]) for d in diagnose(inst, X, model)}), dtype=np.intp)
        keep = np.setdiff1d(np.arange(len(X)), bad)
        moved = np.flatnonzero(np.isin(a, bad))
        # the sortie locations serving the moved POIs (one each in the battery model)
        used, slot = np.unique(s.assignment[moved], return_inverse=True)
        new_index = np.full(len(X), -1, dtype=np.intp)
        new_index[keep] = np.arange(len(keep))
        new_X = np.vstack([X[keep], s.points[used]])
        new_a = new_index[a]
        new_a[moved] = len(keep) + slot.reshape(-1)
        kept_order = [int(new_index[v - 1]) + 1 for v in o[1:-1] if new_index[v - 1] >= 0]
        new_o = np.array([0, *kept_order, *(len(keep) + 1 + np.arange(len(used))), 0],
                         dtype=np.intp)
    else:
        new_X = s.points
        new_a = np.asarray(s.assignment, dtype=np.intp)
        new_o = np.asarray(s.order, dtype=np.intp)
    pts = np.vstack([inst.start, new_X])
    cost = tour_length(inst.travel(pts), new_o)
    return RelocateResult(locations=new_X, assignment=new_a, order=new_o, cost=float(cost),
                          status=Status.FEASIBLE, method="sorties")
