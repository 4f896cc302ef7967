"""Local search for unicost set cover: a strong incumbent for the exact disk cover.

:func:`improve` starts from a cover (greedy's) and runs a row-weighting local
search in the manner of RWLS (Gao et al. 2015): whenever the current set is a
cover it is recorded and its least useful column is removed (the search then
looks for a cover one column smaller); otherwise one column is swapped out
(the one whose removal uncovers the least row weight, not the one just added)
and one column covering a random uncovered row is swapped in (the one
covering the most uncovered weight, not the one just removed), and the
weight of every row left uncovered grows by one.  Redundant columns (all
their rows covered twice) are dropped first.  The steps are deterministic for
a given ``seed``; the number of steps is the budget (no clock).

References
----------
C. Gao, T. Weise, J. Li, "An efficient local search heuristic with row weighting for the unicost
set covering problem", European J. Oper. Res. 246(3), 2015, pp. 750-761.

J. E. Beasley, "A Lagrangian heuristic for set-covering problems", Naval Res. Logistics 37(1),
1990, pp. 151-164 (redundant-column removal).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["improve", "drop_redundant"]


@numba.njit(cache=True)
def _drop_redundant(ptr, ind, chosen_mask, cov):
    m = len(ptr) - 1
    # larger columns last: drop the small redundant ones first
    for c in range(m):
        if not chosen_mask[c]:
            continue
        red = True
        for t in range(ptr[c], ptr[c + 1]):
            if cov[ind[t]] < 2:
                red = False
                break
        if red:
            chosen_mask[c] = False
            for t in range(ptr[c], ptr[c + 1]):
                cov[ind[t]] -= 1


@numba.njit(cache=True, nogil=True)
def _search(ptr, ind, tptr, tind, n, start, steps, seed, target, patience):
    m = len(ptr) - 1
    # a 64-bit LCG (Knuth's MMIX constants): the same steps on every platform
    rng = np.uint64(seed) * np.uint64(2862933555777941757) + np.uint64(3037000493)
    chosen = np.zeros(m, np.bool_)
    cov = np.zeros(n, np.int64)
    for c in start:
        if not chosen[c]:
            chosen[c] = True
            for t in range(ptr[c], ptr[c + 1]):
                cov[ind[t]] += 1
    _drop_redundant(ptr, ind, chosen, cov)
    best = chosen.copy()
    size = 0
    for c in range(m):
        size += chosen[c]
    best_size = size
    w = np.ones(n, np.int64)
    # score[c]: chosen -> minus the weight it alone covers;
    # unchosen -> the uncovered weight it covers
    score = np.zeros(m, np.int64)
    for c in range(m):
        s = 0
        for t in range(ptr[c], ptr[c + 1]):
            p = ind[t]
            if chosen[c] and cov[p] == 1:
                s -= w[p]
            elif not chosen[c] and cov[p] == 0:
                s += w[p]
        score[c] = s
    stamp = np.zeros(m, np.int64)  # step of the last change of each column
    sol = np.empty(m, np.int64)  # the chosen columns, in any order
    pos = np.full(m, -1, np.int64)
    k = 0
    for c in range(m):
        if chosen[c]:
            sol[k] = c
            pos[c] = k
            k += 1
    uncovered = np.empty(n, np.int64)
    where = np.full(n, -1, np.int64)
    n_unc = 0
    last_in = -1
    last_out = -1

    last_better = 0
    for step in range(1, steps + 1):
        if step - last_better > patience:
            break
        if n_unc == 0:
            if size < best_size or step == 1:
                best[:] = chosen
                best_size = size
                last_better = step
            if size <= max(target, 1):
                break
        was_cover = n_unc == 0
        # pick the column to remove: the largest score (least loss), oldest on ties
        # (while a cover, remove even the one just added: the target shrinks)
        out = -1
        for i in range(size):
            c = sol[i]
            if c != last_in or n_unc == 0:
                if out < 0 or score[c] > score[out] or (score[c] == score[out]
                                                        and stamp[c] < stamp[out]):
                    out = c
        if out < 0:
            break
        # remove `out`
        chosen[out] = False
        size -= 1
        i = pos[out]
        sol[i] = sol[size]
        pos[sol[i]] = i
        pos[out] = -1
        stamp[out] = step
        score[out] = 0
        for t in range(ptr[out], ptr[out + 1]):
            p = ind[t]
            cov[p] -= 1
            if cov[p] == 0:
                score[out] += w[p]
                uncovered[n_unc] = p
                where[p] = n_unc
                n_unc += 1
                for u in range(tptr[p], tptr[p + 1]):
                    d = tind[u]
                    if d != out:
                        score[d] += w[p]  # unchosen d now gains p
            elif cov[p] == 1:
                for u in range(tptr[p], tptr[p + 1]):
                    d = tind[u]
                    if chosen[d]:
                        score[d] -= w[p]  # the one chosen column left covering p
                        break
        last_out = out
        if was_cover or n_unc == 0:
            continue  # a cover shrank by one: the swaps start from the next step
        # a cover one smaller is the target: swap a column in for one uncovered row
        rng = rng * np.uint64(6364136223846793005) + np.uint64(1442695040888963407)
        p = uncovered[np.int64((rng >> np.uint64(33)) % np.uint64(n_unc))]
        inn = -1
        for u in range(tptr[p], tptr[p + 1]):
            d = tind[u]
            if d == last_out:
                continue
            if inn < 0 or score[d] > score[inn] or (score[d] == score[inn]
                                                    and stamp[d] < stamp[inn]):
                inn = d
        if inn < 0:
            inn = last_out
        chosen[inn] = True
        sol[size] = inn
        pos[inn] = size
        size += 1
        stamp[inn] = step
        score[inn] = 0
        for t in range(ptr[inn], ptr[inn + 1]):
            q = ind[t]
            cov[q] += 1
            if cov[q] == 1:
                # q leaves the uncovered list
                i = where[q]
                n_unc -= 1
                last = uncovered[n_unc]
                uncovered[i] = last
                where[last] = i
                where[q] = -1
                for u in range(tptr[q], tptr[q + 1]):
                    d = tind[u]
                    if d != inn:
                        score[d] -= w[q]
                score[inn] -= w[q]
            elif cov[q] == 2:
                for u in range(tptr[q], tptr[q + 1]):
                    d = tind[u]
                    if chosen[d] and d != inn:
                        score[d] += w[q]
                        break
        last_in = inn
        # the rows still uncovered weigh more
        for i in range(n_unc):
            q = uncovered[i]
            w[q] += 1
            for u in range(tptr[q], tptr[q + 1]):
                score[tind[u]] += 1
        if n_unc == 0 and size < best_size:
            best[:] = chosen
            best_size = size
            last_better = step
    return np.flatnonzero(best)


def improve(indptr: np.ndarray, indices: np.ndarray, n: int, start: np.ndarray, *,
            steps: int = 20000, seed: int = 0, target: int = 0,
            patience: int | None = None) -> np.ndarray:
    """A cover no larger than ``start``, by row-weighting local search.

    Parameters
    ----------
    indptr, indices
        CSR of the columns: ``indices[indptr[c]:indptr[c + 1]]`` are the rows column ``c``
        covers (rows ``0..n-1``).
    n
        Number of rows.
    start
        Columns of a cover (every row covered).
    steps
        Number of swap steps (the budget; deterministic, no clock).
    seed
        Seed of the random choice of the uncovered row.
    target
        Stop once a cover of at most ``target`` columns is found (a lower bound: it is optimal).
    patience
        Stop after this many steps without a smaller cover (None: never).

    Returns
    -------
    numpy.ndarray
        Sorted column indices of a cover of size at most ``len(set(start))``.
    """
    from scipy.sparse import csr_matrix

    ptr = np.asarray(indptr, dtype=np.int64)
    ind = np.asarray(indices, dtype=np.int64)
    m = len(ptr) - 1
    a = csr_matrix((np.ones(len(ind), dtype=np.int8), ind, ptr), shape=(m, n)).T.tocsr()
    tptr, tind = a.indptr.astype(np.int64), a.indices.astype(np.int64)
    start = np.unique(np.asarray(start, dtype=np.int64))
    if m == 0 or n == 0:
        return start
    wait = int(steps) if patience is None else int(patience)
    return _search(ptr, ind, tptr, tind, int(n), start, int(steps), int(seed), int(target),
                   wait).astype(np.int64)


def drop_redundant(indptr: np.ndarray, indices: np.ndarray, n: int,
                   chosen: np.ndarray) -> np.ndarray:
    """``chosen`` without redundant columns (those whose rows all stay covered), in column order."""
    ptr = np.asarray(indptr, dtype=np.int64)
    ind = np.asarray(indices, dtype=np.int64)
    mask = np.zeros(len(ptr) - 1, dtype=bool)
    mask[np.asarray(chosen, dtype=np.int64)] = True
    cov = np.zeros(n, dtype=np.int64)
    for c in np.flatnonzero(mask):
        cov[ind[ptr[c]:ptr[c + 1]]] += 1
    _drop_redundant(ptr, ind, mask, cov)
    return np.flatnonzero(mask)

