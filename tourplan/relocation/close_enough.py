"""Relocation method ``"cetsp"``: a close-enough TSP heuristic for the whole problem.

Without an energy limit, choosing the service locations and the tour together is
the close-enough travelling salesman problem (CETSP): a closed tour from the
start ``s`` that meets the disk of radius ``r_i`` around every POI ``i``.  This
method ignores the cover's locations and solves that problem directly:

turn points (block coordinate descent)
    The tour is the start, then a sequence of *active* disks with one turn
    point ``q`` in each, then the start.  For a fixed sequence the shortest
    tour is a second-order cone programme; it is solved by block coordinate
    descent (BCD): each turn point in turn is moved to the point of its disk
    that minimises ``|p_prev q| + |q p_next|`` with its two neighbours fixed,
    which has a closed form when the segment ``p_prev p_next`` meets the disk
    (its point nearest the centre) and is otherwise a one-dimensional
    minimisation on the disk's boundary arc between the directions of the two
    neighbours (safeguarded Newton on the angle).  Every step shortens the tour;
    sweeps (alternately forwards and backwards) run until the tour gains less
    than a relative ``1e-10``.
passive disks
    A disk that the tour meets anyway needs no turn point: an active disk met
    by the segment between its two neighbours is dropped from the sequence,
    and a passive disk that a move leaves unmet is inserted where its exact
    insertion cost (the best point of the disk between the two ends of a
    segment) is least.  A tour is only accepted when it meets every disk.
order moves
    2-opt on the turn points (each joined to the turn points of its disk's 12
    nearest disks), and a disk Or-opt: an active disk is
    removed (gaining ``|a q| + |q b| - |a b|``) and re-inserted at its cheapest
    position among the segments next to its 12 nearest disks, with the exact
    disk insertion cost (kept only when every passive disk stays met), and a chain
    Or-opt: 2 to :data:`SEGMENT_OR_OPT` consecutive turn points moved, as they are
    or reversed, next to the disks nearest either end (turn points fixed, kept only
    when every passive disk stays met); each round of moves is followed by the BCD
    and the repair of unmet disks.  Don't-look
    bits: a disk is marked when its neighbours in the sequence change, the BCD,
    2-opt and Or-opt start from marked disks only, and a local optimum clears
    the marks, so the local search after a perturbation costs in proportion to
    what it changed.
starts
    The disks in the order of an iterated 2-opt + Or-opt tour over their
    centres (:func:`tourplan.tour.local_search.improve`, 30 % of the time at
    most), and, as the relocation method, the input cover's locations as turn
    points (each inside the disk of the POI it serves farthest away), ordered
    the same way (a location on its disk's boundary, as an ILP cover's are, is
    pulled into the shrunk disk); the search continues from the shorter.
iterated local search
    Until the time limit (or ``iterations``): a perturbation (ruin and
    recreate: a random disk and its nearest active disks are made passive and
    re-inserted at their cheapest positions; or a double bridge on the
    sequence), the local search above, and acceptance when the tour is shorter
    (back to the best tour after ``patience`` failures).  While at least 20 %
    of the disks are active (small radii: the order is nearly a TSP's), every
    25th iteration re-orders the turn points by the tour method's iterated
    local search instead (half as often after each such step that gains
    nothing).
restarts (diversification)
    The search sticks in deep local optima (on the paper's n = 200 more time
    alone gains nothing), so a search whose best has not improved for
    :data:`STALL` perturbations ends and a new one starts from the best tour so
    far with a spatial cluster ruined: the active disks among the
    :data:`BIG_RUIN` share of all disks nearest a random one lose their turn
    points and are re-inserted (far larger than a perturbation's ruin; fresh
    tours of the centres, tried too, mostly fell back into the same optima).
    The searches share the time and ``iterations``; the best tour is kept.
    Deterministic for a given ``seed`` when ``iterations`` bounds the search
    rather than the clock.
workers (both cores)
    Under a time limit, :data:`WORKERS` such chains of searches run at once in
    threads, each on its own seed (the numba kernels release the GIL); the
    shortest tour is kept and the others' are alternatives (below).  Without a
    time limit one chain runs (``workers=`` asks for more: each then makes up to
    ``iterations`` perturbations, still deterministic).
polish
    The descent can stall where consecutive turn points meet (it moves one at
    a time); at the end the SOCP of the best sequence is solved with Clarabel
    (:func:`sequence_socp`) and the search resumes from its points when they
    are shorter.

Service locations are the turn points, plus, for passive disks that no turn
point is within ``r_i`` of, a few points on the segments that cross them (the
fewest points stabbing their intervals on the segment, which are collinear and
add no length): every POI is assigned a location within its radius.  Radii may
be one per POI (``inst.radius`` broadcast to ``(n,)``).

In the leg model (a leg longer than ``B`` is routed through stations, and cannot
be when an end has no station within ``B``), a long leg gets service stops on it
inside the disks of POIs it crosses, so that every part is within ``B`` at no
added length (:func:`split_long_legs`), and a leg from a location with no station
within ``B`` gets a stop off it, in a POI's disk with a station near
(:func:`bridge_remote_legs`); each stop serves a POI another location served too.
A leg the stations still route with a detour gets a stop in a POI's disk within ``B``
of both its ends where that is shorter (:func:`detour_stops`; that POI's own location
leaves the tour when it served only it).

Under an energy model the result goes to the energy stage as usual (the leg
model routes detours to stations on the chosen locations and order); with
stations, the best tours of up to :data:`ALTERNATIVES` other searches (within
:data:`ALTERNATIVE_SLACK` of the shortest) are routed too and the tour that
routes shortest is kept (a detour is not in the tour length).  When a
per-segment model cannot route the tour, or routes the input's relocation
shorter, the SOCP relocation of the input (``"socp"``) is returned instead.

References
----------
J. Mennell, "Heuristics for solving three routing problems: close-enough
traveling salesman problem, close-enough vehicle routing problem,
sequence-dependent team orienteering problem", PhD thesis, University of
Maryland, 2009.
W. P. Coutinho, R. Q. do Nascimento, A. A. Pessoa, A. Subramanian, "A
branch-and-bound algorithm for the close-enough traveling salesman problem",
INFORMS J. Comput. 28(4), 2016.
Z. Lei, J.-K. Hao, "A memetic algorithm for the close-enough traveling salesman
problem", Applied Soft Computing 153, 2024.
E. G. Birgin, E. Ertel, M. Matos, block coordinate descent methods for the
CETSP (ILS-BCD, MA-CETSP-BCD), 2026.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..cores import usable_cores
from ..deadline import Deadline
from ..energy.leg import hop_limit, route_legs
from ..errors import InfeasibleError
from ..models import MODELS as ENERGY_MODELS
from ..results import RelocateResult, Status, Stopwatch
from .socp import EUCLIDEAN

__all__ = ["solve_cetsp", "CetspTour", "best_point", "sequence_length", "bcd", "sequence_socp",
           "locations_of", "split_long_legs", "bridge_remote_legs", "detour_stops",
           "RADIUS_SHRINK"]

RADIUS_SHRINK = 1e-9
"""Relative amount by which every radius is shrunk while optimising (rounding margin)."""
COVER_SLACK = 1e-9  # relative: a cover location this far outside a POI's radius still covers it
_EPS = 1e-12
_NEIGH = 12
BCD_RTOL = 1e-7  # the descent stops when a sweep gains less (the final SOCP is exact)
STALL = 150  # a search whose best has not improved for this many perturbations restarts
RESTART_SHARE = 0.1  # of the time left, at most, for a restart's centres' tour
RESTART_KICKS = 20  # kicks per disk of a restart's centres' tour
BIG_RUIN = 0.2  # a restart ruins the disks in this share of all nearest a random one
FRESH_EVERY = 0  # ... except every so many, which start from a new centres' tour (0: never)
ALTERNATIVES = 4  # other searches' tours the relocation routes when stations add detours
ALTERNATIVE_SLACK = 0.01  # ... those at most this much (relative) longer than the best
TSP_MIN_SHARE = 0.2  # the TSP re-orders only while this share of the disks is active
TSP_EVERY = 25  # the order is re-optimised as a TSP every so many iterations (at first)
TSP_BACKOFF = 2  # ... and that many times less often after each that gains nothing
REORDER_KICKS = 5  # kicks per turn point of the TSP re-order
RUIN_MAX = 8  # most neighbours of the random disk that lose their turn points
INITIAL_SHARE = 0.3  # of the time left, at most, for the centres' tour
REPAIR_ROUNDS = 4  # descent, drop and insert rounds per repair before insertions only
ACCEPT = 0.0  # a perturbed tour within this relative margin of the best is accepted
DOUBLE_BRIDGE = 0.3  # share of the perturbations that are double bridges
DB_WINDOW = 0  # a double bridge's three cuts within this many positions (0: anywhere)
BCD_MOVE = 1e-6  # a turn point that moves more than this (times its radius) re-tries its neighbours
BCD_SWEEPS = 30  # most sweeps per descent in the search (the final SOCP is exact)
_SOCP_TOL = 1e-9  # relative tolerance of the SOCP bound
WORKERS = 2  # independent searches run at once under a time limit (threads; at most the cores)
WORKER_SEED_STRIDE = 7919  # search w > 0 runs on seed + w * this
PARALLEL_MIN_N = 30  # below this many disks one search (the perturbation cap ends it early)
CHAINS = 1  # independent chains of searches each worker runs in turn (default)
INITIAL_MOVES = "2-opt+or-opt"  # the local-search moves of the centres' and the stops' tours
REORDER_MOVES = "2-opt+or-opt"  # ... and of the TSP re-order of the turn points
SEGMENT_OR_OPT = 3  # longest chain of turn points an Or-opt move carries (1: single disks only)


# ---------------------------------------------------------------------------
# numba kernels: points in disks


@numba.njit(cache=True, nogil=True)
def _best_point(ax, ay, bx, by, cx, cy, r):
    """min over q in disk(c, r) of |a q| + |q b|: (value, qx, qy)."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0
    if L2 > 0.0:
        t = ((cx - ax) * dx + (cy - ay) * dy) / L2
        t = min(1.0, max(0.0, t))
    px, py = ax + t * dx, ay + t * dy
    if math.hypot(px - cx, py - cy) <= r:
        return math.sqrt(L2), px, py
    ta = math.atan2(ay - cy, ax - cx)
    tb = math.atan2(by - cy, bx - cx)
    delta = tb - ta
    while delta > math.pi:
        delta -= 2.0 * math.pi
    while delta <= -math.pi:
        delta += 2.0 * math.pi
    lo, hi, s = 0.0, 1.0, 0.5
    for _ in range(60):
        th = ta + s * delta
        ex, ey = math.cos(th), math.sin(th)
        qx, qy = cx + r * ex, cy + r * ey
        ux, uy = qx - ax, qy - ay
        vx, vy = qx - bx, qy - by
        ha = max(math.hypot(ux, uy), 1e-300)
        hb = max(math.hypot(vx, vy), 1e-300)
        da = r * (-ux * ey + uy * ex) / ha
        db = r * (-vx * ey + vy * ex) / hb
        g = (da + db) * delta
        h2 = ((r * r - r * (ux * ex + uy * ey)) / ha - da * da / ha
              + (r * r - r * (vx * ex + vy * ey)) / hb - db * db / hb) * delta * delta
        if g > 0.0:
            hi = s
        else:
            lo = s
        if h2 > 0.0:
            sn = s - g / h2
            if not (lo < sn < hi):
                sn = 0.5 * (lo + hi)
        else:
            sn = 0.5 * (lo + hi)
        if abs(sn - s) < 1e-13 or hi - lo < 1e-13:
            s = sn
            break
        s = sn
    th = ta + s * delta
    qx, qy = cx + r * math.cos(th), cy + r * math.sin(th)
    return math.hypot(qx - ax, qy - ay) + math.hypot(bx - qx, by - qy), qx, qy


