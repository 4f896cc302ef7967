"""How far whole plans are from the best possible plan: plan length / whole-plan bound.

Run:  python benchmarks/plan_bound.py [--quick] [--seeds 3] [--first-seed N]

For n = 20, 50 and the paper's n = 200 (section V: B = 10 %, C = 7 % of the
field, ``tp.Instance.paper``), fresh seeds each run (printed; pass
``--first-seed`` to repeat one), two pipelines in the leg model:

- ``paper``: FastCover+, Christofides, per-leg routing (the paper's Algorithm
  4, ``preset="paper"``, today's default);
- ``relocate + LS``: FastCover+, local search, relocation (the coming default).

A seed is used when both pipelines route it.  For each it prints the plan
lengths, the bound of :func:`formulations.plan_bound.lower_bound` (a number no
plan beats, whatever its locations) and the ratios length / bound, then the
means per n.  Also the free-location budget ``B*`` (``tp.min_budget(...,
locations="free")``, battery model) beside the fixed-location one (FastCover+),
and the tightness of the bound on tiny instances (n = 3..6, no energy limit):
bound / the whole problem's optimum over fine candidate locations (each POI's
centre and 64 points of its circle, the exact generalised TSP over them).
Last, the battery model at 1.1 x the free ``B*`` (no battery plan exists at
B = 10 %): battery-search with relocation against the battery bound (which
adds the charging detours) and the leg bound.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import tourplan as tp
from formulations.plan_bound import _gtsp, lower_bound
from tourplan.geometry import distance_matrix

PIPELINES = {
    "paper": dict(cover="fastcover+", tour="christofides", energy="leg"),
    "relocate + LS": dict(cover="fastcover+", tour="local-search", energy="leg",
                          relocate=True),
}


def run(ns, seeds: int, first: int, time_limit: float) -> None:
    print(f"first seed {first} (fresh; --first-seed {first} repeats it), B = 10 %, C = 7 %, "
          f"bound time limit {time_limit:g} s\n")
    print("| n | seed | bound | bound s | " + " | ".join(
        f"{k} length | {k} / bound" for k in PIPELINES) + " |")
    print("|---|---|---|---|" + "---|---|" * len(PIPELINES))
    summary = {}
    for n in ns:
        got, seed = 0, first
        while got < seeds and seed < first + 50 * seeds:
            inst = tp.Instance.paper(n=n, budget_pct=10, stations_pct=7, seed=seed)
            seed += 1
            try:
                plans = {k: tp.plan(inst, **opts) for k, opts in PIPELINES.items()}
            except tp.InfeasibleError:
                continue
            t0 = time.perf_counter()
            b = lower_bound(inst, model="leg", time_limit=time_limit)
            tb = time.perf_counter() - t0
            for k, p in plans.items():
                assert b.value <= p.length * (1 + 1e-9), (k, b.value, p.length)
                summary.setdefault((n, k), []).append(p.length / b.value)
            print(f"| {n} | {seed - 1} | {b.value:.2f} | {tb:.2f} | " + " | ".join(
                f"{p.length:.2f} | {p.length / b.value:.3f}" for p in plans.values()) + " |",
                flush=True)
            got += 1
    print("\n| n | " + " | ".join(f"{k}: mean length / bound" for k in PIPELINES) + " |")
    print("|---|" + "---|" * len(PIPELINES))
    for n in ns:
        print(f"| {n} | " + " | ".join(
            f"{statistics.mean(summary[(n, k)]):.3f} ({len(summary[(n, k)])} seeds)"
            if summary.get((n, k)) else "-" for k in PIPELINES) + " |")


def budgets(n: int, first: int, count: int) -> None:
    print(f"\n## Smallest battery budget, fixed (FastCover+) vs free locations, n = {n}\n")
    print("| seed | B | fixed B* | free B* | free / fixed | free s |")
    print("|---|---|---|---|---|---|")
    for seed in range(first, first + count):
        inst = tp.Instance.paper(n=n, budget_pct=10, stations_pct=7, seed=seed)
        b = {}
        t0 = time.perf_counter()
        b = tp.energy.budget.budgets(inst, model="battery")
        dt = time.perf_counter() - t0
        fx, fr = b["fixed"], b["free"]
        ratio = (f"{fr['upper'] / fx['upper']:.3f}" if fx["upper"] and np.isfinite(fx["upper"])
                 else "-")
        print(f"| {seed} | {inst.budget:.4g} | {fx['text']} | {fr['text']} | {ratio} | "
              f"{dt:.2f} |", flush=True)


def brute_optimum(inst, cells: int = 64) -> float:
    """Shortest closed tour from s through one candidate per POI (centre, ``cells`` circle
    points), exactly: an upper bound on the whole optimum, within ~r (pi / cells)^2 per POI."""
    a = 2 * np.pi * np.arange(cells) / cells
    ring = np.vstack([[0.0, 0.0], inst.radius * np.c_[np.cos(a), np.sin(a)]])
    pts = (inst.pois[:, None, :] + ring[None]).reshape(-1, 2)
    cl = np.repeat(np.arange(inst.n), len(ring)).astype(np.int64)
    return float(_gtsp(np.hypot(*(pts - inst.start).T), distance_matrix(pts), cl, inst.n))


def tightness(first: int, count: int) -> None:
    print(f"\n## Tightness on tiny instances (n = 3..6, field 12 x 12, r in [0.5, 2], no energy "
          f"limit), {count} instances from seed {first}\n")
    rows = []
    for seed in range(first, first + count):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(3, 7))
        inst = tp.Instance(pois=rng.uniform(0, 12, (n, 2)), radius=float(rng.uniform(0.5, 2)),
                           budget=1e3, start=rng.uniform(0, 12, 2))
        rows.append(lower_bound(inst, "leg").value / brute_optimum(inst))
    print(f"bound / optimum: mean {statistics.mean(rows):.3f}, min {min(rows):.3f}, "
          f"max {max(rows):.3f}")


def battery(ns, first: int, seeds: int, time_limit: float) -> None:
    print("\n## Battery model at 1.1 x the free-location B* (B = 10 % is below it), "
          "FastCover+ + local search + relocation + battery-search\n")
    print("| n | seed | B | plan length | battery bound | leg bound | plan / battery bound |")
    print("|---|---|---|---|---|---|---|")
    for n in ns:
        for seed in range(first, first + seeds):
            inst = tp.Instance.paper(n=n, budget_pct=10, stations_pct=7, seed=seed)
            try:
                at = inst.replace(budget=1.1 * tp.min_budget(inst, model="battery",
                                                             locations="free"))
                p = tp.plan(at, cover="fastcover+", tour="local-search",
                            energy="battery-search", relocate=True)
            except (tp.InfeasibleError, tp.MinBudgetUnproven) as exc:
                print(f"| {n} | {seed} | - | {type(exc).__name__} | - | - | - |")
                continue
            bb = lower_bound(at, model="battery", time_limit=time_limit).value
            bl = lower_bound(at, model="leg", time_limit=time_limit).value
            assert bb <= p.length * (1 + 1e-9)
            print(f"| {n} | {seed} | {at.budget:.4g} | {p.length:.2f} | {bb:.2f} | {bl:.2f} | "
                  f"{p.length / bb:.3f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n = 20, 50 only, one seed each")
    ap.add_argument("--seeds", type=int, default=3, help="routable seeds per n")
    ap.add_argument("--first-seed", type=int, default=None, help="default: fresh (printed)")
    ap.add_argument("--time-limit", type=float, default=20.0, help="seconds per bound")
    args = ap.parse_args()
    first = args.first_seed if args.first_seed is not None else int(
        np.random.default_rng().integers(0, 10**6))
    ns = (20, 50) if args.quick else (20, 50, 200)
    run(ns, 1 if args.quick else args.seeds, first, args.time_limit)
    budgets(200, first, 1 if args.quick else 3)
    tightness(first, 5 if args.quick else 30)
    battery(ns, first, 1 if args.quick else 2, args.time_limit)


if __name__ == "__main__":
    main()
