"""Large sites end to end (issue 19): time and peak memory per stage, files included.

Run:  python benchmarks/scale.py [--quick] [--seed S] [--sizes 100000 1000000] [--skip-cli]

At the paper's density (POIs uniform in a square of side ``50 sqrt(n / 1000)``,
stations 7 % of the area, ``B = 5 sqrt(2) = 7.07``, ``r = 1``), for each ``n``:

1. **per stage**, each in its own subprocess (so ``ru_maxrss`` is that stage's
   peak; tracemalloc is too slow at this size): cover (fastcover+), tour
   (local-search), energy (leg), save and load of the plan.  A stage that fails
   is reported with its error and the later stages are skipped, except the tour
   (it failed at 10^5 locations before the tours on coordinates, issue 19 item 1):
   then a stand-in order (boustrophedon strips, printed as such, not a tour
   method) lets the energy, save and load stages be measured;
2. **the CLI** as the issue writes it, ``tourplan plan FILE --cover fastcover+
   --tour local-search --energy leg --out plan.json``, the instance file read
   and the plan file written included: wall time and peak memory of the child
   (targets: n = 10^5 <= 30 s and <= 4 GB, n = 10^6 <= 300 s and <= 16 GB);
   then the same with the default methods (``tourplan plan FILE --out ...``),
   reported (at the paper's density the battery model has no plan over the cover's
   locations: it ends with the infeasibility message, exit code 3; see
   ``docs/scale.md`` for the thresholds that apply at this size).

3. **a plan file of 10^6 POIs** (uniform in the paper's square of side 50, so few
   locations: the file is the POIs and their assignment) saved and loaded, each in
   a subprocess (target <= 5 s each).

Seeds are fresh each run and printed (``--seed`` repeats a run).  ``--quick``
runs n = 10^4 and a plan file of 10^5 POIs.  The machine is shared: times are noisy.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import secrets
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def paper_instance(n: int, seed: int, side: float | None = None):
    """The paper's density at ``n`` POIs: side ``50 sqrt(n / 1000)``, B = 7.07, C = 7 %."""
    import tourplan as tp

    side = 50 * math.sqrt(n / 1000) if side is None else side
    return tp.Instance.paper(n=n, seed=seed, side=side, budget_pct=500.0 / side,
                             stations_pct=7.0)


# --------------------------------------------------------------------------- one stage
def worker(stage: str, workdir: Path, method: str) -> None:
    """Run one stage on the files of ``workdir`` and print ``{"seconds": ..}`` as JSON."""
    import tourplan as tp
    from tourplan.pipeline import State, run_stage

    inst = tp.load(workdir / "instance.json")
    state_file = workdir / "state.npz"
    if stage in ("cover", "tour", "energy"):
        st = State()
        if state_file.exists():
            with np.load(state_file) as z:
                st = State(**{k: z[k] for k in z.files})
        t0 = time.perf_counter()
        res, new = run_stage(stage, inst, st, method, {})
        seconds = time.perf_counter() - t0
        keep = {k: getattr(new, k) for k in ("locations", "assignment", "order")
                if getattr(new, k) is not None}
        np.savez(state_file, **keep)
        if stage == "energy":
            from tourplan.plan import Plan

            results = {"energy": res}
            for name in ("cover", "tour"):
                results[name] = tp.load(workdir / f"{name}.json")
            plan = Plan(instance=inst, state=new, results=results, runtimes={})
            tp.save(plan, workdir / "staged.json")  # not timed here: the save stage is
        else:
            tp.save(res, workdir / f"{stage}.json")
        extra = {"cost": res.cost, "size": len(new.locations)}
    elif stage == "standin":
        # a stand-in order (boustrophedon strips of height 3 r), only so that the energy, save
        # and load stages can be measured while no tour method runs at this size
        from tourplan.results import TourResult

        with np.load(state_file) as z:
            st = State(**{k: z[k] for k in z.files})
        t0 = time.perf_counter()
        pts = np.vstack([inst.start, st.locations])
        lo = pts.min(axis=0)
        strip = np.floor((pts[1:, 1] - lo[1]) / (3 * inst.radius)).astype(np.int64)
        key = np.where(strip % 2 == 0, pts[1:, 0], -pts[1:, 0])
        order = np.r_[0, np.lexsort((key, strip)) + 1, 0]
        cost = float(np.hypot(*np.diff(pts[order], axis=0).T).sum())
        seconds = time.perf_counter() - t0
        np.savez(state_file, locations=st.locations, assignment=st.assignment, order=order)
        tp.save(TourResult(cost=cost, order=order, method="stand-in"), workdir / "tour.json")
        extra = {"cost": cost, "size": len(st.locations)}
    elif stage == "save":
        plan = tp.load(workdir / "staged.json")
        t0 = time.perf_counter()
        tp.save(plan, workdir / "plan.json")
        seconds = time.perf_counter() - t0
        extra = {"bytes": sum(p.stat().st_size for p in workdir.glob("plan.json*"))}
    elif stage == "load":
        t0 = time.perf_counter()
        plan = tp.load(workdir / "plan.json")
        seconds = time.perf_counter() - t0
        extra = {"route": len(plan.route)}
    else:
        raise SystemExit(f"unknown stage {stage!r}")
    print(json.dumps({"seconds": seconds, **extra, "rss": _rss_gb()}))


