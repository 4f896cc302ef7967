"""The paper's section V experiment (Figures 4-6), with our methods beside the paper's.

Setup (section V-A, :meth:`Instance.paper`): n POIs uniform in the 50 x 50
square centred at the origin, ``s = (0, 0)``, ``r = 1``, ``B`` = 8 or 10 % of
the diagonal, stations 5 or 7 % of the area, "10 valid runs" per setting,
mean and standard deviation.

- **Figure 4** (cover): runtime and number of disks against
  ``n = 100..1000``, for the paper's FastCover+ (Algorithm 1) and our
  FastCover++, greedy set cover and the exact ILP.
- **Figures 5 and 6** (energy tour): runtime of the tour and energy stages
  (the paper's Algorithms 2 and 3) and routed tour length, for each (B, C),
  for three pipelines: the paper's (FastCover+, Christofides, per-leg
  routing), FastCover+ with local search, and the exact cover with local
  search, all routed in the paper's per-leg model.

A run is *valid* when the per-leg model can route every leg (the paper does
not define "valid"; this is the only failure its pipeline has).  For each
(n, B, C, pipeline) the seeds ``0, 1, ...`` are tried until ``runs`` valid
ones are found or ``max_seeds`` were tried; the table says how many seeds it
took.  POIs depend on (n, seed) only (:meth:`Instance.paper` draws them
before the stations), so the cover and the tour of a seed are computed once
and routed for every (B, C).

The paper's figures are images; the only numbers its text states are
transcribed in :data:`PAPER_NUMBERS` with where they come from.

References
----------
A. Ghosh, A. Dutta, B. Sotolongo, "Minimalist Coverage and Energy-Aware Tour
Planning for a Mobile Robot", section V and the introduction.
"""

from __future__ import annotations

import csv
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from ..errors import InfeasibleError

__all__ = ["paper_experiment", "PAPER_NUMBERS", "PIPELINES", "COVER_METHODS_FIG4"]

PAPER_NUMBERS = [
    # (what, n, B %, C %, value, unit, where in the paper)
    ("routed tour length", 200, 8, 5, 562.7, "units", "section V-B, text on Fig. 6(a)"),
    ("routed tour length", 200, 8, 7, 529.9, "units", "section V-B, text on Fig. 6(a)"),
    ("routed tour length", 200, 10, 5, 514.5, "units", "section V-B, text on Fig. 6(b)"),
    ("routed tour length", 200, 10, 7, 513.5, "units", "section V-B, text on Fig. 6(b)"),
    ("energy-aware tour runtime, largest", 1000, None, None, 5.33, "s",
     "section I (introduction) and the abstract's claim"),
    ("cover runtime", 1000, None, None, 0.3e-6, "s (stated as 'less than 0.3 microseconds')",
     "section I (introduction)"),
]
"""Every number the paper's text states for its section V experiment."""

COVER_METHODS_FIG4 = ("fastcover+", "fastcover++", "greedy", "ilp")
PIPELINES = {
    "paper: fastcover+ / christofides / leg": ("fastcover+", "christofides"),
    "fastcover+ / local-search / leg": ("fastcover+", "local-search"),
    "ilp / local-search / leg": ("ilp", "local-search"),
}
SETTINGS = [(8, 5), (8, 7), (10, 5), (10, 7)]


def _cover(pois, method, time_limit):
    """A cover through the cover stage's contract, and the method's runtime (``time_limit``
    goes to the methods that take one; the contract drops it for the others)."""
    from ..cover import cover

    res = cover(pois, 1.0, method=method, time_limit=time_limit)
    return res, res.runtime


def _route(inst, X, order):
    """The paper's per-leg routing (energy method ``leg``) through the energy stage's contract
    (the simulator replays the route); raises InfeasibleError when a leg cannot be routed."""
    from ..energy import ENERGY_METHODS

    return ENERGY_METHODS.call("leg", inst, X, order)


def _mean_sd(vals) -> tuple[float, float]:
    vals = np.asarray(vals, dtype=float)
    if len(vals) == 0:
        return float("nan"), float("nan")
    return float(vals.mean()), float(vals.std(ddof=1)) if len(vals) > 1 else 0.0


