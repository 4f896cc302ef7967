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

import itertools
from dataclasses import dataclass

import numpy as np

from tourplan.deadline import Deadline
from tourplan.relocation.close_enough import sequence_socp
from tourplan.relocation.disk_paths import DiskPath, disk_path, unmet_disks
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
