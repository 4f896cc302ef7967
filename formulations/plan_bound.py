"""A lower bound on every plan of an instance, whatever service locations it chooses.

:func:`lower_bound` returns a number that no plan for the instance beats, in
any energy model: every route starts at ``s``, passes within ``r`` of every
POI and returns, so it is at least as long as the shortest closed curve from
``s`` meeting every POI's disk (a TSP with neighbourhoods), and that is
bounded from below here.  The argument is in :func:`lower_bound`'s docstring
and in ``docs/bounds.md``.

Terms: ``D_p`` is the closed disk of radius ``r`` about POI ``p``; a *route*
is the plan's polyline from ``s`` back to ``s`` (charging detours included).
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

from tourplan.deadline import Deadline
from tourplan.energy.budget import held_karp_cycle
from tourplan.geometry import distance_matrix
from tourplan.models import MODELS, EnergyModel
from tourplan.results import BoundResult, Status

__all__ = ["lower_bound", "disk_matrix", "charge_weights", "independent_sets", "cycle_bound",
           "gtsp_bound",
           "EXACT_DISKS", "GTSP_DISKS"]

EXACT_DISKS = 12
"""Most disks whose cycle under the disk-to-disk distances is solved exactly (Held-Karp DP)."""
GTSP_DISKS = 7
"""Most disks of the discretised-boundary bound (a generalised TSP solved exactly)."""


def disk_matrix(start, centres, radius: float) -> np.ndarray:
    """Distances below which no two points of the disks (and ``s``) can be: ``s`` first.

    ``W[0, a] = max(0, |s c_a| - r)``, ``W[a, b] = max(0, |c_a c_b| - 2 r)``: every point of
    ``D_a`` is at least ``W[0, a]`` from ``s`` and at least ``W[a, b]`` from every point of
    ``D_b`` (triangle inequality).
    """
    X = np.vstack([np.asarray(start, float).reshape(1, 2), np.asarray(centres, float)])
    W = distance_matrix(X)
    W[1:, 1:] -= 2 * radius
    W[0, 1:] -= radius
    W[1:, 0] -= radius
    np.fill_diagonal(W, 0.0)
    return np.maximum(W, 0.0)


def charge_weights(inst, model: EnergyModel, centres, W: np.ndarray) -> np.ndarray:
    """``W`` raised where two disks (or ``s`` and a disk) cannot be met on one flight.

    For a model limiting each flight between charges to ``U`` (not
    :attr:`~tourplan.models.EnergyModel.per_segment`): a flight meeting ``D_a`` and then
    ``D_b`` runs from a charge point or ``s`` (``x``) to one (``y``), so it is at least
    ``d(x, D_a) + W[a, b] + d(D_b, y)``.  When that exceeds ``U`` for every ``x, y``, the
    route charges between them, at some charge node ``z``: their distance along the route is
    at least ``min_z d(D_a, z) + d(z, D_b)``.  Likewise from ``s`` (left full) to the first
    disk and from the last back to ``s``.  Per-segment models return ``W`` unchanged.
    """
    if model.per_segment:
        return W
    U = float(model.usable(inst))
    C = np.asarray(centres, float)
    s = np.asarray(inst.start, float).reshape(1, 2)
    N = np.asarray(model.charge_nodes(inst), float).reshape(-1, 2)
    ends = np.vstack([s, N])
    r = float(inst.radius)
    dE = np.maximum(distance_matrix(C, ends) - r, 0.0).min(axis=1)     # to a flight's end
    W2 = W.copy()
    if len(N) == 0:
        return W2
    dN = np.maximum(distance_matrix(C, N) - r, 0.0)                     # (q, |N|)
    via = (dN[:, None, :] + dN[None, :, :]).min(axis=2)
    one = dE[:, None] + W[1:, 1:] + dE[None, :]
    apart = one > U * (1 + 1e-9)
    np.fill_diagonal(apart, False)
    W2[1:, 1:] = np.where(apart, np.maximum(W[1:, 1:], via), W[1:, 1:])
    dsN = np.hypot(*(N - s).T)
    from_s = (dsN[None, :] + dN).min(axis=1)
    far = W[0, 1:] + dE > U * (1 + 1e-9)
    W2[0, 1:] = W2[1:, 0] = np.where(far, np.maximum(W[0, 1:], from_s), W[0, 1:])
    return W2


def independent_sets(P, radius: float, rng, tries: int):
    """Greedy maximal sets of POIs pairwise more than ``2 r`` apart (random orders, the first
    one farthest-first from the centroid), each as an index array."""
    n = len(P)
    far = distance_matrix(P) > 2 * radius
    out = []
    for t in range(tries):
        order = np.argsort(-np.hypot(*(P - P.mean(axis=0)).T)) if t == 0 else rng.permutation(n)
        free = np.ones(n, bool)
        pick = []
        for i in order.tolist():
            if free[i]:
                pick.append(i)
                free &= far[i]
        out.append(np.array(pick, dtype=np.intp))
    return out


def cycle_bound(W: np.ndarray, deadline: Deadline) -> tuple[float, bool]:
    """The shortest cycle through ``s`` (node 0) and every other node of ``W``, or a lower
    bound on it: exact up to :data:`EXACT_DISKS` nodes, else Held and Karp's 1-tree bound.
    Returns ``(value, complete)``."""
    q = len(W) - 1
    if q == 0:
        return 0.0, True
    if q == 1:
        return float(2 * W[0, 1]), True
    if q <= EXACT_DISKS:
        return held_karp_cycle(W), True
    from .tsp import lower_bound as tsp_bound

    b = tsp_bound(W, method="one-tree", metric="precomputed", time_limit=deadline)
    return float(b.value), b.status is Status.OPTIMAL


@numba.njit(cache=True)
def _gtsp(w0, Wc, cl, q):
    """Exact generalised TSP: the shortest cycle from ``s`` through one candidate of each of
    ``q`` clusters (``cl[j]`` the cluster of candidate ``j``, ``w0[j]`` its weight to ``s``,
    ``Wc`` the candidate-candidate weights)."""
    M = len(cl)
    full = 1 << q
    h = np.full((full, M), np.inf)
    for j in range(M):
        h[1 << cl[j], j] = w0[j]
    for S in range(1, full):
        for j in range(M):
            hj = h[S, j]
            if hj == np.inf:
                continue
            for k in range(M):
                if (S >> cl[k]) & 1:
                    continue
                v = hj + Wc[j, k]
                T = S | (1 << cl[k])
                if v < h[T, k]:
                    h[T, k] = v
    best = np.inf
    for j in range(M):
        v = h[full - 1, j] + w0[j]
        if v < best:
            best = v
    return best


def gtsp_bound(start, centres, radius: float, cells: int = 24) -> float:
    """The discretised-boundary bound: a generalised TSP over arcs of the disks' circles.

    A route from ``s`` (outside every disk) meets each circle; let ``x_a`` be its first point
    on circle ``a``.  The route is at least the cycle ``s, x_{a_1}, ..., x_{a_q}, s`` in
    first-hit order.  Cut each circle into ``cells`` equal arcs; an arc lies in the disk of
    radius ``rho = r sin(pi / cells)`` about its chord's midpoint ``m``, so a point of arc
    ``i`` and one of arc ``j`` are at least ``max(W[a, b], |m_i m_j| - 2 rho)`` apart and
    ``s`` at least ``max(W[0, a], |s m_i| - rho)`` from a point of arc ``i`` (the exact
    correction for the sampling).  The shortest cycle through one arc of every circle under
    these weights (solved exactly) is therefore a lower bound.
    """
    C = np.asarray(centres, float)
    s = np.asarray(start, float)
    q = len(C)
    W = disk_matrix(s, C, radius)
    ang = 2 * np.pi * (np.arange(cells) + 0.5) / cells
    rho = radius * math.sin(math.pi / cells)
    mid = radius * math.cos(math.pi / cells) * np.c_[np.cos(ang), np.sin(ang)]
    pts = (C[:, None, :] + mid[None]).reshape(-1, 2)
    cl = np.repeat(np.arange(q), cells)
    w0 = np.maximum(np.hypot(*(pts - s).T) - rho, W[0, 1:][cl])
    Wc = np.maximum(distance_matrix(pts) - 2 * rho, W[1:, 1:][cl][:, cl])
    return float(_gtsp(w0, Wc, cl.astype(np.int64), q))


def lower_bound(inst, model: str | EnergyModel = "battery", *,
                time_limit: float | Deadline | None = 10.0, seed=0,
                tries: int = 16) -> BoundResult:
    """A number no plan for ``inst`` beats, whatever locations, order and charging it uses.

    Parameters
    ----------
    inst
        The instance.
    model
        The energy model (a name or a model of :data:`tourplan.MODELS`).  The bound is a
        bound on the route's length, which every model's plan has; it is valid in all.
    time_limit
        Seconds for the whole call, or a Deadline shared with the caller (None: no
        limit); when it passes the best bound found so far is returned (still proven),
        with status TIME_LIMIT.
    seed
        Seed of the random restarts choosing the POI sets.
    tries
        Restarts of the greedy independent-set choice.

    Returns
    -------
    BoundResult
        ``value`` (the bound), ``method`` ``"plan-bound"``, ``runtime`` and ``status``
        (OPTIMAL when every planned step ran, TIME_LIMIT otherwise).

    Notes
    -----
    **Disks.**  A plan serves POI ``p`` from a location of its route within ``r``
    of ``p``: the route meets ``D_p``.  So for every set ``Q`` of POIs the route
    is at least the shortest closed curve from ``s`` meeting every disk of
    ``Q``.  Take the points ``x_a`` (one in each ``D_a``) where the route first
    meets them; the route from ``s`` through them in that order and back is at
    least the sum of straight segments ``s x_{a_1}, x_{a_1} x_{a_2}, ...,
    x_{a_q} s``, and each is at least the matching entry of
    :func:`disk_matrix` (``max(0, |s c| - r)``, ``max(0, |c_a c_b| - 2 r)``).
    So the route is at least the shortest Hamiltonian cycle through ``s`` and
    ``Q`` under those weights, which is at least any lower bound on it: the
    Held-Karp DP (exact) for ``|Q| <=`` :data:`EXACT_DISKS`, Held and Karp's
    1-tree bound (valid for any symmetric weights) above.  ``Q`` is any set;
    sets of POIs pairwise more than ``2 r`` apart make every weight positive,
    and :func:`independent_sets` draws ``tries`` greedy maximal ones.

    **Boundaries.**  For the ``GTSP_DISKS`` disks of the best set farthest from
    ``s`` (and not containing it) :func:`gtsp_bound` solves the discretised
    boundary problem exactly: it keeps that the route enters and leaves a disk
    at one point, which the disk-to-disk weights do not (three disks in a row:
    the weights add two gaps, the route crosses the middle disk too).

    **Energy.**  The route of every model includes its charging detours.  In a
    model limiting each flight to ``U`` (the battery model), :func:`charge_weights`
    raises the weight of two disks that no flight can meet together (nor
    ``s`` and a disk) to the shortest way between them through a charge node:
    between their first meetings the route must charge.  Per-segment models
    (the leg model) keep the disk weights.

    The result is the largest of the bounds found (each proven), never more than
    the length of any plan's route.
    """
    t0 = time.perf_counter()
    model = MODELS.get(model)
    deadline = Deadline.of(time_limit)
    P = np.asarray(inst.pois, float)
    r = float(inst.radius)
    s = np.asarray(inst.start, float)
    rng = np.random.default_rng(seed)
    complete = True
    best_set, best_cycle = np.zeros(0, np.intp), -1.0
    ds = np.hypot(*(P - s).T)
    best = 2 * max(0.0, float(ds.max()) - r)  # out to the farthest disk and back
    for Q in independent_sets(P, r, rng, tries):
        if deadline.expired():
            complete = False
            break
        v, done = cycle_bound(charge_weights(inst, model, P[Q], disk_matrix(s, P[Q], r)),
                              deadline)
        complete &= done
        if v > best_cycle:
            best_cycle, best_set = v, Q
    best = max(best, best_cycle)
    # discretised boundaries on the disks of the best set farthest from s
    out = best_set[ds[best_set] > r * (1 + 1e-9)] if len(best_set) else best_set
    if len(out) >= 2 and not deadline.expired():
        pick = out[np.argsort(-ds[out])[:GTSP_DISKS]]
        q = len(pick)
        cells = int(min(96, max(8, np.sqrt(2e7 / 2 ** q) / q)))  # 2^q (q cells)^2 <= 2e7
        best = max(best, gtsp_bound(s, P[pick], r, cells))
    elif len(out) >= 2:
        complete = False
    return BoundResult(value=float(best), method="plan-bound",
                       runtime=time.perf_counter() - t0,
                       status=Status.OPTIMAL if complete else Status.TIME_LIMIT)
