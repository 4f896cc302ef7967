"""The exact TSP (formulations.tsp.solve): how fast it proves, beside an older code tree.

Part 1, the paper's n = 1000 instances: the paper's generator
(``tp.Instance.paper(n=1000)``), covered by FastCover+ (about 610 disk
centres plus the start), solved to proven optimality with a time limit of
``--time`` seconds each (target: proven on 10 of 10 within 300 s).  Seeds are
fresh each run (drawn from the clock unless ``--first-seed`` is given) and
printed, so a run can be repeated.

Part 2, TSPLIB: the symmetric EUC_2D instances in ``--tsplib`` (default
/work/shared/data/tsplib, else tests/data/tsplib) up to a280, with their
published optima (OPTIMA.json): the cost must equal the optimum and the
status be OPTIMAL.

Each solve runs in a subprocess (``PYTHONPATH`` = the code tree), so
``--old-tree DIR`` (e.g. a checkout of the code before branch and cut,
``git archive 9e57c9c | tar -x -C /tmp/old``) runs
the same instances on that tree and prints the time ratio old / new.

Usage::

    python benchmarks/tsp_exact.py [--quick] [--seeds 10] [--time 300]
        [--old-tree /work/main] [--skip-paper] [--skip-tsplib] [--cpu] [--lkh]
        [--scip KEY=VALUE ...]

``--cpu`` puts the time limit on each solve's CPU time (and SCIP's clock on
CPU time), for runs on a loaded machine; the status line still shows both.
``--lkh`` also runs LKH (``elkai``, a benchmark peer, never a library
dependency) on each paper instance, untimed, and prints how far the exact
tour is above LKH's: a tour stopped short of proof at or below LKH's points at
the bound, not the incumbent.  ``--scip KEY=VALUE`` (repeatable) sets a SCIP
parameter of the branch and cut (``formulations.tsp._SCIP_PARAMS``) in every
solve, to compare a setting on fresh seeds without editing the code.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import numpy as np
from formulations import tsp
d = json.loads(sys.argv[1])
if d["kind"] == "paper":
    import tourplan as tp
    inst = tp.Instance.paper(n=d["n"], seed=d["seed"])
    c = tp.cover(inst.pois, inst.radius, "fastcover+")
    X, metric = np.vstack([inst.start, c.centres]), "euclidean"
else:
    from tourplan.tsplib import read_tsplib
    X, _, _ = read_tsplib(d["path"])
    metric = "tsplib"
limit = d["time"]
if d.get("scip"):  # an older tree may have no _SCIP_PARAMS: asked only when set
    tsp._SCIP_PARAMS.update(d["scip"])
if d.get("cpu"):  # the deadline on this process's CPU time, SCIP's clock too
    from tourplan.deadline import Deadline
    limit = Deadline(limit, clock=time.process_time)
    tsp._SCIP_PARAMS["timing/clocktype"] = 1
t = time.perf_counter()
c = time.process_time()
r = tsp.solve(X, metric=metric, time_limit=limit, seed=d["seed"])
out = {"m": len(X), "time": time.perf_counter() - t, "cpu": time.process_time() - c,
       "cost": float(r.cost), "bound": None if r.bound is None else float(r.bound),
       "status": r.status.name}
if d.get("lkh"):  # LKH's tour (elkai, a bench peer only) on the same points: is ours optimal?
    import elkai
    from tourplan.distances import distances, tour_length
    D, _ = distances(X, metric)
    scale = 1.0 if metric == "tsplib" else 1000.0
    lkh = elkai.DistanceMatrix(np.rint(D * scale).astype(int).tolist()).solve_tsp(runs=10)
    out["lkh"] = float(tour_length(D, np.asarray(lkh)))
print(json.dumps(out))
"""


