"""Do calls honour their time limit?  One deadline per call, measured end to end.

Cases (fresh seeds every run, printed):

- ``energy_tsp``: ``formulations.energy_tsp.solve(model="battery")`` on 80
  locations and 30 stations (``benchmarks/energy_exact.py``'s instance: 10 x 10
  square, B = 5), ``time_limit`` 1, 3, 5 s;
- ``relocate``: ``tp.plan(tp.Instance.paper(n=3000), relocate=True, time_limit=1, preset="paper")``;
- ``plan exact``: ``tp.plan(tp.Instance.paper(n=200), mode="exact", time_limit=20)``,
  at the paper's budget (B = 10 %: the battery model is infeasible there, proven
  at once) and at B = 25 % (mostly feasible: the exact energy stage runs to the limit);
- ``diagnose``: ``tourplan diagnose --paper n=4000,seed=S --cover ilp --model battery
  --time-limit 10`` as a subprocess (elapsed includes the interpreter's start and
  the imports, about 1-3 s on a loaded 2-core machine).

Each row: the limit, the elapsed seconds, the status, cost and bound (for
``diagnose``: B* or its unproven bounds), and ``ok`` when ``elapsed <= limit *
1.1 + 1``, the status is valid, ``bound <= cost`` and a claimed solution passes
the simulator.  Before the timed calls one small solve warms up numba's caches.

Usage: ``python benchmarks/time_limits.py [--quick] [--seed S]`` (``--quick``:
1 s for the battery instance, 5 s for the exact plan and diagnose).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from energy_exact import instance as battery_instance  # noqa: E402

import tourplan as tp  # noqa: E402
from formulations import energy_tsp  # noqa: E402
from tourplan.energy.base import check_energy  # noqa: E402
from tourplan.errors import MethodError  # noqa: E402

VALID = {s.value for s in tp.Status}


def row(case, limit, elapsed, status, cost, bound, solution_ok=True):
    ok = (elapsed <= limit * 1.1 + 1 and status in VALID | {"infeasible (raised)"}
          and (cost is None or bound is None or bound <= cost + 1e-9 * max(1.0, abs(cost)))
          and solution_ok)
    fmt = lambda x: "-" if x is None else f"{x:.6g}"  # noqa: E731
    print(f"| {case} | {limit:g} | {elapsed:.2f} | {status} | {fmt(cost)} | {fmt(bound)} | "
          f"{'yes' if ok else 'NO'} |", flush=True)
    return ok


def energy_case(limit, seed):
    inst, locs = battery_instance(80, 30, seed)
    t = time.perf_counter()
    res = energy_tsp.solve(inst, locs, "battery", time_limit=limit, seed=seed)
    elapsed = time.perf_counter() - t
    good = True
    if res.status.has_solution:
        try:
            check_energy(res, inst, np.vstack([inst.start, locs]), res.order, name=res.method)
        except MethodError as exc:
            print(f"simulator: {exc}")
            good = False
    return row(f"energy_tsp 80 loc / 30 st, seed {seed}", limit, elapsed, res.status.value,
               res.cost, res.bound, good)


def plan_case(case, inst, limit, **kw):
    t = time.perf_counter()
    try:
        p = tp.plan(inst, time_limit=limit, **kw, preset="paper")
    except tp.InfeasibleError as exc:
        elapsed = time.perf_counter() - t
        ok = row(case, limit, elapsed, "infeasible (raised)", None, None)
        need = "unproven" if exc.min_budget is None else f"{exc.min_budget:.6g}"
        print(f"|   B* = {need} (B = {inst.budget:.6g}) | | | | | | |")
        return ok
    except tp.NoSolutionError as exc:
        elapsed = time.perf_counter() - t
        return row(case, limit, elapsed, exc.result.status.value, None, exc.result.bound)
    elapsed = time.perf_counter() - t
    last = list(p.results.values())[-1]
    statuses = "/".join(r.status.value for r in p.results.values())
    sim = tp.simulate(p)
    ok = row(case, limit, elapsed, last.status.value, p.length, last.bound, sim.feasible)
    print(f"|   stages | | | {statuses} | | | |")
    return ok


def diagnose_case(limit, seed):
    cmd = [sys.executable, "-c", "import sys; from tourplan.cli import main; sys.exit(main())",
           "diagnose", "--paper", f"n=4000,seed={seed}", "--cover", "ilp", "--model", "battery",
           "--time-limit", str(limit)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    t = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    elapsed = time.perf_counter() - t
    text = out.stdout
    exact = re.search(r"B\* = ([0-9.e+-]+) \(B", text)
    unproven = re.search(r"\(([0-9.e+-]+) <= B\* <= ([0-9.e+inf-]+)\)", text)
    if exact:
        cost = bound = float(exact.group(1))
    elif unproven:
        bound, cost = float(unproven.group(1)), float(unproven.group(2))
        cost = None if math.isinf(cost) else cost
    else:
        cost = bound = None
    status = {0: "optimal", 3: "optimal"}.get(out.returncode, f"exit {out.returncode}")
    if unproven:
        status = "time_limit"
    cover = re.search(r"locations: (.*)", text)
    ok = row(f"diagnose n=4000 seed {seed} (subprocess)", limit, elapsed, status, cost, bound,
             out.returncode in (0, 3))
    print(f"|   {cover.group(1) if cover else out.stderr.strip()[-200:]} | | | | | | |")
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter limits (1 s, 5 s)")
    ap.add_argument("--seed", type=int, help="first seed (default: fresh from the clock)")
    args = ap.parse_args()
    seed = args.seed if args.seed is not None else int(time.time()) % 100000
    print(f"seeds from {seed} (rerun with --seed {seed})\n")
    # warm numba's on-disk caches and the imports (not timed)
    inst, locs = battery_instance(8, 4, 0)
    energy_tsp.solve(inst, locs, "battery", time_limit=5)
    tp.plan(tp.Instance.paper(n=30, seed=0), relocate=True, preset="paper")

    print("| case | limit (s) | elapsed (s) | status | cost | bound | ok |")
    print("|---|---|---|---|---|---|---|")
    oks = []
    for i, limit in enumerate((1.0,) if args.quick else (1.0, 3.0, 5.0)):
        oks.append(energy_case(limit, seed + i))
    oks.append(plan_case(f"plan n=3000 relocate=True, seed {seed}",
                         tp.Instance.paper(n=3000, seed=seed), 1.0, relocate=True))
    exact_limit = 5.0 if args.quick else 20.0
    oks.append(plan_case(f"plan n=200 exact B=10%, seed {seed}",
                         tp.Instance.paper(n=200, seed=seed), exact_limit, mode="exact"))
    oks.append(plan_case(f"plan n=200 exact B=25%, seed {seed}",
                         tp.Instance.paper(n=200, budget_pct=25, seed=seed), exact_limit,
                         mode="exact"))
    oks.append(diagnose_case(5.0 if args.quick else 10.0, seed))
    print(f"\n{sum(oks)} of {len(oks)} within limit * 1.1 + 1 s with a valid result")
    return 0 if all(oks) else 1


if __name__ == "__main__":
    sys.exit(main())
