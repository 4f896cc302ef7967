"""Exact unit disk cover: the set-cover ILP over the exact candidate centres, and lower bounds.

The minimum number of radius-``r`` disks covering a point set equals the
optimum of the set-cover problem over the *candidate centres* (the POIs and
the centres of the radius-``r`` circles through each pair of POIs at most
``2 r`` apart, Hochbaum and Maass 1985), see :mod:`tourplan.cover.candidates`
for how they are built, deduplicated, reduced by domination and split into
the connected components of the graph joining POIs at most ``2 r`` apart.

:func:`solve` solves that ILP component by component::

    min  sum_c x_c   s.t.  sum_{c covers p} x_c >= 1  for every POI p,  x in {0, 1}

with SCIP (pyscipopt; the default) or HiGHS (through ``highspy``), both of
which return the incumbent and the dual bound on a time limit; with SCIP
after an LP bound, a local-search incumbent and reduced-cost fixing.
Components are first covered greedily and bounded by a packing; where both
agree (most small components) no solver is called.

:func:`lower_bound` gives the LP relaxation over the full candidate set
(``"lp"``, Clarabel through cvxpy, rounded up per component) or a packing of
POIs pairwise more than ``2 r`` apart (``"packing"``).

Coverage uses the tolerance of :mod:`tourplan.geometry`
(``coverage_tolerance(r, scale)``, ``scale`` the largest absolute POI
coordinate): a POI counts as covered by a centre within ``r + tol``.  It only
absorbs rounding (the POIs defining a candidate lie on its boundary); the
optimum proved is that of radius ``r``.

References
----------
D. S. Hochbaum, W. Maass, "Approximation schemes for covering and packing
problems in image processing and VLSI", J. ACM 32(1), 1985, pp. 130-136.

Q. Huangfu, J. A. J. Hall, "Parallelizing the dual revised simplex method",
Math. Prog. Comp. 10, 2018, pp. 119-142 (HiGHS).

P. J. Goulart, Y. Chen, "Clarabel: an interior-point solver for conic
programs with quadratic objectives", arXiv:2405.12762, 2024.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TYPE_CHECKING

import numpy as np

from ._cover_scip import cover_model
from ._cover_strips import STRIP_WIDTH, strip_bound
from ._highs import new_highs, run_highs

# tourplan is imported inside the functions: the HiGHS worker process (see _solve_hard) imports
# this module and needs only numpy and highspy, which keeps its start-up near 0.2 s, not 0.7 s.
if TYPE_CHECKING:
    from tourplan.cover.candidates import CandidateSet
    from tourplan.deadline import Deadline
    from tourplan.results import BoundResult, CoverResult

__all__ = ["solve", "lower_bound", "ilp", "candidates", "packing",  # noqa: F822
           "estimate_entries", "LOWER_BOUNDS", "SOLVERS", "BUILD_RATE", "MAX_ENTRIES",
           "lp_dual", "fix_by_reduced_cost"]

LOWER_BOUNDS = ("lp", "packing")
SOLVERS = ("scip", "highs")
"""The ILP solvers of :func:`solve`; SCIP (the default) proved the dense covers faster."""
# Integer objective: a dual bound within this of an integer proves that integer.
_INT_TOL = 1e-6


def candidates(points, radius: float, *, reduce: bool = True) -> CandidateSet:
    """The candidate centres of ``points`` (validated), see :func:`tourplan.cover.candidates.build`.

    Parameters
    ----------
    points
        ``(n, 2)`` finite points, ``n >= 1``.
    radius
        Disk radius ``r > 0``.
    reduce
        Drop dominated candidates (default True).
    """
    from tourplan.cover.candidates import build

    pts, r = _validate(points, radius)
    return build(pts, r, reduce=reduce)


# --------------------------------------------------------------------------- packing bound
def packing(cs: CandidateSet) -> np.ndarray:
    """Distinct-POI indices of a packing: POIs pairwise more than ``2 (r + tol)`` apart.

    No disk of radius ``r`` (even with the coverage tolerance) covers two of
    them, so their number is a lower bound on the optimum, per component too.
    Chosen by the min-degree greedy rule on the graph of :attr:`CandidateSet.pairs`
    (:func:`formulations.packing.greedy_packing`).
    """
    from .packing import greedy_packing

    return greedy_packing(cs.pairs, len(cs.points))


# --------------------------------------------------------------------------- LP bound
def _lp_bounds(cs: CandidateSet, comps: list[int], groups: list[np.ndarray]) -> np.ndarray:
    """Per component in ``comps``: a rigorous lower bound on its LP relaxation (not rounded).

    One block-diagonal LP for all listed components is solved with Clarabel;
    its dual ``y`` (one value per POI) is clipped at 0 and scaled per
    component until every candidate's constraint ``sum_{p in S_c} y_p <= 1``
    holds, so ``sum y`` is a valid bound whatever the solver's accuracy.
    """
    import cvxpy as cp
    from scipy.sparse import csr_matrix

    from tourplan.cover.candidates import csr_rows

    if not comps:
        return np.empty(0)
    rows_pts = np.concatenate([groups[k] for k in comps])
    local = np.full(len(cs.points), -1, dtype=np.int64)
    local[rows_pts] = np.arange(len(rows_pts))
    cols = np.concatenate([np.arange(cs.comp_cands[k], cs.comp_cands[k + 1]) for k in comps])
    ent_col, pos = csr_rows(cs.indptr, cols)
    ent_pts = local[cs.indices[pos]]
    a = csr_matrix((np.ones(len(ent_pts)), (ent_pts, ent_col)), shape=(len(rows_pts), len(cols)))
    x = cp.Variable(len(cols), nonneg=True)
    con = a @ x >= 1
    prob = cp.Problem(cp.Minimize(cp.sum(x)), [con])
    prob.solve(solver=cp.CLARABEL)
    if con.dual_value is None:
        raise RuntimeError(f"LP relaxation failed: {prob.status}")
    y = np.maximum(np.asarray(con.dual_value, dtype=float).reshape(-1), 0.0)
    load = a.T @ y  # per candidate
    comp_of_row = np.repeat(np.arange(len(comps)), [len(groups[k]) for k in comps])
    comp_of_col = np.repeat(np.arange(len(comps)),
                            [cs.comp_cands[k + 1] - cs.comp_cands[k] for k in comps])
    worst = np.ones(len(comps))
    np.maximum.at(worst, comp_of_col, load)
    return np.bincount(comp_of_row, weights=y / worst[comp_of_row], minlength=len(comps))


def _ceil(x: float) -> int:
    return int(math.ceil(x - _INT_TOL))


def lower_bound(points, radius: float, method: str = "lp") -> BoundResult:
    """A lower bound on the minimum number of radius-``radius`` disks covering ``points``.

    Parameters
    ----------
    points
        ``(n, 2)`` finite points, ``n >= 1``.
    radius
        Disk radius ``r > 0``.
    method
        ``"lp"``: the LP relaxation of the set-cover ILP over the full
        candidate set (dominated candidates dropped, which leaves the LP value
        unchanged), solved by Clarabel (cvxpy) as one block-diagonal LP; its
        dual, made exactly feasible, is summed per connected component and
        rounded up there (each component needs an integer number of disks).
        Components of one or two POIs count 1 without an LP.
        ``"packing"``: the size of a set of POIs pairwise more than ``2 r``
        apart (plus the tolerance), chosen greedily by minimum degree; each
        needs its own disk.

    Returns
    -------
    BoundResult
        An integer-valued lower bound, its method and runtime.

    References
    ----------
    Hochbaum and Maass, J. ACM 1985 (the candidate set that makes the LP a valid bound).
    """
    if method not in LOWER_BOUNDS:
        raise ValueError(f"unknown lower bound method {method!r}; valid: {', '.join(LOWER_BOUNDS)}")
    from tourplan.cover.candidates import build
    from tourplan.results import BoundResult

    t0 = time.perf_counter()
    pts, r = _validate(points, radius)
    if method == "packing":
        # the packing needs only the POI pairs, not the candidate set (which on dense
        # instances takes minutes and gigabytes): the same pairs, the same greedy
        value = float(len(_packing_of(pts, r)))
        return BoundResult(value=value, method=method, runtime=time.perf_counter() - t0)
    cs = build(pts, r)
    groups = cs.comp_points()
    big = [k for k, g in enumerate(groups) if len(g) > 2]
    small = len(groups) - len(big)
    lp = _lp_bounds(cs, big, groups)
    value = float(small + sum(max(1, _ceil(v)) for v in lp))
    return BoundResult(value=value, method=method, runtime=time.perf_counter() - t0)


# --------------------------------------------------------------------------- exact ILP
def _run_highs(indptr, indices, n, time_limit, threads, emit=None) -> dict:
    """Solve one set-cover ILP (columns = candidates, rows = POIs) with HiGHS.

    ``emit(message)``, if given, receives every improving cover
    (``{"sol": [...]}``) and every improved dual bound (``{"bound": b}``) as
    HiGHS finds them, so a caller that has to stop HiGHS early still has them.
    Returns ``{"sol": chosen columns or None, "bound": dual bound, "optimal": bool}``.
    """
    import highspy

    m = len(indptr) - 1
    h = new_highs()
    h.setOptionValue("mip_rel_gap", 0.0)
    # the objective is integral: an absolute gap below 1 proves optimality
    h.setOptionValue("mip_abs_gap", 1.0 - 1e-4)
    h.setOptionValue("random_seed", 0)
    if threads is not None:
        h.setOptionValue("threads", int(threads))
    if time_limit is not None:
        h.setOptionValue("time_limit", max(float(time_limit), 1e-3))
    lp = highspy.HighsLp()
    lp.num_col_ = m
    lp.num_row_ = n
    lp.col_cost_ = np.ones(m)
    lp.col_lower_ = np.zeros(m)
    lp.col_upper_ = np.ones(m)
    lp.row_lower_ = np.ones(n)
    lp.row_upper_ = np.full(n, highspy.kHighsInf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_ = m
    lp.a_matrix_.num_row_ = n
    lp.a_matrix_.start_ = np.asarray(indptr, dtype=np.int32)
    lp.a_matrix_.index_ = np.asarray(indices, dtype=np.int32)
    lp.a_matrix_.value_ = np.ones(len(indices))
    lp.integrality_ = [highspy.HighsVarType.kInteger] * m
    h.passModel(lp)
    if emit is not None:
        best_bound = [-np.inf]

        def on_solution(e):
            emit({"sol": np.flatnonzero(np.asarray(e.data_out.mip_solution) > 0.5).tolist()})

        def on_progress(e):
            b = e.data_out.mip_dual_bound
            if np.isfinite(b) and b > best_bound[0]:
                best_bound[0] = b
                emit({"bound": float(b)})

        h.cbMipImprovingSolution.subscribe(on_solution)
        h.cbMipInterrupt.subscribe(on_progress)
    # No MIP start: with highspy 1.16, after setSolution() the solution HiGHS
    # reports (getSolution, the improving-solution callback) stays the start
    # even when the objective it reports is better.  The caller keeps its own
    # start whenever HiGHS finds nothing better.
    run_highs(h)  # Ctrl-C stops it at once (HiGHS in its own thread, see run_highs)
    info = h.getInfo()
    sol = None
    # info reports the status as a plain int: 2 = kSolutionStatusFeasible
    if int(info.primal_solution_status) == int(highspy.kSolutionStatusFeasible):
        sol = np.flatnonzero(np.asarray(h.getSolution().col_value) > 0.5).tolist()
    db = float(info.mip_dual_bound)
    return {"sol": sol, "bound": db if np.isfinite(db) else None,
            "optimal": h.getModelStatus() == highspy.HighsModelStatus.kOptimal}


def lp_dual(indptr, indices, n, time_limit: float | None = None) -> tuple[float, np.ndarray]:
    """A rigorous LP bound of one set-cover ILP and the reduced cost of every column.

    The LP relaxation is solved by HiGHS (interior point); its row duals ``y`` are
    clipped at 0 and scaled down until every column's constraint
    ``sum_{p in S_c} y_p <= 1`` holds, so ``sum y`` is a valid lower bound
    whatever the solver's accuracy (or a ``time_limit`` in seconds that stops
    it early), and the reduced costs ``d_c = 1 - sum_{p in S_c} y_p`` are ``>= 0``.

    Returns
    -------
    (float, numpy.ndarray)
        The bound ``sum y`` (not rounded) and ``d`` (one per column).
    """
    y, d = _lp_duals(indptr, indices, n, time_limit)
    return float(y.sum()), d


def _lp_duals(indptr, indices, n, time_limit: float | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`lp_dual`'s dual-feasible ``y`` (one per row, scaled) and reduced costs ``d``."""
    import highspy

    ptr = np.asarray(indptr, dtype=np.int64)
    ind = np.asarray(indices, dtype=np.int64)
    m = len(ptr) - 1
    h = new_highs()
    h.setOptionValue("random_seed", 0)
    # interior point without crossover: 2.0 s against the simplex's 7.5 s on 2,000 dense POIs,
    # the same bound to 1e-6 (any dual-feasible y serves, not only a basic one)
    h.setOptionValue("solver", "ipm")
    h.setOptionValue("run_crossover", "off")
    if time_limit is not None:
        h.setOptionValue("time_limit", max(float(time_limit), 1e-3))
    lp = highspy.HighsLp()
    lp.num_col_ = m
    lp.num_row_ = n
    lp.col_cost_ = np.ones(m)
    lp.col_lower_ = np.zeros(m)
    lp.col_upper_ = np.full(m, highspy.kHighsInf)
    lp.row_lower_ = np.ones(n)
    lp.row_upper_ = np.full(n, highspy.kHighsInf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.num_col_ = m
    lp.a_matrix_.num_row_ = n
    lp.a_matrix_.start_ = ptr.astype(np.int32)
    lp.a_matrix_.index_ = ind.astype(np.int32)
    lp.a_matrix_.value_ = np.ones(len(ind))
    h.passModel(lp)
    run_highs(h)  # Ctrl-C stops it at once
    y = np.maximum(np.asarray(h.getSolution().row_dual, dtype=float), 0.0)
    if len(y) != n:
        y = np.zeros(n)
    load = np.bincount(np.repeat(np.arange(m), np.diff(ptr)), weights=y[ind], minlength=m)
    worst = max(1.0, float(load.max(initial=0.0)))
    return y / worst, 1.0 - load / worst


def fix_by_reduced_cost(d: np.ndarray, lb: float, ub: int) -> np.ndarray:
    """Columns that may be 1 in a cover of at most ``ub - 1`` columns (a boolean mask).

    With a dual-feasible ``y`` of value ``lb`` and reduced costs ``d`` (from
    :func:`lp_dual`), every cover ``x`` has ``|x| >= lb + sum_c d_c x_c``; a
    cover of at most ``ub - 1`` columns therefore uses no column with
    ``d_c > ub - 1 - lb`` (the objective is integral).  Those columns are
    dropped (a margin of 1e-9 keeps the rule safe from rounding).
    """
    return np.asarray(d) <= (ub - 1) - lb + 1e-9


# SCIP's settings for the dense set covers are formulations._cover_scip._SCIP_PARAMS ...
# ... and, where SCIP is to prove the incumbent optimal (a proof of infeasibility below the
# objective limit, the gap small: see _PROOF_GAP), no cuts at all, branching on pseudo costs
# without strong branching, depth first: on six hard dense 500-POI instances (seeds 1001,
# 1002, 1005, 1014, 1016, 1018; incumbent 56-57, LP bound 53.9-55.5) SCIP's CPU time fell
# from 44.3 s in all (worst 13.5 s) to 8.0 s (worst 3.9 s).  Gomory cuts alone took 7 of the
# 21 s on another; the root's cuts raised the bound by under half a disk there.  One
# separator is kept: {0, 1/2}-cuts for 3 root rounds and at every 10th depth (seed 45312, LP
# 54.84, optimum 57: 1,871 nodes and 8.2 s of CPU without them, 601 nodes and 5.0 s with them;
# easy instances pay up to 1.4 s for them at the root).
_SCIP_PROOF_PARAMS = {"branching/relpscost/maxreliable": 0,
                      "nodeselection/dfs/stdpriority": 1_000_000,
                      "separating/zerohalf/freq": 10, "separating/maxroundsroot": 3}
_PROOF_GAP = 3.0
"""With an incumbent ``ub`` and an LP bound ``lb``, SCIP runs with the proof settings when
``ub - lb <= _PROOF_GAP`` (the search for a cover smaller by one then has a small gap to
close), else with its cuts and best-first search, which raise the bound faster (dense 2,000
POIs in 30 x 30, gap about 8 disks: 209.97 after 56 s of CPU against 208.29 from the LP)."""


def _run_scip(indptr, indices, n, time_limit, start=None, deadline=None,
              proof: bool = False) -> dict:
    """Solve one set-cover ILP with SCIP (pyscipopt), looking for a cover smaller than ``start``.

    ``proof`` selects the settings for proving (no cuts, depth first, see
    :data:`_SCIP_PROOF_PARAMS`).  ``time_limit`` (seconds) is SCIP's own limit, on its CPU
    clock; ``deadline`` (a :class:`~tourplan.deadline.Deadline`, or None) is checked
    after every LP SCIP solves (interrupting it once expired) and SCIP runs in slices of
    :data:`formulations._scip.SLICE` CPU seconds with a check between them
    (:func:`formulations._scip.optimize`; some root phases, such as strong branching and cut
    separation, solve no LP that SCIP reports for a long time).  So the deadline is kept on
    any clock: a wall clock under load, where SCIP's CPU time lags, as well as a CPU-time
    one.  The slices run without a deadline too, so that a Ctrl-C (which SoPlex does not see
    inside an LP solve) stops SCIP at the end of a slice and is raised as KeyboardInterrupt.

    ``start`` (a cover, or None) is the incumbent: SCIP receives the
    objective limit ``len(start) - 0.5`` (it accepts only solutions strictly
    below it, i.e. of at most ``len(start) - 1`` columns), so an "infeasible"
    answer proves ``start`` optimal (SCIP would discard ``start`` itself,
    above the limit).  Returns ``{"sol": chosen columns or None, "bound":
    dual bound or None, "optimal": bool, "infeasible": bool}``; with a
    start, ``bound`` is ``len(start)`` when SCIP proves that no smaller cover
    exists.
    """
    from pyscipopt import SCIP_PARAMSETTING

    from tourplan.deadline import Deadline

    from ._scip import optimize

    ptr = np.asarray(indptr, dtype=np.int64)
    ind = np.asarray(indices, dtype=np.int64)
    m = len(ptr) - 1
    mdl, x, stopper = cover_model(ptr, ind, np.ones(n, dtype=bool), np.ones(m), deadline)
    if proof:
        mdl.setSeparating(SCIP_PARAMSETTING.OFF)
        for key, value in _SCIP_PROOF_PARAMS.items():
            mdl.setParam(key, value)
    mdl.setObjIntegral()
    ub = None
    if start is not None and len(start):
        ub = len(start)
        mdl.setObjlimit(ub - 0.5)  # SCIP keeps only solutions strictly better than the limit
    # SCIP on its CPU clock in slices, the deadline asked between them (and after every LP),
    # with or without a deadline: a Ctrl-C inside a long root LP waits for the slice's end
    status = optimize(mdl, Deadline.of(deadline),
                      stopper.stop if stopper is not None else None, cpu_limit=time_limit)
    best = None
    if mdl.getNSols() > 0:
        sol = mdl.getBestSol()
        chosen = [c for c, v in x.items() if mdl.getSolVal(sol, v) > 0.5]
        if ub is None or len(chosen) < ub:
            best = chosen
    infeasible = status == "infeasible"
    if infeasible:
        bound = float(ub) if ub is not None else None
    else:
        db = float(mdl.getDualbound())
        bound = db if np.isfinite(db) else None
        if ub is not None and bound is not None:
            bound = min(bound, float(ub))
    return {"sol": best, "bound": bound, "optimal": status == "optimal" or infeasible,
            "infeasible": infeasible}


def _worker() -> None:
    """Entry point of the HiGHS worker process used under a time limit (see :func:`_solve_hard`).

    Reads ``{"deadline": wall-clock seconds, "threads": ..., "models": [(k, indptr,
    indices, n), ...]}`` (pickled) from stdin, solves the models in order
    within the deadline and writes one JSON object per line to stdout, each
    tagged with its model ``k``; ``{"done": true, ...}`` closes a model.
    """
    import json
    import os
    import pickle
    import sys

    job = pickle.load(sys.stdin.buffer)
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)  # HiGHS's banner and any C-level output go to stderr, not the protocol

    for k, indptr, indices, n in job["models"]:
        left = None if job["deadline"] is None else job["deadline"] - time.time()
        if left is not None and left <= 0:
            break

        def emit(msg, k=k):
            out.write(json.dumps({"k": k, **msg}) + "\n")
            out.flush()

        res = _run_highs(indptr, indices, n, left, job["threads"], emit)
        emit({"done": True, **res})