@numba.njit(cache=True, nogil=True)
def _seg_dist(ax, ay, bx, by, cx, cy):
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0
    if L2 > 0.0:
        t = ((cx - ax) * dx + (cy - ay) * dy) / L2
        t = min(1.0, max(0.0, t))
    return math.hypot(ax + t * dx - cx, ay + t * dy - cy)


@numba.njit(cache=True, nogil=True)
def _insert_lb(ax, ay, bx, by, cx, cy, r):
    """A lower bound on min over q in disk(c, r) of |a q| + |q b| - |a b| (cheap).

    A point at distance h from the line through a and b has |a q| + |q b| >=
    sqrt(|a b|^2 + 4 h^2), and every point of the disk is at least (distance of c
    from the line) - r from it."""
    dx, dy = bx - ax, by - ay
    L = math.hypot(dx, dy)
    if L <= 0.0:
        return 2.0 * max(0.0, math.hypot(cx - ax, cy - ay) - r)
    h = abs(dx * (cy - ay) - dy * (cx - ax)) / L - r
    if h <= 0.0:
        return 0.0
    return 4.0 * h * h / (math.sqrt(L * L + 4.0 * h * h) + L)


@numba.njit(cache=True, nogil=True)
def _px(P, k, i, dep):
    if i < 0 or i >= k:
        return dep[0], dep[1]
    return P[i, 0], P[i, 1]


@numba.njit(cache=True, nogil=True)
def _length(P, k, dep):
    if k == 0:
        return 0.0
    s = math.hypot(P[0, 0] - dep[0], P[0, 1] - dep[1])
    for i in range(k - 1):
        s += math.hypot(P[i + 1, 0] - P[i, 0], P[i + 1, 1] - P[i, 1])
    s += math.hypot(P[k - 1, 0] - dep[0], P[k - 1, 1] - dep[1])
    return s


@numba.njit(cache=True, nogil=True)
def _bcd(seq, k, P, C, R, dep, max_sweeps, rtol, mark, move_tol=BCD_MOVE):
    """Block coordinate descent on the turn points of seq[:k]; returns the length.

    Only the points of marked disks (``mark[d]``: its neighbours changed) are moved at
    first; a point that moves marks its own disk and its two neighbours."""
    cur = _length(P, k, dep)
    if k == 0:
        return cur
    dirty = np.empty(k, dtype=np.bool_)
    for i in range(k):
        dirty[i] = mark[seq[i]]
    for sweep in range(max_sweeps):
        gain = 0.0
        for jj in range(k):
            i = jj if sweep % 2 == 0 else k - 1 - jj
            if not dirty[i]:
                continue
            dirty[i] = False
            ax, ay = _px(P, k, i - 1, dep)
            bx, by = _px(P, k, i + 1, dep)
            d = seq[i]
            old = math.hypot(P[i, 0] - ax, P[i, 1] - ay) + math.hypot(bx - P[i, 0], by - P[i, 1])
            val, qx, qy = _best_point(ax, ay, bx, by, C[d, 0], C[d, 1], R[d])
            if val < old - 1e-15 * (1.0 + old):
                gain += old - val
                moved = math.hypot(qx - P[i, 0], qy - P[i, 1])
                P[i, 0], P[i, 1] = qx, qy
                if moved > move_tol * R[d]:
                    mark[d] = True
                    if i > 0:
                        dirty[i - 1] = True
                        mark[seq[i - 1]] = True
                    if i < k - 1:
                        dirty[i + 1] = True
                        mark[seq[i + 1]] = True
        cur -= gain
        if gain <= rtol * cur:
            break
    return _length(P, k, dep)


# ---------------------------------------------------------------------------
# numba kernels: the sequence (insert, drop, repair)


@numba.njit(cache=True, nogil=True)
def _mark_around(seq, k, mark, lo, hi):
    """Mark the disks at positions lo - 1 .. hi + 1 (those in range)."""
    for t in range(max(lo - 1, 0), min(hi + 2, k)):
        mark[seq[t]] = True


@numba.njit(cache=True, nogil=True)
def _insert_at(seq, k, P, j, d, qx, qy, mark):
    for t in range(k, j, -1):
        seq[t] = seq[t - 1]
        P[t, 0], P[t, 1] = P[t - 1, 0], P[t - 1, 1]
    seq[j] = d
    P[j, 0], P[j, 1] = qx, qy
    _mark_around(seq, k + 1, mark, j, j)
    return k + 1


@numba.njit(cache=True, nogil=True)
def _remove_at(seq, k, P, i, mark):
    for t in range(i, k - 1):
        seq[t] = seq[t + 1]
        P[t, 0], P[t, 1] = P[t + 1, 0], P[t + 1, 1]
    _mark_around(seq, k - 1, mark, i, i - 1)
    return k - 1


@numba.njit(cache=True, nogil=True)
def _cheapest(P, k, C, R, dep, d):
    """Cheapest segment j (between points j-1 and j) to insert disk d: (cost, j, qx, qy)."""
    best, bj, bx_, by_ = np.inf, 0, 0.0, 0.0
    for j in range(k + 1):
        ax, ay = _px(P, k, j - 1, dep)
        bx, by = _px(P, k, j, dep)
        if _insert_lb(ax, ay, bx, by, C[d, 0], C[d, 1], R[d]) >= best:
            continue
        val, qx, qy = _best_point(ax, ay, bx, by, C[d, 0], C[d, 1], R[d])
        c = val - math.hypot(bx - ax, by - ay)
        if c < best:
            best, bj, bx_, by_ = c, j, qx, qy
    return best, bj, bx_, by_


@numba.njit(cache=True, nogil=True)
def _positions(seq, k, pos):
    """``pos`` with ``pos[seq[t]] = t`` for the first ``k`` turn points (the inverse of
    ``seq[:k]``; other entries as they were); returns ``pos``."""
    for t in range(k):
        pos[seq[t]] = t
    return pos


@numba.njit(cache=True, nogil=True)
def _unmet(seq, k, P, C, R, active, dep, hint):
    """Passive disks not met by the tour.

    ``hint[d]``: the disk whose turn point ends a segment that met d last time (``n``:
    the segment back to the start), so that insertions and removals elsewhere in the
    sequence leave it valid; the segments next to it are tried first."""
    n = len(C)
    out = np.empty(n, dtype=np.int64)
    pos = _positions(seq, k, np.full(n + 1, -1, dtype=np.int64))
    pos[n] = k
    m = 0
    for d in range(n):
        if active[d]:
            continue
        cx, cy, r = C[d, 0], C[d, 1], R[d]
        h = hint[d]
        if h >= 0 and pos[h] >= 0:
            found = False
            j0 = pos[h]
            for j in (j0, j0 - 1, j0 + 1):
                if 0 <= j <= k:
                    ax, ay = _px(P, k, j - 1, dep)
                    bx, by = _px(P, k, j, dep)
                    if _seg_dist(ax, ay, bx, by, cx, cy) <= r:
                        hint[d] = seq[j] if j < k else n
                        found = True
                        break
            if found:
                continue
        met = False
        for j in range(k + 1):
            ax, ay = _px(P, k, j - 1, dep)
            bx, by = _px(P, k, j, dep)
            if _seg_dist(ax, ay, bx, by, cx, cy) <= r:
                hint[d] = seq[j] if j < k else n
                met = True
                break
        if not met:
            out[m] = d
            m += 1
    return out[:m]


@numba.njit(cache=True, nogil=True)
def _met_any(P, k, C, R, dep, d):
    for j in range(k + 1):
        ax, ay = _px(P, k, j - 1, dep)
        bx, by = _px(P, k, j, dep)
        if _seg_dist(ax, ay, bx, by, C[d, 0], C[d, 1]) <= R[d]:
            return True
    return False


