"""OR-Tools routing as a peer tour method.

One vehicle, depot 0, arc costs from an integer matrix (``RegisterTransitMatrix``,
so no Python callback runs during the search).  The first solution comes from
OR-Tools' own Christofides strategy; with a ``time_limit`` the search then
runs guided local search until the limit, without one it stops at the first
local optimum of OR-Tools' operators.

References
----------
Google OR-Tools, routing library, https://developers.google.com/optimization/routing
C. Voudouris, E. Tsang, "Guided local search and its application to the
traveling salesman problem", Eur. J. Oper. Res. 113(2), 1999.
"""

from __future__ import annotations

import numpy as np

from ..deadline import Deadline
from ..results import Status, TourResult
from .base import TOUR_METHODS, make_result

__all__ = ["ortools_tour", "integer_matrix"]

# Arc costs are integers; real distances are scaled so the longest is about this.
_COST_SCALE = 1 << 30

_FIRST = {
    "christofides": "CHRISTOFIDES",
    "path-cheapest-arc": "PATH_CHEAPEST_ARC",
    "savings": "SAVINGS",
    "parallel-cheapest-insertion": "PARALLEL_CHEAPEST_INSERTION",
}
_META = {
    "guided-local-search": "GUIDED_LOCAL_SEARCH",
    "simulated-annealing": "SIMULATED_ANNEALING",
    "tabu-search": "TABU_SEARCH",
    "greedy-descent": "GREEDY_DESCENT",
}


def integer_matrix(D: np.ndarray) -> tuple[np.ndarray, float]:
    """``(C, scale)``: integer arc costs ``C = rint(D * scale)``.

    Integral matrices (TSPLIB distances) are kept as they are (``scale = 1``);
    others are scaled by a power of two so the largest entry is near 2**30,
    which keeps tour costs far from int64 overflow.
    """
    top = float(np.max(D)) if D.size else 0.0
    if np.array_equal(D, np.rint(D)) and top < 2**40:
        return D.astype(np.int64), 1.0
    scale = 2.0 ** np.floor(np.log2(_COST_SCALE / top)) if top > 0 else 1.0
    return np.rint(D * scale).astype(np.int64), scale


@TOUR_METHODS.register("ortools")
def ortools_tour(D: np.ndarray, *, points=None, seed=None, time_limit=None,
                 first_solution: str = "christofides",
                 metaheuristic: str = "guided-local-search"):
    """OR-Tools routing solver on the TSP (one vehicle, depot 0).

    Parameters
    ----------
    time_limit
        Seconds for the metaheuristic, or a :class:`~tourplan.deadline.Deadline`
        (OR-Tools gets the time left).  None: no metaheuristic, the search stops
        at the first local optimum (OR-Tools' ``GREEDY_DESCENT``).
    first_solution
        ``"christofides"`` (default), ``"path-cheapest-arc"``, ``"savings"`` or
        ``"parallel-cheapest-insertion"``.
    metaheuristic
        ``"guided-local-search"`` (default), ``"simulated-annealing"``,
        ``"tabu-search"`` or ``"greedy-descent"``; only used with a time limit.

    Returns status NO_SOLUTION (cost None) when the time limit ends before the
    first solution is complete, which on a few hundred locations takes seconds.

    Guarantee: none; results depend on the time limit and are not reproducible
    run to run when the limit is hit.
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    if first_solution not in _FIRST:
        raise ValueError(f"unknown first_solution {first_solution!r}; valid: {', '.join(_FIRST)}")
    if metaheuristic not in _META:
        raise ValueError(f"unknown metaheuristic {metaheuristic!r}; valid: {', '.join(_META)}")
    deadline = Deadline.of(time_limit)
    m = len(D)
    C, _ = integer_matrix(np.asarray(D, dtype=float))
    manager = pywrapcp.RoutingIndexManager(m, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(C.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy,
                                             _FIRST[first_solution])
    if deadline.limited:
        params.local_search_metaheuristic = getattr(
            routing_enums_pb2.LocalSearchMetaheuristic, _META[metaheuristic])
        secs = deadline.limit()
        params.time_limit.seconds = int(secs)
        params.time_limit.nanos = int(round((secs - int(secs)) * 1e9))
    else:
        params.local_search_metaheuristic = (
            routing_enums_pb2.LocalSearchMetaheuristic.GREEDY_DESCENT)
    solution = routing.SolveWithParameters(params)
    if solution is None:
        # the time limit ran out before the first solution was complete
        return TourResult(cost=None, status=Status.NO_SOLUTION, method="ortools")
    order = []
    index = routing.Start(0)
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    order.append(0)
    return make_result(D, order, "ortools")
