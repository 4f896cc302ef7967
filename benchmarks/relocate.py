"""Relocation of service locations (issue 11) on the paper's setup.

Run:  python benchmarks/relocate.py [--seeds 10] [--big-seeds 3] [--quick] [--base SEED]

Part 0 (issue 18, the default preset).  The leg model at the paper's
(B, C) = (10, 7) %: ``tp.plan(inst, model="leg")`` (the default preset: the
``auto`` cover, local search, relocation) beside the relocated ILP +
local-search plan of issue 11 (``preset="paper", cover="ilp",
tour="local-search", relocate=True``), mean routed length over the first
``--seeds`` seeds at n = 200 (``--big-seeds`` at n = 1000) from a fresh random
base seed (printed; ``--base`` repeats a run) where both route.  Targets:
<= 400 at n = 200, <= 680 at n = 1000.  The default's seconds are wall-clock
(its stages' time limits are), "cpu s" its mean process CPU time (under load
from other jobs the wall-clock limits leave it less CPU, and shorter searches;
on two free cores the relocation's two search threads make it up to twice the
relocation's wall time), and "stage s" the mean wall seconds of each stage.

Part 1 (leg model, quality).  For n = 200 and (B, C) in {8, 10} % x {5, 7} %,
the first ``--seeds`` valid seeds (the ILP cover + local-search tour can be
routed in the per-leg model) are planned with ``tp.plan(inst, cover="ilp",
tour="local-search")`` (the peer: today's best pipeline) and then relocated
with ``relocate(inst, plan, model="leg")``.  Prints the mean routed length of
both, their ratio, the locations dropped and the relocation time beside the
plan's.  Target: <= 440 at (10, 7) % (peer 494.6, paper 513.5).

Part 2 (speed).  n = 1000, (B, C) = (10, 7) %: relocation time, and the time
of one placement SOCP built the obvious way (one cvxpy constraint per POI and
per leg, in a Python loop) beside the vectorised build ``relocate`` uses.
Target: <= 2 s.

Part 3 (battery model).  n = 200, the first ``--seeds`` seeds (feasible or
not in the leg model) for every (B, C), with the FastCover+ grid cover and the
ILP cover, each with a local-search tour: the share of instances with an
unservable location (no station or start pair ``a, b`` with
``d(a, v) + d(v, b) <= B``), the share of those that relocation makes all
servable, the mean change of the Euclidean tour length, and (POI-bound) the
instances where some POI is farther than ``B / 2 + r`` from every station and
the start, which no cover and no relocation can serve.  Part 4: the same at
B = 12 and 14 % (C = 7 %, FastCover+), beyond the paper's budgets.

Part 5 (``--parts 5``, not run by default).  The ``cetsp`` relocation stage
alone on part 0's inputs (the auto cover and local-search tour), with 3 s of
CPU per search thread (``Deadline(3, clock=time.thread_time)`` in a fresh
thread, so other jobs' load does not shorten a search): one search
(``workers=1``) beside the default (two threads); mean routed length.

Part 6 (``--parts 6``, not run by default; issue 18, seventh session).  The reach
of the close-enough search on part 0's n = 200 instances: ``--runs`` searches
(``solve_cetsp``, one thread, seeds 0, 1, ...) of ``--cpu`` CPU seconds each
(``Deadline(t, clock=time.thread_time)``) per instance, from the auto cover's
start; the mean tour length of a run, and the mean over the instances of the
best of the runs.  The second is what a search that always found the best of
those basins would give (the tour alone: routing adds its detours).
"""

from __future__ import annotations

import argparse
import statistics
import time
from itertools import count

import cvxpy as cp
import numpy as np

import tourplan as tp
from tourplan.relocation import relocate, serviceability

CONFIGS = [(8, 5), (8, 7), (10, 5), (10, 7)]
PAPER_N200 = {(8, 5): 562.7, (8, 7): 529.9, (10, 5): 514.5, (10, 7): 513.5}


