"""The exact symmetric TSP and its Held-Karp lower bounds.

:func:`solve` proves optimal tours by branch and cut:

1. A first upper bound from tourplan's local search (greedy start, iterated kicks).
2. The root LP on HiGHS (the Held-Karp bound, strengthened): degree
   constraints ``x(delta(v)) = 2``, ``0 <= x_e <= 1``, subtour constraints
   ``x(E(S)) <= |S| - 1`` and blossoms, separated cheapest first: connected
   components of the support graph, the fast blossom heuristic (Padberg and
   Hong), and only when both find nothing the cuts of the phases of Stoer
   and Wagner's minimum-cut algorithm on the support graph with its edges at
   1 contracted (Padberg and Rinaldi's safe shrinking).  The LP
   starts on the 8-nearest-neighbour edges plus the tour's edges and prices
   the rest from the duals, so its value is a bound over all edges.
3. The LP-guided incumbent: local searches from the greedy tour on the LP
   solution's edges, merged by solving the TSP on the union of their edges
   (tour merging).  Then reduced-cost fixing: an edge whose LP reduced cost
   lifts the bound above the upper bound is in no better tour and is dropped;
   the better the incumbent, the fewer edges remain.
4. One SCIP search (pyscipopt) over the remaining edges with every root-LP
   row, the heuristic tour as incumbent, and a constraint handler that adds
   subtour cuts lazily: for integral solutions (components) and for
   fractional LP solutions (components, shrunken min cuts at the root and at
   every 32nd node), at the root and in the tree, never restarting; and a
   primal heuristic that repeats step 3 on the node LP's solution (SCIP's
   root LP, with its zero-half cuts, guides the local search far better).

Every bound reported is a proven one: the LP bound is computed from dual
values by weak duality (valid even before the LP has converged), the
branch-and-cut bound is SCIP's dual bound, and with integral distances
(TSPLIB) bounds are rounded up.  A time limit returns the best tour and bound with status
TIME_LIMIT; OPTIMAL is reported only when ``bound == cost`` up to tolerance.

:func:`lower_bound` computes the subtour LP (``"held-karp"``) or the
Lagrangian 1-tree bound of Held and Karp by subgradient optimisation
(``"one-tree"``: no LP solver, a numba Prim's algorithm per iteration).  Both
converge to the same value in theory; the subgradient method stops a little
below it.

References
----------
G. Dantzig, R. Fulkerson, S. Johnson, "Solution of a large-scale
traveling-salesman problem", J. Oper. Res. Soc. Am. 2(4), 1954.
M. Held, R. M. Karp, "The traveling-salesman problem and minimum spanning
trees", Oper. Res. 18(6), 1970; "Part II", Math. Program. 1, 1971.
M. Held, P. Wolfe, H. P. Crowder, "Validation of subgradient optimization",
Math. Program. 6, 1974.
M. Padberg, G. Rinaldi, "A branch-and-cut algorithm for the resolution of
large-scale symmetric traveling salesman problems", SIAM Rev. 33(1), 1991.
M. Stoer, F. Wagner, "A simple min-cut algorithm", J. ACM 44(4), 1997.
M. W. Padberg, S. Hong, "On the symmetric travelling salesman problem: a
computational study", Math. Program. Study 12, 1980.
D. L. Applegate, R. E. Bixby, V. Chvatal, W. J. Cook, The Traveling Salesman
Problem: A Computational Study, Princeton University Press, 2006.
"""

from __future__ import annotations

import math
import time

import highspy
import numba
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from tourplan.deadline import Deadline
from tourplan.distances import cycle_from_edges, distances, tour_length
from tourplan.results import BoundResult, Status, Stopwatch, TourResult
from tourplan.tour.base import make_result, trivial_tour
from tourplan.tour.local_search import improve, neighbour_lists, start_tour

from . import _tsp_combs
from ._highs import new_highs, set_time_left
from ._scip import DeadlineStop, optimize

__all__ = ["solve", "lower_bound", "exact", "LOWER_BOUNDS"]

LOWER_BOUNDS = ("held-karp", "one-tree")

_CUT_TOL = 1e-6  # a subtour cut is added when x(delta(S)) < 2 - _CUT_TOL
_SUPPORT_TOL = 1e-9
_INIT_NEIGHBOURS = 8
_SCIP_PARAMS: dict = {}  # extra SCIP parameters for experiments (benchmarks may set them)
_HEUR_FREQ = 5  # the LP-tour heuristic runs at the root and at depths 5, 10, 15, ...
_HEUR_SHARE = 0.1  # ... while it has taken at most this share of SCIP's solving time
_BLOSSOM_HANDLES = True  # blossoms from many candidate handles (_tsp_combs), else Padberg-Hong
_SCIP_BLOSSOM_ROUNDS = 500  # separation rounds of SCIP's root LP that may add blossoms (was 50)
_SCIP_BLOSSOM_TREE = False  # blossoms below the root too (at the nodes with phase cuts)
_TIGHT_ROWS = True  # only the root rows tight at the HiGHS optimum start in SCIP
_TAIL_ROUNDS, _TAIL_RISE = 10, 1e-5  # root blossoms stop when 10 rounds raise the LP < 1e-5
_SCIP_STATS: str | None = None  # a file path: SCIP's statistics of the main search go there


# ---------------------------------------------------------------------------
# input handling


def _matrix(X, metric: str | None) -> np.ndarray:
    """Validated distance matrix for ``X``; ``metric=None`` guesses from the shape."""
    if metric is None:
        arr = np.asarray(X)
        square = arr.ndim == 2 and arr.shape[0] == arr.shape[1] and arr.shape[1] != 2
        metric = "precomputed" if square else "euclidean"
    D, _ = distances(X, metric)
    return np.ascontiguousarray(D, dtype=float)


def _is_integral(D: np.ndarray) -> bool:
    return bool(np.array_equal(D, np.rint(D)))


def _round_bound(bound: float, integral: bool, scale: float) -> float:
    """Round a proven bound up to an integer when every tour length is an integer."""
    if not integral:
        return float(bound)
    # the slack absorbs LP round-off, far below the gap to the next integer
    return float(math.ceil(bound - 1e-6 * max(1.0, scale)))


def _share(deadline: Deadline, fraction: float) -> Deadline:
    """A child deadline with ``fraction`` of what is left (the deadline itself when unlimited)."""
    if not deadline.limited:
        return deadline
    return deadline.child(max(fraction * deadline.remaining(), 1e-3))


# ---------------------------------------------------------------------------
# subtour-elimination LP


def _components(m: int, ei, ej, x) -> tuple[int, np.ndarray]:
    keep = x > _SUPPORT_TOL
    g = csr_matrix((np.ones(int(keep.sum())), (ei[keep], ej[keep])), shape=(m, m))
    return connected_components(g, directed=False)