def _rss_gb() -> float:
    """This process's peak resident memory so far, GB (``ru_maxrss``: KB on Linux)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1e6 if sys.platform != "darwin" else peak / 1e9


def run_child(cmd: list[str], cwd: Path | None = None, timeout: float = 1800) -> dict:
    """Run ``cmd``; its wall time, exit code, stdout and stderr."""
    t0 = time.perf_counter()
    try:
        out = subprocess.run(cmd, cwd=cwd, env=ENV, capture_output=True, text=True,
                             timeout=timeout)
        code, stdout, stderr = out.returncode, out.stdout, out.stderr
    except subprocess.TimeoutExpired:
        code, stdout, stderr = "timeout", "", f"killed after {timeout:.0f} s"
    return {"wall": time.perf_counter() - t0, "code": code, "stdout": stdout,
            "stderr": stderr}


def stages(n: int, seed: int, workdir: Path, methods: dict) -> list[tuple]:
    rows = []
    for stage in ("cover", "tour", "energy", "save", "load"):
        r = run_child([sys.executable, __file__, "--worker", stage, str(workdir),
                       methods.get(stage, "")])
        if r["code"] != 0:
            err = (r["stderr"].strip().splitlines() or ["?"])[-1]
            rows.append((stage, methods.get(stage, ""), None, None, f"FAILED: {err[:90]}"))
            if stage != "tour":
                break
            # measure the later stages on a stand-in order (not a tour method's)
            r = run_child([sys.executable, __file__, "--worker", "standin", str(workdir), ""])
            if r["code"] != 0:
                break
            info = json.loads(r["stdout"].strip().splitlines()[-1])
            rows.append(("tour", "stand-in: strips", info["seconds"], info["rss"],
                         f"cost {info['cost']:.6g} (NOT a tour method: for the later stages)"))
            continue
        info = json.loads(r["stdout"].strip().splitlines()[-1])
        what = ", ".join(f"{k} {v:.6g}" if isinstance(v, float) else f"{k} {v}"
                         for k, v in info.items() if k not in ("seconds", "rss"))
        rows.append((stage, methods.get(stage, ""), info["seconds"], info["rss"], what))
    return rows


def cli(workdir: Path, args: list[str]) -> dict:
    """``tourplan plan instance.json ARGS --out plan_cli.json`` in a subprocess."""
    cmd = [sys.executable, "-c", "import resource, sys; from tourplan.cli import main; "
           "code = main(sys.argv[1:]); "
           "print('maxrss', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); "
           "sys.exit(code)", "plan", "instance.json", *args,
           "--out", "plan_cli.json", "--quiet"]
    r = run_child(cmd, cwd=workdir)
    rss = [ln.split()[1] for ln in r["stdout"].splitlines() if ln.startswith("maxrss ")]
    kb = int(rss[-1]) if rss else 0
    r["peak_gb"] = kb / 1e6 if sys.platform != "darwin" else kb / 1e9
    return r


def report_cli(label: str, r: dict, target: str) -> None:
    tail = [ln for ln in r["stdout"].splitlines() if ln.startswith("wall time")]
    status = "ok" if r["code"] == 0 else (
        f"FAILED ({r['code']}): " + (r["stderr"].strip().splitlines() or ["?"])[-1][:120])
    peak = f"{r['peak_gb']:.2f} GB" if r["peak_gb"] else "? GB (it failed)"
    print(f"  CLI {label}: {r['wall']:.1f} s wall, peak {peak}; {status}; target {target}")
    if tail:
        print(f"    the command says: {tail[-1]}")


def site(n: int, seed: int, skip_cli: bool, target: str) -> None:
    import tourplan as tp

    side = 50 * math.sqrt(n / 1000)
    inst = paper_instance(n, seed)
    print(f"\n## n = {n} POIs, side {side:.0f}, {inst.k} stations, B = {inst.budget:.4g}, "
          f"seed {seed}")
    with tempfile.TemporaryDirectory(prefix="tourplan-scale-") as tmp:
        work = Path(tmp)
        tp.save(inst, work / "instance.json")
        size = sum(p.stat().st_size for p in work.glob("instance.json*"))
        print(f"instance file: {size / 1e6:.1f} MB (JSON header + .npz sidecar above "
              f"{tp.io.BINARY_THRESHOLD} numbers)")
        rows = stages(n, seed, work, {"cover": "fastcover+", "tour": "local-search",
                                      "energy": "leg"})
        print("| stage | method | seconds | peak GB | notes |\n|---|---|---|---|---|")
        for stage, method, sec, gb, what in rows:
            print(f"| {stage} | {method} | {'-' if sec is None else f'{sec:.2f}'} | "
                  f"{'-' if gb is None else f'{gb:.2f}'} | {what} |")
        if not skip_cli:
            report_cli("--cover fastcover+ --tour local-search --energy leg",
                       cli(work, ["--cover", "fastcover+", "--tour", "local-search",
                                  "--energy", "leg"]), target)
            report_cli("default methods", cli(work, []), "reported only")


def plan_file(n: int, seed: int) -> None:
    """A plan of ``n`` POIs in the paper's square saved and loaded, each in a subprocess."""
    import tourplan as tp

    print(f"\n## plan file of {n} POIs (paper's square, side 50), seed {seed}")
    inst = tp.Instance.paper(n=n, seed=seed)
    with tempfile.TemporaryDirectory(prefix="tourplan-scale-") as tmp:
        work = Path(tmp)
        tp.save(inst, work / "instance.json")
        rows = stages(n, seed, work, {"cover": "fastcover+", "tour": "local-search",
                                      "energy": "leg"})
        for stage, _method, sec, gb, what in rows:
            if stage in ("save", "load") or sec is None:
                print(f"  {stage}: {'-' if sec is None else f'{sec:.2f} s'}, peak "
                      f"{'-' if gb is None else f'{gb:.2f}'} GB, {what}  (target <= 5 s)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n = 10^4 and a 10^5-POI plan file")
    ap.add_argument("--seed", type=int, help="seed (default fresh, printed)")
    ap.add_argument("--sizes", type=int, nargs="*", help="site sizes (default 10^5 10^6)")
    ap.add_argument("--skip-cli", action="store_true", help="per-stage runs only")
    ap.add_argument("--worker", nargs=3, metavar=("STAGE", "DIR", "METHOD"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker[0], Path(args.worker[1]), args.worker[2])
        return
    seed = secrets.randbelow(2**31) if args.seed is None else args.seed
    print(f"seed {seed} (repeat with --seed {seed})")
    sizes = args.sizes or ([10_000] if args.quick else [100_000, 1_000_000])
    targets = {100_000: "<= 30 s, <= 4 GB", 1_000_000: "<= 300 s, <= 16 GB"}
    for t, n in enumerate(sizes):
        site(n, seed + t, args.skip_cli, targets.get(n, "-"))
    plan_file(100_000 if args.quick else 1_000_000, seed + len(sizes))


if __name__ == "__main__":
    main()
