"""The battery model on the paper's setup: feasibility, minimum budgets, optimal stops, frvcpy.

For every (n, B %, C %) and seed, on the ``fastcover+`` cover:

- whether a plan exists in each model (``min_budget(model) <= B``), and ``B* / B``;
- the battery length (optimal charging stops, ``energy="battery"``) of the
  paper's order (Christofides) and of the local-search order, when that order
  admits one, against the leg-model length of the same order, with times;
- ``frvcpy`` (the published exact fixed-route vehicle charging solver, a peer
  only: imported here, never by the library) on the same routes: the time
  ratio and the length difference (ours must never be longer).

frvcpy's objective is travel plus charging time with piecewise-linear
charging; to make it our model, time = energy = distance, the energy
capacity is the usable budget ``(1 - reserve) B``, and a station charges
0 -> full in ``1e-9`` time units (one linear piece), so its optimum is our
length up to ``1e-9`` per stop.  frvcpy may charge partially; with free
charging that never changes the length.

Usage::

    PYTHONPATH=. python benchmarks/battery.py    # the full table (minutes: frvcpy is slow)
    PYTHONPATH=. python benchmarks/battery.py --quick          # n = 200 only, 3 seeds
    PYTHONPATH=. python benchmarks/battery.py --frvcpy-max 3   # frvcpy on 3 seeds per row
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tourplan as tp
from tourplan.energy.battery import BatteryContext, route_battery
from tourplan.energy.budget import MinBudgetUnproven, min_budget

CHARGE_TIME = 1e-9


def frvcpy_instance(inst, points):
    """The instance dict frvcpy reads: node 0 the start, then locations, then stations."""
    nodes = np.vstack([points, inst.stations])
    D = np.hypot(*(nodes[:, None, :] - nodes[None, :, :]).transpose(2, 0, 1))
    m1 = len(points)
    U = inst.usable_budget
    return {
        "max_q": U,
        "t_max": 1e12,
        "energy_matrix": D.tolist(),
        "time_matrix": D.tolist(),
        "process_times": [0.0] * len(nodes),
        "breakpoints_by_type": [{"cs_type": "instant", "time": [0.0, CHARGE_TIME],
                                 "charge": [0.0, U]}],
        "css": [{"node_id": m1 + c, "cs_type": "instant"} for c in range(inst.k)],
    }


def run_frvcpy(instance, order, U):
    from frvcpy.solver import Solver

    t0 = time.perf_counter()
    solver = Solver(instance, [int(i) for i in order], U)
    obj, _route = solver.solve()
    return float(obj), time.perf_counter() - t0


def timed(fn, *args, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return out, best


def one(n, bpct, cpct, seed, frv: bool, station_at_s: bool = False):
    inst = tp.Instance.paper(n=n, budget_pct=bpct, stations_pct=cpct, seed=seed)
    if station_at_s:
        # frvcpy asks every node to be left with the energy to reach its nearest station
        # (solver._compute_min_soc_at_departure), s included; with a station at s that
        # rule is implied by ours, so both solve the same problem
        inst = inst.replace(stations=np.vstack([inst.stations, inst.start]))
    cov = tp.cover(inst.pois, inst.radius, method="fastcover+")
    pts = np.vstack([inst.start, cov.centres])
    row = {"m": len(cov.centres)}
    for model in tp.MODELS:
        try:
            row[f"B*_{model}"] = min_budget(inst, cov.centres, model) / inst.budget
        except MinBudgetUnproven as err:
            row[f"B*_{model}"] = np.nan
            row[f"B*_{model}_range"] = (err.lower / inst.budget, err.upper / inst.budget)
    for name, method in (("paper", "christofides"), ("ls", "local-search")):
        order = tp.tour(pts, method=method, seed=0).order
        try:
            leg = tp.ENERGY_METHODS.resolve("leg")[1](inst, pts, order).cost
        except tp.InfeasibleError:
            leg = np.nan
        # ours from scratch: charge-node graph, distances, DP (what frvcpy's solve() does)
        cost, t_dp = timed(lambda o: BatteryContext(inst, pts).cost(o), order)
        row[f"{name}_leg"] = leg
        row[f"{name}_bat"] = cost
        row[f"{name}_t_dp"] = t_dp
        if np.isfinite(cost):
            # a feasible order proves a plan exists: min_budget must agree
            assert not row["B*_battery"] > 1 + 1e-9, (n, bpct, cpct, seed)
            res, t_full = timed(route_battery, inst, pts, order)
            row[f"{name}_t_full"] = t_full
            assert tp.simulate(_plan(inst, cov, order, res), "battery").feasible
        if frv:
            fobj, t_f = run_frvcpy(frvcpy_instance(inst, pts), order, inst.usable_budget)
            row[f"{name}_frv"] = fobj
            row[f"{name}_t_frv"] = t_f
    return row


def _plan(inst, cov, order, res):
    return tp.Plan(instance=inst, locations=cov.centres, order=order, route=res.route,
                   length=res.cost, energy_model="battery", cover=cov,
                   tour=tp.TourResult(cost=0.0, order=order), energy=res, runtimes={})


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--station-at-s", action="store_true",
                    help="add a station at s (frvcpy's model and ours then coincide)")
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--budgets", type=float, nargs="+", default=None,
                    help="B %% values (with C = 7 %%) instead of the default grid")
    ap.add_argument("--frvcpy-max", type=int, default=1,
                    help="seeds per row whose two routes frvcpy solves (it is slow)")
    args = ap.parse_args()
    sizes = args.sizes or ((200,) if args.quick else (200, 1000))
    configs = [(b, c) for b in (8, 10) for c in (5, 7)] + [(15, 7), (20, 7), (25, 7)]
    if args.budgets:
        configs = [(b, 7) for b in args.budgets]
    # warm the compiled kernels so no row pays for compilation
    one(30, 20, 7, 0, False)
    print("| n | B % | C % | seeds | m | leg feasible | battery feasible | B*/B leg | "
          "B*/B battery | paper order: battery ok, bat/leg | ls order: battery ok, bat/leg | "
          "DP ms (ls) | frvcpy routes, ratio t_frv/t_dp, max (ours - frvcpy) |")
    print("|---" * 13 + "|")
    for n in sizes:
        seeds = args.seeds or (3 if args.quick else (8 if n == 200 else 3))
        for bpct, cpct in configs:
            rows = []
            frv_left = args.frvcpy_max
            for seed in range(seeds):
                # frvcpy on the first seed (whatever it is) and on the first seeds whose
                # routes admit a plan (where the lengths can be compared)
                row = one(n, bpct, cpct, seed, False, args.station_at_s)
                if frv_left > 0 and (seed == 0 or np.isfinite(row["paper_bat"])
                                     or np.isfinite(row["ls_bat"])):
                    row = one(n, bpct, cpct, seed, True, args.station_at_s)
                    frv_left -= seed > 0 or np.isfinite(row["paper_bat"]) or np.isfinite(
                        row["ls_bat"])
                rows.append(row)
            print(_line(n, bpct, cpct, rows), flush=True)


def _line(n, bpct, cpct, rows):
    def mean(key):
        v = np.array([r[key] for r in rows if key in r], float)
        v = v[np.isfinite(v)]
        return f"{v.mean():.2f}" if len(v) else "-"

    leg_ok = sum(r["B*_leg"] <= 1 + 1e-12 for r in rows if np.isfinite(r["B*_leg"]))
    bat_ok = sum(r["B*_battery"] <= 1 + 1e-12 for r in rows)
    parts = []
    for name in ("paper", "ls"):
        ok = [r for r in rows if np.isfinite(r[f"{name}_bat"])]
        ratio = [r[f"{name}_bat"] / r[f"{name}_leg"] for r in ok if np.isfinite(r[f"{name}_leg"])]
        parts.append(f"{len(ok)}/{len(rows)}, " + (f"{np.mean(ratio):.3f}" if ratio else "-"))
    t_dp = np.mean([r["ls_t_dp"] for r in rows]) * 1e3
    frv = [(r[f"{nm}_t_frv"] / r[f"{nm}_t_dp"], r[f"{nm}_bat"], r[f"{nm}_frv"])
           for r in rows for nm in ("paper", "ls") if f"{nm}_frv" in r]
    if frv:
        ratios = [f[0] for f in frv]
        diffs = [f[1] - f[2] for f in frv if np.isfinite(f[1]) and np.isfinite(f[2])]
        agree_inf = all(np.isfinite(f[1]) == np.isfinite(f[2]) for f in frv)
        worst = f"{max(diffs):+.3g} ({len(diffs)} feasible)" if diffs else "all infeasible"
        fcol = (f"{len(frv)}, {min(ratios):.0f}-{max(ratios):.0f}x, {worst}"
                + ("" if agree_inf else " (feasibility differs!)"))
    else:
        fcol = "-"
    return (f"| {n} | {bpct} | {cpct} | {len(rows)} | {mean('m')} | {leg_ok}/{len(rows)} | "
            f"{bat_ok}/{len(rows)} | {mean('B*_leg')} | {mean('B*_battery')} | {parts[0]} | "
            f"{parts[1]} | {t_dp:.2f} | {fcol} |")


if __name__ == "__main__":
    main()
