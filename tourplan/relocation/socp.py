"""Relocation: move the service locations inside their coverage regions to shorten the tour.

A service location only has to stay within ``r`` of the POIs it serves: it may
sit anywhere in the intersection of their radius-``r`` disks, a convex region.
For a fixed visiting order, placing every location so that the tour is as
short as possible is a second-order cone programme (the travelling salesman
with neighbourhoods for a fixed order)::

    min  sum_t ||y_t - y_{t+1}||     s.t.  ||x_i - p|| <= r   for every POI p served by x_i,

where ``y`` is the sequence of route waypoints (the start ``s`` and the
charging stations are fixed points, the service locations ``x_i`` are the
variables).  :func:`relocate` solves it with cvxpy and Clarabel, re-optimises
the order on the new positions with a tour heuristic, and repeats.  The
placement SOCP is built afresh for every order: the order and the charging
stops change its structure (which variables each cone joins), and its
vectorised build costs about as much as the solve (0.05 s at 340 locations and
1000 POIs); the per-location pull problems of the battery model, which are
re-solved for many anchors, are built once with the anchor as a cvxpy
``Parameter``.

What is exact and what is heuristic
-----------------------------------
Each SOCP is solved to optimality (Clarabel, an interior-point method): for the
order and the charging stops it is given, no placement of the locations inside
their regions gives a shorter route.  The alternation between placement and
order is a heuristic (block coordinate descent): every accepted step shortens
the route, so it ends, but in a local optimum of the joint problem, which is
NP-hard (it contains the TSP).  Dropping locations is greedy too.

Energy models
-------------
``"euclidean"``
    The objective is the Euclidean tour length; no energy constraint.
``"leg"`` (the paper's)
    After every placement the tour is routed again with
    :func:`tourplan.energy.leg.route_legs`.  The next SOCP keeps the charging
    stations of every routed leg fixed and includes the detour segments
    (location -> first station, last station -> location) in its objective,
    each segment ``<= B`` as a cone constraint, so the current positions stay
    feasible and the routed length can only go down; the order is re-optimised
    on the matrix of per-leg routed lengths.  A step whose routed length is
    not shorter is rejected, so the returned route is never longer than the
    input's.
``"battery"``
    A location ``v`` can only be served in the state-of-charge model if some
    stations or the start ``a, b`` give ``d(a, v) + d(v, b) <= (1 - reserve) B``
    (:attr:`Instance.usable_budget`), i.e. if its nearest such anchor is within
    half the usable budget.  Locations that fail this are first moved, inside
    their regions, by the least distance that brings them within reach of an
    anchor (one small SOCP per candidate anchor, with the anchor as a cvxpy
    parameter); those for which no anchor is reachable are moved as close to
    one as their region allows and reported in :attr:`Relocation.unservable`
    (the result's status is then INFEASIBLE).  The tour SOCP then keeps every
    location within its anchor's reach (an extra cone per location), so
    serviceability never gets worse.  The cost is the Euclidean tour length:
    the charging stops of the battery model are not planned here, and a
    servable location is necessary, not sufficient, for a battery plan.
``"time"`` and other models
    The rules of the model's kind (per segment as ``"leg"``, per flight as
    ``"battery"``) on the distance one charge flies:
    ``model.distance_instance(inst)`` (the time model's ``B`` is an energy,
    ``B / energy_per_metre`` metres).

Coverage tolerance
------------------
The SOCP is solved with the radius shrunk to ``r (1 - 1e-7)``
(:data:`RADIUS_SHRINK`), which absorbs Clarabel's feasibility error (about
``1e-8``); only when that shrunk problem has no solution (a region that is a
single point, e.g. two POIs exactly ``2 r`` apart) are the POIs already farther
than ``r (1 - 1e-7)`` given their current distance as the limit.  After each
solve, a location any of whose POIs is farther than ``max(r, w)``, ``w`` its
previous largest POI distance, is moved back along the segment to its
previous position by bisection.  A location therefore never serves a POI
farther than ``r``, or than the input already did when that was more than
``r``; the input itself is checked against ``r + coverage_tolerance(r,
scale)`` (:mod:`tourplan.geometry`, the test :func:`tourplan.simulate`
applies; a POI farther than that raises ValueError).  Drops reassign a POI
only to a location within ``r`` of it.

References
----------
A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware Tour
Planning for a Mobile Robot" (the grid-centre pipeline this improves on).

A. Dumitrescu, J. S. B. Mitchell, "Approximation algorithms for TSP with
neighborhoods in the plane", J. Algorithms 48(1), 2003 (the TSP with
neighbourhoods).

M. S. Lobo, L. Vandenberghe, S. Boyd, H. Lebret, "Applications of second-order
cone programming", Linear Algebra Appl. 284, 1998 (sums of norms as SOCPs).

P. J. Goulart, Y. Chen, "Clarabel: an interior-point solver for conic programs
with quadratic objectives", arXiv:2405.12762, 2024.

S. Diamond, S. Boyd, "CVXPY: a Python-embedded modeling language for convex
optimization", JMLR 17(83), 2016.
"""

