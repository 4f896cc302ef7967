"""The exact energy-constrained TSP (formulations.energy_tsp): how often and how fast it proves.

Part 1, small instances: ``m`` = 10, 15, 20, 25 service locations and ``k``
stations uniform in a 10 x 10 square, start at its centre, ``B`` = 5 (half
the side), so that a tour needs several charges.  Locations are drawn
uniformly among the points within ``0.45 B`` of a station or the start, so
that each can be served on its own in the battery model (uniform locations
make most instances trivially infeasible there).  Per model it reports the
share proven (optimal or infeasible), the mean and worst time, and how far
above the optimum these heuristics are:

- ``paper``: the paper's pipeline, Christofides order + per-leg routing
  (Algorithm 3), measured in the leg model; in the battery model its route
  is replayed and the share that is battery-feasible is reported.
- ``chr+dp``: the Christofides order with optimal charging stops for that
  order (the fixed-order label-setting DP), battery model.

Times are also given as a ratio to the exact Euclidean TSP
(``formulations.tsp.solve``) on the same points, run in the same process.

Part 2: the leg model on the paper's n = 200 instances (FastCover+ cover,
about 180 locations), and how far above it the paper pipeline is
(``cost / optimum - 1``; "gap" is kept for ``|cost - bound| / |cost|``).

Part 3 (``--many-stations SEEDS``): few locations among many stations, the exact battery
TSP over the POIs of paper instances with n = 4 and 8 POIs and 200 stations
(:func:`many_stations`).

Usage: ``python benchmarks/energy_exact.py [--quick] [--seeds N] [--sizes 10,15]
[--side 20 --budget 14] [--stations K] [--bstar F] [--models battery] [--first-seed S]
[--many-stations SEEDS [--many-sizes 4,8] [--cpu] [--no-station-bound]]``
(seeds are fresh from the clock unless given).  ``--stations K`` sets the number of
stations (default 5 for 10 locations, else 10); ``--bstar F`` then sets each
instance's budget to ``F`` times its fixed-location minimum budget
(``tp.min_budget(inst, locs, "battery")``), the locations drawn as above with the
``--budget`` value.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tourplan as tp  # noqa: E402
from formulations import energy_tsp, tsp  # noqa: E402
from formulations._energy_arcs import build_arcs, charge_order  # noqa: E402
from tourplan.energy.leg import route_legs  # noqa: E402
from tourplan.models import BATTERY, LEG  # noqa: E402

SIDE = 10.0
BUDGET = 0.5 * SIDE


def instance(m: int, k: int, seed: int):
    """Stations uniform, then locations uniform among the points a charge can serve alone."""
    rng = np.random.default_rng(seed)
    stations = rng.uniform(0, SIDE, (k, 2))
    start = np.array([SIDE / 2, SIDE / 2])
    charge = np.vstack([stations, start])
    locs = []
    while len(locs) < m:
        x = rng.uniform(0, SIDE, 2)
        if np.hypot(*(charge - x).T).min() <= 0.45 * BUDGET:
            locs.append(x)
    locs = np.array(locs)
    inst = tp.Instance(pois=locs, radius=0.01 * SIDE, budget=BUDGET, stations=stations,
                       start=start, name=f"m{m}-k{k}-s{seed}")
    return inst, locs


def replay(inst, locs, route, length, model):
    """The independent simulator on a route (its order is read off the route)."""
    return tp.simulate_route(inst, locs, None, route, length, model)


def small(sizes, seeds, time_limit, first=0, stations=None, bstar=None, models=(LEG, BATTERY)):
    budget = f"{bstar:g} x B* (fixed locations)" if bstar else f"{BUDGET:g}"
    print(f"## Small instances: {SIDE:g} x {SIDE:g} square, B = {budget}, "
          f"time limit {time_limit:g} s, seeds {first}..{first + seeds - 1}\n")
    print("| model | m | k | proven | optimal | infeasible | mean s | worst s | worst cpu s | "
          "x TSP time | charges | paper above opt | paper battery-ok | chr+dp above opt |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    # warm-up, untimed: the first call after an edit compiles the numba kernels (the DP's took
    # 6-7 s, which the first timed instance would otherwise carry)
    warm, warm_locs = instance(10, 5, first - 1)
    for model in models:
        energy_tsp.solve(warm, warm_locs, model, 30.0, seed=0)
    for m in sizes:
        k = stations if stations is not None else (5 if m == 10 else 10)
        rows = {model: [] for model in models}
        for seed in range(first, first + seeds):
            inst, locs = instance(m, k, seed)
            if bstar:
                need = tp.min_budget(inst, locs, "battery")
                inst = inst.replace(budget=bstar * need)
            points = np.vstack([inst.start, locs])
            t0 = time.perf_counter()
            tsp.solve(points, time_limit=60)
            t_tsp = time.perf_counter() - t0
            chris = tp.tour(points, method="christofides").order
            try:
                paper = route_legs(inst, points, chris)
            except tp.InfeasibleError:
                paper = None
            arcs = build_arcs(inst, points)
            dp = charge_order(arcs, chris)
            for model in models:
                cpu = time.process_time()
                res = energy_tsp.solve(inst, locs, model, time_limit, seed=seed)
                cpu = time.process_time() - cpu
                if res.route is not None:
                    sim = replay(inst, locs, res.route, res.cost, model)
                    assert sim.feasible, (inst.name, model, sim.problems)
                row = dict(status=res.status, time=res.runtime, cpu=cpu, ratio=res.runtime / t_tsp,
                           cost=res.cost, gap=res.gap)
                if res.status is tp.Status.OPTIMAL:
                    row["charges"] = int(res.route.mask(tp.route.Kind.STATION).sum())
                    if model is LEG and paper is not None:
                        row["paper_excess"] = paper.cost / res.cost - 1
                    if model is BATTERY:
                        if paper is not None:
                            ok = replay(inst, locs, paper.route, paper.cost, "battery").feasible
                            row["paper_ok"] = ok
                        if dp is not None:
                            row["dp_excess"] = dp[0] / res.cost - 1
                rows[model].append(row)
                print(f"  {inst.name} {model.name}: {res.summary()}", file=sys.stderr, flush=True)
        for model, rs in rows.items():
            st = [r["status"] for r in rs]
            proven = sum(s in (tp.Status.OPTIMAL, tp.Status.INFEASIBLE) for s in st)
            opt = sum(s is tp.Status.OPTIMAL for s in st)
            inf = sum(s is tp.Status.INFEASIBLE for s in st)
            times = np.array([r["time"] for r in rs])
            cpus = np.array([r["cpu"] for r in rs])
            ratio = np.array([r["ratio"] for r in rs])

            def mean(key, rs=rs):
                vals = [r[key] for r in rs if key in r]
                return f"{100 * np.mean(vals):.1f} %" if vals else "-"

            charges = [r["charges"] for r in rs if "charges" in r]
            ok = [r["paper_ok"] for r in rs if "paper_ok" in r]
            unproven = [r["gap"] for r in rs if r["status"] is tp.Status.TIME_LIMIT]
            note = f" (open gaps {', '.join(f'{100 * g:.2f} %' for g in unproven)})" \
                if unproven else ""
            print(f"| {model.name} | {m} | {k} | {proven}/{len(rs)}{note} | {opt} | {inf} | "
                  f"{times.mean():.2f} | {times.max():.2f} | {cpus.max():.2f} | "
                  f"{np.median(ratio):.1f} | "
                  f"{np.mean(charges) if charges else float('nan'):.1f} | "
                  f"{mean('paper_excess') if model is LEG else '-'} | "
                  f"{f'{sum(ok)}/{len(ok)}' if model is BATTERY and ok else '-'} | "
                  f"{mean('dp_excess') if model is BATTERY else '-'} |", flush=True)
    print()


def paper_scale(seeds, time_limit, first=0):
    print(f"## Leg model on the paper's instances (n = 200, B = 10 %, C = 7 %), "
          f"time limit {time_limit:g} s, seeds {first}..{first + seeds - 1}\n")
    print("| seed | locations | status | time s | optimum | bound | paper (Christofides + legs) | "
          "paper above opt | exact Euclidean TSP s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for seed in range(first, first + seeds):
        inst = tp.Instance.paper(200, 10, 7, seed)
        cover = tp.cover(inst.pois, inst.radius, method="fastcover+")
        locs = cover.centres
        points = np.vstack([inst.start, locs])
        chris = tp.tour(points, method="christofides").order
        try:
            paper = route_legs(inst, points, chris)
        except tp.InfeasibleError:
            paper = None  # the paper's order holds a leg that cannot be routed
        t0 = time.perf_counter()
        tsp.solve(points, time_limit=60)
        t_tsp = time.perf_counter() - t0
        res = energy_tsp.exact_leg(inst, points, chris, time_limit=time_limit)
        if res.route is not None:
            sim = replay(inst, locs, res.route, res.cost, "leg")
            assert sim.feasible, sim.problems
        opt = f"{res.cost:.2f}" if res.cost is not None else "-"
        bound = f"{res.bound:.2f}" if res.bound is not None else "-"
        if paper is None:
            paper_len, excess = "no route", "-"
        else:
            paper_len = f"{paper.cost:.2f}"
            excess = f"{100 * (paper.cost / res.cost - 1):.2f} %" if res.cost else "-"
        print(f"| {seed} | {len(locs)} | {res.status.value} | {res.runtime:.2f} | {opt} | "
              f"{bound} | {paper_len} | {excess} | {t_tsp:.2f} |", flush=True)
    print()


def many_stations(seeds, time_limit, first=0, sizes=(4, 8), stations_pct=8.0, cpu=False):
    """Part 3: few locations among many stations (the report's plan stage, issue 20): paper
    instances with ``n`` POIs, B = 35 %, 200 stations (8 %), the exact battery TSP over the
    POIs without a warm start.  Before the stations on no optimal route were left out, n = 4
    took 38-375 s (the flights' SCIP search over all 200 stations)."""
    import contextlib
    import io

    from tourplan.deadline import Deadline

    clock = "CPU" if cpu else "wall"
    print(f"## Few locations, many stations: paper n = {', '.join(map(str, sizes))}, B = 35 %, "
          f"C = {stations_pct:g} %, battery model, time limit {time_limit:g} {clock} s, seeds "
          f"{first}..{first + seeds - 1}\n")
    print("| n | seed | stations | searched | status | wall s | cpu s | length | bound |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n in sizes:
        for seed in range(first, first + seeds):
            inst = tp.Instance.paper(n, 35, stations_pct, seed)
            limit = Deadline(time_limit, clock=time.process_time) if cpu else time_limit
            buf = io.StringIO()
            t0, c0 = time.perf_counter(), time.process_time()
            with contextlib.redirect_stdout(buf):
                res = energy_tsp.solve(inst, inst.pois, "battery", limit, verbose=True)
            wall, cpu_s = time.perf_counter() - t0, time.process_time() - c0
            kept = [ln.split("] ")[1].split(" stations")[0] for ln in buf.getvalue().splitlines()
                    if " stations on some route" in ln]
            if res.route is not None:
                sim = replay(inst, inst.pois, res.route, res.cost, "battery")
                assert sim.feasible, sim.problems
            cost = f"{res.cost:.2f}" if res.cost is not None else "-"
            bound = f"{res.bound:.2f}" if res.bound is not None else "-"
            searched = kept[-1].split(" of ")[0] if kept else str(inst.k)
            print(f"| {n} | {seed} | {inst.k} | {searched} | {res.status.value} | {wall:.2f} | "
                  f"{cpu_s:.2f} | {cost} | {bound} |", flush=True)
    print()


def main(argv=None):
    global SIDE, BUDGET
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 seeds, sizes 10 and 15, 2 paper seeds")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--sizes", default=None, help="comma-separated location counts ('' for none)")
    ap.add_argument("--time-limit", type=float, default=120.0)
    ap.add_argument("--paper-seeds", type=int, default=None)
    ap.add_argument("--first-seed", type=int, default=None,
                    help="first seed (default: fresh from the clock, printed)")
    ap.add_argument("--side", type=float, default=SIDE, help="square side of the small instances")
    ap.add_argument("--budget", type=float, default=None,
                    help="B of the small instances (default: half the side)")
    ap.add_argument("--stations", type=int, default=None,
                    help="stations of the small instances (default 5 for 10 locations, else 10)")
    ap.add_argument("--bstar", type=float, default=None,
                    help="budget = this x the fixed-location minimum budget B* (battery)")
    ap.add_argument("--models", default="leg,battery", help="comma-separated: leg, battery")
    ap.add_argument("--many-stations", type=int, default=0, metavar="SEEDS",
                    help="part 3: paper n = 4 and 8 POIs among 200 stations, this many seeds")
    ap.add_argument("--many-sizes", default="4,8", help="part 3's POI counts")
    ap.add_argument("--cpu", action="store_true",
                    help="part 3's time limit in CPU seconds (time.process_time)")
    ap.add_argument("--no-station-bound", action="store_true",
                    help="search every station (energy_tsp._STATIONS = False: the code before)")
    args = ap.parse_args(argv)
    if args.no_station_bound:
        energy_tsp._STATIONS = False
    SIDE, BUDGET = args.side, args.budget if args.budget is not None else 0.5 * args.side
    first = args.first_seed if args.first_seed is not None else int(time.time()) % 100000
    print(f"seeds from {first} (--first-seed {first} repeats this run)\n")
    seeds = args.seeds or (3 if args.quick else 10)
    sizes = [int(s) for s in args.sizes.split(",") if s] if args.sizes is not None else (
        [10, 15] if args.quick else [10, 15, 20, 25])
    paper_seeds = args.paper_seeds if args.paper_seeds is not None else (2 if args.quick else 10)
    if sizes:
        models = [{"leg": LEG, "battery": BATTERY}[name] for name in args.models.split(",")]
        small(sizes, seeds, args.time_limit, first, args.stations, args.bstar, models)
    if paper_seeds:
        paper_scale(paper_seeds, 60.0, first)
    if args.many_stations:
        many_stations(args.many_stations, args.time_limit, first,
                      [int(x) for x in args.many_sizes.split(",") if x], cpu=args.cpu)


if __name__ == "__main__":
    main()