@numba.njit(cache=True, nogil=True)
def _drop(seq, k, P, C, R, active, dep, keep, mark):
    """Drop active disks met by the segment between their neighbours, unless a passive
    disk that only their two segments meet would be left unmet, or ``keep[d]`` (a disk
    this repair inserted: dropping it again would cycle)."""
    n = len(C)
    i = 0
    while i < k and k > 1:
        d = seq[i]
        if keep[d]:
            i += 1
            continue
        ax, ay = _px(P, k, i - 1, dep)
        bx, by = _px(P, k, i + 1, dep)
        if _seg_dist(ax, ay, bx, by, C[d, 0], C[d, 1]) > R[d]:
            i += 1
            continue
        qx, qy = P[i, 0], P[i, 1]
        ok = True
        for e in range(n):
            if active[e]:
                continue
            cx, cy, r = C[e, 0], C[e, 1], R[e]
            if _seg_dist(ax, ay, bx, by, cx, cy) <= r:
                continue
            if (_seg_dist(ax, ay, qx, qy, cx, cy) > r and _seg_dist(qx, qy, bx, by, cx, cy) > r):
                continue
            met = False  # e relies on d's segments: is another segment meeting it?
            for j in range(k + 1):
                if j == i or j == i + 1:
                    continue
                sx, sy = _px(P, k, j - 1, dep)
                tx, ty = _px(P, k, j, dep)
                if _seg_dist(sx, sy, tx, ty, cx, cy) <= r:
                    met = True
                    break
            if not met:
                ok = False
                break
        if ok:
            active[d] = False
            k = _remove_at(seq, k, P, i, mark)
        else:
            i += 1
    return k


@numba.njit(cache=True, nogil=True)
def _repair(seq, k, P, C, R, active, dep, hint, rounds, mark):
    """BCD, drops and insertions of unmet disks until stable; ends with every disk met.

    A disk inserted here is not dropped again in the same call: where the best tour
    touches a disk's boundary, dropping it, straightening its neighbours and inserting
    it again would otherwise repeat until ``rounds`` ran out."""
    keep = np.zeros(len(C), dtype=np.bool_)
    for _ in range(rounds):
        _bcd(seq, k, P, C, R, dep, BCD_SWEEPS, BCD_RTOL, mark)
        k0 = k
        k = _drop(seq, k, P, C, R, active, dep, keep, mark)
        dropped = k != k0
        un = _unmet(seq, k, P, C, R, active, dep, hint)
        for d in un:
            if k == 0:
                q = C[d]
                k = _insert_at(seq, k, P, 0, d, q[0], q[1], mark)
            else:
                _, j, qx, qy = _cheapest(P, k, C, R, dep, d)
                k = _insert_at(seq, k, P, j, d, qx, qy, mark)
            active[d] = True
            keep[d] = True
        if not dropped and len(un) == 0:
            return k
    _bcd(seq, k, P, C, R, dep, BCD_SWEEPS, BCD_RTOL, mark)
    while True:  # insertions only, until every disk is met (at most n of them)
        un = _unmet(seq, k, P, C, R, active, dep, hint)
        if len(un) == 0:
            return k
        for d in un:
            if _met_any(P, k, C, R, dep, d):
                continue
            _, j, qx, qy = _cheapest(P, k, C, R, dep, d)
            k = _insert_at(seq, k, P, j, d, qx, qy, mark)
            active[d] = True


# ---------------------------------------------------------------------------
# numba kernels: order moves


@numba.njit(cache=True, nogil=True)
def _reverse(seq, P, pos, lo, hi, k, mark):
    _mark_around(seq, k, mark, lo, lo)
    _mark_around(seq, k, mark, hi, hi)
    while lo < hi:
        a, b = seq[lo], seq[hi]
        seq[lo], seq[hi] = b, a
        pos[b], pos[a] = lo, hi
        t0, t1 = P[lo, 0], P[lo, 1]
        P[lo, 0], P[lo, 1] = P[hi, 0], P[hi, 1]
        P[hi, 0], P[hi, 1] = t0, t1
        lo += 1
        hi -= 1


@numba.njit(cache=True, nogil=True)
def _two_opt_nb(seq, k, P, dep, neigh, mark):
    """2-opt on the turn points with the disks' neighbour lists; True if it moved."""
    n = len(neigh)
    pos = _positions(seq, k, np.full(n, -1, dtype=np.int64))
    moved = False
    improved = True
    rounds = 0
    while improved and rounds < 1000:
        improved = False
        rounds += 1
        for i in range(k):
            if not mark[seq[i]]:  # don't-look bit: nothing changed next to it
                continue
            ax, ay = P[i, 0], P[i, 1]
            for side in range(2):
                o = i + 1 if side == 0 else i - 1  # the successor, then the predecessor
                bx, by = _px(P, k, o, dep)
                dab = math.hypot(bx - ax, by - ay)
                for e in neigh[seq[i]]:
                    c = pos[e]
                    if c < 0 or c == i or c == o:
                        continue
                    cx, cy = P[c, 0], P[c, 1]
                    dac = math.hypot(cx - ax, cy - ay)
                    if dac >= dab:
                        continue
                    dd = c + 1 if side == 0 else c - 1
                    if dd == i:
                        continue
                    ex, ey = _px(P, k, dd, dep)
                    gain = dab + math.hypot(ex - cx, ey - cy) - dac - math.hypot(ex - bx, ey - by)
                    if gain <= 1e-10 * (1.0 + dab):
                        continue
                    if side == 0:
                        if c > i:
                            _reverse(seq, P, pos, i + 1, c, k, mark)
                        else:
                            _reverse(seq, P, pos, c + 1, i, k, mark)
                    else:
                        if c < i:
                            _reverse(seq, P, pos, c, i - 1, k, mark)
                        else:
                            _reverse(seq, P, pos, i, c - 1, k, mark)
                    improved = True
                    moved = True
                    break
                if improved:
                    break
    return moved


@numba.njit(cache=True, nogil=True)
def _disk_or_opt(seq, k, P, C, R, active, dep, neigh, hint, mark):
    """Move single active disks to cheaper positions (exact disk insertion cost).

    A move is kept only when every passive disk is still met afterwards: moving a
    turn point away can leave disks its old segments crossed unmet, and inserting
    them again costs more than the move gained."""
    n = len(C)
    pos = _positions(seq, k, np.full(n, -1, dtype=np.int64))
    seq0 = seq.copy()
    P0 = P.copy()
    moved = False
    i = 0
    mark0 = mark.copy()
    while i < k:
        d = seq[i]
        if not mark[d]:  # its neighbours have not changed since it was last tried
            i += 1
            continue
        ax, ay = _px(P, k, i - 1, dep)
        bx, by = _px(P, k, i + 1, dep)
        qx0, qy0 = P[i, 0], P[i, 1]
        gain = (math.hypot(qx0 - ax, qy0 - ay) + math.hypot(bx - qx0, by - qy0)
                - math.hypot(bx - ax, by - ay))
        if gain <= 1e-10:
            mark[d] = False
            i += 1
            continue
        best, bj, bqx, bqy = gain - 1e-10 * (1.0 + gain), -1, 0.0, 0.0
        for e in neigh[d]:
            pe = pos[e]
            if pe < 0 or pe == i:
                continue
            for j in (pe, pe + 1):  # segment j is between points j-1 and j
                if j == i or j == i + 1:
                    continue
                sx, sy = _px(P, k, j - 1, dep)
                tx, ty = _px(P, k, j, dep)
                if _insert_lb(sx, sy, tx, ty, C[d, 0], C[d, 1], R[d]) >= best:
                    continue
                val, qx, qy = _best_point(sx, sy, tx, ty, C[d, 0], C[d, 1], R[d])
                c = val - math.hypot(tx - sx, ty - sy)
                if c < best:
                    best, bj, bqx, bqy = c, j, qx, qy
        if bj < 0:
            mark[d] = False
            i += 1
            continue
        seq0[:k] = seq[:k]
        P0[:k] = P[:k]
        mark0[:] = mark
        k = _remove_at(seq, k, P, i, mark)
        if bj > i:
            bj -= 1
        k = _insert_at(seq, k, P, bj, d, bqx, bqy, mark)
        # fix the two neighbours of the removed and of the inserted point
        for t in (i - 1, i, bj - 1, bj + 1):
            if 0 <= t < k:
                e = seq[t]
                sx, sy = _px(P, k, t - 1, dep)
                tx, ty = _px(P, k, t + 1, dep)
                val, qx, qy = _best_point(sx, sy, tx, ty, C[e, 0], C[e, 1], R[e])
                P[t, 0], P[t, 1] = qx, qy
        if len(_unmet(seq, k, P, C, R, active, dep, hint)) > 0:
            seq[:k] = seq0[:k]  # a passive disk lost its segment: undo
            P[:k] = P0[:k]
            mark[:] = mark0
            mark[d] = False
            i += 1
            continue
        moved = True
        _positions(seq, k, pos)
        if bj >= i:
            i += 1
    return k, moved