from __future__ import annotations

import inspect
import warnings
from dataclasses import dataclass

import numpy as np

from ..checks import is_closed_order
from ..deadline import Deadline
from ..energy.leg import leg_matrix, route_legs
from ..errors import InfeasibleError
from ..geometry import as_points, coordinate_scale, coverage_tolerance, distance_matrix
from ..models import MODELS as ENERGY_MODELS
from ..models import EnergyModel
from ..results import EnergyResult, RelocateResult, Status, Stopwatch
from ..tour import TOUR_METHODS
from ..tour import tour as run_tour
from ..tour.base import tour_length

__all__ = ["relocate", "place", "Relocation", "EUCLIDEAN", "RADIUS_SHRINK", "serviceability"]

EUCLIDEAN = "euclidean"
"""The ``model`` that relocates for the Euclidean tour length alone (no energy model)."""
RADIUS_SHRINK = 1e-7
"""Relative amount by which the radius is shrunk in the SOCP constraints."""
_CAP_SHRINK = 1e-6  # same for the budget caps: a segment of B + 1e-8 would be re-routed


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Relocation(RelocateResult):
    """:class:`~tourplan.results.RelocateResult` with what the relocation found on the way.

    Attributes
    ----------
    model
        The energy model relocated for (``"leg"``, ``"battery"`` or ``"euclidean"``).
    input_cost
        The same cost measured on the input (locations, order), for comparison.
    energy
        In the ``"leg"`` model, the routed tour through the moved locations
        (:func:`~tourplan.energy.leg.route_legs`), ready for a Plan; None otherwise.
    unservable
        In the ``"battery"`` model, one dict per location that no relocation
        inside its region brings within reach of a station or the start
        (``index``, ``x``, ``y``, ``round_trip``: twice the distance to the
        nearest anchor, the least any point of its region achieves, and
        ``excess``: ``round_trip - usable budget``), in the format of
        :attr:`InfeasibleError.locations`.  Empty otherwise.
    pulled
        Number of locations moved to make them servable (battery model).
    dropped
        Number of input locations removed because others cover their POIs.
    iterations
        Number of SOCPs solved in the alternation (all rounds).
    """

    FORMAT = "tourplan.relocation"

    model: str = "leg"
    input_cost: float | None = None
    energy: EnergyResult | None = None
    unservable: tuple = ()
    pulled: int = 0
    dropped: int = 0
    iterations: int = 0


# ---------------------------------------------------------------------------
# validation


