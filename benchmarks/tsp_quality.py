"""Tour quality and time against the Held-Karp bound, beside OR-Tools and networkx.

Instances: the paper's setup (``Instance.paper``, n = 200 and 1000 POIs,
their FastCover+ locations plus the start, Euclidean distances) and TSPLIB
EUC_2D files (TSPLIB distances, nint of Euclidean) from ``tests/data/tsplib``
and, when present, ``/work/shared/data/tsplib``.

For each instance the Held-Karp bound (subtour LP) is computed once and every
method's length is reported as a percentage above it.  networkx's
``christofides`` and OR-Tools (descent to a local optimum; guided local
search with a time limit) are measured in the same run.  The exact solver
runs with a time limit on the smaller instances.

Beside LKH (``--lkh``, issue 19): LKH-2 through ``elkai`` (the ``bench`` extra; never a
library dependency) in the same run, on

- ``--lkh-instances`` (10) paper instances with n = 1000 POIs (600-630 FastCover+
  locations plus the start), fresh seeds each run (printed; ``--first-seed`` repeats
  a run): local-search's length / LKH's and its time per instance (wall and CPU), and
  the mean (target: <= LKH + 0.2 % in <= 1 s CPU per tour, judged by CPU time);
- 5,000 and 50,000 uniform random locations: local-search's length against LKH
  where LKH finishes within ``--lkh-timeout`` seconds (one run, a few trials), else
  against the Beardwood-Halton-Hammersley estimate ``0.7124 sqrt(m A)``; time and
  peak memory (``ru_maxrss`` of a fresh process, and tracemalloc's peak) of the tour.

LKH gets the coordinates scaled so its integer EUC_2D lengths are 10^6 across the
square (rounding below 10^-6 of the side); lengths are recomputed in floats.

Usage::

    python benchmarks/tsp_quality.py            # full run
    python benchmarks/tsp_quality.py --quick    # smoke run: one small instance of each kind
    python benchmarks/tsp_quality.py --lkh      # beside LKH only (about 15 minutes)
    python benchmarks/tsp_quality.py --lkh --quick   # 2 paper instances and 5,000 only
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import resource
import secrets
import sys
import time
import tracemalloc
from pathlib import Path

import networkx as nx
import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import tourplan as tp  # noqa: E402
from formulations import tsp  # noqa: E402
from tourplan.tour import TOUR_METHODS, distances, tour, tour_length  # noqa: E402
from tourplan.tour.base import check_tour, rotate_to_zero  # noqa: E402
from tourplan.tsplib import read_tsplib  # noqa: E402

TSPLIB_DIRS = [ROOT / "tests" / "data" / "tsplib", Path("/work/shared/data/tsplib")]


def paper_instance(n: int, seed: int):
    inst = tp.Instance.paper(n=n, budget_pct=10, stations_pct=7, seed=seed)
    X = np.vstack([inst.start, tp.cover(inst.pois, inst.radius).centres])
    return f"paper n={n} s={seed}", X, "euclidean", None


def tsplib_instances(names=None):
    seen = {}
    optima = {}
    for d in TSPLIB_DIRS:
        if not d.is_dir():
            continue
        if (d / "OPTIMA.json").exists():
            optima.update({k: v for k, v in json.loads((d / "OPTIMA.json").read_text()).items()
                           if not k.startswith("_")})
        for f in sorted(d.glob("*.tsp")):
            seen.setdefault(f.stem, f)
    out = []
    for name, f in sorted(seen.items(), key=lambda kv: (read_dim(kv[1]), kv[0])):
        if names is not None and name not in names:
            continue
        points, _, meta = read_tsplib(f)
        if meta["metric"] != "tsplib":
            continue
        out.append((name, points, "tsplib", optima.get(name)))
    return out


def read_dim(path: Path) -> int:
    for line in path.read_text().splitlines():
        if line.upper().startswith("DIMENSION"):
            return int(line.split(":")[1])
    return 0


def nx_christofides(D: np.ndarray):
    m = len(D)
    G = nx.Graph()
    iu, ju = np.triu_indices(m, 1)
    G.add_weighted_edges_from(zip(iu.tolist(), ju.tolist(), D[iu, ju].tolist(), strict=True))
    t0 = time.perf_counter()
    cycle = nx.approximation.christofides(G, weight="weight")
    elapsed = time.perf_counter() - t0
    order = rotate_to_zero(cycle[:-1])
    check_tour(order, m, "networkx christofides")
    return tour_length(D, order), elapsed


def run_instance(name, X, metric, optimum, cfg, bar):
    D, _ = distances(X, metric)
    m = len(D)
    rows = []

    def add(method, cost, secs, note=""):
        rows.append(dict(instance=name, m=m, method=method, cost=cost, time=secs, note=note))

    bar.set_postfix_str(f"{name}: held-karp")
    t0 = time.perf_counter()
    hk = tsp.lower_bound(X, "held-karp", metric=metric)
    add("bound: held-karp LP", hk, time.perf_counter() - t0)
    bar.set_postfix_str(f"{name}: one-tree")
    t0 = time.perf_counter()
    add("bound: one-tree", tsp.lower_bound(X, "one-tree", metric=metric),
        time.perf_counter() - t0)

    for method, opts, label in [
        ("christofides", {}, "christofides (tourplan)"),
        ("greedy", {}, "greedy"),
        ("2-opt", {}, "2-opt (greedy start)"),
        ("or-opt", {}, "or-opt (greedy start)"),
        ("local-search", {"kicks": 0}, "local-search descent (kicks=0)"),
        ("local-search", {"kicks": 0, "start": "christofides"},
         "local-search descent (kicks=0, christofides start)"),
        ("local-search", {}, "local-search (default)"),
    ]:
        bar.set_postfix_str(f"{name}: {label}")
        r = tour(X, method, metric=metric, **opts)
        add(label, r.cost, r.runtime)

    bar.set_postfix_str(f"{name}: networkx christofides")
    cost, secs = nx_christofides(D)
    add("networkx christofides", cost, secs)

    bar.set_postfix_str(f"{name}: ortools descent")
    r = tour(X, "ortools", metric=metric)
    add("ortools descent (christofides start)", r.cost, r.runtime)
    gls = cfg.ortools_time_large if m > 300 else cfg.ortools_time
    bar.set_postfix_str(f"{name}: ortools gls {gls:g}s")
    r = tour(X, "ortools", metric=metric, time_limit=gls)
    add(f"ortools GLS {gls:g} s", r.cost, r.runtime)

    if m <= cfg.exact_max_m:
        bar.set_postfix_str(f"{name}: exact")
        r = tsp.solve(X, metric=metric, time_limit=cfg.exact_time)
        note = r.status.value
        if r.bound is not None and r.status is not tp.Status.OPTIMAL:
            note += f", bound {r.bound:.6g}"
        if optimum is not None and r.status is tp.Status.OPTIMAL and abs(r.cost - optimum) > 1e-6:
            note += f" (published optimum {optimum}!)"
        add("exact (tsp.solve)", r.cost, r.runtime, note)
    return hk, rows


def fmt_rows(hk, rows, optimum):
    out = []
    for r in rows:
        cost = r["cost"]
        above = "" if cost is None else f"{100 * (cost / hk - 1):+.2f}"
        vs_opt = "" if (optimum is None or cost is None) else f"{100 * (cost / optimum - 1):+.2f}"
        out.append(f"| {r['instance']} | {r['m']} | {r['method']} | "
                   f"{'-' if cost is None else f'{cost:.6g}'} | {above} | {vs_opt} | "
                   f"{r['time']:.3f} | {r['note']} |")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run on two small instances")
    ap.add_argument("--seeds", type=int, default=3, help="paper instances per size")
    ap.add_argument("--ortools-time", type=float, default=10.0,
                    help="OR-Tools GLS time limit (s) for m <= 300")
    ap.add_argument("--ortools-time-large", type=float, default=30.0,
                    help="OR-Tools GLS time limit (s) for m > 300")
    ap.add_argument("--exact-time", type=float, default=60.0, help="exact solver time limit (s)")
    ap.add_argument("--exact-max-m", type=int, default=300,
                    help="run the exact solver up to this many locations")
    ap.add_argument("--lkh", action="store_true",
                    help="only the comparison beside LKH (elkai): paper n = 1000, 5k, 50k")
    ap.add_argument("--lkh-instances", type=int, default=10, help="paper n = 1000 instances")
    ap.add_argument("--first-seed", type=int, default=None,
                    help="first paper seed (default: fresh, printed)")
    ap.add_argument("--lkh-runs", type=int, default=1, help="LKH's RUNS")
    ap.add_argument("--lkh-timeout", type=float, default=300.0,
                    help="seconds LKH may take per large instance before the estimate is used")
    ap.add_argument("--sizes", type=str, default="5000,50000",
                    help="large uniform instances (locations), comma-separated")
    cfg = ap.parse_args(argv)
    if cfg.lkh:
        return lkh_main(cfg)
    if cfg.quick:
        cfg.seeds, cfg.ortools_time, cfg.ortools_time_large = 1, 1.0, 2.0
        cfg.exact_time = 20.0

    # warm up the numba kernels so compile time is not measured
    warm = np.random.default_rng(0).uniform(size=(40, 2))
    for method in ("greedy", "nearest-neighbour", "2-opt", "or-opt", "local-search"):
        tour(warm, method)
    tsp.lower_bound(warm, "one-tree")

    cases = []
    sizes = (200,) if cfg.quick else (200, 1000)
    for n in sizes:
        for s in range(cfg.seeds):
            cases.append(paper_instance(n, s))
    cases += tsplib_instances({"eil51"} if cfg.quick else None)

    lines = ["| instance | m | method | length | % above HK | % above opt | time (s) | note |",
             "|---|---|---|---|---|---|---|---|"]
    summary = []
    bar = tqdm(cases, desc="tsp quality", file=sys.stderr)
    for name, X, metric, optimum in bar:
        hk, rows = run_instance(name, X, metric, optimum, cfg, bar)
        lines += fmt_rows(hk, rows, optimum)
        summary.append((name, hk, rows))
    bar.close()

    print("\n## Tour length vs Held-Karp bound\n")
    print("\n".join(lines))
    print_targets(summary)


def print_targets(summary):
    print("\n## Targets\n")
    big = [(n, hk, rows) for n, hk, rows in summary if n.startswith("paper n=1000")]
    if not big:
        print("- no n = 1000 paper instance in this run (--quick)")
    for name, hk, rows in big:
        by = {r["method"]: r for r in rows}
        ls = by["local-search (default)"]
        print(f"- {name}: local-search {100 * (ls['cost'] / hk - 1):.2f} % above HK "
              f"in {ls['time']:.3f} s (issue 19's target is beside LKH: mean <= LKH + 0.2 % "
              f"in <= 1 s CPU per tour, `--lkh`)")
        for key in by:
            if key.startswith("ortools"):
                o = by[key]
                if o["cost"] is None:
                    print(f"  - vs {key}: no OR-Tools tour")
                    continue
                print(f"  - vs {key}: length ratio {ls['cost'] / o['cost']:.4f}, "
                      f"time ratio {o['time'] / ls['time']:.0f}x "
                      f"(target <= 1 at >= 20x)")
        nxc = by["networkx christofides"]
        print(f"  - vs networkx christofides: length ratio {ls['cost'] / nxc['cost']:.4f}, "
              f"time ratio {nxc['time'] / ls['time']:.0f}x")
    for name, _, rows in summary:
        if name == "kroA100":
            ex = [r for r in rows if r["method"] == "exact (tsp.solve)"][0]
            print(f"- kroA100 exact: {ex['cost']:.6g}, {ex['note']}, {ex['time']:.2f} s "
                  f"(target 21282 proven optimal)")


# --------------------------------------------------------------------------- beside LKH

LS_OPTIONS: dict = {}
"""local-search's options in the comparison beside LKH (its defaults)."""
#: Issue 19's target beside LKH: mean length ratio and CPU seconds per tour (the slowest).
TARGET_RATIO = 1.002
TARGET_CPU = 1.0


