"""The smallest battery budget with a plan, and which locations cannot be served.

:func:`min_budget` answers "how large must ``B`` be for these service
locations to have a plan at all, in the best visiting order?", exactly, in
either energy model; :func:`diagnose` lists the locations that cannot be
served on their own.  Both are what :class:`~tourplan.errors.InfeasibleError`
carries (``err.min_budget``, ``err.locations``).  The arguments are in the
docstrings and in ``docs/battery.md``.

Terms: ``U = (1 - reserve) * B`` is the distance one charge covers in the
battery model; the *charge nodes* are the stations, and ``s`` too when
``depot_charges``; a *flight* is a part of a route between two charges
(or from leaving ``s`` full, or up to the final arrival at ``s``).
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

from ..deadline import Deadline
from ..geometry import as_points, distance_matrix
from ..models import MODELS, EnergyModel
from .free_budget import (
    MinBudgetUnproven,
    Sorties,
    _bottleneck_from,
    free_sorties,
    round_up,
    sortie_locations,
)

__all__ = ["min_budget", "diagnose", "explain", "MinBudgetUnproven", "EXACT_LIMIT",
           "sortie_locations", "Sorties", "round_up", "budgets", "free_budget_note",
           "held_karp_cycle"]

EXACT_LIMIT = 16
"""Most locations a subset dynamic programme (Held-Karp, ``2^q q^2``) is run on."""



def _locations(inst, locations):
    if isinstance(locations, str) and locations == "fixed":
        locations = None
    if isinstance(locations, str):
        raise ValueError(f"min_budget locations: {locations!r}; valid: 'free', 'fixed', None "
                         "(the fastcover+ cover) or an (m, 2) array")
    if locations is None:
        from ..cover import cover, default_cover

        return np.asarray(cover(inst.pois, inst.radius, method=default_cover(inst.radius)).centres)
    return as_points(locations, "locations")


def _check_model(model) -> EnergyModel:
    """The model object for ``model`` (a name or a model of :data:`MODELS`).

    The arguments below read the model's properties, not its name: a model whose
    limit applies per straight segment (:attr:`EnergyModel.per_segment`, the leg
    model) is decided segment by segment; any other model flight by flight
    between charge nodes, with distance as energy (both built-in models).
    """
    return MODELS.get(model)


# ------------------------------------------------------------------ diagnose
def _large(inst, m: int) -> bool:
    """Whether :func:`diagnose` and :func:`explain` take the large-site path: no no-fly zones
    and more than :data:`~tourplan.energy.base.DENSE_STATIONS` locations or stations (then
    no ``m x k`` or ``m x m`` matrix: KD-trees for the nearest distances, and
    :func:`explain` leaves :func:`min_budget` out)."""
    from . import base

    return inst.zones is None and max(m, inst.k) > base.DENSE_STATIONS


def _sortie_lower(inst, model) -> tuple[float, int, float] | None:
    """A lower bound on the budget of any plan (any locations), from the POI farthest from
    every charge point: a flight serving POI ``p`` from a point ``x`` within ``r_p`` of it
    leaves a charge point and lands at one (a station, or ``s``), so it is at least
    ``2 (d(p) - r_p)`` long, ``d(p)`` the distance from ``p`` to the nearest of them.
    ``(budget, POI, d(p))``, or None for a per-segment model (the leg model)."""
    model = _check_model(model)
    if model.per_segment:
        return None
    dist = model.distance_instance(inst)
    nodes = np.vstack([dist.stations.reshape(-1, 2), dist.start[None, :]])
    d = _nearest(nodes, np.asarray(dist.pois, dtype=float), 1, False)[:, 0]
    need = 2 * np.maximum(d - dist.radii, 0.0)
    p = int(np.argmax(need))
    per_metre = float(model.energy(inst, np.ones(1))[0])
    return per_metre * float(need[p]) / (1.0 - inst.reserve), p, float(d[p])


def _dense_limit() -> int:
    from . import base

    return base.DENSE_STATIONS


def _nearest(X: np.ndarray, Y: np.ndarray, j: int, skip_self: bool) -> np.ndarray:
    """``(len(Y), j)``: the distances from each row of ``Y`` to its ``j`` nearest rows of ``X``
    (``inf`` where there are fewer), smallest first, computed as ``cdist`` computes them;
    ``skip_self``: ``X`` is ``Y`` and a row is not its own neighbour."""
    from scipy.spatial import cKDTree

    from .base import euclid

    q = min(j + 2 + (1 if skip_self else 0), len(X))  # a few more: rounding may reorder
    _, idx = cKDTree(X).query(Y, q)
    idx = idx.reshape(len(Y), q)
    d = euclid(X[idx], Y[:, None, :])
    if skip_self:
        d[idx == np.arange(len(Y))[:, None]] = np.inf
    d = np.sort(d, axis=1)[:, :j]
    return np.hstack([d, np.full((len(Y), j - d.shape[1]), np.inf)]) if d.shape[1] < j else d


def diagnose(inst, locations=None, model: str | EnergyModel = "battery") -> list[dict]:
    """The service locations that no plan can serve, whatever the order.

    Battery model: location ``v`` can only be served in a flight that starts
    at a charge point ``x`` (a station, or ``s`` left full) and ends at one
    ``y`` (a station, or ``s`` reached at the end), so it needs
    ``d(x, v) + d(v, y) <= U`` for some pair.  Flying ``s -> v -> s`` as one
    flight is possible only when ``v`` is the only location or
    ``depot_charges`` (``s`` is left full once and reached once).  Leg model:
    ``v`` needs some station, other location or ``s`` within ``B`` (two of
    them, or ``s`` within ``B`` when it is the only location).

    Passing this test is necessary, not sufficient: the charge points a
    location needs may be unreachable from ``s``; :func:`min_budget` is the
    exact test.

    Parameters
    ----------
    inst
        The instance.
    locations
        ``(m, 2)`` service locations; default the ``fastcover+`` cover's centres.
    model
        ``"battery"`` or ``"leg"``.

    Returns
    -------
    list of dict
        One per unservable location, by index: ``index``, ``x``, ``y``,
        ``round_trip`` (battery: the shortest charge point -> location ->
        charge point flight; leg: twice the distance to its second nearest
        neighbour, the shortest way in and out), ``excess`` (``round_trip``
        minus ``U`` or ``2 B``), ``nearest_station`` (distance, ``inf``
        without stations).
    """
    model = _check_model(model)
    inst = model.distance_instance(inst)  # B in metres of flight (the time model's is energy)
    L = _locations(inst, locations)
    m = len(L)
    if m == 0:
        return []
    s = inst.start
    dS = inst.travel_pairs(L, np.broadcast_to(s, L.shape))
    sparse = _large(inst, m)
    if not inst.k:
        dC = np.full(m, np.inf)
    elif sparse:
        dC = _nearest(inst.stations, L, 1, False)[:, 0]
    else:
        dC = inst.travel(L, inst.stations).min(axis=1)
    if not model.per_segment:
        # nearest charge point on each side; s both ways only when allowed
        both_s = inst.depot_charges or m == 1
        trip = np.minimum(2 * dC, dS + dC)
        if both_s:
            trip = np.minimum(trip, 2 * dS)
        limit = model.usable(inst)
        bad = trip > limit * (1 + 1e-11)
    else:
        B = inst.budget
        nbr = np.column_stack([dS, dC[:, None].repeat(2, axis=1)])  # a station serves in and out
        if m > 1 and sparse:
            nbr = np.column_stack([nbr, _nearest(L, L, 2, True)])  # the two nearest suffice
        elif m > 1:
            DL = inst.travel(L)
            np.fill_diagonal(DL, np.inf)
            nbr = np.column_stack([nbr, DL])
        if m == 1:
            second = np.minimum(dS, dC)  # s -> v -> s, or via stations
        else:
            second = np.sort(nbr, axis=1)[:, 1]
        trip = 2 * second
        limit = 2 * B
        bad = second > B * (1 + 1e-11)
    return [{"index": int(i), "x": float(L[i, 0]), "y": float(L[i, 1]),
             "round_trip": float(trip[i]), "excess": float(trip[i] - limit),
             "nearest_station": float(dC[i])} for i in np.flatnonzero(bad)]


# ------------------------------------------------- fixed and free budgets side by side
def budgets(inst, locations=None, model: str | EnergyModel = "battery", *,
            time_limit: float | Deadline | None = None) -> dict:
    """The smallest budget over ``locations`` (fixed) and over all plans (free), side by side.

    Returns
    -------
    dict
        ``fixed`` and ``free``: each ``{"value": B*, "lower": ..., "upper": ...,
        "proven": bool, "text": str}``, where ``text`` is the value rounded *up* to 6
        significant digits (planning at the printed figure never fails for rounding), or
        ``"unproven (lower <= B* <= upper)"``; ``value`` is None when unproven.

    Examples
    --------
    >>> import tourplan as tp
    >>> b = budgets(tp.Instance(pois=[[3, 3]], radius=1, budget=7), model="battery")
    >>> b["free"]["text"], b["fixed"]["text"]
    ('6.48529', '10')
    """
    deadline = Deadline.of(time_limit)
    out = {}
    for key, locs in (("fixed", locations), ("free", "free")):
        try:
            v = min_budget(inst, locs, model, time_limit=deadline)
            out[key] = {"value": v, "lower": v, "upper": v, "proven": True,
                        "text": f"{round_up(v):.6g}"}
        except MinBudgetUnproven as exc:
            out[key] = {"value": None, "lower": exc.lower, "upper": exc.upper, "proven": False,
                        "text": f"unproven ({exc.lower:.6g} <= B* <= {round_up(exc.upper):.6g}, "
                                f"{exc.reason})"}
    return out


def free_budget_note(inst, model: str | EnergyModel = "battery", *,
                     time_limit: float | Deadline | None = None) -> str:
    """What an :class:`InfeasibleError` for a budget adds: the smallest budget over all plans
    (any locations, rounded up) and that ``preset="paper"`` is the paper's pipeline.

    On a large site (more than :data:`~tourplan.energy.base.DENSE_STATIONS` POIs or
    stations, no no-fly zones) that budget is not computed (its proof is dense in the
    POIs) and the note says so."""
    if _large(inst, inst.n):
        lower = _sortie_lower(inst, model)
        floor = (f"; no plan exists below B = {lower[0]:.6g}: POI {lower[1]} is "
                 f"{lower[2]:.6g} from its nearest charge point"
                 if lower is not None and lower[0] > inst.budget else "")
        return (f"; the smallest budget over all plans is not computed for {inst.n} POIs and "
                f"{inst.k} stations (more than {_dense_limit()}: its proof is dense in the "
                f"POIs){floor} (preset='paper', --preset paper, is the paper's pipeline over "
                f"fixed cover locations)")
    try:
        v = min_budget(inst, "free", model, time_limit=time_limit)
        what = f"the smallest budget over all plans (any locations) is {round_up(v):.6g}"
    except MinBudgetUnproven as exc:
        if not np.isfinite(exc.upper):
            return (f"; the smallest budget over all plans (any locations) was not found "
                    f"({exc.reason}; preset='paper', --preset paper, is the paper's pipeline "
                    f"over fixed cover locations)")
        what = (f"the smallest budget over all plans (any locations) is between "
                f"{exc.lower:.6g} and {round_up(exc.upper):.6g}")
    return (f"; {what} (tp.min_budget(inst, locations='free'); preset='paper', "
            f"--preset paper, is the paper's pipeline over fixed cover locations)")


# ---------------------------------------------------------------- min_budget
def explain(inst, locations, model: str | EnergyModel = "battery", *,
            time_limit: float | Deadline | None = None) -> tuple[list[dict], float | None]:
    """Why no plan exists: :func:`diagnose`'s unservable locations and :func:`min_budget`
    (None where it cannot be proven, or not within ``time_limit``), as an
    :class:`InfeasibleError` carries them.

    On a large site (more than :data:`~tourplan.energy.base.DENSE_STATIONS` locations or
    stations, no no-fly zones) :func:`min_budget` is left out (None): its exact tests need
    the ``m x k``, ``k x k`` and ``m x m`` distances (27 GiB at 60,000 locations and
    17,500 stations); :func:`diagnose` runs on KD-trees.  ``tp.min_budget`` itself still
    runs when called."""
    L = _locations(inst, locations)
    bad = diagnose(inst, L, model)
    if _large(inst, len(L)):
        return bad, None
    try:
        need = min_budget(inst, L, model, time_limit=time_limit)
    except MinBudgetUnproven:
        need = None
    return bad, need


def min_budget(inst, locations=None, model: str | EnergyModel = "battery", *,
               time_limit: float | Deadline | None = None) -> float:
    """The smallest budget ``B*`` for which a plan over ``locations`` exists.

    With ``locations="free"`` the locations are free too: ``B*`` is the least
    budget at which *some* choice of service locations has a plan (summarised
    below under **Free locations**; the argument in full is in
    :mod:`tourplan.energy.free_budget` and docs/bounds.md, "The smallest budget
    over all plans").  The visiting order is free; the stations, ``s``, ``reserve`` and
    ``depot_charges`` are the instance's.  The result is exact (no bound):
    when a sub-problem is too large to solve exactly,
    :class:`MinBudgetUnproven` is raised with the bounds found.

    Parameters
    ----------
    inst
        The instance (its own ``budget`` is ignored).
    locations
        ``(m, 2)`` service locations; None or ``"fixed"`` (the default): the
        ``fastcover+`` cover's centres; ``"free"``: any locations (the smallest
        budget over all plans).
    model
        ``"battery"`` (state of charge) or ``"leg"`` (the paper's per-leg model).
    time_limit
        Seconds for the whole call, or a :class:`~tourplan.deadline.Deadline`
        shared with the caller (None: no limit).  It is checked at every step
        of the binary searches over thresholds and before every exact
        sub-problem (each component's first/last-flight DP, each Hamiltonian
        test); when it has passed, :class:`MinBudgetUnproven` is raised with
        ``reason="time limit"`` and the bounds known by then (``lower`` 0 and
        ``upper`` ``inf`` at worst).  A string, NaN or ``<= 0`` is a ValueError.

    Returns
    -------
    float
        ``B*``: a plan exists for every ``B >= B*`` and for no ``B < B*``
        (0 without locations).  ``inf`` when no budget helps (it never is:
        one flight through everything always exists).

    Raises
    ------
    MinBudgetUnproven
        In the cases listed under Notes, and when ``time_limit`` passes, with
        ``lower`` and ``upper``.

    Notes
    -----
    **Shortcutting.**  If a flight ``x -> v_1 ... v_j -> y`` is ``<= U`` then
    so is ``x -> v_i -> y`` for every ``i``, and ``d(x, y) <= U`` (triangle
    inequality).  So in any plan, consecutive charge points of the route are
    within ``U`` of each other: they lie in one component of the graph
    ``G_U`` on the charge nodes with edges ``<= U``.

    **Battery, depot_charges.**  ``s`` is a charge node.  A plan exists iff
    every location ``v`` has a charge node ``x`` in the component of ``s``
    with ``2 d(x, v) <= U``: necessity by shortcutting (the flight serving
    ``v`` gives ``x -> v -> y <= U`` with ``x, y`` in ``s``'s component, and
    the nearer of the two gives ``2 d <= U``); sufficiency by flying from
    ``s`` through ``G_U`` to each ``x``, out to ``v`` and back, then home.
    With ``beta(x)`` the bottleneck (minimax edge) distance from ``s`` to
    ``x`` over the charge nodes (read off a minimum spanning tree),
    ``U* = max_v min_x max(beta(x), 2 d(x, v))``.

    **Battery, s not a station.**  ``s`` is left full once and reached once.
    Either the whole tour is one flight (``U >= TSP(s + L)``), or the route
    charges at least once; then all its charge points lie in one component
    ``K`` of ``G_U`` (stations only), every location served by a middle
    flight needs ``2 d(v, K) <= U`` (as above), and the others, ``R_K``,
    are split between the first flight ``s -> S_1 -> K`` and the last
    ``K -> S_2 -> s``.  Both have the length ``f(S)`` of the shortest path
    from ``s`` through ``S`` to the nearest station of ``K`` (reversed for
    the last), and putting a location of ``L \\ R_K`` in them only
    lengthens them, so this case needs
    ``U >= need(K) = min over S_1 + S_2 = R_K of max(f(S_1), f(S_2))``
    (``f`` by a Held-Karp DP).  The structure (``G_U``'s components and
    ``R_K``) only changes at the thresholds ``t`` = station-station
    distances and ``2 d(v, c)``; on ``[t_j, t_{j+1})`` it is fixed, so the
    smallest feasible ``U`` there is ``max(t_j, min_K need(K))`` if that is
    below ``t_{j+1}``.  "Feasible below ``t_{j+1}``" is monotone in ``j``,
    so a binary search over the thresholds finds the first such interval.
    Components whose lower bound ``max(d(s, K), max_{r in R_K} d(s, r) +
    d(r, K))`` is already ``>= t_{j+1}`` are skipped unsolved.
    ``B* = U* / (1 - reserve)``.

    **Leg model.**  Every segment ``<= B`` and a leg may pass stations only,
    so ``u`` and ``v`` can be consecutive iff ``d(u, v) <= B`` or both are
    within ``B`` of stations of one component of the station graph ``G_B``.
    A plan exists iff this graph on ``s + L`` has a Hamiltonian cycle (for
    one location: ``s`` and it are adjacent).  ``B*`` is one of the
    point-point, point-station and station-station distances.  A binary
    search over them with the necessary test (connected, every degree
    ``>= 2``) gives ``B_lo``; a Hamiltonian cycle found there (a tour of the
    0/1 non-adjacency matrix of length 0) proves ``B* = B_lo``.  Otherwise,
    for at most ``EXACT_LIMIT`` locations, an exact Hamiltonian-cycle DP
    decides each threshold.  ``reserve`` does not apply to the leg model
    (its segments are compared with ``B``, as in the paper and ``simulate``).

    **Free locations** (:func:`tourplan.energy.free_budget.free_sorties`).
    Every plan serves each POI ``p`` from a point ``q`` of its disk on a
    flight ``x -> ... -> q -> ... -> y`` between charges, so ``g_p(x, y) = min
    over q in the disk of |xq| + |qy| <= U``; conversely each POI on its own
    sortie between stations the route reaches is a plan.  With depot charging
    ``U* = max_p min_{x, y} max(beta(x), beta(y), g_p(x, y))``.  Without, one
    flight through every disk (the close-enough TSP, certified for at most
    ``ONE_FLIGHT_LIMIT`` POIs), or a component ``K`` of ``G_U`` whose POIs
    without a middle sortie ``<= U`` split between a first flight ``s -> ...
    -> K`` and a last ``K -> ... -> s``, each an open close-enough path
    ``<= U`` (every split tried, each path certified, for at most
    ``FORCED_LIMIT`` such POIs).  Leg model: the bottleneck of the stations
    and the disks, ``s`` relaying nothing (exact).  Beyond those limits, or
    past the time limit, :class:`MinBudgetUnproven` gives the bounds.

    **When it raises.**  Battery without ``depot_charges``: when the
    one-flight case matters (its lower bound, the larger of ``2 max d(s, v)``
    and the minimum spanning tree of ``s + L``, is below the charging
    answer) with more than ``EXACT_LIMIT`` locations, or when a component's
    ``R_K`` that its lower bound cannot rule out has more than
    ``EXACT_LIMIT`` locations.  Leg model: when the necessary test's
    ``B_lo`` has no Hamiltonian cycle found and there are more than
    ``EXACT_LIMIT`` locations.  On the paper's setup none of these occurs
    in ``benchmarks/battery.py``.
    """
    model = _check_model(model)
    deadline = Deadline.of(time_limit)
    if isinstance(locations, str) and locations == "free":
        return _free(inst, model, deadline)
    L = _locations(inst, locations)
    if len(L) == 0:
        return 0.0
    if model.per_segment:
        return _leg_min_budget(inst, L, deadline)
    keep = 1.0 - inst.reserve
    # found in metres of flight; a model whose metre takes e energy (the time model) needs e x
    per_metre = float(model.energy(inst, np.ones(1))[0])
    if inst.depot_charges:
        return per_metre * _depot_charging(inst, L) / keep  # closed form: no loop to stop
    return per_metre * _battery_no_depot(inst, L, deadline) / keep


def _free(inst, model, deadline: Deadline) -> float:
    """``min_budget(locations="free")``: the sorties' value when proven, else the best of it
    and the fixed locations' ``B*`` when that meets the lower bound, else unproven."""
    res = free_sorties(inst, model, time_limit=deadline)
    if res.exact:
        return res.budget
    # any fixed set of locations is one choice: its B* bounds the free one from above
    try:
        fixed = min_budget(inst, None, model, time_limit=deadline)
    except MinBudgetUnproven as exc:
        fixed = exc.upper
    if fixed <= res.lower * (1 + 1e-12):
        return float(fixed)
    upper = min(float(fixed), res.budget)
    what = ("the time limit passed before B* was proven" if res.reason == "time limit" else
            f"{res.reason} may beat the per-POI sorties")
    raise MinBudgetUnproven(
        f"min_budget (free locations): {what} ({res.lower:.6g} <= B* <= {round_up(upper):.6g})",
        lower=res.lower, upper=upper, reason=res.reason)


class _Bounds:
    """What a search knows so far about ``B*`` (in its own units), for a timely stop."""

    def __init__(self, deadline: Deadline, scale: float = 1.0):
        self.deadline, self.scale = deadline, scale
        self.lower, self.upper = 0.0, np.inf

    def check(self) -> None:
        """Raise :class:`MinBudgetUnproven` (reason "time limit") once the deadline passed."""
        if self.deadline.expired():
            lo, hi = self.lower / self.scale, self.upper / self.scale
            raise MinBudgetUnproven(
                f"min_budget: the time limit passed before B* was proven "
                f"({lo:.6g} <= B* <= {hi:.6g})", lower=lo, upper=hi, reason="time limit")


def _depot_charging(inst, L) -> float:
    nodes = np.vstack([inst.stations, inst.start[None, :]])
    beta = _bottleneck_from(inst.travel(nodes), len(nodes) - 1)
    dLN = inst.travel(L, nodes)
    return float(np.max(np.min(np.maximum(beta[None, :], 2 * dLN), axis=1)))


@numba.njit(cache=True)
def _paths(ds, D, dend):
    """Held-Karp: ``f[S]`` = shortest path from s through exactly the set S to an end.

    ``ds[i]`` is s -> i, ``D`` the distances among the q points, ``dend[i]``
    the distance from i to the end (the nearest station of a component, or s).
    ``f[0]`` is ``inf``; callers put the empty flight's length there.
    """
    q = len(ds)
    full = 1 << q
    h = np.full((full, q), np.inf)
    for i in range(q):
        h[1 << i, i] = ds[i]
    for S in range(1, full):
        for w in range(q):
            hw = h[S, w]
            if hw == np.inf or not (S >> w) & 1:
                continue
            for x in range(q):
                if (S >> x) & 1:
                    continue
                val = hw + D[w, x]
                T = S | (1 << x)
                if val < h[T, x]:
                    h[T, x] = val
    f = np.full(full, np.inf)
    for S in range(1, full):
        for w in range(q):
            val = h[S, w] + dend[w]
            if val < f[S]:
                f[S] = val
    return f


def held_karp_cycle(W: np.ndarray) -> float:
    """Length of the shortest Hamiltonian cycle through node 0 and every other node of the
    symmetric ``(q + 1, q + 1)`` matrix ``W`` (Held-Karp DP, :func:`_paths`; ``q >= 1``)."""
    W = np.asarray(W, dtype=float)
    f = _paths(np.ascontiguousarray(W[0, 1:]), np.ascontiguousarray(W[1:, 1:]),
               np.ascontiguousarray(W[1:, 0]))
    return float(f[-1])


def _tsp_length(s, L, inst=None) -> float:
    """Exact shortest closed tour through ``s`` and ``L`` (Held-Karp, ``len(L) <= EXACT_LIMIT``),
    in ``inst``'s travel metric when given."""
    if inst is None or inst.zones is None:
        ds, DL = np.hypot(*(L - s).T), distance_matrix(L)
    else:
        D = inst.travel(np.vstack([s[None, :], L]))
        ds, DL = np.ascontiguousarray(D[0, 1:]), np.ascontiguousarray(D[1:, 1:])
    f = _paths(ds, DL, ds)
    return float(f[-1])


def _one_flight_lower(s, L, inst=None) -> float:
    """Lower bound on the closed tour through ``s + L``: max of 2 max d(s, v) and the MST."""
    X = np.vstack([s[None, :], L])
    D = distance_matrix(X) if inst is None else inst.travel(X)
    W = np.where(D > 0, D, np.finfo(float).tiny)
    np.fill_diagonal(W, 0)
    mst = float(minimum_spanning_tree(csr_matrix(W)).sum())
    far = (np.hypot(*(L - s).T).max() if inst is None or inst.zones is None
           else D[0, 1:].max())
    return max(2 * float(far), mst)


def _battery_no_depot(inst, L, deadline: Deadline) -> float:
    s = inst.start
    m = len(L)
    keep = 1.0 - inst.reserve
    try:
        U_st = _charging_case(inst, L, _Bounds(deadline, keep)) if inst.k else np.inf
    except MinBudgetUnproven as exc:
        if exc.reason != "time limit":
            raise
        # B* = min(charging case, one flight): the one-flight bound may lower the lower bound
        lower = min(exc.lower, _one_flight_lower(s, L, inst) / keep)
        raise MinBudgetUnproven(str(exc).replace(f"{exc.lower:.6g} <=", f"{lower:.6g} <="),
                                lower=lower, upper=exc.upper, reason=exc.reason) from None
    lo1 = _one_flight_lower(s, L, inst)
    if lo1 >= U_st:
        return U_st
    if m <= EXACT_LIMIT:
        return min(U_st, _tsp_length(s, L, inst))
    raise MinBudgetUnproven(
        f"min_budget: with {m} locations the one-flight tour (no charging) may beat the "
        f"charging plans (usable budget {U_st:.6g}) and is too large to solve exactly "
        f"(more than {EXACT_LIMIT} locations)",
        lower=lo1 / (1 - inst.reserve), upper=U_st / (1 - inst.reserve), reason="one-flight tsp")


def _level(DS, dLS, dsS, t):
    """The charging case's structure at threshold ``t``: per component of ``G_t``,
    the distance from every location and from ``s`` to its nearest station."""
    k = len(DS)
    i, j = np.nonzero(np.triu(DS <= t, 1))
    ncomp, lab = connected_components(csr_matrix((np.ones(len(i)), (i, j)), shape=(k, k)),
                                      directed=False)
    by = np.argsort(lab, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(lab[by]) != 0])
    dK = np.minimum.reduceat(dLS[:, by], starts, axis=1)
    dsK = np.minimum.reduceat(dsS[by], starts)
    return dK, dsK


