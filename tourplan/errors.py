"""Exceptions raised by tourplan."""

from __future__ import annotations

__all__ = ["TourplanError", "InfeasibleError", "FormatError", "MethodError", "NoSolutionError"]


class TourplanError(Exception):
    """Base class of tourplan's own errors."""


class InfeasibleError(TourplanError):
    """A plan cannot be built under the requested energy model.

    The message names what cannot be routed (locations, coordinates, and the
    distances that would have been needed).  The same facts are data:

    Attributes
    ----------
    locations
        One entry per location that cannot be served (a dict with at least
        ``index``, ``x``, ``y``, ``round_trip`` and ``excess``); empty when the
        diagnosis is not per location.
    min_budget
        The smallest budget for which a plan over the same locations exists in
        that model (None when not computed).
    result
        The stage result that ended with ``Status.INFEASIBLE`` (None when the
        method raised directly).
    details
        Any further facts, as a dict.
    """

    def __init__(self, message: str, *, locations=(), min_budget: float | None = None,
                 result=None, **details):
        super().__init__(message)
        self.locations = list(locations)
        self.min_budget = min_budget
        self.result = result
        self.details = details


class FormatError(TourplanError, ValueError):
    """A file could not be read: says which file, where, and what is wrong."""


class MethodError(TourplanError, RuntimeError):
    """A stage method returned a result that fails its stage's check (a cost that is not
    its solution's, a bound above the cost, a tour that is not a cycle, a route that
    disagrees with its order...): the method is wrong, not the input."""


class NoSolutionError(TourplanError):
    """A stage ended without a solution (e.g. a time limit too short), so no plan exists.

    ``result`` is the stage result (its status and any bound it proved)."""

    def __init__(self, message: str, *, result=None):
        super().__init__(message)
        self.result = result