def _validate(inst, locations, assignment, order, model, max_iter, tol):
    if hasattr(locations, "locations") and hasattr(locations, "cover"):
        plan = locations
        assignment = plan.cover.assignment if assignment is None else assignment
        order = plan.order if order is None else order
        locations = plan.locations
    if not (model is None or model == EUCLIDEAN or model in ENERGY_MODELS):
        raise ValueError(f"unknown relocation model {model!r}; valid: "
                         f"{', '.join([*ENERGY_MODELS.names(), EUCLIDEAN])}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be finite and >= 0, got {tol!r}")
    X = np.array(as_points(locations, "locations", min_rows=1))
    m = len(X)
    if assignment is None or order is None:
        raise ValueError("relocate needs the assignment and the order (or a Plan)")
    a = np.asarray(assignment)
    if a.shape != (inst.n,) or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"assignment must be {inst.n} integers (one per POI), got shape "
                         f"{a.shape} of {a.dtype}")
    if a.min() < 0 or a.max() >= m:
        j = int(np.flatnonzero((a < 0) | (a >= m))[0])
        raise ValueError(f"assignment[{j}] = {int(a[j])} is not a location index in 0..{m - 1}")
    o = np.asarray(order)
    if not is_closed_order(o, m + 1, integer=True):
        raise ValueError(f"order must be a closed tour over 0..{m} starting and ending at 0 "
                         f"({m + 2} entries), got {o.tolist()[:20]}")
    return X, a.astype(np.intp), o.astype(np.intp)


def _check_cover(inst, X, assign, scale) -> np.ndarray:
    r = inst.radii
    lim = r + coverage_tolerance(r, scale)
    d = np.hypot(*(X[assign] - inst.pois).T)
    bad = np.flatnonzero(d > lim)
    if len(bad):
        j = int(bad[np.argmax(d[bad])])
        raise ValueError(f"POI {j} {tuple(np.round(inst.pois[j], 6))} is {d[j]:.9g} from its "
                         f"location {int(assign[j])}, more than r = {r[j]:g} "
                         f"(+ tolerance {lim[j] - r[j]:.3g}); {len(bad)} such POI(s)")
    return d


# ---------------------------------------------------------------------------
# the SOCP


def _segments(inst, order, energy):
    """Route segments as (var_a, var_b, fixed_a, fixed_b): var -1 means the fixed point."""
    if energy is not None:
        r = energy.route
        var = np.where(r.codes == 1, r.indices, -1)
        pts = r.points
    else:
        var = np.asarray(order) - 1
        pts = np.zeros((len(order), 2))
        pts[var < 0] = inst.start
    return var[:-1], var[1:], pts[:-1], pts[1:]


def _socp(inst, X, assign, rhs, segs, cap, anchors, deadline=None):
    """Solve the placement SOCP; return the new positions or None if the solver failed
    (or ``deadline`` passed: it is checked once cvxpy is imported, and Clarabel gets the
    time left as its own limit)."""
    import cvxpy as cp  # here, not at module level: cvxpy takes ~0.6 s to import

    deadline = Deadline.of(deadline)
    if deadline.expired():
        return None

    m = len(X)
    va, vb, pa, pb = segs
    Y = cp.Variable((m, 2))
    cons = [cp.norm(Y[assign] - inst.pois, 2, axis=1) <= rhs]
    terms = []
    both = (va >= 0) & (vb >= 0)
    left = (va >= 0) & (vb < 0)
    right = (va < 0) & (vb >= 0)
    groups = []
    if both.any():
        groups.append((cp.norm(Y[va[both]] - Y[vb[both]], 2, axis=1), both))
    if left.any():
        groups.append((cp.norm(Y[va[left]] - pb[left], 2, axis=1), left))
    if right.any():
        groups.append((cp.norm(Y[vb[right]] - pa[right], 2, axis=1), right))
    for expr, mask in groups:
        terms.append(cp.sum(expr))
        if cap is not None:
            cons.append(expr <= cap[mask])
    if anchors is not None:
        A, acap = anchors
        cons.append(cp.norm(Y - A, 2, axis=1) <= acap)
    if not terms:
        return X.copy()
    prob = cp.Problem(cp.Minimize(cp.sum(cp.hstack(terms))), cons)
    left = deadline.limit()
    try:
        with warnings.catch_warnings():
            if left is not None:  # an iterate cut short by the time limit is dropped below
                warnings.filterwarnings("ignore", "Solution may be inaccurate")
            prob.solve(solver=cp.CLARABEL, **({} if left is None else {"time_limit": left}))
    except cp.error.SolverError:
        return None
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or Y.value is None:
        return None
    if prob.status == cp.OPTIMAL_INACCURATE and left is not None and deadline.remaining() <= 0:
        return None  # stopped by the deadline, not converged: no placement from it
    return np.asarray(Y.value, dtype=float)


