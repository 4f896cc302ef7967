"""Greedy set cover over the exact candidate centres (Johnson, Chvatal).

References
----------
D. S. Johnson, "Approximation algorithms for combinatorial problems",
J. Comput. System Sci. 9(3), 1974, pp. 256-278.

V. Chvatal, "A greedy heuristic for the set-covering problem", Math. Oper.
Res. 4(3), 1979, pp. 233-235.

M. Minoux, "Accelerated greedy algorithms for maximizing submodular set
functions", Optimization Techniques, LNCS 7, 1978, pp. 234-243 (lazy evaluation).
"""

from __future__ import annotations

import numba
import numpy as np

from ..deadline import Deadline
from ..results import CoverResult, Status
from . import candidates as cand_mod
from .base import COVER_METHODS

__all__ = ["greedy", "greedy_cover", "heap_push", "heap_pop"]


# ---------------------------------------------------------------- a binary min-heap of int64 keys
@numba.njit(cache=True)
def heap_push(heap, size, key):
    """Push ``key`` onto ``heap[:size]``; return the new size (``heap`` must have room)."""
    i = size
    heap[i] = key
    while i > 0:
        parent = (i - 1) >> 1
        if heap[parent] <= heap[i]:
            break
        heap[parent], heap[i] = heap[i], heap[parent]
        i = parent
    return size + 1


@numba.njit(cache=True)
def heap_pop(heap, size):
    """Remove the smallest key of ``heap[:size]``; return ``(key, new_size)``."""
    top = heap[0]
    size -= 1
    heap[0] = heap[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and heap[left + 1] < heap[left]:
            child = left + 1
        if heap[i] <= heap[child]:
            break
        heap[i], heap[child] = heap[child], heap[i]
        i = child
    return top, size


@numba.njit(cache=True)
def _greedy_kernel(indptr, indices, n):
    """Lazy greedy: repeatedly take the candidate covering most uncovered POIs (lowest index on
    ties).  Keys encode ``(maxgain - gain) * m + c`` so the heap minimum is that candidate."""
    m = len(indptr) - 1
    covered = np.zeros(n, np.bool_)
    maxgain = 0
    for c in range(m):
        maxgain = max(maxgain, indptr[c + 1] - indptr[c])
    heap = np.empty(m + 1, np.int64)
    size = 0
    for c in range(m):
        g = indptr[c + 1] - indptr[c]
        if g > 0:
            size = heap_push(heap, size, (maxgain - g) * m + c)
    chosen = np.empty(m, np.int64)
    k = 0
    left = n
    while left > 0 and size > 0:
        key, size = heap_pop(heap, size)
        c = key % m
        stale = maxgain - key // m
        g = 0
        for t in range(indptr[c], indptr[c + 1]):
            if not covered[indices[t]]:
                g += 1
        if g == stale:
            # gains only fall, so no other candidate can beat this one now
            chosen[k] = c
            k += 1
            for t in range(indptr[c], indptr[c + 1]):
                p = indices[t]
                if not covered[p]:
                    covered[p] = True
                    left -= 1
        elif g > 0:
            size = heap_push(heap, size, (maxgain - g) * m + c)
    # reverse delete: drop picks made redundant by later ones, latest first
    count = np.zeros(n, np.int64)
    for t in range(k):
        c = chosen[t]
        for s in range(indptr[c], indptr[c + 1]):
            count[indices[s]] += 1
    keep = np.ones(k, np.bool_)
    for t in range(k - 1, -1, -1):
        c = chosen[t]
        redundant = True
        for s in range(indptr[c], indptr[c + 1]):
            if count[indices[s]] < 2:
                redundant = False
                break
        if redundant:
            keep[t] = False
            for s in range(indptr[c], indptr[c + 1]):
                count[indices[s]] -= 1
    return chosen[:k][keep]


def greedy_cover(indptr: np.ndarray, indices: np.ndarray, n: int) -> np.ndarray:
    """Indices of the candidates greedy set cover picks, in the order picked (redundant ones
    dropped).

    Parameters
    ----------
    indptr, indices
        CSR of the POIs (``0..n-1``) each candidate covers; every POI must be
        covered by some candidate.
    n
        Number of POIs.
    """
    if len(indptr) <= 1:
        return np.empty(0, dtype=np.int64)
    return _greedy_kernel(np.asarray(indptr, np.int64), np.asarray(indices, np.int64), int(n))


@COVER_METHODS.register("greedy")
def greedy(points: np.ndarray, radius: float, *,
           time_limit: float | Deadline | None = None) -> CoverResult:
    """Greedy set cover over the exact candidate centres, with a lazy priority queue.

    Builds the candidate centres of :mod:`tourplan.cover.candidates` (POIs and
    the centres of the radius-``r`` circles through pairs of POIs at most
    ``2 r`` apart, without dominated ones), then repeatedly places the
    candidate covering the most still uncovered POIs, lowest candidate index on
    ties.  Gains only decrease, so a candidate whose recomputed gain equals its
    queued gain is taken without rescoring the others (lazy evaluation).
    Finally picks that later picks made redundant are dropped, latest first.
    Each POI is assigned to the nearest placed disk covering it.

    Guarantee: at most ``H(k) <= 1 + ln k`` times the optimum, ``k`` the largest
    number of POIs one candidate covers (Johnson 1974, Chvatal 1979); since
    the candidate set contains an optimal cover, the factor is relative to the
    true minimum number of disks.

    Runs in ``O(n + c log c)`` after the candidates, ``c`` the candidate-POI
    incidences; building the candidates costs ``O(p log n)`` for ``p`` close
    pairs.

    ``time_limit`` (a Deadline from the contract) is checked between the phases of
    building the candidates; when it has passed there,
    :class:`~tourplan.deadline.DeadlineExpired` is raised (dense inputs at a large
    radius have millions of candidates: a caller with a clock falls back to
    another cover).

    Returns
    -------
    CoverResult
        Status FEASIBLE, no bound.

    References
    ----------
    D. S. Johnson, J. Comput. System Sci. 1974; V. Chvatal, Math. Oper. Res.
    1979; M. Minoux, LNCS 7, 1978 (lazy greedy).
    """
    cs = cand_mod.build(points, radius,
                        deadline=None if time_limit is None else Deadline.of(time_limit))
    chosen = greedy_cover(cs.indptr, cs.indices, len(cs.points))
    chosen = np.sort(chosen)
    return CoverResult(cost=len(chosen), centres=cs.centres[chosen], assignment=cs.assign(chosen),
                       radius=radius, method="greedy", status=Status.FEASIBLE)