# The worker imports this module, which imports no more than numpy at the top.
_WORKER_CMD = "from formulations.disk_cover import _worker; _worker()"
# Seconds the worker may outlive the deadline (to report its end) before it is killed.
_GRACE = 0.05
# Without a time limit, models with more nonzeros than this run in the worker too, so that
# Ctrl-C stops them at once (HiGHS in this process would see it only when it returns).
_INPROCESS_NNZ = 20000


def _solve_hard(models, time_limit, threads, on_message) -> None:
    """Solve the listed component models, passing HiGHS's messages to ``on_message(msg)``.

    Without a time limit small models (:data:`_INPROCESS_NNZ`) run in this process,
    larger ones in the worker (so that Ctrl-C stops them at once).  With a limit
    HiGHS runs in a child process that is killed at the deadline: HiGHS checks its time limit
    only between steps, and on dense instances one root cut-separation round
    (the mod-k separator) can run for tens of seconds without a check.  The
    improving covers and dual bounds streamed before the kill are kept.
    """
    if time_limit is None and sum(len(mdl[2]) for mdl in models) <= _INPROCESS_NNZ:
        for k, indptr, indices, n in models:
            on_message({"k": k, "done": True, **_run_highs(indptr, indices, n, None, threads)})
        return
    import json
    import os
    import pickle
    import queue
    import subprocess
    import sys
    import tempfile
    import threading
    from pathlib import Path

    deadline = None if time_limit is None else time.time() + time_limit
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen([sys.executable, "-c", _WORKER_CMD], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=err, env=env)
        lines: queue.Queue = queue.Queue()

        def read():
            for line in proc.stdout:
                lines.put(line)
            lines.put(None)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        killed = False
        try:
            try:
                proc.stdin.write(pickle.dumps({"deadline": deadline, "threads": threads,
                                               "models": models}))
                proc.stdin.close()
            except BrokenPipeError:
                pass  # the worker died early: reported below
            while True:
                # without a deadline, wake up twice a second so that Ctrl-C (KeyboardInterrupt)
                # is seen at once; the finally clause then kills the worker
                left = 0.5 if deadline is None else deadline + _GRACE - time.time()
                try:
                    line = lines.get(timeout=max(left, 0.0))
                except queue.Empty:
                    if deadline is None:
                        continue
                    break
                if line is None:
                    break
                on_message(json.loads(line))
        finally:
            if proc.poll() is None:
                proc.kill()
                killed = True
            proc.wait()
            reader.join()
        if proc.returncode != 0 and not killed:
            err.seek(0)
            tail = err.read().decode(errors="replace")[-2000:]
            raise RuntimeError(f"HiGHS worker failed (exit {proc.returncode}):\n{tail}")


