"""Visiting order and charging stops decided together (``energy="battery-search"``).

A local search over the visiting order in which every move is priced with the
battery model's exact cost: the length of the order *with its optimal
charging stops* (the label-setting DP of :mod:`tourplan.energy.battery`).
Euclidean tour improvement ignores that a location next to a station is
cheap to serve late in a flight and expensive early in one; this search sees
it, because the price of a move includes the detours it adds or saves.

Evaluation is incremental and exact.  For the current order the search keeps

- the forward Pareto fronts ``F_t`` (labels ``(length so far, charge)`` on
  arriving at position ``t``, as the DP builds them), and
- the backward cost-to-go ``G_t(e)``: the shortest completion from position
  ``t`` arriving there with charge ``e``.  ``G_t`` is a non-increasing step
  function of ``e`` (more charge never hurts) with one step per threshold
  ``d(u, a)`` (first charge node ``a`` reached) or per shifted step of
  ``G_{t+1}`` (flown straight), so it is stored as sorted ``(threshold,
  value)`` pairs, as small as a front.

A move that rewrites positions ``a+1 .. b-1`` (2-opt: a reversal; Or-opt: a
segment moved, either way round) then costs one forward pass over the
window from ``F_a`` and a merge of the labels at ``b`` with ``G_b``:
``min_q c_q + G_b(e_q)`` is the exact optimum of the new order.  Before the
pass, ``min F_a + (Euclidean length of the new window) + min G_b`` is a lower
bound (a charging detour never shortens a leg); moves whose bound does not
beat the incumbent are skipped in O(1), and the pass stops as soon as its
cheapest label plus the rest of the window cannot.  Candidate moves join a
location to one of its nearest locations, or to a location near one of its
nearest charge nodes (so a location can move next to a leg that already
charges there: "station-aware insertion"); a FIFO queue of active locations
acts as don't-look bits.  After the descent, ``max_rounds`` perturbations
(a random double bridge on short segments, kept when the descent from it
ends shorter) follow.

When the start order has no charging plan, a first phase minimises a
relaxed cost, the length plus ``W`` times the energy "bought" on legs that
are flown straight without enough charge (with ``W`` raised tenfold each
time the descent stalls), until the exact DP finds a feasible order; if none
is found, the error of ``energy="battery"`` on the start order is raised.

References
----------
A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware Tour
Planning for a Mobile Robot" (the pipeline whose energy stage this replaces).
A. Froger, J. E. Mendoza, O. Jabali, G. Laporte, "Improved formulations and
algorithmic components for the electric vehicle routing problem with
nonlinear charging functions", Computers & Operations Research 104, 2019
(fixed-route charging as the inner problem of a route search).
J. L. Bentley, "Fast algorithms for geometric traveling salesman problems",
ORSA J. Comput. 4(4), 1992 (neighbour lists, don't-look bits).
O. Martin, S. W. Otto, E. W. Felten, "Large-step Markov chains for the
traveling salesman problem", Complex Systems 5(3), 1991 (double-bridge kicks).
M. Schneider, A. Stenger, D. Goeke, "The electric vehicle-routing problem with
time windows and recharging stations", Transportation Science 48(4), 2014
(penalising battery infeasibility in a local search).
"""

from __future__ import annotations

import time

import numba
import numpy as np
from scipy.spatial import cKDTree

from ..deadline import Deadline
from ..errors import InfeasibleError
from ..models import BATTERY, planned_model
from ..results import EnergyResult, Status
from .base import ENERGY_METHODS
from .battery import BatteryContext, battery_plan, chain_length

__all__ = ["battery_search", "BatterySearch"]

DEFAULT_NEIGHBOURS = 10
STATION_NEIGHBOURS = 3   # locations per charge node added to a location's candidates
MAX_SEGMENT = 3          # Or-opt moves segments of 1..3 locations
EVAL_BATCH = 5000        # checks + DP steps per compiled call between time checks
DENSE_POINTS = 3000
"""Up to this many points (and on the dense station path) the move candidates come from
the ``(n, n)`` distance matrix; beyond, from KD-trees (the same lists but for ties)."""
WINDOW = 1000
"""Beyond ``2 WINDOW`` locations the descent runs in windows of this many positions
(overlapping by half, left to right), so that an applied move refreshes the fronts and
the cost-to-go of its window, not of the whole order: O(WINDOW) per move, not O(L)."""

# return codes of _descend
_DONE, _BUDGET, _GROW = 0, 1, 2

# ---------------------------------------------------------------------------
# compiled kernels: one DP step forward, one backward, the fronts, the descent


@numba.njit(cache=True)
def _pareto(cc, ee, k):
    """Pareto front (less cost, more charge) of k labels, returned by charge ascending
    (hence cost ascending)."""
    keys = np.empty(k)
    for t in range(k):
        keys[t] = -ee[t]
    o = np.argsort(keys, kind="mergesort")
    oc = np.empty(k)
    oe = np.empty(k)
    nk = 0
    best = np.inf
    t = 0
    while t < k:
        j = o[t]
        u = t
        while u + 1 < k and ee[o[u + 1]] == ee[j]:
            u += 1
            if cc[o[u]] < cc[j]:
                j = o[u]
        if cc[j] < best:
            best = cc[j]
            oc[nk] = cc[j]
            oe[nk] = ee[j]
            nk += 1
        t = u + 1
    rc = np.empty(nk)
    re = np.empty(nk)
    for t in range(nk):
        rc[t] = oc[nk - 1 - t]
        re[t] = oe[nk - 1 - t]
    return rc, re