@numba.njit(cache=True)
def _phase_cuts(W, limit):
    """Stoer and Wagner's minimum cut algorithm on the dense weights ``W`` (modified).

    Each phase orders the active vertices by maximum adjacency; the last one,
    ``t``, with everything merged into it so far, is the cut of the phase, of
    value ``w(t)``; then ``t`` is merged into the one before it.  Some cut of a
    phase is a global minimum cut (Stoer and Wagner 1997).  Returns the cuts of
    the phases whose value is below ``limit`` as rows of a boolean matrix (one
    column per vertex) and their values.
    """
    n = W.shape[0]
    rep = np.arange(n)
    active = np.ones(n, np.bool_)
    sides = np.zeros((n, n), np.bool_)
    values = np.zeros(n)
    found = 0
    w = np.zeros(n)
    added = np.zeros(n, np.bool_)
    for left in range(n, 1, -1):
        first = -1
        for v in range(n):
            if active[v]:
                first = v
                break
        for v in range(n):
            added[v] = False
            w[v] = W[first, v]
        added[first] = True
        s = first
        t = first
        for _ in range(left - 1):
            best = -1
            bw = -1.0
            for v in range(n):
                if active[v] and not added[v] and w[v] > bw:
                    bw = w[v]
                    best = v
            added[best] = True
            s = t
            t = best
            for v in range(n):
                if active[v] and not added[v]:
                    w[v] += W[best, v]
        if w[t] < limit:
            for v in range(n):
                sides[found, v] = rep[v] == t
            values[found] = w[t]
            found += 1
        # merge t into s
        for v in range(n):
            W[s, v] += W[t, v]
            W[v, s] = W[s, v]
            if rep[v] == t:
                rep[v] = s
        W[s, s] = 0.0
        active[t] = False
    return sides[:found], values[:found]


def _min_cuts(m: int, ei, ej, x, *, shrink: bool = True) -> list[np.ndarray]:
    """Sides of cuts with ``x(delta(S)) < 2`` among the cuts of Stoer and Wagner's phases.

    Finds a violated subtour constraint whenever one exists (a global minimum
    cut is among the phases' cuts); the caller re-evaluates every cut.  The
    edges at 1 are contracted first (Padberg and Rinaldi's safe shrinking: with
    degrees 2, a cut of value < 2 between the ends of such an edge stays below
    2 when one end moves to the other side).  One pass is a compiled O(k^3) on
    the k shrunken vertices (milliseconds at k = 600), so it takes no deadline.
    """
    one = (x >= 1 - _SUPPORT_TOL) & shrink
    shrunk, label = connected_components(
        csr_matrix((np.ones(int(one.sum())), (ei[one], ej[one])), shape=(m, m)), directed=False)
    keep = (x > _SUPPORT_TOL) & (label[ei] != label[ej])
    if shrunk < 2:
        return []
    W = np.zeros((shrunk, shrunk))
    np.add.at(W, (label[ei[keep]], label[ej[keep]]), x[keep])
    W = W + W.T
    sides, _ = _phase_cuts(W, 2.0 - _CUT_TOL)
    return [side[label] for side in sides]


