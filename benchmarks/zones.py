"""What no-fly zones cost in planning time (issue 17, item 3).

Run:  python benchmarks/zones.py [--runs 3] [--n 1000] [--seed S] [--quick] [--defaults]

For each run a fresh seed (printed) draws the paper's setup (n POIs in the
50 x 50 square, r = 1, B = 10 % of the diagonal, C = 7 % stations) and ten
no-fly zones of twenty vertices each (star-shaped polygons of radius 2 to 4,
random centres, buffer 0.2); stations inside a zone and POIs that no point
outside the zones serves are dropped from both instances, so the two
instances differ only by the zones.  Both are planned with the same explicit
pipeline (``cover="fastcover+", tour="local-search", energy="leg"``, seed 0)
and the wall time of ``tp.plan`` is compared: the ratio zones / no zones
(target <= 3 at n = 1000; a seed whose plan is infeasible in the leg
model, with or without zones, is skipped and said so); ``--defaults`` runs
the default preset in the leg model instead (``tp.plan(inst, model="leg")``: at
the paper's budget its battery model has no plan).  Each time is the best of two calls on a fresh
copy of the instance (so the zones' cached visibility rows are not reused),
after one warm-up plan that compiles the numba kernels.  The lengths of both
plans and the number of bend points are printed too, and every plan with
zones is replayed by the simulator (no segment enters a zone).  The two
lengths come from heuristics on different covers (centres moved out of the
zones), so the plan with zones can come out a little shorter; the tests
compare exact tours on the same locations, where it never is.
"""

from __future__ import annotations

import argparse
import secrets
import time

import numpy as np

import tourplan as tp
from tourplan.zones import Zones

PIPELINE = dict(cover="fastcover+", tour="local-search", energy="leg", seed=0)


def star(rng, centre, radius, k=20) -> np.ndarray:
    """A star-shaped polygon of ``k`` vertices around ``centre``."""
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    rad = radius * rng.uniform(0.55, 1.0, k)
    return centre + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])


def case(n: int, seed: int, zones: int = 10, vertices: int = 20, buffer: float = 0.2):
    base = tp.Instance.paper(n, 10, 7, seed)
    rng = np.random.default_rng(seed + 1)
    polys = []
    while len(polys) < zones:
        c = rng.uniform(-22, 22, size=2)
        if np.hypot(*c) < 6:  # keep the start (the origin) clear
            continue
        polys.append(star(rng, c, rng.uniform(2, 4), vertices))
    z = Zones(polys, buffer)
    keep = np.setdiff1d(np.arange(base.n), z.unseen(base.pois, base.radius))
    plain = tp.Instance(pois=base.pois[keep], radius=base.radius, budget=base.budget,
                        stations=base.stations[~z.inside(base.stations)], name=base.name)
    return plain, polys


def timed(make, repeat: int = 2):
    best, out = np.inf, None
    for _ in range(repeat):
        inst = make()
        t = time.perf_counter()
        out = tp.plan(inst, **PIPELINE)
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=None, help="first seed (default: fresh)")
    ap.add_argument("--quick", action="store_true", help="n = 300, one run")
    ap.add_argument("--defaults", action="store_true", help="the default preset (leg model)")
    args = ap.parse_args()
    if args.defaults:
        # the default preset, in the leg model: at the paper's budget its battery model has
        # no plan (the paper's B is a per-leg budget)
        PIPELINE.clear()
        PIPELINE.update(model="leg", seed=0)
    n, runs = (300, 1) if args.quick else (args.n, args.runs)
    first = secrets.randbelow(10**6) if args.seed is None else args.seed
    print(f"n = {n}, 10 zones x 20 vertices, buffer 0.2; seeds from {first}, "
          f"{'default methods' if args.defaults else PIPELINE}")
    warm, _ = case(60, 0)
    tp.plan(warm, **PIPELINE)
    tp.plan(warm.replace(zones=_[:2], zone_buffer=0.2), **PIPELINE)
    ratios = []
    print(f"{'seed':>8} {'n':>5} {'k':>4} {'plain s':>8} {'zones s':>8} {'ratio':>6} "
          f"{'plain len':>10} {'zones len':>10} {'bends':>6}")
    seed = first - 1
    while len(ratios) < runs:
        seed += 1
        plain, polys = case(n, seed)
        try:
            t0, p0 = timed(lambda plain=plain: plain.replace(name=plain.name))
            t1, p1 = timed(lambda plain=plain, polys=polys: plain.replace(zones=polys,
                                                                          zone_buffer=0.2))
        except tp.InfeasibleError as exc:  # a location no chain of stations reaches
            print(f"{seed:>8} skipped: {str(exc)[:70]}")
            continue
        sim = tp.simulate(p1)
        assert sim.feasible and sim.verified["zones"], sim.problems
        bends = int(p1.route.mask(tp.Kind.VIA).sum())
        ratios.append(t1 / t0)
        print(f"{seed:>8} {plain.n:>5} {plain.k:>4} {t0:>8.2f} {t1:>8.2f} {t1 / t0:>6.2f} "
              f"{p0.length:>10.1f} {p1.length:>10.1f} {bends:>6}")
    print(f"ratio zones / no zones: mean {np.mean(ratios):.2f}, max {np.max(ratios):.2f} "
          f"(target <= 3)")


if __name__ == "__main__":
    main()
