"""Small pieces shared by the SCIP (pyscipopt) searches of :mod:`formulations`.

:class:`DeadlineStop` is the deadline check of a SCIP callback: the exact TSP's
subtour handler and the exact battery TSP's connectivity handler call it on
entry, and past the deadline it interrupts the solve (SCIP then stops with
status ``"userinterrupt"``, which the caller tells from a Ctrl-C by
:attr:`DeadlineStop.expired`).

:func:`optimize` runs a model against a deadline on any clock (SCIP's own limit
counts its CPU seconds, in slices, with the deadline asked between them) and
passes a Ctrl-C on; :func:`verdict` reads the outcome of a search for an
optimum as ``(status, dual bound)``.
"""

from __future__ import annotations

import math

from tourplan.deadline import Deadline

__all__ = ["DeadlineStop", "optimize", "verdict"]

SLICE = 0.5
"""CPU seconds of SCIP between two checks of the caller's deadline in :func:`optimize`."""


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


def optimize(model, deadline: Deadline, stop: DeadlineStop | None = None,
             cpu_limit: float | None = None, slices: bool = True, halt=None) -> str:
    """Run ``model.optimize()`` until it ends or ``deadline`` passes; SCIP's status.

    SCIP keeps one clock for its own limit, the caller's deadline may be on any
    (wall seconds, CPU seconds, a test's counted checks).  So SCIP counts CPU
    seconds (``timing/clocktype`` 1), which a single-threaded search spends no
    faster than wall time, and it runs in slices of :data:`SLICE` CPU seconds
    with the deadline asked between them: a wall deadline under load is kept
    (some root phases, such as strong branching, call no callback for a long
    time), and a CPU deadline is not cut short by a wall limit.  The slices run
    without a deadline too: SCIP notes a Ctrl-C at once but SoPlex does not look
    at it inside an LP solve (a root LP of 19,360 columns ran on for minutes
    after one), while it does stop at the slice's time limit; the next slice
    then resumes from where the last stopped.

    Parameters
    ----------
    model
        A ``pyscipopt.Model``, ready to solve (an earlier ``limits/time`` is
        replaced).
    deadline
        The call's :class:`~tourplan.deadline.Deadline`.
    stop
        The :class:`DeadlineStop` the model's callbacks call, if any: a solve it
        interrupted ended by the deadline.
    cpu_limit
        SCIP CPU seconds at most, besides the deadline (None: no cap).
    slices
        False: one run with SCIP's limit at the deadline's time left (on its CPU
        clock), for a search whose callbacks ask the deadline often and which a
        resume slows: the exact TSP took 31.4 s in slices against 8.3 s in one
        run (paper n = 1000, seed 51019).  A Ctrl-C is then seen only where SCIP
        itself looks (between LPs).
    halt
        A :class:`threading.Event`, or None: SCIP runs as off the main thread, without the
        GIL (``optimizeNogil``), on its wall clock (its CPU clock counts every thread of
        the process; ``cpu_limit`` then counts wall seconds), with its own Ctrl-C handler
        off (the main thread gets the KeyboardInterrupt), and stops after the slice in
        which the event is set.

    Returns
    -------
    str
        ``model.getStatus()``: ``"optimal"``, ``"infeasible"``, ``"timelimit"``,
        ``"userinterrupt"`` (by ``stop``), ...

    Raises
    ------
    KeyboardInterrupt
        When SCIP caught a Ctrl-C (an interrupt that ``stop`` did not make).
    """
    model.setParam("timing/clocktype", 1 if halt is None else 2)
    if halt is not None:
        model.setParam("misc/catchctrlc", False)
    run = model.optimize if halt is None else model.optimizeNogil
    if not slices:
        left = deadline.limit()
        if cpu_limit is not None:
            left = cpu_limit if left is None else min(left, cpu_limit)
        if left is not None:
            model.setParam("limits/time", max(float(left), 1e-3))
        run()
    else:
        while True:
            left = deadline.limit()
            left = math.inf if left is None else left
            if cpu_limit is not None:
                left = min(left, cpu_limit - model.getSolvingTime())
            model.setParam("limits/time", model.getSolvingTime() + max(min(SLICE, left), 1e-3))
            run()
            if model.getStatus() != "timelimit" or deadline.expired() or (
                    cpu_limit is not None and model.getSolvingTime() >= cpu_limit) or (
                    halt is not None and halt.is_set()):
                break
    status = model.getStatus()
    if status == "userinterrupt" and not (stop is not None and stop.expired):
        raise KeyboardInterrupt  # SCIP caught Ctrl-C (not the deadline): pass it on
    return status


def verdict(model, status: str) -> tuple[str, float]:
    """``(status, dual bound)`` of a finished search for an optimum.

    ``"infeasible"`` with bound ``inf``, ``"optimal"`` with SCIP's dual bound,
    else ``"time"`` with the dual bound (``-inf`` when SCIP has none).
    """
    if status == "infeasible":
        return "infeasible", math.inf
    dual = float(model.getDualbound())
    if status == "optimal":
        return "optimal", dual
    return "time", dual if math.isfinite(dual) else -math.inf
