"""A HiGHS instance without its banner.

highspy's constructor prints a copyright banner on standard output (the C
level, once per process) before any option can turn output off, which would
litter every command-line summary and report.  :func:`new_highs` builds the
instance with file descriptor 1 pointed at ``/dev/null`` and then turns the
solver's own output off.
"""

from __future__ import annotations

import os
import sys

__all__ = ["new_highs", "run_highs", "set_time_left"]


def new_highs():
    """A ``highspy.Highs()`` with ``output_flag`` off and no banner printed."""
    import highspy

    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        h = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
    h.setOptionValue("output_flag", False)
    return h


def set_time_left(h, left: float | None) -> None:
    """Let the next ``h.run()`` take at most ``left`` more seconds (None: no limit).

    HiGHS's ``time_limit`` is on the instance's run time summed over every ``run()``
    (``getRunTime()``), so an instance solved again (cut rounds, MIP restarts) must get its
    run time so far plus what is left; the plain ``left`` stopped the exact TSP's root LP at
    44 of 300 seconds."""
    h.setOptionValue("time_limit", float("inf") if left is None else
                     h.getRunTime() + float(left))


def run_highs(h, *, grace: float = 2.0):
    """``h.run()``, but Ctrl-C stops it within about a second and raises KeyboardInterrupt.

    Python runs its SIGINT handler only in the main thread and only between
    bytecodes, so while ``h.run()`` is busy in C a Ctrl-C waits for the solve
    to end (measured: a hard 34-variable market-split MIP ignored it for the
    whole 25 s it was given).  Here HiGHS runs in highspy's own solver thread
    (``startSolve``, which releases the GIL and resets the thread's scheduler
    when done) while the main thread waits in short joins, where
    KeyboardInterrupt arrives at once; HiGHS is then asked to stop
    (``cancelSolve``, polled by its simplex, IPM and MIP interrupt callbacks)
    and KeyboardInterrupt is raised once it has stopped, or after ``grace``
    seconds if it does not poll.  Off the main thread this is plain ``h.run()``.
    """
    import threading

    if threading.current_thread() is not threading.main_thread() or \
            not hasattr(h, "startSolve"):
        return h.run()
    import time

    h.HandleUserInterrupt = True
    worker = h.startSolve()
    # wait by sleeping, not by Thread.join: a join interrupted by KeyboardInterrupt leaves
    # the thread object reporting "not alive" while HiGHS still runs (CPython gh-90882)
    nap = 1e-4  # short solves return at once; long ones are polled every 50 ms
    try:
        while h.is_solver_running():
            time.sleep(nap)
            nap = min(2 * nap, 0.05)
    except KeyboardInterrupt:
        h.cancelSolve()
        end = time.monotonic() + grace
        while h.is_solver_running() and time.monotonic() < end:
            time.sleep(0.02)
        raise
    return h.joinSolve(worker)
