"""The smallest budget over all plans, whatever service locations they choose.

:func:`free_sorties` is what ``tp.min_budget(inst, model=..., locations="free")`` computes;
:func:`sortie_locations` returns a plan's locations and order that fly at that
budget (a fall-back for a pipeline whose cover cannot fly).  The arguments are in
``docs/bounds.md`` ("The smallest budget over all plans") and below:

- battery model with depot charging: :func:`_battery_depot` (per-POI sorties, exact);
- battery model without: :func:`_battery_no_depot` (one flight through every disk,
  the close-enough TSP decided by the certified search :func:`_one_flight` for at
  most :data:`ONE_FLIGHT_LIMIT` POIs, or the charging case :func:`_charging`, whose
  first and last flights are open close-enough paths decided by the same search,
  :func:`~tourplan.relocation.disk_paths.disk_path`, for at most :data:`FORCED_LIMIT` POIs on
  them);
- leg model: :func:`_leg` (the bottleneck of the stations and the disks, ``s``
  relaying nothing; exact, with the chain plan of :func:`_leg_chain`).

Terms: ``D_p`` is the disk of radius ``r_p`` about POI ``p`` (a plan serves
``p`` from a location in ``D_p``; every location lies in some disk); ``U = (1 -
reserve) * B`` the distance one charge covers in the battery model; the *charge
nodes* are the stations, and ``s`` too when ``depot_charges``; ``g_p(x, y) = min
over q in D_p of |x q| + |q y|`` (a convex problem, solved by :func:`sortie_point`).
No-fly zones are not taken into account (distances are straight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import minimum_spanning_tree

from ..deadline import Deadline
from ..errors import TourplanError
from ..geometry import distance_matrix

__all__ = ["free_sorties", "sortie_locations", "MinBudgetUnproven", "Sorties", "sortie_point",
           "round_up"]


def round_up(x: float, digits: int = 6) -> float:
    """``x`` rounded up to ``digits`` significant digits, so a printed budget is plannable.

    >>> round_up(23.69592), round_up(2.0)
    (23.696, 2.0)
    """
    x = float(x)
    if not math.isfinite(x) or x == 0:
        return x
    e = math.floor(math.log10(abs(x))) - digits + 1
    scale = 10.0 ** e
    y = math.ceil(x / scale - 1e-12) * scale  # 1e-12: 2.0 stays 2.0, not 2.00001
    y = float(f"{y:.{digits}g}")
    while y < x:  # the decimal form printed must not be below x
        y = float(f"{y + scale:.{digits}g}")
    return y


# ---------------------------------------------------------------- the convex sortie
@numba.njit(cache=True)
def _f(x0, x1, y0, y1, q0, q1):
    return math.hypot(q0 - x0, q1 - x1) + math.hypot(q0 - y0, q1 - y1)


@numba.njit(cache=True)
def _sortie(x0, x1, y0, y1, c0, c1, r):
    """``min over |q - c| <= r of |x q| + |q y|`` and its minimiser ``q``.

    If the segment ``x y`` meets the disk the minimum is ``|x y|``, at the
    segment's point nearest ``c``.  Otherwise the minimiser is on the circle
    (the objective is convex and has no minimiser inside the disk off the
    segment), on the arc between the rays ``c -> x`` and ``c -> y`` (below);
    there ``phi(t) = f(c + r (cos t, sin t))`` is minimised by sampling 65
    angles and a golden-section search in the best sample's bracket to an
    angle step of 1e-13: ``phi'`` vanishes at the minimum, so the value is
    within ``phi'' * 1e-26`` of it.  The value returned is always the
    objective at the returned point of the circle (an attainable sortie).
    """
    dx, dy = y0 - x0, y1 - x1
    L2 = dx * dx + dy * dy
    t = 0.0
    if L2 > 0:
        t = ((c0 - x0) * dx + (c1 - x1) * dy) / L2
        t = min(1.0, max(0.0, t))
    p0, p1 = x0 + t * dx, x1 + t * dy
    if math.hypot(p0 - c0, p1 - c1) <= r:
        return math.sqrt(L2), p0, p1
    # the minimiser lies on the arc between the rays c -> x and c -> y: a point of the
    # circle outside that cone, reflected in the line of the nearer ray, gets nearer to
    # one end and no farther from the other
    ax = math.atan2(x1 - c1, x0 - c0)
    dlt = math.atan2(y1 - c1, y0 - c0) - ax
    while dlt > math.pi:
        dlt -= 2 * math.pi
    while dlt < -math.pi:
        dlt += 2 * math.pi
    m = 65
    best, bi = np.inf, 0
    h = dlt / (m - 1)
    for i in range(m):
        a = ax + i * h
        v = _f(x0, x1, y0, y1, c0 + r * math.cos(a), c1 + r * math.sin(a))
        if v < best:
            best, bi = v, i
    lo, hi = ax + max(bi - 1, 0) * h, ax + min(bi + 1, m - 1) * h
    if lo > hi:
        lo, hi = hi, lo
    g = (math.sqrt(5) - 1) / 2
    a1 = hi - g * (hi - lo)
    a2 = lo + g * (hi - lo)
    f1 = _f(x0, x1, y0, y1, c0 + r * math.cos(a1), c1 + r * math.sin(a1))
    f2 = _f(x0, x1, y0, y1, c0 + r * math.cos(a2), c1 + r * math.sin(a2))
    while hi - lo > 1e-13:
        if f1 <= f2:
            hi, a2, f2 = a2, a1, f1
            a1 = hi - g * (hi - lo)
            f1 = _f(x0, x1, y0, y1, c0 + r * math.cos(a1), c1 + r * math.sin(a1))
        else:
            lo, a1, f1 = a1, a2, f2
            a2 = lo + g * (hi - lo)
            f2 = _f(x0, x1, y0, y1, c0 + r * math.cos(a2), c1 + r * math.sin(a2))
    a = a1 if f1 <= f2 else a2
    q0, q1 = c0 + r * math.cos(a), c1 + r * math.sin(a)
    v = _f(x0, x1, y0, y1, q0, q1)
    if v <= best:
        return v, q0, q1
    a = ax + bi * h
    q0, q1 = c0 + r * math.cos(a), c1 + r * math.sin(a)
    return best, q0, q1


def sortie_point(x, y, c, r: float) -> tuple[float, np.ndarray]:
    """``g = min over q in disk(c, r) of |x q| + |q y|`` and the ``q`` attaining it.

    >>> g, q = sortie_point((0, 0), (0, 0), (3, 3), 1.0)
    >>> round(g, 12) == round(2 * (18 ** 0.5 - 1), 12)
    True
    """
    v, q0, q1 = _sortie(float(x[0]), float(x[1]), float(y[0]), float(y[1]),
                        float(c[0]), float(c[1]), float(r))
    return float(v), np.array([q0, q1])


@numba.njit(cache=True)
def _pair_entries(P, X, R, cap, diagonal_only):
    """The sorties ``g_p(X[a], X[b])`` (``a <= b``) that may matter: those whose lower bound
    ``max(|ab|, d(a, D_p) + d(b, D_p))`` is below ``cap[p]`` (``R[p]`` the radius of
    ``D_p``).  Returns ``(p, a, b, g)``."""
    n, K = P.shape[0], X.shape[0]
    cnt = 0
    for rep in range(2):
        if rep == 1:
            ep = np.empty(cnt, np.int64)
            ea = np.empty(cnt, np.int64)
            eb = np.empty(cnt, np.int64)
            ev = np.empty(cnt)
        e = 0
        near = np.empty(K, np.int64)
        dd = np.empty(K)
        for p in range(n):
            c0, c1, r = P[p, 0], P[p, 1], R[p]
            q = 0
            for a in range(K):
                d = max(0.0, math.hypot(X[a, 0] - c0, X[a, 1] - c1) - r)
                if d < cap[p] and (not diagonal_only or 2 * d < cap[p]):
                    near[q], dd[q] = a, d
                    q += 1
            for i in range(q):
                a = near[i]
                for j in range(i, q if not diagonal_only else i + 1):
                    b = near[j]
                    lb = max(math.hypot(X[a, 0] - X[b, 0], X[a, 1] - X[b, 1]), dd[i] + dd[j])
                    if lb >= cap[p]:
                        continue
                    if rep == 1:
                        if a == b:
                            v = 2 * dd[i]
                        else:
                            v, _, _ = _sortie(X[a, 0], X[a, 1], X[b, 0], X[b, 1], c0, c1, r)
                        ep[e], ea[e], eb[e], ev[e] = p, a, b, v
                    e += 1
        cnt = e
    return ep, ea, eb, ev


@numba.njit(cache=True)
def _from_point(P, x, Z, R, cap):
    """``F[p, z] = g_p(x, Z[z])`` where its lower bound ``max(|x z|, d(x, D_p) + d(z, D_p))``
    is below ``cap``; elsewhere an upper bound (the path through the disk's point nearest
    the segment's midpoint), flagged False in the second array."""
    n, K = P.shape[0], Z.shape[0]
    F = np.empty((n, K))
    ok = np.zeros((n, K), np.bool_)
    for p in range(n):
        c0, c1, r = P[p, 0], P[p, 1], R[p]
        dx = max(0.0, math.hypot(x[0] - c0, x[1] - c1) - r)
        for z in range(K):
            dz = max(0.0, math.hypot(Z[z, 0] - c0, Z[z, 1] - c1) - r)
            lb = max(math.hypot(Z[z, 0] - x[0], Z[z, 1] - x[1]), dx + dz)
            if lb < cap:
                F[p, z], _, _ = _sortie(x[0], x[1], Z[z, 0], Z[z, 1], c0, c1, r)
                ok[p, z] = True
            else:
                m0, m1 = (x[0] + Z[z, 0]) / 2 - c0, (x[1] + Z[z, 1]) / 2 - c1
                L = math.hypot(m0, m1)
                q0, q1 = c0 + m0 * min(1.0, r / L), c1 + m1 * min(1.0, r / L)
                F[p, z] = _f(x[0], x[1], Z[z, 0], Z[z, 1], q0, q1)
    return F, ok


@numba.njit(cache=True)
def _best_in(ep, ea, eb, ev, inK, n):
    """Per POI, the least ``ev`` over the entries whose two ends are in ``inK``."""
    m = np.full(n, np.inf)
    for e in range(len(ep)):
        if inK[ea[e]] and inK[eb[e]] and ev[e] < m[ep[e]]:
            m[ep[e]] = ev[e]
    return m


# ----------------------------------------------------------------------- results
@dataclass(frozen=True)
class Sorties:
    """Service locations and a visiting order that have a plan at every ``B >= budget``.

    Battery model: one location per POI (``points[i]`` serves POI ``i``), each on its own
    sortie between charge points, but those on the first and last flights (through
    several disks, when more than one POI needs them) and those of the one-flight plan (a
    closed tour through every disk).  Leg model: the chain plan of
    :func:`_leg_chain` (locations along a bottleneck spanning tree of the stations and
    the disks, several per disk where the walk passes a disk more than once).

    Attributes
    ----------
    budget
        The budget at which these locations fly: the smallest budget over all plans
        (``B*``, free locations) when :attr:`exact`, else an upper bound on it.
    points
        ``(m, 2)`` service locations (battery: ``m = n``, POI ``i`` served from
        ``points[i]``).
    pairs
        ``(m, 2)`` int, battery model: the charge points the sortie of location ``j``
        leaves from and returns to, as indices into ``nodes`` (``(0, z)``: on the first
        flight, which ends at station ``z``; ``(z, 0)``: on the last; all ``0`` for the
        one-flight plan); ``-1`` in the leg model.
    nodes
        ``(k + 1, 2)``: ``nodes[0]`` is ``s``, ``nodes[1:]`` the stations.
    need
        ``(m,)``: the budget each location needs on its own (battery: its sortie's
        flight length over ``1 - reserve``, for the first and last flights the whole
        flight's; leg: the longer of the straight segments
        into and out of it on the chain's walk), without the trips between charge points.
    order
        A closed visiting order over ``s`` (0) and the locations (``1..m``) that
        flies at ``budget`` (battery: the first flight's locations first, in its order,
        the last flight's last; leg: the chain's walk).
    lower
        A proven lower bound on ``B*``; ``lower == budget`` when the locations are
        optimal (``budget`` is then ``B*``; within :data:`ONE_FLIGHT_RTOL` where a
        certified path search decided it), else ``budget`` is only an upper
        bound on it and ``reason`` says which case was not solved.
    reason
        ``""`` when exact, else the unsolved case (as in :class:`MinBudgetUnproven`).
    assignment
        ``(n,)`` int: the location serving each POI (default ``arange(n)``).
    """

    budget: float
    points: np.ndarray
    pairs: np.ndarray
    nodes: np.ndarray
    need: np.ndarray
    order: np.ndarray
    lower: float = 0.0
    reason: str = ""
    assignment: np.ndarray | None = None

    def __post_init__(self):
        if self.assignment is None:
            object.__setattr__(self, "assignment", np.arange(len(self.points), dtype=np.intp))

    @property
    def exact(self) -> bool:
        """True when ``budget`` is proven to be ``B*``."""
        return not self.reason


class MinBudgetUnproven(TourplanError):
    """:func:`min_budget` could only bound the answer, not prove it.

    Attributes
    ----------
    lower, upper
        ``lower <= B* <= upper`` (``upper`` may be ``inf``).
    reason
        Which sub-problem was too large to solve exactly, or ``"time limit"``
        when the deadline of the call passed first.
    """

    def __init__(self, message: str, *, lower: float, upper: float, reason: str):
        super().__init__(message)
        self.lower = lower
        self.upper = upper
        self.reason = reason


class _Unproven(Exception):
    def __init__(self, message, lower, upper, reason):
        super().__init__(message)
        self.lower, self.upper, self.reason = lower, upper, reason


def _bottleneck_from(D: np.ndarray, root: int) -> np.ndarray:
    """Minimax path value from ``root`` to every node of the complete graph ``D``."""
    K = len(D)
    if K == 1:
        return np.zeros(1)
    # minimax paths run along a minimum spanning tree; csgraph drops zero weights
    W = np.where(D > 0, D, np.finfo(float).tiny)
    np.fill_diagonal(W, 0)
    T = minimum_spanning_tree(csr_matrix(W)).tocoo()
    return _tree_minimax(K, T.row, T.col, D[T.row, T.col], root)  # D's weights: zeros stay 0


def _radii(inst) -> np.ndarray:
    """The ``(n,)`` radii, contiguous (the compiled kernels index them per POI)."""
    return np.ascontiguousarray(inst.radii, dtype=float)


def _dist_disk(X, P, r):
    """``d(x, D_p)`` for every point (rows) and POI (columns); ``r`` one or ``(n,)`` radii."""
    return np.maximum(distance_matrix(X, P) - r, 0.0)


# ------------------------------------------------------------------ the answer
def free_sorties(inst, model, *, time_limit: float | Deadline | None = None) -> Sorties:
    """The proof's plan and what is proven about ``B*`` (free locations): ``budget``
    is ``B*`` when ``exact``, else an upper bound (``inf`` when no plan was found) with
    ``lower`` a lower one.  :func:`tourplan.energy.budget.min_budget` turns it into the
    answer."""
    return _solve(inst, model, Deadline.of(time_limit))


def sortie_locations(inst, model="battery", *, budget: float | None = None,
                     time_limit: float | Deadline | None = None) -> Sorties:
    """Service locations and an order with which a plan exists at every ``B >= B*`` (free).

    Battery model: each POI ``i`` gets its own location ``points[i]``, the
    minimiser of its sortie ``pairs[i]`` in the proof of
    :func:`~tourplan.energy.budget.min_budget` (``locations="free"``): a pipeline
    may fall back to these for the POIs its cover cannot serve at ``B``.  Any
    visiting order that keeps the first flight's locations (``pairs[:, 0] == 0``) first
    and the last flight's (``pairs[:, 1] == 0``) last, each in ``order``'s order, flies at
    ``B*`` (the router picks the charge points between sorties).

    Leg model: the chain plan of the proof (:func:`_leg`): locations along a
    bottleneck spanning tree of the stations and the disks, several in a disk the
    walk passes more than once or crosses in steps, in ``order`` (which the leg
    router flies at ``budget``; another order need not fly); ``assignment`` maps
    each POI to one of them.  The chain is built for ``max(B*, budget)`` when
    ``budget`` is given (fewer, shorter chains at a larger budget; that plan then
    flies at ``budget`` only), else for ``B*``.

    When ``B*`` cannot be proven (``result.exact`` False: in the battery model a
    one-flight tour beyond :data:`ONE_FLIGHT_LIMIT` POIs, more than :data:`FORCED_LIMIT`
    POIs needing the first and last flights, or the time limit), the sorties are still a
    plan at
    ``result.budget``, an upper bound on ``B*``, and ``result.lower`` a lower one.

    Raises
    ------
    MinBudgetUnproven
        When no per-POI sortie plan exists (the battery model without stations or
        depot charging and more than one POI, unless one flight is proven best) or
        the time limit passed.
    """
    res = _solve(inst, model, Deadline.of(time_limit), budget)
    if not np.isfinite(res.budget):
        raise MinBudgetUnproven(
            f"sortie_locations: no plan of per-POI sorties exists ({res.reason})",
            lower=res.lower, upper=np.inf, reason=res.reason)
    return res


def _solve(inst, model, deadline: Deadline, budget: float | None = None) -> Sorties:
    model = _model(model)
    try:
        if model.per_segment:
            return _leg(inst, deadline, budget)
        if inst.depot_charges:
            return _battery_depot(inst, model)
        return _battery_no_depot(inst, model, deadline)
    except _Unproven as exc:
        raise MinBudgetUnproven(str(exc), lower=exc.lower, upper=exc.upper,
                                reason=exc.reason) from None


def _model(model):
    from ..models import MODELS

    return MODELS.get(model)


def _nodes(inst):
    return np.vstack([np.asarray(inst.start, float).reshape(1, 2),
                      np.asarray(inst.stations, float).reshape(-1, 2)])


def _result(inst, budget, pts, pairs, need, first=(), last=(), lower=None, reason=""):
    n = inst.n
    first, last = list(first), list(last)
    mid = [i for i in range(n) if i not in first and i not in last]
    order = np.array([0] + [i + 1 for i in first + mid + last] + [0], dtype=np.intp)
    return Sorties(budget=float(budget), points=np.asarray(pts, float),
                   pairs=np.asarray(pairs, np.intp), nodes=_nodes(inst),
                   need=np.asarray(need, float), order=order,
                   lower=float(budget if lower is None else lower), reason=reason)


def _points(inst, X, idx, pairs):
    """The minimisers of the chosen sorties (node indices ``pairs`` into ``X``)."""
    P, R = inst.pois, inst.radii
    out = np.empty((inst.n, 2))
    for i in range(inst.n):
        a, b = (int(v) for v in pairs[i])
        _, out[i] = sortie_point(X[a], X[b], P[i], R[i])
    return out


def _battery_depot(inst, model) -> Sorties:
    """Depot charging: ``U* = max_p min_{x, y} max(beta(x), beta(y), g_p(x, y))``."""
    P, r = inst.pois, _radii(inst)
    n = len(P)
    X = _nodes(inst)  # s first: a charge node here
    beta = _bottleneck_from(distance_matrix(X), 0)
    single = np.maximum(beta[:, None], 2 * _dist_disk(X, P, r)).min(axis=0)  # x = y sorties
    ep, ea, eb, ev = _pair_entries(P, X, r, single * (1 + 1e-12) + 1e-300, False)
    val = np.maximum(np.maximum(beta[ea], beta[eb]), ev)
    by = np.lexsort((val, ep))
    first = by[np.r_[True, np.diff(ep[by]) != 0]]           # best entry per POI
    assert len(first) == n and np.array_equal(ep[first], np.arange(n))
    pairs = np.column_stack([ea[first], eb[first]])
    keep = model.usable(inst.replace(budget=1.0))
    return _result(inst, val[first].max() / keep, _points(inst, X, None, pairs), pairs,
                   ev[first] / keep)


def _battery_no_depot(inst, model, deadline: Deadline) -> Sorties:
    """``s`` is left full once and reached once: one flight (the close-enough TSP), or the
    proof's charging case, whichever is smaller.

    ``U* = min(T*, U_ch)`` with ``T*`` the shortest closed tour from ``s`` through every
    disk and ``U_ch`` the charging case (:func:`_charging`).  ``T*`` is decided by the
    certified search :func:`_one_flight` (for at most :data:`ONE_FLIGHT_LIMIT` POIs, before
    the deadline) wherever its lower bound is below ``U_ch``; else it is bounded below by
    ``max(2 max_p d(s, D_p), max_{p, q} d(s, D_p) + gap(p, q) + d(D_q, s))``.

    **The charging case.**  Write ``L_K(A)`` for the shortest path from ``s`` through the
    disks of the POIs ``A`` (any order) to a station of ``K`` (``L_K(empty) = d(s, K)``),
    ``m_K(p) = min over x, y in K of g_p(x, y)`` (``p``'s best middle sortie) and ``F_K(U) =
    {p : m_K(p) > U}``.  A plan that charges at usable budget ``U`` exists iff some component
    ``K`` of the station graph ``G_U`` (edges ``<= U``) has a split ``A + B = F_K(U)`` with
    ``L_K(A) <= U`` and ``L_K(B) <= U``.

    - *Necessary.*  The route's charge points are stations, consecutive ones within ``U``
      (a flight is no shorter than its chord), so all lie in one component ``K`` of
      ``G_U``.  A POI served on a middle flight ``x -> ... -> y`` (``x, y`` charge points)
      has ``m_K(p) <= g_p(x, y) <= U`` (shortcutting), so the POIs of ``F_K(U)`` are served
      on the first flight ``s -> ... -> z1`` or the last ``z2 -> ... -> s`` (``z1, z2`` in
      ``K``); let ``A`` be those on the first and ``B`` the rest.  The first flight meets
      the disks of ``A`` on its way to ``z1``, so ``L_K(A) <= U``; the last, reversed, is a
      path from ``s`` through the disks of ``B`` to ``z2``, so ``L_K(B) <= U``.
    - *Sufficient.*  Fly the path of ``L_K(A)`` to its station (serving ``A`` where it meets
      their disks), then every other POI on its own best sortie ``x -> q -> y`` between
      stations of ``K`` (the legs between them hop along ``G_U``, charging at every
      station), then from the last path's station the path of ``L_K(B)`` reversed to ``s``.
      Every flight is ``<= U``.

    Adding POIs to a flight never shortens it, so the POIs not in ``F_K(U)`` are best on
    middle sorties and ``F_K(U)`` is exactly the set split.  Over ``U`` the components are
    those of the single-linkage dendrogram of the stations (each alive on ``[t, t')``);
    within one, with the POIs sorted by ``m_K`` descending (``ms[j]`` the ``(j + 1)``-th
    value, ``F_j`` the first ``j``) and ``V_j`` the least ``max(L_K(A), L_K(B))`` over the
    splits of ``F_j``, the least feasible ``U`` is ``max(t, min_j max(ms[j], V_j))`` (a
    feasible ``U`` forces ``F_j`` with ``ms[j] <= U`` and ``V_j <= U``; conversely at
    ``U = max(t, ms[j], V_j)`` at most ``F_j`` is forced and ``V`` grows with ``j``), where
    that is below ``t'`` (at ``t'`` and above the parent component does at least as well).
    ``V_0 = d(s, K)``, ``V_1 = L_K({p})`` and ``V_2 = max(L_K({p}), L_K({q}))`` (one on each
    flight: both on one is never shorter) are closed forms over ``g_p(s, z)``; for ``j >=
    3`` every split is tried (:func:`_two_flights`, each ``L_K`` by the certified search
    :func:`~tourplan.relocation.disk_paths.disk_path`) while ``j <= FORCED_LIMIT``, ``j`` increasing
    until ``V_j`` reaches ``ms[j]`` (then larger ``j`` only cost more) or a lower bound rules
    it out.  Beyond
    ``FORCED_LIMIT`` (or past the deadline) that case keeps its lower bound
    ``max(t, ms[j], d(s, K), max_{p in F_j} L_K({p}))`` and the result is unproven unless
    the bound cannot beat the plan found."""
    P, R = inst.pois, _radii(inst)
    n = len(P)
    s = np.asarray(inst.start, float)
    keep = model.usable(inst.replace(budget=1.0))
    ds_disk = np.maximum(np.hypot(*(P - s).T) - R, 0.0)
    best, hard, searched, why = (np.inf,), np.inf, False, ""
    if inst.k:
        best, hard, searched, why = _charging(inst, P, R, s, deadline)
    U_ch = best[0]
    # one flight (no charge): a closed curve from s through every disk
    D = np.maximum(distance_matrix(P) - R[:, None] - R[None, :], 0.0)
    one_lo = max(2 * float(ds_disk.max()),
                 float((ds_disk[:, None] + D + ds_disk[None, :]).max()))
    flight = None
    if n == 1:
        d = P[0] - s
        L = float(np.hypot(*d))
        q = (s if L <= R[0] else P[0] - d / L * R[0]).reshape(1, 2)
        flight = _Flight(2 * float(ds_disk[0]), 2 * float(ds_disk[0]), q,
                         np.array([0, 1, 0], np.intp), True)
    elif one_lo < U_ch and not deadline.expired():
        # certified for small n; beyond, the heuristic tour alone (a plan, not a proof)
        flight = _one_flight(P, R, s, U_ch, deadline, search=n <= ONE_FLIGHT_LIMIT)
    one_up = np.inf if flight is None else flight.length
    if flight is not None:
        one_lo = max(one_lo, flight.bound)
    # an open-path search proves U_ch within its tolerance
    ch_lo = min(hard, U_ch * (1 - ONE_FLIGHT_RTOL) if searched else U_ch)
    upper = min(one_up, U_ch)
    lower = min(one_lo, ch_lo, upper)
    def below(lo):  # lo leaves room under upper beyond the one-flight search's tolerance
        return lo * (1 + 1e-12) < upper * (1 - ONE_FLIGHT_RTOL)

    reason = ("" if not below(lower) else
              "one flight through every disk" if below(one_lo) else
              "time limit" if why == "time limit" else
              f"first and last flights through three or more disks ({why})")
    X = _nodes(inst)
    if np.isfinite(one_up) and one_up <= U_ch:  # one flight is the plan
        pairs = np.zeros((n, 2), np.intp)
        return Sorties(budget=one_up / keep, points=flight.points, pairs=pairs, nodes=X,
                       need=np.full(n, one_up / keep), order=flight.order,
                       lower=lower / keep, reason=reason)
    if not np.isfinite(U_ch):
        upper = _one_flight_upper(s, P)
        pairs = np.zeros((n, 2), np.intp)
        return Sorties(budget=np.inf, points=P.copy(), pairs=pairs, nodes=X,
                       need=np.full(n, np.inf), order=np.arange(n + 2) % (n + 1),
                       lower=lower / keep, reason=f"{reason}; a tour through the POIs flies "
                       f"at {round_up(upper / keep):.6g}")
    U, pts, pairs, first, last, need = best
    return _result(inst, U / keep, pts, pairs, need / keep, first, last, lower=lower / keep,
                   reason=reason)


ONE_FLIGHT_LIMIT = 12
"""Most POIs for which the one-flight case (a closed tour from ``s`` through every disk,
the close-enough TSP) is decided by the certified branch and bound of :func:`_one_flight`."""

ONE_FLIGHT_RTOL = 1e-6
"""Relative tolerance of that search: the one-flight value returned is a tour's length,
within this of the proven lower bound."""


@dataclass(frozen=True)
class _Flight:
    length: float        # the best closed tour found through every disk (inf: none below cap)
    bound: float         # a proven lower bound on the shortest one
    points: np.ndarray   # (n, 2): POI i served from points[i], on the tour
    order: np.ndarray    # closed order over s (0) and the points (1..n)
    proven: bool         # the search finished (not stopped by the deadline)


def _path_points(P, R, pts):
    """One location per POI on (or, by rounding, within 1e-9 of) the polyline ``pts`` (the
    start, the turn points, the end), and the order (``0..n-1``) in which the polyline meets
    them."""
    a, ab = pts[:-1], np.diff(pts, axis=0)
    L2 = np.einsum("ij,ij->i", ab, ab)
    out, key = np.empty((len(P), 2)), np.empty(len(P))
    for i, c in enumerate(P):
        t = np.clip(np.einsum("ij,ij->i", c - a, ab) / np.where(L2 > 0, L2, 1.0), 0, 1)
        near = a + t[:, None] * ab
        j = int(np.argmin(np.hypot(*(near - c).T)))
        q = near[j]
        d = float(np.hypot(*(q - c)))
        out[i] = q if d <= R[i] else c + (q - c) * (R[i] / d)  # into the disk
        key[i] = j + t[j]
    return out, np.argsort(key, kind="stable")


def _polyline(pts) -> float:
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def _one_flight(P, R, s, cap: float, deadline: Deadline, search: bool = True) -> _Flight:
    """The shortest closed tour from ``s`` through every disk, where it is below ``cap``
    (:func:`~tourplan.relocation.disk_paths.disk_path` with ``closed``, the close-enough heuristic's
    tour the incumbent).  ``search`` False: the heuristic tour only (``bound`` 0, not
    proven)."""
    from ..relocation.close_enough import sequence_length, solve_cetsp
    from ..relocation.disk_paths import disk_path, unmet_disks

    n = len(P)
    if not len(unmet_disks(P, R, np.vstack([s, s]))):  # s is in every disk
        return _Flight(0.0, 0.0, np.tile(s, (n, 1)), np.r_[0, np.arange(1, n + 1), 0], True)
    h = solve_cetsp(P, R, s, seed=0, iterations=min(30 * n, 600))
    heur = (sequence_length(h.points, s), np.asarray(h.points, float).reshape(-1, 2))
    if search:
        res = disk_path(P, R, s, s[None], cap, deadline, closed=True, rtol=ONE_FLIGHT_RTOL,
                        incumbent=heur)
        bound, best, best_q, proven = res.bound, res.length, res.turns, res.proven
    else:
        best, best_q = heur if heur[0] < cap else (np.inf, None)
        bound, proven = 0.0, False
    if not np.isfinite(best):
        return _Flight(np.inf, bound, np.empty((0, 2)), np.zeros(0, np.intp), proven)
    pts, by = _path_points(P, R, np.vstack([s, best_q, s]))
    order = np.r_[0, by + 1, 0].astype(np.intp)
    length = sequence_length(pts[by], s)  # the tour through the locations
    return _Flight(length, min(bound, length), pts, order, proven)


def _one_flight_upper(s, P) -> float:
    """A closed tour from ``s`` through the POIs themselves (each in its own disk)."""
    from ..tour import tour

    X = np.vstack([s[None, :], P])
    return float(tour(X, method="local-search").cost) if len(X) > 3 else float(
        sum(np.hypot(*(X[(i + 1) % len(X)] - X[i])) for i in range(len(X))))


def _dendrogram(DS, upto):
    """The components of the station graph ``G_t`` over all ``t``: member masks, and the
    interval ``[birth, death)`` of ``t`` on which each is a component (single linkage)."""
    k = len(DS)
    comps = [np.eye(k, dtype=bool)[i] for i in range(k)]
    birth, death = [0.0] * k, [np.inf] * k
    root = list(range(k))             # component id of each union-find root
    parent = list(range(k))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    iu, ju = np.triu_indices(k, 1)
    w = DS[iu, ju]
    for e in np.argsort(w, kind="stable"):
        if w[e] > upto:
            break
        a, b = find(int(iu[e])), find(int(ju[e]))
        if a == b:
            continue
        ca, cb = root[a], root[b]
        death[ca] = death[cb] = float(w[e])
        comps.append(comps[ca] | comps[cb])
        birth.append(float(w[e]))
        death.append(np.inf)
        parent[b] = a
        root[a] = len(comps) - 1
    return comps, np.array(birth), np.array(death)


FORCED_LIMIT = 10
"""Most POIs forced onto the first and last flights (those whose middle sortie would need
more than the budget) for which :func:`_charging` decides their split exactly: each of the
``2^(j - 1)`` splits of ``j`` such POIs into the two flights, each flight an open
close-enough path decided by :func:`~tourplan.relocation.disk_paths.disk_path`.  Beyond it that
case is bounded below only."""


def _two_flights(P, R, s, Z, G, F, cap: float, floor: float, memo: dict,
                 deadline: Deadline):
    """The least ``max(L(A), L(B))`` over the splits ``A + B = F``, where it is below ``cap``.

    ``L(A)`` is the shortest path from ``s`` through the disks of ``A`` to a point of ``Z``
    (the first flight ``s -> A -> z1``; the last flight ``z2 -> B -> s`` reversed is the same
    kind of path), decided by :func:`~tourplan.relocation.disk_paths.disk_path`.  ``G[p, z]`` is a
    lower bound on ``g_p(s, Z[z])``, so ``L(A) >= min_z max(|s Z[z]|, max_{p in A} G[p,
    z])``, and ``L`` only
    grows with ``A``, so a searched subset's bound holds for its supersets.  Splits are tried
    in the order of those bounds (``F[0]`` on the first flight: the two flights are one
    kind), a side whose bound reaches the best split so far is not searched, and the search
    stops at the first split ``<= floor`` (a smaller one changes nothing).  ``memo`` maps
    frozensets of POIs to their searched paths (one component's ``Z``; the caps given never
    increase).

    Returns ``(value, split, lower)``: ``value`` the least split found (inf when none is
    below ``cap (1 - ONE_FLIGHT_RTOL)``), ``split`` its two ``(POIs, DiskPath)`` sides, first
    flight first; ``lower`` None when decided, else (the deadline passed) a lower bound on
    the least split.
    """
    from ..relocation.disk_paths import DiskPath, disk_path

    dz = np.hypot(*(Z - s).T)
    e0 = int(np.argmin(dz))
    empty = DiskPath(float(dz[e0]), float(dz[e0]), np.empty((0, 2)), np.empty(0, np.intp), e0,
                     True, 0)

    def lb(S):
        v = float(np.maximum(dz, G[sorted(S)].max(axis=0)).min()) if S else empty.length
        for T, res in memo.items():
            if res.bound > v and T <= S:
                v = res.bound
        return v

    def path(S, c):
        if not S:
            return empty
        res = memo.get(S)
        if res is not None and (res.proven or res.length <= floor):
            return res
        idx = np.array(sorted(S), np.intp)
        root = np.maximum(dz, G[idx].max(axis=0))
        res = disk_path(P[idx], R[idx], s, Z, c, deadline, rtol=ONE_FLIGHT_RTOL, enough=floor,
                        root_lb=root)
        memo[S] = res
        return res

    F = [int(p) for p in F]
    splits = []
    for mask in range(1 << (len(F) - 1)):
        A = frozenset([F[0]] + [p for i, p in enumerate(F[1:]) if mask >> i & 1])
        B = frozenset(F) - A
        splits.append((max(lb(A), lb(B)), mask, A, B))
    splits.sort(key=lambda x: x[:2])
    value, split = np.inf, None
    for lo, _, A, B in splits:
        c = min(cap, value)
        if lo >= c * (1 - ONE_FLIGHT_RTOL):
            break  # and every split after it
        sides = sorted((A, B), key=lb, reverse=True)   # the likelier to fail first
        if lb(sides[0]) >= c * (1 - ONE_FLIGHT_RTOL):
            continue
        got = {}
        for S in sides:
            res = path(S, c)
            if not res.proven and not res.length <= floor:  # the deadline passed
                return value, split, min(lo, value * (1 - ONE_FLIGHT_RTOL))
            if not res.length < c:
                break
            got[S] = res
        else:
            v = max(got[A].length, got[B].length)
            if v < value:
                value, split = v, ((A, got[A]), (B, got[B]))
            if value <= floor:
                break
    return value, split, None


def _charging(inst, P, r, s, deadline: Deadline):
    """The charging case over the components of the station graph (see
    :func:`_battery_no_depot`).

    Returns ``(plan, hard, searched, why)``: ``plan = (U, points, pairs, first, last, need)``
    the least usable budget of a plan that charges (``inf``: none) and that plan (POI ``i``
    served from ``points[i]``; ``first`` and ``last`` the POIs of the first and last flights
    in flight order); ``hard`` the least lower bound of the cases left undecided (``inf``:
    none, ``U`` is exact, within :data:`ONE_FLIGHT_RTOL` when ``searched``, i.e. an open-path
    search ran) and ``why`` what they are.
    """
    S = np.asarray(inst.stations, float)
    k, n = len(S), len(P)
    DS = distance_matrix(S)
    dsS = np.hypot(*(S - s).T)
    # F[p, z] = g_p(s, z): POI p alone on the first (or, reversed, the last) flight, ending at z
    # a cheap upper bound first: every station one component, every POI on a single sortie
    # (x = y) from its nearest station, the first flight to the station nearest s
    t_all = 0.0 if k == 1 else float(
        minimum_spanning_tree(csr_matrix(np.where(DS > 0, DS, 1e-300))).max())
    ub0 = max(t_all, float(dsS.min()), 2 * float(_dist_disk(S, P, r).min(axis=0).max()))
    F, ok = _from_point(P, s, S, r, ub0 * (1 + 1e-12))
    fp, fz = (a.ravel() for a in np.indices((n, k)))
    fv = np.where(ok.ravel(), F.ravel(), np.inf)
    # G: g_p(s, z) where computed, else its lower bound (then above ub0): the paths' roots
    ds_disk = np.maximum(np.hypot(*(P - s).T) - r, 0.0)
    G = np.where(ok, F, np.maximum(dsS[None, :], ds_disk[:, None] + _dist_disk(S, P, r).T))

    def sizes(ep, ea, eb, ev, inK):
        m = _best_in(ep, ea, eb, ev, inK, n)          # best middle sortie in K
        f = _best_in(fp, fz, fz, fv, inK, n)          # best first/last flight into K
        by = np.argsort(-m, kind="stable")
        return m, f, by, np.r_[m[by], 0.0], float(dsS[inK].min())

    def solve(ep, ea, eb, ev, upto):
        """The plans forcing at most two POIs onto the first and last flights (exact),
        and the components where forcing three or more might beat them."""
        comps, birth, death = _dendrogram(DS, upto)
        best, later = (np.inf,), []
        for c in np.argsort(birth, kind="stable"):
            t, nxt = float(birth[c]), float(death[c])
            if t >= nxt or t >= best[0]:
                continue
            if deadline.expired():
                raise _Unproven("min_budget (free locations): the time limit passed",
                                0.0, best[0], "time limit")
            m, f, by, ms, dsK = sizes(ep, ea, eb, ev, comps[c])
            cand = [(max(ms[0], dsK), 0), (max(ms[1], dsK, f[by[0]]), 1)]
            if n >= 2:
                cand.append((max(ms[2], dsK, f[by[0]], f[by[1]]), 2))
            val, i_star = min(cand)
            v = max(t, val)
            if n >= 3:  # three or more POIs on the first and last flights: searched later
                lb = max(t, float(_forced_bounds(ms, f, by, dsK).min()))
                if lb < min(v, nxt):
                    later.append((lb, int(c)))
            if v < nxt and v < best[0]:
                best = (v, t, comps[c], by[:i_star].tolist(), None)
        return best, later, (comps, birth, death)

    diag = _pair_entries(P, S, r, np.full(n, ub0 * (1 + 1e-12)), True)
    (ub, *_), _, _ = solve(*diag, np.inf)
    if not np.isfinite(ub):
        return (np.inf, None, None, [], [], None), np.inf, False, ""
    ent = _pair_entries(P, S, r, np.full(n, ub * (1 + 1e-12)), False)
    best, later, (comps, birth, death) = solve(*ent, ub * (1 + 1e-12))
    # three or more POIs forced onto the first and last flights: every split of them
    hard, searched, why = np.inf, False, ""
    for lb_c, c in sorted(later):
        if lb_c >= best[0]:
            break
        t, nxt, inK = float(birth[c]), float(death[c]), comps[c]
        K = np.flatnonzero(inK)
        m, f, by, ms, dsK = sizes(*ent, inK)
        lbs = np.maximum(t, _forced_bounds(ms, f, by, dsK))   # j = 3..n
        memo: dict = {}
        for j in range(3, n + 1):
            lim = min(best[0], nxt)  # at nxt or above, K's parent does at least as well
            if lbs[j - 3] >= lim:
                if max(t, dsK, np.max(f[by[:j]])) >= lim:
                    break  # it only grows with j
                continue
            rest = lbs[j - 3:]
            rest = rest[rest < lim]  # the cases left if this one is not decided
            if j > FORCED_LIMIT or deadline.expired():
                hard = min(hard, float(rest.min()))
                why = (f"more than {FORCED_LIMIT} POIs on them" if j > FORCED_LIMIT else
                       "time limit")
                break
            floor = max(t, float(ms[j]))
            V, split, stopped = _two_flights(P, r, s, S[K], G[:, K], by[:j],
                                             min(best[0], nxt / (1 - ONE_FLIGHT_RTOL)),
                                             floor, memo, deadline)
            searched = True
            if stopped is not None:
                hard = min(hard, max(floor, stopped), float(rest.min()))
                why = "time limit"
                break
            if not np.isfinite(V):
                break  # every larger set of forced POIs needs at least as much
            if max(floor, V) < best[0]:
                best = (max(floor, V), t, inK, None, split)
            if V >= ms[j]:
                break  # forcing more only lengthens the flights
        if why == "time limit":
            hard = min([hard, *(lb for lb, _ in later if lb < best[0])])
            break
    return _charging_plan(inst, P, r, s, best, ent, fp, fz, fv), hard, searched, why


def _forced_bounds(ms, f, by, dsK):
    """For ``j = 3..n`` POIs forced onto the first and last flights (the ``j`` whose middle
    sorties are longest): ``max(ms[j], d(s, K), max of their f)``, a lower bound on that
    case (the other POIs' sorties, the flights' ends, each forced POI on one of them)."""
    n = len(by)
    pref = np.maximum.accumulate(f[by])
    return np.maximum(np.maximum(ms[3:n + 1], dsK), pref[2:n])


def _charging_plan(inst, P, r, s, best, ent, fp, fz, fv):
    """The plan of :func:`_charging`'s best case: ``(U, points, pairs, first, last, need)``."""
    S = np.asarray(inst.stations, float)
    n = len(P)
    _, t, inK, off, split = best
    ep, ea, eb, ev = ent
    m = _best_in(ep, ea, eb, ev, inK, n)
    sel = inK[ea] & inK[eb]
    ep, ea, eb, ev = ep[sel], ea[sel], eb[sel], ev[sel]
    by = np.lexsort((ev, ep))
    firsts = by[np.r_[True, np.diff(ep[by]) != 0]] if len(by) else by  # none: all on s's
    pairs = np.zeros((n, 2), np.intp)
    pairs[ep[firsts]] = np.column_stack([ea[firsts], eb[firsts]]) + 1
    need = m.copy()
    first, last = [], []
    dsK = float(np.hypot(*(S[inK] - s).T).min())
    flights = [dsK, dsK]  # an empty first or last flight: to or from K's nearest station
    if split is None:  # at most one POI on each of the first and last flights
        for e, p in enumerate(off):
            cand = np.flatnonzero((fp == p) & inK[fz])
            z = int(fz[cand[np.argmin(fv[cand])]]) + 1
            need[p] = float(fv[cand].min())
            pairs[p] = (0, z) if e == 0 else (z, 0)
            (first if e == 0 else last).append(p)
            flights[e] = need[p]
    pts = _points(inst, _nodes(inst), None, pairs)
    if split is not None:  # the searched paths: their POIs' locations along them
        K = np.flatnonzero(inK)
        for e, (A, res) in enumerate(split):
            z = int(K[res.end])
            if not A:
                continue
            idx = np.array(sorted(A), np.intp)
            loc, seq = _path_points(P[idx], r[idx], np.vstack([s, res.turns, S[z]]))
            pts[idx] = loc
            along = idx[seq]
            length = _polyline(np.vstack([s, loc[seq], S[z]]))
            need[idx] = length
            flights[e] = length
            pairs[idx] = (0, z + 1) if e == 0 else (z + 1, 0)
            if e == 0:
                first = along.tolist()
            else:
                last = along[::-1].tolist()
    mid = np.setdiff1d(np.arange(n), first + last)
    U = max([t, *flights, *(m[mid].tolist())])
    return U, pts, pairs, first, last, need


def _leg_graph(inst):
    """The graph of the leg model's proof: nodes ``0..k-1`` the stations, ``k..k+n-1`` the
    disks; ``W`` the weights (point-point ``|xy|``, point-disk ``max(0, |xp| - r_p)``,
    disk-disk ``max(0, |pq| - r_p - r_q)``: the least distance between a point of one and a
    point of the other) and ``hs`` the weights from ``s`` to every node."""
    P, R = inst.pois, inst.radii
    S = np.asarray(inst.stations, float).reshape(-1, 2)
    s = np.asarray(inst.start, float)
    dSD = np.maximum(distance_matrix(S, P) - R[None, :], 0.0)
    dDD = np.maximum(distance_matrix(P) - R[:, None] - R[None, :], 0.0)
    W = np.block([[distance_matrix(S), dSD], [dSD.T, dDD]])
    hs = np.r_[np.hypot(*(S - s).T), np.maximum(np.hypot(*(P - s).T) - R, 0.0)]
    return W, hs


def _leg_value(inst):
    """``B*`` of the leg model, the node ``k0`` the walk starts from and the minimum
    spanning tree of :func:`_leg_graph` (``(a, b)`` edge arrays)."""
    W, hs = _leg_graph(inst)
    k = inst.k
    V = len(W)
    a, b = _prim(W)
    beta = _tree_minimax(V, a, b, W[a, b], k)              # from disk 0, s excluded
    b1 = float(beta[k:].max())
    val = np.maximum(hs, beta)
    k0 = int(np.argmin(val))
    return max(b1, float(val[k0])), k0, (a, b), W


@numba.njit(cache=True)
def _prim_edges(W):
    V = W.shape[0]
    a = np.empty(max(V - 1, 0), np.int64)
    b = np.empty(max(V - 1, 0), np.int64)
    done = np.zeros(V, np.bool_)
    best = W[0].copy()
    frm = np.zeros(V, np.int64)
    done[0] = True
    for e in range(V - 1):
        j, bj = -1, np.inf
        for x in range(V):
            if not done[x] and best[x] < bj:
                j, bj = x, best[x]
        done[j] = True
        a[e], b[e] = frm[j], j
        for x in range(V):
            if not done[x] and W[j, x] < best[x]:
                best[x], frm[x] = W[j, x], j
    return a, b


def _prim(W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A minimum spanning tree of the complete graph ``W`` (dense Prim, ``O(V^2)``):
    its edges as two index arrays."""
    a, b = _prim_edges(np.ascontiguousarray(W, dtype=float))
    return a.astype(np.intp), b.astype(np.intp)


def _tree_minimax(V, a, b, w, root):
    """Minimax edge from ``root`` to every node along the tree with edges ``(a, b, w)``."""
    adj = [[] for _ in range(V)]
    for x, y, z in zip(a.tolist(), b.tolist(), np.asarray(w).tolist(), strict=True):
        adj[x].append((y, z))
        adj[y].append((x, z))
    beta = np.full(V, np.inf)
    beta[root] = 0.0
    stack = [root]
    while stack:
        x = stack.pop()
        for y, z in adj[x]:
            if beta[y] == np.inf:
                beta[y] = max(beta[x], z)
                stack.append(y)
    return beta


def _closest(inst, R, u, v):
    """The points of nodes ``u`` and ``v`` (stations ``< k``, then disks of radii ``R``)
    realising their weight of :func:`_leg_graph`; ``v = -1`` stands for ``s``.
    Symmetric: the pair for ``(v, u)`` is the same two points swapped."""
    k = inst.k
    P = inst.pois

    def where(x):
        if x < 0:
            return np.asarray(inst.start, float), 0.0
        if x < k:
            return np.asarray(inst.stations[x], float), 0.0
        return P[x - k], float(R[x - k])

    if v >= 0 and v < u:
        b, a = _closest(inst, R, v, u)
        return a, b
    (cu, ru), (cv, rv) = where(u), where(v)
    d = cv - cu
    L = float(np.hypot(*d))
    if L <= ru + rv:          # the two sets meet: one common point for both
        if L == 0:
            return cu.copy(), cu.copy()
        q = cu + d * (min(ru, L) / L)
        return q, q.copy()
    return cu + d * (ru / L), cv - d * (rv / L)


def _leg_chain(inst, B_star: float, k0: int, edges, W, fly: float) -> Sorties:
    """The leg model's plan at ``fly >= B*`` (see :func:`_leg`): the tree's edges
    ``<= B*`` that join the disks, pruned of station leaves, walked depth first from
    ``k0``; every passage through a disk is a chain of new locations along the segment
    from the point the walk enters it to the point it leaves (steps ``<= fly``); then
    locations whose POIs another location serves are dropped where their two
    neighbours are within ``fly`` of each other (a direct leg, never longer)."""
    k, n = inst.k, inst.n
    V = k + n
    R = _radii(inst)
    a, b = edges
    lim = B_star * (1 + 1e-12)
    keep_e = W[a, b] <= lim
    adj = [set() for _ in range(V)]
    for x, y in zip(a[keep_e].tolist(), b[keep_e].tolist(), strict=True):
        adj[x].add(y)
        adj[y].add(x)
    # the component of k0 holds every disk (their minimax from disk 0 and k0's are <= B*);
    # station leaves other than k0 carry no disk: pruned
    leaves = [x for x in range(k) if len(adj[x]) <= 1 and x != k0]
    while leaves:
        x = leaves.pop()
        for y in adj[x]:
            adj[y].discard(x)
            if y < k and y != k0 and len(adj[y]) <= 1:
                leaves.append(y)
        adj[x] = set()
    # the depth-first closed walk from k0, children nearest first
    walk = [k0]
    stack = [(k0, -1, None)]
    while stack:
        x, parent, it = stack[-1]
        if it is None:
            kids = sorted((y for y in adj[x] if y != parent), key=lambda y: W[x, y])
            it = iter(kids)
            stack[-1] = (x, parent, it)
        y = next(it, None)
        if y is None:
            stack.pop()
            if stack:
                walk.append(stack[-1][0])
            continue
        walk.append(y)
        stack.append((y, x, None))
    # the walk's points: s, then for each visit its entry and exit points, then s
    pts, node_of = [np.asarray(inst.start, float)], [-1]
    T = len(walk)
    for t, x in enumerate(walk):
        enter = _closest(inst, R, x, walk[t - 1] if t else -1)[0]
        leave = _closest(inst, R, x, walk[t + 1] if t < T - 1 else -1)[0]
        if x < k:
            pts.append(np.asarray(inst.stations[x], float))
            node_of.append(x)
            continue
        m = int(math.ceil(float(np.hypot(*(leave - enter))) / fly)) if fly > 0 else 0
        for j in range(m + 1):
            pts.append(enter + (leave - enter) * (j / max(m, 1)))
            node_of.append(x)
            if m == 0:
                break
    pts.append(np.asarray(inst.start, float))
    node_of.append(-1)
    pts = np.array(pts)
    node_of = np.array(node_of)
    return _leg_drop(inst, B_star, pts, node_of, fly)


def _leg_drop(inst, B_star, pts, node_of, fly) -> Sorties:
    """Locations of the walk ``pts`` (``node_of >= k``), the redundant ones dropped."""
    k = inst.k
    P, R = inst.pois, inst.radii
    loc = np.flatnonzero(node_of >= k)
    X = pts[loc]
    covers = distance_matrix(X, P) <= R[None, :] * (1 + 1e-12)
    covers[np.arange(len(loc)), node_of[loc] - k] = True   # its own disk, whatever rounding
    count = covers.sum(axis=0)
    # the route: s, locations and stations; a location's neighbours on it are waypoints
    alive = np.ones(len(pts), bool)
    prev = np.arange(len(pts)) - 1
    nxt = np.arange(len(pts)) + 1
    changed = True
    while changed:
        changed = False
        for j, w in enumerate(loc):
            if not alive[w] or not (count[covers[j]] >= 2).all():
                continue
            u, v = prev[w], nxt[w]
            if np.hypot(*(pts[v] - pts[u])) > fly:
                continue
            alive[w] = False
            count[covers[j]] -= 1
            nxt[u], prev[v] = v, u
            changed = True
    kept = np.flatnonzero(alive[loc])
    Xk, ck = X[kept], covers[kept]
    # each POI to the nearest kept location that serves it
    D = np.where(ck, distance_matrix(Xk, P), np.inf)
    assignment = D.argmin(axis=0).astype(np.intp)
    route = np.flatnonzero(alive)
    seg = np.hypot(*np.diff(pts[route], axis=0).T)
    pos = np.flatnonzero(node_of[route] >= k)
    need = np.maximum(seg[pos - 1], seg[pos])
    order = np.r_[0, np.arange(1, len(kept) + 1), 0].astype(np.intp)
    return Sorties(budget=float(B_star), points=Xk, pairs=np.full((len(kept), 2), -1, np.intp),
                   nodes=_nodes(inst), need=need, order=order, lower=float(B_star),
                   assignment=assignment)


def _leg(inst, deadline: Deadline, fly: float | None = None) -> Sorties:
    """Leg model: ``B*`` and the chain plan flying at ``max(B*, fly)``.

    A plan's route ``s, w_1, ..., w_M, s`` passes stations and service locations, each
    location inside some POI's disk; the leg router relays through stations only (never
    ``s``, which the route leaves once and reaches once).  Map each ``w_i`` to its station
    or to a disk holding it; consecutive ones are joined in the graph :func:`_leg_graph`
    by an edge no longer than their segment (the weights are least distances), so at
    budget ``B`` all of them lie in one component ``K`` of that graph's edges ``<= B``
    (stations and disks, without ``s``), every disk is in ``K`` (a disk holding a
    location mapped elsewhere meets that disk: weight 0), and ``w_1`` gives a node of
    ``K`` within ``B`` of ``s``.  Conversely, when such a ``K`` exists the chain plan of
    :func:`_leg_chain` flies at ``B``.  With ``beta(x)`` the minimax edge from disk 0 to
    node ``x`` (read off a minimum spanning tree),
    ``B* = max(max_p beta(D_p), min_x max(d(s, x), beta(x)))``.
    """
    B_star, k0, edges, W = _leg_value(inst)
    fly = B_star if fly is None or fly < B_star else float(fly)
    if fly <= 0:
        fly = float(inst.budget)  # B* = 0 (s in a chain of overlapping disks): any B > 0
    return _leg_chain(inst, B_star, k0, edges, W, fly)