class _SubtourLP:
    """The subtour-elimination LP on HiGHS, with column generation over all edges."""

    def __init__(self, D: np.ndarray, tour_order: np.ndarray, *,
                 neighbours: int = _INIT_NEIGHBOURS, blossoms: bool = False):
        self.D = D
        self.use_blossoms = blossoms
        m = self.m = len(D)
        self.in_model = np.zeros((m, m), dtype=bool)
        self.ei = np.empty(0, dtype=np.intp)
        self.ej = np.empty(0, dtype=np.intp)
        # row k: sum over the sets S of rows[k] of x(E(S)) <= rhs[k]; subtour cuts have one
        # set (the smaller side), blossoms a handle and their teeth
        self.cuts: list[np.ndarray] = []  # the subtour cuts' sets (boolean masks)
        self.rows: list[list[np.ndarray]] = []
        self.rhs: list[float] = []
        self._cut_keys: set[bytes] = set()
        self.h = new_highs()
        self.h.setOptionValue("random_seed", 0)
        self.h.addRows(m, np.full(m, 2.0), np.full(m, 2.0), 0, np.zeros(m, np.int32),
                       np.empty(0, np.int32), np.empty(0))
        neigh = neighbour_lists(D, neighbours)
        a = np.repeat(np.arange(m), neigh.shape[1])
        b = neigh.ravel()
        t = np.asarray(tour_order)
        a = np.concatenate([a, t[:-1]])
        b = np.concatenate([b, t[1:]])
        self.add_edges(a, b)
        self.bound = -np.inf
        self.x = None

    # -- model building

    def add_edges(self, a, b) -> int:
        a, b = np.minimum(a, b), np.maximum(a, b)
        ok = a != b
        a, b = a[ok], b[ok]
        key = np.unique(a * self.m + b)
        a, b = key // self.m, key % self.m
        new = ~self.in_model[a, b]
        a, b = a[new], b[new]
        if len(a) == 0:
            return 0
        self.in_model[a, b] = True
        starts, idx, vals = [], [], []
        nnz = 0
        sets, row_of = self._sets()
        member = sets.T if len(sets) else None  # (m, number of sets)
        for u, v in zip(a.tolist(), b.tolist(), strict=True):
            starts.append(nnz)
            rows = [u, v]
            coef = [1.0, 1.0]
            if member is not None:
                inside = np.flatnonzero(member[u] & member[v])
                if len(inside):
                    r, c = np.unique(row_of[inside], return_counts=True)
                    rows.extend((self.m + r).tolist())
                    coef.extend(c.astype(float).tolist())
            idx.extend(rows)
            vals.extend(coef)
            nnz += len(rows)
        n = len(a)
        self.h.addCols(n, self.D[a, b], np.zeros(n), np.ones(n), nnz,
                       np.array(starts, np.int32), np.array(idx, np.int32),
                       np.array(vals, dtype=float))
        self.ei = np.concatenate([self.ei, a])
        self.ej = np.concatenate([self.ej, b])
        return n

    def add_cut(self, side: np.ndarray) -> bool:
        """Add ``x(E(S)) <= |S| - 1`` for the smaller side S of ``side``; False if known."""
        side = np.asarray(side, dtype=bool)
        if side.sum() * 2 > self.m:
            side = ~side
        if side.sum() < 2:
            return False
        key = np.packbits(side).tobytes()
        if key in self._cut_keys:
            return False
        self._cut_keys.add(key)
        self.cuts.append(side)
        self._add_row([side], float(side.sum() - 1))
        return True

    def _sets(self) -> tuple[np.ndarray, np.ndarray]:
        """Every set of every row as a (number of sets, m) boolean matrix, and its row."""
        if not self.rows:
            return np.zeros((0, self.m), dtype=bool), np.zeros(0, dtype=np.intp)
        sets = np.array([S for row in self.rows for S in row])
        row_of = np.repeat(np.arange(len(self.rows)), [len(row) for row in self.rows])
        return sets, row_of

    def _add_row(self, row: list[np.ndarray], rhs: float) -> None:
        coef = np.zeros(len(self.ei))
        for S in row:
            coef += S[self.ei] & S[self.ej]
        cols = np.flatnonzero(coef).astype(np.int32)
        self.h.addRow(-highspy.kHighsInf, rhs, len(cols), cols, coef[cols])
        self.rows.append(row)
        self.rhs.append(rhs)

    def blossoms(self) -> int:
        """Add violated blossom inequalities; return how many.

        With ``_BLOSSOM_HANDLES`` (the default), those of
        :func:`formulations._tsp_combs.blossoms` (many candidate handles, any odd
        edge set).  Otherwise the fast heuristic of Padberg and Hong:
        handles are the connected components of the fractional edges
        (``0 < x_e < 1``); the teeth of a handle ``H`` are the edges with
        ``x_e = 1`` and one end in ``H``.  With an odd number ``k >= 3`` of
        pairwise disjoint teeth, ``x(E(H)) + sum_teeth x_e <= |H| + (k - 1) / 2``
        holds for every tour (a comb whose teeth have two locations; Padberg and
        Hong 1980) and is added when violated.
        """
        m, x, ei, ej = self.m, self.x, self.ei, self.ej
        if _BLOSSOM_HANDLES:
            added = 0
            for H, F, _ in _tsp_combs.blossoms(m, ei, ej, x, tol=_CUT_TOL):
                key = b"B" + np.packbits(H).tobytes() + _edge_keys(m, ei[F], ej[F])
                if key in self._cut_keys:
                    continue
                self._cut_keys.add(key)
                self._add_row([H, *_teeth(m, ei[F], ej[F])], float(H.sum() + (len(F) - 1) // 2))
                added += 1
            return added
        frac = (x > _CUT_TOL) & (x < 1 - _CUT_TOL)
        if not frac.any():
            return 0
        g = csr_matrix((np.ones(int(frac.sum())), (ei[frac], ej[frac])), shape=(m, m))
        ncomp, labels = connected_components(g, directed=False)
        touched = np.zeros(m, dtype=bool)
        touched[ei[frac]] = touched[ej[frac]] = True
        one = x >= 1 - _CUT_TOL
        added = 0
        for c in np.unique(labels[touched]):
            H = labels == c
            if H.sum() < 3:
                continue
            t = np.flatnonzero(one & (H[ei] != H[ej]))
            k = len(t)
            ends = np.concatenate([ei[t], ej[t]])
            if k < 3 or k % 2 == 0 or len(np.unique(ends)) != 2 * k:
                continue
            lhs = float(x[H[ei] & H[ej]].sum() + x[t].sum())
            rhs = float(H.sum() + (k - 1) // 2)
            if lhs <= rhs + _CUT_TOL:
                continue
            key = b"B" + np.packbits(H).tobytes()
            if key in self._cut_keys:
                continue
            self._cut_keys.add(key)
            teeth = []
            for e in t.tolist():
                T = np.zeros(m, dtype=bool)
                T[ei[e]] = T[ej[e]] = True
                teeth.append(T)
            self._add_row([H, *teeth], rhs)
            added += 1
        return added

    # -- solving

    def solve_lp(self, deadline: Deadline) -> bool:
        if deadline.expired():
            return False
        set_time_left(self.h, deadline.limit())
        self.h.run()
        if self.h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            return False
        sol = self.h.getSolution()
        self.x = np.asarray(sol.col_value)
        self.y = np.asarray(sol.row_dual)
        return True

    def slacks(self) -> np.ndarray:
        """``rhs - sum_S x(E(S))`` of every row at the last LP solution (one per row)."""
        sets, row_of = self._sets()
        if not len(sets):
            return np.zeros(0)
        inside = sets[:, self.ei] & sets[:, self.ej]
        activity = np.bincount(row_of, inside.astype(float) @ self.x, minlength=len(self.rows))
        return np.asarray(self.rhs) - activity

    def reduced_costs(self) -> tuple[np.ndarray, float]:
        """Reduced costs of all edges (m x m) and the weak-duality bound they prove.

        With degree duals ``u`` and cut duals ``w <= 0`` (clipped), every ``x``
        in the subtour polytope satisfies ``c x >= 2 sum(u) + sum((|S|-1) w)
        + sum_e min(0, c_e - u_i - u_j - sum_{S contains e} w_S)``.
        """
        m = self.m
        u = self.y[:m]
        w = np.minimum(self.y[m:], 0.0)  # duals of the cuts present at the last solve
        R = self.D - u[:, None] - u[None, :]
        cut_term = float((np.asarray(self.rhs[:len(w)]) * w).sum()) if len(w) else 0.0
        sets, row_of = self._sets()
        solved = row_of < len(w)  # rows added after the last solve have no dual yet
        sets, row_of = sets[solved], row_of[solved]
        ws = w[row_of]
        active = np.flatnonzero(ws < 0)
        if len(active):
            M = sets[active].astype(float)  # (sets of rows with a dual, m)
            R = R - M.T @ (ws[active, None] * M)
        iu = np.triu_indices(m, 1)
        neg = np.minimum(R[iu], 0.0).sum()
        bound = 2.0 * u.sum() + cut_term + float(neg)
        return R, bound

    def separate(self, *, min_cut: bool = True) -> int:
        """Add violated subtour cuts for the current LP solution; return how many.

        The components of the support graph first; when it is connected and
        ``min_cut``, the cuts of Stoer and Wagner's phases (:func:`_min_cuts`).
        """
        m, x = self.m, self.x
        ncomp, labels = _components(m, self.ei, self.ej, x)
        added = 0
        if ncomp > 1:
            for c in range(ncomp):
                added += self.add_cut(labels == c)
            return added
        if not min_cut:
            return 0
        for side in _min_cuts(m, self.ei, self.ej, x):
            cross = side[self.ei] != side[self.ej]
            if x[cross].sum() < 2.0 - _CUT_TOL:
                added += self.add_cut(side)
        return added

    def run(self, deadline: Deadline | None = None, max_price: int | None = None) -> bool:
        """Cut and price until the LP over all edges satisfies every subtour constraint.

        Returns True when converged (``self.bound`` is then the Held-Karp bound),
        False when stopped by the deadline (``self.bound`` is still a valid bound).
        """
        m = self.m
        max_price = max_price or 5 * m
        iu = np.triu_indices(m, 1)
        deadline = Deadline.of(deadline)
        history: list[float] = []  # LP values since the last pricing
        blossoms = self.use_blossoms
        while True:
            if not self.solve_lp(deadline):
                if self.x is not None:
                    # the last duals still prove a bound by weak duality
                    self.bound = max(self.bound, self.reduced_costs()[1])
                return False
            history.append(self.h.getInfo().objective_function_value)
            if len(history) > _TAIL_ROUNDS and (history[-1] - history[-1 - _TAIL_ROUNDS]
                                                < _TAIL_RISE * abs(history[-1])):
                blossoms = False  # tailing off: the last rounds of blossoms did little
            # the cheap separators first: the phase cuts only when they find nothing
            if blossoms and (self.separate(min_cut=False) or self.blossoms()):
                continue
            if self.separate():
                continue
            if deadline.expired():
                self.bound = max(self.bound, self.reduced_costs()[1])
                return False
            R, bound = self.reduced_costs()
            self.bound = max(self.bound, bound)
            self.R, self.R_bound = R, bound  # reduced costs and the bound of the same duals
            r = R[iu]
            cand = np.flatnonzero((r < -1e-9) & ~self.in_model[iu])
            if len(cand) == 0:
                return True
            cand = cand[np.argsort(r[cand], kind="stable")[:max_price]]
            self.add_edges(iu[0][cand], iu[1][cand])
            history.clear()


# ---------------------------------------------------------------------------
# one-tree bound


@numba.njit(cache=True)
def _one_tree(D, pi):
    """Minimum 1-tree under weights ``D + pi_i + pi_j``: MST on 1..m-1 (Prim, O(m^2))
    plus the two cheapest edges at vertex 0.  Returns ``(weight, degrees)``.

    A Prim of its own rather than tourplan's ``christofides._prim``: the penalised
    weights are formed on the fly, where the shared kernel needs the penalised matrix
    built for every subgradient step.  At m = 1000 one 1-tree takes 3.6 ms here
    against 17.6 ms for matrix + shared Prim (20 calls each on random uniform
    points, same process), a 4.9x difference per iteration."""
    m = D.shape[0]
    deg = np.zeros(m, np.int64)
    key = np.full(m, np.inf)
    parent = np.full(m, -1, np.int64)
    done = np.zeros(m, np.bool_)
    total = 0.0
    done[0] = True
    key[1] = 0.0
    for _ in range(m - 1):
        best = -1
        bk = np.inf
        for v in range(1, m):
            if not done[v] and key[v] < bk:
                bk = key[v]
                best = v
        done[best] = True
        if parent[best] >= 0:
            total += bk
            deg[best] += 1
            deg[parent[best]] += 1
        for v in range(1, m):
            if not done[v]:
                w = D[best, v] + pi[best] + pi[v]
                if w < key[v]:
                    key[v] = w
                    parent[v] = best
    b1 = -1
    b2 = -1
    w1 = np.inf
    w2 = np.inf
    for v in range(1, m):
        w = D[0, v] + pi[0] + pi[v]
        if w < w1:
            w2, b2 = w1, b1
            w1, b1 = w, v
        elif w < w2:
            w2, b2 = w, v
    total += w1 + w2
    deg[0] = 2
    deg[b1] += 1
    deg[b2] += 1
    return total - 2.0 * pi.sum(), deg


def _one_tree_bound(D: np.ndarray, upper: float, *, iterations: int | None = None,
                    patience: int = 30, deadline: Deadline | None = None,
                    with_pi: bool = False) -> float | tuple[float, np.ndarray]:
    """Held-Karp's Lagrangian bound ``max_pi L(pi)`` by subgradient steps.

    Polyak steps ``t = lam (U - L) / |d|^2`` towards the upper bound ``U``
    along ``d = 0.7 g + 0.3 g_prev`` (Crowder 1976); when ``L`` has not
    improved for ``patience`` steps, ``lam`` is halved and the multipliers go
    back to the best ones (Held, Wolfe and Crowder 1974).  Every ``L(pi)`` is a
    valid bound; the best is returned (with ``with_pi``, and its multipliers).
    """
    m = len(D)
    iterations = iterations or max(3000, 5 * m)
    pi = np.zeros(m)
    best_pi = pi
    best = -np.inf
    lam = 2.0
    stall = 0
    g_prev = np.zeros(m)
    for _ in range(iterations):
        value, deg = _one_tree(D, pi)
        g = (deg - 2).astype(float)
        if not g.any():  # the 1-tree is a tour, hence optimal
            return (float(value), pi) if with_pi else float(value)
        if value > best + 1e-12 * max(1.0, abs(value)):
            best, best_pi, stall = value, pi, 0
        else:
            stall += 1
            if stall >= patience:
                lam *= 0.5
                stall = 0
                pi = best_pi
                g_prev = np.zeros(m)
                continue
        if lam < 1e-5 or (deadline is not None and deadline.expired()):
            break
        direction = 0.7 * g + 0.3 * g_prev
        g_prev = g
        step = lam * max(upper - value, 1e-9 * max(1.0, upper)) / float(direction @ direction)
        pi = pi + step * direction
    return (float(best), best_pi) if with_pi else float(best)


# ---------------------------------------------------------------------------
# public API


_MOVES = "2-opt+or-3opt"


def _heuristic(D: np.ndarray, seed, initial, time_limit: Deadline | None) -> np.ndarray:
    """The first tour: greedy (or ``initial``) and iterated local search.

    Only a start: it gives the LP its first columns; the LP-guided tour
    (:func:`_lp_tour`) is the incumbent that matters.
    """
    start = "greedy" if initial is None else initial
    m = len(D)
    return improve(D, start, moves=_MOVES, kicks=min(50 * m, 50000), seed=seed,
                   time_limit=time_limit)


def _lp_tour(D: np.ndarray, lp: _SubtourLP, first: np.ndarray, seed, *, integral: bool,
             deadline: Deadline, log, restarts: int = 6) -> np.ndarray:
    """A tour guided by the root LP solution: the best of ``restarts`` local searches, merged.

    Each start is greedy edge selection on the lengths ``D_e (1 - 0.95 x_e)``
    (the LP's edges first, the shorter first among equal ``x``), followed by
    iterated local search on ``D`` with its own seed; then the tours (and
    ``first``) are merged: the exact TSP on the union of their edges, a
    sparse graph that branch and cut solves in a fraction of a second (tour
    merging, Applegate et al. 2006, ch. 15).  On the paper's n = 1000
    instances (about 600 locations) the local search from a greedy start
    stalls about 0.3 % above the optimum; these tours reach it or come within
    0.1 %, which is what lets reduced-cost fixing drop all but 2-3 % of the
    edges.  ``deadline`` bounds the whole; every restart that starts finishes
    its descent.
    """
    m = len(D)
    M = D.copy()
    M[lp.ei, lp.ej] *= 1.0 - 0.95 * lp.x
    M[lp.ej, lp.ei] = M[lp.ei, lp.ej]
    cycle = start_tour(M, "greedy")
    start = np.append(cycle, cycle[0])
    rng = np.random.default_rng(seed)
    tours = [first]
    for _ in range(restarts):
        if deadline.expired():
            break
        tours.append(improve(D, start, moves=_MOVES, kicks=min(50 * m, 30000),
                             seed=int(rng.integers(2**31)), time_limit=deadline))
    best = min(tours, key=lambda o: tour_length(D, o))
    if len(tours) < 2 or deadline.expired():
        return best
    a = np.concatenate([o[:-1] for o in tours])
    b = np.concatenate([o[1:] for o in tours])
    key = np.unique(np.minimum(a, b) * m + np.maximum(a, b))
    # the root LP's rows hold for every tour: they tighten the merge's LP as well
    merged, cost, _, _ = _branch_and_cut(D, key // m, key % m, lp.cuts,
                                         list(zip(lp.rows, lp.rhs, strict=True)), best,
                                         tour_length(D, best), -np.inf, integral=integral,
                                         deadline=deadline, log=log)
    log(f"tour merging: {len(tours)} tours, best {tour_length(D, best):.6g}, {len(key)} edges, "
        f"merged {cost:.6g}")
    return merged


def lower_bound(X, method: str = "held-karp", *, metric: str | None = None,
                time_limit: float | Deadline | None = None, seed=0) -> BoundResult:
    """A proven lower bound on the shortest tour through ``X``.

    Parameters
    ----------
    X
        ``(m, 2)`` points or an ``(m, m)`` symmetric distance matrix.
    method
        ``"held-karp"``: the subtour-elimination LP over all edges, on HiGHS,
        subtour cuts separated by minimum cut.  ``"one-tree"``: Held and Karp's
        Lagrangian 1-tree bound by subgradient optimisation (no LP solver).
    metric
        ``"euclidean"``, ``"tsplib"`` (nint of Euclidean, as in TSPLIB) or
        ``"precomputed"``; None reads a square input with more than two columns as a
        matrix, anything else as points.
    time_limit
        Seconds, or a :class:`~tourplan.deadline.Deadline` shared with the caller;
        when hit, the best bound proven so far is returned (still valid).
    seed
        Accepted for a signature like :func:`solve`'s; unused, since the
        heuristic tour that provides the initial LP columns / the subgradient
        target is a plain descent without random kicks (the bound is deterministic).

    Returns
    -------
    BoundResult
        The bound (rounded up to an integer when every distance is an
        integer), its method and runtime; status TIME_LIMIT when the time limit
        stopped the bounding before it converged (the value is still proven).
    """
    if method not in LOWER_BOUNDS:
        raise ValueError(f"unknown lower-bound method {method!r}; valid: {', '.join(LOWER_BOUNDS)}")
    deadline = Deadline.of(time_limit)
    with Stopwatch() as sw:
        value, complete = _lower_bound(X, method, metric, deadline)
    return BoundResult(value=value, method=method, runtime=sw.elapsed,
                       status=Status.OPTIMAL if complete else Status.TIME_LIMIT)


def _lower_bound(X, method, metric, deadline: Deadline) -> tuple[float, bool]:
    D = _matrix(X, metric)
    m = len(D)
    small = trivial_tour(D)
    if small is not None:
        return tour_length(D, small), True
    integral = _is_integral(D)
    order = improve(D, "greedy", kicks=0)
    if method == "one-tree":
        value = _one_tree_bound(D, tour_length(D, order), deadline=deadline)
    else:
        lp = _SubtourLP(D, order)
        lp.run(deadline)
        value = lp.bound
        if not np.isfinite(value):
            value = 0.0
    complete = not deadline.expired()
    return _round_bound(value, integral, float(D.max()) if m else 1.0), complete


# ---------------------------------------------------------------------------
# branch and cut on SCIP


def _edge_keys(m: int, a, b) -> bytes:
    """The edges ``{a_k, b_k}`` as a key (sorted ``min * m + max``)."""
    return np.sort(np.minimum(a, b) * m + np.maximum(a, b)).tobytes()


def _teeth(m: int, a, b) -> list[np.ndarray]:
    """The two-location sets ``{a_k, b_k}`` (the teeth of a blossom) as boolean masks."""
    teeth = []
    for u, v in zip(np.asarray(a).tolist(), np.asarray(b).tolist(), strict=True):
        T = np.zeros(m, dtype=bool)
        T[u] = T[v] = True
        teeth.append(T)
    return teeth


def _sides_key(side: np.ndarray) -> bytes:
    return np.packbits(side).tobytes()


class _Subtours:
    """Subtour constraints ``x(E(S)) <= |S| - 1`` separated lazily inside one SCIP search.

    A pyscipopt constraint handler without constraints of its own: it checks
    and enforces integral solutions (connected components of the chosen
    edges) and separates fractional LP solutions (components of the support
    graph, then the phase cuts of Stoer and Wagner at the root and every
    ``tree_every``-th node below it).  Every cut found is added as a global
    linear constraint, so it holds in the whole tree.  ``deadline`` is asked
    in every callback; when it has passed the search is interrupted.
    """

    def __init__(self, m, ei, ej, xs, deadline, known, tree_every: int = 32,
                 blossom_rounds: int = 0, blossom_tree: bool = False):
        from pyscipopt import SCIP_RESULT as R
        from pyscipopt import Conshdlr, quicksum

        outer = self
        self.m, self.ei, self.ej, self.xs = m, ei, ej, xs
        self.deadline = deadline
        self.known = known
        self.ncuts = 0
        self.rounds = 0
        self.t_values = self.t_flow = self.t_blossom = 0.0
        self.nblossoms = 0
        self.blossom_rounds = blossom_rounds
        self.nflow = 0

        def values(model, sol):
            return np.fromiter((model.getSolVal(sol, v) for v in xs), float, len(xs))

        def lp_values():
            # the node LP's values straight from the columns: reading them through
            # getSolVal took 39.5 s of a 300 s search (2775 separation rounds, 9000 edges)
            return np.fromiter((v.getLPSol() for v in xs), float, len(xs))

        def add(model, side) -> bool:
            if side.sum() * 2 > m:
                side = ~side
            if side.sum() < 2:
                return False
            key = _sides_key(side)
            if key in outer.known:
                return False
            outer.known.add(key)
            # the cut form x(delta(S)) >= 2: with the degree equations the same constraint
            # as x(E(S)) <= |S| - 1, and far sparser (tens of edges cross a large S)
            # x(E(S)) <= |S| - 1 rather than the sparser x(delta(S)) >= 2: SCIP's zero-half
            # cuts combine these rows (odd right-hand sides) into combs; on two paper
            # n = 1000 instances the cut form left SCIP's root bound 0.06-0.09 % lower
            cols = np.flatnonzero(side[ei] & side[ej])
            model.addCons(quicksum(xs[k] for k in cols.tolist()) <= float(side.sum() - 1),
                          name=f"sub{len(outer.known)}", removable=False)
            outer.ncuts += 1
            return True

        def add_blossoms(model, x) -> int:
            # blossoms from candidate handles (_tsp_combs), when no subtour cut is violated
            added = 0
            for H, F, _ in _tsp_combs.blossoms(m, ei, ej, x, tol=_CUT_TOL, limit=100):
                key = b"B" + _sides_key(H) + _edge_keys(m, ei[F], ej[F])
                if key in outer.known:
                    continue
                outer.known.add(key)
                cols = np.union1d(np.flatnonzero(H[ei] & H[ej]), F)
                model.addCons(quicksum(xs[k] for k in cols.tolist())
                              <= float(H.sum() + (len(F) - 1) // 2),
                              name=f"blossom{len(outer.known)}", removable=True)
                added += 1
            outer.nblossoms += added
            outer.blossom_rounds -= 1
            return added

        def integral_cuts(model, x) -> int:
            sel = x > 0.5
            ncomp, labels = _components(m, ei[sel], ej[sel], np.ones(int(sel.sum())))
            if ncomp == 1:
                return 0
            return sum(add(model, labels == c) for c in range(ncomp)) or -1

        stop = self.stop = DeadlineStop(deadline)

        class Handler(Conshdlr):
            def conscheck(self, constraints, solution, checkintegrality, checklprows,
                          printreason, completely):
                x = values(self.model, solution)
                sel = x > 0.5
                ncomp, _ = _components(m, ei[sel], ej[sel], np.ones(int(sel.sum())))
                return {"result": R.FEASIBLE if ncomp == 1 else R.INFEASIBLE}

            def consenfolp(self, constraints, nusefulconss, solinfeasible):
                stop(self.model)
                k = integral_cuts(self.model, values(self.model, None))
                if k == 0:
                    return {"result": R.FEASIBLE}
                # a known cut violated means SCIP dropped it from the LP: still infeasible
                return {"result": R.CONSADDED if k > 0 else R.INFEASIBLE}

            def consenfops(self, constraints, nusefulconss, solinfeasible, objinfeasible):
                stop(self.model)
                k = integral_cuts(self.model, values(self.model, None))
                if k == 0:
                    return {"result": R.FEASIBLE}
                return {"result": R.CONSADDED if k > 0 else R.INFEASIBLE}

            def conssepalp(self, constraints, nusefulconss):
                model = self.model
                if stop(model):
                    return {"result": R.DIDNOTRUN}
                outer.rounds += 1
                t0 = time.perf_counter()
                x = lp_values()
                outer.t_values += time.perf_counter() - t0
                ncomp, labels = _components(m, ei, ej, x)
                added = 0
                if ncomp > 1:
                    added = sum(add(model, labels == c) for c in range(ncomp))
                else:
                    node = model.getCurrentNode()
                    depth = 0 if node is None else node.getDepth()
                    number = 0 if node is None else node.getNumber()
                    if depth == 0 or number % tree_every == 0:
                        t0 = time.perf_counter()
                        outer.nflow += 1
                        sides = _min_cuts(m, ei, ej, x)
                        outer.t_flow += time.perf_counter() - t0
                        for side in sides:
                            cross = side[ei] != side[ej]
                            if x[cross].sum() < 2.0 - _CUT_TOL:
                                added += add(model, side)
                        if not added and outer.blossom_rounds and (depth == 0 or blossom_tree):
                            t0 = time.perf_counter()
                            added += add_blossoms(model, x)
                            outer.t_blossom += time.perf_counter() - t0
                return {"result": R.CONSADDED if added else R.DIDNOTFIND}

            def conslock(self, constraint, locktype, nlockspos, nlocksneg):
                pass  # the degree equations lock every variable both ways

        self.handler = Handler()


def _lp_tour_heuristic(D, ei, ej, xs, rows, cuts, *, integral, deadline, log, seed=0):
    """A SCIP primal heuristic: :func:`_lp_tour`'s idea on the node's LP solution.

    After a node's LP (the root first), a greedy tour on ``D_e (1 - 0.95 x_e)``
    and an iterated local search on the model's edges (the others cost
    ``D + 10 max(D)``, so a tour that uses one is dropped); the result is
    merged with the incumbent (the exact TSP on the union of their edges) and
    offered to SCIP.  The root LP of the search, with SCIP's zero-half cuts, is
    far tighter than the HiGHS root, and its greedy tour leads the local search
    out of the local optimum the first tours share.
    """
    from pyscipopt import SCIP_RESULT, Heur

    m = len(D)
    penal = D + 10.0 * float(D.max()) + 1.0
    penal[ei, ej] = D[ei, ej]
    penal[ej, ei] = D[ej, ei]
    in_model = np.zeros((m, m), dtype=bool)
    in_model[ei, ej] = in_model[ej, ei] = True
    pos = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(ei, ej, strict=True))}
    rng = np.random.default_rng(seed)

    class LPTours(Heur):
        calls = 0
        found = 0
        seconds = 0.0

        def heurexec(self, heurtiming, nodeinfeasible):
            model = self.model
            if deadline.expired() or model.getNSols() == 0:
                return {"result": SCIP_RESULT.DIDNOTRUN}
            # at most a tenth of the search (after the root): on seed 34930 it took 88 s of
            # 288 in 267 calls and found nothing
            if LPTours.calls and LPTours.seconds > _HEUR_SHARE * model.getSolvingTime():
                return {"result": SCIP_RESULT.DIDNOTRUN}
            t0 = time.process_time()
            LPTours.calls += 1
            x = np.fromiter((v.getLPSol() for v in xs), float, len(xs))
            best = model.getBestSol()
            xb = np.fromiter((model.getSolVal(best, v) for v in xs), float, len(xs))
            sel = xb > 0.5
            inc = cycle_from_edges(m, ei[sel], ej[sel])
            inc_cost = tour_length(D, inc)
            M = penal.copy()
            M[ei, ej] *= 1.0 - 0.95 * x
            M[ej, ei] = M[ei, ej]
            cycle = start_tour(M, "greedy")
            order = improve(penal, np.append(cycle, cycle[0]), moves=_MOVES,
                            kicks=min(20 * m, 10000), seed=int(rng.integers(2**31)),
                            time_limit=deadline)
            result = SCIP_RESULT.DIDNOTFIND
            a, b = order[:-1], order[1:]
            if in_model[a, b].all():
                ua = np.concatenate([a, inc[:-1]])
                ub = np.concatenate([b, inc[1:]])
                key = np.unique(np.minimum(ua, ub) * m + np.maximum(ua, ub))
                if len(key) > m and not deadline.expired():
                    if tour_length(D, order) >= inc_cost:
                        order = inc
                    order, _, _, _ = _branch_and_cut(
                        D, key // m, key % m, cuts, rows, order, tour_length(D, order), -np.inf,
                        integral=integral, deadline=deadline, log=lambda _msg: None)
                cost = tour_length(D, order)
                if cost < inc_cost - 1e-9 * max(1.0, inc_cost):
                    sol = model.createSol(self)
                    for u, v in zip(order[:-1].tolist(), order[1:].tolist(), strict=True):
                        model.setSolVal(sol, xs[pos[(min(u, v), max(u, v))]], 1.0)
                    if model.trySol(sol):
                        LPTours.found += 1
                        result = SCIP_RESULT.FOUNDSOL
                        log(f"LP-tour heuristic: tour {cost:.6g} (incumbent was {inc_cost:.6g})")
            LPTours.seconds += time.process_time() - t0
            return {"result": result}

    return LPTours()


def _branch_and_cut(D, ei, ej, cuts, rows, upper_order, upper, bound, *, integral, deadline,
                    log, lp_tours: bool = False):
    """The TSP on the edges ``(ei, ej)`` by branch and cut on SCIP.

    ``rows`` (pairs of a list of sets and a right-hand side: ``sum_S x(E(S)) <=
    rhs``) start in the model, ``cuts`` (the subtour sets among them) are not
    separated again; ``upper_order`` is the incumbent.  Returns ``(order, cost, bound,
    proven)``: the bound covers
    every tour on these edges.
    """
    from pyscipopt import SCIP_PARAMSETTING, Model, quicksum

    m = len(D)
    model = Model("tsp")
    model.hideOutput()
    model.setParam("misc/allowstrongdualreds", False)
    model.setParam("limits/gap", 0.0)
    model.setParam("limits/absgap", 1.0 - 1e-6 if integral else 1e-10 * max(1.0, upper))
    model.setParam("randomization/randomseedshift", 0)
    model.setParam("presolving/maxrounds", 0)  # nothing to presolve; probing 42k binaries is slow
    # no restarts: on paper n = 1000 seed 34930 SCIP restarted 3 times (root reduced-cost
    # fixing, then its in-tree restart policy) and threw away 1071 of the 1303 nodes it
    # had processed in 300 s
    model.setParam("presolving/maxrestarts", 0)
    model.setParam("estimation/restarts/restartpolicy", "n")
    # the dense general-purpose cuts slow every LP down on TSPs; zero-half cuts (which
    # include the combs' blossoms) and the subtour cuts do the work
    for sepa in ("gomory", "gomorymi", "strongcg", "aggregation", "lagromory", "mcf"):
        model.setParam(f"separating/{sepa}/freq", -1)
    # more zero-half rounds at the root, and on denser rows (the subtour rows of large sets):
    # on a paper n = 1000 instance (616 locations) this closed a quarter of the gap between
    # SCIP's root bound and the optimum, for 6 s of separation
    # 400 rounds (not 100) with 100 stalled rounds allowed (not 30): the root bound rose from
    # 1032.92 to 1033.31 on seed 34930 (optimum 1034.09), 1058.79 to 1059.00 on 34931,
    # 1044.51 to 1044.91 on 55012 and 1054.74 to 1054.79 on 55016, for 7-12 CPU s more root;
    # 2000 / 500 gave the same bound as 400 / 100 (docs/tsp.md "Session 7")
    model.setParam("separating/zerohalf/maxroundsroot", 400)
    model.setParam("separating/zerohalf/maxsepacutsroot", 500)
    model.setParam("separating/zerohalf/maxrowdensity", 0.3)
    model.setParam("separating/maxstallroundsroot", 100)
    # the linear handler's knapsack-cover cuts on the subtour rows found nothing useful and
    # took 21 s of 155 on a paper n = 1000 instance; SCIP's own primal heuristics found no
    # tour there (the incumbent comes from the local search and the LP-tour heuristic)
    model.setParam("constraints/linear/sepafreq", -1)
    model.setHeuristics(SCIP_PARAMSETTING.OFF)
    # strong branching took 45-190 s of 155-255 s on that instance (relpscost's default:
    # 100 candidates, lookahead 9, half the LP iterations); 10 candidates, lookahead 4 and
    # a tenth of the iterations gave a higher bound in the same CPU time (1037.41 against
    # 1037.33 after 80 CPU s, optimum 1037.89) and pr76 in 107 nodes against 39, same time
    model.setParam("branching/relpscost/initcand", 10)
    model.setParam("branching/relpscost/maxlookahead", 4)
    model.setParam("branching/relpscost/sbiterquot", 0.1)
    # maxreliable (strong-branching looks before a pseudocost is trusted) stays SCIP's 5: 1
    # halved strong branching but, quiet at 300 s, left 34930 / 34931 at 0.073 / 0.082 % gap
    # against 0.059 / 0.064 % with 5 (docs/tsp.md "Session 6 on a quiet machine")
    xs = [model.addVar(vtype="B", obj=float(D[a, b]), name=f"x{a}_{b}")
          for a, b in zip(ei.tolist(), ej.tolist(), strict=True)]
    inc = [[] for _ in range(m)]
    for k, (a, b) in enumerate(zip(ei.tolist(), ej.tolist(), strict=True)):
        inc[a].append(k)
        inc[b].append(k)
    for v in range(m):
        model.addCons(quicksum(xs[k] for k in inc[v]) == 2, name=f"deg{v}")
    known = {_sides_key(side) for side in cuts}
    for sets, rhs in rows:
        coef = np.zeros(len(ei))
        for S in sets:
            coef += S[ei] & S[ej]
        cols = np.flatnonzero(coef)
        model.addCons(quicksum(float(coef[k]) * xs[k] for k in cols.tolist()) <= rhs)
    sub = _Subtours(m, ei, ej, xs, deadline, known, blossom_rounds=_SCIP_BLOSSOM_ROUNDS,
                    blossom_tree=_SCIP_BLOSSOM_TREE)
    model.includeConshdlr(sub.handler, "subtour", "subtour elimination", sepapriority=1000,
                          enfopriority=-1, chckpriority=-1, sepafreq=1, propfreq=-1,
                          eagerfreq=-1, maxprerounds=0, delaysepa=False, needscons=False)
    pos = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(ei, ej, strict=True))}
    sol = model.createSol()
    for a, b in zip(upper_order[:-1].tolist(), upper_order[1:].tolist(), strict=True):
        model.setSolVal(sol, xs[pos[(min(a, b), max(a, b))]], 1.0)
    model.addSol(sol, free=True)
    for key, value in _SCIP_PARAMS.items():
        model.setParam(key, value)
    heur = None
    if lp_tours:
        from pyscipopt import SCIP_HEURTIMING
        heur = _lp_tour_heuristic(D, ei, ej, xs, rows, cuts, integral=integral,
                                  deadline=deadline, log=log)
        model.includeHeur(heur, "lptours", "LP-guided local search and merge", "L",
                          priority=-1000, freq=_HEUR_FREQ, freqofs=0, maxdepth=-1,
                          timingmask=SCIP_HEURTIMING.AFTERLPNODE, usessubscip=True)
    # one run (not slices: a resume slowed the search 4x), SCIP's limit on its CPU clock; the
    # subtour handler asks the deadline at every LP; a Ctrl-C raises
    status = optimize(model, deadline, sub.stop, slices=False)
    if _SCIP_STATS is not None and len(ei) > 4 * m:
        model.writeStatistics(_SCIP_STATS)
    best_order, best = upper_order, upper
    if model.getNSols() > 0:
        s = model.getBestSol()
        x = np.array([model.getSolVal(s, v) for v in xs])
        sel = x > 0.5
        order = cycle_from_edges(m, ei[sel], ej[sel])
        cost = tour_length(D, order)
        if cost < best:
            best_order, best = order, cost
    dual = model.getDualbound()
    if np.isfinite(dual):
        bound = max(bound, min(float(dual), best))
    log(f"branch and cut: {status}, {model.getNNodes()} nodes, {sub.ncuts} lazy cuts in "
        f"{sub.rounds} separation rounds ({sub.t_values:.1f} s reading x, {sub.nflow} min-cut "
        f"passes {sub.t_flow:.1f} s), {sub.nblossoms} blossoms ({sub.t_blossom:.1f} s), "
        f"bound {bound:.6g}, tour {best:.6g}")
    return best_order, best, bound, status == "optimal"


