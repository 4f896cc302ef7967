"""Long runs on dense covers (issue 20, item 3): how far the whole ILP gets with more time.

Run:  python benchmarks/cover_longrun.py [--method scip|highs|ours] [--seed S]
      [--n 2000] [--side 30] [--limit 600]

The evidence behind "1 % in 60 s is out of reach" for dense 2,000 POIs in a 30 x 30 square
(r = 1, ``tp.Instance.paper`` POIs; docs/cover.md, "Longer runs"): on one instance (a fresh
seed unless ``--seed``; printed),

- ``scip``: SCIP on the whole ILP (every candidate of ``disk_cover.candidates``, no start, no
  fixing, SCIP's defaults, one thread) on its CPU clock, resumed at the checkpoints 60, 120,
  300, 600, 1200, 1800 and 3600 CPU s up to ``--limit``; each checkpoint prints the cover, the
  proven bound and the gap, and every new incumbent is printed as it is found;
- ``highs``: HiGHS on the same ILP, one thread, ``--limit`` seconds of wall time, its log;
- ``ours``: ``tp.cover(pts, 1, "ilp")`` under a CPU-time deadline
  (``Deadline(T, clock=time.process_time)``) for T = 60, 300 and 1200 up to ``--limit``
  (on two cores it runs two threads, so its CPU seconds pass up to twice as fast as wall
  seconds).

Gaps are ``(cover - ceil(bound)) / cover``.  Runs take ``--limit`` CPU seconds and more:
start them with ``nice`` beside other work, and compare CPU seconds.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import tourplan as tp
from formulations import disk_cover
from tourplan.cover.candidates import transpose
from tourplan.deadline import Deadline

CHECKPOINTS = (60, 120, 300, 600, 1200, 1800, 3600)


def _gap(cover: float, bound: float) -> float:
    return 100.0 * (cover - math.ceil(bound - 1e-6)) / cover


def _rows(pts: np.ndarray):
    """The candidates' CSR columns and, per POI, the candidates covering it."""
    cs = disk_cover.candidates(pts, 1.0)
    ptr, ind = np.asarray(cs.indptr, np.int64), np.asarray(cs.indices, np.int64)
    m, n = len(ptr) - 1, len(cs.points)
    tptr, tind = transpose(ptr, ind, n)
    rows = [tind[tptr[p]:tptr[p + 1]] for p in range(n)]
    print(f"{n} distinct POIs, {m} candidates, {len(ind)} entries, {cs.n_components} "
          f"component(s)", flush=True)
    return ptr, ind, m, n, rows


def run_scip(pts: np.ndarray, limit: float, say) -> None:
    from pyscipopt import SCIP_EVENTTYPE, Eventhdlr, Model, quicksum

    _, _, m, n, rows = _rows(pts)

    class Best(Eventhdlr):
        def eventinit(self):
            self.model.catchEvent(SCIP_EVENTTYPE.BESTSOLFOUND, self)

        def eventexec(self, event):
            say(f"new incumbent {self.model.getPrimalbound():.0f} "
                f"bound {self.model.getDualbound():.3f}")

    mdl = Model()
    mdl.hideOutput()
    mdl.setParam("timing/clocktype", 1)  # CPU seconds
    x = [mdl.addVar(vtype="B", obj=1.0) for _ in range(m)]
    for p in range(n):
        mdl.addCons(quicksum(x[c] for c in rows[p]) >= 1)
    mdl.setObjIntegral()
    mdl.includeEventhdlr(Best(), "best", "log incumbents")
    for cp in [c for c in CHECKPOINTS if c <= limit]:
        mdl.setParam("limits/time", cp)
        mdl.optimize()
        cover, bound = mdl.getPrimalbound(), mdl.getDualbound()
        say(f"SCIP at {cp} CPU s: {mdl.getStatus()}, cover {cover:.0f}, bound {bound:.3f}, "
            f"gap {_gap(cover, bound):.2f} %, nodes {mdl.getNNodes()}")
        if mdl.getStatus() == "optimal":
            break


def run_highs(pts: np.ndarray, limit: float, say) -> None:
    import highspy
    from scipy.sparse import csc_matrix

    ptr, ind, m, n, _ = _rows(pts)
    h = highspy.Highs()
    h.setOptionValue("output_flag", True)
    h.setOptionValue("threads", 1)
    h.setOptionValue("time_limit", float(limit))
    h.setOptionValue("mip_rel_gap", 0.0)
    A = csc_matrix((np.ones(len(ind)), ind, ptr), shape=(n, m))
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = m, n
    lp.col_cost_ = np.ones(m)
    lp.col_lower_, lp.col_upper_ = np.zeros(m), np.ones(m)
    lp.row_lower_, lp.row_upper_ = np.ones(n), np.full(n, highspy.kHighsInf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    lp.integrality_ = [highspy.HighsVarType.kInteger] * m
    h.passModel(lp)
    h.run()
    info = h.getInfo()
    cover, bound = info.objective_function_value, info.mip_dual_bound
    say(f"HiGHS {h.modelStatusToString(h.getModelStatus())}: cover {cover:.0f}, bound "
        f"{bound:.3f}, gap {_gap(cover, bound):.2f} %")


def run_ours(pts: np.ndarray, limit: float, say) -> None:
    tp.cover(np.random.default_rng(0).uniform(0, 6, (60, 2)), 1.0, method="ilp")  # warm up
    for T in [t for t in (60, 300, 1200) if t <= limit]:
        w, c = time.perf_counter(), time.process_time()
        res = tp.cover(pts, 1.0, method="ilp", time_limit=Deadline(T, clock=time.process_time))
        say(f"tp.cover ilp, CPU deadline {T} s: cover {res.cost}, bound {res.bound:g}, gap "
            f"{_gap(res.cost, res.bound):.2f} % (wall {time.perf_counter() - w:.1f} s, "
            f"CPU {time.process_time() - c:.1f} s)")


METHODS = {"scip": run_scip, "highs": run_highs, "ours": run_ours}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", choices=sorted(METHODS), default="scip")
    ap.add_argument("--seed", type=int, default=None, help="instance seed (default: fresh)")
    ap.add_argument("--n", type=int, default=2000, help="POIs")
    ap.add_argument("--side", type=float, default=30.0, help="side of the square")
    ap.add_argument("--limit", type=float, default=600.0,
                    help="CPU seconds (scip, ours) or wall seconds (highs)")
    args = ap.parse_args(argv)
    seed = args.seed if args.seed is not None else int(np.random.default_rng().integers(10**6))
    print(f"dense cover, n = {args.n} in {args.side:g} x {args.side:g}, r = 1, seed {seed} "
          f"(--seed {seed} repeats this run), method {args.method}, limit {args.limit:g} s",
          flush=True)
    pts = tp.Instance.paper(n=args.n, seed=seed, side=args.side).pois
    t0, c0 = time.perf_counter(), time.process_time()

    def say(msg: str) -> None:
        print(f"[wall {time.perf_counter() - t0:8.1f} s, CPU {time.process_time() - c0:8.1f} s] "
              f"{msg}", flush=True)

    METHODS[args.method](pts, args.limit, say)


if __name__ == "__main__":
    main()