@numba.njit(cache=True, nogil=True)
def _segment_or_opt(seq, k, P, C, R, active, dep, neigh, hint, mark, longest):
    """Move chains of 2 to ``longest`` consecutive turn points, as they are or reversed, to
    cheaper segments next to the disks near either end (turn points fixed; the descent
    afterwards moves them).  As in :func:`_disk_or_opt`, a move is kept only when every
    passive disk is still met.  Starts at marked disks and leaves the marks set (the disk
    Or-opt after it clears them).  Returns True if it moved."""
    n = len(C)
    pos = _positions(seq, k, np.full(n, -1, dtype=np.int64))
    seq0 = seq.copy()
    P0 = P.copy()
    mark0 = mark.copy()
    idx = np.empty(k, dtype=np.int64)
    moved = False
    i = 0
    while i < k:
        if not mark[seq[i]]:
            i += 1
            continue
        applied = False
        for L in range(2, longest + 1):
            j = i + L - 1  # the chain is positions i .. j
            if j >= k:
                break
            ax, ay = _px(P, k, i - 1, dep)
            bx, by = _px(P, k, j + 1, dep)
            fx, fy = P[i, 0], P[i, 1]
            lx, ly = P[j, 0], P[j, 1]
            gain = (math.hypot(fx - ax, fy - ay) + math.hypot(bx - lx, by - ly)
                    - math.hypot(bx - ax, by - ay))
            if gain <= 1e-10 * (1.0 + gain):
                continue
            best, bt, brev = gain - 1e-10 * (1.0 + gain), -1, False
            for end in (i, j):
                for e in neigh[seq[end]]:
                    pe = pos[e]
                    if pe < 0 or (i <= pe and pe <= j):
                        continue
                    for t in (pe, pe + 1):  # segment t is between points t-1 and t
                        if i <= t and t <= j + 1:
                            continue
                        sx, sy = _px(P, k, t - 1, dep)
                        tx, ty = _px(P, k, t, dep)
                        dst = math.hypot(tx - sx, ty - sy)
                        c = math.hypot(fx - sx, fy - sy) + math.hypot(tx - lx, ty - ly) - dst
                        if c < best:
                            best, bt, brev = c, t, False
                        c = math.hypot(lx - sx, ly - sy) + math.hypot(tx - fx, ty - fy) - dst
                        if c < best:
                            best, bt, brev = c, t, True
            if bt < 0:
                continue
            seq0[:k] = seq[:k]
            P0[:k] = P[:k]
            mark0[:] = mark
            m = 0
            if bt < i:  # [0, bt) chain [bt, i) (j, k)
                for t in range(bt):
                    idx[m] = t
                    m += 1
            else:  # [0, i) (j, bt) chain [bt, k)
                for t in range(i):
                    idx[m] = t
                    m += 1
                for t in range(j + 1, bt):
                    idx[m] = t
                    m += 1
            first = m
            for u in range(L):
                idx[m] = j - u if brev else i + u
                m += 1
            if bt < i:
                for t in range(bt, i):
                    idx[m] = t
                    m += 1
                for t in range(j + 1, k):
                    idx[m] = t
                    m += 1
            else:
                for t in range(bt, k):
                    idx[m] = t
                    m += 1
            for t in range(k):
                seq[t] = seq0[idx[t]]
                P[t, 0], P[t, 1] = P0[idx[t], 0], P0[idx[t], 1]
            # the chain's new neighbours and the old neighbours it left
            _mark_around(seq, k, mark, first, first + L - 1)
            lo = i if bt > j else i + L
            _mark_around(seq, k, mark, lo - 1, lo - 1)
            if len(_unmet(seq, k, P, C, R, active, dep, hint)) > 0:
                seq[:k] = seq0[:k]  # a passive disk lost its segment: undo
                P[:k] = P0[:k]
                mark[:] = mark0
                continue
            moved = applied = True
            _positions(seq, k, pos)
            break
        if not applied:
            i += 1
    return moved


# ---------------------------------------------------------------------------
# the search (Python level)


class _State:
    __slots__ = ("seq", "k", "P", "active", "hint", "length", "mark")

    def __init__(self, seq, k, P, active, hint, length, mark=None):
        self.seq, self.k, self.P, self.active, self.hint = seq, k, P, active, hint
        self.length = length
        # mark[d]: disk d's neighbours changed since its last local moves (don't-look bits)
        self.mark = np.ones(len(active), dtype=np.bool_) if mark is None else mark

    def copy(self):
        return _State(self.seq.copy(), self.k, self.P.copy(), self.active.copy(),
                      self.hint.copy(), self.length, self.mark.copy())


class CetspTour:
    """A close-enough tour: the start, the turn points in ``order``, the start.

    Attributes
    ----------
    sequence
        Disk (POI) indices with a turn point, in tour order.
    points
        ``(k, 2)`` turn points, ``points[t]`` inside the disk ``sequence[t]``.
    length
        The closed tour's length from the start.
    alternatives
        Other searches' best tours, each a little longer (``solve_cetsp(...,
        alternatives=k)``; empty by default).
    """

    def __init__(self, sequence, points, length):
        self.sequence = np.asarray(sequence, dtype=np.intp)
        self.points = np.asarray(points, dtype=float)
        self.length = float(length)
        self.alternatives: list[CetspTour] = []


def _part(deadline, share):
    """A child deadline of ``share`` of the time left (None without a limit)."""
    if not deadline.limited:
        return None
    return deadline.child(max(share * deadline.remaining(), 1e-3))


def _radii(radius, n) -> np.ndarray:
    R = np.broadcast_to(np.asarray(radius, dtype=float), (n,)).astype(float)
    if not (np.isfinite(R).all() and (R > 0).all()):
        raise ValueError(f"radius must be finite and > 0 (one or one per POI), got {radius!r}")
    return R


def _neighbours(C, K):
    n = len(C)
    K = min(K, n - 1)
    if K <= 0:
        return np.zeros((n, 0), dtype=np.int64)
    from scipy.spatial import cKDTree
    _, idx = cKDTree(C).query(C, K + 1)
    return np.ascontiguousarray(idx[:, 1:], dtype=np.int64)


def _initial(C, R, dep, seed, deadline, share=None, kicks=None):
    """All disks in the order of a local-search tour over the centres (``kicks``: its most
    kicks, default 200 n up to 100000), then repaired."""
    from ..geometry import distance_matrix
    from ..tour.local_search import improve

    n = len(C)
    pts = np.vstack([dep, C])
    if n >= 3:
        # the centres' tour (iterated 2-opt + Or-opt): at small radii most of the answer
        kicks = min(200 * n, 100000) if kicks is None else kicks
        order = improve(distance_matrix(pts), "greedy", kicks=kicks, seed=seed,
                        time_limit=_part(deadline, INITIAL_SHARE if share is None else share),
                        moves=INITIAL_MOVES)
        seq0 = np.asarray(order[1:-1], dtype=np.int64) - 1
    else:
        seq0 = np.arange(n, dtype=np.int64)
    seq = np.zeros(n, dtype=np.int64)
    seq[:n] = seq0
    P = np.zeros((n, 2))
    P[:n] = C[seq0]
    active = np.ones(n, dtype=np.bool_)
    hint = np.full(n, -1, dtype=np.int64)
    k = _repair(seq, n, P, C, R, active, dep, hint, 50, np.ones(n, dtype=np.bool_))
    return _State(seq, k, P, active, hint, _length(P, k, dep))


def _from_stops(C, R, dep, X, reps, seed, deadline, share):
    """A tour through given stops ``X`` (each inside the disk ``reps[i]``, e.g. a cover's
    locations), ordered by the tour method's iterated local search, then repaired."""
    from ..geometry import distance_matrix
    from ..tour.local_search import improve

    n, m = len(C), len(X)
    pts = np.vstack([dep, X])
    if m >= 3:
        order = improve(distance_matrix(pts), "greedy", kicks=min(200 * m, 100000), seed=seed,
                        time_limit=_part(deadline, share), moves=INITIAL_MOVES)
        idx = np.asarray(order[1:-1], dtype=np.int64) - 1
    else:
        idx = np.arange(m, dtype=np.int64)
    seq = np.zeros(n, dtype=np.int64)
    P = np.zeros((n, 2))
    seq[:m] = np.asarray(reps, dtype=np.int64)[idx]
    P[:m] = X[idx]
    active = np.zeros(n, dtype=np.bool_)
    active[seq[:m]] = True
    hint = np.full(n, -1, dtype=np.int64)
    k = _repair(seq, m, P, C, R, active, dep, hint, 50, np.ones(n, dtype=np.bool_))
    return _State(seq, k, P, active, hint, _length(P, k, dep))


def _local(st, C, R, dep, neigh, rounds=30):
    """Order moves and repairs until the tour stops getting shorter; returns the best state."""
    best = st.copy()
    for _ in range(rounds):
        a = _two_opt_nb(st.seq, st.k, st.P, dep, neigh, st.mark)
        if SEGMENT_OR_OPT >= 2:
            a |= _segment_or_opt(st.seq, st.k, st.P, C, R, st.active, dep, neigh, st.hint,
                                 st.mark, SEGMENT_OR_OPT)
        st.k, b = _disk_or_opt(st.seq, st.k, st.P, C, R, st.active, dep, neigh, st.hint,
                               st.mark)
        st.k = _repair(st.seq, st.k, st.P, C, R, st.active, dep, st.hint, REPAIR_ROUNDS,
                       st.mark)
        st.length = _length(st.P, st.k, dep)
        if st.length < best.length - 1e-10 * best.length:
            best = st.copy()
        elif not (a or b) or st.length >= best.length:
            break
    best.mark[:] = False  # a local optimum: the next perturbation marks what it changes
    return best


def _perturb(st, C, R, dep, neigh, rng):
    st = st.copy()
    k = st.k
    if k >= 8 and rng.random() < DOUBLE_BRIDGE:
        # double bridge on the sequence: A B C D -> A C B D
        if DB_WINDOW and k > DB_WINDOW + 2:
            o = int(rng.integers(1, k - DB_WINDOW))
            i, j, l = o + np.sort(rng.choice(np.arange(0, DB_WINDOW), size=3, replace=False))
        else:
            i, j, l = np.sort(rng.choice(np.arange(1, k), size=3, replace=False))
        idx = np.concatenate([np.arange(0, i), np.arange(j, l), np.arange(i, j), np.arange(l, k)])
        st.seq[:k] = st.seq[idx]
        st.P[:k] = st.P[idx]
        for t in (0, i - 1, i, j - 1, j, l - 1, l, k - 1):  # the new neighbours
            st.mark[st.seq[t]] = True
    else:
        # ruin: a random disk and its nearest active ones lose their turn points
        d = int(rng.integers(len(C)))
        size = int(rng.integers(2, RUIN_MAX + 1))
        _ruin(st, C, R, dep, {d, *[int(e) for e in neigh[d][:size] if st.active[e]]}, rng)
    st.k = _repair(st.seq, st.k, st.P, C, R, st.active, dep, st.hint, REPAIR_ROUNDS, st.mark)
    st.length = _length(st.P, st.k, dep)
    return st


