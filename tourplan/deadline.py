"""One deadline per call: the time limit of a whole call, passed down to every loop.

A public call (:func:`tourplan.plan`, :func:`tourplan.min_budget`,
:func:`tourplan.diagnose`, a relocation, each ``formulations`` solve, a sweep
task, a CLI command) takes one ``time_limit`` in seconds for the *whole* call
and turns it into a :class:`Deadline` once, with :meth:`Deadline.of`.  Every
method below it receives that same object (as its ``time_limit`` option: a
method accepts a number or a Deadline and calls ``Deadline.of`` on it, which
returns a Deadline unchanged), so the stages of a pipeline share one budget
instead of each getting the full limit.

Every loop that can run long asks :meth:`Deadline.expired` (or
:meth:`Deadline.check`, which raises :class:`DeadlineExpired` for code that
unwinds to a handler returning the best solution found); a solver that takes
a limit of its own (HiGHS, OR-Tools, SCIP) gets :meth:`Deadline.remaining`.
On expiry a call returns its best solution and bound with
``Status.TIME_LIMIT``, or ``Status.NO_SOLUTION`` when it has none.

The clock is injectable: ``Deadline(5, clock=fake)`` reads ``fake()``
(seconds, monotone), and :meth:`Deadline.after_checks` makes a deadline that
expires after a given number of checks, so tests can expire a deadline at an
exact point of an algorithm without timing anything.

>>> d = Deadline.after_checks(2)
>>> d.expired(), d.expired(), d.expired()
(False, False, True)
>>> Deadline.of(None).remaining()
inf
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from .checks import check_time_limit
from .errors import TourplanError

__all__ = ["Deadline", "DeadlineExpired", "time_limit_of"]


class DeadlineExpired(TourplanError):
    """Raised by :meth:`Deadline.check` once the deadline has passed."""


class Deadline:
    """A point in time after which a call stops and returns what it has.

    Parameters
    ----------
    time_limit
        Seconds from now, or None for no limit.  Checked by
        :func:`~tourplan.checks.check_time_limit` (finite, > 0).
    clock
        A callable returning monotone seconds (default :func:`time.monotonic`).
        Tests pass a fake clock.

    Attributes
    ----------
    time_limit
        The limit in seconds (None: no limit).
    checks
        How many times :meth:`expired` (or :meth:`check`) was asked.
    """

    __slots__ = ("time_limit", "_clock", "_end", "checks", "_expire_after")

    def __init__(self, time_limit: float | None = None, *,
                 clock: Callable[[], float] = time.monotonic):
        self.time_limit = check_time_limit(time_limit)
        self._clock = clock
        self._end = math.inf if self.time_limit is None else clock() + self.time_limit
        self.checks = 0
        self._expire_after: int | None = None

    # ------------------------------------------------------------ construction
    @classmethod
    def of(cls, value: float | Deadline | None, name: str = "time_limit") -> Deadline:
        """The deadline for ``value``: a Deadline itself, else ``Deadline(value)``.

        Raises ValueError naming ``name`` and the value when ``value`` is neither
        None, a Deadline nor a number of seconds > 0 (a string such as ``"2"``
        is refused).
        """
        if isinstance(value, Deadline):
            return value
        return cls(check_time_limit(value, name))

    @classmethod
    def after_checks(cls, k: int) -> Deadline:
        """A deadline that expires after ``k`` checks, whatever the clock (for tests).

        Its clock stands still, so :meth:`remaining` is the nominal one hour
        until the ``k``-th check has passed, then 0.
        """
        d = cls(3600.0, clock=lambda: 0.0)
        d._expire_after = int(k)
        return d

    # ------------------------------------------------------------ queries
    def remaining(self) -> float:
        """Seconds left (``inf`` without a limit; never below 0).  Does not count as a check."""
        if self._expire_after is not None and self.checks >= self._expire_after:
            return 0.0
        return max(0.0, self._end - self._clock())

    def expired(self) -> bool:
        """True once the deadline has passed (each call counts as one check)."""
        self.checks += 1
        if self._expire_after is not None:
            return self.checks > self._expire_after
        return self._clock() >= self._end

    def check(self) -> None:
        """Raise :class:`DeadlineExpired` when :meth:`expired`."""
        if self.expired():
            raise DeadlineExpired(f"the time limit of {self.time_limit:g} s has passed")

    @property
    def limited(self) -> bool:
        """True when there is a limit at all."""
        return self.time_limit is not None

    def limit(self, cap: float | None = None) -> float | None:
        """Seconds to give a solver that takes its own limit: :meth:`remaining`, at most
        ``cap``; None when neither limits it.  At least 1 ms once started (solvers refuse 0)."""
        left = self.remaining()
        if cap is not None:
            left = min(left, cap)
        return None if math.isinf(left) else max(left, 1e-3)

    def child(self, seconds: float | None) -> Deadline:
        """A deadline that ends ``seconds`` from now or at this one, whichever is first,
        on the same clock; checks of the child count on it alone."""
        if seconds is None:
            return self
        d = Deadline(None, clock=self._clock)
        d.time_limit = min(self.remaining(), check_time_limit(seconds, "seconds"))
        d._end = self._clock() + d.time_limit
        if self._expire_after is not None:
            d._expire_after = max(0, self._expire_after - self.checks)
        return d

    def __repr__(self) -> str:
        if self.time_limit is None:
            return "Deadline(none)"
        return f"Deadline({self.time_limit:g} s, {self.remaining():.3g} s left)"


def time_limit_of(value: float | Deadline | None) -> float | None:
    """The seconds a caller gave (``value.time_limit`` for a Deadline), for messages and files."""
    return value.time_limit if isinstance(value, Deadline) else check_time_limit(value)
