"""Close-enough TSP benchmark: our whole-plan length beside the published best tours.

Runs, on each instance of ``BEST_KNOWN.json`` (Mennell's TSPLIB-based CETSP
instances), ``tp.plan(inst, cover=c, tour="local-search", relocate=True,
energy="leg", preset="paper")`` with the cover ``c`` each of ``--covers`` (default FastCover+
and the ILP) and keeps the shorter plan, after checking it with the
simulator (every POI within the radius of a stop, the leg model).  The
instance has no stations and a budget no plan reaches
(:func:`tourplan.cetsp.unbinding_budget`), so the plan's length is a CETSP
tour length and is comparable with the published ones.  Prints one row per
instance (ours, best known, ours / best known, proven optimum, ours /
optimum) and the mean and worst ratio.

Usage::

    python benchmarks/cetsp.py [--data DIR] [--time-limit S] [--only KEY,...] [--json OUT]

``--data`` defaults to ``../shared/data/cetsp`` beside the repository when it
exists, else the repository's ``tests/data/cetsp`` (two of the seven files).
``--time-limit`` is the limit of each ``tp.plan`` call (one per cover).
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


def run(data: Path, time_limit: float, covers, only=None):
    rows = []
    for bk in read_best_known(data / "BEST_KNOWN.json"):
        if only and bk.key not in only:
            continue
        path = data / bk.file
        if not path.is_file():
            print(f"# {bk.key}: {path} missing, skipped", file=sys.stderr)
            continue
        inst = tp.Instance.from_cetsp(path, bk.radius_factor)
        best, best_cover, t0 = None, None, time.perf_counter()
        per_cover = {}
        for c in covers:
            p = tp.plan(inst, cover=c, tour="local-search", relocate=True, energy="leg",
                        time_limit=time_limit, seed=0, preset="paper")
            sim = tp.simulate(p)
            if not sim.feasible:
                raise AssertionError(f"{bk.key} cover {c}: the simulator refuses the plan: {sim}")
            per_cover[c] = p.length
            if best is None or p.length < best:
                best, best_cover = p.length, c
        row = {"key": bk.key, "n": inst.n, "radius": inst.radius, "ours": best,
               "cover": best_cover, "per_cover": per_cover, "best_known": bk.best_known,
               "ratio": best / bk.best_known, "proven_optimum": bk.proven_optimum,
               "ratio_opt": None if bk.proven_optimum is None else best / bk.proven_optimum,
               "seconds": time.perf_counter() - t0}
        rows.append(row)
        opt = "" if row["ratio_opt"] is None else f"{row['proven_optimum']:.3f} " \
                                                    f"({row['ratio_opt']:.4f})"
        print(f"| {bk.key} | {inst.n} | {best:.3f} ({best_cover}) | {bk.best_known:.3f} | "
              f"{row['ratio']:.4f} | {opt} | {row['seconds']:.0f} |", flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=None, help="directory with BEST_KNOWN.json "
                    "and the instance files (default ../shared/data/cetsp, else tests/data/cetsp)")
    ap.add_argument("--time-limit", type=float, default=10.0,
                    help="seconds of each tp.plan call, one per cover (default 10)")
    ap.add_argument("--covers", default="fastcover+,ilp", help="comma-separated cover methods")
    ap.add_argument("--only", default="", help="comma-separated BEST_KNOWN keys (default all)")
    ap.add_argument("--json", type=Path, default=None, help="write the rows as JSON here")
    args = ap.parse_args(argv)
    data = args.data or _default_data()
    covers = [c for c in args.covers.split(",") if c]
    only = {k for k in args.only.split(",") if k}
    print(f"# data {data}, covers {', '.join(covers)}, time limit {args.time_limit:g} s per plan")
    print("| instance | n | ours (cover) | best known | ours / best | proven opt (ours / opt) "
          "| s |")
    print("|---|---|---|---|---|---|---|")
    rows = run(data, args.time_limit, covers, only)
    if rows:
        ratios = np.array([r["ratio"] for r in rows])
        opt = [r["ratio_opt"] for r in rows if r["ratio_opt"] is not None]
        print(f"\nours / best known: mean {ratios.mean():.4f}, worst {ratios.max():.4f} "
              f"({rows[int(ratios.argmax())]['key']}) over {len(rows)} instances")
        if opt:
            print(f"ours / proven optimum: mean {np.mean(opt):.4f}, worst {np.max(opt):.4f} "
                  f"over {len(opt)} instances")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