def run(tree: Path, job: dict) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(job)], capture_output=True,
                         text=True, env=env, cwd=str(tree))
    if out.returncode:
        raise RuntimeError(f"the solve on {tree} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def gap(r: dict) -> float:
    if r["bound"] is None:
        return float("inf")
    return (r["cost"] - r["bound"]) / r["cost"]


def line(label: str, r: dict, old: dict | None) -> str:
    s = (f"{label:>14} m={r['m']:4d} {r['status']:>10} {r['time']:7.1f} s (cpu {r['cpu']:6.1f}) "
         f"gap {gap(r):7.3%} cost {r['cost']:.6g}")
    if old is not None:
        s += (f" | old {old['status']:>10} {old['time']:7.1f} s (cpu {old['cpu']:6.1f}) gap "
              f"{gap(old):7.3%} ratio {old['time'] / r['time']:5.2f}x, cpu "
              f"{old['cpu'] / r['cpu']:5.2f}x")
    if "lkh" in r:
        s += f" | LKH {r['lkh']:.6g} ({r['cost'] / r['lkh'] - 1:+.4%})"
    return s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 paper seeds, TSPLIB up to 130")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=None)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--time", type=float, default=300.0)
    ap.add_argument("--tsplib", type=Path, default=None)
    ap.add_argument("--old-tree", type=Path, default=None)
    ap.add_argument("--skip-paper", action="store_true")
    ap.add_argument("--skip-tsplib", action="store_true")
    ap.add_argument("--cpu", action="store_true",
                    help="--time is CPU seconds of the solve (for a loaded machine), not wall")
    ap.add_argument("--lkh", action="store_true",
                    help="also run LKH (elkai, 10 runs; untimed) on each paper instance and "
                         "print how far the exact tour is above it")
    ap.add_argument("--scip", action="append", default=[], metavar="KEY=VALUE",
                    help="a SCIP parameter for the branch and cut of both trees (repeatable; "
                         "VALUE read as JSON), e.g. branching/relpscost/maxreliable=1")
    args = ap.parse_args(argv)
    scip = {}
    for item in args.scip:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--scip takes KEY=VALUE, got {item!r}")
        try:
            scip[key] = json.loads(value)
        except json.JSONDecodeError:
            ap.error(f"--scip {key}: VALUE must be JSON (a number, true/false or a quoted "
                     f"string), got {value!r}")
    seeds = 2 if args.quick else args.seeds
    first = args.first_seed if args.first_seed is not None else int(time.time()) % 100000
    ok = True
    if not args.skip_paper:
        clock = "CPU" if args.cpu else "wall"
        print(f"paper n = {args.n}, FastCover+ cover, time limit {args.time:g} {clock} s, seeds "
              f"{first}..{first + seeds - 1} (--first-seed {first} repeats this run)")
        proven = 0
        for seed in range(first, first + seeds):
            job = {"kind": "paper", "n": args.n, "seed": seed, "time": args.time,
                   "cpu": args.cpu, "lkh": args.lkh, "scip": scip}
            r = run(HERE, job)
            old = run(args.old_tree, job) if args.old_tree else None
            proven += r["status"] == "OPTIMAL"
            print(line(f"seed {seed}", r, old), flush=True)
        print(f"proven {proven} of {seeds}")
        ok &= proven == seeds
    if not args.skip_tsplib:
        root = args.tsplib or (Path("/work/shared/data/tsplib")
                               if Path("/work/shared/data/tsplib").is_dir()
                               else HERE / "tests" / "data" / "tsplib")
        optima = {k: v for k, v in json.loads((root / "OPTIMA.json").read_text()).items()
                  if not k.startswith("_") and (root / f"{k}.tsp").exists()}
        names = sorted(optima, key=lambda k: int("".join(c for c in k if c.isdigit())))
        if args.quick:
            names = [k for k in names if int("".join(c for c in k if c.isdigit())) <= 130]
        print(f"TSPLIB from {root}, time limit {args.time:g} s")
        # one untimed solve per tree first: numba compiles (or loads its cache) on first use
        warm = {"kind": "tsplib", "path": str(root / f"{names[0]}.tsp"), "seed": 0, "time": 60}
        for tree in [HERE] + ([args.old_tree] if args.old_tree else []):
            run(tree, warm)
        tot_new = tot_old = cpu_new = cpu_old = 0.0
        for name in names:
            job = {"kind": "tsplib", "path": str(root / f"{name}.tsp"), "seed": 0,
                   "time": args.time, "cpu": args.cpu, "scip": scip}
            r = run(HERE, job)
            old = run(args.old_tree, job) if args.old_tree else None
            right = r["status"] == "OPTIMAL" and r["cost"] == optima[name]
            ok &= right
            tot_new += r["time"]
            tot_old += old["time"] if old else 0.0
            cpu_new += r["cpu"]
            cpu_old += old["cpu"] if old else 0.0
            print(line(name, r, old) + ("" if right else f"  WRONG (optimum {optima[name]})"),
                  flush=True)
        if args.old_tree:
            print(f"TSPLIB total: new {tot_new:.1f} s, old {tot_old:.1f} s, "
                  f"ratio {tot_old / tot_new:.2f}x; cpu new {cpu_new:.1f} s, old {cpu_old:.1f} s, "
                  f"ratio {cpu_old / cpu_new:.2f}x")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