def part0(base, seeds, big_seeds):
    print(f"Part 0: the default preset in the leg model, (B, C) = (10, 7) %, seeds from "
          f"{base} (--base {base} repeats this run)")
    print(f"{'n':>5} {'seeds':>6} {'ILP+LS reloc.':>14} {'default':>8} {'ratio':>6} "
          f"{'target':>7} {'default s':>10} {'max s':>6} {'cpu s':>6} "
          f"{'stage s (cover/tour/reloc/energy)':>34} {'seeds used'}")
    for n, k, target in ((200, seeds, 400.0), (1000, big_seeds, 680.0)):
        peer, ours, secs, cpu, used, stages = [], [], [], [], [], []
        for seed in count(base):
            inst = tp.Instance.paper(n, 10, 7, seed)
            try:
                q = tp.plan(inst, preset="paper", cover="ilp", tour="local-search",
                            relocate=True)
                t, c = time.perf_counter(), time.process_time()
                p = tp.plan(inst, model="leg", seed=0)
                secs.append(time.perf_counter() - t)
                cpu.append(time.process_time() - c)
            except tp.InfeasibleError:
                continue
            assert tp.simulate(p, "leg").feasible
            stages.append([p.runtimes.get(k, 0.0) for k in ("cover", "tour", "relocate", "energy")])
            peer.append(q.length)
            ours.append(p.length)
            used.append(seed)
            if len(used) == k:
                break
        mp, mo = statistics.mean(peer), statistics.mean(ours)
        print(f"{n:>5} {len(used):>6} {mp:>14.1f} {mo:>8.1f} {mo / mp:>6.3f} {target:>7.0f} "
              f"{statistics.mean(secs):>10.2f} {max(secs):>6.2f} {statistics.mean(cpu):>6.2f} "
              f"{'/'.join(f'{x:.2f}' for x in np.mean(stages, axis=0)):>34} {used}", flush=True)


def _auto_plans(base):
    """The routable n = 200 instances from ``base`` (the relocated ILP + local search routes)
    with the paper preset's plan on the auto cover and a local-search tour: (seed, plan)."""
    for seed in count(base):
        inst = tp.Instance.paper(200, 10, 7, seed)
        try:
            tp.plan(inst, preset="paper", cover="ilp", tour="local-search", relocate=True)
            p = tp.plan(inst, preset="paper", cover="auto", tour="local-search")
        except tp.InfeasibleError:
            continue
        yield seed, p


