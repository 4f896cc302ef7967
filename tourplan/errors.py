"""Exceptions raised by tourplan."""

from __future__ import annotations

__all__ = ["TourplanError", "InfeasibleError", "FormatError"]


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
