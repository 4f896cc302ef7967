"""Tour improvement: 2-opt and Or-opt with neighbour lists and don't-look bits.

The tour is an array ``tour`` (a cyclic order of ``0..m-1``) with its inverse
``pos``.  Every move is a sequence of 2-opt exchanges, each of which reverses
the shorter side of the cycle, so a move costs ``O(min(L, m - L))`` for a
reversed path of ``L`` locations.  Candidate moves only join a location to one
of its ``K`` nearest neighbours, and a FIFO queue of "active" locations plays
the role of don't-look bits (Bentley 1992): a location leaves the queue when no
improving move starts at it, and re-enters it when one of its tour edges
changes.  The descent therefore ends in a local optimum of the neighbour-list
restricted 2-opt / Or-opt neighbourhoods, and every applied move strictly
shortens the tour.

``"local-search"`` (the default tour method) adds an iterated local search
after the descent: a fixed number of segment-exchange kicks (the double-bridge
``A B C D -> A C B D`` of Martin, Otto and Felten 1991, on two consecutive
segments of at most ``segment`` (default 100) locations at a random position),
each followed by a descent from the six touched locations and kept only if the
tour is not longer; a final descent with every location active ends it.  The
kicks are drawn from ``numpy.random.default_rng(seed)``, so the result is
deterministic for a given seed unless ``time_limit`` cuts the kicks short.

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
"""

from __future__ import annotations

import numba
import numpy as np

from ..deadline import Deadline
from ..results import Status
from .base import TOUR_METHODS, check_tour, make_result, rotate_to_zero, tour_length

__all__ = [
    "two_opt",
    "or_opt",
    "local_search",
    "improve",
    "neighbour_lists",
    "start_tour",
]

DEFAULT_NEIGHBOURS = 10
DEFAULT_SEGMENT = 100
KICK_BATCH = 2000

# ---------------------------------------------------------------------------
# numba kernels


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
def _reverse(tour, pos, b, c):
    """Reverse the path ``b .. c`` (forward), or its complement when that is shorter.

    Both give the same cycle (up to orientation), which is all a symmetric tour needs.
    """
    m = tour.shape[0]
    i = pos[b]
    j = pos[c]
    length = j - i
    if length < 0:
        length += m
    length += 1
    if 2 * length > m:
        i, j = j + 1, i - 1
        if i == m:
            i = 0
        if j < 0:
            j = m - 1
        length = m - length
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
def _exchange(tour, pos, a, b, c, d):
    """2-opt exchange: remove tour edges (a, b), (c, d), add (a, c), (b, d).

    Requires ``b = succ(a)`` and ``d = succ(c)`` in one of the two orientations.
    """
    if _succ(tour, pos, a) == b:
        _reverse(tour, pos, b, c)
    else:
        _reverse(tour, pos, a, d)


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
def _try_two_opt(D, neigh, tour, pos, a, eps, queue, inq, state):
    """Best improving 2-opt move with one new edge (a, c), c a neighbour of a; 0 if none."""
    best = eps
    bb = -1
    bc = -1
    bd = -1
    for direction in range(2):
        b = _succ(tour, pos, a) if direction == 0 else _pred(tour, pos, a)
        dab = D[a, b]
        for k in range(neigh.shape[1]):
            c = neigh[a, k]
            g1 = dab - D[a, c]
            if g1 <= eps:
                break
            d = _succ(tour, pos, c) if direction == 0 else _pred(tour, pos, c)
            if c == b or d == a:
                continue
            gain = g1 + D[c, d] - D[b, d]
            if gain > best:
                best = gain
                bb = b
                bc = c
                bd = d
    if bb < 0:
        return 0.0
    _exchange(tour, pos, a, bb, bc, bd)
    _push(queue, inq, state, a)
    _push(queue, inq, state, bb)
    _push(queue, inq, state, bc)
    _push(queue, inq, state, bd)
    return best


@numba.njit(cache=True)
def _try_or_opt(D, neigh, tour, pos, a, eps, queue, inq, state):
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
            g_rem = D[p, first] + D[last, n] - D[p, n]
            if g_rem <= eps:
                continue
            for end in range(2):
                e = first if end == 0 else last
                o = last if end == 0 else first
                for kk in range(neigh.shape[1]):
                    c = neigh[e, kk]
                    g1 = g_rem - D[e, c]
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
                        gain = g1 + D[c, c2] - D[o, c2]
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
    _exchange(tour, pos, p, f, u, w)
    if u != n:
        _exchange(tour, pos, p, u, n, l)
    if forward and f != l:
        _exchange(tour, pos, u, l, f, w)
    _push(queue, inq, state, a)
    _push(queue, inq, state, p)
    _push(queue, inq, state, n)
    _push(queue, inq, state, u)
    _push(queue, inq, state, w)
    _push(queue, inq, state, f)
    _push(queue, inq, state, l)
    return best


