"""battery-search (order and charging together) against fixed orders and an OR-Tools peer.

For every instance (the ``fastcover+`` cover of the paper's setup, or small
random instances whose points are the locations), one row per method:

- ``battery(ls)``: optimal charging stops (``energy="battery"``) on the
  local-search order (the pipeline's default tour), the reference of every ratio;
- ``battery(tsp)``: optimal stops on the best Euclidean order
  (``formulations.tsp.solve``, proven optimal unless its time limit stops it);
- ``bsearch(ls)``, ``bsearch(tsp)``: ``energy="battery-search"`` started from
  those orders (``--rounds`` kicks); ``bsearch(ls,0)`` the descent alone (no kicks);
- ``ortools``: an OR-Tools routing model with a fuel dimension (below), warm
  started from the ``battery(ls)`` route and given ``--ortools-factor`` times
  the time battery-search used on that instance (at least 1 s); ``ortools-cold``
  the same model and time from its own first solution (parallel cheapest
  insertion, the strategy that found one most often in a trial);
- ``exact``: ``formulations.energy_tsp.solve(..., model="battery")`` when that
  module is importable (small instances only), else skipped with a message;
  ``--exact-tree DIR`` runs it in a subprocess on another code tree instead.
  The gap line is ``(bsearch(ls) - exact) / exact`` over the proven optima.

The OR-Tools peer: nodes are the start, the locations and ``--copies``
copies of every station (optional nodes, a disjunction each with penalty 0);
arc costs are distances scaled to integers; a "fuel" dimension with transit
``-ceil(d * scale)`` (negative: the charge left falls by the distance) and
cumul in ``[0, U]``; the start's cumul is fixed to ``U``; the slack (energy
added on leaving a node) is fixed to 0 at locations and bounded by ``U -
cumul`` at stations, so a station refills to at most ``U``.  Distances are
rounded up in the fuel dimension, so every route it returns is feasible in
the real model; each is replayed with ``tp.simulate`` and counted only when
feasible.

Columns: ``len/ref`` mean length over ``battery(ls)`` (lower is better),
``best`` how many instances the method has the shortest plan of the row set
(ties count for all), ``t (s)`` mean time, ``t/ref`` mean time over the time of
``battery(ls)`` in the same run, ``ok`` instances with a plan.

Usage::

    PYTHONPATH=. python benchmarks/battery_search.py            # paper rows (n = 200) + small rows
    PYTHONPATH=. python benchmarks/battery_search.py --quick    # fewer seeds
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import time

import numpy as np

import tourplan as tp
from tourplan.energy.battery import route_battery
from tourplan.energy.battery_search import battery_search
from tourplan.energy.budget import diagnose, min_budget
from tourplan.route import Kind, Route


class _Plan:
    """What simulate() reads."""

    def __init__(self, inst, points, route):
        self.instance, self.locations, self.route = inst, points[1:], route
        self.length, self.energy_model = route.length, "battery"


def flies(inst, points, route) -> bool:
    return tp.simulate(_Plan(inst, points, route), "battery").feasible


# --- the OR-Tools peer ------------------------------------------------------------------

def ortools_fuel(inst, points, time_limit: float, copies: int = 2, initial=None,
                 first: str = "PATH_CHEAPEST_ARC"):
    """Shortest battery-feasible route by OR-Tools routing with a fuel dimension.

    Returns ``(length, route)`` or ``(inf, None)`` when it finds no solution."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    m1 = len(points)
    k = inst.k
    U = inst.usable_budget
    nodes = np.vstack([points] + [inst.stations] * copies)
    station_of = np.r_[np.full(m1, -1), np.tile(np.arange(k), copies)]
    D = np.hypot(*(nodes[:, None, :] - nodes[None, :, :]).transpose(2, 0, 1))
    scale = 1e6 / U
    cost = np.rint(D * scale).astype(np.int64)
    fuel = np.ceil(D * scale).astype(np.int64)
    cap = int(math.floor(U * scale))
    n = len(nodes)
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    cost_l, fuel_l = cost.tolist(), fuel.tolist()

    def arc(i, j):
        return cost_l[manager.IndexToNode(i)][manager.IndexToNode(j)]

    def burn(i, j):
        return -fuel_l[manager.IndexToNode(i)][manager.IndexToNode(j)]

    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitCallback(arc))
    routing.AddDimension(routing.RegisterTransitCallback(burn), cap, cap, False, "fuel")
    dim = routing.GetDimensionOrDie("fuel")
    solver = routing.solver()
    dim.CumulVar(routing.Start(0)).SetValue(cap)
    for v in range(1, n):
        idx = manager.NodeToIndex(v)
        if station_of[v] < 0:
            dim.SlackVar(idx).SetValue(0)
        else:
            routing.AddDisjunction([idx], 0)
            solver.Add(dim.CumulVar(idx) + dim.SlackVar(idx) <= cap)
    dim.SlackVar(routing.Start(0)).SetValue(0)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy, first)
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    params.time_limit.FromMilliseconds(int(1000 * time_limit))
    sol = None
    if initial is not None:
        routing.CloseModelWithParameters(params)
        init = routing.ReadAssignmentFromRoutes([initial], True)
        if init is not None:
            sol = routing.SolveFromAssignmentWithParameters(init, params)
    if sol is None:
        sol = routing.SolveWithParameters(params)
    if sol is None:
        return np.inf, None
    wps = []
    i = routing.Start(0)
    while True:
        v = manager.IndexToNode(i)
        if v == 0:
            wps.append((Kind.START, 0, *points[0]))
        elif station_of[v] < 0:
            wps.append((Kind.SERVICE, v - 1, *points[v]))
        else:
            wps.append((Kind.STATION, int(station_of[v]), *inst.stations[station_of[v]]))
        if routing.IsEnd(i):
            break
        i = sol.Value(routing.NextVar(i))
    route = Route.from_waypoints(wps)
    return route.length, route