def _in_thread(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` in a fresh thread, so that a ``time.thread_time`` clock made
    inside it starts at 0."""
    import threading

    box = []
    t = threading.Thread(target=lambda: box.append(fn(*args, **kwargs)))
    t.start()
    t.join()
    return box[0]


def part5(base, seeds, seconds=3.0):
    """The relocation stage alone (``cetsp``, leg model) with ``seconds`` of CPU per search
    thread, one search (``workers=1``) beside the default (two), on the auto cover and
    local-search tour of the first ``seeds`` routable seeds from ``base``."""
    from tourplan.deadline import Deadline
    from tourplan.relocation.close_enough import cetsp

    print(f"\nPart 5: the cetsp relocation alone, {seconds:g} s of CPU per search thread, "
          f"n = 200, seeds from {base}")
    print(f"{'seed':>7} {'one search':>11} {'default':>8}")
    one, two = [], []

    def call(inst, p, w):  # in a fresh thread: its CPU clock starts at 0
        return cetsp(inst, p.locations, p.cover.assignment, p.order, model="leg", workers=w,
                     time_limit=Deadline(seconds, clock=time.thread_time)).cost

    for seed, p in _auto_plans(base):
        row = [_in_thread(call, p.instance, p, workers) for workers in (1, None)]
        one.append(row[0])
        two.append(row[1])
        print(f"{seed:>7} {row[0]:>11.2f} {row[1]:>8.2f}", flush=True)
        if len(one) == seeds:
            break
    print(f"{'mean':>7} {statistics.mean(one):>11.2f} {statistics.mean(two):>8.2f}")


def part6(base, seeds, runs, seconds):
    """``runs`` single-thread close-enough searches of ``seconds`` CPU seconds each on the
    first ``seeds`` routable n = 200 instances from ``base``: mean tour of a run, mean of
    each instance's best run."""
    from tourplan.deadline import Deadline
    from tourplan.relocation.close_enough import _cover_start, solve_cetsp

    print(f"\nPart 6: the close-enough search's reach, {runs} runs of {seconds:g} CPU s "
          f"(one thread) per instance, n = 200, seeds from {base}")
    print(f"{'seed':>7} {'mean run':>9} {'best run':>9} {'worst run':>10}")
    means, bests = [], []

    def call(inst, stops, s):  # in a fresh thread: its CPU clock starts at 0
        return solve_cetsp(inst.pois, inst.radius, inst.start, seed=s, workers=1, stops=stops,
                           time_limit=Deadline(seconds, clock=time.thread_time)).length

    for seed, p in _auto_plans(base):
        stops = _cover_start(p.instance, p.locations, p.cover.assignment)
        lengths = [_in_thread(call, p.instance, stops, run) for run in range(runs)]
        means.append(statistics.mean(lengths))
        bests.append(min(lengths))
        print(f"{seed:>7} {means[-1]:>9.2f} {bests[-1]:>9.2f} {max(lengths):>10.2f}", flush=True)
        if len(means) == seeds:
            break
    print(f"{'mean':>7} {statistics.mean(means):>9.2f} {statistics.mean(bests):>9.2f}")


def valid_plans(n, b, c, k, cover="ilp"):
    """The first k seeds whose plan routes in the leg model."""
    out = []
    for seed in count():
        inst = tp.Instance.paper(n, b, c, seed)
        try:
            p = tp.plan(inst, preset="paper", cover=cover, tour="local-search")
        except tp.InfeasibleError:
            continue
        out.append((seed, p))
        if len(out) == k:
            return out


def part1(seeds):
    print(f"Part 1: leg model, n = 200, mean over the first {seeds} valid seeds")
    print(f"{'(B, C) %':>9} {'paper':>7} {'ILP+LS':>8} {'relocated':>10} {'ratio':>6} "
          f"{'locs':>12} {'dropped':>7} {'plan s':>7} {'reloc s':>8} {'feasible':>8}")
    for b, c in CONFIGS:
        base, new, locs0, locs1, drops, tp_s, tr_s, ok = [], [], [], [], [], [], [], 0
        for _, p in valid_plans(200, b, c, seeds):
            t = time.perf_counter()
            res = relocate(p.instance, p, model="leg")
            tr_s.append(time.perf_counter() - t)
            tp_s.append(p.runtimes["total"])
            base.append(p.length)
            new.append(res.cost)
            locs0.append(len(p.locations))
            locs1.append(len(res.locations))
            drops.append(res.dropped)
            ok += tp.simulate(_plan(p, res), "leg").feasible
        mb, mn = statistics.mean(base), statistics.mean(new)
        print(f"{f'({b}, {c})':>9} {PAPER_N200[(b, c)]:>7.1f} {mb:>8.1f} {mn:>10.1f} "
              f"{mn / mb:>6.3f} {statistics.mean(locs0):>5.1f}->{statistics.mean(locs1):<5.1f} "
              f"{sum(drops):>7d} {statistics.mean(tp_s):>7.2f} {statistics.mean(tr_s):>8.2f} "
              f"{ok:>5d}/{len(base)}")


def _plan(p, res):
    import dataclasses
    cover = dataclasses.replace(p.cover, centres=res.locations, assignment=res.assignment,
                                cost=len(res.locations))
    return dataclasses.replace(p, locations=res.locations, order=res.order, cover=cover,
                               route=res.energy.route, length=res.energy.cost,
                               energy=res.energy)


def naive_socp(inst, X, assign, order):
    """One placement SOCP built constraint by constraint (the obvious cvxpy model)."""
    m = len(X)
    Y = [cp.Variable(2) for _ in range(m)]
    pts = [inst.start] + Y
    cons = [cp.norm(Y[assign[j]] - inst.pois[j]) <= inst.radius for j in range(inst.n)]
    obj = sum(cp.norm(pts[a] - pts[b]) for a, b in zip(order[:-1], order[1:], strict=True))
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.value


def part2(big_seeds):
    print(f"\nPart 2: n = 1000, (B, C) = (10, 7) %, first {big_seeds} valid seeds")
    print(f"{'seed':>5} {'m':>5} {'ILP+LS':>8} {'relocated':>10} {'ratio':>6} {'reloc s':>8} "
          f"{'its':>4} {'naive SOCP s':>13} {'place s':>8} {'speed-up':>8}")
    from tourplan.relocation import place
    for seed, p in valid_plans(1000, 10, 7, big_seeds):
        t = time.perf_counter()
        res = relocate(p.instance, p, model="leg")
        tr = time.perf_counter() - t
        t = time.perf_counter()
        v_naive = naive_socp(p.instance, p.locations, p.cover.assignment, p.order)
        tn = time.perf_counter() - t
        t = time.perf_counter()
        _, v_ours = place(p.instance, p.locations, p.cover.assignment, p.order)
        to = time.perf_counter() - t
        assert abs(v_naive - v_ours) <= 1e-5 * v_ours, (v_naive, v_ours)
        print(f"{seed:>5} {len(p.locations):>5} {p.length:>8.1f} {res.cost:>10.1f} "
              f"{res.cost / p.length:>6.3f} {tr:>8.2f} {res.iterations:>4} {tn:>13.2f} "
              f"{to:>8.3f} {tn / to:>7.1f}x")


def part3(seeds, configs=CONFIGS, covers=("fastcover+", "ilp"), label="3"):
    print(f"\nPart {label}: battery model, n = 200, seeds 0..{seeds - 1} (leg-feasible or not)")
    print(f"{'cover':>10} {'(B, C) %':>9} {'unservable':>11} {'made servable':>14} "
          f"{'locs unserv.':>13} {'length change':>14} {'reloc s':>8} {'POI-bound':>10}")
    for cover in covers:
        for b, c in configs:
            bad, fixed, before, after, change, secs, hopeless = 0, 0, 0, 0, [], [], 0
            for seed in range(seeds):
                inst = tp.Instance.paper(200, b, c, seed)
                cov = tp.cover(inst.pois, inst.radius, method=cover)
                order = tp.tour(np.vstack([inst.start, cov.centres]), method="local-search").order
                d, _ = serviceability(inst, cov.centres)
                n_bad = int((d > inst.usable_budget / 2).sum())
                t = time.perf_counter()
                res = relocate(inst, cov.centres, cov.assignment, order, model="battery")
                secs.append(time.perf_counter() - t)
                # a POI farther than B/2 + r from every anchor defeats every cover
                dp, _ = serviceability(inst, inst.pois)
                hopeless += bool((dp > inst.usable_budget / 2 + inst.radius).any())
                bad += n_bad > 0
                fixed += n_bad > 0 and not res.unservable
                before += n_bad
                after += len(res.unservable)
                change.append(res.cost / res.input_cost - 1)
            print(f"{cover:>10} {f'({b}, {c})':>9} {bad:>5d}/{seeds:<5d} {fixed:>7d}/{bad:<6d} "
                  f"{before:>5d}->{after:<7d} {100 * statistics.mean(change):>13.1f}% "
                  f"{statistics.mean(secs):>8.2f} {hopeless:>5d}/{seeds}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--big-seeds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="2 seeds, 1 big seed")
    ap.add_argument("--parts", default="01234", help="which parts to run (default 01234)")
    ap.add_argument("--runs", type=int, default=4, help="part 6: searches per instance")
    ap.add_argument("--cpu", type=float, default=3.0,
                    help="part 6: CPU seconds per search (one thread)")
    ap.add_argument("--base", type=int, default=None,
                    help="first seed of part 0 (default: a fresh random one, printed)")
    args = ap.parse_args()
    if args.quick:
        args.seeds, args.big_seeds = 2, 1
    # compile the numba kernels and warm cvxpy up outside the timings
    p = tp.plan(tp.Instance.paper(60, 10, 7, 0), preset="paper", cover="ilp", tour="local-search")
    relocate(p.instance, p, model="leg")
    if set("056") & set(args.parts):  # and the close-enough heuristic's (the default's relocation)
        tp.plan(tp.Instance.paper(60, 10, 7, 0), model="leg", seed=0)
    if "0" in args.parts:
        base = args.base if args.base is not None else int(np.random.default_rng().integers(10**6))
        part0(base, args.seeds, args.big_seeds)
    if "1" in args.parts:
        part1(args.seeds)
    if "2" in args.parts:
        part2(args.big_seeds)
    if "3" in args.parts:
        part3(args.seeds)
    if "4" in args.parts:  # budgets above the paper's, where part of the instances can be fixed
        part3(args.seeds, configs=[(12, 7), (14, 7)], covers=("fastcover+",), label="4")
    if "5" in args.parts:  # the relocation stage alone on a CPU clock (not in the default parts)
        base = args.base if args.base is not None else int(np.random.default_rng().integers(10**6))
        part5(base, args.seeds)
    if "6" in args.parts:  # the search's reach: best of several runs per instance, CPU clock
        base = args.base if args.base is not None else int(np.random.default_rng().integers(10**6))
        part6(base, args.seeds, args.runs, args.cpu)


if __name__ == "__main__":
    main()
