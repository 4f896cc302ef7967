"""The tour-method registry, the tour stage's result check, and helpers tour methods share."""

from __future__ import annotations

import numpy as np

from ..checks import is_closed_order
from ..distances import rotate_to_zero, tour_length
from ..errors import MethodError
from ..registry import Registry
from ..results import Status, TourResult

__all__ = ["TOUR_METHODS", "tour_length", "tour_cost", "check_tour", "check_tour_result",
           "trivial_tour", "make_result", "rotate_to_zero", "COST_RTOL", "stage_size"]

COST_RTOL = 1e-9
"""Relative slack between a method's claimed cost and the cost recomputed from its solution."""


def check_tour(order: np.ndarray, m: int, name: str = "") -> None:
    """Raise MethodError unless ``order`` is a closed Hamiltonian cycle on ``0..m-1`` from 0."""
    order = np.asarray(order)
    if not is_closed_order(order, m):
        raise MethodError(
            f"tour method {name!r} returned an invalid tour {order.tolist()[:20]}..."
        )


def stage_size(D: np.ndarray | None, points=None) -> int:
    """The number of locations ``m`` of a tour stage call (from ``D``, else from ``points``)."""
    return len(D) if D is not None else len(points)


def tour_cost(D: np.ndarray | None, points, order) -> float:
    """Length of the closed ``order`` under ``D``, or Euclidean on ``points`` when ``D`` is None."""
    if D is not None:
        return tour_length(D, order)
    order = np.asarray(order, dtype=np.intp)
    diff = np.asarray(points, dtype=float)[order[1:]] - np.asarray(points, dtype=float)[order[:-1]]
    return float(np.sqrt((diff * diff).sum(axis=1)).sum())


def check_tour_result(result: TourResult, D: np.ndarray | None, *, points=None,
                      name: str = "") -> None:
    """The tour stage's check: one Hamiltonian cycle whose length is the cost (under ``D``,
    or Euclidean on ``points`` when the stage ran without a matrix, ``D`` None)."""
    check_tour(result.order, stage_size(D, points), name)
    length = tour_cost(D, points, result.order)
    if abs(length - result.cost) > COST_RTOL * max(1.0, length):
        raise MethodError(f"tour method {name!r} claims cost {result.cost!r} but its tour is "
                          f"{length!r} long")


TOUR_METHODS = Registry("tour method", stage_args=("D", "points"), positional=1,
                        result_type=TourResult, check=check_tour_result, group="tourplan.tour")
"""Tour methods by name.  Each is ``fn(D, *, points=None, option=...) -> TourResult`` where
``D`` is a validated symmetric ``(m, m)`` distance matrix with ``m >= 4`` (smaller
inputs never reach a method) and ``points`` the ``(m, 2)`` coordinates when the
metric is geometric (None for a precomputed matrix).  The returned ``order`` is
closed and starts at 0; every option is a named keyword parameter.

A method registered with ``coordinates=True`` also accepts ``D=None`` with Euclidean
``points``: :func:`tourplan.tour.tour` calls it so beyond
:data:`tourplan.tour.DENSE_TOUR_LIMIT` locations, and the cost is checked against the
coordinates.  Other methods are refused there (they need the dense matrix)."""


def trivial_tour(D: np.ndarray) -> np.ndarray | None:
    """The only tour for ``m <= 3`` (None for larger inputs)."""
    m = len(D)
    if m > 3:
        return None
    return np.array([*range(m), 0], dtype=np.intp)


def make_result(D: np.ndarray | None, order, method: str, *,
                status: Status = Status.FEASIBLE, bound: float | None = None,
                points=None) -> TourResult:
    """A TourResult with its cost computed from ``D`` (from ``points`` when ``D`` is None)."""
    order = np.asarray(order, dtype=np.intp)
    return TourResult(cost=tour_cost(D, points, order), order=order, bound=bound,
                      status=status, method=method)
