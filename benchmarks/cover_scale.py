"""FastCover+ at 10^6 and 10^7 points in dense and sparse boxes, against the previous path.

Run:  python benchmarks/cover_scale.py [--sizes 1000000 10000000] [--seed SEED] [--no-old]

For each size ``n`` it draws two point sets (a fresh seed each run, printed; ``--seed``
repeats one): *dense*, uniform in a square of side ``sqrt(n / 0.4)`` (0.4 points per unit
area, ``r = 1``), and *sparse*, the same ``n`` points in clusters of 1,000 spread over a
square of side ``10^4 sqrt(n)`` (most cells empty: the bounding box has ~10^8 cells per
point).  It times ``tourplan.cover.grid.fastcover_plus`` (the kernel, after a warm-up that
compiles or loads it) and ``tp.cover`` (which adds validation and the coverage check),
prints the peak traced memory (tracemalloc, numpy allocations included) of the kernel,
runs the previous path (``_fastcover_plus_arrays``: cells sorted with ``np.unique`` in a
sparse box) in the same process, checks that both give the same centres in the same
order and the same assignment, and prints the speed ratio.  Target (issue 19, item 4):
10^7 points in <= 1 s in any box.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np

import tourplan as tp
from tourplan.cover.grid import _fastcover_plus_arrays, fastcover_plus


def boxes(n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    dense = rng.uniform(0, np.sqrt(n / 0.4), size=(n, 2))
    k = max(1, n // 1000)
    hubs = rng.uniform(-5e3 * np.sqrt(n), 5e3 * np.sqrt(n), size=(k, 2))
    sparse = hubs[rng.integers(0, k, n)] + rng.uniform(0, 50, size=(n, 2))
    return {"dense": dense, "sparse": sparse}


def timed(fn) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def peak_mib(fn) -> float:
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000_000, 10_000_000])
    ap.add_argument("--seed", type=int, default=None, help="default: a fresh one, printed")
    ap.add_argument("--no-old", action="store_true", help="skip the previous path")
    args = ap.parse_args(argv)
    seed = int(np.random.SeedSequence().entropy % 2**32) if args.seed is None else args.seed
    print(f"seed {seed}")
    rng = np.random.default_rng(seed)
    warm = rng.uniform(0, 10, (100, 2))
    fastcover_plus(warm, 1.0)
    fastcover_plus(warm * 1e9, 1.0)
    _fastcover_plus_arrays(warm, 1.0)
    _fastcover_plus_arrays(warm * 1e9, 1.0)
    print("| n | box | disks | fastcover_plus (s) | tp.cover (s) | peak MiB | "
          "previous path (s) | previous peak MiB | ratio | identical |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    failed = False
    for n in args.sizes:
        for name, pts in boxes(n, rng).items():
            t_new, res = timed(lambda p=pts: fastcover_plus(p, 1.0))
            t_cover, _ = timed(lambda p=pts: tp.cover(p, 1.0, method="fastcover+"))
            mem_new = peak_mib(lambda p=pts: fastcover_plus(p, 1.0))
            if args.no_old:
                old = "-", "-", "-", "-"
            else:
                t_old, (centres, assignment) = timed(
                    lambda p=pts: _fastcover_plus_arrays(p, 1.0))
                mem_old = peak_mib(lambda p=pts: _fastcover_plus_arrays(p, 1.0))
                same = (np.array_equal(res.centres, centres)
                        and np.array_equal(res.assignment, assignment))
                failed |= not same
                old = f"{t_old:.3f}", f"{mem_old:.0f}", f"{t_old / t_new:.1f}x", str(same)
            print(f"| {n} | {name} | {res.cost} | {t_new:.3f} | {t_cover:.3f} | "
                  f"{mem_new:.0f} | " + " | ".join(old) + " |", flush=True)
    if failed:
        raise SystemExit("the new path differs from the previous one")


if __name__ == "__main__":
    main()