def _mip(D, lp: _SubtourLP, upper_order, upper, *, integral, deadline, log):
    """Branch and cut over the edges that survive reduced-cost fixing.

    Returns ``(order, cost, bound, proven)``.
    """
    m = len(D)
    iu = np.triu_indices(m, 1)
    rows = list(zip(lp.rows, lp.rhs, strict=True))
    cuts = lp.cuts
    if _TIGHT_ROWS:
        # only the rows tight at the root LP's optimum start in SCIP's model; the others are
        # valid but slow every LP down (a slack subtour set is separated again if violated)
        rows = [rows[k] for k in np.flatnonzero(lp.slacks() <= 1e-6).tolist()]
        cuts = [sets[0] for sets, _ in rows if len(sets) == 1]
        log(f"branch and cut: {len(rows)} of {len(lp.rows)} root rows tight")

    def kept(order, upper):
        # a tour using edge e costs at least R_bound + R[e] (weak duality, same duals)
        keep = lp.R_bound + lp.R[iu] <= upper + 1e-9 * max(1.0, upper)
        tour_edges = np.zeros((m, m), dtype=bool)
        a, b = order[:-1], order[1:]
        tour_edges[np.minimum(a, b), np.maximum(a, b)] = True
        return keep | tour_edges[iu], tour_edges

    keep, _ = kept(upper_order, upper)
    ei, ej = iu[0][keep], iu[1][keep]
    log(f"branch and cut: {len(ei)} of {len(iu[0])} edges after reduced-cost fixing")
    return _branch_and_cut(D, ei, ej, cuts, rows, upper_order, upper, lp.bound,
                           integral=integral, deadline=deadline, log=log, lp_tours=True)