def lkh_tour(points: np.ndarray, *, runs: int = 1, max_trials: int | None = None,
             time_limit: float | None = None) -> np.ndarray:
    """LKH's tour (closed order from 0) through ``points``, via elkai's LKH library."""
    from elkai import _elkai

    pts = np.asarray(points, dtype=float)
    span = float(np.ptp(pts, axis=0).max()) or 1.0
    q = (pts - pts.min(axis=0)) * (1e6 / span)
    params = f"RUNS = {runs}\nPROBLEM_FILE = :stdin:\n"
    if max_trials is not None:
        params += f"MAX_TRIALS = {max_trials}\n"
    if time_limit is not None:
        params += f"TIME_LIMIT = {time_limit:g}\n"
    lines = [f"TYPE : TSP\nDIMENSION : {len(pts)}\nEDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION"]
    lines += [f"{i + 1} {x:.3f} {y:.3f}" for i, (x, y) in enumerate(q)]
    sol = np.asarray(_elkai.solve_problem(params, "\n".join(lines) + "\n"), dtype=np.intp) - 1
    order = rotate_to_zero(sol)
    check_tour(order, len(pts), "LKH")
    return order


def euclid_length(points, order) -> float:
    d = points[order[1:]] - points[order[:-1]]
    return float(np.sqrt((d * d).sum(axis=1)).sum())