@numba.njit(cache=True)
def _descend(D, neigh, tour, pos, queue, inq, state, use_two, use_or, eps):
    """Apply improving moves until the queue of active locations is empty; return the gain."""
    total = 0.0
    while state[1] > 0:
        a = _pop(queue, inq, state)
        g = 0.0
        if use_two:
            g = _try_two_opt(D, neigh, tour, pos, a, eps, queue, inq, state)
        if g <= 0.0 and use_or:
            g = _try_or_opt(D, neigh, tour, pos, a, eps, queue, inq, state)
        if g > 0.0:
            total += g
            _push(queue, inq, state, a)
    return total


@numba.njit(cache=True)
def _improve(D, neigh, tour, use_two, use_or, eps):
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
    total = 0.0
    while True:
        for i in range(m):
            _push(queue, inq, state, tour[i])
        gain = _descend(D, neigh, tour, pos, queue, inq, state, use_two, use_or, eps)
        total += gain
        if gain <= 0.0:
            return total


@numba.njit(cache=True)
def _kicks(D, neigh, tour, rand, max_segment, use_two, use_or, eps):
    """Iterated local search: one segment-exchange kick per row of ``rand``.

    A kick turns ``A B C D`` into ``A C B D`` for consecutive segments B, C of
    1..max_segment locations; the descent then runs from the six end points.
    The result is kept when the tour is not longer, otherwise undone.
    Returns ``(total change of length, accepted kicks)``.
    """
    m = tour.shape[0]
    pos = np.empty(m, np.int64)
    for i in range(m):
        pos[tour[i]] = i
    queue = np.empty(m, np.int64)
    inq = np.zeros(m, np.bool_)
    state = np.zeros(2, np.int64)
    backup = tour.copy()
    seg = np.empty(2 * max_segment, np.int64)
    total = 0.0
    accepted = 0
    for t in range(rand.shape[0]):
        l1 = 1 + rand[t, 1] % max_segment
        l2 = 1 + rand[t, 2] % max_segment
        if l1 + l2 + 2 > m:
            continue
        i = rand[t, 0] % m
        a_end = tour[i - 1] if i > 0 else tour[m - 1]
        b0 = tour[i]
        jb = i + l1 - 1
        b1 = tour[jb % m]
        c0 = tour[(jb + 1) % m]
        jc = jb + l2
        c1 = tour[jc % m]
        d0 = tour[(jc + 1) % m]
        delta = (D[a_end, c0] + D[c1, b0] + D[b1, d0]
                 - D[a_end, b0] - D[b1, c0] - D[c1, d0])
        for k in range(l1 + l2):
            backup_idx = (i + k) % m
            seg[k] = tour[backup_idx]
        # rewrite positions i .. i+l1+l2-1 as C then B
        for k in range(l2):
            v = seg[l1 + k]
            idx = (i + k) % m
            tour[idx] = v
            pos[v] = idx
        for k in range(l1):
            v = seg[k]
            idx = (i + l2 + k) % m
            tour[idx] = v
            pos[v] = idx
        _push(queue, inq, state, a_end)
        _push(queue, inq, state, b0)
        _push(queue, inq, state, b1)
        _push(queue, inq, state, c0)
        _push(queue, inq, state, c1)
        _push(queue, inq, state, d0)
        gain = _descend(D, neigh, tour, pos, queue, inq, state, use_two, use_or, eps)
        change = delta - gain
        if change <= 0.0:
            total += change
            accepted += 1
            backup[:] = tour
        else:
            tour[:] = backup
            for k in range(m):
                pos[tour[k]] = k
    return total, accepted


# ---------------------------------------------------------------------------
# Python drivers