def _limits(inst, X, assign) -> np.ndarray:
    """Per POI, the largest distance to its location a move may reach: ``max(r_i, current)``."""
    return np.maximum(inst.radii, np.hypot(*(X[assign] - inst.pois).T))


def _place(inst, X, assign, segs, cap, anchors, deadline=None):
    """The placement SOCP with the shrunk radius (the current distances where that fails),
    checked and stepped back; None when Clarabel solves neither (or ``deadline`` passed)."""
    shrunk = inst.radii * (1 - RADIUS_SHRINK)
    X_new = _socp(inst, X, assign, shrunk, segs, cap, anchors, deadline)
    if X_new is None:
        X_new = _socp(inst, X, assign, _rhs(inst, X, assign), segs, cap, anchors, deadline)
    if X_new is None:
        return None
    X_new = _step_back(inst, X, X_new, assign, _limits(inst, X, assign))
    # a location that serves no POI has no disk to stay in: it keeps its place (moved freely it
    # would be a relay stop, which the leg model would recharge at for nothing)
    idle = np.bincount(assign, minlength=len(X)) == 0
    X_new[idle] = X[idle]
    if inst.zones is not None:  # a location moved into a no-fly zone keeps its place
        inside = inst.zones.inside(X_new)
        X_new[inside] = X[inside]
    return X_new


def _step_back(inst, X_old, X_new, assign, limits):
    """Move every location that violates a POI's limit back towards its old (valid) position."""
    over = np.hypot(*(X_new[assign] - inst.pois).T) > limits
    X = X_new.copy()
    for i in np.unique(assign[over]):
        mask = assign == i
        P, lim = inst.pois[mask], limits[mask]
        lo, hi = 0.0, 1.0  # fraction of the move kept; 0 is valid
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            x = X_old[i] + mid * (X_new[i] - X_old[i])
            if (np.hypot(*(P - x).T) <= lim).all():
                lo = mid
            else:
                hi = mid
        X[i] = X_old[i] + lo * (X_new[i] - X_old[i])
    return X


def place(inst, locations, assignment, order) -> tuple[np.ndarray, float]:
    """The exact placement for a fixed order: one SOCP, no reordering, no energy model.

    Minimises the Euclidean length of the closed tour ``order`` (over the start
    and ``locations``) subject to every POI staying within ``r`` of its
    location, with the tolerance handling of the module docstring.

    Parameters
    ----------
    inst
        The instance (POIs, radius, start).
    locations, assignment, order
        As for :func:`relocate`.

    Returns
    -------
    locations, length
        The ``(m, 2)`` optimal positions and the tour length through them.
    """
    X, assign, order = _validate(inst, locations, assignment, order, "euclidean", 1, 0.0)
    scale = coordinate_scale(inst.pois, X, inst.start[None, :])
    _check_cover(inst, X, assign, scale)
    X_new = _place(inst, X, assign, _segments(inst, order, None), None, None)
    if X_new is None:
        raise RuntimeError("Clarabel did not solve the placement SOCP")
    pts = np.vstack([inst.start, X_new])
    return X_new, float(np.hypot(*np.diff(pts[order], axis=0).T).sum())


# ---------------------------------------------------------------------------
# battery-model serviceability


def _anchors(inst) -> np.ndarray:
    return np.vstack([inst.stations, inst.start[None, :]])