@numba.njit(cache=True)
def _fstep(pc, pe, n, d, iu, du, nu, iv, dv, nv, ch, U, tol, W):
    """Labels on arriving at v from the front (pc, pe)[:n] at u, leg length d.

    W < inf also allows flying straight short of charge, paying W per unit
    missing and arriving empty (the relaxed cost of the feasibility phase)."""
    cc = np.empty(n + nv + 1)
    ee = np.empty(n + nv + 1)
    k = 0
    buy = np.inf
    for q in range(n):
        if d <= pe[q] + tol:
            cc[k] = pc[q] + d
            ee[k] = pe[q] - d
            k += 1
        elif W < np.inf:
            val = pc[q] + d + W * (d - pe[q])
            if val < buy:
                buy = val
    if buy < np.inf:
        cc[k] = buy
        ee[k] = 0.0
        k += 1
    if nu > 0 and nv > 0 and n > 0:
        # labels come by charge ascending (cost ascending), so the set of first
        # charge nodes they reach only grows and the first label reaching a node
        # is the cheapest one that does
        M = np.full(nv, np.inf)
        best = np.full(nv, np.inf)
        p = 0
        for q in range(n):
            grew = False
            while p < nu and du[p] <= pe[q] + tol:
                a = iu[p]
                da = du[p]
                for j in range(nv):
                    val = da + chain_length(ch, a, iv[j], M[j] - da)
                    if val < M[j]:
                        M[j] = val
                p += 1
                grew = True
            if not grew:
                continue
            c = pc[q]
            for j in range(nv):
                val = c + M[j]
                if val < best[j]:
                    best[j] = val
            if p == nu:
                break
        for j in range(nv):
            if best[j] < np.inf:
                cc[k] = best[j] + dv[j]
                ee[k] = U - dv[j]
                k += 1
    if k == 0:
        return cc[:0], ee[:0]
    return _pareto(cc, ee, k)


