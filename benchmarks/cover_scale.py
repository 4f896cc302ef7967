"""The grid covers at 10^6 and 10^7 points in dense, sparse and clustered boxes.

Run:  python benchmarks/cover_scale.py [--sizes 1000000 10000000] [--seed SEED]
          [--boxes dense sparse clustered] [--previous REV] [--no-numpy] [--repeat K]

For each size ``n`` it draws three point sets, ``r = 1`` (a fresh seed each run, printed;
``--seed`` repeats one):

- *dense*: uniform in a square of side ``sqrt(n / 0.4)`` (the paper's density, 0.4 POIs
  per unit area: side 50 for n = 1000);
- *sparse*: uniform in a square of side ``10^5`` (``2.5 * 10^9`` grid cells over the box:
  250 to 2,500 cells per point, nearly every point alone in its cell);
- *clustered*: clusters of 1,000 points, each uniform in a 50 x 50 square, their corners
  uniform over a square of side ``10^4 sqrt(n)`` (most of the box empty, dense inside).

For each it times ``tourplan.cover.grid.fastcover_plus`` (best of ``--repeat``, after a
warm-up that compiles or loads the kernels) split into the scan for the coordinate scale
and cell bounds and the other phases ("pass"), ``fastcover`` (one disk per occupied cell)
and ``tp.cover`` with ``fastcover+`` and with ``fastcover`` (which adds the input
validation and the coverage check of the result: what a user pays), wall and CPU seconds
(CPU sums numba's threads: ``NUMBA_NUM_THREADS=1`` for single-threaded CPU figures), and
the peak resident memory each adds (``VmHWM`` after ``/proc/self/clear_refs``: numba's
allocations included). In the same process it runs, as yardsticks, the plain-numpy path
(``_fastcover_plus_arrays``: cells sorted with ``np.unique``, ``(n, 4)`` neighbour ids,
then a compiled pass; skip with ``--no-numpy``) and, with ``--previous REV``,
``fastcover_plus`` as it was at git revision ``REV`` (``tourplan/cover/grid.py`` loaded
from ``git show``); it checks that every one gives the same centres in the same order and
the same assignment, and prints the CPU-time ratios (CPU time beside wall time: on a
shared machine the wall time mostly measures the load).
Target (issue 19, item 4): 10^7 points in <= 1 s in any box.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import tourplan as tp
from tourplan.cover import grid
from tourplan.cover.grid import _fastcover_plus_arrays, cell_size, fastcover, fastcover_plus

ROOT = Path(__file__).resolve().parents[1]


def boxes(n: int, rng: np.random.Generator, names) -> dict[str, np.ndarray]:
    out = {}
    for name in names:
        if name == "dense":
            out[name] = rng.uniform(0, np.sqrt(n / 0.4), size=(n, 2))
        elif name == "sparse":
            out[name] = rng.uniform(0, 1e5, size=(n, 2))
        else:
            k = max(1, n // 1000)
            hubs = rng.uniform(-5e3 * np.sqrt(n), 5e3 * np.sqrt(n), size=(k, 2))
            out[name] = hubs[rng.integers(0, k, n)] + rng.uniform(0, 50, size=(n, 2))
    return out


def _hwm_kib() -> int | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _reset_hwm() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def run(fn, repeat: int = 1):
    """``(best wall seconds, peak MiB added or nan, result, best CPU seconds)`` of ``fn()``
    (CPU time: what the process ran, less inflated than the wall time on a loaded machine)."""
    best, cpu, out = np.inf, np.inf, None
    for _ in range(repeat):
        out = None
        ok = _reset_hwm()
        base = _hwm_kib()
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
        top = _hwm_kib()
    mib = (top - base) / 1024 if ok and base is not None and top is not None else float("nan")
    return best, mib, out, cpu


def previous(rev: str):
    """``fastcover_plus``'s ``(centres, assignment)`` function of ``tourplan/cover/grid.py`` at
    git revision ``rev``, loaded as a module (its method registrations removed)."""
    src = subprocess.run(["git", "show", f"{rev}:tourplan/cover/grid.py"], cwd=ROOT,
                         check=True, capture_output=True, text=True).stdout
    src = src.replace("@COVER_METHODS.register(", "# @COVER_METHODS.register(")
    tmp = Path(tempfile.mkdtemp()) / "grid_previous.py"
    tmp.write_text(src)
    spec = importlib.util.spec_from_file_location("tourplan.cover._grid_previous", tmp)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return lambda p, r: (lambda res: (res.centres, res.assignment))(mod.fastcover_plus(p, r))


def same(a, b) -> bool:
    return all(np.array_equal(x, y) and x.dtype == y.dtype for x, y in zip(a, b, strict=True))


def main(argv=None) -> None:
    if argv is None and os.environ.get("MALLOC_MMAP_THRESHOLD_") is None:
        # a fixed mmap threshold: freed arrays go back to the system, so each call's peak
        # is its own (glibc otherwise keeps freed blocks of up to 32 MiB for reuse)
        os.environ["MALLOC_MMAP_THRESHOLD_"] = "131072"
        os.execv(sys.executable, [sys.executable, *sys.argv])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000_000, 10_000_000])
    ap.add_argument("--boxes", nargs="+", default=["dense", "sparse", "clustered"],
                    choices=["dense", "sparse", "clustered"])
    ap.add_argument("--seed", type=int, default=None, help="default: a fresh one, printed")
    ap.add_argument("--repeat", type=int, default=1, help="best of K runs (default 1)")
    ap.add_argument("--previous", metavar="REV", default=None,
                    help="also run fastcover_plus as at this git revision (e.g. main)")
    ap.add_argument("--no-numpy", action="store_true", help="skip the plain-numpy path")
    args = ap.parse_args(argv)
    seed = int(np.random.SeedSequence().entropy % 2**32) if args.seed is None else args.seed
    print(f"seed {seed}")
    rng = np.random.default_rng(seed)
    prev = previous(args.previous) if args.previous else None
    warm = rng.uniform(0, 10, (300_000, 2))  # past PARALLEL_POINTS: the parallel kernels
    for w in (warm, warm * 1e6, warm * 1e12):  # compile or load every kernel
        fastcover_plus(w, 1.0)
        fastcover(w, 1.0)
        _fastcover_plus_arrays(w, 1.0)
        if prev is not None:
            prev(w, 1.0)
    for w in (warm, warm * 1e6):
        tp.cover(w, 1.0, method="fastcover+")
        tp.cover(w, 1.0, method="fastcover")
    cols = ["n", "box", "disks", "scan (s)", "pass (s)", "fastcover+ (s)", "CPU (s)", "MiB",
            "fastcover (s)", "tp.cover (s)", "CPU (s)", "tp.cover MiB", "tp.cover fastcover (s)",
            "CPU (s)"]
    if not args.no_numpy:
        cols += ["numpy path (s)", "CPU (s)", "MiB", "CPU ratio"]
    if prev is not None:
        cols += [f"{args.previous} (s)", "CPU (s)", "MiB", "CPU ratio"]
    cols.append("identical")
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    failed = False
    for n in args.sizes:
        for name, pts in boxes(n, rng, args.boxes).items():
            ro = pts.view()
            ro.setflags(write=False)  # as the pass gives it (the kernels' one signature)
            t_scan, *_ = run(lambda p=ro: grid._scan(p, cell_size(1.0)), args.repeat)
            t_new, mem_new, res, c_new = run(lambda p=pts: fastcover_plus(p, 1.0), args.repeat)
            new = (res.centres, res.assignment)
            t_fc, *_ = run(lambda p=pts: fastcover(p, 1.0), args.repeat)
            t_cover, mem_cover, _, c_cover = run(
                lambda p=pts: tp.cover(p, 1.0, method="fastcover+"), args.repeat)
            t_cover_fc, _, _, c_cover_fc = run(
                lambda p=pts: tp.cover(p, 1.0, method="fastcover"), args.repeat)
            row = [str(n), name, str(res.cost), f"{t_scan:.3f}", f"{t_new - t_scan:.3f}",
                   f"{t_new:.3f}", f"{c_new:.3f}", f"{mem_new:.0f}", f"{t_fc:.3f}",
                   f"{t_cover:.3f}", f"{c_cover:.3f}", f"{mem_cover:.0f}",
                   f"{t_cover_fc:.3f}", f"{c_cover_fc:.3f}"]
            ok = True
            peers = [] if args.no_numpy else [_fastcover_plus_arrays]
            peers += [] if prev is None else [prev]
            for peer in peers:
                t_old, mem_old, out, c_old = run(lambda p=pts, f=peer: f(p, 1.0), args.repeat)
                ok &= same(new, out)
                row += [f"{t_old:.3f}", f"{c_old:.3f}", f"{mem_old:.0f}", f"{c_old / c_new:.1f}x"]
                del out
            failed |= not ok
            row.append(str(ok))
            print("| " + " | ".join(row) + " |", flush=True)
            del res, new
    if failed:
        raise SystemExit("fastcover_plus differs from a yardstick")


if __name__ == "__main__":
    main()
