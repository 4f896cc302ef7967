"""The certified branch and bound over disk sequences: the shortest close-enough path or tour.

:func:`disk_path` decides the shortest path from a start through every disk to one of a set
of end points (or the closed tour back to the start), below a cap.  It is the search of
:mod:`formulations.cetsp_bnb` (the close-enough TSP optimum) and of the free-location budget's
flights (:mod:`tourplan.energy.free_budget`), written once here.

References
----------
W. P. Coutinho, R. Q. do Nascimento, A. A. Pessoa, A. Subramanian, "A
branch-and-bound algorithm for the close-enough traveling salesman problem",
INFORMS J. Comput. 28(4):752-765, 2016.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass

import numpy as np

from ..deadline import Deadline
from .close_enough import sequence_socp

__all__ = ["disk_path", "DiskPath", "unmet_disks"]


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

    The branch and bound of :mod:`formulations.cetsp_bnb` (Coutinho et al. 2016) over (end, disk
    sequence) nodes: a node's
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