@numba.njit(cache=True)
def _lookup(gt, gv, n, e, tol):
    """G(e) of the step function (gt, gv)[:n]: the value at the largest threshold <= e."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if gt[mid] <= e + tol:
            lo = mid + 1
        else:
            hi = mid
    if lo == 0:
        return np.inf
    return gv[lo - 1]


@numba.njit(cache=True)
def _bstep(gt, gv, n, d, iu, du, nu, iv, dv, nv, ch, U, tol):
    """Cost-to-go at u from the cost-to-go (gt, gv)[:n] at v, leg length d."""
    ct = np.empty(n + nu)
    cv = np.empty(n + nu)
    k = 0
    for t in range(n):
        th = gt[t] + d
        if th <= U + tol:
            ct[k] = th
            cv[k] = gv[t] + d
            k += 1
    if nu > 0 and nv > 0 and n > 0:
        w = np.empty(nv)
        for j in range(nv):
            w[j] = dv[j] + _lookup(gt, gv, n, U - dv[j], tol)
        for p in range(nu):
            a = iu[p]
            h = np.inf
            for j in range(nv):
                if w[j] == np.inf:
                    continue
                val = chain_length(ch, a, iv[j], h - w[j]) + w[j]
                if val < h:
                    h = val
            if h < np.inf:
                ct[k] = du[p]
                cv[k] = du[p] + h
                k += 1
    o = np.argsort(ct[:k], kind="mergesort")
    rt = np.empty(k)
    rv = np.empty(k)
    nk = 0
    run = np.inf
    for t in range(k):
        j = o[t]
        if cv[j] < run:
            run = cv[j]
            if nk > 0 and rt[nk - 1] == ct[j]:
                rv[nk - 1] = run
            else:
                rt[nk] = ct[j]
                rv[nk] = run
                nk += 1
    return rt[:nk], rv[:nk]


@numba.njit(cache=True)
def _combine(pc, pe, n, gt, gv, ng, tol):
    """min over labels of cost + G(charge): labels and thresholds both ascending."""
    best = np.inf
    t = 0
    for q in range(n):
        while t < ng and gt[t] <= pe[q] + tol:
            t += 1
        if t > 0:
            val = pc[q] + gv[t - 1]
            if val < best:
                best = val
    return best


@numba.njit(cache=True)
def _stops(ch, dist, charge, U, tol):
    """A lower bound on the price of the stops a flight of ``dist`` needs from ``charge``:
    each stop gives at most ``U`` (``+ tol``) more range, and costs ``SP(0, 0)`` (a chain
    a ~> a is one stop: 0 when the search prices length, a TimeModel's stop price for
    duration)."""
    sp = ch[0]  # the dense matrix; the sparse path prices no stop (its sp is empty)
    if sp.shape[0] == 0 or sp[0, 0] == 0.0 or dist <= charge + tol:
        return 0.0
    return sp[0, 0] * np.ceil((dist - charge - tol) / (U + tol) - 1e-9)


@numba.njit(cache=True)
def _dist(P, u, v):
    # P is the (n, 2) points, or around no-fly zones the (n, n + 1) travel matrix padded
    # with a column (so its shape never reads as points)
    if P.shape[1] != 2:
        return P[u, v]
    return np.hypot(P[u, 0] - P[v, 0], P[u, 1] - P[v, 1])


@numba.njit(cache=True)
def _forward(tour, t0, P, nidx, ndist, ncnt, ch, U, tol, W, FC, FE, FN, t1=-1):
    """Recompute the fronts F_t for t0 < t <= t1 (default: to the end).  False when a front
    outgrows the storage."""
    L = len(tour) - 1
    S = FC.shape[1]
    if t0 == 0:
        FC[0, 0] = 0.0
        FE[0, 0] = U
        FN[0] = 1
    for t in range(t0, L if t1 < 0 else t1):
        u = tour[t]
        v = tour[t + 1]
        c, e = _fstep(FC[t], FE[t], FN[t], _dist(P, u, v), nidx[u], ndist[u], ncnt[u],
                      nidx[v], ndist[v], ncnt[v], ch, U, tol, W)
        k = len(c)
        if k > S:
            return False
        FC[t + 1, :k] = c
        FE[t + 1, :k] = e
        FN[t + 1] = k
    return True


@numba.njit(cache=True)
def _backward(tour, t0, P, nidx, ndist, ncnt, ch, U, tol, GT, GV, GN, t1=0):
    """Recompute the cost-to-go G_t for t1 <= t < t0.  False when one outgrows the
    storage."""
    L = len(tour) - 1
    S = GT.shape[1]
    if t0 == L:
        GT[L, 0] = 0.0
        GV[L, 0] = 0.0
        GN[L] = 1
    for t in range(t0 - 1, t1 - 1, -1):
        u = tour[t]
        v = tour[t + 1]
        gt, gv = _bstep(GT[t + 1], GV[t + 1], GN[t + 1], _dist(P, u, v), nidx[u], ndist[u],
                        ncnt[u], nidx[v], ndist[v], ncnt[v], ch, U, tol)
        k = len(gt)
        if k > S:
            return False
        GT[t, :k] = gt
        GV[t, :k] = gv
        GN[t] = k
    return True


@numba.njit(cache=True)
def _prefix(tour, P, E, t0=0, t1=-1):
    """E[t] = Euclidean length of the order up to position t, for t0 < t <= t1 (default
    all)."""
    for t in range(t0, len(tour) - 1 if t1 < 0 else t1):
        E[t + 1] = E[t] + _dist(P, tour[t], tour[t + 1])


@numba.njit(cache=True)
def _shifted(pc, pe, FC, FE, FN, t):
    """The shift delta when the labels (pc, pe) are F_t with every cost + delta, else nan."""
    n = len(pc)
    if n != FN[t] or n == 0:
        return np.nan
    delta = pc[0] - FC[t, 0]
    lim = 1e-12 * (abs(pc[n - 1]) + 1.0)
    for q in range(n):
        if pe[q] != FE[t, q] or abs(pc[q] - FC[t, q] - delta) > lim:
            return np.nan
    return delta


@numba.njit(cache=True)
def _evaluate(tour, a, seq, ns, b, P, nidx, ndist, ncnt, ch, U, tol, W, FC, FE, FN,
              GT, GV, GN, E, win, best, i0=0, i1=0, o0=0):
    """Exact cost of the order that replaces positions a+1..b-1 by seq[:ns] (inf when
    it cannot beat ``best``).  ``win`` is the Euclidean length of the new window
    tour[a] -> seq -> tour[b].  With W < inf (relaxed phase) there is no G: the pass
    runs to the end of the tour.

    ``seq[i0:i1]`` may be a run of the current order, ``tour[o0:o0 + i1 - i0]``
    (the part an Or-opt move only shifts).  Once the labels on it equal the current
    fronts plus a constant, the rest of the run is the current fronts plus that
    constant (the DP from equal labels over equal legs is equal), so the pass jumps
    to its end."""
    L = len(tour) - 1
    relaxed = W < np.inf
    if relaxed:
        tail = E[L] - E[b]
    else:
        tail = GV[b, GN[b] - 1] if GN[b] > 0 else np.inf
    if FN[a] == 0 or FC[a, 0] + win + tail >= best:
        return np.inf
    if not relaxed and FC[a, 0] + win + _stops(ch, win, FE[a, FN[a] - 1], U, tol) + tail >= best:
        return np.inf
    pc = FC[a, :FN[a]].copy()
    pe = FE[a, :FN[a]].copy()
    u = tour[a]
    rest = win
    t = 0
    while t <= ns:
        v = seq[t] if t < ns else tour[b]
        d = _dist(P, u, v)
        pc, pe = _fstep(pc, pe, len(pc), d, nidx[u], ndist[u], ncnt[u], nidx[v], ndist[v],
                        ncnt[v], ch, U, tol, W)
        if len(pc) == 0:
            return np.inf
        rest -= d
        if i0 <= t < i1 - 1:
            delta = _shifted(pc, pe, FC, FE, FN, o0 + t - i0)
            if delta == delta:  # not nan
                o1 = o0 + i1 - 1 - i0
                pc = FC[o1, :FN[o1]] + delta
                pe = FE[o1, :FN[o1]].copy()
                rest -= E[o1] - E[o0 + t - i0]
                t = i1 - 1
                v = seq[t]
        if pc[0] + max(rest, 0.0) + tail >= best:
            return np.inf
        if not relaxed and pc[0] + rest + _stops(ch, rest, pe[-1], U, tol) + tail >= best:
            return np.inf
        u = v
        t += 1
    if not relaxed:
        return _combine(pc, pe, len(pc), GT[b], GV[b], GN[b], tol)
    for t in range(b, L):
        v = tour[t + 1]
        d = _dist(P, u, v)
        pc, pe = _fstep(pc, pe, len(pc), d, nidx[u], ndist[u], ncnt[u], nidx[v], ndist[v],
                        ncnt[v], ch, U, tol, W)
        if len(pc) == 0:
            return np.inf
        if pc[0] + E[L] - E[t + 1] >= best:
            return np.inf
        u = v
    return pc[0]


@numba.njit(cache=True)
def _push(queue, inq, qs, v):
    if v != 0 and not inq[v]:
        n = len(queue)
        queue[(qs[0] + qs[1]) % n] = v
        qs[1] += 1
        inq[v] = True


@numba.njit(cache=True)
def _reverse_seq(tour, a, b, seq):
    """seq = tour[b], tour[b-1], ..., tour[a]."""
    ns = b - a + 1
    for t in range(ns):
        seq[t] = tour[b - t]
    return ns


@numba.njit(cache=True)
def _oropt_seq(tour, p, s, q, rev, seq):
    """Segment tour[p..p+s-1] (reversed if rev) moved between positions q and q+1.
    Returns (a, b, ns) of the rewritten window a+1..b-1."""
    ns = 0
    if q >= p + s:
        a, b = p - 1, q + 1
        for t in range(p + s, q + 1):
            seq[ns] = tour[t]
            ns += 1
        for t in range(s):
            seq[ns] = tour[p + s - 1 - t] if rev else tour[p + t]
            ns += 1
    else:
        a, b = q, p + s
        for t in range(s):
            seq[ns] = tour[p + s - 1 - t] if rev else tour[p + t]
            ns += 1
        for t in range(q + 1, p):
            seq[ns] = tour[t]
            ns += 1
    return a, b, ns


@numba.njit(cache=True)
def _descend(tour, pos, P, nidx, ndist, ncnt, ch, U, tol, W, neigh, FC, FE, FN, GT, GV, GN,
             E, queue, inq, qs, cur, budget, c0=0, c1=-1):
    """First-improvement descent over 2-opt and Or-opt moves from the active locations.

    ``cur[0]`` is the current cost (updated in place), ``cur[1]`` counts the moves
    applied.  Returns _DONE when the queue empties, _BUDGET after ``budget`` candidate
    checks, _GROW when a front outgrows the storage (the caller enlarges it and calls
    again).  With a window ``c0 < c1 < L`` only moves that rewrite positions inside
    ``(c0, c1)`` are tried, and a move refreshes the fronts, the cost-to-go and E inside
    the window only (so it costs O(c1 - c0), not O(L)): F_t for t <= c1 and G_t for
    t >= c0 stay exact, the others are stale until the caller refreshes them."""
    L = len(tour) - 1
    whole = c0 <= 0 and (c1 < 0 or c1 >= L)
    if c1 < 0:
        c1 = L
    relaxed = W < np.inf
    seq = np.empty(L + 1, np.int64)
    bseq = np.empty(L + 1, np.int64)
    checks = 0
    nq = len(queue)
    while qs[1] > 0:
        if checks >= budget:
            return _BUDGET
        v = queue[qs[0]]
        qs[0] = (qs[0] + 1) % nq
        qs[1] -= 1
        inq[v] = False
        pv = pos[v]
        best = cur[0] * (1.0 - 1e-10) if cur[0] < np.inf else np.inf
        found = False
        ba = 0
        bb = 0
        bns = 0
        for wi in range(neigh.shape[1]):
            w = neigh[v, wi]
            if w < 0:
                break
            # 2-opt: new edges (v, w) + (succ v, succ w), or (pred v, pred w) + (v, w)
            for variant in range(2):
                pw = pos[w] if w != 0 else (0 if variant == 0 else L)
                if variant == 0:
                    lo, hi = (pv + 1, pw) if pw > pv else (pw + 1, pv)
                else:
                    lo, hi = (pv, pw - 1) if pw > pv else (pw, pv - 1)
                if lo < 1 or hi > L - 1 or lo >= hi or lo - 1 < c0 or hi + 1 > c1:
                    continue
                checks += 1
                x, y = tour[lo - 1], tour[hi + 1]
                win = (_dist(P, x, tour[hi]) + E[hi] - E[lo] + _dist(P, tour[lo], y))
                a, b = lo - 1, hi + 1
                tailb = (E[L] - E[b]) if relaxed else (GV[b, GN[b] - 1] if GN[b] else np.inf)
                if FN[a] == 0 or FC[a, 0] + win + tailb >= best:
                    continue
                if not relaxed and FC[a, 0] + win + _stops(ch, win, FE[a, FN[a] - 1], U,
                                                           tol) + tailb >= best:
                    continue
                ns = _reverse_seq(tour, lo, hi, seq)
                checks += ns
                val = _evaluate(tour, a, seq, ns, b, P, nidx, ndist, ncnt, ch, U, tol, W,
                                FC, FE, FN, GT, GV, GN, E, win, best)
                if val < best:
                    best = val
                    found = True
                    ba, bb, bns = a, b, ns
                    bseq[:ns] = seq[:ns]
            if found:
                break
            # Or-opt: a segment of 1..3 starting or ending at v, next to w, either way round
            for s in range(1, MAX_SEGMENT + 1):
                for anchor in range(2 if s > 1 else 1):
                    p = pv if anchor == 0 else pv - s + 1
                    if p < 1 or p + s - 1 > L - 1:
                        continue
                    first, last = tour[p], tour[p + s - 1]
                    seglen = E[p + s - 1] - E[p]
                    for side in range(2):
                        if w == 0:
                            q = 0 if side == 0 else L - 1
                        else:
                            q = pos[w] if side == 0 else pos[w] - 1
                        if q >= p - 1 and q <= p + s - 1:
                            continue
                        if min(p - 1, q) < c0 or max(q + 1, p + s) > c1:
                            continue
                        for rev in range(2):
                            f, g = (last, first) if rev else (first, last)
                            ins = _dist(P, tour[q], f) + seglen + _dist(P, g, tour[q + 1])
                            if q >= p + s:
                                a, b = p - 1, q + 1
                                win = (_dist(P, tour[p - 1], tour[p + s]) + E[q] - E[p + s]
                                       + ins)
                            else:
                                a, b = q, p + s
                                win = ins + E[p - 1] - E[q + 1] + _dist(P, tour[p - 1],
                                                                        tour[p + s])
                            checks += 1
                            tailb = ((E[L] - E[b]) if relaxed
                                     else (GV[b, GN[b] - 1] if GN[b] else np.inf))
                            if FN[a] == 0 or FC[a, 0] + win + tailb >= best:
                                continue
                            if not relaxed and FC[a, 0] + win + _stops(
                                    ch, win, FE[a, FN[a] - 1], U, tol) + tailb >= best:
                                continue
                            a, b, ns = _oropt_seq(tour, p, s, q, rev == 1, seq)
                            checks += ns
                            if q >= p + s:
                                i0, i1, o0 = 0, q - p - s + 1, p + s
                            else:
                                i0, i1, o0 = s, s + p - 1 - q, q + 1
                            val = _evaluate(tour, a, seq, ns, b, P, nidx, ndist, ncnt, ch, U,
                                            tol, W, FC, FE, FN, GT, GV, GN, E, win, best,
                                            i0, i1, o0)
                            if val < best:
                                best = val
                                found = True
                                ba, bb, bns = a, b, ns
                                bseq[:ns] = seq[:ns]
                    if found:
                        break
                if found:
                    break
            if found:
                break
        if not found:
            continue
        # apply: rewrite the window, refresh what depends on it, wake its ends
        for t in range(bns):
            tour[ba + 1 + t] = bseq[t]
            pos[bseq[t]] = ba + 1 + t
        cur[1] += 1
        if whole:
            _prefix(tour, P, E)
        else:
            _prefix(tour, P, E, ba, c1)
        if not _forward(tour, ba, P, nidx, ndist, ncnt, ch, U, tol, W, FC, FE, FN,
                        -1 if whole else c1):
            cur[0] = best
            return _GROW
        if not relaxed:
            if not _backward(tour, bb, P, nidx, ndist, ncnt, ch, U, tol, GT, GV, GN,
                             0 if whole else c0):
                cur[0] = best
                return _GROW
        if whole:
            cur[0] = FC[L, 0] if FN[L] > 0 else np.inf
        else:
            cur[0] = best  # the exact cost of the new order (_evaluate's merge with G_b)
        _push(queue, inq, qs, v)
        for t in (ba, ba + 1, bb - 1, bb):
            _push(queue, inq, qs, tour[t])
        if bns > 0:
            _push(queue, inq, qs, bseq[0])
            _push(queue, inq, qs, bseq[bns - 1])
    return _DONE


# ---------------------------------------------------------------------------
# the search state and the driver


def _neighbours(ctx: BatteryContext, k: int) -> np.ndarray:
    """Per point: its k nearest points, then the points nearest to its nearest charge
    nodes (candidates for joining a leg that charges there); padded with -1.

    From the ``(n, n)`` and ``(n, K)`` distance matrices up to :data:`DENSE_POINTS`
    points on the dense station path; beyond, from KD-trees (the same lists but for
    ties between equal distances)."""
    P = ctx.points
    n = len(P)
    if ctx.travel is None and (n > DENSE_POINTS or not ctx.dense):
        return _neighbours_kd(ctx, k)
    D = (np.hypot(*(P[:, None, :] - P[None, :, :]).transpose(2, 0, 1)) if ctx.travel is None
         else ctx.travel.copy())
    np.fill_diagonal(D, np.inf)
    kk = min(k, n - 1)
    near = np.argsort(D, axis=1, kind="stable")[:, :kk]
    extra = np.empty((n, 0), np.int64)
    if len(ctx.nodes) and n > 2:
        to = ctx.to_nodes  # (n, K)
        by_node = np.argsort(to, axis=0, kind="stable")[:STATION_NEIGHBOURS + 1].T  # (K, .)
        own = np.argsort(to, axis=1, kind="stable")[:, :2]  # each point's 2 nearest nodes
        extra = by_node[own].reshape(n, -1)
    out = np.full((n, kk + extra.shape[1]), -1, np.int64)
    for v in range(n):
        seen = []
        for w in list(near[v]) + list(extra[v]):
            w = int(w)
            if w != v and w not in seen:
                seen.append(w)
        out[v, :len(seen)] = seen
    return out


def _kd_nearest(tree: cKDTree, X: np.ndarray, k: int, skip_self: bool) -> np.ndarray:
    """The ``k`` points of ``tree`` nearest to each row of ``X``, nearest first (ties by
    index), without the row's own index when ``skip_self``; padded with -1."""
    q = min(k + (1 if skip_self else 0) + 2, tree.n)
    dist, idx = tree.query(X, q)
    dist, idx = dist.reshape(len(X), q), idx.reshape(len(X), q)
    if skip_self:
        dist = np.where(idx == np.arange(len(X))[:, None], np.inf, dist)
    # exact distances, as the dense matrices compute them; nearest first, ties by index
    # (sort by index, then a stable sort by distance)
    exact = np.where(np.isfinite(dist), np.hypot(*(tree.data[idx] - X[:, None, :]).transpose(
        2, 0, 1)), np.inf)
    by_idx = np.argsort(idx, axis=1, kind="stable")
    idx, exact = np.take_along_axis(idx, by_idx, 1), np.take_along_axis(exact, by_idx, 1)
    srt = np.argsort(exact, axis=1, kind="stable")[:, :k]
    return np.where(np.isfinite(np.take_along_axis(exact, srt, 1)),
                    np.take_along_axis(idx, srt, 1), -1)


