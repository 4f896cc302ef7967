"""How far each cover heuristic is from the minimum number of disks (the exact ILP).

Run:  python benchmarks/cover_gap.py [--quick] [--seeds 10] [--first-seed S] [--time-limit T]
      [--setups paper,dense500,dense2000] [--solver scip|highs] [--ilp-only] [--cpu]
      [--threads K] [--out FILE]

Setups (r = 1, the paper's): ``paper`` -- POIs uniform in a 50 x 50 square for
n in {100, 200, 500, 1000}; ``dense500`` -- n = 500 in a 15 x 15 square;
``dense2000`` -- n = 2000 in a 30 x 30 square; ``--seeds`` instances each
(``tp.Instance.paper(n, seed=s, side=...)``, seeds ``S, S + 1, ...``: fresh
from the clock each run and printed, ``--first-seed S`` repeats a run).  For
every instance the script runs each heuristic and the exact ILP
(``disk_cover.solve`` with ``--solver``, under the setup's time limit) through
``tp.cover``, which checks coverage, and both lower bounds (``--ilp-only``
skips the heuristics and the bounds).  The reference is the proven optimum,
or, when the ILP stops on its time limit, the best bound (max of the ILP's
dual bound, the LP and the packing bound): ratios against it are then upper
estimates.

It prints, per setup and method, the mean and worst ratio of the method's
disk count to the reference and its mean and worst time, as a markdown table,
then the targets of the issue: paper n = 1000 and dense 500 in 15 x 15 proven
optimal in <= 10 s (their time limit), dense 2000 in 30 x 30 within 1 % (the
proven gap ``(cost - bound) / cost``) in 60 s.  ``--time-limit`` overrides the
setups' limits.  ``--quick`` is a smoke run (paper n = 100 and 200, dense 500,
2 seeds).  The ILP's time is reported both as wall-clock and as CPU time of this process
(``time.process_time``; a single-threaded ILP spends it no faster than wall time, so on a
loaded machine it is the fairer figure); ``--cpu`` gives the ILP a CPU-time deadline
(``Deadline(limit, clock=time.process_time)``) and judges the targets by CPU time.
``--threads K`` passes ``threads=K`` to the ILP (default: its own, two threads where two
cores are free for SCIP's wide-gap phase, see ``disk_cover.solve``; ``--threads 1`` is the
sequential path).  With two threads the process's CPU time counts both, so ``--cpu`` then
gives the search no more time than one thread had.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict

import numpy as np
from tqdm import tqdm

import tourplan as tp
from formulations import disk_cover
from tourplan.deadline import Deadline

HEURISTICS = ["fastcover", "fastcover+", "fastcover++", "liu-lu", "greedy"]
BOUNDS = ["lp", "packing"]


# name -> [(label, n, side, time limit, target)]; target: "proven" (optimal within the limit)
# or a proven gap
SETUPS = {
    "paper": [("paper 50x50", n, 50.0, 10.0, "proven" if n == 1000 else None)
              for n in (100, 200, 500, 1000)],
    "dense500": [("dense 15x15", 500, 15.0, 10.0, "proven")],
    "dense2000": [("dense 30x30", 2000, 30.0, 60.0, 0.01)],
}


def setups(quick: bool, names: list[str]) -> list[tuple[str, int, float, float, object]]:
    if quick:
        return [s for s in SETUPS["paper"] if s[1] <= 200] + SETUPS["dense500"]
    return [s for name in names for s in SETUPS[name]]


def run_instance(pts: np.ndarray, time_limit: float, solver: str, ilp_only: bool,
                 cpu: bool = False, threads: int | None = None) -> dict:
    out = {}
    for m in [] if ilp_only else HEURISTICS:
        res = tp.cover(pts, 1.0, method=m)
        out[m] = (res.cost, res.runtime)
    limit = Deadline(time_limit, clock=time.process_time) if cpu else time_limit
    t0, c0 = time.perf_counter(), time.process_time()
    # = disk_cover.solve; timed here too: the limit counts the whole call
    ilp = tp.cover(pts, 1.0, method="ilp", time_limit=limit, solver=solver, threads=threads)
    wall, secs = time.perf_counter() - t0, time.process_time() - c0
    out["ilp"] = (ilp.cost, secs if cpu else wall)
    out["_wall"], out["_cpu"] = wall, secs
    bounds = {}
    for b in [] if ilp_only else BOUNDS:
        t0 = time.perf_counter()
        bounds[b] = disk_cover.lower_bound(pts, 1.0, method=b)
        out[f"bound: {b}"] = (bounds[b], time.perf_counter() - t0)
    best = max([ilp.bound, *bounds.values()])
    if best > ilp.cost:
        raise SystemExit(f"a lower bound {best} exceeds the ILP cover {ilp.cost}")
    out["_ref"] = ilp.cost if ilp.status is tp.Status.OPTIMAL else best
    out["_proven"] = ilp.status is tp.Status.OPTIMAL
    out["_ilp_bound"] = ilp.bound
    out["_gap"] = (ilp.cost - best) / ilp.cost
    return out


def warm_up() -> None:
    """Compile (or load) every numba kernel so the first timed call is not a compile."""
    pts = np.random.default_rng(0).uniform(0, 6, (60, 2))
    for m in [*HEURISTICS, "ilp"]:
        tp.cover(pts, 1.0, method=m)
    for b in BOUNDS:
        disk_cover.lower_bound(pts, 1.0, method=b)


def table(results: dict, targets: dict, ilp_only: bool,
          cpu: bool = False) -> tuple[str, list[str]]:
    clock = "CPU" if cpu else "wall clock"
    lines = ["| setup | n | optimum proven | reference (mean) | method | mean ratio | worst ratio "
             "| mean time (ms) | worst time (ms) |",
             "|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for (name, n), runs in results.items():
        proven = sum(r["_proven"] for r in runs)
        ref = np.array([r["_ref"] for r in runs], float)
        first = True
        methods = ["ilp"] if ilp_only else [*HEURISTICS, "ilp", *(f"bound: {b}" for b in BOUNDS)]
        for m in methods:
            cost = np.array([r[m][0] for r in runs], float)
            secs = np.array([r[m][1] for r in runs], float)
            ratio = cost / ref
            worst = ratio.min() if m.startswith("bound") else ratio.max()
            head = (f"| {name} | {n} | {proven}/{len(runs)} | {ref.mean():.1f} "
                    if first else "| | | | ")
            lines.append(f"{head}| {m} | {ratio.mean():.3f} | {worst:.3f} "
                         f"| {1e3 * secs.mean():.1f} | {1e3 * secs.max():.1f} |")
            first = False
        ilp_t = np.array([r["ilp"][1] for r in runs])
        walls = np.array([r["_wall"] for r in runs])
        cpus = np.array([r["_cpu"] for r in runs])
        gaps = np.array([r["_gap"] for r in runs])
        seeds = ", ".join(str(r["_seed"]) for r in runs)
        covers = ", ".join(f"{r['ilp'][0]:g} / {r['_ref']:g}" for r in runs)
        line = (f"{name}, n = {n} (seeds {seeds}): ILP proven optimal on {proven}/{len(runs)}; "
                f"ILP wall time mean {walls.mean():.2f} s, max {walls.max():.2f} s; CPU time mean "
                f"{cpus.mean():.2f} s, max {cpus.max():.2f} s "
                f"(per seed {', '.join(f'{c:.2f}' for c in cpus)}); cover / bound "
                f"{covers}; proven gaps "
                f"{', '.join(f'{100 * g:.2f}' for g in gaps)} % (worst {100 * gaps.max():.2f} %)")
        target, limit = targets[(name, n)]
        if target == "proven":
            ok = proven == len(runs) and ilp_t.max() <= limit
            line += (f"; target proven <= {limit:g} s ({clock}): "
                     f"{'met' if ok else 'NOT met'}")
        elif target is not None:
            ok = gaps.max() <= target and ilp_t.max() <= limit + 1.0
            line += (f"; target gap <= {100 * target:g} % in {limit:g} s ({clock}): "
                     f"{'met' if ok else 'NOT met'}")
        notes.append(line)
    return "\n".join(lines), notes


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small smoke run")
    ap.add_argument("--seeds", type=int, default=None, help="instances per setup (default 10)")
    ap.add_argument("--first-seed", type=int, default=None,
                    help="first seed (default: fresh from the clock, printed)")
    ap.add_argument("--time-limit", type=float, default=None,
                    help="ILP seconds for every setup (default: each setup's own, 10 or 60)")
    ap.add_argument("--setups", default="paper,dense500,dense2000",
                    help=f"comma-separated, of: {', '.join(SETUPS)}")
    ap.add_argument("--solver", default="scip", choices=disk_cover.SOLVERS)
    ap.add_argument("--ilp-only", action="store_true", help="skip the heuristics and bounds")
    ap.add_argument("--cpu", action="store_true",
                    help="a CPU-time deadline for the ILP; targets judged by CPU time")
    ap.add_argument("--threads", type=int, default=None,
                    help="threads of the ILP (default: its own; 1: the sequential phases)")
    ap.add_argument("--out", default=None, help="also write the table to this file")
    args = ap.parse_args(argv)
    names = [x for x in args.setups.split(",") if x]
    bad = [x for x in names if x not in SETUPS]
    if bad:
        ap.error(f"unknown setup(s) {', '.join(bad)}; valid: {', '.join(SETUPS)}")
    seeds = args.seeds or (2 if args.quick else 10)
    first = args.first_seed if args.first_seed is not None else int(time.time()) % 100000
    print(f"seeds from {first} (--first-seed {first} repeats this run)\n")

    warm_up()
    results: dict = defaultdict(list)
    targets = {}
    t_all = time.perf_counter()
    for name, n, side, limit, target in tqdm(setups(args.quick, names), desc="setups",
                                             file=sys.stderr):
        limit = args.time_limit or limit
        targets[(name, n)] = (target, limit)
        for seed in tqdm(range(first, first + seeds), desc=f"{name} n={n}", leave=False,
                         file=sys.stderr):
            pts = tp.Instance.paper(n=n, seed=seed, side=side).pois
            run = run_instance(pts, limit, args.solver, args.ilp_only, args.cpu, args.threads)
            run["_seed"] = seed
            results[(name, n)].append(run)
    md, notes = table(results, targets, args.ilp_only, args.cpu)
    limits = ", ".join(f"{name} n={n}: {lim:g} s" for (name, n), (_, lim) in targets.items())
    header = (f"r = 1; {seeds} seeds per setup from {first} (tp.Instance.paper POIs); ILP solver "
              f"{args.solver} (threads {args.threads or 'default'}), time limits {limits} "
              f"({'CPU' if args.cpu else 'wall clock'}); "
              f"ratio = disks / optimum (or / best bound "
              f"when not proven; for bounds, bound / reference and 'worst' is the smallest)")
    print(header)
    print()
    print(md)
    print()
    for line in notes:
        print("- " + line)
    print(f"\ntotal {time.perf_counter() - t_all:.0f} s")
    if args.out:
        with open(args.out, "w") as f:
            f.write(header + "\n\n" + md + "\n\n" + "\n".join("- " + s for s in notes) + "\n")


if __name__ == "__main__":
    main()
