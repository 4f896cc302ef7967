"""The free-location smallest budget in the battery model without depot charging: how often
it is proven, how often the first and last flights carry three or more POIs (case (b)), and
what it costs.

Run:  python benchmarks/free_budget.py [--uniform 200] [--clustered 100] [--base N] [--quick]

Fresh seeds each run (the base is printed; ``--base`` repeats a set).  Two families:

- ``uniform``: 2-15 POIs uniform in a 30 x 30 square, 0-5 stations, ``r`` 0.5-3, reserve
  0, 0.1 or 0.2, start anywhere in the square;
- ``clustered``: 3-12 POIs, most near ``s = (0, 0)`` and the rest near 1-3 stations 12-20
  away (where the first and last flights must carry several POIs), ``r`` 0.5-1.5.

For each instance: ``free_sorties`` (CPU seconds, single-threaded), whether its value is
proven (and if not, why), how many POIs ride on the first and last flights, and whether its
plan flies at ``B* (1 + 1e-9)`` with ``energy="battery"`` and fails at ``0.999 B*``.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np

import tourplan as tp
from tourplan.energy.free_budget import MinBudgetUnproven, free_sorties
from tourplan.simulate import simulate_route


def uniform(seed: int) -> tp.Instance:
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(2, 16)), int(rng.integers(0, 6))
    return tp.Instance(pois=rng.uniform(0, 30, (n, 2)), radius=float(rng.uniform(0.5, 3)),
                       budget=10.0, stations=rng.uniform(0, 30, (k, 2)).reshape(-1, 2),
                       start=rng.uniform(0, 30, 2), reserve=float(rng.choice([0, 0.1, 0.2])))


def clustered(seed: int) -> tp.Instance:
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(3, 13)), int(rng.integers(1, 4))
    ang = rng.uniform(-0.6, 0.6, k)
    S = rng.uniform(12, 20, (k, 1)) * np.c_[np.cos(ang), np.sin(ang)]
    near = int(rng.integers(3, n + 1))
    P = np.vstack([rng.uniform(-4, 8, (near, 2)) * [1, 0.6],
                   S[rng.integers(0, k, n - near)] + rng.uniform(-3, 3, (n - near, 2))])
    return tp.Instance(pois=P, radius=float(rng.uniform(0.5, 1.5)), budget=10.0, stations=S,
                       start=[0.0, 0.0], reserve=float(rng.choice([0.0, 0.1])))


def flies(inst, so, B) -> bool:
    at = inst.replace(budget=B)
    try:
        res = tp.ENERGY_METHODS.call("battery", at, np.vstack([at.start, so.points]), so.order)
    except tp.InfeasibleError:
        return False
    order = so.order if res.order is None else res.order
    return simulate_route(at, so.points, order, res.route, res.cost, model="battery",
                          assignment=so.assignment).feasible


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--uniform", type=int, default=200)
    ap.add_argument("--clustered", type=int, default=100)
    ap.add_argument("--base", type=int, default=None, help="first seed (default: fresh)")
    ap.add_argument("--quick", action="store_true", help="20 instances of each family")
    a = ap.parse_args()
    base = int(np.random.default_rng().integers(10**6)) if a.base is None else a.base
    sizes = (20, 20) if a.quick else (a.uniform, a.clustered)
    print(f"base seed {base} (rerun: --base {base})")
    print("| family | instances | proven | case (b) wins | flies at B* | fails at 0.999 B* "
          "| CPU s mean / max | unproven because |")
    print("|---|---|---|---|---|---|---|---|")
    for (name, make), count in zip((("uniform", uniform), ("clustered", clustered)), sizes,
                                   strict=True):
        why, cpu = collections.Counter(), []
        proven = case_b = fly = fail = 0
        for seed in range(base, base + count):
            inst = make(seed).replace(depot_charges=False)
            t = time.process_time()
            try:
                so = free_sorties(inst, "battery")
            except MinBudgetUnproven as exc:
                cpu.append(time.process_time() - t)
                why[exc.reason] += 1
                continue
            cpu.append(time.process_time() - t)
            if so.exact:
                proven += 1
            else:
                why[so.reason] += 1
            if not np.isfinite(so.budget):
                continue
            on = int(((so.pairs[:, 0] == 0) ^ (so.pairs[:, 1] == 0)).sum())
            case_b += so.exact and on >= 3
            fly += flies(inst, so, so.budget * (1 + 1e-9))
            fail += not flies(inst, so, 0.999 * so.budget)
        reasons = "; ".join(f"{r} x {c}" for r, c in why.items()) or "-"
        print(f"| {name} | {count} | {proven} | {case_b} | {fly} | {fail} | "
              f"{np.mean(cpu):.3f} / {max(cpu):.3f} | {reasons} |")


if __name__ == "__main__":
    main()