def _neighbours_kd(ctx: BatteryContext, k: int) -> np.ndarray:
    """:func:`_neighbours` from KD-trees: no ``(n, n)`` or ``(n, K)`` matrix."""
    P = ctx.points
    n = len(P)
    kk = min(k, n - 1)
    near = _kd_nearest(cKDTree(P), P, kk, True)
    extra = np.empty((n, 0), np.int64)
    K = len(ctx.nodes)
    if K and n > 2:
        by_node = _kd_nearest(cKDTree(P), ctx.nodes, STATION_NEIGHBOURS + 1, False)  # (K, .)
        own = _kd_nearest(cKDTree(ctx.nodes), P, min(2, K), False)  # each point's 2 nodes
        extra = by_node[own].reshape(n, -1)
    cand = np.hstack([near, extra]).astype(np.int64)
    cand[cand == np.arange(n)[:, None]] = -1
    # keep the first occurrence of each candidate, in order (the dense rule): a candidate
    # is a repeat when an equal one sits before it (stable sort by value, then compare)
    by = np.argsort(cand, axis=1, kind="stable")
    val = np.take_along_axis(cand, by, 1)
    again = np.zeros(cand.shape, bool)
    again[:, 1:] = val[:, 1:] == val[:, :-1]
    repeat = np.zeros(cand.shape, bool)
    np.put_along_axis(repeat, by, again, 1)
    keep = (cand >= 0) & ~repeat
    out = np.full(cand.shape, -1, np.int64)
    rows, cols = np.nonzero(keep)
    out[rows, (np.cumsum(keep, axis=1) - 1)[rows, cols]] = cand[rows, cols]
    return np.ascontiguousarray(out)


