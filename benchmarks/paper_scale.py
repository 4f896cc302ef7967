"""The paper's experiment (section V) at scale: tourplan beside a networkx reference pipeline.

Run:  python benchmarks/paper_scale.py [--quick] [--seeds 10]

Part 1 (speed).  For n = 100, 200, ..., 1000 POIs and (B, C) in {8, 10} % x
{5, 7} %, the first valid seed from ``--first-seed`` (fresh by default, printed; one
whose tour the per-leg model can route) is
planned twice in the same process:

- ours: ``tp.plan(inst, preset="paper")`` (FastCover+, Christofides, per-leg routing on the
  station graph's all-pairs shortest paths);
- reference: the same algorithms built the obvious way: plain-Python
  FastCover+, ``networkx.approximation.christofides`` on a complete networkx
  graph, and ``networkx.astar_path`` with the Euclidean heuristic on a fresh
  ``G_e`` for every leg (the paper's Algorithm 3 as written).

It prints per-stage times, tour lengths and the speed ratio.  Target (issue 3):
the whole ``tp.plan`` at n = 1000 in <= 0.3 s and >= 20x faster.

Part 2 (quality).  At n = 200, the mean routed tour length over ``--seeds``
valid runs for each (B, C), for three pipelines (the paper's: FastCover+ and
Christofides; FastCover+ and local search; the proven-minimum ILP cover and
local search), beside the paper's figures (562.7, 529.9, 514.5, 513.5), and
the mean and largest ``max_between_charges / B`` of those per-leg tours
replayed under the battery model.
"""

from __future__ import annotations

import argparse
import math
import time
from itertools import count

import networkx as nx
import numpy as np
from tqdm import tqdm

import tourplan as tp
from tourplan.cover.grid import fastcover_plus_reference
from tourplan.geometry import distance_matrix

CONFIGS = [(8, 5), (8, 7), (10, 5), (10, 7)]
# the paper's pipeline, ours with a better tour, and ours with the proven-minimum cover too
PIPELINES = [("fastcover+", "christofides"), ("fastcover+", "local-search"),
             ("ilp", "local-search")]
PAPER_N200 = {(8, 5): 562.7, (8, 7): 529.9, (10, 5): 514.5, (10, 7): 513.5}


def reference_plan(inst: tp.Instance) -> dict:
    """The pipeline built the obvious way on networkx; returns stage times and lengths."""
    t0 = time.perf_counter()
    centres, _ = fastcover_plus_reference(inst.pois, inst.radius)
    t1 = time.perf_counter()
    pts = np.vstack([inst.start, centres])
    D = distance_matrix(pts)
    G = nx.complete_graph(len(pts))
    for i, j in G.edges:
        G.edges[i, j]["weight"] = D[i, j]
    cycle = nx.approximation.christofides(G, weight="weight")
    t2 = time.perf_counter()
    tour_len = float(sum(D[a, b] for a, b in zip(cycle[:-1], cycle[1:], strict=True)))
    # the tour must start at 0 for the legs, as ours does; rotate it
    k = cycle.index(0)
    cycle = cycle[k:-1] + cycle[:k] + [0]
    B = inst.budget
    length = 0.0
    for u, v in zip(cycle[:-1], cycle[1:], strict=True):
        xy = np.vstack([pts[u], pts[v], inst.stations])
        Ge = nx.Graph()
        Ge.add_nodes_from(range(len(xy)))
        Dl = distance_matrix(xy)
        a, b = np.nonzero(np.triu(Dl <= B, 1))
        Ge.add_weighted_edges_from(zip(a.tolist(), b.tolist(), Dl[a, b].tolist(), strict=True))
        try:
            path = nx.astar_path(Ge, 0, 1, weight="weight",
                                 heuristic=lambda p, q, xy=xy: math.dist(xy[p], xy[q]))
        except nx.NetworkXNoPath:
            raise tp.InfeasibleError(f"reference: leg {u} -> {v} cannot be routed") from None
        length += sum(Dl[p, q] for p, q in zip(path[:-1], path[1:], strict=True))
    t3 = time.perf_counter()
    return {"cover": t1 - t0, "tour": t2 - t1, "energy": t3 - t2, "total": t3 - t0,
            "tour_length": tour_len, "length": length, "locations": len(centres)}


