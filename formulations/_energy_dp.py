r"""The battery model's exact TSP by label setting over (visited set, last point).

A state is ``(S, v)``: the set ``S`` of service locations visited so far and
the last one ``v``; its labels are ``(length, energy spent since the last
charge on arrival at v)``, Pareto-minimal (less of both is never worse: every
arc open from more spent energy is open from less).  A label moves to
``(S + w, w)`` over an arc of the multigraph
(:func:`formulations._energy_arcs.build_arcs`, tightened): a direct arc adds
its length to the energy, a station arc resets it to the arc's ``arr`` (the
distance from its last charging point), and either is open only when the
energy plus the arc's ``dep_need`` stays within ``Q``.  So the labels of a
state stay few: at most one per last charging point plus those carried
straight.  The multigraph holds the battery model's recharge rule
(:data:`tourplan.models.BATTERY`'s charge nodes and usable budget); this
module adds none of its own.

Pruning.  A label is dropped when its length plus a completion bound reaches
the incumbent (less half the optimality tolerance).  The completion bound
from ``(S, v)`` with energy ``e`` over the unvisited set ``U`` (to ``s``) is
Held and Karp's, path form: with multipliers ``pi`` (those of the 1-tree
ascent on the whole problem, any ``pi`` being valid), a path ``v, w_1, ...,
w_k, s`` costs at least

.. math::

    \min_{w \in U,\, a \in A(v, w) \text{ open from } e} (\ell_a + \pi_w)
    + \min_{w \in U} (c_{ws} + \pi_w) + \mathrm{MST}_\pi(U) - 2 \sum_{w \in U} \pi_w,

``c`` the shortest arc between two points and ``MST_pi`` the spanning tree
of ``U`` under ``c_ij + pi_i + pi_j`` (the path minus its two end edges is a
spanning tree of ``U``).  The ``U``-part is cached per set.  The first term
reads the label's energy, so the bound is monotone in it and pruning
commutes with dominance.  With ``reduced`` (an LP bound of the MILP and the
reduced costs ``d`` of its arc columns) a label also carries ``LP + sum of
max(d, 0) over its arcs + the least such reduced cost into every point not
yet entered``, a bound on every route through it by LP duality; the larger
of the two prunes.  A ``beam`` turns the search into a heuristic (the
``beam`` labels of least bound kept per layer).

Layers.  States are expanded by the number of locations visited, one layer
at a time in chunks (the deadline is asked between chunks); each layer's
candidates are sorted by state and energy and the dominated ones dropped.
Whenever it stops, the bound is the least of ``length + completion bound``
over the layer reached and of the values pruned so far: every route passes
through some label of every layer, or was pruned with at least that value.

References
----------
N. Christofides, A. Mingozzi, P. Toth, "State-space relaxation procedures
for the computation of bounds to routing problems", Networks 11(2), 1981.
M. Held, R. M. Karp, "The traveling-salesman problem and minimum spanning
trees", Operations Research 18(6), 1970.
M. Desrochers, F. Soumis, "A generalized permanent labelling algorithm for
the shortest path problem with time windows", INFOR 26(3), 1988.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numba import types
from numba.typed import Dict

from tourplan.deadline import Deadline

from ._energy_arcs import ENERGY_TOL, Arcs
from .tsp import _one_tree_bound

__all__ = ["DPResult", "solve_dp", "penalties", "DP_MAX_POINTS", "DP_MAX_LABELS"]

DP_MAX_POINTS = 56
"""Most tour points (``s`` included) the label setting is tried on: a state is one int64,
``set * p + last``."""
DP_MAX_LABELS = 4_000_000
"""Most labels one layer may hold (about 0.5 GB with twice as many candidates of 48
bytes); beyond it the DP stops and reports its bound, and the caller goes on with the
MILP."""
_LP_SLACK = 1e-6  # relative slack on an LP bound handed in (HiGHS's tolerances)
_CHUNK = 4_000  # parent labels expanded per numba call (the deadline is asked between)


@dataclass(frozen=True)
class DPResult:
    """What the label setting found.

    Attributes
    ----------
    cost, chosen
        The best route found shorter than the incumbent (its length and its arcs, in
        order from ``s``), or None.
    bound
        A proven lower bound on the optimum (the incumbent's length when the search
        finished without finding a shorter route, less the pruning's tolerance).
    finished
        True when every layer was expanded (so ``min(cost, incumbent)`` is optimal
        within the tolerance).
    reason
        ``"done"``, ``"time"``, ``"labels"`` (a layer outgrew :data:`DP_MAX_LABELS`) or
        ``"beam"`` (a beam search ran to its end).
    labels
        Labels kept over all layers.
    """

    cost: float | None
    chosen: np.ndarray | None
    bound: float
    finished: bool
    reason: str
    labels: int


def _pair_table(arcs: Arcs, p: int):
    """The arcs grouped by ``(tail, head)``: CSR pointers over ``tail * p + head``."""
    key = arcs.tail * p + arcs.head
    order = np.argsort(key, kind="stable")
    ptr = np.zeros(p * p + 1, np.int64)
    np.add.at(ptr, key + 1, 1)
    ptr = np.cumsum(ptr)
    return order.astype(np.int64), ptr


def _shortest(arcs: Arcs, p: int) -> np.ndarray:
    """``(p, p)`` shortest arc between each pair, either way (inf: none)."""
    c = np.full((p, p), np.inf)
    np.minimum.at(c, (arcs.tail, arcs.head), arcs.length)
    c = np.minimum(c, c.T)
    np.fill_diagonal(c, 0.0)
    return c


@numba.njit(cache=True)
def _mst(c, pi, nodes, k):
    """Minimum spanning tree of ``nodes[:k]`` under ``c_ij + pi_i + pi_j`` (Prim)."""
    if k <= 1:
        return 0.0
    key = np.full(k, np.inf)
    used = np.zeros(k, np.bool_)
    key[0] = 0.0
    total = 0.0
    for _ in range(k):
        best = -1
        bk = np.inf
        for j in range(k):
            if not used[j] and key[j] < bk:
                bk = key[j]
                best = j
        if best < 0:
            return np.inf
        used[best] = True
        total += bk
        u = nodes[best]
        for j in range(k):
            if not used[j]:
                w = c[u, nodes[j]] + pi[u] + pi[nodes[j]]
                if w < key[j]:
                    key[j] = w
    return total


@numba.njit(cache=True)
def _rest(mask, p, c, pi, cache):
    """The ``U``-part of the completion bound for the unvisited set ``mask`` (cached)."""
    if mask in cache:
        return cache[mask]
    nodes = np.empty(p, np.int64)
    k = 0
    to0 = np.inf
    spi = 0.0
    for i in range(1, p):
        if (mask >> (i - 1)) & 1:
            nodes[k] = i
            k += 1
            spi += pi[i]
            w = c[i, 0] + pi[i]
            if w < to0:
                to0 = w
    val = _mst(c, pi, nodes, k) + to0 - 2.0 * spi
    cache[mask] = val
    return val


@numba.njit(cache=True)
def _first(v, e, unvisited, optr, oarc, a_head, a_need, a_val, Q, tol):
    """Least ``length + pi_w`` of an arc from ``v``, open from energy ``e``, to ``w`` unvisited.

    ``oarc[optr[v]:optr[v + 1]]`` are the arcs out of ``v`` to locations, by that value.
    """
    for t in range(optr[v], optr[v + 1]):
        a = oarc[t]
        w = a_head[a]
        if (unvisited >> (w - 1)) & 1 and e + a_need[a] <= Q + tol:
            return a_val[a]
    return np.inf


@numba.njit(cache=True)
def _home(v, e, p, ptr, perm, a_len, a_need, Q, tol):
    """The shortest arc from ``v`` back to ``s`` open from energy ``e``."""
    best = np.inf
    base = v * p
    for t in range(ptr[base], ptr[base + 1]):
        a = perm[t]
        if e + a_need[a] <= Q + tol and a_len[a] < best:
            best = a_len[a]
    return best


@numba.njit(cache=True)
def _grow(arr, n):
    out = np.empty(max(2 * len(arr), n), arr.dtype)
    out[:len(arr)] = arr
    return out


@numba.njit(cache=True)
def _expand(keys, Ls, es, Rs, lo, hi, p, full, ptr, perm, optr, oarc, a_head, a_len, a_need,
            a_st, a_arr, a_val, a_rc, min_in, Q, tol, c, pi, cut, cache):
    """Children of the labels ``lo..hi`` that the bound keeps, and the least value pruned.

    ``Rs`` is each label's LP bound (reduced costs); a child's is its parent's plus the
    arc's reduced cost less the least reduced cost into its head (``min_in``).
    Returns ``(key, length, energy, parent, arc, bound, LP bound, count, min pruned)``.
    """
    cap = max(1024, 4 * (hi - lo))
    okey = np.empty(cap, np.int64)
    oL = np.empty(cap)
    oe = np.empty(cap)
    opar = np.empty(cap, np.int64)
    oarc_ = np.empty(cap, np.int64)
    olb = np.empty(cap)
    orc = np.empty(cap)
    n = 0
    pruned = np.inf
    for i in range(lo, hi):
        key = keys[i]
        u = key % p
        mask = key // p
        L = Ls[i]
        e = es[i]
        R = Rs[i]
        for v in range(1, p):
            bit = np.int64(1) << (v - 1)
            if mask & bit:
                continue
            nmask = mask | bit
            unv = full & ~nmask
            base = u * p + v
            if ptr[base] == ptr[base + 1]:
                continue
            rest = 0.0 if unv == 0 else _rest(unv, p, c, pi, cache)
            for t in range(ptr[base], ptr[base + 1]):
                a = perm[t]
                if e + a_need[a] > Q + tol:
                    continue
                ne = a_arr[a] if a_st[a] else e + a_len[a]
                nL = L + a_len[a]
                nR = R + a_rc[a] - min_in[v]
                if nR >= cut:
                    val = nR
                elif nL + rest >= cut:
                    val = nL + rest
                elif unv == 0:
                    val = nL + _home(v, ne, p, ptr, perm, a_len, a_need, Q, tol)
                else:
                    val = nL + rest + _first(v, ne, unv, optr, oarc, a_head, a_need, a_val, Q,
                                             tol)
                if nR > val:
                    val = nR
                if val >= cut:
                    if val < pruned:
                        pruned = val
                    continue
                if n == len(okey):
                    okey = _grow(okey, n + 1)
                    oL = _grow(oL, n + 1)
                    oe = _grow(oe, n + 1)
                    opar = _grow(opar, n + 1)
                    oarc_ = _grow(oarc_, n + 1)
                    olb = _grow(olb, n + 1)
                    orc = _grow(orc, n + 1)
                okey[n] = nmask * p + v
                orc[n] = nR
                oL[n] = nL
                oe[n] = ne
                opar[n] = i
                oarc_[n] = a
                olb[n] = val
                n += 1
    return okey[:n], oL[:n], oe[:n], opar[:n], oarc_[:n], olb[:n], orc[:n], n, pruned


@numba.njit(cache=True)
def _pareto(keys, Ls, es, order):
    """Positions in ``order`` (sorted by key, energy, length) of the non-dominated labels."""
    keep = np.empty(len(order), np.int64)
    n = 0
    prev = -1
    best = np.inf
    for t in range(len(order)):
        i = order[t]
        if keys[i] != prev:
            prev = keys[i]
            best = np.inf
        if Ls[i] < best - 1e-12 * max(1.0, abs(Ls[i])):
            keep[n] = i
            n += 1
            best = Ls[i]
    return keep[:n]


def penalties(c: np.ndarray, upper: float, deadline: Deadline | None = None):
    """Held-Karp multipliers for ``c`` (inf entries priced above any tour) and the 1-tree bound."""
    finite = np.isfinite(c)
    big = 2.0 * (c[finite].max() if finite.any() else 1.0) * len(c) + 1.0
    D = np.where(finite, c, big)
    up = upper if np.isfinite(upper) else big * len(c)
    value, pi = _one_tree_bound(D, up, iterations=max(300, 10 * len(c)), deadline=deadline,
                                with_pi=True)
    return np.asarray(pi, dtype=float), value


def solve_dp(arcs: Arcs, p: int, upper: float, deadline: Deadline, *, opt_tol: float = 1e-7,
             max_labels: int = DP_MAX_LABELS, beam: int | None = None, reduced=None,
             log=None) -> DPResult:
    """The shortest route over the multigraph ``arcs`` shorter than ``upper``, or a bound.

    Parameters
    ----------
    arcs
        The tightened multigraph (:func:`~formulations._energy_arcs.tighten`: its
        ``dep_need`` is read).
    p
        Tour points, ``s`` included (at most :data:`DP_MAX_POINTS`).
    upper
        The incumbent's length (inf without one).  Labels whose bound reaches
        ``upper - opt_tol / 2 * max(1, upper)`` are pruned.
    deadline
        Asked between chunks of labels; past it the search stops with its bound.
    max_labels
        Largest layer kept (labels); beyond it the search stops with its bound.
    reduced
        Optional ``(bound, d)``: an LP bound on every route over ``arcs`` and the reduced
        costs ``d`` of its arc columns (:attr:`BatteryMILP.lp_reduced
        <formulations._energy_battery.BatteryMILP.lp_reduced>`, an LP without the
        symmetry row), so that a route through the arcs ``P`` is at least ``bound +
        sum(max(d, 0) over P)``; labels are pruned by that too.
    beam
        A heuristic instead (beam search): keep only the ``beam`` labels of each layer
        with the least ``length + bound``.  The route found, if any, is returned with
        ``bound = -inf`` and ``finished`` False: it proves nothing.

    Returns
    -------
    DPResult
    """
    if p > DP_MAX_POINTS:
        raise ValueError(f"p must be at most DP_MAX_POINTS = {DP_MAX_POINTS} for the label "
                         f"setting, got {p}")
    log = log or (lambda msg: None)
    Q = float(arcs.Q)
    tol = ENERGY_TOL * Q
    perm, ptr = _pair_table(arcs, p)
    a_len = np.ascontiguousarray(arcs.length, dtype=float)
    a_need = np.ascontiguousarray(arcs.dep_need, dtype=float)
    a_st = np.ascontiguousarray(arcs.station, dtype=np.bool_)
    a_arr = np.where(a_st, arcs.arr, 0.0).astype(float)
    c = _shortest(arcs, p)
    pi, root = penalties(c, upper, deadline)
    a_head = np.ascontiguousarray(arcs.head, dtype=np.int64)
    a_val = a_len + pi[a_head]
    # the arcs out of each point to locations, by length + pi of their head
    to_loc = np.flatnonzero(a_head != 0)
    oarc = to_loc[np.lexsort((a_val[to_loc], arcs.tail[to_loc]))].astype(np.int64)
    optr = np.searchsorted(arcs.tail[oarc], np.arange(p + 1)).astype(np.int64)
    a_rc = np.zeros(len(a_len))
    lp = -np.inf
    if reduced is not None:
        lp, d = reduced
        a_rc = np.maximum(np.asarray(d, dtype=float), 0.0)
        lp -= _LP_SLACK * max(1.0, abs(lp))  # the LP's own tolerances
    # every route enters each point once: the least reduced cost into each, summed
    min_in = np.full(p, np.inf)
    np.minimum.at(min_in, arcs.head, a_rc)
    min_in[~np.isfinite(min_in)] = 0.0
    rc0 = lp + min_in.sum()
    cut = upper - 0.5 * opt_tol * max(1.0, abs(upper)) if np.isfinite(upper) else np.inf
    full = (1 << (p - 1)) - 1
    cache = Dict.empty(types.int64, types.float64)
    keys = np.zeros(1, np.int64)
    Ls = np.zeros(1)
    es = np.zeros(1)
    Rs = np.array([rc0])
    lbs = np.array([max(rc0, _rest(full, p, c, pi, cache)
                        + _first(0, 0.0, full, optr, oarc, a_head, a_need, a_val, Q, tol))])
    log(f"DP: 1-tree {root:.6g}, LP {lp:.6g}, bound at s {lbs[0]:.6g}, incumbent {upper:.6g}")
    pruned = np.inf
    history = []  # per layer: (parent, arc) of the labels kept
    total = 0

    def stop(reason, layer_lbs):
        bound = min(pruned, float(layer_lbs.min()) if len(layer_lbs) else np.inf, upper)
        if beam is not None:
            bound = -np.inf  # the beam dropped labels: no bound
        return DPResult(None, None, bound, False, reason, total)

    for layer in range(1, p):
        parts = []
        lo = 0
        while lo < len(keys):
            if deadline.expired():
                return stop("time", lbs)
            hi = min(lo + _CHUNK, len(keys))
            got = _expand(keys, Ls, es, Rs, lo, hi, p, full, ptr, perm, optr, oarc, a_head,
                          a_len, a_need, a_st, a_arr, a_val, a_rc, min_in, Q, tol, c, pi, cut,
                          cache)
            pruned = min(pruned, got[8])
            parts.append(got[:7])
            lo = hi
            if sum(len(g[0]) for g in parts) > 2 * max_labels:
                return stop("labels", lbs)
        cand = [np.concatenate([g[j] for g in parts]) for j in range(7)]
        if len(cand[0]) == 0:
            break
        order = np.lexsort((cand[1], cand[2], cand[0]))
        keep = _pareto(cand[0], cand[1], cand[2], order)
        if beam is not None and len(keep) > beam:
            keep = keep[np.argpartition(cand[5][keep], beam - 1)[:beam]]
        keys, Ls, es, Rs = cand[0][keep], cand[1][keep], cand[2][keep], cand[6][keep]
        history.append((cand[3][keep], cand[4][keep]))
        lbs = cand[5][keep]
        total += len(keep)
        log(f"DP layer {layer}: {len(keep)} labels of {len(order)}, "
            f"{len(cache)} sets cached, bound {min(pruned, lbs.min(), upper):.6g}")
        cache.clear()
        if len(keep) > max_labels:
            return stop("labels", lbs)
    else:
        # close: back to s from every label of the last layer
        best, bi, ba = np.inf, -1, -1
        for i in range(len(Ls)):
            v = int(keys[i] % p)
            for t in range(ptr[v * p], ptr[v * p + 1]):
                a = int(perm[t])
                if es[i] + a_need[a] <= Q + tol and Ls[i] + a_len[a] < best:
                    best, bi, ba = Ls[i] + a_len[a], i, a
        if bi >= 0 and best < upper:
            chosen = [ba]
            i = bi
            for par, arc in reversed(history):
                chosen.append(int(arc[i]))
                i = int(par[i])
            chosen = np.array(chosen[::-1], dtype=np.intp)
            if beam is not None:
                return DPResult(float(best), chosen, -np.inf, False, "beam", total)
            return DPResult(float(best), chosen, min(float(best), pruned), True, "done", total)
    if beam is not None:
        return DPResult(None, None, -np.inf, False, "beam", total)
    # nothing shorter than the incumbent: it is optimal up to the pruning's tolerance
    return DPResult(None, None, min(pruned, upper), True, "done", total)