class BatterySearch:
    """The state of a battery-cost local search over orders (fronts, cost-to-go, queue).

    Parameters
    ----------
    ctx
        :class:`~tourplan.energy.battery.BatteryContext` of the instance and points.
    neighbours
        Nearest locations per location tried as move partners.
    """

    def __init__(self, ctx: BatteryContext, neighbours: int = DEFAULT_NEIGHBOURS):
        self.ctx = ctx
        self.P = np.ascontiguousarray(ctx.points if ctx.travel is None else
                                      np.hstack([ctx.travel, np.zeros((len(ctx.travel), 1))]))
        self.neigh = _neighbours(ctx, neighbours)
        self.args = (ctx.near_idx, ctx.near_dist, ctx.near_cnt, ctx.chains(), ctx.usable, ctx.tol)
        self.S = 2 * ctx.near_idx.shape[1] + 8

    def load(self, order, W: float = np.inf) -> float:
        """Make ``order`` the current order under price ``W``; its (relaxed) cost."""
        self.tour = np.array(order, dtype=np.int64)
        L = len(self.tour) - 1
        self.pos = np.zeros(L, np.int64)
        self.pos[self.tour[:-1]] = np.arange(L)
        self.W = float(W)
        self.E = np.zeros(L + 1)
        self._fronts()
        return self.cost

    def _fronts(self):
        """Every front, cost-to-go and prefix length of the current order, and its cost."""
        L = len(self.tour) - 1
        _prefix(self.tour, self.P, self.E)
        while True:
            self.FC = np.empty((L + 1, self.S))
            self.FE = np.empty((L + 1, self.S))
            self.FN = np.zeros(L + 1, np.int64)
            self.GT = np.empty((L + 1, self.S))
            self.GV = np.empty((L + 1, self.S))
            self.GN = np.zeros(L + 1, np.int64)
            ok = _forward(self.tour, 0, self.P, *self.args, self.W, self.FC, self.FE, self.FN)
            if ok and self.W == np.inf:
                ok = _backward(self.tour, L, self.P, *self.args, self.GT, self.GV, self.GN)
            if ok:
                break
            self.S *= 2
        self.cur = np.array([self.FC[L, 0] if self.FN[L] else np.inf, 0.0])

    @property
    def cost(self) -> float:
        return float(self.cur[0])

    def descend(self, active, deadline: Deadline | None) -> bool:
        """Descent from the ``active`` locations; False when the deadline stopped it.

        Beyond ``2 WINDOW`` locations (and not in the relaxed phase) the descent runs in
        windows of :data:`WINDOW` positions, overlapping by half, left to right: each takes
        the active locations of its first half (the last one all of its own), and its
        moves stay inside it, so a move costs O(WINDOW).  Between windows the fronts are
        carried forward over the new part only; at the end every front is recomputed."""
        L = len(self.tour) - 1
        if L <= 2 * WINDOW or self.W < np.inf:
            return self._window(active, 0, -1, deadline)
        pending = np.zeros(L, bool)
        pending[np.asarray(active, dtype=np.int64)] = True
        half = WINDOW // 2
        valid = L  # F_t (and E) exact for t <= valid
        running = True
        c0 = 0
        while running:
            c1 = min(c0 + WINDOW, L)
            if valid < c1:
                _prefix(self.tour, self.P, self.E, valid, c1)
                if _forward(self.tour, valid, self.P, *self.args, self.W, self.FC, self.FE,
                            self.FN, c1):
                    valid = c1
                else:
                    self.S *= 2
                    self._fronts()
                    valid = L
            at = self.tour[c0 + 1:c1 if c1 == L else c0 + half + 1]
            mine = at[pending[at]]
            pending[mine] = False
            if len(mine):
                moves = self.cur[1]
                running = self._window(mine, c0, c1, deadline)
                if self.cur[1] != moves:
                    valid = min(valid, c1)
            if c1 == L:
                break
            c0 += half
        moves = self.cur[1]
        self._fronts()
        self.cur[1] = moves
        return running

    def _window(self, active, c0: int, c1: int, deadline: Deadline | None) -> bool:
        """The compiled descent from ``active`` with its moves inside positions ``(c0, c1)``
        (``c1 = -1``: the whole order); False when the deadline stopped it."""
        L = len(self.tour) - 1
        queue = np.zeros(max(L, 1), np.int64)
        inq = np.zeros(L, np.bool_)
        qs = np.zeros(2, np.int64)
        for v in active:
            _push(queue, inq, qs, int(v))
        while True:
            code = _descend(self.tour, self.pos, self.P, *self.args, self.W, self.neigh,
                            self.FC, self.FE, self.FN, self.GT, self.GV, self.GN, self.E,
                            queue, inq, qs, self.cur, EVAL_BATCH, c0, c1)
            if code == _DONE:
                return True
            if code == _GROW:
                self.S *= 2
                moves = self.cur[1]
                self._fronts()
                self.cur[1] = moves
            if deadline is not None and deadline.expired():
                return False


