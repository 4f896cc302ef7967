"""The SCIP pieces shared by the exact disk cover's searches (:mod:`formulations.disk_cover`,
:mod:`formulations._cover_strips`): its settings and the event handler that stops it at a
deadline."""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["_SCIP_PARAMS", "_scip_stop_class", "cover_model"]

# SCIP settings for the dense set covers (pyscipopt 6.3): its aggregation (c-MIR) separator
# found no cut on them and took 40 % of the root time (500 POIs in 15 x 15)
_SCIP_PARAMS = {"separating/aggregation/freq": -1}


@functools.cache
def _scip_stop_class():
    """The SCIP event handler class that stops SCIP at a deadline (made on first use: pyscipopt
    is imported lazily)."""
    from pyscipopt import SCIP_EVENTTYPE, Eventhdlr

    from ._scip import DeadlineStop

    class ScipStop(Eventhdlr):
        """Interrupts SCIP once ``deadline`` has expired (checked after every LP solve)."""

        def __init__(self, deadline):
            self.stop = DeadlineStop(deadline)

        def eventinit(self):
            self.model.catchEvent(SCIP_EVENTTYPE.LPSOLVED, self)

        def eventexit(self):
            self.model.dropEvent(SCIP_EVENTTYPE.LPSOLVED, self)

        def eventexec(self, event):
            self.stop(self.model)

    return ScipStop


def cover_model(ptr: np.ndarray, ind: np.ndarray, rows: np.ndarray, cost: np.ndarray,
                deadline=None):
    """SCIP's model of the weighted cover of the POIs ``rows`` (a boolean mask over the rows of
    the CSR ``ptr, ind``: candidates over POIs) by the candidates covering one of them, with
    :data:`_SCIP_PARAMS` and a fixed random seed: ``(model, {candidate: variable}, stop)``.

    ``cost`` holds one cost per candidate; ``stop`` is the event handler that stops SCIP at
    ``deadline`` (a :class:`~tourplan.deadline.Deadline`; None: no handler, and ``stop`` is
    None).  One constraint per POI of ``rows`` covered by some candidate, in row order, over
    its candidates in column order.
    """
    from pyscipopt import Model, quicksum

    m = len(ptr) - 1
    col = np.repeat(np.arange(m), np.diff(ptr))
    sel = rows[ind]
    mdl = Model()
    mdl.hideOutput()
    mdl.setParam("randomization/randomseedshift", 0)
    for key, value in _SCIP_PARAMS.items():
        mdl.setParam(key, value)
    stop = None
    if deadline is not None:
        stop = _scip_stop_class()(deadline)
        mdl.includeEventhdlr(stop, "deadline", "stops SCIP at the deadline")
    x = {int(c): mdl.addVar(vtype="B", obj=float(cost[c])) for c in np.unique(col[sel])}
    ent = np.flatnonzero(sel)
    order = np.argsort(ind[ent], kind="stable")
    row_of, col_of = ind[ent][order], col[ent][order]
    for group in np.split(col_of, np.flatnonzero(np.diff(row_of)) + 1):
        if len(group):
            mdl.addCons(quicksum(x[int(c)] for c in group) >= 1)
    return mdl, x, stop