def _in_child(job, conn):
    """Run ``job`` in a fresh process; send back its result, peak RSS and tracemalloc peak."""
    kind, points, opts = job
    try:
        tracemalloc.start()
        t0 = time.perf_counter()
        if kind == "lkh":
            order = lkh_tour(points, **opts)
            cost = euclid_length(points, order)
        else:
            # compile outside the measurement (the coordinate path, D=None)
            TOUR_METHODS.call("local-search", None, points[:300], kicks=100)
            tracemalloc.reset_peak()
            t0 = time.perf_counter()
            r = tour(points, "local-search", **opts)
            cost = r.cost
        secs = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        conn.send((cost, secs, rss, peak))
    except Exception as e:  # report, never hang the parent
        conn.send(e)


def run_child(job, timeout: float | None):
    """``(cost, seconds, peak RSS bytes, tracemalloc peak bytes)``, or None on timeout."""
    ctx = mp.get_context("spawn")
    a, b = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_in_child, args=(job, b))
    p.start()
    got = a.recv() if a.poll(timeout) else None
    if got is None:
        p.kill()
    p.join()
    if isinstance(got, Exception):
        raise got
    return got


def lkh_main(cfg):
    try:
        import elkai  # noqa: F401
    except ImportError:
        print("elkai is not installed (pip install -e '.[bench]')")
        return 1
    first = cfg.first_seed if cfg.first_seed is not None else secrets.randbelow(10**6)
    k = 2 if cfg.quick else cfg.lkh_instances
    sizes = [5000] if cfg.quick else [int(x) for x in cfg.sizes.split(",") if x]
    print(f"# tsp_quality beside LKH: paper seeds {first}..{first + k - 1}, "
          f"local-search options {LS_OPTIONS or 'defaults'}, LKH RUNS = {cfg.lkh_runs}\n")
    # load the cached numba kernels (dense path, kicks included) outside the measurement
    tour(np.random.default_rng(0).uniform(size=(60, 2)), "local-search", **LS_OPTIONS)
    print("| paper seed | m | LKH length | LKH s | local-search length | ratio | time (s) | "
          "CPU (s) |")
    print("|---|---|---|---|---|---|---|---|")
    ratios, times, cpus = [], [], []
    for seed in range(first, first + k):
        inst = tp.Instance.paper(n=1000, seed=seed)
        X = np.vstack([inst.start, tp.cover(inst.pois, inst.radius, "fastcover+").centres])
        t0 = time.perf_counter()
        lk = euclid_length(X, lkh_tour(X, runs=cfg.lkh_runs))
        lk_s = time.perf_counter() - t0
        c0 = time.process_time()
        r = tour(X, "local-search", **LS_OPTIONS)
        cpu = time.process_time() - c0
        ratios.append(r.cost / lk)
        times.append(r.runtime)
        cpus.append(cpu)
        print(f"| {seed} | {len(X)} | {lk:.4f} | {lk_s:.1f} | {r.cost:.4f} | "
              f"{r.cost / lk:.5f} | {r.runtime:.3f} | {cpu:.3f} |", flush=True)
    mean_r, mean_t = float(np.mean(ratios)), float(np.mean(times))
    # judged by CPU time: the tour is single-threaded, and wall time on a shared machine
    # measures the other processes as well
    ok = mean_r <= TARGET_RATIO and max(cpus) <= TARGET_CPU
    print(f"\nmean ratio {mean_r:.5f} (+{100 * (mean_r - 1):.3f} % over LKH), CPU mean "
          f"{np.mean(cpus):.3f} s, slowest {max(cpus):.3f} s (wall mean {mean_t:.3f} s, "
          f"slowest {max(times):.3f} s): target mean <= LKH + {100 * (TARGET_RATIO - 1):.1f} % "
          f"in <= {TARGET_CPU:g} s CPU per tour: {'met' if ok else 'NOT met'}\n")

    print("| m | local-search length | time (s) | peak RSS (MB) | tracemalloc peak (MB) | "
          "reference | reference length | ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for m in sizes:
        side = float(np.sqrt(m))  # unit density: A = m
        X = np.random.default_rng(first + m).uniform(0, side, size=(m, 2))
        ours = run_child(("ours", X, LS_OPTIONS), None)
        got = run_child(("lkh", X, {"runs": 1, "max_trials": 10,
                                    "time_limit": cfg.lkh_timeout / 2}), cfg.lkh_timeout)
        est = 0.7124 * np.sqrt(m * side * side)
        if got is not None:
            ref, ref_len = f"LKH ({got[1]:.0f} s, 10 trials)", got[0]
        else:
            ref, ref_len = f"0.7124 sqrt(m A) (LKH > {cfg.lkh_timeout:g} s)", est
        print(f"| {m} | {ours[0]:.1f} | {ours[1]:.2f} | {ours[2] / 2**20:.0f} | "
              f"{ours[3] / 2**20:.0f} | {ref} | {ref_len:.1f} | {ours[0] / ref_len:.4f} |",
              flush=True)
        if got is not None:
            print(f"|   | (estimate) |   |   |   | 0.7124 sqrt(m A) | {est:.1f} | "
                  f"{ours[0] / est:.4f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
