"""The tour-method registry, the tour stage's result check, and helpers tour methods share."""

from __future__ import annotations

import numpy as np

from ..checks import is_closed_order
from ..distances import rotate_to_zero, tour_length
from ..errors import MethodError
from ..registry import Registry
from ..results import Status, TourResult

__all__ = ["TOUR_METHODS", "tour_length", "check_tour", "check_tour_result", "trivial_tour",
           "make_result", "rotate_to_zero", "COST_RTOL"]

COST_RTOL = 1e-9
"""Relative slack between a method's claimed cost and the cost recomputed from its solution."""


def check_tour(order: np.ndarray, m: int, name: str = "") -> None:
    """Raise MethodError unless ``order`` is a closed Hamiltonian cycle on ``0..m-1`` from 0."""
    order = np.asarray(order)
    if not is_closed_order(order, m):
        raise MethodError(
            f"tour method {name!r} returned an invalid tour {order.tolist()[:20]}..."
        )


def check_tour_result(result: TourResult, D: np.ndarray, *, points=None, name: str = "") -> None:
    """The tour stage's check: one Hamiltonian cycle whose length under ``D`` is the cost."""
    check_tour(result.order, len(D), name)
    length = tour_length(D, result.order)
    if abs(length - result.cost) > COST_RTOL * max(1.0, length):
        raise MethodError(f"tour method {name!r} claims cost {result.cost!r} but its tour is "
                          f"{length!r} long")


TOUR_METHODS = Registry("tour method", stage_args=("D", "points"), positional=1,
                        result_type=TourResult, check=check_tour_result, group="tourplan.tour")
"""Tour methods by name.  Each is ``fn(D, *, points=None, option=...) -> TourResult`` where
``D`` is a validated symmetric ``(m, m)`` distance matrix with ``m >= 4`` (smaller
inputs never reach a method) and ``points`` the ``(m, 2)`` coordinates when the
metric is geometric (None for a precomputed matrix).  The returned ``order`` is
closed and starts at 0; every option is a named keyword parameter."""


def trivial_tour(D: np.ndarray) -> np.ndarray | None:
    """The only tour for ``m <= 3`` (None for larger inputs)."""
    m = len(D)
    if m > 3:
        return None
    return np.array([*range(m), 0], dtype=np.intp)


def make_result(D: np.ndarray, order, method: str, *, status: Status = Status.FEASIBLE,
                bound: float | None = None) -> TourResult:
    """A TourResult with its cost computed from ``D``."""
    order = np.asarray(order, dtype=np.intp)
    return TourResult(cost=tour_length(D, order), order=order, bound=bound, status=status,
                      method=method)
