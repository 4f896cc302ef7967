"""The energy-method registry and the charging-station graph shared by the energy methods."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from ..errors import MethodError
from ..geometry import distance_matrix
from ..models import MODELS
from ..registry import Registry
from ..results import EnergyResult
from ..route import Route
from ..simulate import simulate_route
from ..zones import expand_route, travel

__all__ = ["ENERGY_METHODS", "StationGraph", "station_graph", "check_energy"]



def check_energy(result: EnergyResult, inst, points: np.ndarray, order: np.ndarray, *,
                 name: str = "") -> None:
    """The energy stage's check, by the independent simulator (:func:`simulate_route`).

    The route must start and end at ``s``, visit every location of ``points``
    once in the order flown (``result.order``, or ``order`` when the method kept
    it), stop only at real stations, be ``cost`` long, each of its ``legs`` the
    distance flown between the two visits it joins, and satisfy the result's
    energy model; otherwise MethodError lists what is wrong.
    """
    who = f"energy method {name!r}"
    if result.model not in MODELS:
        raise MethodError(f"{who} returned model {result.model!r}; valid: "
                          f"{', '.join(MODELS.names())}")
    if not isinstance(result.route, Route):
        raise MethodError(f"{who} claims a solution ({result.status.value}) but returned no route")
    flown = order if result.order is None else result.order
    legs = np.asarray(result.legs, dtype=float)
    if len(legs) != len(flown) - 1:
        raise MethodError(f"{who}: it returned {len(legs)} leg lengths for the "
                          f"{len(flown) - 1} legs of its order")
    sim = simulate_route(inst, np.asarray(points)[1:], flown, result.route, length=result.cost,
                         model=result.model, legs=legs)
    if not sim.feasible:
        raise MethodError(f"{who} returned a route the {result.model} model rejects: "
                          + "; ".join(sim.problems))


class _EnergyRegistry(Registry):
    """The energy registry: before the check, a route of an instance with no-fly zones is
    expanded into the polylines flown (:func:`tourplan.zones.expand_route`), so every
    method plans hops and the route it returns is flyable as straight segments."""

    def accept(self, name, result, runtime, *args):
        inst = args[0] if args else None
        if getattr(inst, "zones", None) is not None and isinstance(result.route, Route):
            result = dataclasses.replace(result, route=expand_route(inst, result.route))
        return super().accept(name, result, runtime, *args)


ENERGY_METHODS = _EnergyRegistry("energy method", stage_args=("inst", "points", "order"),
                          result_type=EnergyResult, check=check_energy, group="tourplan.energy")
"""Energy methods by name.  Each is ``fn(instance, points, order, *, option=...) ->
EnergyResult`` and declares the model it plans for (``register(name, model=...)``, a
name of :data:`tourplan.models.MODELS`; the contract refuses a result of another
model).  ``points`` is ``(m + 1, 2)``, the start followed by the service
locations, and ``order`` a closed tour over its indices starting at 0.  The
method routes every leg and returns the full route (and ``order`` when it chose
its own), a result with status INFEASIBLE, or raises
:class:`~tourplan.errors.InfeasibleError`."""


@dataclass(frozen=True)
class StationGraph:
    """All-pairs shortest paths of the graph on the stations with edges of length <= B.

    Attributes
    ----------
    dist
        ``(k, k)`` shortest-path lengths (``inf`` between components).
    pred
        ``(k, k)`` predecessor matrix from scipy (``-9999`` for none).
    budget
        The edge-length limit ``B``.
    """

    dist: np.ndarray
    pred: np.ndarray
    budget: float

    def path(self, a: int, b: int) -> list[int]:
        """Stations on a shortest path from ``a`` to ``b``, both included."""
        out = [b]
        while out[-1] != a:
            p = int(self.pred[a, out[-1]])
            if p < 0:
                raise ValueError(f"stations {a} and {b} are not connected")
            out.append(p)
        return out[::-1]


def station_graph(stations: np.ndarray, budget: float, inst=None) -> StationGraph:
    """The station graph of edges ``<= budget`` and its all-pairs shortest paths (Dijkstra);
    edges are ``inst``'s travel distances (:meth:`~tourplan.instance.Instance.travel`,
    around its zones) when given, else straight."""
    k = len(stations)
    if k == 0:
        return StationGraph(np.empty((0, 0)), np.empty((0, 0), dtype=np.int32), budget)
    D = distance_matrix(stations) if inst is None else travel(inst, stations)
    rows, cols = np.nonzero((D <= budget) & ~np.eye(k, dtype=bool))
    # csgraph drops explicit zeros: coincident stations get the smallest positive length
    w = np.maximum(D[rows, cols], np.finfo(float).tiny)
    graph = csr_matrix((w, (rows, cols)), shape=(k, k))
    dist, pred = shortest_path(graph, method="D", directed=False, return_predecessors=True)
    return StationGraph(dist, pred, budget)