def _double_bridge(tour, rng, segment: int):
    """A B C D -> A C B D on two consecutive segments of 1..segment locations."""
    L = len(tour) - 1
    inner = tour[1:L]
    m = len(inner)
    if m < 3:
        return tour.copy(), []
    l1 = int(rng.integers(1, min(segment, m - 1) + 1))
    l2 = int(rng.integers(1, min(segment, m - l1) + 1))
    i = int(rng.integers(0, m - l1 - l2 + 1))
    new = np.concatenate([inner[:i], inner[i + l1:i + l1 + l2], inner[i:i + l1],
                          inner[i + l1 + l2:]])
    touched = {int(x) for x in (inner[i], inner[i + l1 - 1], inner[i + l1],
                                inner[i + l1 + l2 - 1])}
    if i > 0:
        touched.add(int(inner[i - 1]))
    if i + l1 + l2 < m:
        touched.add(int(inner[i + l1 + l2]))
    return np.r_[0, new, 0].astype(np.int64), sorted(touched)


@ENERGY_METHODS.register("battery-search", model=BATTERY.name)
def battery_search(inst, points: np.ndarray, order: np.ndarray, *, seed: int | None = 0,
                   time_limit: float | Deadline | None = None, max_rounds: int = 30,
                   neighbours: int = DEFAULT_NEIGHBOURS, segment: int = 8, model=BATTERY,
                   objective: str | None = None) -> EnergyResult:
    """Visiting order and charging stops together: a battery-cost local search.

    Starts from ``order`` (the tour stage's), descends with 2-opt and Or-opt
    moves priced by the exact battery cost (length with optimal charging
    stops), then runs ``max_rounds`` double-bridge kicks, each kept when the
    descent after it ends shorter.  The result is never longer than
    ``energy="battery"`` on ``order``: it is that plan when nothing better is
    found.

    Parameters
    ----------
    inst
        The instance (stations, ``budget``, ``reserve``, ``depot_charges``).
    points
        ``(m + 1, 2)``: the start, then the service locations.
    order
        Closed start order over ``0..m``, starting and ending at 0.
    seed
        Seed of ``numpy.random.default_rng`` for the queue order and the kicks.
    time_limit
        Seconds for the whole search, or a :class:`~tourplan.deadline.Deadline`
        shared with the caller (checked between batches of moves and before
        each kick); the best plan found by then is returned, with status
        TIME_LIMIT.  Without it the result is deterministic for a given seed.
    max_rounds
        Number of kicks after the first descent (0: descent only).
    neighbours
        Nearest locations per location tried as move partners (the locations
        nearest to each location's two nearest charge nodes are added).
    segment
        Largest segment length a kick moves.
    model
        The battery model (default) or a kind of it, as an object or its spec
        (``tp.TimeModel(speed=..., charge_rate=...)``).
    objective
        ``"length"`` or ``"duration"`` (a model with time); default the model's own
        (:attr:`~tourplan.models.EnergyModel.objective`: duration for the time
        model).  ``"duration"`` first runs this search for length, then (when a
        charging stop has a fixed price, ``swap_time > 0``) the same search with
        each stop priced, and returns whichever order, with its fastest charging
        stops (the DP of ``energy="battery"`` for duration), flies the mission in
        less time: never slower than the plan for length.

    Returns
    -------
    EnergyResult
        ``model="battery"`` (the model's spec), ``order`` the closed order flown, ``route`` with
        its optimal charging stops (built by ``energy="battery"`` on that
        order), ``legs`` the routed leg lengths, ``cost`` their sum,
        ``status=Status.FEASIBLE`` (TIME_LIMIT when the deadline stopped the
        search), ``bound=None`` (no optimality over orders
        is claimed).

    Raises
    ------
    InfeasibleError
        When no order with a charging plan is found: the error of
        ``energy="battery"`` on the start order (its diagnosis: the locations
        that cannot be served, the minimum budget, the first failing leg).

    Notes
    -----
    A candidate move costs O(1) when its lower bound (cheapest label before the
    window + Euclidean window + cheapest completion) rules it out, else one DP
    pass over the rewritten window only.  An applied move refreshes the fronts
    after the window start and the cost-to-go before its end.
    """
    t0 = time.perf_counter()
    deadline = Deadline.of(time_limit)
    model, objective = planned_model(model, objective, "battery-search")
    if max_rounds < 0:
        raise ValueError(f"max_rounds must be >= 0, got {max_rounds!r}")
    if neighbours < 1:
        raise ValueError(f"neighbours must be >= 1, got {neighbours!r}")
    if segment < 1:
        raise ValueError(f"segment must be >= 1, got {segment!r}")
    start = np.asarray(order, dtype=np.int64)
    if objective != "length":
        return _duration_search(inst, points, start, model, t0, deadline, seed=seed,
                                max_rounds=max_rounds, neighbours=neighbours, segment=segment)
    ctx = BatteryContext(inst, points, model)
    rng = np.random.default_rng(seed)
    L = len(start) - 1
    if L <= 2:  # at most one location: a single order
        return _result(ctx, start, start, t0)
    search = BatterySearch(ctx, neighbours)
    start_cost = search.load(start)
    if not np.isfinite(start_cost):
        from .budget import diagnose

        unservable = diagnose(ctx.inst, ctx.points[1:], "battery")
        if unservable or not _feasibility(search, start, rng, deadline):
            if not unservable and deadline.limited and deadline.remaining() <= 0:
                # stopped before any order could be charged: no proof that none can be
                return EnergyResult(cost=None, bound=None, route=None, legs=np.empty(0),
                                    model=model.spec, order=None, status=Status.NO_SOLUTION,
                                    runtime=time.perf_counter() - t0)
            battery_plan(ctx, start)  # raises its InfeasibleError
            raise AssertionError(  # pragma: no cover
                "the search found no charging plan for the start order, energy='battery' did")
        search.load(search.tour.copy())
    best_order, running = _improve(search, rng, deadline, max_rounds, segment)
    return _result(ctx, start, best_order, t0, stopped=not running)