def _ruin(st, C, R, dep, gone, rng):
    """Ruin and recreate in place: the disks ``gone`` lose their turn points and come back
    (those the rest of the tour no longer meets) at their cheapest positions, in a random
    order."""
    k = st.k
    keep = [t for t in range(k) if int(st.seq[t]) not in gone]
    idx = np.asarray(keep, dtype=np.int64)
    # the disks next to a ruined one get new neighbours
    cut = np.flatnonzero(np.diff(np.concatenate([[-1], idx, [k]])) > 1)
    for c in cut:
        for t in (c - 1, c):
            if 0 <= t < len(idx):
                st.mark[st.seq[idx[t]]] = True
    nk = len(idx)
    st.seq[:nk] = st.seq[idx]
    st.P[:nk] = st.P[idx]
    st.active[list(gone)] = False
    st.k = nk
    for e in rng.permutation(sorted(gone)):
        if not _met(st, C, R, dep, e):
            if st.k == 0:
                st.k = _insert_at(st.seq, 0, st.P, 0, e, C[e, 0], C[e, 1], st.mark)
            else:
                _, j, qx, qy = _cheapest(st.P, st.k, C, R, dep, e)
                st.k = _insert_at(st.seq, st.k, st.P, j, e, qx, qy, st.mark)
            st.active[e] = True


def _big_ruin(st, C, R, dep, rng, share):
    """A restart from ``st``: the active disks among the ``share`` of all disks nearest a
    random one are ruined and recreated (a far larger move than a perturbation's), then
    repaired."""
    st = st.copy()
    n = len(C)
    d = int(rng.integers(n))
    m = max(2, int(round(share * n)))
    near = np.argsort(np.hypot(*(C - C[d]).T), kind="stable")[:m]
    _ruin(st, C, R, dep, {int(e) for e in near if st.active[e]} | {d}, rng)
    st.k = _repair(st.seq, st.k, st.P, C, R, st.active, dep, st.hint, REPAIR_ROUNDS, st.mark)
    st.length = _length(st.P, st.k, dep)
    return st


def _reorder(st, C, R, dep, seed, deadline):
    """A new order of the active disks: the tour method's iterated local search over the
    turn points (then repaired: passive disks the new segments miss are inserted)."""
    from ..geometry import distance_matrix
    from ..tour.local_search import improve

    k = st.k
    if k < 4:
        return st.copy()
    st = st.copy()
    pts = np.vstack([dep, st.P[:k]])
    order = improve(distance_matrix(pts), np.arange(k + 1), kicks=min(REORDER_KICKS * k, 20000),
                    seed=seed, time_limit=_part(deadline, 0.02), moves=REORDER_MOVES)
    idx = np.asarray(order[1:-1], dtype=np.int64) - 1
    st.seq[:k] = st.seq[idx]
    st.P[:k] = st.P[idx]
    st.mark[:] = True
    st.k = _repair(st.seq, k, st.P, C, R, st.active, dep, st.hint, REPAIR_ROUNDS, st.mark)
    st.length = _length(st.P, st.k, dep)
    return st


def _met(st, C, R, dep, e):
    """Is disk ``e`` met by the tour of ``st`` (never by a tour of no turn points)?"""
    return st.k > 0 and bool(_met_any(st.P, st.k, C, R, dep, e))


ITERATIONS_PER_DISK = 100
"""Under a time limit, the most perturbations :func:`solve_cetsp` makes per disk (a few-POI
plan ends in a fraction of a second instead of at its deadline)."""

SEARCH_SHARE = 0.85
"""Share of :func:`solve_cetsp`'s time limit the search may take (the rest: polish, locations,
and the stages after it)."""


def solve_cetsp(centres, radius, start, *, seed=0, time_limit: float | Deadline | None = None,
                iterations: int | None = None, patience: int = 200,
                polish: bool = True, stops=None, restarts: int | None = None,
                alternatives: int = 0, workers: int | None = None,
                chains: int | None = None) -> CetspTour:
    """A short closed tour from ``start`` meeting every disk (the module's heuristic).

    Parameters
    ----------
    centres
        ``(n, 2)`` disk centres (the POIs).
    radius
        One radius or ``(n,)`` radii (``r_i`` per disk).
    start
        ``(2,)`` the start (and end) of the tour.
    seed
        Seed of the perturbations (``numpy.random.default_rng``).
    time_limit
        Seconds or a :class:`~tourplan.deadline.Deadline`; the local search from
        the first tour always finishes.  With neither ``time_limit`` nor
        ``iterations``, ``iterations`` is ``50 n`` capped at 5000.
    iterations
        Most perturbations of the iterated local search (None: until the deadline).
    patience
        Non-improving perturbations after which the search goes back to the best tour.
    stops
        Further starts: ``[(X, reps), ...]``, stops ``X`` (``(m, 2)``) each inside the
        disk ``reps[i]`` and together within the radius of every POI (a cover's
        locations, each with one of the POIs it serves); the search continues from
        the shortest start.
    restarts
        Most searches (None: as many as the time or ``iterations`` allow; 1: one
        search, no restarts).  Every search but the last ends once its best has not
        improved for :data:`STALL` perturbations; the next starts from the best tour
        with a cluster of :data:`BIG_RUIN` of the disks ruined.
    alternatives
        Keep up to this many other searches' best tours (distinct, at most
        :data:`ALTERNATIVE_SLACK` longer) in the result's ``alternatives``.
    polish
        Solve the SOCP of the best sequence at the end (Clarabel) and search again
        from its turn points when it is shorter (default True).
    workers
        Independent chains of searches run at once, in threads (the numba kernels
        release the GIL), chain ``w`` on the seed ``seed + w *``
        :data:`WORKER_SEED_STRIDE` (chain 0 is the single search's); the shortest
        tour of all is kept, the others' tours are alternatives.  None (default):
        :data:`WORKERS` under a finite time limit (every chain runs until it, so
        on free cores the others cost no wall time; a CPU-time clock counts them
        all) with at least :data:`PARALLEL_MIN_N` disks and as many cores, else 1.
        Each worker makes up to ``iterations`` perturbations, so without a time
        limit the result depends only on ``seed``.
    chains
        Independent chains of searches each worker runs one after the other, each
        with an equal share of the time left and of ``iterations`` (chain ``j`` of
        worker ``w`` on the seed ``seed + (w + j * workers) *``
        :data:`WORKER_SEED_STRIDE`).  A chain's first tour decides much of where it
        ends (on the paper's n = 200 two seeds' tours can differ by 10 in 400), but
        two chains of half the time were no better on average than one (docs/relocate.md).
        None (default): :data:`CHAINS`.

    Returns
    -------
    CetspTour
        The best tour found (every disk met by it, within the shrunk radius).
    """
    deadline = Deadline.of(time_limit)
    if deadline.limited and np.isfinite(deadline.remaining()):
        # the search stops at SEARCH_SHARE of the time: the final SOCP, the locations and
        # the energy stage after it run in the rest, so the whole call keeps its limit
        deadline = deadline.child(max(SEARCH_SHARE * deadline.remaining(), 1e-6))
    C = np.ascontiguousarray(np.asarray(centres, dtype=float).reshape(-1, 2))
    n = len(C)
    R = _radii(radius, n) * (1.0 - RADIUS_SHRINK)
    dep = np.ascontiguousarray(np.asarray(start, dtype=float).reshape(2))
    if n == 0:
        return CetspTour([], np.empty((0, 2)), 0.0)
    if iterations is None and not deadline.limited:
        iterations = min(50 * n, 5000)
    # under a clock too, a small instance need not spend it all: at most 100 n perturbations
    cap = ITERATIONS_PER_DISK * n if iterations is None else iterations
    neigh = _neighbours(C, _NEIGH)
    runs = math.inf if restarts is None else max(1, int(restarts))
    workers = _workers(workers, deadline, n)
    chains = _chains(chains)
    if workers == 1:
        done = [_chained(C, R, dep, neigh, seed, 1, chains, deadline, cap, patience, stops, runs)]
    else:
        # independent searches (other seeds) in threads: the kernels release the GIL, so on
        # free cores they run beside this one within the same time; the best is kept
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(workers - 1) as pool:
            futures = [pool.submit(_chained, C, R, dep, neigh, seed + WORKER_SEED_STRIDE * w,
                                   workers, chains, deadline, cap, patience, stops, runs)
                       for w in range(1, workers)]
            done = [_chained(C, R, dep, neigh, seed, workers, chains, deadline, cap, patience,
                             stops, runs)]
            done += [f.result() for f in futures]
    best, found_all = done[0][0], []
    for b, found in done:  # the first shortest (worker order: deterministic without a clock)
        if b.length < best.length:
            best = b
        found_all += found
    raw = best
    if polish:
        best = _polish(best, C, R, dep, neigh)
    k = best.k
    tour = CetspTour(best.seq[:k].copy(), best.P[:k].copy(), _length(best.P, k, dep))
    # the next-best searches' tours (distinct lengths, within ALTERNATIVE_SLACK of the best):
    # an energy model that adds detours may route one of them shorter
    seen = {round(tour.length, 9)}
    for other in sorted(found_all, key=lambda x: x.length):
        if len(tour.alternatives) >= alternatives:
            break
        if other.length > tour.length * (1.0 + ALTERNATIVE_SLACK):
            break
        if other is raw or round(other.length, 9) in seen:
            continue
        seen.add(round(other.length, 9))
        tour.alternatives.append(CetspTour(other.seq[:other.k].copy(),
                                           other.P[:other.k].copy(), other.length))
    return tour


def _workers(workers, deadline, n) -> int:
    """How many independent searches run at once: ``workers``, or by default
    :data:`WORKERS` under a time limit (the searches run until it, so on free cores
    another search costs no wall time) when the machine has as many cores, else 1."""
    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        return int(workers)
    if not (deadline.limited and np.isfinite(deadline.remaining())) or n < PARALLEL_MIN_N:
        return 1
    return max(1, min(WORKERS, usable_cores()))


def _chains(chains) -> int:
    """Independent chains of searches each worker runs one after the other (default
    :data:`CHAINS`)."""
    if chains is None:
        return CHAINS
    if isinstance(chains, bool) or not isinstance(chains, int | np.integer) or chains < 1:
        raise ValueError(f"chains must be an integer >= 1, got {chains!r}")
    return int(chains)