def ortools_initial(inst, points, route, copies: int):
    """Our route as an OR-Tools route (node ids), or None when a station is used more
    often than it has copies."""
    m1 = len(points)
    used = np.zeros(inst.k, int)
    out = []
    for w in route:
        if w.kind is Kind.SERVICE:
            out.append(int(w.index) + 1)
        elif w.kind is Kind.STATION:
            c = int(w.index)
            if used[c] >= copies:
                return None
            out.append(m1 + used[c] * inst.k + c)
            used[c] += 1
    return out


# --- the instances ----------------------------------------------------------------------

def paper_instances(seeds, rows):
    for n, b, c in rows:
        for seed in seeds:
            inst = tp.Instance.paper(n, b, c, seed)
            pts = np.vstack([inst.start, tp.cover(inst.pois, inst.radius).centres])
            if diagnose(inst, pts[1:], "battery"):
                continue  # some location cannot be served: no plan in any order
            yield f"paper n={n} B={b}% C={c}%", inst, pts


def small_instances(seeds, m=15, ks=(5, 10), charges=(3.0, 5.0)):
    """m random locations in a 10 x 10 square, s at its centre, k stations; the budget is
    the optimal Euclidean tour ``L*`` over each of ``charges`` (so several charges are
    needed), raised to 1.05 x the minimum budget (``tp.min_budget``) when that is larger."""
    from formulations import tsp

    for k, ch in itertools.product(ks, charges):
        for seed in seeds:
            rng = np.random.default_rng(seed)
            pts = np.vstack([[5.0, 5.0], rng.uniform(0, 10, size=(m, 2))])
            st = rng.uniform(0, 10, size=(k, 2))
            L = tsp.solve(pts, time_limit=10).cost
            inst = tp.Instance(pois=pts[1:], radius=1e-3, budget=L / ch, stations=st,
                               start=pts[0])
            need = min_budget(inst, pts[1:], "battery")
            if need > inst.budget / 1.05:
                inst = dataclasses.replace(inst, budget=1.05 * need)
            yield f"small m={m} k={k} L*/B={ch:g}", inst, pts


# --- the exact optimum -------------------------------------------------------------------