def _cycle_order(m: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return cycle_from_edges(m, a, b)


def solve(X, *, time_limit: float | Deadline | None = None, metric: str | None = None, seed=0,
          initial=None, verbose: bool = False, **options) -> TourResult:
    """Shortest tour through ``X``, proven optimal unless the time limit stops it.

    Parameters
    ----------
    X
        ``(m, 2)`` points (index 0 is the start) or an ``(m, m)`` symmetric
        distance matrix.
    time_limit
        Seconds, or a :class:`~tourplan.deadline.Deadline` shared with the caller
        (checked in every cut round and every SCIP callback).  When hit, the best tour and
        the best bound proven so far are returned with status TIME_LIMIT (never
        an exception).  A string, NaN or a value ``<= 0`` is a ValueError.
    metric
        ``"euclidean"``, ``"tsplib"`` (nint of Euclidean) or ``"precomputed"``;
        None reads a square input with more than two columns as a matrix,
        anything else as points.
    seed
        Seed of the local-search tour used as the first upper bound.
    initial
        Optional start tour (an order of ``0..m-1``) for that local search.
    verbose
        Print the phases (LP, edges kept, branch and cut).

    Returns
    -------
    TourResult
        ``status`` OPTIMAL with ``bound == cost`` when proven; TIME_LIMIT with
        the best tour and bound otherwise; ``method == "exact"``.

    Notes
    -----
    Held-Karp bounds are typically within 1-2 % of the optimum on Euclidean
    instances (blossoms close part of that), so after reduced-cost fixing few
    edges remain and instances of a hundred or two locations are usually
    proven in seconds; at 600 locations the search often needs more than
    300 s.
    """
    if options:
        raise TypeError(f"unexpected option(s) {', '.join(sorted(options))}")

    def log(msg):
        if verbose:
            print(f"[tsp.solve {sw.now:7.2f}s, cpu {time.process_time() - cpu0:7.2f}s] {msg}")

    deadline = Deadline.of(time_limit)
    cpu0 = time.process_time()
    with Stopwatch() as sw:
        D = _matrix(X, metric)
        small = trivial_tour(D)
        if small is not None:
            res = make_result(D, small, "exact", status=Status.OPTIMAL, bound=tour_length(D, small))
        else:
            res = _solve(D, deadline, seed, initial, log)
    # one orientation of the cycle (the smaller neighbour of 0 second), so that the length,
    # summed along it, does not depend on which search found the cycle first
    order, cost = np.asarray(res.order), res.cost
    if len(order) > 3 and order[1] > order[-2]:
        order = order[::-1].copy()
        cost = tour_length(D, order)
    return TourResult(cost=cost, bound=res.bound, status=res.status, order=order,
                      runtime=sw.elapsed, method="exact")


def _solve(D, deadline, seed, initial, log) -> TourResult:
    integral = _is_integral(D)
    scale = float(D.max())
    # the heuristic gets at most a quarter of the time left (its descent always finishes)
    order = _heuristic(D, seed, initial, _share(deadline, 0.25))
    upper = tour_length(D, order)
    log(f"upper bound {upper:.6g} from local search")

    def result(order, cost, bound, proven):
        bound = _round_bound(bound, integral, scale) if np.isfinite(bound) else None
        tol = 1e-9 * max(1.0, abs(cost))
        optimal = bound is not None and cost - bound <= tol
        if optimal:
            bound = min(bound, cost)
        status = Status.OPTIMAL if optimal else Status.TIME_LIMIT
        if not optimal and proven:
            # proven by the solver but not to our tolerance: report honestly
            status = Status.FEASIBLE
        return make_result(D, order, "exact", status=status, bound=bound)

    lp = _SubtourLP(D, order, blossoms=True)
    converged = lp.run(deadline)
    log(f"subtour LP: bound {lp.bound:.6g}, {len(lp.cuts)} subtour cuts, "
        f"{len(lp.rows) - len(lp.cuts)} blossoms, {len(lp.ei)} columns, "
        f"converged={converged}")
    if not converged:
        return result(order, upper, lp.bound, False)
    if _round_bound(lp.bound, integral, scale) >= upper - 1e-9 * max(1.0, upper):
        return result(order, upper, lp.bound, True)
    guided = _lp_tour(D, lp, order, seed, integral=integral, deadline=_share(deadline, 0.25),
                      log=log)
    if tour_length(D, guided) < upper:
        order, upper = guided, tour_length(D, guided)
    log(f"upper bound {upper:.6g} after the LP-guided local search")
    if _round_bound(lp.bound, integral, scale) >= upper - 1e-9 * max(1.0, upper):
        return result(order, upper, lp.bound, True)
    best_order, best, bound, proven = _mip(D, lp, order, upper, integral=integral,
                                           deadline=deadline, log=log)
    return result(best_order, best, max(bound, lp.bound), proven)


def exact(D: np.ndarray, *, points=None, seed=0, time_limit: float | Deadline | None = None,
          verbose: bool = False) -> TourResult:
    """The tour method ``"exact"``: :func:`solve` on the stage's distance matrix.

    Registered lazily (entry point ``tourplan.tour``); ``status`` is OPTIMAL with
    ``bound == cost`` when the optimum was proven, TIME_LIMIT with the best tour
    and bound found otherwise.
    """
    return solve(D, metric="precomputed", time_limit=time_limit,
                 seed=0 if seed is None else seed, verbose=verbose)