def neighbour_lists(D: np.ndarray, k: int = DEFAULT_NEIGHBOURS) -> np.ndarray:
    """``(m, k)`` indices of each location's ``k`` nearest others, nearest first.

    Ties are broken by index (stable sort), so the lists are deterministic.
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


def start_tour(D: np.ndarray, start, points=None) -> np.ndarray:
    """The initial cyclic order (length ``m``) for ``start``.

    ``start`` is the name of a tour method (``"greedy"``, ``"christofides"``,
    ``"nearest-neighbour"``, ...) or an order of ``0..m-1``, open (length ``m``)
    or closed (length ``m + 1``, first == last).
    """
    m = len(D)
    if isinstance(start, str):
        _, fn = TOUR_METHODS.resolve(start)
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


def _eps(D: np.ndarray) -> float:
    # gains below this are rounding noise; it keeps the descent from cycling
    top = float(np.max(D)) if D.size else 0.0
    return 1e-10 * top + 1e-300


def improve(D: np.ndarray, start, *, points=None, moves: str = "2-opt+or-opt",
            neighbours: int = DEFAULT_NEIGHBOURS, kicks: int = 0,
            segment: int = DEFAULT_SEGMENT, seed=None,
            time_limit: float | Deadline | None = None) -> np.ndarray:
    """Improve a start tour by local search; return the closed order from 0.

    Parameters
    ----------
    D
        Symmetric ``(m, m)`` distance matrix.
    start
        A tour method name or an order (see :func:`start_tour`).
    moves
        ``"2-opt"``, ``"or-opt"`` or ``"2-opt+or-opt"``.
    neighbours
        Length ``K`` of the neighbour lists.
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

    Returns
    -------
    ndarray
        Closed order (``m + 1`` entries from 0), never longer than the start.
    """
    deadline = Deadline.of(time_limit)
    D = np.ascontiguousarray(D, dtype=float)
    m = len(D)
    cycle = start_tour(D, start, points)
    start_order = rotate_to_zero(cycle)
    if m <= 3:
        return start_order
    use_two = "2-opt" in moves
    use_or = "or-opt" in moves
    if not (use_two or use_or) or moves not in ("2-opt", "or-opt", "2-opt+or-opt"):
        raise ValueError(f"moves must be '2-opt', 'or-opt' or '2-opt+or-opt', got {moves!r}")
    neigh = neighbour_lists(D, neighbours)
    eps = _eps(D)
    tour = cycle.copy()
    _improve(D, neigh, tour, use_two, use_or, eps)
    if kicks > 0 and m >= 8:
        # None means 0 as well: tours are reproducible unless a seed is chosen
        rng = np.random.default_rng(0 if seed is None else seed)
        seg = int(max(1, min(segment, (m - 2) // 2)))
        rand = rng.integers(0, 2**62, size=(int(kicks), 3), dtype=np.int64)
        for lo in range(0, len(rand), KICK_BATCH):
            if deadline.expired():
                break
            _kicks(D, neigh, tour, rand[lo:lo + KICK_BATCH], seg, use_two, use_or, eps)
        _improve(D, neigh, tour, use_two, use_or, eps)
    order = rotate_to_zero(tour)
    check_tour(order, m, "local search")
    # the moves only shorten the tour; this guards against accumulated rounding
    if tour_length(D, order) > tour_length(D, start_order):
        return start_order
    return order


def _method(D, name, moves, *, points, start, neighbours, kicks, segment, seed, time_limit):
    deadline = Deadline.of(time_limit)
    order = improve(D, start, points=points, moves=moves, neighbours=neighbours, kicks=kicks,
                    segment=segment, seed=seed, time_limit=deadline)
    # TIME_LIMIT when the deadline cut the kicks short (asking does not count as a check)
    stopped = kicks > 0 and deadline.limited and deadline.remaining() <= 0
    return make_result(D, order, name, status=Status.TIME_LIMIT if stopped else Status.FEASIBLE)


@TOUR_METHODS.register("2-opt")
def two_opt(D: np.ndarray, *, points=None, seed=None, time_limit=None, start="greedy",
            neighbours: int = DEFAULT_NEIGHBOURS, kicks: int = 0,
            segment: int = DEFAULT_SEGMENT):
    """2-opt local search from ``start`` to a local optimum (Croes 1958).

    Neighbour lists of ``neighbours`` nearest locations and don't-look bits
    (Bentley 1992); each move reverses the shorter side of the tour.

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


@TOUR_METHODS.register("or-opt")
def or_opt(D: np.ndarray, *, points=None, seed=None, time_limit=None, start="greedy",
           neighbours: int = DEFAULT_NEIGHBOURS, kicks: int = 0,
           segment: int = DEFAULT_SEGMENT):
    """Or-opt local search from ``start``: move segments of 1-3 locations (Or 1976).

    A segment is reinserted, in either orientation, next to a neighbour of one
    of its ends.  Options as for :func:`two_opt`.

    Guarantee: never longer than the start tour; no approximation ratio.
    """
    return _method(D, "or-opt", "or-opt", points=points, start=start, neighbours=neighbours,
                   kicks=kicks, segment=segment, seed=seed, time_limit=time_limit)


@TOUR_METHODS.register("local-search")
def local_search(D: np.ndarray, *, points=None, seed=0, time_limit=None, start="greedy",
                 neighbours: int = DEFAULT_NEIGHBOURS, kicks: int | None = None,
                 segment: int = DEFAULT_SEGMENT):
    """Default tour method: greedy start, 2-opt + Or-opt descent, then kicks.

    The 2-opt and Or-opt moves share one queue of active locations, so the
    descent ends in a tour that neither neighbourhood improves.  It is followed
    by ``kicks`` rounds of iterated local search (segment-exchange kicks, see
    the module docstring); ``kicks=None`` means ``20 * m`` capped at 40000.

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

    Guarantee: never longer than the start tour (with ``start="christofides"``
    therefore at most 1.5 x optimal on metric inputs).
    """
    m = len(D)
    if kicks is None:
        kicks = min(20 * m, 40000)
    return _method(D, "local-search", "2-opt+or-opt", points=points, start=start,
                   neighbours=neighbours, kicks=kicks, segment=segment, seed=seed,
                   time_limit=time_limit)