def solve(points, radius: float, *, time_limit: float | Deadline | None = None,
          threads: int | None = None, verbose: bool = False, solver: str = "scip",
          **options) -> CoverResult:
    """The minimum number of radius-``radius`` disks covering ``points``, proven where possible.

    Builds the exact candidate centres and solves the set-cover ILP over them
    component by component (components of the graph joining POIs at most
    ``2 r`` apart, in ascending order of size):

    1. every component is covered by greedy set cover and bounded by a
       packing; where the two agree the greedy cover is optimal and no solver
       runs (components of 1 or 2 POIs always end here);
    2. the other components go to the ``solver`` with the time left.  With
       ``"scip"``: the LP bound (:func:`lp_dual`, rounded up), the local
       search's cover (:func:`formulations.cover_search.improve`, stopping at
       that bound; where it stays more than :data:`_PROOF_GAP` above the bound under a time
       limit, further rounds for :data:`_WIDE_SEARCH_SHARE` of the time left, then on a
       component at least :data:`_STRIP_MIN` strips wide the strip bound,
       :func:`formulations._cover_strips.strip_bound`, for :data:`_STRIP_SHARE` of what is
       left), reduced-cost fixing (:func:`fix_by_reduced_cost`) and
       SCIP looking for a cover smaller than the incumbent.  With
       ``"highs"``: the local search's cover, then HiGHS (which starts cold).
       Either proves optimality or returns its best cover and dual bound
       (rounded up, the objective being integral); the incumbent is kept where
       the solver finds nothing better.

    Parameters
    ----------
    points
        ``(n, 2)`` finite points, ``n >= 1``.
    radius
        Disk radius ``r > 0``.
    time_limit
        Wall-clock seconds for the whole call (None: no limit), or a
        :class:`~tourplan.deadline.Deadline` shared with the caller, on any clock
        (checked between the phases of the candidate build, between local-search rounds,
        before HiGHS and after every LP SCIP solves; a string, NaN or ``<= 0`` is a
        ValueError).  When it runs
        out, every component not yet proven keeps its best cover (at worst the
        greedy one) and its best bound (at worst the packing), and the result
        has status TIME_LIMIT; it never raises.  Under a time limit HiGHS runs
        in a child process killed at the deadline (HiGHS alone can overrun
        its limit by tens of seconds on dense instances); starting it costs
        about 0.2 s, taken from the limit, and only when some component needs
        HiGHS.
        Preprocessing counts: the size of the candidate set is estimated first
        (:func:`estimate_entries`, a KD-tree count, milliseconds); when
        building it would take more than half the time left
        (:data:`BUILD_RATE` seconds per entry, pessimistic) or it exceeds
        :data:`MAX_ENTRIES` (memory, with or without a time limit), no
        candidates are built: the result is FastCover++'s cover with the
        packing bound (when the packing's pairs fit) and status TIME_LIMIT.
        Documented slack: the call returns within ``time_limit + 0.5 s`` plus
        the time of one greedy cover per component (measured: ``+0.3 s`` on a
        dense 3000-point instance, HiGHS).  With SCIP (in slices of
        :data:`formulations._scip.SLICE` CPU seconds, see :func:`_run_scip`), measured under a
        load average of 9-17 on 2 cores: up to ``+2.8 s`` on a 60 s wall limit
        (dense 2000 POIs) and ``+0.6 s`` on a 20 s one.
    threads
        HiGHS threads (None: HiGHS default).  With SCIP: 1 runs every phase on this thread;
        2 or more (None: 2 where the process may use two cores or more) run the wide-gap
        phase's local search and strip bound at once, the strips in a second thread
        (:func:`_search_beside_strips`; each SCIP is single-threaded).  Under a wall-clock
        limit that gives each of them the time both shared; under a CPU-time deadline
        (``time.process_time``, which counts every thread) it gains nothing.
    solver
        ``"scip"`` (default: it proved the dense covers faster) or ``"highs"``
        (:data:`SOLVERS`).  Under a time limit SCIP runs in this process
        (stopped by the deadline, see :func:`_run_scip`), HiGHS in a child process.
    verbose
        Print progress on stderr: candidate counts, components, every
        improving cover and bound HiGHS reports.
    **options
        ``seed`` is accepted and ignored (the method is deterministic).

    Returns
    -------
    CoverResult
        ``cost`` = number of disks, ``bound`` = sum of the components' proven
        lower bounds, status OPTIMAL when ``bound == cost``, else TIME_LIMIT.
        Each POI is assigned to the nearest chosen centre covering it.
        Without a time limit the result is deterministic.

    Raises
    ------
    ValueError
        For invalid points, radius or time limit.

    References
    ----------
    Hochbaum and Maass, J. ACM 1985 (candidate centres); HiGHS (Huangfu and
    Hall 2018); SCIP (Bolusani et al., "The SCIP Optimization Suite 9.0",
    2024); Gao, Weise and Li, EJOR 2015 (the local search).
    """
    from tourplan.cover.candidates import MAX_ENTRIES, build, csr_rows, estimate_entries
    from tourplan.cover.greedy import greedy_cover
    from tourplan.deadline import Deadline, DeadlineExpired
    from tourplan.results import CoverResult, Status

    t0 = time.perf_counter()
    unknown = {k for k, v in options.items() if v is not None and k != "seed"}
    if unknown:
        raise TypeError(f"disk_cover.solve got unexpected option(s) {', '.join(sorted(unknown))}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(map(repr, SOLVERS))}, got {solver!r}")
    pts, r = _validate(points, radius)
    deadline = Deadline.of(time_limit)

    def log(msg: str) -> None:
        if verbose:
            print(f"[disk_cover.solve {time.perf_counter() - t0:7.2f}s] {msg}", file=sys.stderr,
                  flush=True)

    entries = estimate_entries(pts, r)
    left = deadline.limit()
    too_big = entries > MAX_ENTRIES
    too_slow = left is not None and entries * BUILD_RATE > BUILD_SHARE * left
    log(f"{len(pts)} points, about {entries:.3g} candidate-cover entries to build")
    if too_big or too_slow:
        why = (f"about {entries:.3g} candidate-cover entries, more than the memory cap "
               f"{MAX_ENTRIES:.3g}" if too_big else
               f"building about {entries:.3g} candidate-cover entries would take about "
               f"{entries * BUILD_RATE:.3g} s of the {left:.3g} s left")
        log(f"not building the candidates: {why}; returning a heuristic cover")
        return _fallback(pts, r, t0, deadline, log)

    try:
        cs = build(pts, r, deadline=deadline)
    except DeadlineExpired:
        log("the time limit passed while building the candidates; returning a heuristic cover")
        return _fallback(pts, r, t0, deadline, log)
    log(f"{len(cs.centres)} candidates ({cs.n_generated} generated), "
        f"{cs.n_components} components")
    groups = cs.comp_points()
    pack = np.bincount(cs.labels[packing(cs)], minlength=cs.n_components)
    best: list[np.ndarray] = []
    bounds = pack.astype(np.int64)
    models = []
    for k, g in enumerate(groups):
        ptr, ind = cs.submatrix(k, g)
        start = np.sort(greedy_cover(ptr, ind, len(g)))
        best.append(start)
        if len(start) > pack[k]:
            models.append((k, ptr, ind, len(g)))
    models.sort(key=lambda mdl: (mdl[3], mdl[0]))
    subs = {mdl[0]: mdl for mdl in models}
    if models and solver == "highs":
        # HiGHS starts cold (no MIP start, see _run_highs): the local search's cover is kept
        # where HiGHS finds nothing better
        for k, ptr, ind, n in models:
            _improve(k, ptr, ind, n, best, bounds, deadline)
        log(f"local search: {sum(map(len, best))} disks")

    def on_message(msg: dict) -> None:
        k = msg["k"]
        _, ptr, ind, n = subs[k]
        sol = msg.get("sol")
        if sol is not None and len(sol) < len(best[k]):
            sol = np.asarray(sol, dtype=np.int64)
            covered = np.zeros(n, dtype=bool)
            covered[ind[csr_rows(ptr, sol)[1]]] = True
            if covered.all():  # guard against solver tolerances
                best[k] = np.sort(sol)
        b = msg.get("bound")
        if b is not None:
            bounds[k] = max(bounds[k], _ceil(b))
        if verbose and (sol is not None or b is not None):
            log(f"component {k}: best {len(best[k])}, bound {bounds[k]}; total "
                f"{sum(map(len, best))} disks, bound {int(bounds.sum())}")
        if msg.get("optimal") and sol is not None and len(sol) == len(best[k]):
            bounds[k] = len(best[k])

    if models and solver == "scip":
        workers = _workers(threads)
        for k, ptr, ind, n in models:
            if deadline.expired():
                break
            _solve_scip(k, ptr, ind, n, best, bounds, deadline, log, cs.points[groups[k]],
                        float(np.max(r)), workers)
    elif models and not deadline.expired():
        left = deadline.limit()
        log(f"{len(models)} component(s) need HiGHS (largest {models[-1][3]} points); "
            f"incumbent {sum(map(len, best))} disks, packing {int(bounds.sum())}")
        _solve_hard(models, left, threads, on_message)

    chosen = np.concatenate([cs.comp_cands[k] + b for k, b in enumerate(best)])
    bounds = np.minimum(bounds, [len(b) for b in best])
    cost, bound = len(chosen), int(bounds.sum())
    status = Status.OPTIMAL if bound == cost else Status.TIME_LIMIT
    return CoverResult(cost=cost, bound=float(bound), status=status, centres=cs.centres[chosen],
                       assignment=cs.assign(chosen), radius=r, method="ilp",
                       runtime=time.perf_counter() - t0)