def _chained(C, R, dep, neigh, seed, stride, chains, deadline, cap, patience, stops, runs):
    """``chains`` independent chains of searches one after the other, chain ``j`` on the seed
    ``seed + j * stride *`` :data:`WORKER_SEED_STRIDE` with an equal share of the time left
    (and of ``cap``): (the best state, every search's best)."""
    best, found_all = None, []
    for j in range(chains):
        part = deadline if j == chains - 1 else _part(deadline, 1.0 / (chains - j))
        b, found = _searches(C, R, dep, neigh, seed + j * stride * WORKER_SEED_STRIDE,
                             Deadline.of(part), max(1, cap // chains), patience, stops, runs)
        if best is None or b.length < best.length:
            best = b
        found_all += found
        if deadline.expired():
            break
    return best, found_all


def _searches(C, R, dep, neigh, seed, deadline, cap, patience, stops, runs):
    """One chain of searches (the first from the starts, each next one from the best with a
    cluster ruined, see :data:`STALL`) on its own random generator: (best state, every
    search's best)."""
    rng = np.random.default_rng(seed)
    left, best, run, found_all = cap, None, 0, []
    while True:
        s = seed + run
        if run == 0:
            share = INITIAL_SHARE / (1 + len(stops or ()))
            cur = _local(_initial(C, R, dep, s, deadline, share), C, R, dep, neigh)
            for X, reps in stops or ():
                other = _local(_from_stops(C, R, dep, np.asarray(X, dtype=float).reshape(-1, 2),
                                           reps, s, deadline, share), C, R, dep, neigh)
                if other.length < cur.length:
                    cur = other
        elif not BIG_RUIN or (FRESH_EVERY and run % FRESH_EVERY == 0):
            cur = _local(_initial(C, R, dep, s, deadline, RESTART_SHARE, RESTART_KICKS * len(C)),
                         C, R, dep, neigh)
        else:
            cur = _local(_big_ruin(best, C, R, dep, rng, BIG_RUIN), C, R, dep, neigh)
        found, used = _ils(cur, C, R, dep, neigh, rng, deadline, left, patience, s,
                           stall=STALL if run + 1 < runs else None)
        left -= used
        found_all.append(found)
        if best is None or found.length < best.length:
            best = found
        run += 1
        if run >= runs or left <= 0 or deadline.expired():
            return best, found_all


def _ils(cur, C, R, dep, neigh, rng, deadline, iterations, patience, seed, stall=None):
    """The iterated local search from ``cur`` (see the module docstring): the best state and
    the perturbations made.  ``stall``: stop once the best has not improved for that many."""
    best = cur.copy()
    fails = it = since = 0
    every, next_tsp = TSP_EVERY, 1
    while (iterations is None or it < iterations) and not deadline.expired():
        it += 1
        # where the tour turns at many of the disks its order is nearly a TSP's
        tsp = it == next_tsp and cur.k >= TSP_MIN_SHARE * len(C)
        if tsp:
            # the order as a TSP over the current turn points (iterated 2-opt + Or-opt);
            # when that gains nothing it is tried half as often
            cand = _local(_reorder(cur, C, R, dep, seed + it, deadline), C, R, dep, neigh)
        else:
            cand = _local(_perturb(cur, C, R, dep, neigh, rng), C, R, dep, neigh)
        if it == next_tsp:
            if tsp and not cand.length < cur.length - 1e-10 * cur.length:
                every *= TSP_BACKOFF
            next_tsp = it + every
        since += 1
        if cand.length < best.length - 1e-10 * best.length:
            cur, best, fails, since = cand, cand.copy(), 0, 0
        elif (cand.length < cur.length - 1e-10 * cur.length
              or (ACCEPT and cand.length < best.length * (1.0 + ACCEPT)
                  and cand.length != cur.length)):
            # record-to-record: a tour a little longer than the best is searched from too
            cur = cand
            fails += 1
        else:
            fails += 1
            if fails >= patience:
                cur, fails = best.copy(), 0
        if stall is not None and since >= stall:
            break
    return best, it


def _polish(st, C, R, dep, neigh):
    """The exact turn points of the sequence (SOCP), then the repair and local search again:
    the block coordinate descent can stall where consecutive turn points meet."""
    if st.k == 0:
        return st
    _, length, Q = sequence_socp(C, R, dep, st.seq[:st.k])
    if not length < st.length:
        return st
    new = st.copy()
    new.P[:new.k] = Q
    new.mark[:] = True
    new.k = _repair(new.seq, new.k, new.P, C, R, new.active, dep, new.hint, REPAIR_ROUNDS,
                    new.mark)
    new.length = _length(new.P, new.k, dep)
    new = _local(new, C, R, dep, neigh)
    return new if new.length < st.length else st


def best_point(a, b, centre, radius) -> tuple[np.ndarray, float]:
    """The point ``q`` of the disk minimising ``|a q| + |q b|``, and that sum."""
    val, qx, qy = _best_point(float(a[0]), float(a[1]), float(b[0]), float(b[1]),
                              float(centre[0]), float(centre[1]), float(radius))
    return np.array([qx, qy]), float(val)


def sequence_length(points, start) -> float:
    """Length of the closed tour ``start, points..., start``."""
    P = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 2))
    return float(_length(P, len(P), np.asarray(start, dtype=float).reshape(2)))


def bcd(centres, radius, start, sequence, points=None, *, max_sweeps: int = 10000,
        tol: float = 1e-12) -> tuple[np.ndarray, float]:
    """Turn points for a fixed disk ``sequence`` by block coordinate descent.

    Returns the ``(k, 2)`` points (``points`` or the centres as the start) and the
    closed tour's length (an upper bound on the SOCP optimum of the sequence).
    """
    C = np.ascontiguousarray(np.asarray(centres, dtype=float).reshape(-1, 2))
    R = _radii(radius, len(C))
    seq = np.asarray(sequence, dtype=np.int64)
    P = np.ascontiguousarray(C[seq] if points is None else np.asarray(points, dtype=float))
    dep = np.asarray(start, dtype=float).reshape(2)
    length = _bcd(seq, len(seq), P, C, R, dep, max_sweeps, tol, np.ones(len(C), dtype=np.bool_))
    return P, float(length)


def sequence_socp(centres, radius, start, sequence, end=None) -> tuple[float, float, np.ndarray]:
    """The SOCP of a disk sequence: (certified lower bound, length of its tour, turn points).

    Solved with Clarabel directly (variables: the ``2 k`` coordinates and the
    ``k + 1`` segment lengths; one 3-dimensional second-order cone per segment and
    per disk).  The lower bound is the dual objective less a relative ``1e-9``;
    the length is that of the closed tour through the returned points.  With
    ``end`` (a point), the open path ``start -> disks -> end`` instead.
    """
    import clarabel
    import scipy.sparse as sp

    C = np.asarray(centres, dtype=float).reshape(-1, 2)
    R = _radii(radius, len(C))
    s = np.asarray(start, dtype=float).reshape(2)
    e = s if end is None else np.asarray(end, dtype=float).reshape(2)
    seq = np.asarray(sequence, dtype=np.intp)
    k = len(seq)
    if k == 0:
        d = float(np.hypot(*(e - s)))
        return d, d, np.empty((0, 2))
    nv = 3 * k + 1  # q (2k), t (k + 1)
    rows, cols, vals = [], [], []
    b = np.zeros(3 * (k + 1) + 3 * k)
    r0 = 0
    for j in range(k + 1):  # segment j: from point j-1 to point j (-1 and k are the start)
        rows.append(r0)
        cols.append(2 * k + j)
        vals.append(-1.0)
        for c in range(2):
            if j < k:
                rows.append(r0 + 1 + c)
                cols.append(2 * j + c)
                vals.append(-1.0)
            else:
                b[r0 + 1 + c] += e[c]
            if j > 0:
                rows.append(r0 + 1 + c)
                cols.append(2 * (j - 1) + c)
                vals.append(1.0)
            else:
                b[r0 + 1 + c] -= s[c]
        r0 += 3
    for i, d in enumerate(seq):  # disk cone: (r, q_i - c)
        b[r0] = R[d]
        for c in range(2):
            rows.append(r0 + 1 + c)
            cols.append(2 * i + c)
            vals.append(-1.0)
            b[r0 + 1 + c] = -C[d, c]
        r0 += 3
    A = sp.csc_matrix((vals, (rows, cols)), shape=(r0, nv))
    q = np.concatenate([np.zeros(2 * k), np.ones(k + 1)])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_rel = 1e-10
    settings.tol_gap_abs = 1e-10
    settings.tol_feas = 1e-10
    cones = [clarabel.SecondOrderConeT(3)] * (2 * k + 1)
    sol = clarabel.DefaultSolver(sp.csc_matrix((nv, nv)), q, A, b, cones, settings).solve()
    x = np.asarray(sol.x, dtype=float)
    Q = x[:2 * k].reshape(k, 2)
    # pull each point into its disk (the solver's feasibility error) before measuring
    off = Q - C[seq]
    norm = np.hypot(*off.T)
    over = norm > R[seq]
    Q[over] = C[seq][over] + off[over] * (R[seq][over] / norm[over])[:, None]
    pts = np.vstack([s, Q, e])
    length = float(np.hypot(*np.diff(pts, axis=0).T).sum())
    status = str(sol.status)
    if "Solved" not in status:
        return 0.0, length, Q  # no certificate: a trivially valid bound
    lb = min(float(sol.obj_val_dual), float(sol.obj_val))
    lb -= _SOCP_TOL * max(1.0, abs(lb))
    return max(lb, 0.0), length, Q


# ---------------------------------------------------------------------------
# service locations from a tour