_EXACT_CHILD = """
import json, sys, time
import numpy as np
import tourplan as tp
from formulations import energy_tsp
d = json.load(sys.stdin)
inst = tp.Instance(pois=d["pts"][1:], radius=1e-3, budget=d["budget"], stations=d["st"],
                   start=d["pts"][0])
t = time.perf_counter()
r = energy_tsp.solve(inst, np.array(d["pts"][1:]), model="battery", time_limit=d["tl"])
print(json.dumps({"cost": r.cost, "status": r.status.name, "t": time.perf_counter() - t}))
"""


class _Exact:
    def __init__(self, cost, status):
        self.cost, self.status = cost, status


def exact(inst, pts, args):
    """``energy_tsp.solve`` here, or in a subprocess on the code tree ``--exact-tree``."""
    if args.exact_tree is None:
        from formulations import energy_tsp

        t = time.perf_counter()
        r = energy_tsp.solve(inst, pts[1:], model="battery", time_limit=args.exact_time)
        return (r if r.status.has_solution else None), time.perf_counter() - t
    import json
    import os
    import subprocess
    import sys

    data = json.dumps({"pts": pts.tolist(), "st": inst.stations.tolist(),
                       "budget": inst.budget, "tl": args.exact_time})
    env = dict(os.environ, PYTHONPATH=args.exact_tree)
    out = subprocess.run([sys.executable, "-c", _EXACT_CHILD], input=data, text=True,
                         capture_output=True, env=env, cwd=args.exact_tree, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    if r["cost"] is None:
        return None, r["t"]
    return _Exact(r["cost"], tp.Status[r["status"]]), r["t"]


# --- one instance -----------------------------------------------------------------------

def run(label, inst, pts, args, stats):
    from formulations import tsp

    ls_order = tp.tour(pts, method="local-search").order
    tsp_order = tsp.solve(pts, time_limit=args.tsp_time).order
    row = {}

    def timed(fn):
        t = time.perf_counter()
        try:
            res = fn()
        except tp.InfeasibleError:
            res = None
        return res, time.perf_counter() - t

    ref, tref = timed(lambda: route_battery(inst, pts, ls_order))
    row["battery(ls)"] = (ref, tref)
    row["battery(tsp)"] = timed(lambda: route_battery(inst, pts, tsp_order))
    bs, tbs = timed(lambda: battery_search(inst, pts, ls_order, seed=0,
                                           max_rounds=args.rounds))
    row["bsearch(ls)"] = (bs, tbs)
    row["bsearch(ls,0)"] = timed(lambda: battery_search(inst, pts, ls_order, seed=0,
                                                        max_rounds=0))
    row["bsearch(tsp)"] = timed(lambda: battery_search(inst, pts, tsp_order, seed=0,
                                                       max_rounds=args.rounds))
    for name, (res, _) in row.items():
        if res is not None:
            assert flies(inst, pts, res.route), (label, name)
    init = ortools_initial(inst, pts, ref.route, args.copies) if ref is not None else None
    budget = max(1.0, args.ortools_factor * tbs)
    t = time.perf_counter()
    olen, oroute = ortools_fuel(inst, pts, budget, args.copies, init)
    to = time.perf_counter() - t
    if oroute is not None and not flies(inst, pts, oroute):
        print(f"  {label}: OR-Tools route rejected by simulate")
        olen, oroute = np.inf, None

    t = time.perf_counter()
    clen, croute = ortools_fuel(inst, pts, budget, args.copies, None,
                                "PARALLEL_CHEAPEST_INSERTION")
    tc = time.perf_counter() - t
    if croute is not None and not flies(inst, pts, croute):
        print(f"  {label}: OR-Tools (cold) route rejected by simulate")
        croute = None

    class _R:
        def __init__(self, cost):
            self.cost = cost

    row["ortools"] = (_R(olen) if oroute is not None else None, to)
    row["ortools-cold"] = (_R(clen) if croute is not None else None, tc)
    if args.exact and label.startswith("small"):
        row["exact"] = exact(inst, pts, args)
    st = stats.setdefault(label, {})
    if "exact" in row and row["exact"][0] is not None and bs is not None:
        ex = row["exact"][0]
        if ex.status is tp.Status.OPTIMAL:
            st.setdefault("_gap", []).append((bs.cost - ex.cost) / ex.cost)
    if ref is None:
        st.setdefault("_noref", []).append(bs is not None)
        return
    lens = {k: (r.cost if r is not None else np.inf) for k, (r, _) in row.items()}
    best = min(lens.values())
    for k, (r, tm) in row.items():
        s = st.setdefault(k, {"ratio": [], "best": 0, "t": [], "tr": [], "ok": 0, "n": 0})
        s["n"] += 1
        s["t"].append(tm)
        s["tr"].append(tm / max(tref, 1e-9))
        if r is not None:
            s["ok"] += 1
            s["ratio"].append(r.cost / ref.cost)
            s["best"] += int(r.cost <= best * (1 + 1e-9))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds per row")
    ap.add_argument("--seeds", type=int, default=6, help="seeds per paper row")
    ap.add_argument("--small-seeds", type=int, default=10, help="seeds per small row")
    ap.add_argument("--rounds", type=int, default=30, help="battery-search max_rounds")
    ap.add_argument("--copies", type=int, default=2, help="OR-Tools copies per station")
    ap.add_argument("--ortools-factor", type=float, default=2.0,
                    help="OR-Tools time = this x battery-search's time (>= 1 s)")
    ap.add_argument("--tsp-time", type=float, default=20.0, help="exact TSP time limit")
    ap.add_argument("--no-exact", dest="exact", action="store_false")
    ap.add_argument("--exact-time", type=float, default=60.0)
    ap.add_argument("--exact-tree", default=None,
                    help="run energy_tsp in a subprocess on this code tree (e.g. an export "
                         "of a branch where it exists)")
    ap.add_argument("--part", choices=["paper", "small", "all"], default="all")
    args = ap.parse_args()
    if args.quick:
        args.seeds = args.small_seeds = 2
    # compile the kernels outside the timings
    warm = tp.Instance.paper(30, 25, 7, 0)
    wp = np.vstack([warm.start, tp.cover(warm.pois, warm.radius).centres])
    try:
        battery_search(warm, wp, np.r_[0, np.arange(1, len(wp)), 0], max_rounds=1)
    except tp.InfeasibleError:
        pass
    stats: dict = {}
    if args.exact and args.exact_tree is None:
        try:
            from formulations import energy_tsp  # noqa: F401
        except ImportError:
            print("formulations.energy_tsp is not importable: the gap to the exact optimum "
                  "is skipped")
            args.exact = False
    gen = []
    if args.part in ("paper", "all"):
        rows = [(200, b, c) for b in (15, 20) for c in (5, 7)]
        gen.append(paper_instances(range(args.seeds), rows))
    if args.part in ("small", "all"):
        gen.append(small_instances(range(args.small_seeds)))
    for g in gen:
        for label, inst, pts in g:
            run(label, inst, pts, args, stats)
    print(f"\n{'instances':30s} {'method':13s} {'ok':>6s} {'len/ref':>8s} {'best':>5s} "
          f"{'t (s)':>8s} {'t/ref':>9s}")
    for label, st in stats.items():
        for k, s in st.items():
            if k.startswith("_"):
                continue
            r = f"{np.mean(s['ratio']):.4f}" if s["ratio"] else "-"
            print(f"{label:30s} {k:13s} {s['ok']:>3d}/{s['n']:<2d} {r:>8s} {s['best']:>5d} "
                  f"{np.mean(s['t']):8.3f} {np.mean(s['tr']):9.1f}")
        if "_noref" in st:
            nr = st["_noref"]
            print(f"{label:30s} + {len(nr)} instance(s) where the ls order has no charging plan"
                  f" (not in the rows above): bsearch(ls) found a plan on {sum(nr)}")
        if "_gap" in st:
            g = np.array(st["_gap"])
            print(f"{label:30s} bsearch(ls) gap to exact optimum: mean "
                  f"{100 * abs(g.mean()):.2f} %, max {100 * g.max():.2f} % over {len(g)} "
                  f"proven optima (all instances with one)")


if __name__ == "__main__":
    main()