def _charging_case(inst, L, bounds: _Bounds | None = None) -> float:
    """``U*`` over the plans that charge at least once (s not a station); ``bounds`` is
    checked (and kept up to date) at every step, to stop at its deadline."""
    bounds = bounds or _Bounds(Deadline.of(None))
    S = inst.stations
    s = inst.start
    dLS = inst.travel(L, S)
    dsS = inst.travel_pairs(S, np.broadcast_to(s, S.shape))
    dsL = inst.travel_pairs(L, np.broadcast_to(s, L.shape))
    DL = inst.travel(L)
    DS = inst.travel(S)
    iu = np.triu_indices(len(S), 1)
    T = np.unique(np.concatenate([[0.0], DS[iu], 2 * dLS.ravel()]))

    def need_at(j, solve_all):
        """Best need over the components that may beat the next threshold, and the
        lower bounds of those too large to solve."""
        t = T[j]
        nxt = T[j + 1] if j + 1 < len(T) else np.inf
        dK, dsK = _level(DS, dLS, dsS, t)
        far = dK > t / 2                            # R_K as a mask (m, ncomp); t / 2 is exact
        reach = np.where(far, dsL[:, None] + dK, -np.inf).max(axis=0, initial=-np.inf)
        lower = np.maximum(dsK, reach)
        best = np.inf
        hard = []
        for c in np.argsort(lower):
            if lower[c] >= min(nxt, best):
                break
            R = np.flatnonzero(far[:, c])
            if len(R) > EXACT_LIMIT:
                hard.append(float(lower[c]))
                continue
            bounds.check()
            best = min(best, _need(dsL[R], DL[np.ix_(R, R)], dK[R, c], dsK[c]))
            if not solve_all and best < nxt:
                break
        return best, hard, t, nxt

    def feasible_below_next(j):
        best, hard, t, nxt = need_at(j, False)
        if best < nxt:
            return True
        if hard:
            raise MinBudgetUnproven(
                f"min_budget: at usable budget {t:.6g} a component leaves more than "
                f"{EXACT_LIMIT} locations to the first and last flights",
                lower=float(t) / (1 - inst.reserve), upper=np.inf, reason="first/last flights")
        return False

    lo, hi = 0, len(T) - 1
    bounds.check()
    if not feasible_below_next(hi):
        return np.inf
    while lo < hi:
        # no plan below T[lo]; a plan below T[hi + 1] (below inf for the last threshold)
        bounds.lower = float(T[lo])
        bounds.upper = float(T[hi + 1]) if hi + 1 < len(T) else np.inf
        bounds.check()
        mid = (lo + hi) // 2
        if feasible_below_next(mid):
            hi = mid
        else:
            lo = mid + 1
    bounds.lower = float(T[lo])
    bounds.upper = float(T[lo + 1]) if lo + 1 < len(T) else np.inf
    best, hard, t, nxt = need_at(lo, True)
    value = max(float(t), best)
    if hard and min(hard) < value:
        raise MinBudgetUnproven(
            f"min_budget: a component with more than {EXACT_LIMIT} locations for the first "
            f"and last flights may give less than {value:.6g}",
            lower=max(float(t), min(hard)) / (1 - inst.reserve),
            upper=value / (1 - inst.reserve), reason="first/last flights")
    return value


