"""Christofides at scale: the Delaunay tree and sparse matching against the dense path.

Run:  python benchmarks/christofides_scale.py [--sizes 600 6000 20000] [--dense-max 1000]
      [--seed SEED]

For each ``m`` it draws ``m`` uniform points in a square of side ``sqrt(m / 0.25)`` (a fresh
seed each run, printed), runs ``christofides(None, points=...)`` (no distance matrix: the
Delaunay spanning tree, the exact matching up to ``EXACT_MATCHING_LIMIT`` odd vertices, the
sparse blocked matching beyond) and, for ``m <= --dense-max``, the dense path as it was
(``christofides(D)``: Prim on the matrix, the exact matching on the odd vertices' complete
graph; O(m^3): 192 s at 6,084 locations).  It prints time, peak traced memory (tracemalloc:
numpy and Python objects; rustworkx's own allocations are not traced) and the process's
peak RSS so far, the tour length, and the ratios to the dense path; the spanning-tree
columns time the Delaunay tree against Prim on the matrix (for ``m <= --tree-max``) and
check that their weights agree.
"""

from __future__ import annotations

import argparse
import resource
import time
import tracemalloc

import numpy as np

from tourplan.geometry import distance_matrix
from tourplan.tour import christofides as C


def measured(fn):
    tracemalloc.start()
    t0 = time.perf_counter()
    out = fn()
    elapsed = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return out, elapsed, peak


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[600, 6000, 20000])
    ap.add_argument("--dense-max", type=int, default=1000,
                    help="largest m for the dense path (6000 takes minutes)")
    ap.add_argument("--tree-max", type=int, default=6000,
                    help="largest m for Prim on the matrix (m^2 doubles)")
    ap.add_argument("--seed", type=int, default=None, help="default: a fresh one, printed")
    args = ap.parse_args(argv)
    seed = int(np.random.SeedSequence().entropy % 2**32) if args.seed is None else args.seed
    print(f"seed {seed}; EXACT_MATCHING_LIMIT {C.EXACT_MATCHING_LIMIT}, "
          f"MATCHING_BLOCK {C.MATCHING_BLOCK}, k {C.MATCHING_NEIGHBOURS}")
    rng = np.random.default_rng(seed)
    warm = rng.uniform(0, 10, (50, 2))
    C.christofides(None, points=warm)  # load the compiled kernels before timing
    C.christofides(distance_matrix(warm))
    print("| m | odd | matching | time (s) | traced MiB | peak RSS MiB | length | "
          "dense time (s) | dense traced MiB | time ratio | length ratio | "
          "Delaunay tree (s) | dense Prim (s) | same tree weight |")
    print("|" + "---|" * 14)
    for m in args.sizes:
        pts = rng.uniform(0, np.sqrt(m / 0.25), (m, 2))
        tree, t_tree, _ = measured(lambda p=pts: C.delaunay_spanning_tree(p))
        odd = int((np.bincount(tree.ravel(), minlength=m) % 2).sum())
        kind = "exact" if odd <= C.EXACT_MATCHING_LIMIT else "sparse"
        res, t_new, mem_new = measured(lambda p=pts: C.christofides(None, points=p))
        rss = rss_mib()
        dense = ["-"] * 4
        if m <= args.dense_max:
            D = distance_matrix(pts)
            ref, t_old, mem_old = measured(lambda D=D: C.christofides(D))
            dense = [f"{t_old:.2f}", f"{mem_old:.0f}", f"{t_old / t_new:.1f}x",
                     f"{res.cost / ref.cost:.4f}"]
        prim = ["-", "-"]
        if m <= args.tree_max:
            D = distance_matrix(pts)
            t0 = time.perf_counter()
            ptree = C.spanning_tree(D)
            t_prim = time.perf_counter() - t0
            same = np.isclose(D[ptree[:, 0], ptree[:, 1]].sum(), D[tree[:, 0], tree[:, 1]].sum(),
                              rtol=1e-12)
            prim = [f"{t_prim:.2f}", str(bool(same))]
            del D
        print(f"| {m} | {odd} | {kind} | {t_new:.2f} | {mem_new:.0f} | {rss:.0f} | "
              f"{res.cost:.1f} | " + " | ".join(dense) + f" | {t_tree:.3f} | "
              + " | ".join(prim) + " |", flush=True)


if __name__ == "__main__":
    main()
