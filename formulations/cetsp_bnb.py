"""Proven optima of the close-enough TSP (the whole problem without an energy limit).

A branch and bound over partial disk sequences with SOCP subproblems, in the
manner of Coutinho, da Nascimento, Pessoa and Subramanian (2016).

The bound
    A node is a sequence ``S = (d_1, ..., d_k)`` of disks.  Its bound is the
    optimum of the SOCP

        min  sum_j t_j   s.t.  ||p_j - p_{j-1}|| <= t_j,  ||q_i - c_{d_i}|| <= r_{d_i},

    over turn points ``q_i`` (``p`` is the start, ``q_1 .. q_k``, the start).
    Every tour whose disk order (each disk at the first point where the tour
    meets it) contains ``S`` as a subsequence is at least that long: dropping
    the other disks' points from the tour only shortens it (triangle
    inequality), and what is left is a feasible point of the node's SOCP.
    The bound used is Clarabel's dual objective (less its tolerance), a
    certified lower bound of the SOCP.
Branching
    When the node's optimal tour meets every disk it is a feasible tour, and
    the best possible for every order the node stands for: the node is closed
    (and its length an upper bound).  Otherwise the unmet disk farthest from
    the tour is inserted at each of the ``k + 1`` positions of the sequence;
    every order containing ``S`` contains it at one of them, so the children
    partition the node.  The root is the sequence of the disk farthest from
    the start; its one child with the second disk (the two positions give the
    same tour reversed).
Search
    Best first (least bound), with the incumbent from the close-enough heuristic
    (:func:`tourplan.relocation.close_enough.solve_cetsp`); nodes whose bound is
    within ``rtol`` of the incumbent are pruned.  At the time limit the best tour
    and the least open bound come back (status TIME_LIMIT).

It proves the optimum of instances of 10-20 POIs in seconds to minutes
(the number of open sequences grows quickly with the number of disks a
tour has to turn at).

Radii may be one per POI.

References
----------
W. P. Coutinho, R. Q. do Nascimento, A. A. Pessoa, A. Subramanian, "A
branch-and-bound algorithm for the close-enough traveling salesman problem",
INFORMS J. Comput. 28(4):752-765, 2016.
P. J. Goulart, Y. Chen, "Clarabel: an interior-point solver for conic programs
with quadratic objectives", arXiv:2405.12762, 2024.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass

import numpy as np

from tourplan.deadline import Deadline
from tourplan.relocation.close_enough import sequence_socp
from tourplan.results import Status, Stopwatch

__all__ = [
    "solve", "disk_path", "unmet_disks", "DiskPath", "sequence_socp", "brute_force", "CetspOptimum",
]

@dataclass(frozen=True)
class CetspOptimum:
    """The branch and bound's answer.

    Attributes
    ----------
    length
        The best tour found (a feasible close-enough tour from the start).
    bound
        A certified lower bound on the optimum (``bound <= length``;
        ``length (1 - rtol)`` when ``status`` is OPTIMAL).
    sequence, points
        The best tour's disks with a turn point, in order, and the turn points.
    status
        OPTIMAL, or TIME_LIMIT with the least open bound.
    nodes
        Number of SOCPs solved.
    runtime
        Seconds.
    """

    length: float
    bound: float
    sequence: np.ndarray
    points: np.ndarray
    status: Status
    nodes: int
    runtime: float

    @property
    def gap(self) -> float:
        """``(length - bound) / length`` (0 for a zero-length tour)."""
        return 0.0 if self.length <= 0 else (self.length - self.bound) / self.length


def _radii(radius, n):
    R = np.broadcast_to(np.asarray(radius, dtype=float), (n,)).astype(float)
    if not (np.isfinite(R).all() and (R > 0).all()):
        raise ValueError(f"radius must be finite and > 0 (one or one per POI), got {radius!r}")
    return R


def unmet_disks(P, R, pts, members=()) -> np.ndarray:
    """The disks the polyline ``pts`` misses by more than ``1e-9 max(1, r)`` (``members``
    excepted), the farthest first."""
    a, ab = pts[:-1], np.diff(pts, axis=0)
    L2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("dij,ij->di", P[:, None, :] - a[None], ab)
                / np.where(L2 > 0, L2, 1.0), 0, 1)
    gap = np.hypot(*(a[None] + t[..., None] * ab[None] - P[:, None, :]).transpose(2, 0, 1))
    gap = gap.min(axis=1) - R
    gap[list(members)] = -np.inf
    far = np.flatnonzero(gap > 1e-9 * np.maximum(1.0, R))
    return far[np.argsort(-gap[far], kind="stable")]


@dataclass(frozen=True)
class DiskPath:
    """The answer of :func:`disk_path`.

    Attributes
    ----------
    length
        The shortest path (or closed tour) found through every disk; inf: none below the cap.
    bound
        A certified lower bound on the shortest one (within the cap): every path is at least
        ``bound``.
    turns
        Its turn points, in order (each in the disk of ``sequence`` at the same place).
    sequence
        The disks it turns at, in order.
    end
        The index of its end point in ``ends`` (-1: none found).
    proven
        The search finished (not stopped by the deadline or ``enough``).
    nodes
        SOCPs solved.
    """

    length: float
    bound: float
    turns: np.ndarray
    sequence: np.ndarray
    end: int
    proven: bool
    nodes: int


def disk_path(P, R, s, ends, cap: float, deadline: Deadline, *, closed: bool = False,
              rtol: float = 1e-6, incumbent: tuple[float, np.ndarray] | None = None,
              enough: float = -np.inf, root_lb=None) -> DiskPath:
    """The shortest path from ``s`` through every disk ``(P, R)`` to one of the points
    ``ends`` (``closed``: the closed tour, ``ends = [s]``), where it is below ``cap``.

    The branch and bound of the module docstring over (end, disk sequence) nodes: a node's
    certified SOCP bound (:func:`sequence_socp`, the shortest path from ``s`` through the
    sequence's disks in that order to the end) holds for every path to that end whose disk
    order contains the sequence, since the path meets those disks in some order; a node
    whose optimal path misses a disk ``d`` branches on every position of ``d`` in the
    sequence (every completion puts it somewhere; for a closed tour the two positions around
    a single disk are one tour reversed).  Best first, from each end's root (the disk its
    straight segment from ``s`` misses most, at the bound ``root_lb[e]``, default 0); nodes
    whose bound reaches ``min(cap, incumbent)`` within ``rtol`` are pruned.  A finished
    search (``proven``) proves ``length`` within ``rtol`` of the optimum, or (``length`` inf)
    that no path is below ``cap (1 - rtol)``.  It stops early (``proven`` False, ``bound``
    the least open node's) when a path ``<= enough`` is found or the deadline passes
    (checked before every SOCP).

    Parameters
    ----------
    P, R
        ``(n, 2)`` disk centres and ``(n,)`` radii.
    s
        ``(2,)`` the start.
    ends
        ``(e, 2)`` the possible end points (``[s]`` when ``closed``).
    cap
        Only paths shorter than ``cap`` count (inf: no cap).
    deadline
        Checked before every SOCP.
    closed
        The closed tour from ``s`` (the end is ``s`` and is not a free point).
    rtol
        Relative pruning tolerance.
    incumbent
        ``(length, turn points)`` of a known path to ``ends[0]``.
    enough
        Stop as soon as a path this short is found.
    root_lb
        ``(e,)`` known lower bounds on the paths to each end.
    """
    ends = np.asarray(ends, float).reshape(-1, 2)
    best, best_q, best_seq, best_e = np.inf, None, (), -1
    if incumbent is not None and incumbent[0] < cap:
        best, best_q, best_e = float(incumbent[0]), incumbent[1], 0
        best_seq = tuple(incumbent[2]) if len(incumbent) > 2 else ()
    cut = lambda: min(best, cap) * (1 - rtol)  # noqa: E731
    count = itertools.count()
    heap = []
    for e, z in enumerate(ends):
        lb0 = 0.0 if root_lb is None else float(root_lb[e])
        if lb0 >= cut():
            continue
        first = unmet_disks(P, R, np.vstack([s, z]), ())
        if not len(first):  # the straight segment meets every disk
            d = float(np.hypot(*(z - s)))
            if d < min(best, cap):
                best, best_q, best_seq, best_e = d, np.empty((0, 2)), (), e
            continue
        heap.append((lb0, next(count), e, (int(first[0]),)))
    heapq.heapify(heap)
    proven, nodes = True, 0
    while heap and heap[0][0] < cut():
        if best <= enough or deadline.expired():
            proven = False
            break
        lb_parent, _, e, seq = heapq.heappop(heap)
        end = None if closed else ends[e]
        lb, length, Q = sequence_socp(P, R, s, seq, end=end)
        nodes += 1
        lb = max(lb, lb_parent)
        if lb >= cut():
            continue
        missing = unmet_disks(P, R, np.vstack([s, Q, ends[e]]), seq)
        if not len(missing):
            if length < min(best, cap):
                best, best_q, best_seq, best_e = length, Q, seq, e
            continue
        d = int(missing[0])
        for p in range(1) if closed and len(seq) == 1 else range(len(seq) + 1):
            heapq.heappush(heap, (lb, next(count), e, seq[:p] + (d,) + seq[p:]))
    # finished: every path is >= cut (pruned or closed); stopped: >= the least open bound
    bound = cut() if proven else min(cut(), heap[0][0] if heap else np.inf)
    seq = np.asarray(best_seq, np.intp)
    if best_q is None:
        return DiskPath(np.inf, bound, np.empty((0, 2)), seq, -1, proven, nodes)
    return DiskPath(best, min(bound, best), np.asarray(best_q, float).reshape(-1, 2), seq,
                    best_e, proven, nodes)


def solve(centres, radius, start, *, time_limit: float | Deadline | None = None,
          rtol: float = 1e-6, incumbent: tuple | None = None, seed=0) -> CetspOptimum:
    """The close-enough TSP optimum by branch and bound (see the module docstring).

    Parameters
    ----------
    centres
        ``(n, 2)`` disk centres (POIs).
    radius
        One radius or ``(n,)`` radii.
    start
        ``(2,)`` the start and end of the tour.
    time_limit
        Seconds or a Deadline (checked before every SOCP); None: no limit.
    rtol
        Relative optimality tolerance: nodes whose bound is within ``rtol`` of
        the incumbent are pruned.
    incumbent
        ``(sequence, points)`` of a known tour; default the close-enough heuristic's.
    seed
        Seed of the heuristic incumbent.

    Returns
    -------
    CetspOptimum
        Its ``bound`` is certified: the optimum is at least ``bound`` (a finished search
        gives ``length (1 - rtol)``).
    """
    from tourplan.relocation.close_enough import sequence_length, solve_cetsp

    deadline = Deadline.of(time_limit)
    with Stopwatch() as sw:
        C = np.asarray(centres, dtype=float).reshape(-1, 2)
        n = len(C)
        R = _radii(radius, n)
        s = np.asarray(start, dtype=float).reshape(2)
        if incumbent is None:
            h = solve_cetsp(C, R, s, seed=seed, iterations=min(30 * n, 600))
            incumbent = (h.sequence, h.points)
        pts = np.asarray(incumbent[1], dtype=float).reshape(-1, 2)
        res = disk_path(C, R, s, s[None], np.inf, deadline, closed=True, rtol=rtol,
                        incumbent=(sequence_length(pts, s), pts, incumbent[0]))
    status = Status.OPTIMAL if res.proven else Status.TIME_LIMIT
    return CetspOptimum(length=float(res.length), bound=float(res.bound),
                        sequence=res.sequence, points=res.turns, status=status, nodes=res.nodes,
                        runtime=sw.elapsed)


def brute_force(centres, radius, start) -> float:
    """The optimum over all disk orders with SOCP placement (n <= 8; for tests).

    Every tour meets the disks in some order, and the SOCP of that order is at
    most its length, so the least SOCP over all orders is the optimum.
    """
    C = np.asarray(centres, dtype=float).reshape(-1, 2)
    n = len(C)
    if n > 8:
        raise ValueError(f"brute_force takes at most 8 disks, got {n}")
    best = np.inf
    for perm in itertools.permutations(range(n)):
        if n > 1 and perm[0] > perm[-1]:
            continue  # the reversed order gives the same tour
        _, length, _ = sequence_socp(C, radius, start, perm)
        best = min(best, length)
    return float(best)