def locations_of(inst, tour: CetspTour) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Service locations, assignment and closed order for a close-enough tour.

    The turn points, plus points on the segments for the POIs no turn point is
    within ``r_i`` of (the fewest per segment, by interval stabbing); each POI is
    assigned its nearest location within its radius.
    """
    pois = np.asarray(inst.pois, dtype=float)
    n = len(pois)
    R = _radii(inst.radius, n)
    # the tour met every disk of radius R (1 - RADIUS_SHRINK): tested halfway to R
    Rs = R * (1.0 - 0.5 * RADIUS_SHRINK)
    start = np.asarray(inst.start, dtype=float)
    T = tour.points
    k = len(T)
    served = np.zeros(n, dtype=bool)
    if k:
        d = np.hypot(pois[:, None, 0] - T[None, :, 0], pois[:, None, 1] - T[None, :, 1])
        served = (d <= Rs[:, None]).any(axis=1)
    ends = np.vstack([start, T, start])
    extra: list[list[tuple[float, np.ndarray]]] = [[] for _ in range(k + 1)]
    todo = np.flatnonzero(~served)
    if len(todo):
        a, b = ends[:-1], ends[1:]
        ab = b - a
        L2 = np.einsum("ij,ij->i", ab, ab)
        for j in range(k + 1):
            if not len(todo):
                break
            if L2[j] <= 0:
                continue
            P = pois[todo]
            t = (P - a[j]) @ ab[j] / L2[j]
            foot = a[j] + np.clip(t, 0, 1)[:, None] * ab[j]
            h = np.hypot(*(P - foot).T)
            hit = h <= Rs[todo]
            if not hit.any():
                continue
            L = math.sqrt(L2[j])
            half = np.sqrt(np.maximum(Rs[todo][hit] ** 2 - np.hypot(
                *(P[hit] - (a[j] + t[hit, None] * ab[j])).T) ** 2, 0.0)) / L
            lo = np.clip(t[hit] - half, 0, 1)
            hi = np.clip(t[hit] + half, 0, 1)
            ids = todo[hit]
            # interval stabbing: the fewest points meeting every interval
            for o in np.argsort(hi, kind="stable"):
                if extra[j] and extra[j][-1][0] >= lo[o] - 1e-15:
                    continue
                s = float(min(hi[o], max(lo[o], 0.0)))
                extra[j].append((s, a[j] + s * ab[j]))
            served[ids] = True
            todo = todo[~hit]
        for i in todo:  # not met (rounding; should not happen): the nearest point of the tour
            p = pois[i]
            t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(L2 > 0, L2, 1.0), 0, 1)
            foot = a + t[:, None] * ab
            h = np.hypot(*(foot - p).T)
            j = int(np.argmin(h))
            q = foot[j]
            if h[j] > Rs[i]:
                q = p + (q - p) * (Rs[i] / h[j])
            extra[j].append((float(t[j]), q))
    pts = []
    for j in range(k + 1):
        pts.extend(p for _, p in sorted(extra[j], key=lambda e: e[0]))
        if j < k:
            pts.append(T[j])
    X = np.array(pts, dtype=float).reshape(-1, 2)
    dist = np.hypot(pois[:, None, 0] - X[None, :, 0], pois[:, None, 1] - X[None, :, 1])
    within = dist <= R[:, None]
    assign = np.argmin(np.where(within, dist, np.inf), axis=1)
    none = ~within.any(axis=1)
    assign[none] = np.argmin(dist[none], axis=1)
    order = np.concatenate([[0], np.arange(1, len(X) + 1), [0]]).astype(np.intp)
    return X, assign.astype(np.intp), order


def split_long_legs(inst, locations, assignment, order, hop: float):
    """Service stops that split the tour's legs longer than ``hop`` (the leg model's limit).

    A leg ``u v`` longer than ``hop`` crosses the disks of other POIs on its way; a
    stop on the segment inside such a disk serves that POI instead of its location
    and adds no length.  Per leg, the stops are chosen greedily (each the farthest
    point within ``hop`` of the last that a usable disk contains); a leg is split
    only when its stops bring every part within ``hop``.  A POI is usable when no
    other stop serves it and its location serves another POI too, so every location
    keeps a POI to serve.  ``locations`` are in tour order (``order`` is
    ``0, 1, ..., m, 0``, as :func:`locations_of` returns).  Returns the new
    ``(locations, assignment, order)`` (the input unchanged when no leg splits).
    """
    pois = np.asarray(inst.pois, dtype=float)
    R = _radii(inst.radius, len(pois)) * (1.0 - 0.5 * RADIUS_SHRINK)
    X = np.asarray(locations, dtype=float).reshape(-1, 2)
    assign = np.asarray(assignment, dtype=np.intp)
    order = np.asarray(order, dtype=np.intp)
    pts = np.vstack([np.asarray(inst.start, dtype=float), X])[order]
    limit = hop * (1.0 - 1e-9)
    count = np.bincount(assign, minlength=len(X))  # POIs each location serves
    taken = np.zeros(len(pois), dtype=bool)  # POIs a stop serves
    out = []  # per leg: [(point, poi), ...] to insert after its first end
    for j in range(len(pts) - 1):
        a, b = pts[j], pts[j + 1]
        ab = b - a
        L = float(math.hypot(*ab))
        stops: list[tuple[np.ndarray, int]] = []
        if L > limit:
            u = ab / L
            t = (pois - a) @ u  # along the leg
            h2 = np.einsum("ij,ij->i", pois - a, pois - a) - t * t
            half = np.sqrt(np.maximum(R * R - h2, 0.0))
            ids = np.flatnonzero((h2 <= R * R) & (t + half > 0) & (t - half < L) & ~taken)
            lo, hi = np.maximum(t[ids] - half[ids], 0.0), np.minimum(t[ids] + half[ids], L)
            pos, free = 0.0, np.ones(len(ids), dtype=bool)
            while L - pos > limit:
                usable = free & (lo <= pos + limit) & (count[assign[ids]] >= 2)
                reach = np.where(usable, np.minimum(hi, pos + limit), -np.inf)
                i = int(np.argmax(reach)) if len(ids) else 0
                if not len(ids) or reach[i] <= pos + 1e-12 * L:
                    break
                pos = float(reach[i])
                poi = int(ids[i])
                stops.append((a + pos * u, poi))
                free[i] = False
                count[assign[poi]] -= 1
            if L - pos > limit:  # no split brings every part within hop: stations route it
                for _, poi in stops:
                    count[assign[poi]] += 1
                stops = []
            for _, poi in stops:
                taken[poi] = True
        out.append(stops)
    if not any(out):
        return X, assign, order
    seq = order[1:-1]
    new_pts, owner, new_of_old = [], [], np.empty(len(X), dtype=np.intp)
    for j, stops in enumerate(out):
        for q, poi in stops:
            owner.append((len(new_pts), poi))
            new_pts.append(q)
        if j < len(seq):
            new_of_old[seq[j] - 1] = len(new_pts)
            new_pts.append(X[seq[j] - 1])
    Y = np.array(new_pts, dtype=float)
    assign = new_of_old[assign]
    for idx, poi in owner:
        assign[poi] = idx
    return Y, assign, np.concatenate([[0], np.arange(1, len(Y) + 1), [0]]).astype(np.intp)

def bridge_remote_legs(inst, locations, assignment, order, hop: float):
    """Service stops that let the leg model route the legs of remote locations.

    The leg model routes a leg longer than ``hop`` through stations, which needs a
    station within ``hop`` of both its ends: a leg with a *remote* end (no station
    that near) cannot be routed.  For each such leg a stop is inserted on it, at the
    point of a usable POI's disk (as in :func:`split_long_legs`: no other stop serves
    the POI and its location serves another POI too) within ``hop`` of the remote end
    that adds the least length among those with a station (or the other end) within
    ``hop``; the leg from the stop on is checked again.  ``locations`` in tour order
    (``order`` is ``0, 1, ..., m, 0``).  Returns ``(locations, assignment, order)``,
    the input when no leg has a remote end or no stop helps; the result may still be
    unroutable.
    """
    S = np.asarray(inst.stations, dtype=float).reshape(-1, 2)
    X = np.asarray(locations, dtype=float).reshape(-1, 2)
    assign = np.asarray(assignment, dtype=np.intp)
    order = np.asarray(order, dtype=np.intp)
    if not len(S):
        return X, assign, order
    pois = np.asarray(inst.pois, dtype=float)
    R = _radii(inst.radius, len(pois)) * (1.0 - 0.5 * RADIUS_SHRINK)
    start = np.asarray(inst.start, dtype=float)
    limit = hop * (1.0 - 1e-9)
    seq = [int(i) - 1 for i in order[1:-1]]
    pts = [start] + [X[i] for i in seq] + [start]
    items: list[tuple[int, int]] = [(i, -1) for i in seq]  # (location, -1) or (-1, stop's POI)
    count = np.bincount(assign, minlength=len(X))
    taken = np.zeros(len(pois), dtype=bool)

    def anchored(q):
        return float(np.hypot(*(S - q).T).min()) <= limit

    j = 0
    while j < len(pts) - 1:
        u, v = pts[j], pts[j + 1]
        au, av = anchored(u), anchored(v)
        if math.hypot(*(v - u)) <= limit or (au and av):
            j += 1
            continue
        a, b = (u, v) if not au else (v, u)  # a: a remote end
        near = np.hypot(*(pois - a).T) <= limit + R
        best, bq, bp = np.inf, None, -1
        for p in np.flatnonzero(near & ~taken & (count[assign] >= 2)):
            val, qx, qy = _best_point(float(a[0]), float(a[1]), float(b[0]), float(b[1]),
                                      float(pois[p, 0]), float(pois[p, 1]), float(R[p]))
            if val >= best:
                continue
            q = np.array([qx, qy])
            if math.hypot(*(q - a)) <= limit and (math.hypot(*(q - b)) <= limit or anchored(q)):
                best, bq, bp = val, q, int(p)
        if bq is None:
            j += 1
            continue
        pts.insert(j + 1, bq)
        items.insert(j, (-1, bp))
        taken[bp] = True
        count[assign[bp]] -= 1  # and the legs from u on are checked again
    if not taken.any():
        return X, assign, order
    Y = np.array(pts[1:-1], dtype=float)
    where = np.empty(len(X), dtype=np.intp)
    out = np.empty(len(pois), dtype=np.intp)
    for t, (i, _) in enumerate(items):
        if i >= 0:
            where[i] = t
    out[:] = where[assign]
    for t, (_, p) in enumerate(items):
        if p >= 0:
            out[p] = t
    return Y, out, np.concatenate([[0], np.arange(1, len(Y) + 1), [0]]).astype(np.intp)


def detour_stops(inst, locations, assignment, order, hop: float):
    """Service stops that replace the leg model's detours through stations where shorter.

    The leg model routes a leg ``u v`` longer than ``hop`` through stations, a detour.
    A stop ``q`` in the disk of a POI, with ``|u q|`` and ``|q v|`` both within ``hop``,
    flies the leg as ``u q v`` instead and serves that POI.  A POI qualifies when no
    other stop serves it and either its location serves another POI too, or its
    location serves only it and leaves the tour (the tour then goes straight past it,
    which must be within ``hop``; never an end of the leg).  One change at a time, the
    one that shortens the routed length most (the disk's point nearest both ends of
    the leg), until none does.  ``locations`` in tour order (``order`` is ``0, 1, ...,
    m, 0``).  Returns ``(locations, assignment, order)`` in that form, the input when
    nothing shortens (or the tour cannot be routed).
    """
    X = np.asarray(locations, dtype=float).reshape(-1, 2)
    assign = np.asarray(assignment, dtype=np.intp).copy()
    order = np.asarray(order, dtype=np.intp)
    if not len(inst.stations):
        return X, assign, order
    pois = np.asarray(inst.pois, dtype=float)
    R = _radii(inst.radius, len(pois)) * (1.0 - 0.5 * RADIUS_SHRINK)
    start = np.asarray(inst.start, dtype=float)
    limit = hop * (1.0 - 1e-9)
    Y = [*X]  # every location so far (a removed one stays here, unvisited)
    tour = [int(i) - 1 for i in order[1:-1]]  # visited locations, in order
    taken = np.zeros(len(pois), dtype=bool)
    changed = False
    for _ in range(len(pois)):
        pts = np.vstack([start, *[Y[i] for i in tour], start])
        try:
            legs = np.asarray(route_legs(inst, np.vstack([start, *[Y[i] for i in tour]]),
                                         np.r_[0:len(tour) + 1, 0]).legs, dtype=float)
        except InfeasibleError:
            break
        direct = np.hypot(*np.diff(pts, axis=0).T)
        count = np.bincount(assign, minlength=len(Y))
        at = {loc: t for t, loc in enumerate(tour)}  # tour position of each location
        best_gain, move = 1e-9 * float(legs.sum()), None
        for j in np.flatnonzero(legs > direct * (1.0 + 1e-9) + 1e-12):
            u, v = pts[j], pts[j + 1]
            near = np.flatnonzero((np.hypot(*(pois - u).T) <= limit + R)
                                  & (np.hypot(*(pois - v).T) <= limit + R) & ~taken)
            for p in near:
                x = int(assign[p])
                gone = 0.0
                if count[x] < 2:  # its location leaves the tour: straight past it
                    t = at.get(x)
                    if t is None or t + 1 in (j, j + 1):  # unvisited, or an end of leg j
                        continue
                    a_, b_ = pts[t], pts[t + 2]
                    skip = math.hypot(*(b_ - a_))
                    if skip > limit or legs[t] > direct[t] or legs[t + 1] > direct[t + 1]:
                        continue
                    gone = direct[t] + direct[t + 1] - skip
                val, qx, qy = _best_point(float(u[0]), float(u[1]), float(v[0]), float(v[1]),
                                          float(pois[p, 0]), float(pois[p, 1]), float(R[p]))
                gain = legs[j] - val + gone
                if gain > best_gain and math.hypot(qx - u[0], qy - u[1]) <= limit \
                        and math.hypot(v[0] - qx, v[1] - qy) <= limit:
                    best_gain, move = gain, (int(j), int(p), np.array([qx, qy]), count[x] < 2)
        if move is None:
            break
        j, p, q, drop = move
        x = int(assign[p])
        Y.append(q)
        tour.insert(j, len(Y) - 1)  # leg j runs from position j - 1 to position j
        assign[p] = len(Y) - 1
        taken[p] = True
        if drop:
            tour.remove(x)
        changed = True
    if not changed:
        return X, assign, order
    new = np.empty(len(Y), dtype=np.intp)
    new[tour] = np.arange(len(tour))
    return (np.array([Y[i] for i in tour], dtype=float), new[assign],
            np.concatenate([[0], np.arange(1, len(tour) + 1), [0]]).astype(np.intp))


def _cover_start(inst, locations, assignment):
    """The input cover as a start: each location with the POI it serves farthest away,
    pulled into that POI's (shrunk) disk; none when a POI is not within its location's
    radius.  (A cover's locations often sit on a disk's boundary to the last bit, just
    outside the shrunk radius the search works with; the POIs that pulling leaves
    uncovered are met or inserted by the repair.)"""
    X = np.asarray(locations, dtype=float).reshape(-1, 2)
    a = np.asarray(assignment, dtype=np.intp)
    R = _radii(inst.radius, inst.n)
    if len(a) != inst.n or len(X) == 0:
        return None
    pois = np.asarray(inst.pois, dtype=float)
    d = np.hypot(*(X[a] - pois).T)
    if (d > R * (1.0 + COVER_SLACK)).any():
        return None
    reps = np.full(len(X), -1, dtype=np.int64)
    far = np.full(len(X), -1.0)
    for i in range(inst.n):
        if d[i] > far[a[i]]:
            far[a[i]], reps[a[i]] = d[i], i
    used = reps >= 0
    X, reps = X[used].copy(), reps[used]
    Rs = R[reps] * (1.0 - 2.0 * RADIUS_SHRINK)
    off = X - pois[reps]
    norm = np.hypot(*off.T)
    out = norm > Rs
    X[out] = pois[reps][out] + off[out] * (Rs[out] / norm[out])[:, None]
    return [(X, reps)]


def _routed(inst, X, order) -> float:
    """The leg model's routed length through the locations ``X`` (inf when it cannot route)."""
    try:
        return float(route_legs(inst, np.vstack([inst.start, X]), order).cost)
    except InfeasibleError:
        return np.inf