def _workers(threads: int | None) -> int:
    """Threads of the SCIP path: ``threads``, or (None) the cores this process may use, at most
    2 (the local search and the strip bound, see :func:`_search_beside_strips`)."""
    from tourplan.cores import usable_cores

    if threads is not None:
        return max(1, int(threads))
    return min(2, usable_cores())


def _covers(ptr, ind, n, cols) -> bool:
    """Whether columns ``cols`` of the CSR ``ptr, ind`` cover all ``n`` rows."""
    from tourplan.cover.candidates import csr_rows

    covered = np.zeros(n, dtype=bool)
    covered[ind[csr_rows(ptr, np.asarray(cols, dtype=np.int64))[1]]] = True
    return bool(covered.all())


SEARCH_STEPS = 400_000
"""Local-search steps per round on a component of ``n <=`` :data:`SEARCH_SCALE` POIs:
``min(SEARCH_STEPS, 1000 n)`` (and at most a fifth of the time left); on five dense 500-POI
instances (15 x 15) 400,000 steps found the optimum on all five, 100,000 on four (1-4 s each
under load).  Larger components get more steps and patience, see :func:`_scale`."""
SEARCH_PATIENCE = 150_000
"""The local search stops after this many steps without a smaller cover (scaled as
:data:`SEARCH_STEPS` above :data:`SEARCH_SCALE` POIs)."""
SEARCH_SCALE = 500
"""Components of more POIs than this get proportionally more local-search steps and patience
(see :func:`_scale`): on dense 2,000 POIs in 30 x 30 (seed 45310) 400,000 steps with a patience
of 150,000 stopped at 218 disks, 1,600,000 steps found 216 and 8,000,000 steps 215."""
SEARCH_DENSITY = 250.0
"""A step's work grows with the component's column size times its row degree (about 200 on the
dense 500- and 2,000-POI squares, 1.3-1.6 us a step; 4,365 on 3,000 POIs in 20 x 20, 11.4 us):
above this product the scaling of :data:`SEARCH_SCALE` shrinks in proportion, so that a dense
large component does not get hours of search (3,000 POIs in 20 x 20 keep 400,000 steps)."""
SEARCH_ROUNDS = 4
"""At most this many local-search rounds per component: the first from the greedy cover, each
further one (a fresh seed, so fresh row weights and choices) from the best cover so far, while
the previous round found a smaller cover or for one restart at least.  A restart found the
optimum 57 on a dense 500-POI instance (15 x 15, seed 1014) where the first round had stopped
at 58; it costs about 0.2 s of CPU there when it finds nothing."""
_STEP_SECONDS = 5e-6  # seconds per local-search step (measured 2-8e-6 under load)
_SEARCH_SHARE = 0.2  # share of the time left the local search may take
_WIDE_SEARCH_SHARE = 0.55
"""Where the incumbent stays more than :data:`_PROOF_GAP` disks above the LP bound after the
local search, further rounds run until this share of the time left (on the deadline's clock)
is spent, before the strip bound and SCIP: on dense 2,000 POIs (seed 45310) SCIP's cuts and
search raised the LP bound 208.30 by 0.58 in 60 s of CPU (its rounded value not at all), while
8,000,000 steps of local search found 215 disks against 218 after 400,000.  (0.7 before the
strip bound; with 0.55 the covers on seeds 55008-55010 stayed those of 0.7 at 60 CPU s, with
0.4 one was a disk larger, see docs/cover.md.)"""
_STRIP_SHARE = 0.95
"""After the wide search, the strip bound (:func:`formulations._cover_strips.strip_bound`) runs
until this share of the time left is spent, before SCIP (which then rarely moves either
number): on dense 2,000 POIs (seed 45310, LP 208.30) strips 6 r wide gave 209.38 in 23 CPU s,
SCIP on the whole component 208.88 in 120."""
_STRIP_MIN = 3
"""The strip bound runs only on components at least this many strips
(:data:`formulations._cover_strips.STRIP_WIDTH` radii) wide."""


