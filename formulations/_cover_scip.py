"""The SCIP pieces shared by the exact disk cover's searches (:mod:`formulations.disk_cover`,
:mod:`formulations._cover_strips`): its settings and the event handler that stops it at a
deadline."""

from __future__ import annotations

import functools

__all__ = ["_SCIP_PARAMS", "_scip_stop_class"]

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