def cetsp(inst, locations, assignment, order, *, model: str = "leg", seed=0,
          iterations: int | None = None, patience: int = 200, fallback: bool = True,
          workers: int | None = None, chains: int | None = None,
          time_limit: float | Deadline | None = None) -> RelocateResult:
    """Relocation method ``"cetsp"``: the close-enough TSP heuristic of this module.

    The cover's ``locations`` are replaced by the turn points of a tour that meets
    every POI's disk (see the module docstring).  ``model`` names the energy model
    the plan is routed in: in a per-segment model (the leg model) the tour is
    routed with :func:`~tourplan.energy.leg.route_legs`, and when it cannot be, or
    ``fallback`` and the SOCP relocation of the input routes shorter, that one is
    returned; so is it, at once, for an instance with no-fly zones (``inst.zones``:
    travel is then not the Euclidean length this heuristic minimises).  Without
    ``time_limit``, ``iterations`` defaults to ``50 n`` (at most 5000) perturbations.
    ``workers``, ``chains``: independent searches run at once, and one after the other
    in each (:func:`solve_cetsp`; by default two at once under a time limit on a
    machine with two cores or more, one after the other: one).
    """
    from . import socp  # the registered "socp" method (module-level import would be circular)

    deadline = Deadline.of(time_limit)
    if getattr(inst, "zones", None) is not None:
        # the close-enough tour is Euclidean: where travel goes around no-fly zones, the
        # SOCP relocation (which measures travel) is the method
        return socp(inst, locations, assignment, order, model=model, seed=seed,
                    time_limit=deadline)
    with Stopwatch():
        stops = _cover_start(inst, locations, assignment)
        em = None if model is None or model == EUCLIDEAN else ENERGY_MODELS.get(model)
        routed = em is not None and em.per_segment
        tour = solve_cetsp(inst.pois, inst.radius, inst.start, seed=seed, time_limit=deadline,
                           iterations=iterations, patience=patience, stops=stops,
                           alternatives=ALTERNATIVES if routed and len(inst.stations) else 0,
                           workers=workers, chains=chains)
        hop = hop_limit(inst) if routed else None

        def located(t):
            # in the leg model a leg longer than B is routed through stations (a detour, or
            # none at all): stops on it inside POIs' disks it crosses split it at no length
            X, a, o = locations_of(inst, t)
            if hop is None:
                return X, a, o
            # and a leg from a location with no station within B gets a stop that has one
            X, a, o = bridge_remote_legs(inst, *split_long_legs(inst, X, a, o, hop), hop)
            # and a leg the stations route with a detour gets a stop where that is shorter
            return detour_stops(inst, X, a, o, hop)

        X, a, o = located(tour)
        cost = tour.length
        if tour.alternatives:
            # the tour that routes shortest: detours to stations are not in the tour length
            cost = _routed(inst, X, o)
            for other in tour.alternatives:
                if other.length >= cost:
                    continue  # routing only adds length
                Y, b, p = located(other)
                c = _routed(inst, Y, p)
                if c < cost:
                    X, a, o, cost = Y, b, p, c
    status = Status.TIME_LIMIT if deadline.limited and deadline.remaining() <= 0 \
        else Status.FEASIBLE
    # the SOCP steps take at most 5 s of a limited call; without a limit none (a wall-clock
    # cap there made an untimed call's result depend on the machine's load)
    capped = deadline.child(5.0) if deadline.limited else None
    if routed:
        if not tour.alternatives:
            cost = _routed(inst, X, o)
        if np.isfinite(cost) and cost > tour.length * (1.0 + 1e-9):
            # detours to stations: the SOCP relocation of these locations moves them inside
            # their regions with the detours' stations fixed and every segment capped at B
            # (never longer than its input)
            moved = socp(inst, X, a, o, model=model, seed=seed, time_limit=capped)
            if moved.cost < cost:
                X, a, o, cost = moved.locations, moved.assignment, moved.order, moved.cost
        if fallback and (not np.isfinite(cost) or len(inst.stations)):
            other = socp(inst, locations, assignment, order, model=model, seed=seed,
                         time_limit=None if not np.isfinite(cost) else capped)
            if other.cost < cost:
                return RelocateResult(locations=other.locations, assignment=other.assignment,
                                      order=other.order, cost=other.cost, status=other.status,
                                      method="cetsp")
        if not np.isfinite(cost):
            route_legs(inst, np.vstack([inst.start, X]), o)  # raises the error that says why
    return RelocateResult(locations=X, assignment=a, order=o, cost=float(cost), status=status,
                          method="cetsp")
