"""Write a gap sweep's rows as ``runs.csv``, ``report.md`` and a self-contained ``report.html``.

The report has three plots (ratio-to-reference distributions per method;
mean ratio against n; mean runtime against n), a table of mean and worst
ratios per method, the status counts of the exact models and bounds, and
the settings the instances were generated with.  The HTML embeds the plots
as base64 PNGs and has no script, so it opens anywhere without a network.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from .folder import SweepLock
from .sweeps import Row, write_rows

__all__ = ["render", "ratio_table", "status_table", "best_known_table", "PLOTS"]

PLOTS = ("ratio_distribution.png", "ratio_vs_n.png", "runtime_vs_n.png")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
LINES = ("-", "--", ":")


def _group_label(stage: str, model: str) -> str:
    return f"{stage} ({model} model)" if model else stage


def _groups(rows) -> dict[tuple, list[Row]]:
    out: dict[tuple, list[Row]] = defaultdict(list)
    for r in rows:
        out[(r.stage, r.model)].append(r)
    order = {"cover": 0, "tour": 1, "energy": 2, "plan": 3}
    return dict(sorted(out.items(), key=lambda kv: (order.get(kv[0][0], 9), kv[0][1])))


def _methods(rows) -> list[str]:
    seen = []
    for r in rows:
        if r.method not in seen:
            seen.append(r.method)
    return seen


def ratio_table(rows) -> list[dict]:
    """Per (stage, model, method): runs, runs with a ratio, mean and worst ratio, mean runtime."""
    out = []
    for (stage, model), grp in _groups(rows).items():
        for m in _methods(grp):
            rs = [r for r in grp if r.method == m]
            ratios = [r.ratio for r in rs if r.ratio is not None]
            out.append({
                "stage": stage, "model": model, "method": m, "kind": rs[0].kind,
                "runs": len(rs), "with_ratio": len(ratios),
                "mean_ratio": float(np.mean(ratios)) if ratios else None,
                "worst_ratio": float(np.max(ratios)) if ratios else None,
                "mean_runtime": float(np.mean([r.runtime for r in rs])),
                "infeasible": sum(r.status == "infeasible" for r in rs),
                # mission seconds, on the rows of a model with time
                "mean_duration": (float(np.mean(durations)) if (durations := [
                    r.duration for r in rs if r.duration is not None]) else None),
                # the absolute numbers beside the ratios: a ratio alone hides the scale
                "mean_cost": _mean([r.cost for r in rs]),
                "mean_bound": _mean([r.bound for r in rs]),
            })
    return out


def _mean(values) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def ratio_by_n(rows) -> tuple[list[int], list[tuple]]:
    """Mean ratio per (stage, model, method, family) and n: the n values and one row each."""
    ns = sorted({r.n for r in rows if r.ratio is not None})
    fams = list(dict.fromkeys(r.family for r in rows))
    out = []
    for (stage, model), grp in _groups(rows).items():
        for m in _methods(grp):
            for fam in fams:
                cells = []
                for n in ns:
                    vals = [r.ratio for r in grp if r.method == m and r.n == n
                            and r.family == fam and r.ratio is not None]
                    cells.append(float(np.mean(vals)) if vals else None)
                if any(c is not None for c in cells):
                    out.append((stage, model, m, fam, *cells))
    return ns, out


def status_table(rows) -> list[dict]:
    """Status counts of the exact models and bounds, per (stage, model, method)."""
    out = []
    for (stage, model), grp in _groups(rows).items():
        for m in _methods(grp):
            rs = [r for r in grp if r.method == m and r.kind in ("exact", "bound")]
            if rs:
                c = Counter(r.status for r in rs)
                out.append({"stage": stage, "model": model, "method": m, "runs": len(rs),
                            **{k: c[k] for k in sorted(c)}})
    return out


def best_known_table(rows) -> list[dict]:
    """Ours / published for the ``cetsp`` family: one entry per energy-stage leg-model row.

    ``ours`` is the row's checked length (a whole plan: every POI within the
    radius of a stop, no energy limit binding), ``best_known`` and
    ``proven_optimum`` the published values its instance label carries
    (:func:`~tourplan.report.families.cetsp_reference`); empty for other families.
    """
    from ..models import LEG
    from .families import cetsp_reference

    out = []
    for r in rows:
        if r.family != "cetsp" or r.stage != "energy" or r.model != LEG.name or r.cost is None:
            continue
        ref = cetsp_reference(r.instance)
        if ref is None:
            continue
        best, proven = ref
        out.append({"instance": r.instance, "n": r.n, "method": r.method, "ours": r.cost,
                    "best_known": best, "ratio_best": r.cost / best,
                    "proven_optimum": proven,
                    "ratio_proven": None if proven is None else r.cost / proven})
    return out


def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return f"{v:.{digits}f}"
    return str(v)


# ----------------------------------------------------------------------- plots
def _figures(rows):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    groups = {k: v for k, v in _groups(rows).items()}
    figs = {}

    # 1: ratio distributions per method
    with_ratio = {k: v for k, v in groups.items() if any(r.ratio is not None for r in v)}
    nplots = max(1, len(with_ratio))
    fig, axes = plt.subplots(nplots, 1, figsize=(8, 2.6 * nplots + 0.6), squeeze=False)
    for ax, ((stage, model), grp) in zip(axes[:, 0], with_ratio.items(), strict=False):
        meths = [m for m in _methods(grp) if any(r.ratio is not None
                                                 for r in grp if r.method == m)]
        data = [[r.ratio for r in grp if r.method == m and r.ratio is not None] for m in meths]
        try:
            ax.boxplot(data, orientation="horizontal", tick_labels=meths, whis=(0, 100))
        except TypeError:  # matplotlib < 3.10
            ax.boxplot(data, vert=False, labels=meths, whis=(0, 100))
        ax.axvline(1.0, color="0.5", lw=0.8, ls="--")
        ax.set_title(_group_label(stage, model), fontsize=10)
        ax.set_xlabel("cost / best proven bound")
    if not with_ratio:
        axes[0, 0].text(0.5, 0.5, "no run has a proven reference", ha="center", va="center")
        axes[0, 0].set_axis_off()
    fig.tight_layout()
    figs["ratio_distribution.png"] = fig

    # 2: mean ratio against n; 3: mean runtime against n
    for fname, field, ylabel, logy in (
            ("ratio_vs_n.png", "ratio", "mean cost / bound", False),
            ("runtime_vs_n.png", "runtime", "mean runtime (s)", True)):
        use = with_ratio if field == "ratio" else groups
        nplots = max(1, len(use))
        fig, axes = plt.subplots(1, nplots, figsize=(4.2 * nplots, 3.6), squeeze=False)
        for ax, ((stage, model), grp) in zip(axes[0], use.items(), strict=False):
            meths = _methods(grp)
            for j, m in enumerate(meths):
                by_n = defaultdict(list)
                for r in grp:
                    v = getattr(r, field)
                    if r.method == m and v is not None:
                        by_n[r.n].append(v)
                if not by_n:
                    continue
                ns = sorted(by_n)
                # overlapping methods stay visible: a marker each, a small offset in n, alpha
                shift = 1.0 + 0.012 * (j - (len(meths) - 1) / 2)
                ax.plot([k * shift for k in ns], [np.mean(by_n[k]) for k in ns],
                        marker=MARKERS[j % len(MARKERS)], ms=4, alpha=0.75, lw=1.2,
                        ls=LINES[(j // len(MARKERS)) % len(LINES)], label=m)
            ax.set_title(_group_label(stage, model), fontsize=10)
            ax.set_xlabel("n (POIs)")
            ax.set_ylabel(ylabel)
            if logy:
                ax.set_yscale("log")
            ax.legend(fontsize=7, framealpha=0.5)
        if not use:
            axes[0, 0].set_axis_off()
        fig.tight_layout()
        figs[fname] = fig
    return figs


# --------------------------------------------------------------------- writers
def _md_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _html_table(header, rows) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    def cell(c):
        # numbers align right, text left
        cls = "" if isinstance(c, (int, float)) or c is None else ' class="t"'
        return f"<td{cls}>{html.escape(_fmt(c))}</td>"

    body = "".join("<tr>" + "".join(cell(c) for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _sections(rows, settings):
    rt = ratio_table(rows)
    ratio_hdr = ("stage", "model", "method", "kind", "runs", "with ratio", "mean cost",
                 "mean bound", "mean ratio", "worst ratio", "mean runtime (s)", "infeasible")
    ratio_rows = [(d["stage"], d["model"], d["method"], d["kind"], d["runs"], d["with_ratio"],
                   d["mean_cost"], d["mean_bound"], d["mean_ratio"], d["worst_ratio"],
                   d["mean_runtime"], d["infeasible"])
                  for d in rt]
    if any(d["mean_duration"] is not None for d in rt):
        # a model with time ran: its mission duration beside the ratios
        ratio_hdr = (*ratio_hdr, "mean duration (s)")
        ratio_rows = [(*r, d["mean_duration"]) for r, d in zip(ratio_rows, rt, strict=True)]
    st = status_table(rows)
    statuses = sorted({k for d in st for k in d} - {"stage", "model", "method", "runs"})
    status_hdr = ("stage", "model", "method", "runs", *statuses)
    status_rows = [(d["stage"], d["model"], d["method"], d["runs"],
                    *[d.get(s, 0) for s in statuses]) for d in st]
    ns, by_n = ratio_by_n(rows)
    by_n_hdr = ("stage", "model", "method", "family", *[f"n = {n}" for n in ns])
    sett = dict(settings or {})
    fam = Counter(r.family for r in rows)
    sett.setdefault("instances", len({(r.family, r.instance) for r in rows}))
    sett.setdefault("families", ", ".join(f"{k} ({v} rows)" for k, v in fam.items()))
    sett.setdefault("n", ", ".join(str(v) for v in sorted({r.n for r in rows})))
    sett_rows = [(k, ", ".join(map(str, v)) if isinstance(v, (list, tuple)) else
                  (f"{v:g}" if isinstance(v, float) else str(v))) for k, v in sett.items()]
    notes = Counter()
    example = {}
    for r in rows:
        if r.note:
            key = f"{r.stage} {r.method}: {r.status}"
            notes[key] += 1
            example.setdefault(key, r.note)
    notes = {f"{k} ({example[k][:120]})": v for k, v in notes.items()}
    return (ratio_hdr, ratio_rows), (by_n_hdr, by_n), (status_hdr, status_rows), \
        (("setting", "value"), sett_rows), notes


_BEST_HDR = ("instance", "n", "method", "ours", "best known", "ours / best known",
             "proven optimum", "ours / optimum")
_BEST_INTRO = ("Close-enough TSP instances (cetsp family): the energy stage's leg-model length "
               "(the FastCover+ stops routed, no energy limit binding: a whole plan) over the "
               "shortest published tour and the proven optimum where one was published.")


def _best_known_rows(rows) -> list[tuple]:
    return [(d["instance"], d["n"], d["method"], d["ours"], d["best_known"], d["ratio_best"],
             d["proven_optimum"], d["ratio_proven"]) for d in best_known_table(rows)]


_INTRO = ("Ratio = cost / the best proven lower bound of the same instance, stage and energy "
          "model (the optimum where the exact model proved one), so every ratio is >= 1; "
          "empty where no bound was proven. Tour and energy stages run on the paper's "
          "FastCover+ locations.")


def render(rows, out_dir, settings=None) -> dict[str, Path]:
    """Write the report of a sweep.

    Parameters
    ----------
    rows
        :class:`~tourplan.report.sweeps.Row` objects (from :func:`~tourplan.report.sweep`
        or :func:`~tourplan.report.read_rows`).
    out_dir
        Directory (created): ``runs.csv``, ``report.md``, ``report.html`` and the
        PNGs of :data:`PLOTS`.
    settings
        The generator and sweep settings to show (a flat dict).

    Returns
    -------
    dict
        File name -> path of everything written.
    """
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = list(rows)
    written = {}
    with SweepLock(out):  # a sweep running in ``out`` is never written under
        tmp = out / "runs.csv.tmp"
        write_rows(rows, tmp)
        os.replace(tmp, out / "runs.csv")  # never a half-written runs.csv for a sweep to resume
    written["runs.csv"] = out / "runs.csv"
    figs = _figures(rows)
    pngs = {}
    for name, fig in figs.items():
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        data = buf.getvalue()
        (out / name).write_bytes(data)
        written[name] = out / name
        pngs[name] = base64.b64encode(data).decode("ascii")
    (r_hdr, r_rows), (n_hdr, n_rows), (s_hdr, s_rows), (g_hdr, g_rows), notes = \
        _sections(rows, settings)
    captions = {"ratio_distribution.png": "Ratio to the best proven bound, per method "
                                          "(box: quartiles, whiskers: min and max)",
                "ratio_vs_n.png": "Mean ratio against n",
                "runtime_vs_n.png": "Mean runtime against n (log scale)"}
    note_lines = [f"- {k}: {v} rows" for k, v in notes.items()]

    md = ["# Gap analysis report", "", _INTRO, "", "## Ratios", "",
          _md_table(r_hdr, r_rows), "", "## Mean ratio by n", "", _md_table(n_hdr, n_rows), "",
          "## Exact models and bounds: status counts", "",
          _md_table(s_hdr, s_rows), ""]
    for name in PLOTS:
        md += [f"![{captions[name]}]({name})", "", f"*{captions[name]}*", ""]
    best_rows = _best_known_rows(rows)
    if best_rows:  # only with cetsp rows: the other families' reports are unchanged
        md += ["## Ours / best known (close-enough TSP)", "", _BEST_INTRO, "",
               _md_table(_BEST_HDR, best_rows), ""]
    md += ["## Settings", "", _md_table(g_hdr, g_rows), ""]
    if note_lines:
        md += ["## Notes", "", *note_lines, ""]
    (out / "report.md").write_text("\n".join(md))
    written["report.md"] = out / "report.md"

    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;margin:1em 0;font-size:13px}"
             "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}"
             "th{background:#eee}td.t{text-align:left}"
             "img{max-width:100%}figcaption{font-style:italic;font-size:13px}")
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             "<title>tourplan gap analysis</title>",
             '<link rel="icon" href="data:,">',
             f"<style>{style}</style></head><body>",
             "<h1>Gap analysis report</h1>", f"<p>{html.escape(_INTRO)}</p>",
             "<h2>Ratios</h2>", _html_table(r_hdr, r_rows),
             "<h2>Mean ratio by n</h2>", _html_table(n_hdr, n_rows),
             "<h2>Exact models and bounds: status counts</h2>", _html_table(s_hdr, s_rows)]
    for name in PLOTS:
        parts.append(f'<figure><img alt="{html.escape(captions[name])}" '
                     f'src="data:image/png;base64,{pngs[name]}">'
                     f"<figcaption>{html.escape(captions[name])}</figcaption></figure>")
    if best_rows:
        parts += ["<h2>Ours / best known (close-enough TSP)</h2>",
                  f"<p>{html.escape(_BEST_INTRO)}</p>", _html_table(_BEST_HDR, best_rows)]
    parts += ["<h2>Settings</h2>", _html_table(g_hdr, g_rows)]
    if note_lines:
        parts.append("<h2>Notes</h2><ul>" + "".join(
            f"<li>{html.escape(line[2:])}</li>" for line in note_lines) + "</ul>")
    parts.append("</body></html>")
    (out / "report.html").write_text("\n".join(parts))
    written["report.html"] = out / "report.html"
    return written