def serviceability(inst, locations) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each location to its nearest anchor (a station or the start), and which.

    A location ``v`` is servable in the battery model when some anchors ``a, b``
    give ``d(a, v) + d(v, b) <= inst.usable_budget``; the best pair is twice the
    nearest anchor, so ``v`` is servable iff ``distance <= usable_budget / 2``.

    Returns
    -------
    distance, anchor
        ``(m,)`` distances and ``(m,)`` anchor indices (``inst.k`` is the start).
    """
    X = as_points(locations, "locations")
    D = inst.travel(X, _anchors(inst))
    a = np.argmin(D, axis=1)
    return D[np.arange(len(X)), a], a


def _outside(inst, x) -> bool:
    """True when the point ``x`` lies in no no-fly zone of ``inst``."""
    return inst.zones is None or not inst.zones.inside(x)[0]


def _pull(inst, X, assign, deadline: Deadline | None = None):
    """Move unservable locations within reach of an anchor; report those that cannot be.

    ``(X, pulled, unservable, stopped)``: when ``deadline`` passes (checked before
    each location's SOCPs) the pulling stops, ``stopped`` is True and
    ``unservable`` is empty (nothing is proven about the locations not tried).
    """
    import cvxpy as cp

    deadline = Deadline.of(deadline)

    half = inst.usable_budget / 2
    half_c = half * (1 - _CAP_SHRINK)
    A = _anchors(inst)
    dist, _ = serviceability(inst, X)
    limits = _limits(inst, X, assign)
    X = X.copy()
    pulled, unservable = 0, []
    for i in np.flatnonzero(dist > half):
        if deadline.expired():
            return X, pulled, [], True
        mask = assign == i
        P, ri, lim = inst.pois[mask], inst.radii[mask] * (1 - RADIUS_SHRINK), limits[mask]
        # a lower bound on the distance from an anchor to the region, to prune anchors
        lb = ((distance_matrix(A, P) - inst.radii[mask]).max(axis=1) if len(P)
              else np.full(len(A), -1.0))
        x = cp.Variable(2)
        a = cp.Parameter(2)
        region = [cp.norm(x - P, 2, axis=1) <= ri] if len(P) else []
        reach = cp.Problem(cp.Minimize(cp.norm(x - X[i])), region + [cp.norm(x - a) <= half_c])
        best, best_x = np.inf, None
        for c in np.argsort(lb, kind="stable"):
            if lb[c] > half:
                break
            a.value = A[c]
            reach.solve(solver=cp.CLARABEL, canon_backend=cp.SCIPY_CANON_BACKEND)
            if reach.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and reach.value < best:
                cand = np.asarray(x.value, dtype=float)
                if ((np.hypot(*(P - cand).T) <= lim).all()
                        and np.hypot(*(cand - A[c])) <= half and _outside(inst, cand)):
                    best, best_x = reach.value, cand
        if best_x is not None:
            X[i] = best_x
            pulled += 1
            continue
        # no anchor is reachable: move as close to one as the region allows (branch and bound
        # on the lower bound), so the budget this location needs is as small as it can be
        near = cp.Problem(cp.Minimize(cp.norm(x - a)), region)
        best, best_x = np.hypot(*(A - X[i]).T).min(), X[i].copy()
        for c in np.argsort(lb, kind="stable"):
            if lb[c] >= best:
                break
            a.value = A[c]
            near.solve(solver=cp.CLARABEL, canon_backend=cp.SCIPY_CANON_BACKEND)
            if near.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                cand = np.asarray(x.value, dtype=float)
                dc = float(np.hypot(*(A - cand).T).min())
                if ((np.hypot(*(P - cand).T) <= lim).all() and dc < best
                        and _outside(inst, cand)):
                    best, best_x = dc, cand
        X[i] = best_x
    dist, _ = serviceability(inst, X)
    for i in np.flatnonzero(dist > half):
        unservable.append({"index": int(i), "x": float(X[i, 0]), "y": float(X[i, 1]),
                           "round_trip": float(2 * dist[i]),
                           "excess": float(2 * dist[i] - inst.usable_budget)})
    return X, pulled, unservable, False


# ---------------------------------------------------------------------------
# the driver


class _Problem:
    """The fixed data of one relocation: instance, model, tolerances, tour method."""

    def __init__(self, inst, model, tour, seed, deadline):
        # no energy model (euclidean), or one whose limit is per segment (routed legs,
        # segment caps) or per flight (locations kept within reach of a charge)
        self.model = None if model is None or model == EUCLIDEAN else ENERGY_MODELS.get(model)
        # every rule below reads B as metres of flight (the time model's B is an energy)
        self.inst = inst if self.model is None else self.model.distance_instance(inst)
        self.seed, self.deadline = seed, deadline
        self.name = EUCLIDEAN if self.model is None else self.model.name
        self.routed = self.model is not None and self.model.per_segment
        self.reach = self.model is not None and not self.model.per_segment
        self.tour_name, fn = TOUR_METHODS.resolve(tour)
        self.tour_method = tour
        try:
            self.takes_start = "start" in inspect.signature(fn).parameters
        except (TypeError, ValueError):
            self.takes_start = False

    def points(self, X):
        return np.vstack([self.inst.start, X])

    def evaluate(self, X, order):
        """(cost, energy result or None); cost inf when a per-segment model cannot route it."""
        if self.routed:
            try:
                en = route_legs(self.inst, self.points(X), order)
            except InfeasibleError:
                return np.inf, None
            return float(en.cost), en
        pts = self.points(X)
        if self.inst.zones is not None:
            return float(self.inst.travel_pairs(pts[order[:-1]], pts[order[1:]]).sum()), None
        return float(np.hypot(*np.diff(pts[order], axis=0).T).sum()), None

    def metric(self, X):
        pts = self.points(X)
        if self.routed:
            D = leg_matrix(self.inst, pts).dist
        else:
            D = self.inst.travel(pts)
        return D

    def reorder(self, X, order):
        """A new order on the new positions (never worse than ``order`` on the tour metric)."""
        D = self.metric(X)
        finite = np.isfinite(D)
        if not finite.all():
            # tour methods need finite distances; an unroutable pair is made too long to use
            D = np.where(finite, D, 1e3 * (D[finite].max() + 1.0))
        if len(D) <= 3:
            return order
        opts = {"seed": self.seed}
        if self.deadline.limited:
            opts["time_limit"] = self.deadline  # dropped by the contract if the method has none
        if self.takes_start:
            opts["start"] = order
        new = run_tour(D, method=self.tour_method, metric="precomputed", **opts).order
        return new if tour_length(D, new) < tour_length(D, order) else order


def relocate(inst, locations, assignment=None, order=None, *, model: str | EnergyModel = "leg",
             tour="local-search", max_iter: int = 10, tol: float = 1e-4, drop: bool = True,
             seed=0, time_limit: float | Deadline | None = None) -> Relocation:
    """Move service locations inside their coverage regions to shorten the route.

    Alternates an exact placement (an SOCP for the fixed order and charging
    stops, cvxpy + Clarabel) with a new order on the moved locations (the tour
    heuristic ``tour``), while the route gets shorter by more than ``tol``
    (relative) and for at most ``max_iter`` placements; then, when ``drop``,
    removes every location whose POIs other locations already serve, and runs
    the alternation again, until none can be dropped.  See the module
    docstring for what is exact (each SOCP) and what is heuristic (the
    alternation, the drops), the energy models and the coverage tolerance.

    Parameters
    ----------
    inst
        The instance.
    locations
        ``(m, 2)`` service locations, or a :class:`~tourplan.plan.Plan` (whose
        locations, cover assignment and order are then used).
    assignment
        ``(n,)`` index of the location serving each POI (``CoverResult.assignment``).
    order
        Closed order over ``0..m`` (0 the start ``s``, which stays fixed).
    model
        ``"leg"`` (default: routed length of the paper's model, never longer
        than the input's), ``"battery"`` (make locations servable, then the
        Euclidean tour) or ``"euclidean"`` (the Euclidean tour length only).
    tour
        Tour method name or callable used to re-optimise the order (given the
        current order as its start when it takes a ``start`` option, as the
        local-search methods do).
    max_iter
        Most placements per round, and most drop rounds.
    tol
        Stop when one placement and reorder shortens the cost by at most this
        fraction.
    drop
        Remove redundant locations after relocating (default True).
    seed
        Seed of the tour method.
    time_limit
        Seconds for the whole relocation, or a :class:`~tourplan.deadline.Deadline`
        shared with the caller (None: no limit).  It is checked before every
        SOCP (placements and, in the battery model, each location pulled) and
        every drop round, and given to the tour method; once it has passed the
        best placement so far is returned (the input when no placement was
        better) with status TIME_LIMIT.  A string, NaN or ``<= 0`` is a ValueError.

    Returns
    -------
    Relocation
        A :class:`~tourplan.results.RelocateResult`: the moved ``locations``
        (indices compacted when some were dropped), ``assignment``, ``order``,
        ``cost`` (routed length in the leg model, Euclidean tour length
        otherwise) and, in the leg model, the route in ``energy``.  Status
        FEASIBLE, TIME_LIMIT when the deadline stopped it, or INFEASIBLE in the
        battery model when some locations stay unservable (listed in
        ``unservable``; never claimed once the deadline stopped the pulling).

    Raises
    ------
    ValueError
        For malformed inputs, naming the field; when a POI is farther than
        ``r`` (plus tolerance) from its location.
    InfeasibleError
        In the leg model when the input tour cannot be routed (from
        :func:`~tourplan.energy.leg.route_legs`).
    """
    deadline = Deadline.of(time_limit)
    with Stopwatch() as sw:
        X, assign, order = _validate(inst, locations, assignment, order, model, max_iter, tol)
        scale = coordinate_scale(inst.pois, X, inst.stations, inst.start[None, :])
        _check_cover(inst, X, assign, scale)
        pb = _Problem(inst, model, tour, seed, deadline)
        inst = pb.inst
        if pb.routed:
            input_cost, energy = pb.evaluate(X, order)
            if not np.isfinite(input_cost):
                route_legs(inst, pb.points(X), order)  # raises the InfeasibleError that says why
        else:
            input_cost, energy = pb.evaluate(X, order)
        X0, assign0, order0, energy0 = X, assign, order, energy
        pulled, unservable, stopped = 0, [], False
        if pb.reach:
            X, pulled, unservable, stopped = _pull(inst, X, assign, deadline)
        moved_to_serve = not np.array_equal(X, X0)
        cost, energy = pb.evaluate(X, order)
        iterations = dropped = 0
        for _ in range(max_iter):
            if stopped or deadline.expired():
                stopped = True
                break
            X, order, cost, energy, its, cut = _alternate(pb, X, assign, order, cost, energy,
                                                          max_iter, tol)
            iterations += its
            if cut:
                stopped = True
                break
            if not drop:
                break
            X, assign, order, gone = _drop(pb, X, assign, order)
            if not gone:
                break
            dropped += gone
            cost, energy = pb.evaluate(X, order)
        if not moved_to_serve and not cost < input_cost:
            # nothing gained (the shrunk radius can cost a hair): the input is returned as is
            X, assign, order, energy, cost, dropped = X0, assign0, order0, energy0, input_cost, 0
        if pb.reach and not stopped:
            dist, _ = serviceability(inst, X)
            half = inst.usable_budget / 2
            unservable = [{"index": int(i), "x": float(X[i, 0]), "y": float(X[i, 1]),
                           "round_trip": float(2 * dist[i]),
                           "excess": float(2 * dist[i] - inst.usable_budget)}
                          for i in np.flatnonzero(dist > half)]
    status = (Status.INFEASIBLE if unservable else
              Status.TIME_LIMIT if stopped else Status.FEASIBLE)
    return Relocation(locations=X, assignment=assign, order=order, cost=float(cost),
                      status=status, runtime=sw.elapsed, method="socp", model=pb.name,
                      input_cost=float(input_cost), energy=energy, unservable=tuple(unservable),
                      pulled=pulled, dropped=dropped, iterations=iterations)


def _rhs(inst, X, assign):
    """Per-POI radius for the SOCP: shrunk, but never below the current distance."""
    d = np.hypot(*(X[assign] - inst.pois).T)
    return np.maximum(inst.radii * (1 - RADIUS_SHRINK), d)


def _alternate(pb, X, assign, order, cost, energy, max_iter, tol):
    """Placements and reorders while they gain; the last item is True when the deadline
    stopped them (the state returned is the best so far)."""
    inst = pb.inst
    its = 0
    for _ in range(max_iter):
        if pb.deadline.expired():
            return X, order, cost, energy, its, True
        segs = _segments(inst, order, energy)
        cap = None
        if pb.routed:
            # the route's points are the current positions: they stay feasible
            cur = np.hypot(*(segs[2] - segs[3]).T)
            cap = np.maximum(inst.budget * (1 - _CAP_SHRINK), cur)
        anchors = None
        if pb.reach:
            dist, a = serviceability(inst, X)
            half_c = inst.usable_budget / 2 * (1 - _CAP_SHRINK)
            anchors = (_anchors(inst)[a], np.maximum(half_c, dist))
        X_new = _place(inst, X, assign, segs, cap, anchors, pb.deadline)
        its += 1
        if X_new is None:
            if pb.deadline.limited and pb.deadline.remaining() <= 0:
                return X, order, cost, energy, its, True
            break
        new_order = pb.reorder(X_new, order)
        c_new, e_new = pb.evaluate(X_new, new_order)
        if new_order is not order:
            c_same, e_same = pb.evaluate(X_new, order)
            if c_same <= c_new:
                new_order, c_new, e_new = order, c_same, e_same
        if not c_new < cost:
            break
        gain = (cost - c_new) / cost if cost > 0 else 0.0
        X, order, cost, energy = X_new, new_order, c_new, e_new
        if gain <= tol:
            break
    return X, order, cost, energy, its, False


def _drop(pb, X, assign, order):
    """Remove locations whose POIs other locations serve; return the compacted state."""
    inst = pb.inst
    m = len(X)
    D = distance_matrix(inst.pois, X)  # n x m
    covers = D <= inst.radii[:, None]  # strictly r: a reassigned POI never needs the tolerance
    kept = np.ones(m, dtype=bool)
    assign = assign.copy()
    counts = np.bincount(assign, minlength=m)
    # the tour as a doubly linked list over 0..m (0 the start), for the leg-model check
    succ = np.empty(m + 1, dtype=np.intp)
    pred = np.empty(m + 1, dtype=np.intp)
    succ[order[:-1]] = order[1:]
    pred[order[1:]] = order[:-1]
    Dleg = pb.metric(X) if pb.routed else None
    gone = 0
    for i in np.lexsort((np.arange(m), counts)):
        mine = np.flatnonzero(assign == i)
        others = covers[mine] & kept & (np.arange(m) != i)
        if len(mine) and not others.any(axis=1).all():
            continue
        u, w = pred[i + 1], succ[i + 1]
        if Dleg is not None and not Dleg[u, w] <= Dleg[u, i + 1] + Dleg[i + 1, w]:
            continue  # in the leg model the shortcut may need a longer detour, or none exists
        if m - gone <= 1:
            break
        kept[i] = False
        gone += 1
        succ[u], pred[w] = w, u
        if len(mine):
            near = np.where(others, D[mine], np.inf)
            assign[mine] = np.argmin(near, axis=1)
    if not gone:
        return X, assign, order, 0
    index = np.cumsum(kept) - 1
    new_order = [0]
    v = succ[0]
    while v != 0:
        new_order.append(int(index[v - 1]) + 1)
        v = succ[v]
    new_order.append(0)
    return X[kept], index[assign], np.array(new_order, dtype=np.intp), gone
