"""Tour improvement: 2-opt, Or-opt and Lin-Kernighan-style 3-opt with candidate lists and
don't-look bits, on a distance matrix or on coordinates alone.

The tour is an array ``tour`` (a cyclic order of ``0..m-1``) with its inverse
``pos``.  Every move is a sequence of 2-opt exchanges, each of which reverses
the shorter side of the cycle, so a move costs ``O(min(L, m - L))`` for a
reversed path of ``L`` locations.  Candidate moves only join a location to one
of its candidates (its ``K`` nearest, plus quadrant neighbours when there are
coordinates: :func:`candidate_lists`, a KD-tree), and a FIFO queue of "active"
locations plays the role of don't-look bits (Bentley 1992): a location leaves
the queue when no improving move starts at it, and re-enters it when one of
its tour edges changes.  The descent therefore ends in a local optimum of the
candidate-restricted neighbourhoods, and every applied move strictly shortens
the tour.  Distances come from ``D`` when it is given, else from the
coordinates (``D=None``): nothing of size ``m x m`` is built then, and the
two paths compute the same floats, so they give the same tour.

``"local-search"`` (the default tour method) adds an iterated local search
after the descent: a fixed number of segment-exchange kicks (the double-bridge
``A B C D -> A C B D`` of Martin, Otto and Felten 1991, on two consecutive
segments of at most ``segment`` (default 200) locations at a random position,
made as three reversals of the shorter side), each followed by a descent from
the six touched locations and kept if the tour is not longer, or if it is
longer by ``x`` with probability ``exp(-x / T)`` (their large-step Markov
chain at temperature ``T``, a small fraction of the mean edge); a rejected
kick is undone from a log of the reversals made.  The best tour seen is
kept (copied only when the walk leaves it) and a final descent with every
location active ends it.  The kicks are drawn from
``numpy.random.default_rng(seed)``, so the result is deterministic for a given
seed unless ``time_limit`` cuts the kicks short.

References
----------
G. A. Croes, "A method for solving traveling-salesman problems", Oper. Res. 6(6), 1958.
I. Or, "Traveling salesman-type combinatorial problems and their relation to the
logistics of regional blood banking", PhD thesis, Northwestern University, 1976.
J. L. Bentley, "Fast algorithms for geometric traveling salesman problems",
ORSA J. Comput. 4(4), 1992.
O. Martin, S. W. Otto, E. W. Felten, "Large-step Markov chains for the traveling
salesman problem", Complex Systems 5(3), 1991.
D. S. Johnson, L. A. McGeoch, "The traveling salesman problem: a case study in
local optimization", in Local Search in Combinatorial Optimization, 1997.
S. Lin, B. W. Kernighan, "An effective heuristic algorithm for the traveling-salesman
problem", Oper. Res. 21(2), 1973.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.spatial import cKDTree

from ..deadline import Deadline
from ..distances import cycle_from_neighbours
from ..results import Status
from ..unionfind import find
from .base import TOUR_METHODS, check_tour, make_result, rotate_to_zero, tour_cost

__all__ = [
    "two_opt",
    "or_opt",
    "local_search",
    "improve",
    "neighbour_lists",
    "candidate_lists",
    "greedy_cycle",
    "start_tour",
    "default_kicks",
]

DEFAULT_NEIGHBOURS = 10
#: Quadrant neighbours per quadrant added to the coordinate candidate lists.
DEFAULT_QUADRANT = 2
DEFAULT_SEGMENT = 100
KICK_BATCH = 2000
#: The moves a descent may use (joined with "+").
MOVES = ("2-opt", "or-opt", "or-3opt")
#: "local-search"'s moves, candidate-list length and kick segment (tuned beside LKH on the
#: paper's n = 1000 instances: docs/tsp.md).
DEFAULT_MOVES = "2-opt+or-3opt"
LS_NEIGHBOURS = 8
LS_SEGMENT = 200
#: "local-search"'s Metropolis acceptance after a kick (fraction of the mean edge length).
LS_TEMPERATURE = 0.03
#: Levels of the Lin-Kernighan-style or-3opt move (3: plain sequential 3-opt; at most
#: MAX_DEPTH).  Deeper moves are the lever on tour quality (beside LKH: docs/tsp.md).
DEFAULT_DEPTH = 24
MAX_DEPTH = 64
#: Beyond level 3 a level whose flip would reverse more than this many positions ends the
#: move (a flip costs min(L, m - L) swaps; no effect below 2 * DEEP_FLIP locations).
DEEP_FLIP = 1000
#: Default kicks of "local-search": this many per location, at most MAX_KICKS.
KICKS_PER_LOCATION = 50
MAX_KICKS = 40000
#: greedy_cycle joins fragments on all pairs of their ends once at most this many remain.
ALL_PAIRS = 1500

# ---------------------------------------------------------------------------
# numba kernels
#
# Every kernel takes ``D`` and ``P``: with ``P`` of shape ``(0, 2)`` distances are
# read from the dense matrix ``D`` (the dense path); otherwise they are computed
# from the coordinates ``P`` (``D`` is then a 1 x 1 placeholder).  The formula is
# scipy's ``cdist`` one, so both paths see the same floating-point distances.


@numba.njit(cache=True, inline="always")
def _d(D, P, a, b):
    if P.shape[0] == 0:
        return D[a, b]
    dx = P[a, 0] - P[b, 0]
    dy = P[a, 1] - P[b, 1]
    return np.sqrt(dx * dx + dy * dy)


@numba.njit(cache=True)
def _succ(tour, pos, v):
    i = pos[v] + 1
    if i == tour.shape[0]:
        i = 0
    return tour[i]


@numba.njit(cache=True)
def _pred(tour, pos, v):
    i = pos[v] - 1
    if i < 0:
        i = tour.shape[0] - 1
    return tour[i]


@numba.njit(cache=True)
def _flip(tour, pos, i, length):
    """Reverse the ``length`` positions ``i, i + 1, ...`` (cyclic): its own inverse."""
    m = tour.shape[0]
    j = i + length - 1
    if j >= m:
        j -= m
    for _ in range(length // 2):
        u = tour[i]
        w = tour[j]
        tour[i] = w
        pos[w] = i
        tour[j] = u
        pos[u] = j
        i += 1
        if i == m:
            i = 0
        j -= 1
        if j < 0:
            j = m - 1


@numba.njit(cache=True)
def _reverse(tour, pos, b, c, log, lst):
    """Reverse the path ``b .. c`` (forward), or its complement when that is shorter.

    Both give the same cycle (up to orientation), which is all a symmetric tour
    needs, so a move costs at most ``m / 2`` swaps.  While ``lst[1]`` is set the
    reversal is written to ``log`` (``lst[0]`` entries; ``lst[2]`` set on overflow)
    so a rejected kick can be undone without copying the tour.
    """
    m = tour.shape[0]
    i = pos[b]
    j = pos[c]
    length = j - i
    if length < 0:
        length += m
    length += 1
    if 2 * length > m:
        i = j + 1
        if i == m:
            i = 0
        length = m - length
    if lst[1]:
        if lst[0] < log.shape[0]:
            log[lst[0], 0] = i
            log[lst[0], 1] = length
            lst[0] += 1
        else:
            lst[2] = 1
    _flip(tour, pos, i, length)
    return i, length


@numba.njit(cache=True)
def _exchange(tour, pos, a, b, c, d, log, lst):
    """2-opt exchange: remove tour edges (a, b), (c, d), add (a, c), (b, d).

    Requires ``b = succ(a)`` and ``d = succ(c)`` in one of the two orientations.
    """
    if _succ(tour, pos, a) == b:
        return _reverse(tour, pos, b, c, log, lst)
    return _reverse(tour, pos, a, d, log, lst)


@numba.njit(cache=True)
def _push(queue, inq, state, v):
    # state[0] = head, state[1] = count; queue is a ring buffer holding each vertex at most once
    if not inq[v]:
        m = queue.shape[0]
        k = state[0] + state[1]
        if k >= m:
            k -= m
        queue[k] = v
        state[1] += 1
        inq[v] = True


@numba.njit(cache=True)
def _pop(queue, inq, state):
    v = queue[state[0]]
    state[0] += 1
    if state[0] == queue.shape[0]:
        state[0] = 0
    state[1] -= 1
    inq[v] = False
    return v


@numba.njit(cache=True)
def _try_two_opt(D, P, neigh, tour, pos, a, eps, queue, inq, state, log, lst):
    """Best improving 2-opt move with one new edge (a, c), c a neighbour of a; 0 if none."""
    best = eps
    bb = -1
    bc = -1
    bd = -1
    for direction in range(2):
        b = _succ(tour, pos, a) if direction == 0 else _pred(tour, pos, a)
        dab = _d(D, P, a, b)
        for k in range(neigh.shape[1]):
            c = neigh[a, k]
            if c < 0:
                break
            g1 = dab - _d(D, P, a, c)
            if g1 <= eps:
                break
            d = _succ(tour, pos, c) if direction == 0 else _pred(tour, pos, c)
            if c == b or d == a:
                continue
            gain = g1 + _d(D, P, c, d) - _d(D, P, b, d)
            if gain > best:
                best = gain
                bb = b
                bc = c
                bd = d
    if bb < 0:
        return 0.0
    _exchange(tour, pos, a, bb, bc, bd, log, lst)
    _push(queue, inq, state, a)
    _push(queue, inq, state, bb)
    _push(queue, inq, state, bc)
    _push(queue, inq, state, bd)
    return best


@numba.njit(cache=True)
def _try_or_opt(D, P, neigh, tour, pos, a, eps, queue, inq, state, log, lst):
    """Best improving move of a segment of 1-3 locations with end a next to a neighbour.

    The segment is inserted between a neighbour c of one of its ends and c's
    successor or predecessor, in whichever orientation the move implies.
    """
    m = tour.shape[0]
    best = eps
    b_first = -1
    b_last = -1
    b_c = -1
    b_c2 = -1
    b_e = -1
    for direction in range(2):
        first = a
        last = a
        mid = -1
        for k in range(1, 4):
            if k > 1:
                if k == 3:
                    mid = last
                last = _succ(tour, pos, last) if direction == 0 else _pred(tour, pos, last)
            if k + 3 > m:
                break
            p = _pred(tour, pos, first) if direction == 0 else _succ(tour, pos, first)
            n = _succ(tour, pos, last) if direction == 0 else _pred(tour, pos, last)
            g_rem = _d(D, P, p, first) + _d(D, P, last, n) - _d(D, P, p, n)
            if g_rem <= eps:
                continue
            for end in range(2):
                e = first if end == 0 else last
                o = last if end == 0 else first
                for kk in range(neigh.shape[1]):
                    c = neigh[e, kk]
                    if c < 0:
                        break
                    g1 = g_rem - _d(D, P, e, c)
                    if g1 <= eps:
                        break
                    if c == first or c == last or c == mid:
                        continue
                    for side in range(2):
                        c2 = _succ(tour, pos, c) if side == 0 else _pred(tour, pos, c)
                        if c2 == first or c2 == last or c2 == mid:
                            continue
                        if (c == p and c2 == n) or (c == n and c2 == p):
                            continue
                        gain = g1 + _d(D, P, c, c2) - _d(D, P, o, c2)
                        if gain > best:
                            best = gain
                            b_first = first
                            b_last = last
                            b_c = c
                            b_c2 = c2
                            b_e = e
    if b_first < 0:
        return 0.0
    # normalise to the forward orientation: segment f..l between p and n, edge u -> w
    f, l = b_first, b_last
    # f is the forward-first end of the segment when walking forward from f reaches l
    # within the segment length (at most 3 locations)
    span = pos[l] - pos[f]
    if span < 0:
        span += m
    if span > 2:
        f, l = l, f
    p = _pred(tour, pos, f)
    n = _succ(tour, pos, l)
    if _succ(tour, pos, b_c) == b_c2:
        u, w = b_c, b_c2
    else:
        u, w = b_c2, b_c
    forward = (b_c == u and b_e == f) or (b_c == w and b_e == l)
    _exchange(tour, pos, p, f, u, w, log, lst)
    if u != n:
        _exchange(tour, pos, p, u, n, l, log, lst)
    if forward and f != l:
        _exchange(tour, pos, u, l, f, w, log, lst)
    _push(queue, inq, state, a)
    _push(queue, inq, state, p)
    _push(queue, inq, state, n)
    _push(queue, inq, state, u)
    _push(queue, inq, state, w)
    _push(queue, inq, state, f)
    _push(queue, inq, state, l)
    return best


@numba.njit(cache=True)
def _between(pos, m, a, b, c, fwd):
    """Is ``b`` on the tour path from ``a`` to ``c`` (inclusive), walking forward if ``fwd``?"""
    x = pos[b] - pos[a]
    y = pos[c] - pos[a]
    if not fwd:
        x = -x
        y = -y
    if x < 0:
        x += m
    if y < 0:
        y += m
    return x <= y


@numba.njit(cache=True)
def _try_or3(D, P, neigh, tour, pos, t1, eps, queue, inq, state, log, lst, depth):
    """Best improving sequential 3-opt move from ``t1`` (Lin-Kernighan depth 3, "or-3opt").

    In the orientation where ``t2`` follows ``t1``: remove (t1, t2), add (t2, t3)
    for a neighbour t3 of t2, remove (t3, t4), add (t4, t5) for a neighbour t5
    of t4, remove (t5, t6) and close with (t6, t1).  Both reconnections are
    searched: t4 before t3 (the first step is a 2-opt flip and t6 is the
    vertex before t5 in the flipped tour) and t4 after t3 (t2 .. t3 closes
    into a cycle that (t5, t6) breaks again: a segment move of any length,
    with or without reversal, which generalises Or-opt).  Both partial sums
    of the gain must stay positive (Lin and Kernighan's gain criterion), so
    the neighbour lists are cut short as soon as they cannot help.  The
    flipped tour is never built while searching: which side of t5 is
    "before" comes from one :func:`_between`.  The move found is applied as
    two or three 2-opt exchanges.
    """
    m = tour.shape[0]
    best = eps
    b1 = -1
    b2 = -1
    b3 = -1
    b4 = -1
    b5 = -1
    b6 = -1
    bcase = 0
    K = neigh.shape[1]
    open_best = eps  # the best case-0 partial move by its open gain, to deepen from
    o2 = -1
    o3 = -1
    o4 = -1
    o5 = -1
    o6 = -1
    for direction in range(2):
        fwd = direction == 0
        t2 = _succ(tour, pos, t1) if fwd else _pred(tour, pos, t1)
        d12 = _d(D, P, t1, t2)
        for k3 in range(K):
            t3 = neigh[t2, k3]
            if t3 < 0:
                break
            g1 = d12 - _d(D, P, t2, t3)
            if g1 <= eps:
                break
            if t3 == t1:
                continue
            for case in range(2):
                # case 0: t4 before t3 (a 2-opt flip); case 1: t4 after t3 (t2 .. t3 a cycle)
                if case == 0:
                    t4 = _pred(tour, pos, t3) if fwd else _succ(tour, pos, t3)
                    if t4 == t2:
                        continue
                else:
                    t4 = _succ(tour, pos, t3) if fwd else _pred(tour, pos, t3)
                    if t4 == t1:
                        continue
                g1b = g1 + _d(D, P, t3, t4)
                for k5 in range(K):
                    t5 = neigh[t4, k5]
                    if t5 < 0:
                        break
                    g2 = g1b - _d(D, P, t4, t5)
                    if g2 <= eps:
                        break
                    if t5 == t1 or t5 == t3 or t5 == t4:
                        continue
                    if case == 0:
                        if _between(pos, m, t2, t5, t4, fwd):  # on the reversed path t2..t4
                            t6 = _succ(tour, pos, t5) if fwd else _pred(tour, pos, t5)
                            if t6 == t4:
                                continue
                        else:
                            t6 = _pred(tour, pos, t5) if fwd else _succ(tour, pos, t5)
                        g3 = g2 + _d(D, P, t5, t6)
                        gain = g3 - _d(D, P, t6, t1)
                        if gain > best:
                            best = gain
                            b1, b2, b3, b4, b5, b6 = t1, t2, t3, t4, t5, t6
                            bcase = 0
                        if depth > 3 and g3 > open_best:
                            open_best = g3
                            o2, o3, o4, o5, o6 = t2, t3, t4, t5, t6
                    else:
                        if not _between(pos, m, t2, t5, t3, fwd):
                            continue  # (t5, t6) must break the cycle t2 .. t3
                        for side in range(2):
                            if side == 0:
                                if t5 == t3:
                                    continue
                                t6 = _succ(tour, pos, t5) if fwd else _pred(tour, pos, t5)
                            else:
                                if t5 == t2:
                                    continue
                                t6 = _pred(tour, pos, t5) if fwd else _succ(tour, pos, t5)
                            gain = g2 + _d(D, P, t5, t6) - _d(D, P, t6, t1)
                            if gain > best:
                                best = gain
                                b1, b2, b3, b4, b5, b6 = t1, t2, t3, t4, t5, t6
                                bcase = 1 + side
    if b1 < 0:
        if o2 < 0:
            return 0.0
        return _deepen(D, P, neigh, tour, pos, t1, o2, o3, o4, o5, o6, open_best, depth, eps,
                       queue, inq, state, log, lst)
    if bcase == 0:
        _exchange(tour, pos, b1, b2, b4, b3, log, lst)
        _exchange(tour, pos, b1, b4, b6, b5, log, lst)
    elif bcase == 1:  # t1 [t2..t5][t6..t3] t4 -> t1 [t6..t3][t2..t5] t4
        _exchange(tour, pos, b1, b2, b5, b6, log, lst)
        _exchange(tour, pos, b2, b6, b3, b4, log, lst)
        _exchange(tour, pos, b1, b5, b6, b4, log, lst)
    else:  # t1 [t2..t6][t5..t3] t4 -> t1 [t6..t2][t3..t5] t4
        _exchange(tour, pos, b1, b2, b6, b5, log, lst)
        _exchange(tour, pos, b2, b5, b3, b4, log, lst)
    _push(queue, inq, state, b1)
    _push(queue, inq, state, b2)
    _push(queue, inq, state, b3)
    _push(queue, inq, state, b4)
    _push(queue, inq, state, b5)
    _push(queue, inq, state, b6)
    return best


@numba.njit(cache=True)
def _deepen(D, P, neigh, tour, pos, t1, t2, t3, t4, t5, t6, g3, depth, eps, queue, inq, state,
            log, lst):
    """Continue a non-improving depth-3 move as Lin and Kernighan do, up to ``depth`` levels.

    The two flips of the partial move (t1 .. t6, open gain ``g3``) are made, then
    each further level removes the closing edge (t1, last), adds (last, t) for
    the neighbour t with the largest open gain, removes (t', t) with t' before
    t (one more flip; an edge added in this move is never removed again) and
    closes with (t', t1).  The tour at the level with the best closed gain is
    kept if that gain is positive; otherwise every flip is undone.  Tentative
    flips are kept out of the kick log; only the kept ones are written to it.  A
    level whose flip would reverse more than :data:`DEEP_FLIP` positions ends the move,
    so the deep levels cost no ``O(m)`` flips on large tours.
    """
    m = tour.shape[0]
    MAXF = 2 * depth
    fi = np.empty(MAXF, np.int64)
    fl = np.empty(MAXF, np.int64)
    added = np.empty((depth + 2, 2), np.int64)
    touched = np.empty(2 * depth + 2, np.int64)
    logging = lst[1]
    lst[1] = 0
    nf = 0
    i, ln = _exchange(tour, pos, t1, t2, t4, t3, log, lst)
    fi[nf] = i
    fl[nf] = ln
    nf += 1
    i, ln = _exchange(tour, pos, t1, t4, t6, t5, log, lst)
    fi[nf] = i
    fl[nf] = ln
    nf += 1
    added[0, 0] = t2
    added[0, 1] = t3
    added[1, 0] = t4
    added[1, 1] = t5
    na = 2
    touched[0] = t1
    touched[1] = t2
    touched[2] = t3
    touched[3] = t4
    touched[4] = t5
    touched[5] = t6
    nt = 6
    best = eps
    best_nf = 0
    best_nt = 0
    G = g3
    last = t6
    for _level in range(depth - 3):
        fwd = _succ(tour, pos, t1) == last
        bg = eps
        b7 = -1
        b8 = -1
        for k in range(neigh.shape[1]):
            t7 = neigh[last, k]
            if t7 < 0:
                break
            g = G - _d(D, P, last, t7)
            if g <= eps:
                break
            if t7 == t1 or t7 == last:
                continue
            t8 = _pred(tour, pos, t7) if fwd else _succ(tour, pos, t7)
            if t8 == last:
                continue
            again = False
            for r in range(na):
                if (added[r, 0] == t7 and added[r, 1] == t8) or \
                        (added[r, 0] == t8 and added[r, 1] == t7):
                    again = True
            if again:
                continue
            g4 = g + _d(D, P, t7, t8)
            if g4 > bg:
                bg = g4
                b7 = t7
                b8 = t8
        if b7 < 0:
            break
        # the level's flip reverses the path last .. b8 (or t1 .. b7) or its complement:
        # longer than DEEP_FLIP positions ends the move (arrays make long flips cost O(m))
        span = pos[b8] - pos[last] if fwd else pos[b7] - pos[t1]
        if span < 0:
            span += m
        span += 1
        if min(span, m - span) > DEEP_FLIP:
            break
        i, ln = _exchange(tour, pos, t1, last, b8, b7, log, lst)
        fi[nf] = i
        fl[nf] = ln
        nf += 1
        added[na, 0] = last
        added[na, 1] = b7
        na += 1
        touched[nt] = b7
        touched[nt + 1] = b8
        nt += 2
        G = bg
        closed = G - _d(D, P, b8, t1)
        if closed > best:
            best = closed
            best_nf = nf
            best_nt = nt
        last = b8
    for r in range(nf - 1, best_nf - 1, -1):
        _flip(tour, pos, fi[r], fl[r])
    lst[1] = logging
    if best_nf == 0:
        return 0.0
    if logging:
        for r in range(best_nf):
            if lst[0] < log.shape[0]:
                log[lst[0], 0] = fi[r]
                log[lst[0], 1] = fl[r]
                lst[0] += 1
            else:
                lst[2] = 1
    for r in range(best_nt):
        _push(queue, inq, state, touched[r])
    return best


@numba.njit(cache=True)
def _descend(D, P, neigh, tour, pos, queue, inq, state, use_two, use_or, use_or3, eps,
             log, lst, depth):
    """Apply improving moves until the queue of active locations is empty; return the gain."""
    total = 0.0
    while state[1] > 0:
        a = _pop(queue, inq, state)
        g = 0.0
        if use_two:
            g = _try_two_opt(D, P, neigh, tour, pos, a, eps, queue, inq, state, log, lst)
        if g <= 0.0 and use_or:
            g = _try_or_opt(D, P, neigh, tour, pos, a, eps, queue, inq, state, log, lst)
        if g <= 0.0 and use_or3:
            g = _try_or3(D, P, neigh, tour, pos, a, eps, queue, inq, state, log, lst, depth)
        if g > 0.0:
            total += g
            _push(queue, inq, state, a)
    return total


@numba.njit(cache=True, nogil=True)  # the CETSP's parallel searches
def _improve(D, P, neigh, tour, use_two, use_or, use_or3, eps, depth):
    """Local optimum from ``tour`` (modified in place); return the gain.

    Don't-look bits can miss a move whose improving end was set aside before a
    change elsewhere made it improving, so the descent is repeated with every
    location active until a whole pass finds nothing: the result is a true
    local optimum of the neighbour-list neighbourhoods.
    """
    m = tour.shape[0]
    pos = np.empty(m, np.int64)
    for i in range(m):
        pos[tour[i]] = i
    queue = np.empty(m, np.int64)
    inq = np.zeros(m, np.bool_)
    state = np.zeros(2, np.int64)
    log = np.empty((1, 2), np.int64)
    lst = np.zeros(3, np.int64)  # not logging
    total = 0.0
    while True:
        for i in range(m):
            _push(queue, inq, state, tour[i])
        gain = _descend(D, P, neigh, tour, pos, queue, inq, state, use_two, use_or, use_or3,
                        eps, log, lst, depth)
        total += gain
        if gain <= 0.0:
            return total


@numba.njit(cache=True, nogil=True)  # the CETSP's parallel searches
def _kicks(D, P, neigh, tour, pos, rand, max_segment, temp, use_two, use_or, use_or3, eps,
           depth, best, fst, ist, log):
    """Iterated local search: one double-bridge kick per row of ``rand``.

    A kick turns ``A B C D`` into ``A C B D`` for consecutive segments B, C of
    1..max_segment locations (three 2-opt exchanges, each reversing the shorter
    side); the descent then runs from the six end points.  The result is kept
    when the tour is not longer, or when it is longer by ``change`` with
    probability ``exp(-change / temp)`` (Metropolis; ``temp = 0``: never);
    otherwise every reversal is undone from the log (so a kick costs what its
    moves cost, never ``O(m)``).  The best tour is tracked across calls:
    ``fst[0]`` is the current length minus the best, ``ist[0]`` is 1 while the
    current tour is the best one (``best`` is then stale and is only written,
    ``O(m)``, when a longer tour is accepted from the best).  Returns ``(total
    change of the current tour's length, accepted kicks)``.
    """
    m = tour.shape[0]
    queue = np.empty(m, np.int64)
    inq = np.zeros(m, np.bool_)
    state = np.zeros(2, np.int64)
    lst = np.zeros(3, np.int64)
    accepted = 0
    total = 0.0
    for t in range(rand.shape[0]):
        l1 = 1 + rand[t, 1] % max_segment
        l2 = 1 + rand[t, 2] % max_segment
        if l1 + l2 + 2 > m:
            continue
        p1 = rand[t, 0] % m
        a1 = tour[p1]
        b1 = tour[(p1 + l1) % m]
        c1 = tour[(p1 + l1 + l2) % m]
        b0 = _succ(tour, pos, a1)
        c0 = _succ(tour, pos, b1)
        d0 = _succ(tour, pos, c1)
        delta = (_d(D, P, a1, c0) + _d(D, P, c1, b0) + _d(D, P, b1, d0)
                 - _d(D, P, a1, b0) - _d(D, P, b1, c0) - _d(D, P, c1, d0))
        lst[0] = 0
        lst[1] = 1
        lst[2] = 0
        # A B C D -> A B^r C D -> A B^r C^r D -> A C B D
        _exchange(tour, pos, a1, b0, b1, c0, log, lst)
        _exchange(tour, pos, b0, c0, c1, d0, log, lst)
        _exchange(tour, pos, a1, b1, c0, d0, log, lst)
        _push(queue, inq, state, a1)
        _push(queue, inq, state, b0)
        _push(queue, inq, state, b1)
        _push(queue, inq, state, c0)
        _push(queue, inq, state, c1)
        _push(queue, inq, state, d0)
        gain = _descend(D, P, neigh, tour, pos, queue, inq, state, use_two, use_or, use_or3,
                        eps, log, lst, depth)
        lst[1] = 0
        change = delta - gain
        if lst[2] == 1:
            # an overflowing log cannot be undone: kept (and taken as the best when it was)
            accepted += 1
            total += change
            if ist[0] == 0:
                fst[0] += change
            continue
        accept = change <= 0.0
        if not accept and temp > 0.0:
            u = (rand[t, 3] >> 10) * (1.0 / 4503599627370496.0)  # uniform in [0, 1)
            accept = u < np.exp(-change / temp)
            if accept and ist[0] == 1:
                # leaving the best tour: undo, save it, redo (the flips are their own inverses)
                for r in range(lst[0] - 1, -1, -1):
                    _flip(tour, pos, log[r, 0], log[r, 1])
                best[:] = tour
                for r in range(lst[0]):
                    _flip(tour, pos, log[r, 0], log[r, 1])
                ist[0] = 0
                fst[0] = 0.0
        if accept:
            accepted += 1
            total += change
            fst[0] += change
            if fst[0] < 0.0:
                fst[0] = 0.0
                ist[0] = 1
        else:
            for r in range(lst[0] - 1, -1, -1):
                _flip(tour, pos, log[r, 0], log[r, 1])
    return total, accepted


@numba.njit(cache=True)
def _greedy_round(P, ei, ej, deg, parent, adj, added, m):
    """Add candidate edges ``(ei[t], ej[t])`` in order unless one makes a vertex of degree 3
    or closes a cycle; return the number of edges in the forest of paths."""
    for t in range(ei.shape[0]):
        a = ei[t]
        b = ej[t]
        if deg[a] >= 2 or deg[b] >= 2:
            continue
        ra = find(parent, a)
        rb = find(parent, b)
        if ra == rb:
            continue
        parent[ra] = rb
        adj[a, deg[a]] = b
        adj[b, deg[b]] = a
        deg[a] += 1
        deg[b] += 1
        added += 1
        if added == m - 1:
            break
    return added


@numba.njit(cache=True)
def _edge_lengths(D, P, ei, ej):
    w = np.empty(ei.shape[0])
    for t in range(ei.shape[0]):
        w[t] = _d(D, P, ei[t], ej[t])
    return w


@numba.njit(cache=True)
def _cand_lengths(D, P, cand):
    m, k = cand.shape
    w = np.full((m, k), np.inf)
    for i in range(m):
        for j in range(k):
            c = cand[i, j]
            if c >= 0:
                w[i, j] = _d(D, P, i, c)
    return w


@numba.njit(cache=True)
def _quadrant_merge(P, pool, poolw, k, q):
    """Each row: the ``k`` nearest of ``pool`` plus the ``q`` nearest in each quadrant
    around the point, nearest first, padded with -1."""
    m = pool.shape[0]
    width = k + 4 * q
    out = np.full((m, width), -1, np.int64)
    for i in range(m):
        cnt = np.zeros(4, np.int64)
        n = 0
        for j in range(pool.shape[1]):
            c = pool[i, j]
            if c < 0 or c == i:
                continue
            dx = P[c, 0] - P[i, 0]
            dy = P[c, 1] - P[i, 1]
            quad = (0 if dx >= 0 else 1) + (0 if dy >= 0 else 2)
            if n < k:
                out[i, n] = c
                n += 1
                cnt[quad] += 1
            elif cnt[quad] < q:
                out[i, n] = c
                n += 1
                cnt[quad] += 1
            if n == width:
                break
    return out


# ---------------------------------------------------------------------------
# Python drivers


def neighbour_lists(D: np.ndarray, k: int = DEFAULT_NEIGHBOURS) -> np.ndarray:
    """``(m, k)`` indices of each location's ``k`` nearest others in the matrix ``D``.

    Nearest first; ties are broken by index (stable sort), so the lists are
    deterministic.  The dense path (no coordinates); :func:`candidate_lists`
    builds the lists from coordinates.
    """
    m = len(D)
    k = int(max(1, min(k, m - 1)))
    W = np.array(D, dtype=float)
    np.fill_diagonal(W, np.inf)
    if k < m - 1:
        part = np.argpartition(W, k, axis=1)[:, : k + 1]
        vals = np.take_along_axis(W, part, axis=1)
        # sort the candidates by (distance, index) and keep k
        keys = np.lexsort((part, vals), axis=1)
        idx = np.take_along_axis(part, keys, axis=1)[:, :k]
    else:
        idx = np.argsort(W, axis=1, kind="stable")[:, :k]
    return np.ascontiguousarray(idx, dtype=np.int64)


def candidate_lists(points: np.ndarray, k: int = DEFAULT_NEIGHBOURS,
                    quadrant: int = DEFAULT_QUADRANT) -> np.ndarray:
    """Candidate neighbours from coordinates: each point's ``k`` nearest others plus the
    ``quadrant`` nearest in each of its four quadrants (among its ``3 k`` nearest).

    A KD-tree query (scipy.spatial.cKDTree), ``O(m k log m)`` time and ``O(m k)``
    memory.  Quadrant neighbours keep clustered inputs connected across gaps
    (Johnson and McGeoch 1997).  Rows are nearest first, padded with -1.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    m = len(points)
    k = int(max(1, min(k, m - 1)))
    pool_k = int(min(m, 3 * k + 1)) if quadrant > 0 else k + 1
    _, pool = cKDTree(points).query(points, pool_k)
    pool = np.where(pool >= m, -1, pool).astype(np.int64).reshape(m, pool_k)
    return _quadrant_merge(points, pool, np.empty(0), k, int(quadrant))


def greedy_cycle(points: np.ndarray, D: np.ndarray | None = None,
                 cand: np.ndarray | None = None) -> np.ndarray:
    """Greedy-edge tour on coordinates without the ``m^2`` edge list (a cyclic order).

    Shortest candidate edges first (:func:`candidate_lists`, ties by index),
    skipping those that give a vertex degree 3 or close a cycle; the path
    fragments left are joined by the same rule on the ``k`` nearest fragment
    ends (k doubling each round), and on all pairs of ends once at most
    :data:`ALL_PAIRS` remain.  ``D`` (optional) supplies the distances.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    m = len(points)
    DD, PP = _dist_args(D, points)
    if cand is None:
        cand = candidate_lists(points)
    deg = np.zeros(m, np.int64)
    parent = np.arange(m, dtype=np.int64)
    adj = np.full((m, 2), -1, np.int64)
    ids = np.arange(m, dtype=np.int64)
    nb = cand
    added = 0
    k = cand.shape[1]
    while added < m - 1:
        if nb is None:
            ids = np.flatnonzero(deg < 2).astype(np.int64)
            if len(ids) <= ALL_PAIRS:
                iu, ju = np.triu_indices(len(ids), 1)
                ei, ej = ids[iu], ids[ju]
            else:
                k = 2 * k
                _, q = cKDTree(points[ids]).query(points[ids], min(k + 1, len(ids)))
                ei = np.repeat(ids, q.shape[1])
                ej = ids[np.minimum(q, len(ids) - 1)].ravel()
        else:
            ei = np.repeat(ids, nb.shape[1])
            ej = nb.ravel()
            nb = None
        keep = (ej >= 0) & (ei != ej)
        ei, ej = ei[keep], ej[keep]
        lo, hi = np.minimum(ei, ej), np.maximum(ei, ej)
        w = _edge_lengths(DD, PP, lo, hi)
        by = np.lexsort((hi, lo, w))
        added = _greedy_round(PP, lo[by], hi[by], deg, parent, adj, added, m)
    ends = np.flatnonzero(deg < 2)
    if m == 1:
        return np.zeros(1, np.int64)
    a, b = ends[0], ends[-1]
    adj[a, deg[a]] = b
    adj[b, deg[b]] = a
    return np.ascontiguousarray(cycle_from_neighbours(adj)[:-1], dtype=np.int64)


def _dist_args(D, points):
    """``(D, P)`` for the kernels: the dense matrix when there is one, else the coordinates."""
    if D is not None:
        return np.ascontiguousarray(D, dtype=np.float64), np.empty((0, 2))
    return np.zeros((1, 1)), np.ascontiguousarray(points, dtype=np.float64)


def start_tour(D: np.ndarray | None, start, points=None, cand=None) -> np.ndarray:
    """The initial cyclic order (length ``m``) for ``start``.

    ``start`` is the name of a tour method (``"greedy"``, ``"christofides"``,
    ``"nearest-neighbour"``, ...) or an order of ``0..m-1``, open (length ``m``)
    or closed (length ``m + 1``, first == last).  With ``points``, ``"greedy"``
    is :func:`greedy_cycle` (candidate edges, no ``m^2`` list).
    """
    m = len(D) if D is not None else len(points)
    if isinstance(start, str):
        name, fn = TOUR_METHODS.resolve(start)
        if name == "greedy" and points is not None:
            return greedy_cycle(points, D, cand)
        if D is None and not getattr(fn, "coordinates", False):
            raise ValueError(f"start {start!r} needs a distance matrix; without one use "
                             f"start='greedy' or 'christofides'")
        order = np.asarray(fn(D, points=points).order, dtype=np.int64)
    else:
        order = np.asarray(start, dtype=np.int64).ravel()
        if len(order) == m + 1 and order[0] == order[-1]:
            order = order[:-1]
        if len(order) != m or not np.array_equal(np.sort(order), np.arange(m)):
            raise ValueError(f"start must be a permutation of 0..{m - 1} (open or closed), "
                             f"got {order.tolist()[:20]}")
        order = np.append(order, order[0])
    cycle = np.ascontiguousarray(order[:-1], dtype=np.int64)
    return cycle


def _eps(D: np.ndarray | None, points=None) -> float:
    # gains below this are rounding noise; it keeps the descent from cycling
    if D is not None:
        top = float(np.max(D)) if D.size else 0.0
    else:
        top = float(np.hypot(*np.ptp(points, axis=0)))
    return 1e-10 * top + 1e-300


def _moves(moves: str) -> tuple[bool, bool, bool]:
    parts = moves.split("+")
    if not parts or any(p not in MOVES for p in parts) or len(set(parts)) != len(parts):
        raise ValueError(f"moves must be '+'-joined names from {', '.join(MOVES)} "
                         f"(e.g. '2-opt+or-opt'), got {moves!r}")
    return "2-opt" in parts, "or-opt" in parts, "or-3opt" in parts


def improve(D: np.ndarray | None, start, *, points=None, moves: str = DEFAULT_MOVES,
            neighbours: int = DEFAULT_NEIGHBOURS, kicks: int = 0,
            segment: int = DEFAULT_SEGMENT, seed=None,
            time_limit: float | Deadline | None = None,
            quadrant: int | None = None, depth: int = DEFAULT_DEPTH,
            temperature: float = 0.0) -> np.ndarray:
    """Improve a start tour by local search; return the closed order from 0.

    Parameters
    ----------
    D
        Symmetric ``(m, m)`` distance matrix, or None with ``points`` (Euclidean
        distances computed from the coordinates: no ``m x m`` matrix).
    start
        A tour method name or an order (see :func:`start_tour`).
    points
        ``(m, 2)`` coordinates behind ``D`` (Euclidean or a nondecreasing
        function of it).  With points the candidate lists come from a KD-tree
        (:func:`candidate_lists`); without, from ``D`` (:func:`neighbour_lists`).
        Where both are given, distances are read from ``D``.
    moves
        ``"+"``-joined names from ``"2-opt"``, ``"or-opt"`` and ``"or-3opt"``
        (the sequential 3-opt move of :func:`_try_or3`, deepened Lin-Kernighan style
        up to ``depth`` levels); default :data:`DEFAULT_MOVES`.
    neighbours
        Length ``K`` of the neighbour lists (nearest neighbours).
    kicks
        Number of segment-exchange kicks of the iterated local search after the descent.
    segment
        Largest segment length in a kick.
    seed
        Seed of the kicks' ``numpy.random.default_rng`` (None is read as 0, so
        results are reproducible by default).
    time_limit
        Seconds, or a :class:`~tourplan.deadline.Deadline` shared with the caller,
        after which the remaining kicks are skipped (checked before each batch of
        :data:`KICK_BATCH` kicks; the descent always finishes).
    quadrant
        Quadrant neighbours per quadrant added to the lists (coordinates only;
        default :data:`DEFAULT_QUADRANT`).
    depth
        Levels of the or-3opt move (3 to :data:`MAX_DEPTH`; default
        :data:`DEFAULT_DEPTH`): beyond 3, a non-improving 3-opt move is continued
        Lin-Kernighan style (:func:`_deepen`), one flip per level.
    temperature
        Acceptance of longer tours after a kick, as a fraction of the mean edge
        length of the descended tour: a kick that lengthens the tour by ``x`` is
        kept with probability ``exp(-x / T)`` (``T = temperature *`` mean edge);
        the best tour seen is returned.  0 (default): only kicks that do not
        lengthen the tour are kept.

    Returns
    -------
    ndarray
        Closed order (``m + 1`` entries from 0), never longer than the start.
    """
    deadline = Deadline.of(time_limit)
    if D is None and points is None:
        raise ValueError("local search needs a distance matrix D or points")
    if points is not None:
        points = np.ascontiguousarray(points, dtype=np.float64)
    if D is not None:
        D = np.ascontiguousarray(D, dtype=float)
    m = len(D) if D is not None else len(points)
    use_two, use_or, use_or3 = _moves(moves)
    if not (np.isfinite(temperature) and temperature >= 0):
        raise ValueError(f"temperature must be a finite number >= 0, got {temperature!r}")
    if not (isinstance(depth, (int, np.integer)) and 3 <= depth <= MAX_DEPTH):
        raise ValueError(f"depth must be an integer 3..{MAX_DEPTH}, got {depth!r}")
    depth = int(depth)
    cand = None
    if points is not None and m > 3:
        cand = candidate_lists(points, neighbours,
                               DEFAULT_QUADRANT if quadrant is None else quadrant)
    cycle = start_tour(D, start, points, cand)
    start_order = rotate_to_zero(cycle)
    if m <= 3:
        return start_order
    neigh = cand if cand is not None else neighbour_lists(D, neighbours)
    DD, PP = _dist_args(D, points)
    eps = _eps(D, points)
    tour = cycle.copy()
    _improve(DD, PP, neigh, tour, use_two, use_or, use_or3, eps, depth)
    if kicks > 0 and m >= 8:
        # None means 0 as well: tours are reproducible unless a seed is chosen
        rng = np.random.default_rng(0 if seed is None else seed)
        seg = int(max(1, min(segment, (m - 2) // 2)))
        rand = rng.integers(0, 2**62, size=(int(kicks), 4), dtype=np.int64)
        pos = np.empty(m, np.int64)
        pos[tour] = np.arange(m)
        best = tour.copy()
        fst = np.zeros(1)
        ist = np.ones(1, np.int64)  # the current tour is the best one
        log = np.empty((4 * m + 4096, 2), np.int64)
        # Metropolis temperature: a fraction of the mean edge of the descended tour
        temp = float(temperature) * tour_cost(D, points, np.append(tour, tour[0])) / m
        for lo in range(0, len(rand), KICK_BATCH):
            if deadline.expired():
                break
            _kicks(DD, PP, neigh, tour, pos, rand[lo:lo + KICK_BATCH], seg, temp, use_two,
                   use_or, use_or3, eps, depth, best, fst, ist, log)
        if ist[0] == 0 and fst[0] > 0.0:
            tour[:] = best
        _improve(DD, PP, neigh, tour, use_two, use_or, use_or3, eps, depth)
    order = rotate_to_zero(tour)
    check_tour(order, m, "local search")
    # the moves only shorten the tour; this guards against accumulated rounding
    if tour_cost(D, points, order) > tour_cost(D, points, start_order):
        return start_order
    return order


def _method(D, name, moves, *, points, start, neighbours, kicks, segment, seed, time_limit,
            depth=DEFAULT_DEPTH, temperature=0.0):
    deadline = Deadline.of(time_limit)
    order = improve(D, start, points=points, moves=moves, neighbours=neighbours, kicks=kicks,
                    segment=segment, seed=seed, time_limit=deadline, depth=depth,
                    temperature=temperature)
    # TIME_LIMIT when the deadline cut the kicks short (asking does not count as a check)
    stopped = kicks > 0 and deadline.limited and deadline.remaining() <= 0
    return make_result(D, order, name, status=Status.TIME_LIMIT if stopped else Status.FEASIBLE,
                       points=points)


@TOUR_METHODS.register("2-opt", coordinates=True)
def two_opt(D: np.ndarray | None, *, points=None, seed=None, time_limit=None, start="greedy",
            neighbours: int = DEFAULT_NEIGHBOURS, kicks: int = 0,
            segment: int = DEFAULT_SEGMENT):
    """2-opt local search from ``start`` to a local optimum (Croes 1958).

    Neighbour lists of ``neighbours`` nearest locations and don't-look bits
    (Bentley 1992); each move reverses the shorter side of the tour.  ``D``
    may be None when ``points`` are given (see :func:`improve`).

    Parameters
    ----------
    start
        ``"greedy"`` (default), ``"christofides"``, ``"nearest-neighbour"``, any
        other tour method name, or an initial order (open or closed).
    neighbours
        Neighbour-list length ``K``.
    kicks, segment, seed
        Optional iterated local search (see :func:`improve`); off by default.

    Guarantee: never longer than the start tour; no approximation ratio.
    """
    return _method(D, "2-opt", "2-opt", points=points, start=start, neighbours=neighbours,
                   kicks=kicks, segment=segment, seed=seed, time_limit=time_limit)


@TOUR_METHODS.register("or-opt", coordinates=True)
def or_opt(D: np.ndarray | None, *, points=None, seed=None, time_limit=None, start="greedy",
           neighbours: int = DEFAULT_NEIGHBOURS, kicks: int = 0,
           segment: int = DEFAULT_SEGMENT):
    """Or-opt local search from ``start``: move segments of 1-3 locations (Or 1976).

    A segment is reinserted, in either orientation, next to a neighbour of one
    of its ends.  Options as for :func:`two_opt`.

    Guarantee: never longer than the start tour; no approximation ratio.
    """
    return _method(D, "or-opt", "or-opt", points=points, start=start, neighbours=neighbours,
                   kicks=kicks, segment=segment, seed=seed, time_limit=time_limit)


@TOUR_METHODS.register("local-search", coordinates=True)
def local_search(D: np.ndarray | None, *, points=None, seed=0, time_limit=None,
                 start="greedy", neighbours: int = LS_NEIGHBOURS,
                 kicks: int | None = None, segment: int = LS_SEGMENT,
                 moves: str = DEFAULT_MOVES, depth: int = DEFAULT_DEPTH,
                 temperature: float = LS_TEMPERATURE):
    """Default tour method: greedy start, 2-opt + or-3opt descent, then kicks.

    The moves share one queue of active locations, so the descent ends in a
    tour that no neighbourhood improves.  It is followed by ``kicks`` rounds
    of iterated local search (segment-exchange kicks, see the module
    docstring); ``kicks=None`` means :func:`default_kicks`.  ``D`` may be
    None when ``points`` are given: nothing of size ``m x m`` is built.

    Parameters
    ----------
    start
        ``"greedy"`` (default), ``"christofides"``, another method name or an order.
    kicks
        Number of kicks (0: plain descent).
    seed
        Seed of the kicks (default 0; None is read as 0 too, so the default
        result is reproducible).
    time_limit
        Seconds after which remaining kicks are skipped.
    moves
        The descent's moves (default ``"2-opt+or-3opt"``, see :func:`improve`).
    neighbours, segment
        Candidate-list length (default 8) and largest kick segment (default 200).
    temperature
        Metropolis acceptance after a kick (default :data:`LS_TEMPERATURE`, a
        fraction of the mean edge; see :func:`improve`); the best tour is returned.
    depth
        Levels of the or-3opt move (default :data:`DEFAULT_DEPTH`, see :func:`improve`).

    Guarantee: never longer than the start tour (with ``start="christofides"``
    therefore at most 1.5 x optimal on metric inputs).
    """
    m = len(D) if D is not None else len(points)
    if kicks is None:
        kicks = default_kicks(m)
    return _method(D, "local-search", moves, points=points, start=start,
                   neighbours=neighbours, kicks=kicks, segment=segment, seed=seed,
                   time_limit=time_limit, depth=depth, temperature=temperature)


def default_kicks(m: int) -> int:
    """The default number of kicks of ``"local-search"`` for ``m`` locations:
    ``min(KICKS_PER_LOCATION * m, MAX_KICKS)`` (50 m, at most 40000)."""
    return int(min(KICKS_PER_LOCATION * m, MAX_KICKS))