def _scale(n: int, nnz: int, m: int) -> float:
    """The factor on :data:`SEARCH_STEPS` and :data:`SEARCH_PATIENCE` for a component of ``n``
    POIs and ``m`` candidates with ``nnz`` entries."""
    work = (nnz / max(m, 1)) * (nnz / max(n, 1))  # column size x row degree
    return max(1.0, n / SEARCH_SCALE * min(1.0, SEARCH_DENSITY / max(work, 1.0)))


def _search_steps(n: int, left: float | None, scale: float = 1.0) -> int:
    steps = int(min(SEARCH_STEPS * scale, 1000 * n))
    if left is not None:
        steps = min(steps, int(_SEARCH_SHARE * left / _STEP_SECONDS))
    return max(steps, 0)


def _improve(k, ptr, ind, n, best, bounds, deadline, until: float | None = None) -> None:
    """``best[k]`` improved by rounds of local search (a step budget each, no clock), stopping
    early at the bound ``bounds[k]`` (see :data:`SEARCH_ROUNDS`).

    With ``until`` (seconds left on ``deadline``'s clock), rounds from fresh seeds (from
    :data:`SEARCH_ROUNDS` on) continue, whether or not they improve, until only ``until``
    seconds are left.
    """
    from .cover_search import improve

    scale = _scale(n, len(ind), len(ptr) - 1)
    improved = True
    seed = 0 if until is None else SEARCH_ROUNDS  # seeds the first rounds did not use
    while True:
        if len(best[k]) <= bounds[k] or deadline.expired():
            break
        if until is None and (seed >= SEARCH_ROUNDS or (seed >= 2 and not improved)):
            break
        left = deadline.limit()
        if until is not None and (left is None or left <= until):
            break
        steps = _search_steps(n, left if until is None else left - until, scale)
        if not steps:
            break
        found = improve(ptr, ind, n, best[k], steps=steps, seed=seed, target=int(bounds[k]),
                        patience=int(SEARCH_PATIENCE * scale))
        improved = len(found) < len(best[k]) and _covers(ptr, ind, n, found)
        if improved:
            best[k] = found
        seed += 1