def _pm(vals, digits=1) -> str:
    m, s = _mean_sd(vals)
    if np.isnan(m):
        return "-"
    return f"{m:.{digits}f} +- {s:.{digits}f}"


def _pm_time(vals) -> str:
    m, s = _mean_sd(vals)
    if np.isnan(m):
        return "-"
    return f"{1e3 * m:.2f} +- {1e3 * s:.2f}"


def paper_experiment(out_dir, *, quick: bool = False, progress: bool = True, ns=None,
                     runs: int | None = None, max_seeds: int | None = None,
                     ilp_time_limit: float | None = None) -> dict[str, Path]:
    """Run the paper's section V experiment and write its plots and tables.

    Parameters
    ----------
    out_dir
        Directory (created) for ``fig4_cover.png``, ``fig5_runtime.png``,
        ``fig6_length.png``, ``experiment.csv`` (one row per run) and
        ``experiment.md`` (the tables, with the paper's own numbers).
    quick
        A reduced version (n = 100, 200; 3 valid runs; at most 30 seeds per
        setting), well under a minute.
    progress
        A tqdm progress bar on stderr.
    ns, runs, max_seeds, ilp_time_limit
        Override the sizes (default 100, 200, ..., 1000), valid runs per
        setting (10), seeds tried per setting (300) and the exact cover's time
        limit per instance (10 s; quick 2 s).

    Returns
    -------
    dict
        File name -> path.
    """
    from tqdm.auto import tqdm

    from ..instance import Instance
    from ..tour import tour

    ns = list(ns) if ns is not None else ([100, 200] if quick else list(range(100, 1001, 100)))
    runs = runs if runs is not None else (3 if quick else 10)
    max_seeds = max_seeds if max_seeds is not None else (30 if quick else 300)
    ilp_tl = ilp_time_limit if ilp_time_limit is not None else (2.0 if quick else 10.0)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = []  # dicts written to experiment.csv

    covers = {}  # (n, seed, method) -> (CoverResult, runtime)
    tours = {}   # (n, seed, cover, tour) -> (points, order, runtime)

    def get_cover(n, seed, method):
        key = (n, seed, method)
        if key not in covers:
            pois = Instance.paper(n, 10, 7, seed).pois
            covers[key] = _cover(pois, method, ilp_tl)
        return covers[key]

    def get_tour(n, seed, cmethod, tmethod):
        key = (n, seed, cmethod, tmethod)
        if key not in tours:
            cres, _ = get_cover(n, seed, cmethod)
            X = np.vstack([np.zeros(2), cres.centres])
            tr = tour(X, method=tmethod, seed=seed)  # seed: for the methods that take one
            tours[key] = (X, tr.order, tr.runtime)
        return tours[key]

    # warm the compiled kernels so the first timed run does not pay for them
    warm = Instance.paper(50, 10, 7, 12345)
    for m in COVER_METHODS_FIG4:
        _cover(warm.pois, m, ilp_tl)
    for t in ("christofides", "local-search"):
        Xw = np.vstack([warm.start, _cover(warm.pois, "fastcover+", None)[0].centres])
        try:
            _route(warm, Xw, tour(Xw, method=t).order)
        except InfeasibleError:
            pass

    total = len(ns) * runs * len(COVER_METHODS_FIG4) + len(ns) * len(SETTINGS) * len(PIPELINES)
    bar = tqdm(total=total, desc="paper experiment", file=sys.stderr, disable=not progress,
               dynamic_ncols=True)
    # Figure 4: cover
    for n in ns:
        for seed in range(runs):
            for m in COVER_METHODS_FIG4:
                res, dt = get_cover(n, seed, m)
                records.append({"figure": "4", "n": n, "budget": "", "stations": "",
                                "seed": seed, "method": m, "valid": 1, "locations": res.cost,
                                "runtime": dt, "length": "", "status": res.status.value})
                bar.update(1)
    # Figures 5 and 6: energy tour
    tried = {}
    for n in ns:
        for b, c in SETTINGS:
            for label, (cm, tm) in PIPELINES.items():
                valid, seed = 0, 0
                while valid < runs and seed < max_seeds:
                    inst = Instance.paper(n, b, c, seed)
                    cres, _ = get_cover(n, seed, cm)
                    X, order, t_tour = get_tour(n, seed, cm, tm)
                    t0 = time.perf_counter()
                    try:
                        en = _route(inst, X, order)
                        ok, t_energy = True, en.runtime
                    except InfeasibleError:
                        ok, t_energy = False, time.perf_counter() - t0
                    records.append({"figure": "5-6", "n": n, "budget": b, "stations": c,
                                    "seed": seed, "method": label, "valid": int(ok),
                                    "locations": cres.cost, "runtime": t_tour + t_energy,
                                    "length": float(en.cost) if ok else "",
                                    "status": "valid" if ok else "leg not routable"})
                    valid += ok
                    seed += 1
                tried[(n, b, c, label)] = seed
                bar.update(1)
    bar.close()

    fields = ("figure", "n", "budget", "stations", "seed", "method", "valid", "locations",
              "runtime", "length", "status")
    with (out / "experiment.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(records)
    files = {"experiment.csv": out / "experiment.csv"}
    files.update(_plots(records, out))
    files["experiment.md"] = _tables(records, tried, out, ns, runs, max_seeds, ilp_tl, quick)
    return files


def _series(records, fig, key_fn, value):
    acc = defaultdict(lambda: defaultdict(list))
    for r in records:
        if r["figure"] == fig and r["valid"]:
            acc[key_fn(r)][r["n"]].append(float(r[value]))
    return acc


def _plots(records, out: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    files = {}
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, value, ylabel in ((a, "runtime", "runtime (ms)"), (b, "locations", "disks")):
        for m, by_n in _series(records, "4", lambda r: r["method"], value).items():
            ns = sorted(by_n)
            scale = 1e3 if value == "runtime" else 1.0
            ms = [scale * _mean_sd(by_n[k])[0] for k in ns]
            sd = [scale * _mean_sd(by_n[k])[1] for k in ns]
            ax.errorbar(ns, ms, yerr=sd, marker="o", ms=3, capsize=2, label=m)
        ax.set_xlabel("n (POIs)")
        ax.set_ylabel(ylabel)
        if value == "runtime":
            ax.set_yscale("log")
        ax.legend(fontsize=7)
    a.set_title("Fig. 4(a): cover runtime", fontsize=10)
    b.set_title("Fig. 4(b): number of disks", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "fig4_cover.png", dpi=110)
    plt.close(fig)
    files["fig4_cover.png"] = out / "fig4_cover.png"

    paper_len = {(b_, c_): v for what, n, b_, c_, v, *_ in PAPER_NUMBERS
                 if what == "routed tour length"}
    for fname, value, ylabel, title in (
            ("fig5_runtime.png", "runtime", "tour + energy runtime (ms)", "Fig. 5"),
            ("fig6_length.png", "length", "routed tour length", "Fig. 6")):
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
        for ax, budget in zip(axes, (8, 10), strict=True):
            series = _series(records, "5-6", lambda r: (r["budget"], r["stations"], r["method"]),
                             value)
            for (b_, c_, label), by_n in sorted(series.items()):
                if b_ != budget:
                    continue
                ns = sorted(by_n)
                scale = 1e3 if value == "runtime" else 1.0
                ax.errorbar(ns, [scale * _mean_sd(by_n[k])[0] for k in ns],
                            yerr=[scale * _mean_sd(by_n[k])[1] for k in ns], marker="o", ms=3,
                            capsize=2, label=f"C {c_} %: {label}",
                            color=f"C{list(PIPELINES).index(label)}",
                            ls="-" if c_ == 7 else "--")
            if value == "length":
                for (b_, c_), v in paper_len.items():
                    if b_ == budget:
                        ax.plot([200], [v], marker="*" if c_ == 7 else "X", ms=11, color="k",
                                ls="none", label=f"paper, C {c_} % (text)")
            if value == "runtime":
                ax.set_yscale("log")
            ax.set_title(f"{title}({'a' if budget == 8 else 'b'}): B = {budget} %", fontsize=10)
            ax.set_xlabel("n (POIs)")
            ax.set_ylabel(ylabel)
            ax.legend(fontsize=6)
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
        files[fname] = out / fname
    return files


def _tables(records, tried, out: Path, ns, runs, max_seeds, ilp_tl, quick) -> Path:
    lines = ["# The paper's experiment (section V), reproduced", "",
             f"Command: `tourplan experiment paper --out {out}{' --quick' if quick else ''}`. "
             f"n = {', '.join(map(str, ns))}; {runs} valid runs per setting (seeds 0, 1, ... "
             f"tried until {runs} are valid, at most {max_seeds}); exact cover time limit "
             f"{ilp_tl:g} s. Mean +- standard deviation (ddof 1). Times are wall-clock on this "
             "machine, after warm-up; compare the ratios between methods, not the absolute "
             "times with the paper's machine.", "",
             "## Figure 4: cover runtime (ms) and disks", "",
             "| n | " + " | ".join(f"{m} ms | {m} disks" for m in COVER_METHODS_FIG4) + " |",
             "|---|" + "---|---|" * len(COVER_METHODS_FIG4)]
    by = defaultdict(list)
    for r in records:
        if r["figure"] == "4":
            by[(r["n"], r["method"])].append(r)
    for n in ns:
        cells = []
        for m in COVER_METHODS_FIG4:
            rs = by[(n, m)]
            cells += [_pm_time([r["runtime"] for r in rs]), _pm([r["locations"] for r in rs])]
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    lines += ["", "## Figures 5 and 6: tour + energy runtime (ms) and routed length", "",
              "| n | B % | C % | pipeline | valid / seeds tried | locations | runtime (ms) | "
              "length |", "|---|---|---|---|---|---|---|---|"]
    by = defaultdict(list)
    for r in records:
        if r["figure"] == "5-6" and r["valid"]:
            by[(r["n"], r["budget"], r["stations"], r["method"])].append(r)
    for n in ns:
        for b, c in SETTINGS:
            for label in PIPELINES:
                rs = by[(n, b, c, label)]
                lines.append(f"| {n} | {b} | {c} | {label} | {len(rs)} / {tried[(n, b, c, label)]}"
                             f" | {_pm([r['locations'] for r in rs])} | "
                             f"{_pm_time([r['runtime'] for r in rs])} | "
                             f"{_pm([r['length'] for r in rs])} |")
    lines += ["", "## The paper's own numbers beside ours", "",
              "The paper's figures are plots without tables; these are all the numbers its "
              "text states.", "",
              "| what | n | B % | C % | paper | where | ours |", "|---|---|---|---|---|---|---|"]
    for what, n, b, c, v, unit, where in PAPER_NUMBERS:
        ours = "not run (n not in this run)"
        if what == "routed tour length" and n in ns:
            ours = "; ".join(f"{label}: {_pm([r['length'] for r in by[(n, b, c, label)]])}"
                             for label in PIPELINES)
        elif what.startswith("energy-aware") and n in ns:
            worst = [max((r["runtime"] for r in by[(n, b_, c_, label)]), default=float("nan"))
                     for b_, c_ in SETTINGS for label in PIPELINES]
            paper_worst = max(max((r["runtime"] for r in by[(n, b_, c_, next(iter(PIPELINES)))]),
                                  default=float("nan")) for b_, c_ in SETTINGS)
            ours = (f"paper's pipeline, largest: {paper_worst:.3f} s; any pipeline: "
                    f"{np.nanmax(worst):.3f} s")
        elif what == "cover runtime" and n in ns:
            rs = [r for r in records if r["figure"] == "4" and r["n"] == n
                  and r["method"] == "fastcover+"]
            ours = f"fastcover+: {_pm_time([r['runtime'] for r in rs])} ms"
        lines.append(f"| {what} | {n} | {b if b is not None else 'all'} | "
                     f"{c if c is not None else 'all'} | {v:g} {unit} | {where} | {ours} |")
    lines += ["", "![Figure 4](fig4_cover.png)", "", "![Figure 5](fig5_runtime.png)", "",
              "![Figure 6](fig6_length.png)", ""]
    path = out / "experiment.md"
    path.write_text("\n".join(lines))
    return path