def _improve(search: BatterySearch, rng, deadline, max_rounds: int, segment: int):
    """Descent from the loaded order, then ``max_rounds`` kicks: ``(best order, running)``
    (running False when the deadline stopped it)."""
    L = len(search.tour) - 1
    active = rng.permutation(np.arange(1, L))
    best_order, best = search.tour.copy(), search.cost
    running = search.descend(active, deadline)
    if search.cost < best:
        best_order, best = search.tour.copy(), search.cost
    for _ in range(max_rounds):
        if not running or deadline.expired():
            running = False
            break
        for _try in range(20):  # a kick may leave no charging plan; draw another
            kicked, touched = _double_bridge(best_order, rng, segment)
            if np.isfinite(search.load(kicked)):
                break
        else:
            continue
        running = search.descend(touched, deadline)
        if search.cost < best:
            best_order, best = search.tour.copy(), search.cost
    return best_order, running


def _duration_search(inst, points, start, model, t0, deadline, *, seed, max_rounds, neighbours,
                     segment) -> EnergyResult:
    """``objective="duration"``: the search for length, then (stops with a fixed price) the
    search with each stop priced; the faster of the orders found, with its fastest stops."""
    found = battery_search(inst, points, start, seed=seed, time_limit=deadline,
                           max_rounds=max_rounds, neighbours=neighbours, segment=segment,
                           model=model, objective="length")
    stopped = found.status is Status.TIME_LIMIT
    ctx = BatteryContext(inst, points, model, "duration")
    orders = [np.asarray(found.order, dtype=np.int64)]
    stop, _ = ctx.stop, ctx.leftover
    if stop > 0 and len(start) > 3 and not deadline.expired():
        # the search's price (length + stop per charging stop) is the duration's but for
        # the charge left at the end, which the DP of each order found then accounts
        search = BatterySearch(ctx, neighbours)
        if np.isfinite(search.load(orders[0])):
            better, running = _improve(search, np.random.default_rng(seed), deadline,
                                       max_rounds, segment)
            stopped = stopped or not running
            orders.append(better)
    best = None
    for o in orders:
        try:
            res = battery_plan(ctx, o)
        except InfeasibleError:
            continue  # only on a tolerance edge between the search and the DP
        took = model.timing(inst, res.route).duration
        if best is None or took < best[0]:
            best = (took, res, o)
    _, res, o = best
    return EnergyResult(cost=res.cost, bound=None, route=res.route, legs=res.legs,
                        model=model.spec, order=np.asarray(o, dtype=np.intp),
                        status=Status.TIME_LIMIT if stopped else Status.FEASIBLE,
                        runtime=time.perf_counter() - t0)


