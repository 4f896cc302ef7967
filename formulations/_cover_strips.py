"""A Lagrangian-decomposition lower bound of a disk cover over vertical strips of POIs.

The POIs of a component are cut into strips ``j`` of width ``W`` by their x
coordinate (each POI in exactly one strip).  A candidate ``c`` *touches* the
strips holding a POI it covers, and its cost 1 is split among them:
``w_cj >= 0`` with ``sum_j w_cj = 1``.  Strip ``j``'s problem is the weighted
set cover of its own POIs by the candidates touching it::

    opt_j(w) = min  sum_c w_cj x_c   s.t.  every POI of strip j covered,  x in {0, 1}

**The bound.**  For ANY split (summing to at most 1 per candidate),
``sum_j opt_j(w) <= |x|`` for every cover ``x``: the columns of ``x`` touching
strip ``j`` cover the POIs of strip ``j``, so ``opt_j(w) <= sum_c w_cj x_c``,
and summing over ``j`` gives ``sum_c x_c sum_j w_cj <= sum_c x_c = |x|``.  Any
proven lower bound ``L_j <= opt_j(w)`` (SCIP's dual bound under a time limit)
may stand in for ``opt_j``, so ``sum_j L_j`` is a lower bound on the optimum.
(It is the Lagrangian dual of the copies ``x_c = x_cj``, Guignard and Kim 1987,
at multipliers ``w``.)

**The split** is the LP duals' natural one: with a dual-feasible ``y`` of the
full LP and reduced costs ``d_c = 1 - sum_{p in S_c} y_p >= 0``,
``w_cj = sum_{p in S_c, p in j} y_p + d_c |S_c cap j| / |S_c|``.  Then ``y``
restricted to strip ``j`` is dual feasible for strip ``j``'s LP, so every
strip's LP is at least its share of ``sum y`` and ``sum_j opt_j >= sum y``: the
bound is never below the LP bound, and gains the strips' integrality gaps.
(Measured, dense 2,000 POIs in 30 x 30, seed 45310, LP 208.30: strips of width
4 gave 208.49 in 8 CPU s, of width 8 209.53 with 20 CPU s per strip; see
docs/cover.md.)

References
----------
M. Guignard, S. Kim, "Lagrangean decomposition: a model yielding stronger Lagrangean bounds",
Math. Prog. 39, 1987, pp. 215-228.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from tourplan.deadline import Deadline

__all__ = ["strip_bound", "natural_split", "strips_of"]

STRIP_WIDTH = 6.0
"""Width of a strip, in disk radii."""
# SCIP's dual bound carries its tolerances: each strip's bound is lowered by this much
_MARGIN = 1e-6


def strips_of(points: np.ndarray, width: float) -> np.ndarray:
    """The strip of every POI: the x range cut into ``round(range / width)`` (at least 1)
    strips of equal width, numbered from the left."""
    x = points[:, 0]
    span = float(x.max() - x.min())
    count = max(1, int(round(span / width)))
    if span == 0.0:
        return np.zeros(len(x), dtype=np.int64)
    return np.minimum(np.floor((x - x.min()) * (count / span)), count - 1).astype(np.int64)


def natural_split(ptr: np.ndarray, ind: np.ndarray, strip: np.ndarray, y: np.ndarray,
                  d: np.ndarray) -> np.ndarray:
    """``(m, S)`` costs ``w_cj`` of the LP duals' natural split (see the module docstring).

    ``y`` dual feasible (``>= 0``, ``sum_{p in S_c} y_p <= 1``) and ``d`` its reduced costs; each
    row sums to at most 1 (scaled down where rounding left it above).
    """
    m = len(ptr) - 1
    col = np.repeat(np.arange(m), np.diff(ptr))
    n_strips = int(strip.max()) + 1
    cnt = np.zeros((m, n_strips))
    np.add.at(cnt, (col, strip[ind]), 1.0)
    w = np.zeros((m, n_strips))
    np.add.at(w, (col, strip[ind]), y[ind])
    size = np.maximum(cnt.sum(axis=1, keepdims=True), 1.0)
    w += np.maximum(d, 0.0)[:, None] * cnt / size
    total = w.sum(axis=1)
    over = total > 1.0
    w[over] /= total[over][:, None] * (1.0 + 1e-12)
    return w


def _strip_scip(ptr, ind, rows_mask, cost, cpu_limit, deadline, cover=None,
                halt=None) -> float:
    """SCIP's proven lower bound on one strip's weighted cover (``-inf`` if none), with at most
    ``cpu_limit`` CPU seconds (None: no limit); ``cover`` (columns of a cover, or None) gives
    SCIP a first solution, its columns touching the strip.

    With ``halt`` (a :class:`threading.Event`) SCIP runs as off the main thread
    (:func:`formulations._scip.optimize` with ``halt``: ``cpu_limit`` then counts wall
    seconds)."""
    from tourplan.deadline import Deadline

    from ._cover_scip import cover_model
    from ._scip import optimize

    if not rows_mask.any():
        return 0.0  # (SCIP calls a model without variables infeasible)
    mdl, x, stopper = cover_model(ptr, ind, rows_mask, cost, Deadline.of(deadline))
    if cover is not None:
        sol = mdl.createSol()
        for c in cover:
            if int(c) in x:
                mdl.setSolVal(sol, x[int(c)], 1.0)
        mdl.addSol(sol)
    status = optimize(mdl, Deadline.of(deadline), stopper.stop, cpu_limit=cpu_limit, halt=halt)
    if status == "infeasible":  # cannot happen for a strip of a cover's component
        raise RuntimeError("a strip of POIs has no cover")
    bound = float(mdl.getDualbound())
    return bound if np.isfinite(bound) else -np.inf


def strip_bound(ptr: np.ndarray, ind: np.ndarray, points: np.ndarray, y: np.ndarray,
                d: np.ndarray, *, deadline: Deadline, until: float = 0.0,
                width: float = STRIP_WIDTH, radius: float = 1.0,
                cover: np.ndarray | None = None, halt=None) -> float:
    """A lower bound on the smallest cover, by the strip decomposition (module docstring).

    Parameters
    ----------
    ptr, ind
        CSR of the candidates (columns) over the POIs (rows ``0..len(points)-1``).
    points
        ``(n, 2)`` POIs.
    y, d
        A dual-feasible LP solution and its reduced costs
        (``formulations.disk_cover._lp_duals``).
    deadline
        The call's deadline (checked after every LP SCIP solves).
    until
        The strips stop when only this many seconds are left on ``deadline``; each strip gets
        an equal share of the time up to then as SCIP's CPU limit (no limit without a time
        limit: every strip is then solved to optimality).
    width, radius
        The strip width in units of ``radius``.
    cover
        Columns of a cover (or None): each strip's SCIP starts from its columns touching
        the strip.
    halt
        A :class:`threading.Event`, or None: when given, the strips run as off the main
        thread (SCIP without the GIL, on its wall clock, see
        :func:`formulations._scip.optimize`) and stop once it is set.

    Returns
    -------
    float
        ``sum_j L_j``: never below ``sum y`` minus the margins, not rounded.  A strip that
        got no bound in time counts its share of ``sum y`` (its LP bound).
    """
    strip = strips_of(points, width * radius)
    w = natural_split(ptr, ind, strip, y, d)
    n_strips = w.shape[1]
    total = 0.0
    for j in range(n_strips):
        rows = strip == j
        # y restricted to strip j is dual feasible there (w_cj >= its load, up to the 1e-12
        # of the scaling above, which the margin absorbs): its sum bounds the strip's LP
        lp = float(y[rows].sum())
        left = deadline.limit()
        cap = None if left is None else (left - until) / (n_strips - j)
        lj = -np.inf
        halted = halt is not None and halt.is_set()
        if not halted and (cap is None or (cap > 0 and not deadline.expired())):
            lj = _strip_scip(ptr, ind, rows, w[:, j], cap, deadline, cover, halt)
        total += max(lj, lp) - _MARGIN
    return total
