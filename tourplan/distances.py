"""Distance matrices and tour arithmetic shared by the tour stage and the exact models.

This is core: it imports nothing from the stages, so both ``tourplan.tour``
and ``formulations.tsp`` build on it without importing each other.
"""

from __future__ import annotations

import numpy as np

from .geometry import as_points, distance_matrix

__all__ = ["distances", "METRICS", "tour_length", "rotate_to_zero", "cycle_from_edges",
           "cycle_from_neighbours"]

METRICS = ("euclidean", "tsplib", "precomputed")


def distances(X, metric: str = "euclidean") -> tuple[np.ndarray, np.ndarray | None]:
    """Validate ``X`` and return ``(D, points)`` for ``metric``.

    ``"euclidean"``: ``X`` is ``(m, 2)`` points; ``"tsplib"``: the same with
    TSPLIB's EUC_2D rule, ``nint`` of the Euclidean distance; ``"precomputed"``:
    ``X`` is a symmetric ``(m, m)`` matrix with a zero diagonal and finite,
    non-negative entries (``points`` is then None).
    """
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; valid: {', '.join(METRICS)}")
    if metric == "precomputed":
        D = np.array(X, dtype=float, copy=True)
        if D.ndim != 2 or D.shape[0] != D.shape[1] or D.shape[0] < 1:
            raise ValueError(
                f"distance matrix must be square (m, m) with m >= 1, got shape {D.shape}"
            )
        if not np.isfinite(D).all() or (D < 0).any():
            raise ValueError("distance matrix must have finite, non-negative entries")
        if not np.allclose(D, D.T, rtol=1e-12, atol=0):
            i, j = np.unravel_index(np.argmax(np.abs(D - D.T)), D.shape)
            raise ValueError(f"distance matrix is not symmetric: D[{i},{j}]={D[i, j]!r}, "
                             f"D[{j},{i}]={D[j, i]!r}")
        if np.any(np.diag(D) != 0):
            raise ValueError("distance matrix must have a zero diagonal")
        D.setflags(write=False)
        return D, None
    pts = as_points(X, "points", min_rows=1)
    D = distance_matrix(pts)
    if metric == "tsplib":
        D = np.floor(D + 0.5)
    D.setflags(write=False)
    return D, pts


def tour_length(D: np.ndarray, order: np.ndarray) -> float:
    """Length of the closed tour ``order`` (first == last) under ``D``."""
    order = np.asarray(order)
    return float(D[order[:-1], order[1:]].sum())


def rotate_to_zero(cycle) -> np.ndarray:
    """Turn a cyclic sequence of the vertices into a closed order starting at 0."""
    cycle = np.asarray(cycle, dtype=np.intp)
    k = int(np.flatnonzero(cycle == 0)[0])
    rolled = np.roll(cycle, -k)
    return np.append(rolled, 0)


def cycle_from_edges(m: int, a, b) -> np.ndarray:
    """The closed order from 0 of the Hamiltonian cycle whose ``m`` edges are ``(a[i], b[i])``.

    Raises ValueError when the edges do not form one cycle through all ``m`` vertices.
    """
    a = np.asarray(a, dtype=np.intp)
    b = np.asarray(b, dtype=np.intp)
    if len(a) != m or len(b) != m or np.any(np.bincount(np.r_[a, b], minlength=m) != 2):
        raise ValueError("the edges do not give every vertex degree 2")
    # each vertex's two neighbours, in a (m, 2) table
    ends = np.r_[a, b]
    other = np.r_[b, a]
    by = np.argsort(ends, kind="stable")
    return cycle_from_neighbours(other[by].reshape(m, 2))


def cycle_from_neighbours(nbr) -> np.ndarray:
    """The closed order from 0 of the cycle in which vertex ``v`` neighbours ``nbr[v, 0]``
    and ``nbr[v, 1]``.  Raises ValueError when that is not one Hamiltonian cycle."""
    nbr = np.asarray(nbr, dtype=np.intp)
    m = len(nbr)
    order = np.empty(m, dtype=np.intp)
    prev, cur = -1, 0
    for t in range(m):
        order[t] = cur
        nxt = nbr[cur, 0] if nbr[cur, 0] != prev else nbr[cur, 1]
        prev, cur = cur, nxt
    if cur != 0 or len(np.unique(order)) != m:
        raise ValueError("the edges form more than one cycle")
    return np.append(order, 0)