def _need(ds, D, dK, dsK) -> float:
    """``min over S_1 + S_2 = R of max(f(S_1), f(S_2))`` for one component."""
    q = len(ds)
    if q == 0:
        return float(dsK)
    f = _paths(ds, D, dK)
    f[0] = dsK
    full = (1 << q) - 1
    S = np.arange(full + 1)
    return float(np.min(np.maximum(f[S], f[full ^ S])))


# ------------------------------------------------------------------- leg model
def _leg_adjacency(inst, X, B) -> np.ndarray:
    """Which points of ``X`` (s first) may be consecutive in a leg-model tour at budget B."""
    A = inst.travel(X) <= B
    if inst.k:
        S = inst.stations
        i, j = np.nonzero(np.triu(inst.travel(S) <= B, 1))
        g = csr_matrix((np.ones(len(i)), (i, j)), shape=(inst.k, inst.k))
        ncomp, lab = connected_components(g, directed=False)
        near = inst.travel(X, S) <= B
        att = np.zeros((len(X), ncomp), bool)
        for c in range(ncomp):
            att[:, c] = near[:, lab == c].any(axis=1)
        A |= (att.astype(np.int64) @ att.T.astype(np.int64)) > 0
    np.fill_diagonal(A, False)
    return A


def _necessary(A) -> bool:
    """Tests every Hamiltonian graph passes: biconnected, and the edges forced by the
    vertices of degree 2 give no vertex three of them and close no short cycle."""
    n = len(A)
    if n == 2:
        return bool(A[0, 1])
    deg = A.sum(axis=1)
    if deg.min() < 2:
        return False
    import networkx as nx

    G = nx.from_numpy_array(A.astype(np.int8))
    if not nx.is_biconnected(G):
        return False
    forced = nx.Graph()
    for v in np.flatnonzero(deg == 2).tolist():
        forced.add_edges_from((v, int(u)) for u in np.flatnonzero(A[v]))
    if forced.number_of_edges() and max(d for _, d in forced.degree()) > 2:
        return False
    return not any(len(c) < n for c in nx.cycle_basis(forced))