def _search_beside_strips(k, ptr, ind, n, best, bounds, deadline, points, y, d, radius,
                          until: float) -> float:
    """The wide local search on ``best[k]`` in this thread while the strip bound runs in another
    (SCIP without the GIL, :func:`formulations._cover_strips.strip_bound` with ``halt``), both
    until ``until`` seconds are left on ``deadline``; returns the strip bound.

    The strips start from the incumbent of the moment.  A KeyboardInterrupt (or any error)
    here stops the strips within a slice of SCIP before it is raised."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    halt = threading.Event()
    with ThreadPoolExecutor(1, thread_name_prefix="cover-strips") as pool:
        job = pool.submit(strip_bound, ptr, ind, points, y, d, deadline=deadline,
                          radius=radius, until=until, cover=best[k].copy(), halt=halt)
        try:
            _improve(k, ptr, ind, n, best, bounds, deadline, until=until)
        except BaseException:
            halt.set()
            raise
        return job.result()


def _solve_scip(k, ptr, ind, n, best, bounds, deadline, log, points=None,
                radius: float = 1.0, workers: int = 1) -> None:
    """Component ``k`` by its LP bound, local search, reduced-cost fixing and SCIP; updates
    ``best, bounds``.

    The LP bound (rounded up) may already prove the greedy cover ``best[k]``;
    otherwise the local search improves it (stopping at the bound), the
    columns that no cover smaller than the incumbent can use are dropped
    (:func:`fix_by_reduced_cost`) and SCIP searches the rest for a smaller
    cover with the time left: its "infeasible" proves the incumbent.
    """
    from tourplan.cover.candidates import csr_rows

    y, d = _lp_duals(ptr, ind, n, deadline.limit())
    lb = float(y.sum())
    bounds[k] = max(bounds[k], _ceil(lb))
    if bounds[k] < len(best[k]):
        _improve(k, ptr, ind, n, best, bounds, deadline)
    left = deadline.limit()
    if len(best[k]) - lb > _PROOF_GAP and left is not None:
        # a wide gap: SCIP would hardly raise the bound, a longer search lowers the cover
        log(f"component {k}: incumbent {len(best[k])}, LP bound {lb:.3f}: searching on")
        wide = points is not None and np.ptp(points[:, 0]) >= _STRIP_MIN * STRIP_WIDTH * radius
        sb, how = None, ""
        if wide and workers >= 2:
            # two threads: the local search and the strip bound at once, each to the same end
            sb = _search_beside_strips(k, ptr, ind, n, best, bounds, deadline, points, y, d,
                                       radius, until=(1 - _STRIP_SHARE) * left)
            how = " (threads)"
        else:
            _improve(k, ptr, ind, n, best, bounds, deadline,
                     until=(1 - _WIDE_SEARCH_SHARE) * left)
            if wide:
                # ... and the strips' integrality gaps raise the bound more than SCIP's cuts
                sb = strip_bound(ptr, ind, points, y, d, deadline=deadline, radius=radius,
                                 until=(1 - _STRIP_SHARE) * deadline.limit(), cover=best[k])
        if sb is not None:
            bounds[k] = max(bounds[k], _ceil(sb))
            log(f"component {k}: incumbent {len(best[k])}, strip bound {sb:.3f}{how}")
    ub = len(best[k])
    log(f"component {k} ({n} points): incumbent {ub} (local search), LP bound {lb:.3f}")
    if bounds[k] >= ub or deadline.expired():
        return
    cols = np.flatnonzero(fix_by_reduced_cost(d, lb, ub))
    _, pos = csr_rows(ptr, cols)
    sub_ind = ind[pos]
    sub_ptr = np.zeros(len(cols) + 1, dtype=np.int64)
    np.cumsum(np.diff(ptr)[cols], out=sub_ptr[1:])
    if len(np.unique(sub_ind)) < n:  # some POI lost all its columns: no smaller cover
        bounds[k] = ub
        log(f"component {k}: reduced-cost fixing proves {ub}")
        return
    log(f"component {k}: reduced-cost fixing keeps {len(cols)} of {len(ptr) - 1} candidates")
    res = _run_scip(sub_ptr, sub_ind, n, deadline.limit(), start=best[k], deadline=deadline,
                    proof=ub - lb <= _PROOF_GAP)
    sol = res["sol"]
    if sol is not None:
        sol = np.sort(cols[np.asarray(sol, dtype=np.int64)])
        if len(sol) < ub and _covers(ptr, ind, n, sol):  # guard against solver tolerances
            best[k] = sol
    if res["bound"] is not None:
        bounds[k] = max(bounds[k], _ceil(res["bound"]))
    if res["optimal"] and (sol is None or len(sol) == len(best[k])):
        # proven: nothing smaller than the incumbent, or SCIP's optimum is the kept cover
        bounds[k] = max(bounds[k], len(best[k]))
    log(f"component {k}: SCIP {res['optimal'] and 'proved' or 'stopped at'} best "
        f"{len(best[k])}, bound {bounds[k]}")


BUILD_RATE = 3e-6
"""Seconds per candidate-cover entry when building the candidate set (measured 1.4-2.5e-6 on a
shared 2-core machine, kept pessimistic)."""
BUILD_SHARE = 0.5
"""Share of the time left that building the candidates may take (the rest is for HiGHS)."""
_MAX_PACKING_PAIRS = 2e7


def __getattr__(name: str):
    # the memory cap and the size estimate live beside the candidates they measure
    # (tourplan.cover.candidates, which the "auto" cover reads too); imported on use, so
    # that the HiGHS worker, which imports this module, stays light
    if name in ("MAX_ENTRIES", "estimate_entries"):
        from tourplan.cover import candidates

        return getattr(candidates, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _fallback(pts, r, t0, deadline, log) -> CoverResult:
    """FastCover++'s cover and, when its pairs fit, the packing bound, with status TIME_LIMIT."""
    from scipy.spatial import cKDTree

    from tourplan.cover import cover
    from tourplan.results import CoverResult, Status

    # FastCover++ needs one radius; greedy over the candidates takes one per POI
    res = cover(pts, r, method="fastcover++" if np.ndim(r) == 0 else "greedy")
    bound = None
    uniq, r_u, tol = _distinct(pts, r)
    tree = cKDTree(uniq)
    n_pairs = (float(tree.count_neighbors(tree, 2.0 * float(np.max(r_u + tol)))) - len(uniq)) / 2
    left = deadline.limit()
    # the packing is cheap (a pair query and a greedy pass): allowed within the slack too
    if n_pairs <= _MAX_PACKING_PAIRS and (left is None or n_pairs * 2e-7 < max(0.5 * left, 0.25)):
        bound = float(min(len(_packing_of(pts, r)), res.cost))
    log(f"fastcover++ {res.cost} disks, packing bound {bound}")
    return CoverResult(cost=res.cost, bound=bound, status=Status.TIME_LIMIT, centres=res.centres,
                       assignment=res.assignment, radius=r, method="ilp",
                       runtime=time.perf_counter() - t0)


