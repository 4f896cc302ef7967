"""Small pieces shared by the SCIP (pyscipopt) searches of :mod:`formulations`.

:class:`DeadlineStop` is the deadline check of a SCIP callback: the exact TSP's
subtour handler and the exact battery TSP's connectivity handler call it on
entry, and past the deadline it interrupts the solve (SCIP then stops with
status ``"userinterrupt"``, which the caller tells from a Ctrl-C by
:attr:`DeadlineStop.expired`).
"""

from __future__ import annotations

from tourplan.deadline import Deadline

__all__ = ["DeadlineStop"]


class DeadlineStop:
    """``stop(model)``: True, and ``model.interruptSolve()`` called, once ``deadline`` has passed.

    Parameters
    ----------
    deadline
        The search's :class:`~tourplan.deadline.Deadline`.

    Attributes
    ----------
    expired : bool
        Whether a call found the deadline passed (so an interrupted solve was
        stopped by the deadline, not by the user).
    """

    def __init__(self, deadline: Deadline):
        self.deadline = deadline
        self.expired = False

    def __call__(self, model) -> bool:
        if self.deadline.expired():
            self.expired = True
            model.interruptSolve()
            return True
        return False
