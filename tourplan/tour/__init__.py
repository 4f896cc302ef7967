"""Stage 2: a closed tour through the service locations and the start.

Methods are registered in :data:`TOUR_METHODS` and chosen by name in :func:`tour`.
"""

from __future__ import annotations

from collections.abc import Callable

from ..distances import METRICS, distances, tour_length
from ..results import Status, Stopwatch, TourResult
from . import christofides, construct, local_search, ortools_tour  # noqa: F401  (register)
from .base import TOUR_METHODS, make_result, trivial_tour

__all__ = ["tour", "TOUR_METHODS", "tour_length", "distances", "METRICS"]

DEFAULT_TOUR = "local-search"


def tour(X, method: str | Callable = DEFAULT_TOUR, *, metric: str = "euclidean",
         **options) -> TourResult:
    """A closed tour through the rows of ``X``, starting and ending at index 0.

    Parameters
    ----------
    X
        ``(m, 2)`` points (index 0 is the start), or a distance matrix with
        ``metric="precomputed"``.
    method
        A name in :data:`TOUR_METHODS` or a callable with the registry's
        signature.  Default ``"local-search"`` (greedy start, 2-opt + Or-opt,
        seeded kicks: about 1 % above the Held-Karp bound on the paper's
        instances in a fraction of a second); ``"christofides"`` is the paper's.
    metric
        ``"euclidean"`` (default), ``"tsplib"`` (nint of Euclidean) or ``"precomputed"``.
    **options
        Passed to the method (``seed``, ``time_limit``, ...).

    Returns
    -------
    TourResult
        ``order`` closed at 0 and checked to be a Hamiltonian cycle; ``cost`` its
        length under the metric; ``runtime`` measured here.
    """
    D, pts = distances(X, metric)
    small = trivial_tour(D)
    if small is None:
        return TOUR_METHODS.call(method, D, pts, **options)
    # three or fewer points have one tour; the method is not run, but its options are checked
    name, fn = TOUR_METHODS.resolve(method)
    TOUR_METHODS.check_options(name, fn, options)
    with Stopwatch() as sw:
        result = make_result(D, small, name, status=Status.OPTIMAL, bound=tour_length(D, small))
    return TOUR_METHODS.accept(name, result, sw.elapsed, D, pts)
