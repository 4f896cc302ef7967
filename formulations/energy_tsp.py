r"""The exact energy-constrained TSP over given service locations, in both energy models.

:func:`solve` finds the shortest closed route from the start ``s`` through
every service location and back, with the charging stations it needs, and
proves it optimal (or proves that none exists) unless the time limit stops it.

``model="leg"`` (the paper's)
    A leg between consecutive locations ``u, v`` is a shortest path in the
    graph on ``{u, v}`` and the stations with edges ``<= B``
    (:func:`tourplan.energy.leg.leg_matrix`).  Every leg is independent of the
    others, so the optimum is the exact TSP (:func:`formulations.tsp.solve`)
    on the matrix ``L`` of leg lengths.  Legs that cannot be routed are
    infinite; they get the finite cost ``M`` instead, with ``M`` above the
    cost of a known route (the warm start) or, without one, above the sum of
    the ``m + 1`` largest finite entries (which bounds every Hamiltonian cycle
    of finite legs).  So an optimum that uses a penalised leg proves that no
    route exists; when the finite legs form a disconnected graph, or a point
    has fewer than two finite legs, infeasibility is proven at once.

``model="battery"`` (state of charge)
    The battery leaves ``s`` full, drains by the distance flown, is refilled
    at a station (and at ``s`` mid-route when ``inst.depot_charges``), and
    must keep ``inst.reserve * B``: every stretch between two charges is at
    most ``Q = inst.usable_budget``.  Stations may be used any number of
    times.

    *Multigraph.*  Between two tour points the arcs are the direct flight
    and the non-dominated station paths (Andelmin and Bartolini): a path
    through charging points ``a, ..., b`` is characterised by the energy it
    needs on departure, ``d(u, a)``, its length ``d(u, a) + SP(a, b) + d(b,
    v)`` with ``SP`` the shortest path in the graph of charging points with
    hops ``<= Q``, and the energy spent on arrival, ``d(b, v)``.  Any feasible
    route's stretch from ``u`` to ``v`` can be replaced by the shortest path
    between its own first and last charging points (every intermediate stop
    refills the battery, so only the endpoints' energies matter) and then by
    a Pareto-minimal ``(a, b)`` pair (arriving with more charge never makes
    the rest of the route infeasible), never longer.  Hence some optimal
    route uses only these arcs.

    *MILP.*  ``x_a`` binary, ``g_a >= 0`` the energy spent since the last
    charge when leaving the tail of arc ``a`` (zero unless ``x_a = 1``):

    .. math::

        \min \sum_a \ell_a x_a \quad\text{s.t.}\quad
        x(\delta^+(v)) = x(\delta^-(v)) = 1 \;\; \forall v, \qquad
        g_a = 0 \;\; (a \in \delta^+(s)),

        \rho_u x_a \le g_a \le c_a x_a, \qquad
        c_a = Q - \ell_a - \rho_v \;(\text{direct}),\;\;
        c_a = Q - \mathrm{dep}_a \;(\text{station}),

        \sum_{a \in \delta^+(v)} g_a = \sum_{a \in \delta^-(v)\,\text{direct}} (g_a + \ell_a x_a)
        + \sum_{a \in \delta^-(v)\,\text{station}} \mathrm{arr}_a x_a \quad \forall v \ne s,

        \sum_a (\ell_a - Q\,\mathrm{stops}_a) x_a \le Q, \qquad
        x(\delta^-(S)) \ge 1 \;\; \forall S \subseteq V \setminus \{s\}, S \ne \emptyset,

    where ``rho_v`` is the distance from ``v`` to its nearest charging point
    or ``s`` (energy at least that much has been spent on arrival at ``v``,
    and at least that much is still needed after it).  Exactness: for a
    feasible route on the multigraph, set ``g`` to its true departure
    energies; every row holds (the bounds by ``rho``, the caps because no
    stretch exceeds ``Q``, conservation because a location does not charge,
    the aggregate cut because each of the ``1 + stops`` stretches is ``<=
    Q``, connectivity because the route is one cycle through ``s``).
    Conversely an integer solution is one cycle through ``s`` by the
    degree and connectivity rows, and ``g`` along it is the energy spent
    since the last charge, within ``Q`` on every stretch by the caps.  So
    integer solutions are exactly the feasible routes of the multigraph.
    Arcs that no feasible route can fly (``rho_u + l + rho_v > Q`` and the
    like) are dropped before the model is built.  Compatibility rows
    (:func:`formulations._energy_arcs.tighten` gives each arc ``arr_lo``,
    the least energy spent on arrival over it, and ``dep_need``, the least
    it needs on departure): at a location an arc ``a`` in may be followed
    only by an arc ``b`` out with ``arr_lo(a) + dep_need(b) <= Q``, so
    ``x_a <= x(compatible b)`` and the same backwards.  They hold on every
    route (its true energies are at least these bounds) and keep the LP from
    pouring the charge a route arrives with into the station arcs.

    *Flights first.*  When the flights between consecutive charges are few
    (at most ``_MAX_FLIGHTS``, up to 62 locations; at budgets near the least
    one they hold a few locations each), the optimum is searched as a set
    partitioning over them (:mod:`formulations._energy_flights`): each
    location in one flight, flights and hops between charging points forming
    a connected Eulerian multigraph through ``s``, connectivity cut lazily in
    one SCIP search from the warm start; the order found is charged again on
    the multigraph.  Its LP bound is far tighter than the arc model's.  When
    the flights are too many, the label setting and the MILP below.

    *Stations left out.*  Before the flights and the multigraph are built, the
    stations on no optimal route are dropped: a route stopping at station ``c``
    is at least the leg bound plus the cheapest insertion of ``c`` between two
    tour points in the relaxed legs
    (:func:`formulations._energy_arcs.station_bounds`), so a station whose bound
    exceeds a known route (the fixed-order charging of the warm start, then of
    the warm-start heuristics' route) is on none.  Up to ``_DP_FIRST`` tour
    points among more stations than locations the label setting runs before
    the flights: its states do not grow with the stations, the flights' hops
    grow with their square.

    *Label setting.*  Up to :data:`formulations._energy_dp.DP_MAX_POINTS`
    tour points the optimum is searched by a dynamic programme over (set of
    locations visited, last location) with Pareto labels (length, energy
    spent since the last charge) over the same multigraph, pruned by the
    warm start's length against a Held-Karp path bound on the rest
    (:mod:`formulations._energy_dp`); when it finishes the result is proven.
    The MILP's LP relaxation (below, without the symmetry row, which would
    cut off one direction of the routes the DP builds) is solved first: its
    bound and the reduced costs of its arcs prune the DP's labels too (a
    route through arcs ``P`` is at least the LP bound plus their positive
    reduced costs), and beam searches of the DP (a few widths, each order
    polished by the descent below) improve the warm start.  The leg-model
    TSP below is then not solved (the 1-tree bound on its legs instead).
    Up to ``_DP_FULL`` points the DP has the whole limit, beyond a share of
    the time left (``_DP_SHARE``); when it has not finished
    (time, or a layer beyond ``_DP_LABELS`` labels) the symmetry row is
    added and the MILP goes on with the time left, the DP's bound kept.

    *Search.*  A warm start from a fixed-order charging DP (label setting on
    (energy spent, length), exact for a fixed order) over the leg-model
    optimum's order, the caller's order and their local-search neighbours,
    then battery-search (:mod:`tourplan.energy.battery_search`) from the best;
    connectivity cuts separated by maximum flow on the LP relaxation in
    rounds, then from the MIP's subtour incumbents (the solve stops at the
    first one, adds the cycles of every subtour incumbent seen, and starts
    again) until the optimum is one cycle.  One more row keeps one
    direction of each route (the first location's index below the last's):
    reversing a route keeps it feasible and as long, since the multigraph
    is mirror-symmetric, so some optimum satisfies it.  The bound reported
    is the larger of HiGHS's dual bound and the leg-model optimum with hops
    ``<= Q`` over the same charging points (every battery route is such a
    leg route, so that optimum is a lower bound).  The warm start also
    tries cheapest insertion (fixed-order DP as the evaluator) when no
    candidate order can be charged.

Time limits return the best route and bound found (TIME_LIMIT, or
NO_SOLUTION with ``route=None``); proven infeasibility is ``Status.INFEASIBLE``
with ``route=None``.  Neither raises.  One :class:`~tourplan.deadline.Deadline`
covers the whole call: building the multigraph checks it once per tour point,
the MILP's construction, every LP and MIP round and every move of the warm
start's search check it too.  The leg bound is computed before the
multigraph (with a fifth of the limit), so that it holds whatever comes next.
When the deadline passes before the multigraph is complete the route is the
fixed-order charging DP of :mod:`tourplan.energy.battery` over the candidate
orders (cheap, milliseconds) with the leg bound, status TIME_LIMIT;
NO_SOLUTION when none of them can be charged (INFEASIBLE when
:func:`tourplan.energy.budget.diagnose` finds a location no flight can serve).

References
----------
A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware Tour
Planning for a Mobile Robot", Algorithm 3 (the leg model).
C. Andelmin, E. Bartolini, "An exact algorithm for the green vehicle routing
problem", Transportation Science 51(4), 2017.
K. Sundar, S. Rathinam, "Algorithms for routing an unmanned aerial vehicle in
the presence of refueling depots", IEEE T-ASE 11(1), 2014.
B. Gavish, S. C. Graves, "The travelling salesman problem and related
problems", MIT Working Paper OR-078-78, 1978 (arc-based flow variables).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from tourplan.checks import is_closed_order
from tourplan.deadline import Deadline, DeadlineExpired
from tourplan.energy.battery import BatteryContext, battery_plan
from tourplan.energy.battery_search import battery_search
from tourplan.energy.budget import diagnose
from tourplan.energy.leg import leg_matrix
from tourplan.errors import InfeasibleError
from tourplan.geometry import as_points
from tourplan.models import BATTERY, LEG, MODELS, EnergyModel
from tourplan.results import EnergyResult, Status, Stopwatch
from tourplan.route import Kind, Route
from tourplan.zones import expand_route

from . import tsp
from ._energy_arcs import build_arcs, charge_order, route_of, station_bounds, tighten
from ._energy_battery import BatteryMILP, scip_search
from ._energy_dp import DP_MAX_POINTS, penalties, solve_dp
from ._energy_flights import MAX_LOCATIONS, FlightMILP, enumerate_flights
from ._energy_flights import scip_search as flight_search

__all__ = ["solve", "exact_leg", "exact_battery", "MODELS"]

_OPT_TOL = 1e-7  # relative gap under which a solution counts as proven optimal
_INTERRUPT = True  # stop a MIP solve at its first subtour incumbent
_SYMMETRY = True  # fly each route in one direction only
_SCIP = False  # branch and cut on SCIP (lazy connectivity cuts), else HiGHS rounds
_FLIGHTS = True  # set partitioning over flights (SCIP) when they are few, before the DP
_MAX_FLIGHTS = 50_000  # beyond this many flights the DP / MILP path instead
_FLIGHT_SEARCH_SECONDS_PER_POINT2 = 0.001  # warm-start search time on the flights' path
_DP = True  # label setting over (visited set, last point) up to DP_MAX_POINTS, then the MILP
_DP_FIRST = 13  # up to this many tour points, among more stations, the DP before the flights
_DP_FULL = 31  # up to this many tour points the DP has the whole limit
_DP_SHARE = 0.25  # beyond, its share of the time left (the MILP goes on with its bound)
_DP_LABELS = 150_000  # a DP layer beyond this many labels hands over to the MILP
_BEAMS = (200, 2000)  # beam widths of the label setting's heuristic runs
_SEARCH_SECONDS_PER_POINT2 = 0.004  # warm-start search time: this times (m + 1)^2 seconds
_KICKS_PER_POINT = 10  # iterated local search kicks of the warm start, per tour point
_STATIONS = True  # leave out the stations whose route bound exceeds a known route
_STATION_SLACK = 1e-9  # relative margin of that test


def _check_order(order, p: int, name: str = "warm_start") -> np.ndarray | None:
    if order is None:
        return None
    o = np.asarray(order, dtype=np.intp).ravel()
    if not is_closed_order(o, p):
        raise ValueError(f"{name} must be a closed order over 0..{p - 1} starting and ending "
                         f"at 0, got {np.asarray(order).tolist()!r}")
    return o


def _proven(cost, bound) -> bool:
    """``bound`` proves ``cost`` optimal (within the relative :data:`_OPT_TOL`)."""
    return bound is not None and cost - bound <= _OPT_TOL * max(1.0, abs(cost))


def _status(cost, bound) -> Status:
    if cost is None:
        return Status.NO_SOLUTION
    return Status.OPTIMAL if _proven(cost, bound) else Status.TIME_LIMIT


def _hamiltonian_impossible(finite: np.ndarray) -> bool:
    """True when the graph of finite legs surely has no Hamiltonian cycle."""
    p = len(finite)
    if p <= 1:
        return False
    off = finite & ~np.eye(p, dtype=bool)
    if p == 2:
        return not off[0, 1]
    if (off.sum(axis=1) < 2).any():
        return True
    ncomp, _ = connected_components(csr_matrix(off), directed=False)
    return ncomp > 1


def _empty(model: str, runtime: float = 0.0) -> EnergyResult:
    return EnergyResult(cost=None, bound=None, status=Status.INFEASIBLE, route=None,
                        legs=np.empty(0), model=model, order=None, runtime=runtime,
                        method=MODELS[model].exact)


# ---------------------------------------------------------------------------
# leg model


def _leg_route(inst, points, L, order) -> tuple[Route, np.ndarray]:
    wps = [(Kind.START, 0, *points[0])]
    legs = []
    for u, v in zip(order[:-1].tolist(), order[1:].tolist(), strict=True):
        for c in L.stations(u, v):
            wps.append((Kind.STATION, c, *inst.stations[c]))
        wps.append((Kind.START, 0, *points[0]) if v == 0 else (Kind.SERVICE, v - 1, *points[v]))
        legs.append(L.dist[u, v])
    return Route.from_waypoints(wps), np.array(legs, dtype=float)


def _solve_leg(inst, points, deadline, warm, seed, verbose, L=None):
    """``(L, order, cost, bound, status)``: the exact TSP on the leg matrix ``L``."""
    p = len(points)
    if L is None:
        L = leg_matrix(inst, points)
    finite = np.isfinite(L.dist)
    if _hamiltonian_impossible(finite):
        return L, None, None, None, Status.INFEASIBLE
    if p <= 3:
        order = np.array([*range(p), 0], dtype=np.intp)
        cost = float(L.dist[order[:-1], order[1:]].sum())
        if not np.isfinite(cost):
            return L, None, None, None, Status.INFEASIBLE
        return L, order, cost, cost, Status.OPTIMAL
    if warm is not None and np.isfinite(L.dist[warm[:-1], warm[1:]]).all():
        # any route through a penalised leg is longer than this one
        M = float(L.dist[warm[:-1], warm[1:]].sum()) + 1.0
        proves_infeasible = False
    else:
        vals = np.sort(L.dist[finite & ~np.eye(p, dtype=bool)])
        M = float(vals[-p:].sum()) + 1.0
        proves_infeasible = True
        warm = None
    D = np.where(finite, L.dist, M)
    np.fill_diagonal(D, 0.0)
    res = tsp.solve(D, metric="precomputed", time_limit=deadline, seed=seed,
                    initial=None if warm is None else warm, verbose=verbose)
    order = np.asarray(res.order, dtype=np.intp)
    bound = None if res.bound is None else float(res.bound)
    if not np.isfinite(L.dist[order[:-1], order[1:]]).all():
        if proves_infeasible and res.status is Status.OPTIMAL:
            return L, None, None, None, Status.INFEASIBLE
        # no finite route known yet; the penalised problem's bound still holds
        return L, None, None, bound, Status.NO_SOLUTION
    cost = float(L.dist[order[:-1], order[1:]].sum())
    return L, order, cost, bound, _status(cost, bound)


# ---------------------------------------------------------------------------
# battery model


def _departure_energies(arcs, chosen) -> np.ndarray:
    e = 0.0
    out = []
    for a in chosen:
        out.append(e)
        e = arcs.arr[a] if arcs.station[a] else e + arcs.length[a]
    return np.array(out)


def _neighbours(order: np.ndarray):
    """2-opt reversals and single-point moves of a closed order (first fixed at 0)."""
    inner = order[1:-1].tolist()
    m = len(inner)
    for i in range(m - 1):
        for j in range(i + 1, m):
            new = inner[:i] + inner[i:j + 1][::-1] + inner[j + 1:]
            yield [0, *new, 0]
    for i in range(m):
        rest = inner[:i] + inner[i + 1:]
        for j in range(m):
            if j != i:
                yield [0, *rest[:j], inner[i], *rest[j:], 0]


def _local_search(arcs, order, cost, chosen, deadline):
    """First-improvement descent with the fixed-order DP as the evaluator."""
    improved = True
    while improved and not deadline.expired():
        improved = False
        for cand in _neighbours(np.asarray(order)):
            if deadline.expired():
                break
            got = charge_order(arcs, cand)
            if got is not None and got[0] < cost - 1e-9 * max(1.0, cost):
                order, (cost, chosen) = np.array(cand, dtype=np.intp), got
                improved = True
                break
    return order, cost, chosen


def _nearest_neighbour(D: np.ndarray) -> np.ndarray:
    """Nearest-neighbour order from 0 on ``D`` (inf entries last)."""
    p = len(D)
    left = set(range(1, p))
    order = [0]
    while left:
        u = order[-1]
        v = min(left, key=lambda w: D[u, w])
        order.append(v)
        left.remove(v)
    return np.array([*order, 0], dtype=np.intp)


def _cheapest_insertion(arcs, p: int, D: np.ndarray, deadline: Deadline):
    """Insert the locations one by one where the fixed-order DP grows the route least.

    Dropping a location from a battery-feasible route keeps it feasible (the
    shortcut is no longer), so every partial route on the way to a feasible
    full one can be feasible; locations are taken farthest from ``s`` first.
    Returns ``(order, cost, arcs chosen)`` or None.
    """
    order = [0, 0]
    for v in np.argsort(-D[0, 1:]).tolist():
        v += 1
        best = None
        for pos in range(1, len(order)):
            if deadline.expired():
                return None
            cand = order[:pos] + [v] + order[pos:]
            got = charge_order(arcs, cand)
            if got is not None and (best is None or got[0] < best[1]):
                best = (cand, got[0], got[1])
        if best is None:
            return None
        order = best[0]
    return np.array(order, dtype=np.intp), best[1], best[2]


def _perturb(order: np.ndarray, rng) -> np.ndarray:
    """A double bridge of the inner sequence (a random reversal when it is short)."""
    inner = order[1:-1]
    m = len(inner)
    if m >= 8:
        i, j, k = np.sort(rng.choice(np.arange(1, m), size=3, replace=False))
        new = np.concatenate([inner[:i], inner[j:k], inner[i:j], inner[k:]])
    else:
        i, j = np.sort(rng.choice(m, size=2, replace=False))
        new = np.concatenate([inner[:i], inner[i:j + 1][::-1], inner[j + 1:]])
    return np.concatenate([[0], new, [0]]).astype(np.intp)


def _iterated_search(arcs, order, cost, chosen, deadline, kicks, seed):
    """Iterated local search: descend, kick (double bridge), descend, keep the better."""
    rng = np.random.default_rng(seed)
    best = _local_search(arcs, order, cost, chosen, deadline)
    cur = best
    for _ in range(kicks if len(order) > 3 else 0):
        if deadline.expired():
            break
        cand = _perturb(cur[0], rng)
        got = charge_order(arcs, cand)
        if got is None:
            continue
        res = _local_search(arcs, cand, got[0], got[1], deadline)
        if res[1] < cur[1] - 1e-9 * max(1.0, cur[1]):
            cur = res
            if cur[1] < best[1]:
                best = cur
    return best


def _battery_search_start(inst, points, arcs, best, deadline: Deadline, seed):
    """``best`` or a shorter ``(cost, order, arcs)`` from battery-search's kicks (a few seeds).

    :func:`tourplan.energy.battery_search.battery_search` prices its moves with
    the exact fixed-order charging DP, so its orders are recharged on the
    multigraph here (the same optimum for a fixed order).
    """
    rng = np.random.default_rng(seed)
    while not deadline.expired():
        try:
            res = battery_search(inst, points, best[1], seed=int(rng.integers(2**31)),
                                 time_limit=deadline, max_rounds=_KICKS_PER_POINT * len(points))
        except InfeasibleError:
            break
        got = charge_order(arcs, res.order)
        if got is None or got[0] >= best[0] - 1e-9 * max(1.0, best[0]):
            break
        best = (got[0], np.asarray(res.order, dtype=np.intp), got[1])
    return best


def _beam_start(arcs, p: int, best, deadline: Deadline, reduced, log):
    """``best`` or a shorter ``(cost, order, arcs)`` from beam searches of the label setting.

    Widths ``_BEAMS`` in turn (each pruned by the best so far), the order of each route
    found polished by the descent of :func:`_local_search`.
    """
    for width in _BEAMS:
        if deadline.expired():
            break
        got = solve_dp(arcs, p, best[0], deadline, beam=width, reduced=reduced)
        if got.chosen is None:
            continue
        order = np.array([0, *arcs.head[got.chosen].tolist()], dtype=np.intp)
        order, cost, chosen = _local_search(arcs, order, got.cost,
                                            [int(a) for a in got.chosen], deadline)
        log(f"beam {width}: {got.cost:.6g}, polished {cost:.6g}")
        if cost < best[0]:
            best = (cost, order, chosen)
    return best


def _part(deadline: Deadline, share: float, cap: float | None = None) -> Deadline:
    """A child of ``deadline`` with ``share`` of its limit (at most ``cap`` seconds)."""
    if not deadline.limited:
        return deadline if cap is None else deadline.child(cap)
    seconds = share * deadline.time_limit if cap is None else min(share * deadline.time_limit,
                                                                   cap)
    return deadline.child(max(seconds, 1e-3))


def _fixed_order_fallback(inst, points, candidates):
    """The shortest fixed-order charging plan (:mod:`tourplan.energy.battery`'s DP) over the
    candidate orders: ``(order, (route, legs))`` or None when none can be charged."""
    ctx = BatteryContext(inst, points)
    best = None
    for cand in candidates:
        if cand is None:
            continue
        cand = np.asarray(cand, dtype=np.intp)
        total, _, _, failed = ctx.solve(cand)
        if failed < 0 and (best is None or total < best[0]):
            best = (total, cand)
    if best is None:
        return None
    plan = battery_plan(ctx, best[1])
    return best[1], (plan.route, np.asarray(plan.legs, dtype=float))


def _relaxed_legs(inst, points):
    """``(relaxed instance, leg matrix)``: the leg model with hops ``<= Q`` over the battery
    model's charging points, which relaxes it (every battery route is such a leg route)."""
    Q = inst.usable_budget
    cxy = inst.stations if not inst.depot_charges else np.vstack([inst.stations, inst.start])
    relaxed = inst.replace(budget=Q, reserve=0.0, stations=cxy)
    return relaxed, leg_matrix(relaxed, points)


def _one_tree(dist: np.ndarray, nn: np.ndarray) -> float:
    """A lower bound on every Hamiltonian cycle of ``dist`` (``p >= 2`` points): Held and
    Karp's 1-tree ascent (milliseconds) from the closed order ``nn``'s length, both legs for
    two points."""
    if len(dist) == 2:
        return float(dist[0, 1] + dist[1, 0])
    return float(penalties(dist, float(dist[nn[:-1], nn[1:]].sum()))[1])


def _useful_stations(inst, ctx, insertion, bound, candidates, log):
    """The stations some optimal route may stop at (indices; None: all of them).

    ``ctx`` is the :class:`~tourplan.energy.battery.BatteryContext` of the tour points
    (None when ``insertion`` is).

    ``bound + insertion`` is :func:`~formulations._energy_arcs.station_bounds`: a lower
    bound on every route through each station.  A station whose bound exceeds the
    shortest fixed-order charging of the ``candidates`` (closed orders, over all the
    stations) by more than ``_STATION_SLACK`` (relative: far above the round-off of the
    bound's sums, far below the optimality tolerance) is on no route that short, so on
    no optimal route.  Without a route only the stations no route reaches go.
    """
    if insertion is None or bound is None:
        return None
    upper = min((ctx.cost(np.asarray(c, dtype=np.intp)) for c in candidates if c is not None),
                default=np.inf)
    lb = bound + insertion
    keep = np.flatnonzero(np.isfinite(lb) & (lb <= upper + _STATION_SLACK * max(1.0, abs(upper))))
    log(f"{len(keep)} of {inst.k} stations on some route of length <= {upper:.6g}")
    return None if len(keep) == inst.k else keep


def _multigraph(inst, points, deadline, keep, log):
    """The tightened multigraph on the stations ``keep`` (None: all); DeadlineExpired."""
    arcs = build_arcs(inst, points, deadline=deadline, stations=keep)
    n_built = len(arcs)
    arcs = tighten(arcs, deadline=deadline)
    log(f"{len(arcs)} arcs ({int(arcs.station.sum())} through stations; "
        f"{n_built - len(arcs)} dropped by the energy bounds)")
    return arcs


def _flights(inst, points, deadline, keep, log):
    """The flights over the stations ``keep`` (None: all), or None (too many, or the
    deadline passed)."""
    try:
        flights = enumerate_flights(inst, points, deadline=deadline, max_flights=_MAX_FLIGHTS,
                                    stations=keep)
    except DeadlineExpired:
        flights = None
    log("no flight search" if flights is None else f"{len(flights)} flights")
    return flights


def _solve_battery(inst, points, deadline, warm, seed, verbose, log):
    """``(order, (route, legs) or None, bound, status)``: leg bound, warm start, then the MILP."""
    p = len(points)
    relaxed, Lq = _relaxed_legs(inst, points)
    if _hamiltonian_impossible(np.isfinite(Lq.dist)):
        return None, None, None, Status.INFEASIBLE
    nn = _nearest_neighbour(Lq.dist)  # a candidate order, and the 1-tree ascent's start
    # the leg bound first: it holds even when the arcs take too long
    lorder, lbound, lstatus = None, None, Status.NO_SOLUTION
    use_dp = _DP and p <= DP_MAX_POINTS
    try_flights = _FLIGHTS and p - 1 <= MAX_LOCATIONS
    if (use_dp or try_flights or p == 2) and not deadline.expired():
        lbound, lstatus = _one_tree(Lq.dist, nn), Status.TIME_LIMIT
    # the stations on no optimal route (their bounds above a known route) are left out
    insertion = None
    if _STATIONS and inst.k and not deadline.expired():
        try:
            insertion = station_bounds(inst, points, Lq.dist, 0.0, deadline=deadline)
        except DeadlineExpired:
            insertion = None
    ctx = None if insertion is None else BatteryContext(inst, points)
    keep = _useful_stations(inst, ctx, insertion, lbound, (warm, nn), log)
    if use_dp and p <= _DP_FIRST and (inst.k if keep is None else len(keep)) > p - 1:
        # few points among more stations: the label setting's states (at most 2^(p-1) (p-1))
        # do not grow with the stations, the flights' hops grow with their square
        try_flights = False
    # flights between charges (few at tight budgets): the set partitioning search below
    flights = _flights(inst, points, deadline, keep, log) if try_flights else None
    if not use_dp and flights is None and not deadline.expired():
        # the MILP's path: the relaxed legs' exact TSP (its share of the limit)
        _, lorder, _, tbound, lstatus = _solve_leg(relaxed, points, _part(deadline, 0.2), warm,
                                                   seed, False, L=Lq)
        if tbound is not None:
            lbound = tbound if lbound is None else max(lbound, tbound)
        keep = _useful_stations(inst, ctx, insertion, lbound, (lorder, warm, nn), log)
    leg_bound = lbound if lbound is not None else -np.inf
    log(f"leg bound {leg_bound:.6g} ({lstatus.value})")
    try:
        arcs = _multigraph(inst, points, deadline, keep, log)
    except DeadlineExpired:
        # no multigraph in time: the fixed-order DP of the candidate orders, the leg bound
        log("the time limit passed while building the arcs; fixed-order charging instead")
        got = _fixed_order_fallback(inst, points, (lorder, warm, nn))
        if got is None:
            # locations no flight can serve (a closed-form test) still prove infeasibility
            unservable = diagnose(inst, points[1:], BATTERY)
            return None, None, lbound, Status.INFEASIBLE if unservable else Status.NO_SOLUTION
        return got[0], got[1], lbound, Status.TIME_LIMIT
    # every point needs an arc in and out
    if (np.bincount(arcs.tail, minlength=p) == 0).any() or (
            np.bincount(arcs.head, minlength=p) == 0).any():
        return None, None, None, Status.INFEASIBLE

    def done(best, bound, status=None):
        if best is None:
            return None, None, (bound if np.isfinite(bound) else None), Status.NO_SOLUTION
        bound = float(bound) if np.isfinite(bound) else None
        return (best[1], route_of(arcs, best[1], best[2]), bound,
                status or _status(best[0], bound))

    best = None  # (cost, order, chosen)
    for cand in (lorder, warm, nn):
        if cand is None:
            continue
        got = charge_order(arcs, cand)
        if got is not None and (best is None or got[0] < best[0]):
            best = (got[0], np.asarray(cand, dtype=np.intp), got[1])
    if best is None:
        ins = _cheapest_insertion(arcs, p, Lq.dist, _part(deadline, 0.1))
        if ins is not None:
            best = (ins[1], ins[0], ins[2])
    if best is not None:
        per = _SEARCH_SECONDS_PER_POINT2 if flights is None else _FLIGHT_SEARCH_SECONDS_PER_POINT2
        order, cost, chosen = _iterated_search(
            arcs, best[1], best[0], best[2], _part(deadline, 0.1, per * p * p),
            kicks=_KICKS_PER_POINT * p, seed=seed)
        best = (cost, order, chosen)
        log(f"heuristic {cost:.6g}")
        best = _battery_search_start(inst, points, arcs, best,
                                     _part(deadline, 0.1, per * p * p), seed)
        log(f"battery-search {best[0]:.6g}")
        # a shorter route than the first candidates' leaves out more stations
        tighter = _useful_stations(inst, ctx, insertion, lbound, (best[1],), log)
        if tighter is not None and len(tighter) < (inst.k if keep is None else len(keep)):
            try:
                arcs2 = _multigraph(inst, points, deadline, tighter, log)
                flights2 = _flights(inst, points, deadline, tighter, log) if try_flights else None
            except DeadlineExpired:
                arcs2 = None
            got = None if arcs2 is None else charge_order(arcs2, best[1])
            # (the route charged over all the stations stops only at those kept: got is not
            # None; the flights are rebuilt unless the deadline stopped them)
            if got is not None and (flights2 is not None or flights is None):
                keep, arcs, flights = tighter, arcs2, flights2
                best = (got[0], best[1], got[1])
    if best is not None and _proven(best[0], leg_bound):
        return done(best, leg_bound, Status.OPTIMAL)
    if deadline.expired():
        return done(best, leg_bound)
    if flights is not None:
        return _solve_flights(arcs, flights, best, leg_bound, deadline, log, done)
    # the DP's LP bound must hold for both directions: the symmetry row comes after it
    try:
        milp = BatteryMILP(arcs, p, log=log, symmetry=_SYMMETRY and not use_dp,
                           deadline=deadline)
    except DeadlineExpired:
        return done(best, leg_bound)
    bound = leg_bound
    lp = milp.lp_rounds(deadline)
    if lp == np.inf:
        return None, None, None, Status.INFEASIBLE
    bound = max(bound, lp)
    if best is not None and _proven(best[0], bound):
        return done(best, bound, Status.OPTIMAL)
    if use_dp:
        reduced = milp.lp_reduced
        if best is not None:
            best = _beam_start(arcs, p, best, _part(deadline, 0.1), reduced, log)
        # beyond _DP_FULL points the DP gets a share of the time, the MILP the rest
        dp = solve_dp(arcs, p, np.inf if best is None else best[0],
                      deadline if p <= _DP_FULL or not deadline.limited
                      else deadline.child(max(_DP_SHARE * deadline.remaining(), 1e-3)),
                      opt_tol=_OPT_TOL, reduced=reduced, max_labels=_DP_LABELS, log=log)
        log(f"DP {dp.reason}: bound {dp.bound:.6g}, {dp.labels} labels")
        if dp.chosen is not None:
            order = np.array([0, *arcs.head[dp.chosen].tolist()], dtype=np.intp)
            best = (dp.cost, order, [int(a) for a in dp.chosen])
        bound = max(bound, dp.bound)
        if dp.finished:
            if best is None:
                return None, None, None, Status.INFEASIBLE
            return done(best, bound, Status.OPTIMAL)
        if deadline.expired():
            return done(best, bound)
        if _SYMMETRY:
            milp.add_symmetry()
    if milp.symmetric and best is not None and best[1][1] > best[1][-2]:
        back = best[1][::-1].copy()
        got = charge_order(arcs, back)
        if got is not None:
            best = (got[0], back, got[1])
    if deadline.remaining() < milp.first_lp_seconds:
        # the MIP solves the root LP from scratch first: it would end past the deadline
        # (HiGHS's presolve checks its limit seldom) without raising the bound
        log(f"{deadline.remaining():.3g} s left, less than one LP solve: no MIP")
        return done(best, bound)
    if _SCIP:
        kind, chosen, mbound = scip_search(
            milp, deadline, None if best is None else best[2],
            None if best is None else _departure_energies(arcs, best[2]), log)
        if kind == "infeasible":
            return (None, None, None, Status.INFEASIBLE) if best is None else done(best, bound)
        bound = max(bound, mbound)
        if chosen is not None:
            order = _order_of(arcs, chosen)
            got = charge_order(arcs, order)
            if got is not None and (best is None or got[0] < best[0]):
                best = (got[0], order, got[1])
        return done(best, bound)
    while True:
        if best is not None:
            milp.hint(best[2], _departure_energies(arcs, best[2]))
        kind, chosen, mbound, seen = milp.mip(deadline, interrupt=_INTERRUPT)
        if kind == "infeasible":
            if best is None:
                return None, None, None, Status.INFEASIBLE
            # the incumbent satisfies every row, so this is solver trouble: stop honestly
            break
        bound = max(bound, mbound)
        added = sum(milp.add_cut(c) for c in seen)
        one_cycle = False
        if chosen is not None:
            cycles = milp.cycles(chosen)
            one_cycle = len(cycles) == 1
            if one_cycle:
                order = _order_of(arcs, chosen)
                got = charge_order(arcs, order)
                if got is not None and (best is None or got[0] < best[0]):
                    best = (got[0], order, got[1])
            else:
                added += sum(milp.add_cut(c) for c in cycles if not c[0])
        log(f"MIP {kind}: bound {mbound:.6g}, {added} cut(s)")
        if kind == "optimal" and one_cycle:
            break
        if kind in ("optimal", "interrupted") and added and not deadline.expired():
            continue
        break
    return done(best, bound)


def _solve_flights(arcs, flights, best, bound, deadline, log, done):
    """The set partitioning over ``flights`` (:mod:`formulations._energy_flights`): its LP
    rounds, then SCIP from ``best``; the order found is charged again on ``arcs``."""
    fm = FlightMILP(flights, log=log)
    lp = fm.lp_rounds(deadline)
    if lp == np.inf:
        return None, None, None, Status.INFEASIBLE
    bound = max(bound, lp)
    if best is not None and _proven(best[0], bound):
        return done(best, bound, Status.OPTIMAL)
    start = None if best is None else fm.columns_of(arcs, best[2])
    kind, x, sbound = flight_search(fm, deadline, start, log)
    if kind == "infeasible":
        # with an incumbent (which satisfies every row) this would be solver trouble
        return (None, None, None, Status.INFEASIBLE) if best is None else done(best, bound)
    bound = max(bound, sbound)
    if x is not None:
        order = fm.order_of(x)
        got = None if order is None else charge_order(arcs, order)
        if got is not None and (best is None or got[0] < best[0]):
            best = (got[0], order, got[1])
    return done(best, bound)


def _order_of(arcs, chosen) -> np.ndarray:
    succ = {int(arcs.tail[a]): int(arcs.head[a]) for a in chosen}
    order = [0]
    while True:
        order.append(succ[order[-1]])
        if order[-1] == 0:
            return np.array(order, dtype=np.intp)


# ---------------------------------------------------------------------------
# public API


def solve(inst, locations, model: str | EnergyModel = "battery",
          time_limit: float | Deadline = 60, *,
          warm_start=None, seed=0, verbose: bool = False) -> EnergyResult:
    """Shortest energy-feasible route through ``locations``, proven optimal or infeasible.

    Parameters
    ----------
    inst
        The instance: start ``s``, stations, budget ``B`` (and ``reserve``,
        ``depot_charges`` in the battery model).
    locations
        ``(m, 2)`` service locations (the POIs are not looked at).
    model
        An energy model of :data:`tourplan.models.MODELS` or its name:
        ``"battery"`` (state of charge) or ``"leg"`` (the paper's per-leg
        model).  A model whose limit applies per segment is solved as the leg
        model, any other as the battery model (both with distance as energy).
    time_limit
        Seconds (finite, > 0) for the whole call, or a
        :class:`~tourplan.deadline.Deadline` shared with the caller.  When hit,
        the best route and bound found are returned (status TIME_LIMIT, or
        NO_SOLUTION with ``route=None``).  None, a string, NaN or a value
        ``<= 0`` is a ValueError (:func:`tourplan.checks.check_time_limit`).
    warm_start
        Optional closed order over ``0..m`` (0 the start, ``i`` the location
        ``i - 1``) to start from.
    seed
        Seed of the TSP solver's local search.
    verbose
        Print the phases.

    Returns
    -------
    EnergyResult
        ``order`` the closed order flown, ``route``, ``legs``, ``cost``,
        ``bound``, ``status`` (OPTIMAL, TIME_LIMIT, NO_SOLUTION or
        INFEASIBLE), ``model``, ``method`` ``"exact-leg"`` or ``"exact-battery"``.

    Raises
    ------
    ValueError
        For an unknown ``model``, a bad ``time_limit`` or ``warm_start``, bad locations.
    """
    model = MODELS.get(model)
    if time_limit is None:
        raise ValueError("time_limit must be a finite number of seconds > 0 or a Deadline, "
                         "got None (the exact solve always has a limit)")
    deadline = Deadline.of(time_limit)
    locations = as_points(locations, "locations")
    points = np.vstack([inst.start[None, :], locations])
    p = len(points)
    warm = _check_order(warm_start, p)

    with Stopwatch() as sw:
        def log(msg):
            if verbose:
                print(f"[energy_tsp {sw.now:7.2f}s] {msg}")

        if p == 1:
            route = Route.from_waypoints([(Kind.START, 0, *points[0]), (Kind.START, 0, *points[0])])
            res = EnergyResult(cost=0.0, bound=0.0, status=Status.OPTIMAL, route=route,
                               legs=np.zeros(1), model=model.name, order=np.zeros(2, np.intp))
        elif model.per_segment:
            # per-segment limit: an exact TSP on the per-leg shortest-path matrix
            L, order, cost, bound, status = _solve_leg(inst, points, deadline, warm, seed,
                                                       verbose)
            res = _result(model.name, order, bound, status,
                          None if order is None else _leg_route(inst, points, L, order), inst)
        else:
            # per-flight limit: the MILP on the charge-node multigraph
            order, built, bound, status = _solve_battery(inst, points, deadline, warm, seed,
                                                         verbose, log)
            res = _result(model.name, order, bound, status, built, inst)
    return dataclasses.replace(res, runtime=sw.elapsed, method=model.exact)


def _result(model, order, bound, status, built, inst=None) -> EnergyResult:
    if status is Status.INFEASIBLE:
        return _empty(model)
    if built is None:
        return EnergyResult(cost=None, bound=bound, status=Status.NO_SOLUTION, route=None,
                            legs=np.empty(0), model=model, order=None)
    route, legs = built
    route = expand_route(inst, route)  # around no-fly zones: the polylines flown
    # the cost is the route's own length, which is what the simulator measures
    cost = route.length
    status = _status(cost, bound)
    if status is Status.OPTIMAL:
        # the bound never exceeds the cost it proved (round-off of a re-summed route)
        bound = min(float(bound), cost)
    return EnergyResult(cost=cost, bound=bound, status=status, route=route, legs=legs,
                        model=model, order=order)


def exact_leg(inst, points, order, *, time_limit: float | Deadline = 60.0,
              seed=0) -> EnergyResult:
    """Energy method ``"exact-leg"``: the leg model's optimum, ``order`` as the warm start.

    ``points`` is ``(m + 1, 2)`` (row 0 the start), ``order`` a closed order
    over ``0..m``.  See :func:`solve`.
    """
    points = np.asarray(points, dtype=float)
    return solve(inst, points[1:], "leg", time_limit, warm_start=order, seed=seed)


def exact_battery(inst, points, order, *, time_limit: float | Deadline = 60.0,
                  seed=0) -> EnergyResult:
    """Energy method ``"exact-battery"``: the battery model's optimum, ``order`` as the warm start.

    ``points`` is ``(m + 1, 2)`` (row 0 the start), ``order`` a closed order
    over ``0..m``.  See :func:`solve`.
    """
    points = np.asarray(points, dtype=float)
    return solve(inst, points[1:], "battery", time_limit, warm_start=order, seed=seed)



# the model each energy method plans for (read by the stage contract and by tp.plan)
exact_leg.model = LEG.name
exact_battery.model = BATTERY.name
