"""Stage 2: a closed tour through the service locations and the start.

Methods are registered in :data:`TOUR_METHODS` and chosen by name in :func:`tour`.
"""

from __future__ import annotations

from collections.abc import Callable

from ..distances import METRICS, distances, tour_length
from ..geometry import as_points
from ..results import Status, Stopwatch, TourResult
from . import christofides, construct, local_search, ortools_tour  # noqa: F401  (register)
from .base import TOUR_METHODS, make_result, trivial_tour

__all__ = ["tour", "TOUR_METHODS", "tour_length", "distances", "METRICS", "DENSE_TOUR_LIMIT"]

DEFAULT_TOUR = "local-search"

DENSE_TOUR_LIMIT = 3000
"""Most locations for which :func:`tour` builds the dense ``m x m`` matrix of a Euclidean
input (72 MB at 3000).  Beyond it the methods that work on coordinates
(``coordinates=True`` in :data:`TOUR_METHODS`: local search, 2-opt, Or-opt,
greedy, Christofides) run with ``D=None``; the others (exact, OR-Tools,
nearest-neighbour) are refused with a ValueError naming the size."""


def _coordinates_only(X, metric: str, method, options: dict) -> TourResult | None:
    """The tour of a Euclidean input beyond :data:`DENSE_TOUR_LIMIT`, without a matrix
    (None when the input is small enough, or not Euclidean coordinates)."""
    if metric != "euclidean":
        return None
    pts = as_points(X, "points", min_rows=1)
    m = len(pts)
    if m <= DENSE_TOUR_LIMIT:
        return None
    name, fn = TOUR_METHODS.resolve(method)
    if not getattr(fn, "coordinates", False):
        able = ", ".join(n for n in TOUR_METHODS.names()
                         if getattr(TOUR_METHODS.resolve(n)[1], "coordinates", False))
        raise ValueError(
            f"tour method {name!r} needs the dense {m} x {m} distance matrix "
            f"({8 * m * m / 2**30:.1f} GiB); it runs up to DENSE_TOUR_LIMIT = "
            f"{DENSE_TOUR_LIMIT} locations. For {m} locations use a method that works on "
            f"coordinates: {able} (e.g. 'local-search')")
    return TOUR_METHODS.call(method, None, pts, **options)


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
        signature.  Default ``"local-search"`` (greedy start, 2-opt and a
        Lin-Kernighan-style 3-opt move, seeded kicks: a few tenths of a percent
        above LKH on the paper's instances, docs/tsp.md); ``"christofides"`` is
        the paper's.
    metric
        ``"euclidean"`` (default), ``"tsplib"`` (nint of Euclidean) or ``"precomputed"``.
        A Euclidean input of more than :data:`DENSE_TOUR_LIMIT` points is toured
        without a distance matrix (``D=None``), by the methods that can.
    **options
        Passed to the method (``seed``, ``time_limit``, ...).

    Returns
    -------
    TourResult
        ``order`` closed at 0 and checked to be a Hamiltonian cycle; ``cost`` its
        length under the metric; ``runtime`` measured here.
    """
    big = _coordinates_only(X, metric, method, options)
    if big is not None:
        return big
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