def valid_seeds(n: int, budget: int, stations: int, want: int, start: int = 0,
                cover: str = "fastcover+", tour: str = "christofides"):
    """The first ``want`` seeds whose per-leg plan exists, with their plans."""
    out = []
    for seed in count(start):
        inst = tp.Instance.paper(n=n, budget_pct=budget, stations_pct=stations, seed=seed)
        try:
            out.append((seed, tp.plan(inst, cover=cover, tour=tour, preset="paper")))
        except tp.InfeasibleError:
            continue
        if len(out) == want:
            return out


def speed(ns, repeats: int, first_seed: int = 0) -> None:
    tp.plan(tp.Instance.paper(n=50, seed=0), preset="paper")  # load the compiled kernels
    rows = []
    for n in tqdm(ns, desc="speed: n"):
        for budget, stations in CONFIGS:
            ref, start = None, first_seed
            while ref is None:  # the first seed both pipelines can route (their tours differ)
                seed, _ = valid_seeds(n, budget, stations, 1, start=start)[0]
                inst = tp.Instance.paper(n=n, budget_pct=budget, stations_pct=stations, seed=seed)
                try:
                    ref = reference_plan(inst)
                except tp.InfeasibleError:
                    start = seed + 1
            runs = [tp.plan(inst, preset="paper") for _ in range(repeats)]
            ours = min(runs, key=lambda p: p.runtimes["total"])
            rows.append((n, budget, stations, seed, ours, ref))
    print("\n## Speed: tourplan vs the networkx reference pipeline (same process)\n")
    print("| n | B % | C % | seed | locations | ours cover / tour / energy / total (s) "
          "| reference cover / tour / energy / total (s) | ratio | our length | ref length |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n, b, c, seed, p, r in rows:
        rt = p.runtimes
        print(f"| {n} | {b} | {c} | {seed} | {len(p.locations)} | {rt['cover']:.4f} / "
              f"{rt['tour']:.4f} / {rt['energy']:.4f} / **{rt['total']:.4f}** | "
              f"{r['cover']:.3f} / {r['tour']:.3f} / {r['energy']:.3f} / **{r['total']:.3f}** | "
              f"{r['total'] / rt['total']:.0f}x | {p.length:.1f} | {r['length']:.1f} |")


def quality(n: int, seeds: int) -> None:
    print(f"\n## Tour lengths at n = {n}, mean of {seeds} valid runs (per-leg model)\n")
    print("| cover | tour | B % | C % | paper | ours (mean +- sd) | ours / paper | seeds tried "
          "| locations (mean) | max_between_charges / B: mean | largest |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    todo = [(pipe, b, c) for pipe in PIPELINES for b, c in CONFIGS]
    for (cover, tour), budget, stations in tqdm(todo, desc="quality"):
        found = valid_seeds(n, budget, stations, seeds, cover=cover, tour=tour)
        locations = np.mean([len(p.locations) for _, p in found])
        lengths = np.array([p.length for _, p in found])
        ratios = np.array([tp.simulate(p, "battery").max_between_charges / p.instance.budget
                           for _, p in found])
        paper = PAPER_N200.get((budget, stations)) if n == 200 else None
        rel = f"{lengths.mean() / paper:.3f}" if paper else "-"
        print(f"| {cover} | {tour} | {budget} | {stations} | {paper or '-'} | "
              f"{lengths.mean():.1f} +- {lengths.std(ddof=1) if seeds > 1 else 0:.1f} | {rel} | "
              f"{found[-1][0] + 1} | {locations:.1f} | "
              f"{ratios.mean():.1f} | {ratios.max():.1f} |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n in {100, 1000}, 3 seeds")
    ap.add_argument("--seeds", type=int, default=10, help="valid runs for the n = 200 table")
    ap.add_argument("--repeats", type=int, default=3, help="runs of ours (best time kept)")
    ap.add_argument("--part", choices=("all", "speed", "quality"), default="all")
    ap.add_argument("--first-seed", type=int, default=None,
                    help="speed: the first seed tried (default a fresh one, printed; 0 gives "
                         "the instances of earlier runs)")
    args = ap.parse_args(argv)
    ns = [100, 1000] if args.quick else list(range(100, 1001, 100))
    if args.part in ("all", "speed"):
        first = args.first_seed
        if first is None:
            first = int(np.random.SeedSequence().entropy % 100_000)
        print(f"speed: seeds from {first} (rerun with --first-seed {first})", flush=True)
        speed(ns, args.repeats, first)
    if args.part in ("all", "quality"):
        quality(200, 3 if args.quick else args.seeds)


if __name__ == "__main__":
    main()