def _found_cycle(A, tries: int = 4) -> bool:
    """A Hamiltonian cycle found heuristically: a tour of cost 0 on the non-adjacency matrix."""
    from ..tour import tour

    D = np.where(A, 0.0, 1.0)
    np.fill_diagonal(D, 0.0)
    return any(tour(D, method="local-search", metric="precomputed", seed=seed).cost == 0
               for seed in range(tries))


@numba.njit(cache=True)
def _hamiltonian(A):
    """Exact Hamiltonian-cycle test (Held-Karp over subsets containing vertex 0)."""
    n = A.shape[0]
    full = 1 << n
    reach = np.zeros((full, n), np.bool_)
    reach[1, 0] = True
    for S in range(1, full, 2):
        for w in range(n):
            if not reach[S, w]:
                continue
            for x in range(1, n):
                if not (S >> x) & 1 and A[w, x]:
                    reach[S | (1 << x), x] = True
    for w in range(1, n):
        if reach[full - 1, w] and A[w, 0]:
            return True
    return False


def _leg_min_budget(inst, L, deadline: Deadline | None = None) -> float:
    X = np.vstack([inst.start[None, :], L])
    parts = [inst.travel(X)[np.triu_indices(len(X), 1)]]
    if inst.k:
        parts += [inst.travel(X, inst.stations).ravel(),
                  inst.travel(inst.stations)[np.triu_indices(inst.k, 1)]]
    T = np.unique(np.concatenate(parts))
    bounds = _Bounds(Deadline.of(deadline))

    def first(pred, lo, hi, exact_false=False, exact_true=False):
        # the predicates are monotone; a false of an exact one proves no plan below T[lo],
        # a true of an exact one (a plan found) proves a plan at T[hi]
        while lo < hi:
            bounds.check()
            mid = (lo + hi) // 2
            if pred(T[mid]):
                hi = mid
                if exact_true:
                    bounds.upper = min(bounds.upper, float(T[hi]))
            else:
                lo = mid + 1
                if exact_false:
                    bounds.lower = max(bounds.lower, float(T[lo]))
        return lo

    adj = lambda t: _leg_adjacency(inst, X, t)  # noqa: E731
    bounds.upper = float(T[-1])  # every segment fits: one plan flies the points in any order
    j = first(lambda t: _necessary(adj(t)), 0, len(T) - 1, exact_false=True)
    bounds.lower = float(T[j])
    bounds.check()
    # on 2 or 3 points the necessary test (adjacent; a triangle) is sufficient
    if len(X) <= 3 or _found_cycle(adj(T[j])):
        return float(T[j])
    if len(L) <= EXACT_LIMIT:
        return float(T[first(lambda t: _hamiltonian(adj(t)), j, len(T) - 1, True, True)])
    hi = first(lambda t: _found_cycle(adj(t)), j, len(T) - 1, exact_true=True)
    raise MinBudgetUnproven(
        f"min_budget (leg): {len(L)} locations; a plan exists at B = {T[hi]:.6g}, the "
        f"necessary test fails below {T[j]:.6g}, and no Hamiltonian cycle was found in between",
        lower=float(T[j]), upper=float(T[hi]), reason="hamiltonian cycle")