def _distinct(pts: np.ndarray, r):
    """Distinct POIs in order of first appearance (as :func:`~tourplan.cover.candidates.build`
    keeps them), their radii and their coverage tolerance."""
    from tourplan.cover.candidates import distinct_points, pois_tolerance

    uniq, _, r_u = distinct_points(pts, r)
    return uniq, r_u, pois_tolerance(uniq, r_u)


def _packing_of(pts: np.ndarray, r: float) -> np.ndarray:
    """The packing :func:`packing` finds on the candidate set, from the POI pairs alone."""
    from tourplan.cover.candidates import disk_pairs

    try:
        from .packing import greedy_packing
    except ImportError:  # before greedy_packing moved to formulations.packing
        from tourplan.cover.greedy import greedy_packing

    uniq, r_u, tol = _distinct(pts, r)
    return greedy_packing(disk_pairs(uniq, r_u, tol), len(uniq))


def _validate(points, radius) -> tuple[np.ndarray, float]:
    from tourplan.geometry import as_points, check_radius, check_scale

    pts = as_points(points, "points", min_rows=1)
    r = check_radius(radius, len(pts), "radius")
    check_scale(pts, float(np.min(r)))
    return pts, r


def ilp(points: np.ndarray, radius: float, *, time_limit: float | Deadline | None = None,
        threads: int | None = None, verbose: bool = False, solver: str = "scip") -> CoverResult:
    """The cover method ``"ilp"``: the minimum number of disks, by :func:`solve`.

    Registered lazily (entry point ``tourplan.cover``).  Status OPTIMAL with
    ``bound == cost`` when proven, else TIME_LIMIT with the best cover and bound found.

    References
    ----------
    D. S. Hochbaum, W. Maass, J. ACM 32(1), 1985 (the candidate centres).
    """
    return solve(points, radius, time_limit=time_limit, threads=threads, verbose=verbose,
                 solver=solver)