def _feasibility(search: BatterySearch, start, rng, deadline) -> bool:
    """Relaxed phase: descend on length + W * energy bought, W tenfold per stall, until
    the exact DP finds a plan for the current order.  True when it does."""
    L = len(start) - 1
    tour = start
    for W in 10.0 ** np.arange(10):  # beyond 1e9 per unit the length no longer matters
        search.load(tour, W)
        search.descend(rng.permutation(np.arange(1, L)), deadline)
        tour = search.tour.copy()
        if np.isfinite(search.ctx.cost(tour)):
            return True
        if deadline.expired():
            return False
    return False


def _result(ctx: BatteryContext, start, order, t0, stopped: bool = False) -> EnergyResult:
    """The battery plan of ``order``, or of ``start`` when that is no longer."""
    try:
        ref = battery_plan(ctx, start)
    except InfeasibleError:
        ref = None  # the start order has no plan: any order found is better
    res = ref
    if not np.array_equal(order, start):
        try:
            res = battery_plan(ctx, order)
        except InfeasibleError:
            # only when the search and the battery DP disagree on a tolerance edge
            if ref is None:
                raise
        if ref is not None and ref.cost <= res.cost:
            res, order = ref, start
    if res is None:
        battery_plan(ctx, start)  # raises its InfeasibleError
    return EnergyResult(cost=res.cost, bound=None, route=res.route, legs=res.legs,
                        model=ctx.model.spec, order=np.asarray(order, dtype=np.intp),
                        status=Status.TIME_LIMIT if stopped else Status.FEASIBLE,
                        runtime=time.perf_counter() - t0)
