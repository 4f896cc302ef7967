"""Close-enough TSP benchmark: our whole-plan length beside the published best tours.

Runs, on each instance of ``BEST_KNOWN.json`` (Mennell's TSPLIB-based CETSP
instances), the default pipeline ``tp.plan(inst, energy="leg", time_limit=T, seed=0)``
(whose relocation stage is the close-enough TSP heuristic ``"cetsp"``,
:mod:`tourplan.relocation.close_enough`) and, with ``--old``, the previous row
for comparison: ``tp.plan(inst, cover=c, tour="local-search", relocate=True,
energy="leg", preset="paper")`` (the SOCP relocation) with the cover ``c`` each
of ``--covers`` (default FastCover+ and the ILP), keeping the shorter plan.
Every plan is checked with the simulator (every POI within the radius of a
stop, the leg model).  The
instance has no stations and a budget no plan reaches
(:func:`tourplan.cetsp.unbinding_budget`), so the plan's length is a CETSP
tour length and is comparable with the published ones.  Prints one row per
instance (ours, best known, ours / best known, proven optimum, ours /
optimum) and the mean and worst ratio.

Usage::

    python benchmarks/cetsp.py [--data DIR] [--time-limit S] [--only KEY,...] [--old]
                               [--seed N] [--json OUT]
    python benchmarks/cetsp.py --paper 10 [--time-limit S]   # n = 200, (B, C) = (10, 7) %

``--data`` defaults to ``../shared/data/cetsp`` beside the repository when it
exists, else the repository's ``tests/data/cetsp`` (two of the seven files).
``--time-limit`` is the limit of each ``tp.plan`` call (default 30 s).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import tourplan as tp
from tourplan.cetsp import read_best_known

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "cetsp"
SHIPPED = ROOT / "tests" / "data" / "cetsp"


def _default_data() -> Path:
    return SHARED if (SHARED / "BEST_KNOWN.json").is_file() else SHIPPED


def _checked(p, key, what):
    sim = tp.simulate(p)
    if not sim.feasible:
        raise AssertionError(f"{key} {what}: the simulator refuses the plan: {sim}")
    return p.length


def run(data: Path, time_limit: float, covers, only=None, old=False, seed=0):
    rows = []
    for bk in read_best_known(data / "BEST_KNOWN.json"):
        if only and bk.key not in only:
            continue
        path = data / bk.file
        if not path.is_file():
            print(f"# {bk.key}: {path} missing, skipped", file=sys.stderr)
            continue
        inst = tp.Instance.from_cetsp(path, bk.radius_factor)
        t0 = time.perf_counter()
        # the default pipeline: its relocation stage is the close-enough TSP heuristic
        p = tp.plan(inst, energy="leg", time_limit=time_limit, seed=seed)
        best = _checked(p, bk.key, "cetsp")
        seconds = time.perf_counter() - t0
        per_cover = {}
        for c in covers if old else ():
            q = tp.plan(inst, cover=c, tour="local-search", relocate=True, energy="leg",
                        time_limit=time_limit, seed=seed, preset="paper")
            per_cover[c] = _checked(q, bk.key, f"cover {c}")
        row = {"key": bk.key, "n": inst.n, "radius": inst.radius, "ours": best,
               "locations": len(p.locations), "old": min(per_cover.values(), default=None),
               "per_cover": per_cover, "best_known": bk.best_known,
               "ratio": best / bk.best_known, "proven_optimum": bk.proven_optimum,
               "ratio_opt": None if bk.proven_optimum is None else best / bk.proven_optimum,
               "seconds": seconds}
        rows.append(row)
        opt = "" if row["ratio_opt"] is None else f"{row['proven_optimum']:.3f} " \
                                                    f"({row['ratio_opt']:.5f})"
        was = "" if row["old"] is None else f"{row['old'] / bk.best_known:.4f}"
        print(f"| {bk.key} | {inst.n} | {best:.3f} | {bk.best_known:.3f} | "
              f"{row['ratio']:.4f} | {opt} | {was} | {seconds:.0f} |", flush=True)
    return rows


def paper(seeds: int, time_limit: float, b=10, c=7, n=200):
    """The paper's setup (n = 200, B = 10 %, C = 7 %, leg model): the first ``seeds`` seeds
    whose ILP cover + local-search tour routes, relocated with "cetsp" and with "socp"."""
    from itertools import count

    ours, old = [], []
    for seed in count():
        if len(ours) == seeds:
            break
        inst = tp.Instance.paper(n, b, c, seed)
        try:
            q = tp.plan(inst, cover="ilp", tour="local-search", energy="leg", preset="paper")
        except tp.InfeasibleError:
            continue
        t0 = time.perf_counter()
        p = tp.plan(inst, energy="leg", time_limit=time_limit, seed=0)  # the default
        secs = time.perf_counter() - t0
        r = tp.plan(inst, cover="ilp", tour="local-search", energy="leg", relocate="socp",
                    seed=0, preset="paper")
        ours.append(_checked(p, f"paper seed {seed}", "cetsp"))
        old.append(_checked(r, f"paper seed {seed}", "socp"))
        print(f"| {seed} | {q.length:.1f} | {old[-1]:.1f} | {ours[-1]:.1f} | {secs:.0f} |",
              flush=True)
    print(f"\nn = {n}, (B, C) = ({b}, {c}) %: mean over {seeds} routable seeds: "
          f"relocate='socp' {np.mean(old):.1f}, relocate='cetsp' {np.mean(ours):.1f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=None, help="directory with BEST_KNOWN.json "
                    "and the instance files (default ../shared/data/cetsp, else tests/data/cetsp)")
    ap.add_argument("--time-limit", type=float, default=30.0,
                    help="seconds of each tp.plan call (default 30)")
    ap.add_argument("--old", action="store_true", help="also run the SOCP relocation "
                    "(relocate=True) with each of --covers, the previous row")
    ap.add_argument("--seed", type=int, default=0, help="seed of every plan (default 0)")
    ap.add_argument("--covers", default="fastcover+,ilp", help="comma-separated cover methods")
    ap.add_argument("--only", default="", help="comma-separated BEST_KNOWN keys (default all)")
    ap.add_argument("--json", type=Path, default=None, help="write the rows as JSON here")
    ap.add_argument("--paper", type=int, default=0, metavar="SEEDS", help="instead, the "
                    "paper's n = 200, (B, C) = (10, 7) %% leg model on this many routable seeds")
    args = ap.parse_args(argv)
    if args.paper:
        print("| seed | ilp + local-search | relocate='socp' | relocate='cetsp' | s |")
        print("|---|---|---|---|---|")
        paper(args.paper, args.time_limit)
        return 0
    data = args.data or _default_data()
    covers = [c for c in args.covers.split(",") if c]
    only = {k for k in args.only.split(",") if k}
    print(f"# data {data}, relocate='cetsp'" + (f", old: covers {', '.join(covers)}"
                                                if args.old else "")
          + f", time limit {args.time_limit:g} s per plan, seed {args.seed}")
    print("| instance | n | ours | best known | ours / best | proven opt (ours / opt) "
          "| old / best | s |")
    print("|---|---|---|---|---|---|---|---|")
    rows = run(data, args.time_limit, covers, only, old=args.old, seed=args.seed)
    if rows:
        ratios = np.array([r["ratio"] for r in rows])
        opt = [r["ratio_opt"] for r in rows if r["ratio_opt"] is not None]
        print(f"\nours / best known: mean {ratios.mean():.4f}, worst {ratios.max():.4f} "
              f"({rows[int(ratios.argmax())]['key']}) over {len(rows)} instances")
        if opt:
            print(f"ours / proven optimum: mean {np.mean(opt):.5f}, worst {np.max(opt):.5f} "
                  f"over {len(opt)} instances")
        print(f"seconds per plan: worst {max(r['seconds'] for r in rows):.1f}")
        olds = [r["old"] / r["best_known"] for r in rows if r["old"] is not None]
        if olds:
            print(f"old (socp relocation) / best known: mean {np.mean(olds):.4f}, "
                  f"worst {np.max(olds):.4f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
